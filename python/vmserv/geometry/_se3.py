"""Private rigid-motion helpers for the robots (4x4 poses, theta-u, twists), in ViSP's notation.

``aMb`` is the pose of frame b in frame a. A twist is ``[vx vy vz wx wy wz]`` expressed in the
moving frame; ``se3_exp(v * dt)`` is ViSP's ``vpExponentialMap::direct(v, dt)``, so that a frame
moved by the twist ``v`` for ``dt`` goes from ``wMc`` to ``wMc @ se3_exp(v * dt)``.
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-9


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) matrix ``[w]x`` with ``[w]x @ a == cross(w, a)``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(u: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the theta-u vector ``u`` (3,) (Rodrigues)."""
    theta = float(np.linalg.norm(u))
    k = skew(u)
    if theta < _SMALL:
        return np.eye(3) + k
    return np.eye(3) + (np.sin(theta) / theta) * k + ((1.0 - np.cos(theta)) / theta**2) * (k @ k)


def so3_log(r: np.ndarray) -> np.ndarray:
    """Theta-u vector (3,) of the rotation matrix ``r`` (3, 3), theta in [0, pi]."""
    cos_t = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos_t))
    axis_sin = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    if theta < 1e-6:
        return axis_sin
    if np.pi - theta > 1e-4:
        return axis_sin * (theta / np.sin(theta))
    # Near pi: r ~ 2 a a^T - I; take the axis from the largest diagonal term, sign from axis_sin.
    s = (r + np.eye(3)) / 2.0
    i = int(np.argmax(np.diag(s)))
    axis = s[:, i] / np.sqrt(max(s[i, i], _SMALL))
    axis /= np.linalg.norm(axis)
    if axis @ axis_sin < 0.0:
        axis = -axis
    return axis * theta


def _left_jacobian(u: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian V(u) = sinc I + (1 - cos)/theta^2 [u]x + (theta - sin)/theta^3 u u^T."""
    theta = float(np.linalg.norm(u))
    if theta < 1e-6:
        return np.eye(3) + 0.5 * skew(u)
    s, c = np.sin(theta), np.cos(theta)
    return (
        (s / theta) * np.eye(3)
        + ((1.0 - c) / theta**2) * skew(u)
        + ((theta - s) / theta**3) * np.outer(u, u)
    )


def se3_exp(v: np.ndarray) -> np.ndarray:
    """Pose (4, 4) reached by the twist ``v`` (6,) applied for unit time (vpExponentialMap)."""
    v = np.asarray(v, dtype=float)
    m = np.eye(4)
    m[:3, :3] = so3_exp(v[3:])
    m[:3, 3] = _left_jacobian(v[3:]) @ v[:3]
    return m


def se3_log(m: np.ndarray) -> np.ndarray:
    """Twist (6,) ``v`` with ``se3_exp(v) == m`` (rotation angle below pi)."""
    u = so3_log(m[:3, :3])
    t = np.linalg.solve(_left_jacobian(u), m[:3, 3])
    return np.concatenate([t, u])


def inverse(m: np.ndarray) -> np.ndarray:
    """Inverse (4, 4) of the rigid transformation ``m``."""
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def velocity_twist_matrix(a_m_b: np.ndarray) -> np.ndarray:
    """Twist transformation (6, 6) ``aVb`` of the pose ``aMb`` (ViSP's vpVelocityTwistMatrix).

    ``aVb = [[aRb, [atb]x aRb], [0, aRb]]`` maps a twist of a frame rigidly attached to b,
    expressed in b, to the twist of the same motion seen at the origin of a, expressed in a.
    """
    r = a_m_b[:3, :3]
    out = np.zeros((6, 6))
    out[:3, :3] = r
    out[:3, 3:] = skew(a_m_b[:3, 3]) @ r
    out[3:, 3:] = r
    return out


def pose_from_vector(p: np.ndarray) -> np.ndarray:
    """Pose (4, 4) from ``[tx ty tz tux tuy tuz]`` (vpPoseVector)."""
    p = np.asarray(p, dtype=float)
    m = np.eye(4)
    m[:3, :3] = so3_exp(p[3:])
    m[:3, 3] = p[:3]
    return m


def vector_from_pose(m: np.ndarray) -> np.ndarray:
    """``[tx ty tz tux tuy tuz]`` (6,) of the pose ``m`` (4, 4)."""
    return np.concatenate([m[:3, 3], so3_log(m[:3, :3])])


def rotation_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the unit quaternion ``[x y z w]`` (pybullet's order)."""
    x, y, z, w = (float(c) for c in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[x y z w]`` (4,) of the rotation matrix ``r`` (3, 3)."""
    u = so3_log(r)
    theta = float(np.linalg.norm(u))
    if theta < _SMALL:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = u / theta
    return np.concatenate([axis * np.sin(theta / 2.0), [np.cos(theta / 2.0)]])
