"""The mobile base seen on the scene's plan: the video's external view of a mobile robot.

The plan is the scene's orthographic view (:meth:`vmserv.sim.scene.Scene.top_view`): a floor
seen from above (+y up), a ceiling seen from below (+y down, the photographs reading as in their
files). On it: the base views (blue dots), the axle's path so far (red), the base (a yellow
rectangle, its forward edge brighter), what the camera sees on the textures' plane (green) and
what it sees at the goal (red outline). Colours are RGB.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vmserv.experiments.video import GREEN, RED, YELLOW

__all__ = ["FloorPlanView", "view_outline"]

BLUE = (60, 120, 255)
#: the Husky's footprint (m): length along its forward axis, width
BASE_LENGTH, BASE_WIDTH = 0.99, 0.67


def view_outline(wMc: np.ndarray, camera: Any, plane_z: float) -> np.ndarray:
    """(4, 2) world (x, y) where the rays through the image's corners meet the plane z = plane_z
    (rows of corners meeting it behind the camera are NaN)."""
    M = np.asarray(wMc, dtype=float)
    u = np.array([0.0, camera.width - 1.0, camera.width - 1.0, 0.0])
    v = np.array([0.0, 0.0, camera.height - 1.0, camera.height - 1.0])
    rays = np.column_stack([(u - camera.u0) / camera.px, (v - camera.v0) / camera.py, np.ones(4)])
    rays_w = rays @ M[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (plane_z - M[2, 3]) / rays_w[:, 2]
    out = M[:2, 3] + lam[:, None] * rays_w[:, :2]
    out[~(lam > 0)] = np.nan
    return out


class FloorPlanView:
    """Draws a mobile base on the plan of ``scene``, ``size`` (width, height) pixels.

    Parameters
    ----------
    scene : vmserv.sim.scene.Scene
    views : (M, 4, 4) ground-truth poses of the base views (drawn as dots), or None
    goal : (4, 4) the goal's camera pose wMc, or None
    size : (width, height) of the picture
    margin : metres of plan around the textures
    """

    def __init__(
        self,
        scene: Any,
        views: Any = None,
        goal: np.ndarray | None = None,
        size: tuple[int, int] = (320, 240),
        margin: float = 0.6,
    ) -> None:
        import cv2

        self.scene = scene
        self.size = (int(size[0]), int(size[1]))
        xmin, ymin, xmax, ymax = scene.bounds()
        w, h = self.size
        mpp = max((xmax - xmin + 2 * margin) / w, (ymax - ymin + 2 * margin) / h)
        self._plan_wMc, self._plan_cam = scene.top_view_camera(mpp, margin)
        ceiling = scene.ceiling_height
        self.plane_z = 0.0 if ceiling is None else float(ceiling)
        plan = scene.top_view(mpp, margin)
        canvas = np.full((h, w), 40, np.uint8)
        ph, pw = min(plan.shape[0], h), min(plan.shape[1], w)
        self._offset = ((w - pw) // 2, (h - ph) // 2)
        ox, oy = self._offset
        canvas[oy : oy + ph, ox : ox + pw] = plan[:ph, :pw]
        self._background = cv2.cvtColor(canvas, cv2.COLOR_GRAY2RGB)
        if views is not None:
            for p in self.to_pixels(np.asarray(views, dtype=float).reshape(-1, 4, 4)[:, :2, 3]):
                cv2.circle(self._background, _pt(p), 3, BLUE, -1, cv2.LINE_AA)
        self._goal_outline = None
        if goal is not None:
            self._goal_outline = view_outline(goal, scene.camera, self.plane_z)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) pixel positions (u right, v down) of world points (x, y) on the plan's plane."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = np.column_stack([xy, np.full(len(xy), self.plane_z), np.ones(len(xy))])
        c = (np.linalg.inv(self._plan_wMc) @ pts.T)[:3]
        cam = self._plan_cam
        u = cam.px * c[0] / c[2] + cam.u0 + self._offset[0]
        v = cam.py * c[1] / c[2] + cam.v0 + self._offset[1]
        return np.column_stack([u, v])

    def _polygon(self, img: np.ndarray, xy: np.ndarray, colour, thick: int = 1) -> None:
        import cv2

        if np.all(np.isfinite(xy)):
            pts = np.round(self.to_pixels(xy) * 4).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], True, colour, thick, cv2.LINE_AA, shift=2)

    def render(self, robot: Any) -> np.ndarray:
        """The plan (height, width, 3) uint8 RGB with ``robot`` (a
        :class:`~vmserv.robots.mobile_base.MobileBase`) where the simulator has it."""
        import cv2

        img = self._background.copy()
        if self._goal_outline is not None:
            self._polygon(img, self._goal_outline, RED)
        self._polygon(img, view_outline(robot.pose(), self.scene.camera, self.plane_z), GREEN)
        trail = robot.trajectory
        if len(trail) > 1:
            pts = np.round(self.to_pixels(trail) * 4).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], False, RED, 2, cv2.LINE_AA, shift=2)
        wMe = robot.base_pose()
        fwd, left = wMe[:2, 0], wMe[:2, 1]
        c = wMe[:2, 3]
        a, b = BASE_LENGTH / 2, BASE_WIDTH / 2
        corners = np.array([c + a * fwd + b * left, c + a * fwd - b * left,
                            c - a * fwd - b * left, c - a * fwd + b * left])  # fmt: skip
        self._polygon(img, corners, YELLOW, 2)
        front = self.to_pixels(corners[:2])
        cv2.line(img, _pt(front[0]), _pt(front[1]), (255, 255, 255), 2, cv2.LINE_AA)
        return img


def _pt(p: np.ndarray) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))
