"""Robust pairwise matching and the base graph (Section II.A).

Two images are matched in two stages: descriptor matching (mutual nearest neighbours that also
pass Lowe's ratio test), then a seeded robust homography (the scene is planar), by
:mod:`vmserv.memory.homography_estimation`, so that only geometrically consistent matches remain;
where the scene is not planar, a fundamental matrix verifies the pair instead when Torr's GRIC
prefers it (:mod:`vmserv.memory.two_view_geometry`).

The graph has a node per image and an edge where at least ``min_matches`` points match,
weighted by 1 / #matches. The paper's threshold is 4, the algebraic minimum of a homography;
but any 4 correspondences, right or wrong, fit a homography exactly, so 4 verified matches prove
nothing. The default asks for 12 (see docs/memory.md); ``min_matches=4`` gives the paper's rule.
"""

from __future__ import annotations

import functools
import zlib
from dataclasses import dataclass
from typing import ClassVar

import cv2
import networkx as nx
import numpy as np

from vmserv._core import homography_dlt
from vmserv.memory.features import Features
from vmserv.memory.homography_estimation import (
    ESTIMATORS,
    MAX_THRESHOLD_PX,
    HomographySettings,
    estimate_homography,
    is_usable_homography,
)
from vmserv.memory.point_pairs import camera_matrix
from vmserv.memory.settings_record import without_later_defaults
from vmserv.memory.two_view_geometry import (
    FUNDAMENTAL,
    epipolar_distances,
    fit_fundamental,
    select_model,
)
from vmserv.schema import Flag, Settings, integer_in, number_in, one_of


class MatchSettings(Settings):
    """How two images are matched.

    Attributes
    ----------
    ratio : float
        Lowe's ratio, in (0, 1]: nearest over second-nearest descriptor distance must be below
        it.
    mutual : bool
        Keep only mutual nearest neighbours.
    threshold_px : float
        RANSAC inlier threshold on the transfer error, pixels.
    max_iterations : int
        RANSAC iterations cap.
    min_matches : int
        Verified matches for an edge of the graph (and for a query to be joined to it), at
        least 4.
    seed : int
        Base seed; each pair's RANSAC seed is derived from it and the two image names, so that a
        pair's result does not depend on the order or the set of the other images.
    estimator : str
        The robust homography estimator: ``"msac"`` (the core's seeded MSAC) or ``"magsac"``
        (OpenCV's USAC MAGSAC++); see :mod:`vmserv.memory.homography_estimation`.
    refine : bool
        Refine the homography to the exact fit (refit on all inliers, Levenberg-Marquardt on the
        transfer error, inliers re-selected until stable). Off by default: the memories built
        without it, and their paths, stay exactly as they are (docs/perception.md).
    """

    where: ClassVar[str] = "match settings"
    ratio: number_in(0.0, 1.0, above=True) = 0.8
    mutual: Flag = True
    threshold_px: number_in(0.0, MAX_THRESHOLD_PX, above=True) = 2.5
    max_iterations: integer_in(1) = 2000
    min_matches: integer_in(4) = 12
    seed: integer_in() = 0
    estimator: one_of(*ESTIMATORS) = "msac"
    refine: Flag = False

    def homography_settings(self) -> HomographySettings:
        """The settings of the homography these match settings verify with."""
        return HomographySettings(
            threshold_px=self.threshold_px,
            max_iterations=self.max_iterations,
            min_inliers=self.min_matches,
            estimator=self.estimator,
            refine=self.refine,
        )

    def to_dict(self) -> dict:
        """The settings as a store records them (``vmserv.memory.settings_record``)."""
        return without_later_defaults("match_settings", dict(self), dict(MatchSettings()))


@dataclass
class PairMatch:
    """The verified matches of two images a and b.

    Attributes
    ----------
    pairs : ndarray
        (m, 2) int64 point indices (index in a, index in b) of the verified matches.
    G : ndarray or None
        (3, 3) pixel homography aGb with p_a ~ aGb p_b, or None when no model was found.
    num_putative : int
        Descriptor matches before the geometric verification.
    rms_error_px : float
        RMS transfer error of the verified matches, pixels (nan when none); for a fundamental
        edge, the RMS distance of the matches to their epipolar lines.
    model : str
        The model that verified the pair: "homography" or "fundamental" (then G is the
        homography fitted to the inliers, a local planar approximation).
    fundamental : ndarray or None
        (3, 3) aFb with p_a^T aFb p_b = 0 (pixels) for a fundamental edge, else None.
    """

    pairs: np.ndarray
    G: np.ndarray | None
    num_putative: int
    rms_error_px: float = float("nan")
    model: str = "homography"
    fundamental: np.ndarray | None = None

    @property
    def num_matches(self) -> int:
        return len(self.pairs)

    def is_edge(self, min_matches: int) -> bool:
        return self.G is not None and self.num_matches >= min_matches


def pair_seed(name_a: str, name_b: str, seed: int = 0) -> int:
    """A RANSAC seed that depends only on the two names (order-free) and a base seed."""
    key = "\0".join(sorted((name_a, name_b)))
    return (zlib.crc32(key.encode()) ^ (seed * 2654435761)) & 0xFFFFFFFF


def match_descriptors(
    desc_a: np.ndarray, desc_b: np.ndarray, ratio: float = 0.8, mutual: bool = True
) -> np.ndarray:
    """Putative matches by descriptor distance (Euclidean).

    Parameters
    ----------
    desc_a, desc_b : ndarray
        (n_a, d) and (n_b, d) float32 descriptors.
    ratio : float
        Lowe's ratio test threshold (1 disables it).
    mutual : bool
        Keep only pairs that are each other's nearest neighbour.

    Returns
    -------
    ndarray
        (m, 2) int64 index pairs (i in a, j in b), sorted by i.
    """
    if len(desc_a) < 2 or len(desc_b) < 2:
        return np.zeros((0, 2), np.int64)
    da = np.ascontiguousarray(desc_a, np.float32)
    db = np.ascontiguousarray(desc_b, np.float32)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    knn = bf.knnMatch(da, db, k=2)
    ab = np.array([[m[0].trainIdx, m[0].distance, m[1].distance] for m in knn])
    keep = ab[:, 1] < ratio * ab[:, 2]
    i = np.nonzero(keep)[0]
    j = ab[keep, 0].astype(np.int64)
    if mutual and len(i):
        back = bf.match(db, da)
        ba = np.empty(len(db), np.int64)
        for m in back:
            ba[m.queryIdx] = m.trainIdx
        ok = ba[j] == i
        i, j = i[ok], j[ok]
    return np.column_stack([i, j]).astype(np.int64)


def match_descriptors_by_node(
    desc_a: np.ndarray,
    nodes_a: np.ndarray,
    desc_b: np.ndarray,
    nodes_b: np.ndarray,
    ratio: float = 0.8,
    mutual: bool = True,
) -> np.ndarray:
    """Putative matches among descriptors of the same vocabulary node (DBoW2's direct index).

    The nearest and second nearest neighbours of a descriptor are sought among the other
    image's descriptors of its node only (a node at some level of a vocabulary tree,
    :meth:`vmserv.memory.image_index.VocabularyTreeIndex.nodes`), a few instead of all; a lone
    candidate passes the ratio test. Written with NumPy rather than with OpenCV's matchers,
    which compute every distance even under a mask.

    Parameters
    ----------
    desc_a, desc_b : ndarray
        (n_a, d) and (n_b, d) descriptors.
    nodes_a, nodes_b : ndarray
        (n_a,) and (n_b,) integer node of each descriptor.
    ratio : float
        Lowe's ratio test threshold among the node's candidates (1 disables it).
    mutual : bool
        Keep only pairs that are each other's nearest neighbour within their node.

    Returns
    -------
    ndarray
        (m, 2) int64 index pairs (i in a, j in b), sorted by i.
    """
    da = np.ascontiguousarray(desc_a, np.float32)
    db = np.ascontiguousarray(desc_b, np.float32)
    na = np.asarray(nodes_a, np.int64).ravel()
    nb = np.asarray(nodes_b, np.int64).ravel()
    if len(na) != len(da) or len(nb) != len(db) or da.ndim != 2 or db.ndim != 2:
        raise ValueError(
            f"node matching: one node a descriptor, got {len(na)} nodes for {da.shape} and "
            f"{len(nb)} for {db.shape} descriptors"
        )
    none = np.zeros((0, 2), np.int64)
    if len(da) == 0 or len(db) == 0:
        return none
    if da.shape[1] != db.shape[1]:
        raise ValueError(f"node matching: descriptors of {da.shape[1]} and {db.shape[1]} columns")
    # Every (i, j) of a shared node, grouped by i: b's descriptors sorted by node, ranges per i.
    order = np.argsort(nb, kind="stable")
    lo = np.searchsorted(nb[order], na, "left")
    count = np.searchsorted(nb[order], na, "right") - lo
    total = int(count.sum())
    if total == 0:
        return none
    i = np.repeat(np.arange(len(na)), count)
    j = order[np.repeat(lo - (np.cumsum(count) - count), count) + np.arange(total)]
    diff = da[i] - db[j]
    d2 = np.einsum("ij,ij->i", diff, diff)
    # Nearest and second nearest of each i: sorted by (i, distance), the first two of a group.
    by_a = np.lexsort((j, d2, i))
    i_s, j_s, d_s = i[by_a], j[by_a], d2[by_a]
    head = np.flatnonzero(np.r_[True, i_s[1:] != i_s[:-1]])
    second = np.full(len(head), np.inf)
    has_second = (head + 1 < total) & (i_s[np.minimum(head + 1, total - 1)] == i_s[head])
    second[has_second] = d_s[head[has_second] + 1]
    keep = d_s[head] < ratio * ratio * second
    a, b = i_s[head][keep], j_s[head][keep]
    if mutual and len(a):
        by_b = np.lexsort((i, d2, j))
        j_b = j[by_b]
        first_b = np.r_[True, j_b[1:] != j_b[:-1]]
        back = np.full(len(db), -1, np.int64)
        back[j_b[first_b]] = i[by_b][first_b]
        ok = back[b] == a
        a, b = a[ok], b[ok]
    return np.column_stack([a, b]).astype(np.int64)


def verify_matches(
    points_a: np.ndarray,
    points_b: np.ndarray,
    pairs: np.ndarray,
    settings: MatchSettings,
    seed: int = 0,
    *,
    fundamental: bool = True,
    camera: dict | None = None,
) -> PairMatch:
    """Keep the putative matches consistent with the pair's geometry: a homography
    p_a ~ aGb p_b, or a fundamental matrix p_a^T aFb p_b = 0 where GRIC prefers it
    (``vmserv.memory.two_view_geometry``; a planar pair keeps its homography verification).

    Parameters
    ----------
    points_a, points_b : ndarray
        (n_a, 2) and (n_b, 2) pixel coordinates (u, v) of the two images' points.
    pairs : ndarray
        (m, 2) putative index pairs (i in a, j in b).
    settings : MatchSettings
    seed : int
        RANSAC seed.
    fundamental : bool
        Also fit a fundamental matrix and select the model by GRIC (False: the homography
        verification alone).
    camera : dict, optional
        The intrinsics of both images (``px``, ``py``, ``u0``, ``v0``): a fundamental matrix
        must then also reconstruct its points in front of both cameras
        (:func:`vmserv.memory.two_view_geometry.select_model`).

    Returns
    -------
    PairMatch
        ``model`` "homography" (the result of the homography verification) or "fundamental"
        (the matches within ``threshold_px`` of their epipolar lines in both images, ``G`` the
        homography fitted to them by least squares); empty when neither model has
        ``settings.min_matches`` inliers.
    """
    hm = _verify_homography(points_a, points_b, pairs, settings, seed)
    if not fundamental:
        return hm
    K = None if camera is None else camera_matrix(camera)
    return _select_pair_model(hm, points_a, points_b, pairs, settings, seed, K)


def _select_pair_model(
    hm: PairMatch,
    points_a: np.ndarray,
    points_b: np.ndarray,
    pairs: np.ndarray,
    settings: MatchSettings,
    seed: int,
    K: np.ndarray | None = None,
) -> PairMatch:
    """The homography verification ``hm``, or the fundamental-matrix one when GRIC prefers it."""
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    n = len(pairs)
    if n < max(8, settings.min_matches):
        return hm
    pa = points_a[pairs[:, 0]]
    pb = points_b[pairs[:, 1]]
    fit = fit_fundamental(
        pa, pb, settings.threshold_px, max_iterations=settings.max_iterations, seed=seed
    )
    if fit is None or fit.inliers.sum() < settings.min_matches:
        return hm
    key = pairs[:, 0] * (int(pairs[:, 1].max()) + 1) + pairs[:, 1]
    hkey = hm.pairs[:, 0] * (int(pairs[:, 1].max()) + 1) + hm.pairs[:, 1]
    h_inliers = np.isin(key, hkey) if hm.G is not None else np.zeros(n, bool)
    choice = select_model(pa, pb, hm.G, h_inliers, fit, settings.threshold_px, K=K)
    if choice.model != FUNDAMENTAL:
        return hm
    inl = choice.fundamental_inliers
    G = None
    try:  # the best planar approximation of the edge, a local warp for guided matching
        G = np.asarray(homography_dlt(pb[inl], pa[inl]), np.float64)
    except ValueError:
        G = hm.G
    if G is None or not is_usable_homography(G):
        return hm
    rms = float(np.sqrt(np.mean(epipolar_distances(fit.F, pa[inl], pb[inl]) ** 2)))
    return PairMatch(pairs[inl], G / np.linalg.norm(G), n, rms, FUNDAMENTAL, fit.F.copy())


def _verify_homography(
    points_a: np.ndarray,
    points_b: np.ndarray,
    pairs: np.ndarray,
    settings: MatchSettings,
    seed: int = 0,
) -> PairMatch:
    """Keep the putative matches consistent with one homography p_a ~ aGb p_b.

    Parameters
    ----------
    points_a, points_b : ndarray
        (n_a, 2) and (n_b, 2) pixel coordinates (u, v) of the two images' points.
    pairs : ndarray
        (m, 2) putative index pairs (i in a, j in b).
    settings : MatchSettings
    seed : int
        RANSAC seed.

    Returns
    -------
    PairMatch
        With G from :func:`vmserv.memory.homography_estimation.estimate_homography` (refit by
        least squares on the inliers, or refined to the exact fit with ``settings.refine``);
        empty when it finds fewer than ``settings.min_matches`` inliers.
    """
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    n = len(pairs)
    empty = PairMatch(np.zeros((0, 2), np.int64), None, n)
    if n < max(4, settings.min_matches):
        return empty
    fit = estimate_homography(
        points_a[pairs[:, 0]], points_b[pairs[:, 1]], settings.homography_settings(), seed
    )
    if fit is None:
        return empty
    return PairMatch(pairs[fit.inliers], fit.G, n, fit.rms_error_px)


def match_features(
    a: Features,
    b: Features,
    settings: MatchSettings | None = None,
    seed: int = 0,
    *,
    fundamental: bool = True,
    camera: dict | None = None,
) -> PairMatch:
    """Descriptor matching then geometric verification of two images' features (a to b); with
    ``fundamental`` False, by a homography alone; ``camera``: the intrinsics of both, for the
    cheirality test of a fundamental matrix (see :func:`verify_matches`)."""
    s = settings or MatchSettings()
    putative = match_descriptors(a.descriptors, b.descriptors, s.ratio, s.mutual)
    return verify_matches(
        a.points, b.points, putative, s, seed, fundamental=fundamental, camera=camera
    )


@functools.lru_cache(maxsize=8)
def _overlap_grid(width: int, height: int, step: int) -> np.ndarray:
    """(3, n) homogeneous pixels of a's grid in :func:`homography_overlap` (read-only, kept)."""
    u, v = np.meshgrid(np.arange(step / 2, width, step), np.arange(step / 2, height, step))
    pa = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    pa.flags.writeable = False
    return pa


def homography_overlap(G: np.ndarray, width: int, height: int, step: int = 16) -> float:
    """Fraction of image a seen by image b, by the homography p_a ~ aGb p_b.

    A grid of pixels of a (every ``step`` pixels) is mapped to b by aGb^-1; the fraction that
    falls inside b's width x height frame (in front) is returned.
    """
    pb = np.linalg.solve(G, _overlap_grid(int(width), int(height), int(step)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ub, vb = pb[0] / pb[2], pb[1] / pb[2]
    inside = (ub >= 0) & (ub < width) & (vb >= 0) & (vb < height)
    return float(np.mean(inside))


def build_graph(names: list[str], edges: dict[tuple[str, str], int]) -> nx.Graph:
    """The base graph: a node per image, an edge per verified pair, weight 1 / #matches.

    Parameters
    ----------
    names : list of str
        Image names (nodes).
    edges : dict
        ``{(name_a, name_b): num_matches}`` of the pairs that are edges.
    """
    g = nx.Graph()
    g.add_nodes_from(names)
    for (a, b), m in edges.items():
        g.add_edge(a, b, weight=1.0 / m, matches=int(m))
    return g
