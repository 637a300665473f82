"""Rigid poses and motions: 6-vectors, theta-u, twists, the SE(3) exponential, in ViSP notation.

Poses follow ViSP's notation (see DESIGN.md): ``aMb`` is the pose of frame b in frame a, a 4x4
matrix ``[R t; 0 0 0 1]``; as a 6-vector it is ``[tx, ty, tz, tux, tuy, tuz]``, the translation
in metres and the rotation as theta-u (axis times angle, radians), like ``vpPoseVector``. A twist
is ``[vx vy vz wx wy wz]`` expressed in the moving frame; ``se3_exp(v * dt)`` is ViSP's
``vpExponentialMap::direct(v, dt)``: a frame moved by ``v`` for ``dt`` goes from ``wMc`` to
``wMc @ se3_exp(v * dt)``.

Rotations are converted by :class:`scipy.spatial.transform.Rotation` (Shepperd's method for
matrices, series near 0 for rotation vectors, so that theta-u is exact near 0 and near pi); the
translation part of the SE(3) exponential (the SO(3) left Jacobian, which scipy does not offer)
is written here with series near 0.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "format_pose",
    "invert_pose",
    "look_down_pose",
    "parse_pose",
    "pose_distance",
    "pose_from_vector",
    "quaternion_from_rotation",
    "rotation_angle",
    "rotation_from_quaternion",
    "rotation_from_theta_u",
    "se3_exp",
    "se3_log",
    "theta_u_from_rotation",
    "vector_from_pose",
    "velocity_twist_matrix",
]


def _vector(values: Sequence[float] | np.ndarray, n: int, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: values must be finite, got {v.tolist()}")
    return v


def _matrix(values: np.ndarray, n: int, name: str) -> np.ndarray:
    m = np.asarray(values, dtype=float)
    if m.shape != (n, n):
        raise ValueError(f"{name}: expected a ({n}, {n}) matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name}: values must be finite")
    return m


def _skew(w: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) ``[w]x``, with ``[w]x @ a == cross(w, a)``."""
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
    return Rotation.from_rotvec(_vector(theta_u, 3, "theta_u")).as_matrix()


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
    return Rotation.from_matrix(_matrix(R, 3, "rotation")).as_rotvec()


def rotation_angle(R: np.ndarray) -> float:
    """Angle (radians, in [0, pi]) of a rotation matrix (3, 3), exact near 0 and near pi."""
    return float(Rotation.from_matrix(_matrix(R, 3, "rotation")).magnitude())


def rotation_from_quaternion(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``[x y z w]`` (pybullet's order; normalized)."""
    return Rotation.from_quat(_vector(q, 4, "quaternion")).as_matrix()


def quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[x y z w]`` (4,) of a rotation matrix (3, 3), with ``w >= 0``."""
    return Rotation.from_matrix(_matrix(R, 3, "rotation")).as_quat(canonical=True)


def _left_jacobian(theta_u: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian ``V = I + b [u]x + c [u]x^2`` of the theta-u vector (3,).

    ``b = (1 - cos t) / t^2`` (written as ``2 sin^2(t/2) / t^2``, without cancellation) and
    ``c = (t - sin t) / t^3`` (a series below 1e-2 rad, where the difference cancels).
    """
    theta = float(np.linalg.norm(theta_u))
    K = _skew(theta_u)
    if theta < 1e-2:
        t2 = theta * theta
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        c = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0
    else:
        h = math.sin(0.5 * theta) / (0.5 * theta)
        b = 0.5 * h * h
        c = (theta - math.sin(theta)) / theta**3
    return np.eye(3) + b * K + c * (K @ K)


def se3_exp(twist: Sequence[float] | np.ndarray) -> np.ndarray:
    """Pose (4, 4) reached from the identity by the twist (6,) ``[v, w]`` applied for unit time.

    The same as ViSP's ``vpExponentialMap::direct(twist, 1)``: rotation ``exp([w]x)``,
    translation ``V(w) v`` with ``V`` the SO(3) left Jacobian.
    """
    v = _vector(twist, 6, "twist")
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec(v[3:]).as_matrix()
    M[:3, 3] = _left_jacobian(v[3:]) @ v[:3]
    return M


def se3_log(M: np.ndarray) -> np.ndarray:
    """Twist (6,) ``v`` with ``se3_exp(v) == M`` (4, 4), rotation part of angle in [0, pi]."""
    M = _matrix(M, 4, "pose")
    u = theta_u_from_rotation(M[:3, :3])
    return np.concatenate([np.linalg.solve(_left_jacobian(u), M[:3, 3]), u])


def velocity_twist_matrix(aMb: np.ndarray) -> np.ndarray:
    """Twist transformation (6, 6) ``aVb`` of the pose ``aMb`` (ViSP's vpVelocityTwistMatrix).

    ``aVb = [[aRb, [atb]x aRb], [0, aRb]]`` maps a twist of a frame rigidly attached to b,
    expressed in b, to the twist of the same motion seen at the origin of a, expressed in a
    (as ViSP's ``cVe`` maps an end-effector twist to the camera frame).
    """
    aMb = _matrix(aMb, 4, "pose")
    R = aMb[:3, :3]
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[:3, 3:] = _skew(aMb[:3, 3]) @ R
    out[3:, 3:] = R
    return out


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
    M = _matrix(M, 4, "pose")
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
    aM, bM = _matrix(aM, 4, "pose"), _matrix(bM, 4, "pose")
    dt = float(np.linalg.norm(aM[:3, 3] - bM[:3, 3]))
    return dt, math.degrees(rotation_angle(aM[:3, :3].T @ bM[:3, :3]))
