"""Recorded sequences for the tests: videos of rendered frames, a lens's distortion applied to
them, and the true overlap of two views of the plane z = 0."""

from __future__ import annotations

import cv2
import numpy as np

from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera


def write_video(path, frames) -> None:
    h, w = frames[0].shape
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h), isColor=False)
    assert out.isOpened()
    for f in frames:
        out.write(f)
    out.release()


def true_overlap(scene_camera: Camera, wMa: np.ndarray, wMb: np.ndarray) -> float:
    """Fraction of view a's frame inside view b's, through the plane z = 0 (ground truth)."""
    c = scene_camera
    K = np.array([[c.px, 0, c.u0], [0, c.py, c.v0], [0, 0, 1.0]])

    def plane_to_image(wMc):
        cMw = np.linalg.inv(wMc)
        return K @ np.column_stack([cMw[:3, 0], cMw[:3, 1], cMw[:3, 3]])

    aGb = plane_to_image(wMa) @ np.linalg.inv(plane_to_image(wMb))
    w, h = c.width, c.height
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    pb = np.column_stack([rect, np.ones(4)]) @ aGb.T
    poly = (pb[:, :2] / pb[:, 2:]).astype(np.float32)
    area, _ = cv2.intersectConvexConvex(rect.astype(np.float32), poly)
    return float(area) / (w * h)


def distort_frames(images, cal: Calibration):
    """What a lens with ``cal``'s distortion records of pinhole images (OpenCV's inverse map)."""
    c = cal.camera
    u, v = np.meshgrid(np.arange(c.width, dtype=np.float64), np.arange(c.height, dtype=np.float64))
    raw = np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    at = cv2.undistortPointsIter(raw, cal.K, cal.dist_coeffs, None, cal.K, crit)
    at = at.reshape(c.height, c.width, 2).astype(np.float32)
    return [cv2.remap(im, at[..., 0], at[..., 1], cv2.INTER_LINEAR) for im in images]


def base_motion_recorder(robot) -> tuple[list, list, object]:
    """(wheels, lateral, on_step) for ``run_servo``: at each step the simulator's wheel speeds
    and the base's sideways speed (pybullet's base velocity along its own y axis)."""
    wheels, lateral = [], []

    def on_step(k, res, wMc, image):
        wheels.append(robot.simulator_wheel_speeds())
        lin, _ = robot.simulator_velocity()
        lateral.append(float(robot.base_pose()[:2, 1] @ lin[:2]))

    return wheels, lateral, on_step
