"""Two images matched: their features, verified matches and homography, as a record.

:func:`match_images` extracts the features of two images, matches their descriptors and
verifies the matches with one homography p_a ~ aGb p_b (:func:`vmserv.memory.matching.
match_features`); :class:`ImagePairMatch` holds the result and gives it as the JSON that
``vmserv match --json`` prints. The default settings are those of the command
(:data:`PAIR_FEATURE_SETTINGS`, :data:`PAIR_MATCH_SETTINGS`: scale-invariant points, the exact
homography), not the memory's, whose defaults stay those its stores were built with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vmserv.memory.features import Features, FeatureSettings, as_grey, extract_features
from vmserv.memory.matching import MatchSettings, PairMatch, match_features

__all__ = [
    "PAIR_FEATURE_SETTINGS",
    "PAIR_MATCH_SETTINGS",
    "ImagePairMatch",
    "match_images",
    "nominal_camera",
]

#: Features for matching one pair: DoG/SIFT points, many of them (docs/perception.md).
PAIR_FEATURE_SETTINGS = FeatureSettings(detector="dog", max_points=4000)
#: Verification for one pair: the seeded MSAC refined to the exact homography.
PAIR_MATCH_SETTINGS = MatchSettings(refine=True)


@dataclass
class ImagePairMatch:
    """The features of images a and b and their verified matches.

    Attributes
    ----------
    features_a, features_b : Features
        Points (n, 2) pixels (u, v) and descriptors of each image.
    match : PairMatch
        The verified index pairs, aGb (p_a ~ aGb p_b, None without a model), the putative count
        and the RMS transfer error.
    """

    features_a: Features
    features_b: Features
    match: PairMatch

    @property
    def found(self) -> bool:
        return self.match.G is not None

    def to_json_dict(self) -> dict[str, Any]:
        """``model`` ("homography", "fundamental" or None), ``homography`` (3x3 row-major nested
        lists, aGb scaled to G[2][2] = 1 when possible, else to unit norm; for a fundamental
        model the homography fitted to its inliers; None without a model), ``fundamental``
        (3x3 aFb, p_a^T aFb p_b = 0, unit norm; only for a fundamental model), ``num_matches``,
        ``num_putative``, ``rms_error_px`` (None without a model), ``num_points_a``,
        ``num_points_b``."""
        G = self.match.G
        if G is not None:
            G = G / G[2, 2] if abs(G[2, 2]) > 1e-12 else G / np.linalg.norm(G)
        rms = self.match.rms_error_px
        out: dict[str, Any] = {
            "model": self.match.model if G is not None else None,
            "homography": G.tolist() if G is not None else None,
            "num_matches": int(self.match.num_matches),
            "num_putative": int(self.match.num_putative),
            "rms_error_px": float(rms) if G is not None and np.isfinite(rms) else None,
            "num_points_a": len(self.features_a),
            "num_points_b": len(self.features_b),
        }
        if G is not None and self.match.fundamental is not None:
            F = np.asarray(self.match.fundamental, np.float64)
            out["fundamental"] = (F / np.linalg.norm(F)).tolist()
        return out


def match_images(
    image_a: np.ndarray,
    image_b: np.ndarray,
    feature_settings: FeatureSettings | None = None,
    match_settings: MatchSettings | None = None,
    seed: int = 0,
    *,
    fundamental: bool = False,
    camera: dict | None = None,
) -> ImagePairMatch:
    """Features of two images and their matches verified by a homography p_a ~ aGb p_b, or
    with ``fundamental`` by the model GRIC selects (homography or fundamental matrix).

    Parameters
    ----------
    image_a, image_b : ndarray
        (H, W) uint8 grey (or BGR) images; they may differ in size.
    feature_settings, match_settings : optional
        Default :data:`PAIR_FEATURE_SETTINGS` and :data:`PAIR_MATCH_SETTINGS`.
    seed : int
        Seed of the robust estimator.
    fundamental : bool
        Let a fundamental matrix verify the pair where GRIC prefers it (a non-planar scene).
    camera : dict, optional
        The intrinsics of both images (``px``, ``py``, ``u0``, ``v0``) for the cheirality test
        of a fundamental matrix; default :func:`nominal_camera` of image a.

    Returns
    -------
    ImagePairMatch
    """
    fs = feature_settings or PAIR_FEATURE_SETTINGS
    ms = match_settings or PAIR_MATCH_SETTINGS
    fa = extract_features(as_grey(image_a), fs)
    fb = extract_features(as_grey(image_b), fs)
    cam = camera if camera is not None else nominal_camera(*np.shape(image_a)[:2])
    pm = match_features(fa, fb, ms, seed, fundamental=fundamental, camera=cam)
    return ImagePairMatch(fa, fb, pm)


def nominal_camera(height: int, width: int) -> dict:
    """Intrinsics assumed for an uncalibrated image: the principal point at its centre, a focal
    length of its larger side in pixels (a field of view of about 53 degrees). Used only by the
    cheirality test of a fundamental matrix, whose verdict on the real planar pair of
    docs/perception.md is the same for focal lengths from 0.6 to 2 times that."""
    f = float(max(height, width))
    return {"px": f, "py": f, "u0": width / 2.0, "v0": height / 2.0}
