"""Matched points of two views: the check of their arrays, their homogeneous and normalized
coordinates, and the intrinsics matrix K that normalizes them."""

from __future__ import annotations

import numpy as np

__all__ = ["camera_matrix", "check_point_pairs", "homogeneous", "normalized"]


def check_point_pairs(pa: np.ndarray, pb: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``pa``, ``pb`` as (n, 2) float64 arrays of finite pixel coordinates; ``ValueError``
    naming ``what`` otherwise."""
    pa = np.asarray(pa, dtype=np.float64)
    pb = np.asarray(pb, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1] != 2 or pb.shape != pa.shape:
        raise ValueError(
            f"{what}: points_a and points_b must both be (n, 2) arrays, got {pa.shape} and "
            f"{pb.shape}"
        )
    if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        raise ValueError(f"{what}: non-finite point coordinates")
    return pa, pb


def homogeneous(p: np.ndarray) -> np.ndarray:
    """(n, 3) homogeneous coordinates of (n, 2) points."""
    return np.column_stack([p, np.ones(len(p))])


def camera_matrix(camera: dict) -> np.ndarray:
    """(3, 3) K of an intrinsics mapping ``{"px", "py", "u0", "v0", ...}``."""
    for key in ("px", "py", "u0", "v0"):
        if key not in camera:
            raise ValueError(f"camera intrinsics lack '{key}'")
    return np.array(
        [
            [float(camera["px"]), 0.0, float(camera["u0"])],
            [0.0, float(camera["py"]), float(camera["v0"])],
            [0.0, 0.0, 1.0],
        ]
    )


def normalized(points_px: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(n, 2) normalized coordinates (x, y) of (n, 2) pixel coordinates (u, v)."""
    p = np.asarray(points_px, np.float64).reshape(-1, 2)
    return np.column_stack([(p[:, 0] - K[0, 2]) / K[0, 0], (p[:, 1] - K[1, 2]) / K[1, 1]])
