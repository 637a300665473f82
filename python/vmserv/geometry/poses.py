"""Rigid poses: 6-vectors ``tx ty tz tux tuy tuz`` <-> 4x4 matrices, parsing, distances.

Poses follow ViSP's notation (see DESIGN.md): ``aMb`` is the pose of frame b in frame a, a 4x4
matrix ``[R t; 0 0 0 1]``; as a 6-vector it is ``[tx, ty, tz, tux, tuy, tuz]``, the translation
in metres and the rotation as theta-u (axis times angle, radians), like ``vpPoseVector``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

__all__ = [
    "format_pose",
    "invert_pose",
    "look_down_pose",
    "parse_pose",
    "pose_distance",
    "pose_from_vector",
    "rotation_from_theta_u",
    "theta_u_from_rotation",
    "vector_from_pose",
]


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rotation_from_theta_u(theta_u: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix of a theta-u vector (Rodrigues' formula).

    Parameters
    ----------
    theta_u : (3,) array_like
        Rotation axis times angle, radians.

    Returns
    -------
    (3, 3) float64 rotation matrix.
    """
    tu = np.asarray(theta_u, dtype=float).reshape(3)
    theta = float(np.linalg.norm(tu))
    K = _skew(tu)
    if theta < 1e-8:  # series: sin(t)/t ~ 1 - t^2/6, (1 - cos t)/t^2 ~ 1/2 - t^2/24
        a, b = 1.0 - theta**2 / 6.0, 0.5 - theta**2 / 24.0
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta**2
    return np.eye(3) + a * K + b * (K @ K)


def theta_u_from_rotation(R: np.ndarray) -> np.ndarray:
    """Theta-u vector of a rotation matrix, angle in [0, pi]; exact near 0 and near pi.

    Parameters
    ----------
    R : (3, 3) array_like
        Rotation matrix.

    Returns
    -------
    (3,) float64: axis times angle (radians).
    """
    R = np.asarray(R, dtype=float).reshape(3, 3)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # 2 sin(t) u
    c = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    s = 0.5 * float(np.linalg.norm(vee))
    theta = math.atan2(s, c)
    if theta < 1e-8:
        return 0.5 * vee
    if theta < math.pi / 2:
        return theta / (2.0 * math.sin(theta)) * vee
    # Near pi, sin(t) is small: take the axis from the symmetric part, u u^T = (S - c I) / (1 - c).
    S = 0.5 * (R + R.T)
    uu = (S - c * np.eye(3)) / (1.0 - c)
    k = int(np.argmax(np.diag(uu)))
    u = uu[:, k] / math.sqrt(max(uu[k, k], 1e-300))
    if float(u @ vee) < 0.0:
        u = -u
    return theta * u


def pose_from_vector(vector: Sequence[float] | np.ndarray) -> np.ndarray:
    """4x4 pose of a 6-vector ``[tx, ty, tz, tux, tuy, tuz]`` (metres, theta-u radians).

    Returns
    -------
    (4, 4) float64 rigid transform.
    """
    p = np.asarray(vector, dtype=float).reshape(-1)
    if p.shape != (6,):
        raise ValueError(f"pose: expected 6 values [tx ty tz tux tuy tuz], got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"pose: values must be finite, got {p.tolist()}")
    M = np.eye(4)
    M[:3, :3] = rotation_from_theta_u(p[3:])
    M[:3, 3] = p[:3]
    return M


def vector_from_pose(M: np.ndarray) -> np.ndarray:
    """6-vector ``[tx, ty, tz, tux, tuy, tuz]`` of a 4x4 pose (theta-u angle in [0, pi]).

    Returns
    -------
    (6,) float64.
    """
    M = np.asarray(M, dtype=float)
    if M.shape != (4, 4):
        raise ValueError(f"pose: expected a (4, 4) matrix, got shape {M.shape}")
    return np.concatenate([M[:3, 3], theta_u_from_rotation(M[:3, :3])])


def parse_pose(text: str, name: str = "pose") -> np.ndarray:
    """Parse ``"tx ty tz tux tuy tuz"`` (spaces and/or commas; metres, radians) into a 4x4 pose.

    Raises
    ------
    ValueError
        Naming ``name``, when there are not exactly 6 finite numbers.
    """
    tokens = [t for t in re.split(r"[\s,]+", text.strip().strip("[]()")) if t]
    if len(tokens) != 6:
        raise ValueError(
            f"{name}: expected 6 numbers 'tx ty tz tux tuy tuz' (metres, theta-u radians), "
            f"got {len(tokens)} in {text!r}"
        )
    values = []
    for t in tokens:
        try:
            values.append(float(t))
        except ValueError:
            raise ValueError(f"{name}: {t!r} is not a number (in {text!r})") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: values must be finite, got {text!r}")
    return pose_from_vector(values)


def format_pose(M: np.ndarray, digits: int = 6) -> str:
    """The 6-vector of a 4x4 pose as ``"tx ty tz tux tuy tuz"``, the form parse_pose() reads."""
    return " ".join(f"{v:.{digits}f}" for v in vector_from_pose(M))


def invert_pose(M: np.ndarray) -> np.ndarray:
    """``bMa`` from ``aMb`` (rigid inverse, (4, 4))."""
    M = np.asarray(M, dtype=float)
    out = np.eye(4)
    out[:3, :3] = M[:3, :3].T
    out[:3, 3] = -M[:3, :3].T @ M[:3, 3]
    return out


def look_down_pose(
    x: float,
    y: float,
    height: float,
    yaw: float = 0.0,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """``wMc`` of a camera at (x, y, height) looking down at the plane z = 0.

    With ``yaw = 0`` and no tilt, camera x = world x and camera y = world -y (the pose
    ``x y height pi 0 0``), so the image reads the plane as seen from above.

    Parameters
    ----------
    x, y, height : float
        Camera centre in the world frame (metres).
    yaw : float
        Turn about the world +z axis (radians, counter-clockwise seen from above): the image
        content then turns clockwise.
    tilt : (float, float)
        Rotations about the camera's own x and y axes applied last (radians).

    Returns
    -------
    (4, 4) float64 ``wMc``.
    """
    M = np.eye(4)
    M[:3, :3] = (
        rotation_from_theta_u([0.0, 0.0, yaw])
        @ rotation_from_theta_u([math.pi, 0.0, 0.0])
        @ rotation_from_theta_u([tilt[0], 0.0, 0.0])
        @ rotation_from_theta_u([0.0, tilt[1], 0.0])
    )
    M[:3, 3] = [x, y, height]
    return M


def pose_distance(aM: np.ndarray, bM: np.ndarray) -> tuple[float, float]:
    """Distance between two poses of the same frame.

    Returns
    -------
    (translation, rotation): the distance between the origins (metres) and the angle of the
    relative rotation (degrees, in [0, 180]).
    """
    aM, bM = np.asarray(aM, dtype=float), np.asarray(bM, dtype=float)
    dt = float(np.linalg.norm(aM[:3, 3] - bM[:3, 3]))
    dr = float(np.linalg.norm(theta_u_from_rotation(aM[:3, :3].T @ bM[:3, :3])))
    return dt, math.degrees(dr)
