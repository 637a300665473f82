"""``sensor_msgs/CameraInfo`` as a :class:`~vmserv.geometry.calibration.Calibration`.

A ROS camera driver publishes its calibration beside its images: the image size, ``K`` (3x3,
row-major), ``D`` and ``distortion_model``. ``plumb_bob`` (k1 k2 t1 t2 k3) and
``rational_polynomial`` (k1 k2 t1 t2 k3 k4 k5 k6) are OpenCV's coefficient order, so a
camera_info becomes the same calibration a calibration file gives, and its distortion is undone
by the same code (:class:`~vmserv.geometry.calibration.Undistorter`). Binning and a region of
interest are refused (the frames would not be the calibrated ones).

The fields are read by name from any message object: rclpy's (``k``, ``d``) or a bag's as
``rosbags`` deserialises it (ROS 2: ``k``, ``d``; ROS 1: ``K``, ``D``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera

__all__ = ["DISTORTION_MODELS", "calibration_from_camera_info", "same_intrinsics"]

#: distortion_model -> the number of coefficients it takes
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}


def _field(msg: Any, name: str) -> Any:
    for n in (name, name.upper()):
        if hasattr(msg, n):
            return getattr(msg, n)
    raise ValueError(f"camera_info: no field {name!r}")


def _numbers(value: Any, name: str, what: str) -> list[float]:
    out = []
    for v in list(value):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
            raise ValueError(f"{what}: {name} must hold numbers, got {v!r}")
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"{what}: {name} must hold finite numbers, got {v!r}")
        out.append(f)
    return out


def calibration_from_camera_info(msg: Any, what: str = "camera_info") -> Calibration:
    """The calibration a ``sensor_msgs/CameraInfo`` describes.

    Raises
    ------
    ValueError
        Naming ``what`` and the field: a K that is not a pinhole matrix with positive focal
        lengths (zero skew, last row 0 0 1), a distortion model other than ``plumb_bob`` or
        ``rational_polynomial`` with non-zero coefficients, a D of the wrong length, non-finite
        values, binning or a region of interest.
    """
    width, height = int(_field(msg, "width")), int(_field(msg, "height"))
    K = _numbers(_field(msg, "k"), "K", what)
    if len(K) != 9:
        raise ValueError(f"{what}: K must hold 9 numbers, got {len(K)}")
    if K[0] <= 0.0 or K[4] <= 0.0:
        raise ValueError(f"{what}: K's focal lengths must be positive, got fx={K[0]}, fy={K[4]}")
    if K[1] != 0.0 or K[3] != 0.0 or K[6] != 0.0 or K[7] != 0.0 or K[8] != 1.0:
        raise ValueError(f"{what}: K must be [fx 0 cx; 0 fy cy; 0 0 1], got {K}")
    D = _numbers(_field(msg, "d"), "D", what)
    model = str(_field(msg, "distortion_model"))
    if any(D):
        if model not in DISTORTION_MODELS:
            raise ValueError(
                f"{what}: distortion_model {model!r} is not read (expected one of "
                f"{', '.join(DISTORTION_MODELS)})"
            )
        if len(D) != DISTORTION_MODELS[model]:
            raise ValueError(
                f"{what}: {model} takes {DISTORTION_MODELS[model]} coefficients in D, got {len(D)}"
            )
    for name in ("binning_x", "binning_y"):
        b = getattr(msg, name, 0)
        if int(b) not in (0, 1):
            raise ValueError(f"{what}: {name} {b} is not read (frames must be full resolution)")
    roi = getattr(msg, "roi", None)
    if roi is not None and (int(roi.width) or int(roi.height)):
        full = int(roi.width) == width and int(roi.height) == height and not roi.x_offset
        if not (full and not roi.y_offset):
            raise ValueError(f"{what}: a region of interest is not read (frames must be whole)")
    camera = Camera.from_dict(
        {"px": K[0], "py": K[4], "u0": K[2], "v0": K[5], "width": width, "height": height},
        f"{what}: K, width, height",
    )
    if not any(D):
        return Calibration(camera=camera)
    return Calibration(camera=camera, distortion=tuple(D), model="opencv")


def same_intrinsics(a: Calibration, b: Calibration, tolerance: float = 0.01) -> str | None:
    """None when two calibrations describe the same camera, else the difference in words.

    The image sizes must be equal; focal lengths and the principal point agree within
    ``tolerance`` of the focal length; distortion coefficients within ``tolerance`` (their
    missing trailing terms are zeros).
    """
    ca, cb = a.camera, b.camera
    if (ca.width, ca.height) != (cb.width, cb.height):
        return f"image size {ca.width}x{ca.height}, expected {cb.width}x{cb.height}"
    scale = max(cb.px, cb.py)
    for name in ("px", "py", "u0", "v0"):
        va, vb = getattr(ca, name), getattr(cb, name)
        if abs(va - vb) > tolerance * scale:
            return f"{name} = {va:.6g}, expected {vb:.6g}"
    da, db = list(a.distortion), list(b.distortion)
    n = max(len(da), len(db))
    da, db = da + [0.0] * (n - len(da)), db + [0.0] * (n - len(db))
    for i, (x, y) in enumerate(zip(da, db)):
        if abs(x - y) > tolerance:
            return f"distortion coefficient {i} = {x:.6g}, expected {y:.6g}"
    return None
