"""Views of the shipped 3D scene ``room`` with their simulator truth, for the geometry tests.

The base views are the scene's ``acquisition.poses`` (wMc, known exactly); the truth of a point's
depth is an independent ray cast: the pixel's ray meets each textured rectangle (the scene's
texture corners), the nearest hit in front of the camera is the point seen there.
"""

from __future__ import annotations

import functools

import numpy as np

from vmserv.geometry.camera import as_camera
from vmserv.geometry.poses import invert_pose, rotation_angle
from vmserv.memory.features import Features, extract_features
from vmserv.memory.matching import MatchSettings, match_descriptors
from vmserv.memory.point_pairs import camera_matrix
from vmserv.memory.two_view_geometry import fit_fundamental
from vmserv.sim.acquisition import AcquisitionSettings, plan_views
from vmserv.sim.scene import Scene


@functools.lru_cache(maxsize=1)
def room() -> Scene:
    return Scene.load("room")


def camera() -> dict:
    return as_camera(room().camera).to_dict()


@functools.lru_cache(maxsize=1)
def base_poses() -> tuple[np.ndarray, ...]:
    """The twelve base views' wMc, in the scene file's order."""
    sc = room()
    return tuple(v.wMc for v in plan_views(sc, AcquisitionSettings.from_dict(sc.acquisition)))


@functools.lru_cache(maxsize=64)
def _features_at(key: bytes) -> Features:
    wMc = np.frombuffer(key, np.float64).reshape(4, 4)
    return extract_features(room().render(wMc))


def features(wMc: np.ndarray) -> Features:
    """Default-settings features of the room rendered from wMc (cached)."""
    return _features_at(np.ascontiguousarray(wMc, np.float64).tobytes())


def epipolar_matches(fa: Features, fb: Features, seed: int = 0) -> np.ndarray:
    """(m, 2) descriptor matches consistent with a RANSAC fundamental matrix."""
    ms = MatchSettings()
    put = match_descriptors(fa.descriptors, fb.descriptors, ms.ratio, ms.mutual)
    fit = fit_fundamental(fa.points[put[:, 0]], fb.points[put[:, 1]], ms.threshold_px, seed=seed)
    assert fit is not None
    return put[fit.inliers]


def true_relative(wMa: np.ndarray, wMb: np.ndarray) -> np.ndarray:
    """bMa from the two world poses."""
    return invert_pose(wMb) @ wMa


def pose_errors_deg(est_bMa: np.ndarray, true_bMa: np.ndarray) -> tuple[float, float]:
    """(rotation error, translation-direction error), degrees."""
    dr = np.degrees(rotation_angle(est_bMa[:3, :3].T @ true_bMa[:3, :3]))
    ta = est_bMa[:3, 3] / np.linalg.norm(est_bMa[:3, 3])
    tb = true_bMa[:3, 3] / np.linalg.norm(true_bMa[:3, 3])
    return float(dr), float(np.degrees(np.arccos(np.clip(ta @ tb, -1.0, 1.0))))


def _ray_depths(wMc: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    K = camera_matrix(camera())
    p = np.asarray(pixels, np.float64).reshape(-1, 2)
    d_c = np.column_stack([(p[:, 0] - K[0, 2]) / K[0, 0], (p[:, 1] - K[1, 2]) / K[1, 1]])
    d_c = np.column_stack([d_c, np.ones(len(p))])  # z = 1: the ray parameter is the depth
    o, d = wMc[:3, 3], d_c @ wMc[:3, :3].T
    best = np.full(len(p), np.inf)
    for t in room().textures:
        c = np.asarray(t.corners, np.float64)
        ex, ey = c[1] - c[0], c[3] - c[0]
        n = np.cross(ex, ey)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((c[0] - o) @ n) / (d @ n)
        hit = o + lam[:, None] * d
        a = (hit - c[0]) @ ex / (ex @ ex)
        b = (hit - c[0]) @ ey / (ey @ ey)
        ok = (lam > 0) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        best = np.where(ok & (lam < best), lam, best)
    return best


def true_depths(wMc: np.ndarray, pixels: np.ndarray, margin_px: float = 2.0) -> np.ndarray:
    """(n,) true depth Z of the surface seen at each pixel; NaN where the truth is ambiguous
    (nothing hit, or a surface edge within ``margin_px``: the depth jumps there, and a corner
    detected on an occlusion edge is no 3D point)."""
    p = np.asarray(pixels, np.float64).reshape(-1, 2)
    z = _ray_depths(wMc, p)
    for du, dv in ((margin_px, 0), (-margin_px, 0), (0, margin_px), (0, -margin_px)):
        zn = _ray_depths(wMc, p + [du, dv])
        with np.errstate(invalid="ignore"):
            jump = ~np.isfinite(zn) | (np.abs(zn - z) > 0.05 * z)
        z = np.where(jump, np.nan, z)
    return np.where(np.isfinite(z), z, np.nan)
