"""Geometry: rigid poses and twists in ViSP's notation, and the camera's intrinsics.

The lowest area of the package (above only the compiled ``_core`` and the base helpers
``vmserv.schema`` and ``vmserv.progress``): every other area uses it, it uses none of them.
The collineation geometry itself (composition, decomposition, depth ratios) is in ``_core``.

- :mod:`~vmserv.geometry.poses`: 6-vectors ``tx ty tz tux tuy tuz`` <-> 4x4 poses, theta-u,
  quaternions, the SE(3) exponential and logarithm, the velocity twist matrix, parsing.
- :mod:`~vmserv.geometry.camera`: :class:`Camera`, the validated intrinsics record
  (``camera.json``), and its conversion to the core's ``CameraIntrinsics``.
"""

from __future__ import annotations

from vmserv.geometry.camera import CAMERA_FIELDS, Camera, as_camera
from vmserv.geometry.poses import (
    format_pose,
    invert_pose,
    look_down_pose,
    parse_pose,
    pose_distance,
    pose_from_vector,
    quaternion_from_rotation,
    rotation_angle,
    rotation_from_quaternion,
    rotation_from_theta_u,
    se3_exp,
    se3_log,
    theta_u_from_rotation,
    vector_from_pose,
    velocity_twist_matrix,
)

__all__ = [
    "CAMERA_FIELDS",
    "Camera",
    "as_camera",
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
