"""The homography estimator: against a known truth with outliers, against OpenCV's least squares
+ Levenberg-Marquardt on the same inliers, repeatable under a seed, bad input refused, and on a
real photograph pair with a published ground truth against OpenCV's SIFT + RANSAC."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from vmserv.memory.features import FeatureSettings, extract_features
from vmserv.memory.homography_estimation import (
    HomographySettings,
    estimate_homography,
    refine_homography,
)
from vmserv.memory.matching import MatchSettings, match_features

CORNERS = np.array([[0, 0], [640, 0], [640, 480], [0, 480]], np.float64)


def _apply(G: np.ndarray, p: np.ndarray) -> np.ndarray:
    q = np.c_[p, np.ones(len(p))] @ G.T
    return q[:, :2] / q[:, 2:]


def _problem(seed: int, n: int = 300, outliers: float = 0.4, noise: float = 0.5):
    """Matches p_a ~ aGb p_b with noise and a fraction of random outliers: (pa, pb, G, bad)."""
    rng = np.random.default_rng(seed)
    c = CORNERS.astype(np.float32)
    G = cv2.getPerspectiveTransform(c, (c + rng.uniform(-90, 90, (4, 2))).astype(np.float32))
    pb = rng.uniform(0, [640, 480], (n, 2))
    pa = _apply(G, pb) + rng.normal(0, noise, (n, 2))
    bad = rng.random(n) < outliers
    pa[bad] = rng.uniform(0, [640, 480], (bad.sum(), 2))
    return pa, pb, G, bad


def _corner_error(G: np.ndarray, G_true: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(_apply(G, CORNERS) - _apply(G_true, CORNERS), axis=1)))


@pytest.mark.parametrize("estimator", ["msac", "magsac"])
@pytest.mark.parametrize("refine", [False, True])
def test_recovers_a_known_homography_among_outliers(estimator, refine):
    for seed in range(3):
        pa, pb, G, bad = _problem(seed)
        fit = estimate_homography(pa, pb, HomographySettings(estimator=estimator, refine=refine), 7)
        assert fit is not None
        assert not np.any(fit.inliers & bad)  # no outlier kept
        assert np.sum(fit.inliers & ~bad) >= 0.97 * np.sum(~bad)
        assert _corner_error(fit.G, G) < 0.6
        assert fit.rms_error_px < 1.0 and np.isclose(np.linalg.norm(fit.G), 1.0)


def test_refinement_is_the_least_squares_optimum_of_the_transfer_error():
    pa, pb, G, bad = _problem(4, noise=1.0)
    s = HomographySettings(refine=True)
    fit = estimate_homography(pa, pb, s, 1)
    inl = fit.inliers
    # OpenCV's least squares with its own Levenberg-Marquardt on the same inliers.
    G_cv, _ = cv2.findHomography(pb[inl], pa[inl], 0)
    assert _corner_error(fit.G, G_cv) < 0.02
    # The transfer cost is no higher than the plain DLT refit's on those inliers.
    plain = estimate_homography(pa, pb, HomographySettings(refine=False), 1)

    def cost(M):
        return np.sum((_apply(M, pb[inl]) - pa[inl]) ** 2)

    assert cost(fit.G) <= cost(plain.G) + 1e-9
    assert fit.refinements >= 1


def test_refine_homography_converges_on_exact_data_from_a_perturbed_start():
    pa, pb, G, _ = _problem(5, outliers=0.0, noise=0.0)
    start = G * (1.0 + np.random.default_rng(0).normal(0, 3e-3, (3, 3)))
    assert _corner_error(start / start[2, 2], G) > 0.5
    refined = refine_homography(start, pb, pa)
    assert _corner_error(refined / refined[2, 2], G) < 1e-6


@pytest.mark.parametrize("estimator", ["msac", "magsac"])
def test_repeatable_under_a_seed(estimator):
    pa, pb, _, _ = _problem(6, outliers=0.6)
    s = HomographySettings(estimator=estimator, refine=True)
    a, b = estimate_homography(pa, pb, s, 11), estimate_homography(pa, pb, s, 11)
    assert np.array_equal(a.G, b.G) and np.array_equal(a.inliers, b.inliers)


def test_no_model_is_none_not_an_error():
    rng = np.random.default_rng(2)
    pa, pb = rng.uniform(0, 640, (40, 2)), rng.uniform(0, 640, (40, 2))
    for est in ("msac", "magsac"):
        assert estimate_homography(pa, pb, HomographySettings(estimator=est, refine=True)) is None
    assert estimate_homography(pa[:5], pb[:5]) is None  # fewer than min_inliers


def test_bad_input_is_refused_with_its_name():
    p = np.zeros((20, 2))
    with pytest.raises(ValueError, match=r"points_a: expected an \(n, 2\) array"):
        estimate_homography(np.zeros((20, 3)), p)
    bad = p.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="points_b: the pixels must be finite"):
        estimate_homography(p, bad)
    with pytest.raises(ValueError, match="as many matches"):
        estimate_homography(p, p[:10])
    for field, value, text in [
        ("threshold_px", 0.0, "threshold_px: expected a finite number > 0.0"),
        ("estimator", "lmeds", "estimator must be one of"),
        ("min_inliers", 3, "min_inliers must be at least 4"),
        ("hypotheses", 0, "hypotheses must be at least 1"),
    ]:
        with pytest.raises(ValueError, match=text):
            HomographySettings(**{field: value})
    with pytest.raises(ValueError, match="match settings.estimator: expected one of"):
        MatchSettings(estimator="ransac")
    with pytest.raises(ValueError, match="match settings.threshold_px: expected a finite"):
        MatchSettings(threshold_px=0.0)


# --- a real pair with a published ground truth -------------------------------------------------

GRAF = Path("/usr/share/doc/opencv-doc/examples/data")


@pytest.mark.skipif(
    not (GRAF / "graf3.png").is_file(),
    reason="OpenCV's sample data absent (Debian package opencv-doc; scripts/setup.sh installs it)",
)
@pytest.mark.slow
def test_real_pair_corner_error_against_ground_truth_and_opencv():
    a = cv2.imread(str(GRAF / "graf1.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(GRAF / "graf3.png"), cv2.IMREAD_GRAYSCALE)
    fs = cv2.FileStorage(str(GRAF / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    bHa = fs.getNode("H13").mat()  # graf1 -> graf3
    h, w = a.shape
    c = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)

    def error(aGb):
        return float(
            np.mean(np.linalg.norm(_apply(np.linalg.inv(aGb), c) - _apply(bHa, c), axis=1))
        )

    feats = FeatureSettings(detector="dog", max_points=4000)
    fa, fb = extract_features(a, feats), extract_features(b, feats)
    # a planar scene (a painted wall): the homography verification alone
    settings = MatchSettings(refine=True)
    ours = [match_features(fa, fb, settings, seed, fundamental=False) for seed in range(4)]
    # OpenCV's own pipeline: SIFT, ratio 0.75, RANSAC 3 px.
    cv2.setRNGSeed(0)
    sift = cv2.SIFT_create()
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    good = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
            if m.distance < 0.75 * n.distance]  # fmt: skip
    pa = np.float32([ka[m.queryIdx].pt for m in good])
    pb = np.float32([kb[m.trainIdx].pt for m in good])
    G_cv, _ = cv2.findHomography(pb, pa, cv2.RANSAC, 3.0)
    mean = np.mean([error(m.G) for m in ours])
    assert min(m.num_matches for m in ours) >= 200
    assert mean <= 1.5
    assert mean <= error(G_cv)
