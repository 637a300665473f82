"""Where a texture lies: its pose ``wMt`` or its floor placement, and its outer world corners.

A texture's frame (DESIGN.md): the photograph is centred on the frame's origin, its width along
the frame's +x, its first pixel row toward +y; it is seen from the frame's +z side reading as in
its file, and its back is not drawn. A floor texture ``center: [x, y], yaw_deg: a`` is the pose
``[x, y, 0, 0, 0, radians(a)]``.

Corners are returned in the order the renderers take: top-left, top-right, bottom-right,
bottom-left of the image file, one row a corner (x, y, z) in metres, world frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vmserv import _core
from vmserv.geometry.poses import pose_from_vector

__all__ = ["floor_corners", "floor_pose_vector", "is_floor_pose", "texture_corners"]


def floor_corners(center: Sequence[float], width: float, height: float, yaw: float) -> np.ndarray:
    """(4, 3) corners of a photograph lying face up on z = 0, turned by ``yaw`` (radians,
    counter-clockwise seen from above) about its centre ``(x, y)``."""
    local = np.array(
        [
            [-width / 2, height / 2],
            [width / 2, height / 2],
            [width / 2, -height / 2],
            [-width / 2, -height / 2],
        ]
    )
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    xy = local @ rot.T + np.asarray(center, dtype=float)
    return np.column_stack([xy, np.zeros(4)])


def floor_pose_vector(center: Sequence[float], yaw_deg: float) -> np.ndarray:
    """(6,) pose ``[x, y, 0, 0, 0, radians(yaw_deg)]`` of a floor texture."""
    return np.array([float(center[0]), float(center[1]), 0.0, 0.0, 0.0, math.radians(yaw_deg)])


def is_floor_pose(pose: Sequence[float]) -> bool:
    """True when the (6,) pose ``[tx, ty, tz, tux, tuy, tuz]`` lies on z = 0 facing +z exactly
    (tz = tux = tuy = 0)."""
    p = np.asarray(pose, dtype=float).reshape(6)
    return bool(p[2] == 0.0 and p[3] == 0.0 and p[4] == 0.0)


def texture_corners(pose: Sequence[float], width: float, height: float) -> np.ndarray:
    """(4, 3) outer world corners of a ``width`` x ``height`` (metres) photograph at the (6,)
    pose ``wMt``.

    A floor pose gives exactly the corners of the equivalent ``center``/``yaw_deg`` placement
    (so that the two ways of placing a floor texture render bit for bit alike); any other pose
    goes through the C++ core's ``texture_corners_from_pose``.

    Raises
    ------
    ValueError
        On a pose that is not 6 finite numbers, or a size that is not positive.
    """
    p = np.asarray(pose, dtype=float).reshape(-1)
    wMt = pose_from_vector(p)  # checks the length and finiteness
    if is_floor_pose(p):
        if not (width > 0 and height > 0):
            raise ValueError(f"size: expected a positive width and height, got {width} x {height}")
        return floor_corners(p[:2], width, height, float(p[5]))
    return np.asarray(_core.texture_corners_from_pose(wMt, width, height))
