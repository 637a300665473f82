"""The calibrated relative pose of two views (``relative_pose``): the essential matrix
(OpenCV's five-point ``findEssentialMat`` in RANSAC, then ``recoverPose`` with its cheirality
check), refined on all its inliers by ``refine_relative_pose``, with a parallax check that
reports a pure rotation or a too-short baseline instead of a meaningless translation."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vmserv.memory.point_pairs import camera_matrix, check_point_pairs, homogeneous, normalized

__all__ = [
    "RelativePose",
    "essential_from_fundamental",
    "refine_relative_pose",
    "relative_pose",
    "rotation_compensated_parallax",
    "sampson_residuals_essential",
]


def essential_from_fundamental(F: np.ndarray, K: np.ndarray) -> np.ndarray:
    """aEb = K^T aFb K, projected on the essential manifold (two equal singular values, one
    zero), unit Frobenius norm: m_a^T aEb m_b = 0 for normalized coordinates m."""
    E = K.T @ np.asarray(F, np.float64) @ K
    U, _, Vt = np.linalg.svd(E)
    E = U @ np.diag([1.0, 1.0, 0.0]) @ Vt
    return E / np.linalg.norm(E)


@dataclass
class RelativePose:
    """The calibrated relative pose of two views from their essential matrix.

    Attributes
    ----------
    bMa : ndarray
        (4, 4) pose of view a's camera frame in view b's camera frame; its translation is a
        unit vector (the scale is unknown). When ``degenerate`` by too little parallax, the
        rotation alone (translation zero: no direction can be told).
    inliers : ndarray
        (n,) bool: RANSAC inliers of E that pass the cheirality check (in front of both).
    median_parallax_deg : float
        Median over the inliers of the angle between the two rays of a point once the
        rotation is compensated (zero for a pure rotation).
    degenerate : bool
        Too few inliers or too little parallax for a translation direction.
    status : str
        "ok" or a sentence saying why the pose is degenerate.
    """

    bMa: np.ndarray
    inliers: np.ndarray
    median_parallax_deg: float
    degenerate: bool
    status: str


def rotation_compensated_parallax(R: np.ndarray, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """(n,) angles (radians) between the ray of b and the rotated ray of a (bRa m_a): the
    parallax a translation creates, zero for a pure rotation."""
    ra = homogeneous(xa) @ R.T
    rb = homogeneous(xb)
    ra /= np.linalg.norm(ra, axis=1, keepdims=True)
    rb /= np.linalg.norm(rb, axis=1, keepdims=True)
    return np.arccos(np.clip(np.sum(ra * rb, axis=1), -1.0, 1.0))


def sampson_residuals_essential(
    R: np.ndarray, t: np.ndarray, xa: np.ndarray, xb: np.ndarray
) -> np.ndarray:
    """(n,) signed Sampson residuals (normalized units) of m_b^T [t]x R m_a = 0."""
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    E = tx @ R
    ha, hb = homogeneous(xa), homogeneous(xb)
    Ea = ha @ E.T
    Eb = hb @ E
    num = np.sum(hb * Ea, axis=1)
    den = np.sqrt(Ea[:, 0] ** 2 + Ea[:, 1] ** 2 + Eb[:, 0] ** 2 + Eb[:, 1] ** 2)
    return num / np.maximum(den, 1e-15)


def refine_relative_pose(
    R: np.ndarray, t: np.ndarray, xa: np.ndarray, xb: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """bRa, unit bta minimizing the Sampson errors of inlier matches (normalized coordinates
    m_a, m_b), from an initial pose: scipy's least squares (a robust Cauchy loss whose scale is
    the residuals' robust standard deviation, 1.4826 MAD, estimated twice) on a
    rotation increment and two tangent directions of the unit translation. The five-point
    RANSAC's model is fitted to five points only; this uses them all."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    t0 = np.ravel(t) / np.linalg.norm(t)
    e1 = np.cross(t0, [1.0, 0.0, 0.0] if abs(t0[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(t0, e1)

    def unpack(q):
        Rq = R @ Rotation.from_rotvec(q[:3]).as_matrix()
        tq = t0 + q[3] * e1 + q[4] * e2
        return Rq, tq / np.linalg.norm(tq)

    def residuals(q):
        return sampson_residuals_essential(*unpack(q), xa, xb)

    q = np.zeros(5)
    for _ in range(2):  # the noise scale from the residuals, then again from the refined ones
        scale = 1.4826 * float(np.median(np.abs(residuals(q)))) + 1e-9
        sol = least_squares(residuals, q, loss="cauchy", f_scale=scale, method="trf")
        if not (sol.success and np.all(np.isfinite(sol.x))):
            break
        q = sol.x
    return unpack(q)


def _rotation_only(
    xa: np.ndarray, xb: np.ndarray, threshold: float, min_parallax_deg: float
) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(bRa, median parallax, inliers) when a rotation alone explains the matches (normalized
    coordinates) within ``min_parallax_deg``; else None. The rotation is the one nearest to a
    RANSAC homography m_b ~ H m_a (for a pure rotation, H = bRa up to scale): E is undefined
    there, and its RANSAC would return an arbitrary translation."""
    try:
        H, mask = cv2.findHomography(xa, xb, cv2.RANSAC, threshold)
    except cv2.error:
        return None
    if H is None or not np.all(np.isfinite(H)):
        return None
    U, _, Vt = np.linalg.svd(H)
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    inl = mask.ravel() > 0
    if inl.sum() < 0.5 * len(xa):
        return None
    par = np.degrees(rotation_compensated_parallax(R, xa[inl], xb[inl]))
    med = float(np.median(par))
    return (R, med, inl) if med < min_parallax_deg else None


def relative_pose(
    pa: np.ndarray,
    pb: np.ndarray,
    camera: dict,
    *,
    threshold_px: float = 1.0,
    min_inliers: int = 12,
    min_parallax_deg: float = 1.0,
    seed: int = 0,
) -> RelativePose:
    """bMa of two calibrated views from matched pixels (OpenCV's five-point RANSAC essential
    matrix, then ``recoverPose``'s cheirality check), with the degeneracy checks.

    The steps: too few matches; a rotation alone explains them (:func:`_rotation_only`); the
    essential matrix and its pose (:func:`_essential_pose`), refined on its inliers
    (:func:`refine_relative_pose`); too few inliers or too little parallax
    (:func:`_checked_pose`).

    Parameters
    ----------
    pa, pb : ndarray
        (n, 2) pixel coordinates of the matches in views a and b.
    camera : dict
        The intrinsics (``px``, ``py``, ``u0``, ``v0``) of both views.
    threshold_px : float
        RANSAC threshold (pixels, on the epipolar distance).
    min_inliers : int
        Fewer inliers in front of both cameras: degenerate.
    min_parallax_deg : float
        A median rotation-compensated parallax below it: degenerate (pure rotation or too
        short a baseline).
    seed : int
        RANSAC seed (``cv2.setRNGSeed``).
    """
    pa, pb = check_point_pairs(pa, pb, "relative_pose")
    K = camera_matrix(camera)
    n = len(pa)
    if n < max(5, min_inliers):
        return _no_pose(n, f"too few matches ({n} < {max(5, min_inliers)})")
    cv2.setRNGSeed(int(seed) & 0x7FFFFFFF)
    xa, xb = normalized(pa, K), normalized(pb, K)
    rotation = _rotation_only(xa, xb, threshold_px / K[0, 0], min_parallax_deg)
    if rotation is not None:
        return _pure_rotation(*rotation, min_parallax_deg)
    pose = _essential_pose(pa, pb, K, threshold_px)
    if isinstance(pose, RelativePose):
        return pose
    R, t, inl = pose
    if inl.sum() >= 5:
        R, t = refine_relative_pose(R, t.ravel(), xa[inl], xb[inl])
    return _checked_pose(R, t, inl, pa, pb, K, min_inliers, min_parallax_deg)


def _no_pose(n: int, status: str) -> RelativePose:
    """A degenerate pose of n matches without any rotation or inlier."""
    return RelativePose(np.full((4, 4), np.nan), np.zeros(n, bool), float("nan"), True, status)


def _pure_rotation(
    R: np.ndarray, median_deg: float, inliers: np.ndarray, min_parallax_deg: float
) -> RelativePose:
    """The degenerate pose of a rotation alone (no translation direction can be told)."""
    bMa = np.eye(4)
    bMa[:3, :3] = R
    return RelativePose(
        bMa, inliers, median_deg, True,
        f"too little parallax (median {median_deg:.2f} deg < {min_parallax_deg:g} deg once the "
        "rotation is compensated): a pure rotation or too short a baseline for a "
        "translation direction",
    )  # fmt: skip


def _essential_pose(
    pa: np.ndarray, pb: np.ndarray, K: np.ndarray, threshold_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | RelativePose:
    """(bRa, bta, inliers in front of both cameras) of the five-point RANSAC essential matrix
    and ``recoverPose``; a degenerate :class:`RelativePose` when there is none."""
    n = len(pa)
    try:
        E, mask = cv2.findEssentialMat(pa, pb, K, cv2.RANSAC, 0.999, float(threshold_px))
    except cv2.error as exc:
        return _no_pose(n, f"no essential matrix ({exc})")
    if E is None or E.shape[0] < 3:
        return _no_pose(n, "no essential matrix found")
    E = E[:3]  # several solutions may be stacked: RANSAC's best comes first
    mask = mask.ravel().astype(np.uint8)
    try:
        _, R, t, mask_pose = cv2.recoverPose(E, pa, pb, K, mask=mask.copy())
    except cv2.error as exc:
        return _no_pose(n, f"no pose from E ({exc})")
    if not (np.all(np.isfinite(R)) and np.isfinite(np.linalg.norm(t)) and np.linalg.norm(t) > 0):
        return _no_pose(n, "no pose from E (a zero translation)")
    return R, t, mask_pose.ravel() > 0


def _checked_pose(
    R: np.ndarray,
    t: np.ndarray,
    inl: np.ndarray,
    pa: np.ndarray,
    pb: np.ndarray,
    K: np.ndarray,
    min_inliers: int,
    min_parallax_deg: float,
) -> RelativePose:
    """The pose (R, unit t) with its checks: enough inliers, enough parallax."""
    bMa = np.eye(4)
    bMa[:3, :3] = R
    bMa[:3, 3] = np.ravel(t) / np.linalg.norm(t)
    if inl.sum() < min_inliers:
        return RelativePose(
            bMa, inl, float("nan"), True,
            f"too few matches in front of both cameras ({int(inl.sum())} < {min_inliers})",
        )  # fmt: skip
    par = np.degrees(
        rotation_compensated_parallax(R, normalized(pa[inl], K), normalized(pb[inl], K))
    )
    med = float(np.median(par))
    if med < min_parallax_deg:
        return RelativePose(
            bMa, inl, med, True,
            f"too little parallax (median {med:.2f} deg < {min_parallax_deg:g} deg): a pure "
            "rotation or too short a baseline for a translation direction",
        )  # fmt: skip
    return RelativePose(bMa, inl, med, False, "ok")
