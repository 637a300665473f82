"""Two-view geometry beyond a homography: the fundamental and essential matrices, model selection.

A pair of images of a planar scene is related by a homography; a pair of a scene in depth only by
the epipolar constraint p_a^T aFb p_b = 0. The memory verifies a pair with both and keeps the
model that fits by Torr's Geometric Robust Information Criterion (GRIC, "An assessment of
information criteria for motion model selection", CVPR 1997):

    GRIC = sum_i rho(e_i^2 / sigma^2) + lambda1 d n + lambda2 k,
    rho(x) = min(x, lambda3 (r - d)),  r = 4, lambda1 = log r, lambda2 = log(r n), lambda3 = 2,

with e_i the distance of correspondence i to the model's variety in the 4D space of (p_a, p_b)
(d = 2, k = 8 for a homography; d = 3, k = 7 for a fundamental matrix). A fundamental matrix
fits a planar pair as well as a homography does (the planar pair is its degenerate case), so
GRIC's penalty on the model's dimension chooses the homography there; it chooses the
fundamental matrix only when points off the dominant plane leave residuals the homography
cannot explain. The degenerate cases of the epipolar geometry, a pure rotation and a baseline
too short for the points' depths, are those where one homography explains every match: they
select the homography too. A fundamental matrix must also explain enough matches the homography
does not (``MIN_OFF_PLANE``, ``OFF_PLANE_FRACTION``): on a planar pair it is degenerate, a family
of them fits the plane and one of them passes through a few wrong matches. GRIC is evaluated
on the matches at least one of the two models explains (the union of the two inlier sets): on
the others, both models' costs saturate and the criterion would reward the larger model for
outliers.

The noise sigma is measured on the pair itself, from the homography's inlier residuals
(``noise_sigma``): a fixed sigma larger than the real noise would hide the parallax of points off
the plane (their homography residuals would look like noise).

The calibrated two-view pose from the essential matrix is :mod:`vmserv.memory.relative_pose`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vmserv.memory.point_pairs import check_point_pairs, homogeneous, normalized

#: Inlier threshold over sigma: sqrt of the 95 % quantile of a 2-dof chi-square.
THRESHOLD_OVER_SIGMA = float(np.sqrt(5.991))

HOMOGRAPHY = "homography"
FUNDAMENTAL = "fundamental"


def homography_errors(G: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(n,) squared 4D distances of correspondences to a homography p_a ~ G p_b, pixels^2.

    The symmetric transfer error halved: for a correspondence (p_a, p_b) with noise in both
    images, (|p_a - G p_b|^2 + |p_b - G^-1 p_a|^2) / 4 approximates the squared distance to
    the homography's 2D variety in (p_a, p_b) space. Points mapped to infinity get +inf.
    """
    G = np.asarray(G, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        qa = homogeneous(pb) @ G.T
        da = np.sum((qa[:, :2] / qa[:, 2:] - pa) ** 2, axis=1)
        qb = homogeneous(pa) @ np.linalg.inv(G).T
        db = np.sum((qb[:, :2] / qb[:, 2:] - pb) ** 2, axis=1)
    e2 = (da + db) / 4.0
    e2[~np.isfinite(e2)] = np.inf
    return e2


def sampson_errors(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(n,) Sampson distances squared (pixels^2) of correspondences to p_a^T F p_b = 0: the
    first-order squared distance to the epipolar variety in (p_a, p_b) space."""
    ha, hb = homogeneous(pa), homogeneous(pb)
    Fb = hb @ F.T  # epipolar lines in a
    Fa = ha @ F  # epipolar lines in b
    num = np.sum(ha * Fb, axis=1) ** 2
    den = Fb[:, 0] ** 2 + Fb[:, 1] ** 2 + Fa[:, 0] ** 2 + Fa[:, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        e2 = num / den
    e2[~np.isfinite(e2)] = np.inf
    return e2


def epipolar_distances(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(n,) larger of the two point-to-epipolar-line distances (pixels) of p_a^T F p_b = 0."""
    ha, hb = homogeneous(pa), homogeneous(pb)
    Fb = hb @ F.T
    Fa = ha @ F
    alg = np.abs(np.sum(ha * Fb, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        da = alg / np.hypot(Fb[:, 0], Fb[:, 1])
        db = alg / np.hypot(Fa[:, 0], Fa[:, 1])
    d = np.maximum(da, db)
    d[~np.isfinite(d)] = np.inf
    return d


def gric(e2: np.ndarray, sigma: float, model: str) -> float:
    """Torr's GRIC of a model over correspondences with squared 4D errors ``e2`` (pixels^2).

    Parameters
    ----------
    e2 : ndarray
        (n,) squared distances to the model's variety (``homography_errors`` or
        ``sampson_errors``).
    sigma : float
        Noise standard deviation of an image coordinate, pixels.
    model : str
        "homography" (d = 2, k = 8) or "fundamental" (d = 3, k = 7).
    """
    if model == HOMOGRAPHY:
        d, k = 2, 8
    elif model == FUNDAMENTAL:
        d, k = 3, 7
    else:
        raise ValueError(f"gric: model must be 'homography' or 'fundamental', got {model!r}")
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"gric: sigma must be a positive number, got {sigma}")
    e2 = np.asarray(e2, np.float64).ravel()
    n = len(e2)
    r = 4.0
    rho = np.minimum(e2 / sigma**2, 2.0 * (r - d))
    return float(np.sum(rho) + np.log(r) * d * n + np.log(r * max(n, 1)) * k)


@dataclass
class FundamentalFit:
    """A robustly fitted fundamental matrix.

    Attributes
    ----------
    F : ndarray
        (3, 3) aFb, p_a^T aFb p_b = 0 (pixels), unit Frobenius norm.
    inliers : ndarray
        (n,) bool, epipolar distance (both images) within the threshold.
    rms_error_px : float
        RMS epipolar distance of the inliers, pixels.
    """

    F: np.ndarray
    inliers: np.ndarray
    rms_error_px: float


def fit_fundamental(
    pa: np.ndarray,
    pb: np.ndarray,
    threshold_px: float,
    *,
    max_iterations: int = 2000,
    seed: int = 0,
) -> FundamentalFit | None:
    """RANSAC fundamental matrix (OpenCV's 7-point ``FM_RANSAC``) refined by the normalized
    8-point algorithm over its inliers (kept only if it loses none); None when no model with
    at least 8 inliers is found. Repeatable for a given seed (``cv2.setRNGSeed``)."""
    pa, pb = check_point_pairs(pa, pb, "fit_fundamental")
    if len(pa) < 8:
        return None
    cv2.setRNGSeed(int(seed) & 0x7FFFFFFF)
    try:
        F, _ = cv2.findFundamentalMat(
            pb, pa, cv2.FM_RANSAC, float(threshold_px), 0.999, int(max_iterations)
        )
    except cv2.error:
        return None
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None
    F = F / np.linalg.norm(F)
    inl = epipolar_distances(F, pa, pb) <= threshold_px
    if inl.sum() >= 8:
        try:
            F8, _ = cv2.findFundamentalMat(pb[inl], pa[inl], cv2.FM_8POINT)
        except cv2.error:
            F8 = None
        if F8 is not None and F8.shape == (3, 3) and np.all(np.isfinite(F8)):
            F8 = F8 / np.linalg.norm(F8)
            inl8 = epipolar_distances(F8, pa, pb) <= threshold_px
            if inl8.sum() >= inl.sum():
                F, inl = F8, inl8
    if inl.sum() < 8:
        return None
    d = epipolar_distances(F, pa, pb)[inl]
    return FundamentalFit(F, inl, float(np.sqrt(np.mean(d**2))))


#: Fewest matches off the homography's plane for a fundamental matrix (3 x its 8 points).
MIN_OFF_PLANE = 24

#: ... and at least this fraction of the fundamental matrix's inliers.
OFF_PLANE_FRACTION = 0.1

#: The smallest noise sigma the selection assumes, pixels (exact synthetic data has none).
MIN_SIGMA_PX = 0.1


def noise_sigma(homography_e2_inliers: np.ndarray, threshold_px: float) -> float:
    """The image noise sigma (pixels) of a pair, from its homography's inliers.

    The squared 4D distance of a correspondence to a homography has two degrees of freedom, so
    its mean is 2 sigma^2. The homography's inliers are the points of its plane on any scene
    (points off it are outliers), so this holds for planar and non-planar pairs alike; the mean
    (not a median) keeps the heavy tail of real detectors' localization errors, which would
    otherwise pass for parallax. Kept within [MIN_SIGMA_PX, threshold_px / sqrt(5.99)].
    """
    e2 = np.asarray(homography_e2_inliers, np.float64)
    e2 = e2[np.isfinite(e2)]
    top = threshold_px / THRESHOLD_OVER_SIGMA
    if len(e2) == 0:
        return top
    return float(np.clip(np.sqrt(np.mean(e2) / 2.0), MIN_SIGMA_PX, top))


@dataclass
class ModelChoice:
    """The model chosen for a pair, and the scores that chose it.

    Attributes
    ----------
    model : str
        "homography" or "fundamental".
    gric_homography, gric_fundamental : float
        The two GRIC scores over the matches either model explains (inf for a missing model).
    num_scored : int
        How many matches were scored.
    num_off_plane : int
        Inliers of the fundamental matrix that are outliers of the homography.
    fundamental_inliers : ndarray or None
        (n,) bool: the fundamental matrix's inliers that pass its degeneracy checks (the
        oriented epipolar constraint); None without a fundamental matrix.
    """

    model: str
    gric_homography: float
    gric_fundamental: float
    num_scored: int
    num_off_plane: int
    fundamental_inliers: np.ndarray | None = None


def epipolar_orientation(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(n,) signs (+1, -1, 0) of (e_a x p_a) . (aFb p_b), e_a the epipole in a (e_a^T aFb = 0).

    The oriented epipolar constraint (Chum, Werner and Pajdla, "Joint orientation of epipoles",
    BMVC 2003): for every scene point in front of both cameras, e_a x p_a and aFb p_b are the
    same line with scales of one sign. A correspondence whose sign differs from that of the
    others is the image of no point in front of both cameras (a wrong match), whatever the
    calibration: the uncalibrated form of the cheirality test.
    """
    pa, pb = check_point_pairs(pa, pb, "epipolar_orientation")
    _, _, Vt = np.linalg.svd(np.asarray(F, np.float64).T)
    e_a = Vt[-1]
    ha, hb = homogeneous(pa), homogeneous(pb)
    return np.sign(np.sum(np.cross(np.broadcast_to(e_a, ha.shape), ha) * (hb @ F.T), axis=1))


def oriented_inliers(
    F: np.ndarray, pa: np.ndarray, pb: np.ndarray, inliers: np.ndarray, plane: np.ndarray
) -> np.ndarray:
    """(n,) bool: the inliers of aFb that satisfy the oriented epipolar constraint.

    The reference orientation is that of most inliers on the plane (``plane``, the
    homography's inliers: points of a real surface), else of most inliers; an inlier of the
    other orientation is no point in front of both cameras (:func:`epipolar_orientation`). On
    a planar pair, the degenerate F = [e_a]x H of a RANSAC fits the plane and the wrong matches
    that happen to lie near lines through the epipole it chose; about half of those lie on the
    far side of the epipole, and this drops them.
    """
    inliers = np.asarray(inliers, bool)
    sign = epipolar_orientation(F, pa, pb)
    ref_set = inliers & np.asarray(plane, bool)
    if not ref_set.any():
        ref_set = inliers
    ref = 1.0 if np.sum(sign[ref_set]) >= 0 else -1.0
    return inliers & (sign == ref)


#: Fewest of the plane's points (the homography's inliers) that a fundamental matrix's
#: reconstruction must put in front of both cameras: a real plane lies wholly in front.
PLANE_IN_FRONT = 0.9


def in_front_of_both(
    F: np.ndarray, K: np.ndarray, pa: np.ndarray, pb: np.ndarray, inliers: np.ndarray
) -> np.ndarray:
    """(n,) bool: the points reconstructed from aFb (with the intrinsics K of both views) that
    lie in front of both cameras, under the one of the four motions of the essential matrix
    K^T aFb K that puts most of ``inliers`` there (the cheirality test, calibrated).

    Each point is triangulated linearly (OpenCV's ``triangulatePoints``); no distance limit is
    applied (far points are kept, whatever their depth).
    """
    pa, pb = check_point_pairs(pa, pb, "in_front_of_both")
    E = K.T @ np.asarray(F, np.float64) @ K
    R1, R2, t = cv2.decomposeEssentialMat(E)
    xa, xb = normalized(pa, K), normalized(pb, K)
    Pb = np.hstack([np.eye(3), np.zeros((3, 1))])
    inliers = np.asarray(inliers, bool)
    best, best_front = -1, np.zeros(len(pa), bool)
    for R in (R1, R2):
        for T in (t.ravel(), -t.ravel()):
            # m_a^T [T]x R m_b = 0: X_a = R X_b + T, camera b at the origin
            Pa = np.hstack([R, T[:, None]])
            X = cv2.triangulatePoints(Pb, Pa, xb.T.copy(), xa.T.copy())
            with np.errstate(divide="ignore", invalid="ignore"):
                X = X[:3] / X[3]
                front = (X[2] > 0) & ((R @ X + T[:, None])[2] > 0)
            score = int(np.count_nonzero(front & inliers))
            if score > best:
                best, best_front = score, front
    return best_front


def select_model(
    pa: np.ndarray,
    pb: np.ndarray,
    G: np.ndarray | None,
    homography_inliers: np.ndarray | None,
    fit: FundamentalFit | None,
    threshold_px: float,
    min_off_plane: int = MIN_OFF_PLANE,
    K: np.ndarray | None = None,
) -> ModelChoice:
    """Choose between a homography p_a ~ G p_b and a fundamental matrix by GRIC.

    The fundamental matrix is chosen when its GRIC is lower and the matches it explains that
    the homography does not (the points off the homography's plane) number at least
    ``min_off_plane`` and 10 % of its inliers. On a planar pair the fundamental matrix is
    degenerate (a family of them fits the plane), so that one of the family also passes
    through a few wrong matches: this guard keeps such a pair a homography. Before it is
    counted, the fundamental matrix's support is cut to the matches that can be points in front
    of both cameras: the oriented epipolar constraint (:func:`oriented_inliers`, no
    calibration needed) and, given the intrinsics ``K``, the cheirality of the points
    reconstructed from it (:func:`in_front_of_both`); when that reconstruction puts more than
    a tenth of the plane's own points (the homography's inliers) behind a camera, the
    fundamental matrix is refused outright (a real plane lies wholly in front).

    Parameters
    ----------
    pa, pb : ndarray
        (n, 2) pixel coordinates of the putative matches in a and b.
    G : ndarray or None
        The verified homography aGb, or None when the homography verification failed.
    homography_inliers : ndarray or None
        (n,) bool inliers of G.
    fit : FundamentalFit or None
        The fundamental matrix fitted to the same matches.
    threshold_px : float
        The inlier threshold (it bounds the noise sigma, see ``noise_sigma``).
    min_off_plane : int
        Fewest off-plane matches for a fundamental matrix (three times the eight points of its
        linear estimate, as 12 is three times the homography's four).
    K : ndarray, optional
        (3, 3) intrinsics of both views, for the cheirality test.
    """
    pa, pb = check_point_pairs(pa, pb, "select_model")
    if fit is None:
        return ModelChoice(HOMOGRAPHY, float("nan"), float("inf"), 0, 0)
    h_inl = np.zeros(len(pa), bool) if G is None else np.asarray(homography_inliers, bool)
    f_inl = oriented_inliers(fit.F, pa, pb, fit.inliers, h_inl)
    if K is not None:
        front = in_front_of_both(fit.F, np.asarray(K, np.float64), pa, pb, f_inl)
        plane = f_inl & h_inl
        if plane.any() and np.count_nonzero(front & plane) < PLANE_IN_FRONT * plane.sum():
            # the reconstruction cuts the plane: F is one of a plane's degenerate family
            return ModelChoice(HOMOGRAPHY, float("nan"), float("inf"), 0, 0, f_inl & front)
        f_inl = f_inl & front
    off_plane = int(np.count_nonzero(f_inl & ~h_inl))
    enough = off_plane >= max(min_off_plane, OFF_PLANE_FRACTION * f_inl.sum())
    if G is None:
        model = FUNDAMENTAL if enough else HOMOGRAPHY
        return ModelChoice(model, float("inf"), float("nan"), int(f_inl.sum()), off_plane, f_inl)
    scored = f_inl | h_inl
    sigma = noise_sigma(homography_errors(G, pa[h_inl], pb[h_inl]), threshold_px)
    g_h = gric(homography_errors(G, pa[scored], pb[scored]), sigma, HOMOGRAPHY)
    g_f = gric(sampson_errors(fit.F, pa[scored], pb[scored]), sigma, FUNDAMENTAL)
    model = FUNDAMENTAL if g_f < g_h and enough else HOMOGRAPHY
    return ModelChoice(model, g_h, g_f, int(scored.sum()), off_plane, f_inl)


__all__ = [
    "FUNDAMENTAL",
    "HOMOGRAPHY",
    "MIN_OFF_PLANE",
    "PLANE_IN_FRONT",
    "MIN_SIGMA_PX",
    "OFF_PLANE_FRACTION",
    "THRESHOLD_OVER_SIGMA",
    "FundamentalFit",
    "ModelChoice",
    "epipolar_distances",
    "epipolar_orientation",
    "fit_fundamental",
    "gric",
    "homography_errors",
    "in_front_of_both",
    "noise_sigma",
    "oriented_inliers",
    "sampson_errors",
    "select_model",
]
