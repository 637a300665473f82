"""The mobile base seen from outside: the scene's photographs, a floor, a camera following it.

:class:`MobileExternalView` is a part of :class:`vmserv.robots.mobile_base.MobileBase` (a base
class of it): the textured quads of the scene's photographs (a ceiling's seen from below, as
the robot's camera sees them), a floor, and the external view (pybullet's TinyRenderer) of the
video's left half, from a viewpoint that follows the base. It uses the base's pybullet client
(``_cid``), trail of axle positions (``trajectory``) and base pose (``base_pose``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.robots.pybullet_output import pb
from vmserv.robots.pybullet_scene import (
    add_textured_quad,
    draw_path,
    project,
    render,
    view_matrices,
)

__all__ = ["MobileExternalView"]

#: the following viewpoint, in the base's frame (x forward, z up): behind the base, low enough
#: to see a ceiling above it, looking at a point ahead of it (m)
FOLLOW_EYE = (-2.6, 0.9, 1.1)
FOLLOW_TARGET = (1.6, 0.0, 1.0)
FLOOR_RGBA = (0.42, 0.44, 0.47, 1.0)
FLOOR_HALF_SIDE = 25.0


class MobileExternalView:
    """The external view of a :class:`~vmserv.robots.mobile_base.MobileBase` (its base class)."""

    _cid: int
    _view_workdir: Path | None = None
    _view_quads: list[int] | None = None
    _view_floor: int | None = None

    def add_textured_quad(self, image_file: str | os.PathLike[str], corners: np.ndarray) -> int:
        """Show a photograph of the scene on a quad, for :meth:`render_external`; returns its body.

        Parameters
        ----------
        image_file : path
            The photograph (any format OpenCV reads).
        corners : (4, 3) or (4, 2) float
            World positions (m) of the image's top-left, top-right, bottom-right and bottom-left
            corners (as :attr:`vmserv.sim.scene.Texture.corners`); (4, 2): on z = 0. It is seen
            from the same side as in the scene's renderer.
        """
        if self._view_workdir is None:
            self._view_workdir = Path(tempfile.mkdtemp(prefix="vmserv-mobile-view-"))
            self._view_quads = []
        assert self._view_quads is not None
        body = add_textured_quad(
            self._cid, self._view_workdir, len(self._view_quads), image_file, corners
        )
        self._view_quads.append(body)
        return body

    def _add_floor(self) -> None:
        if self._view_floor is not None:
            return
        half = [FLOOR_HALF_SIDE, FLOOR_HALF_SIDE, 0.001]
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=list(FLOOR_RGBA), physicsClientId=self._cid
        )
        self._view_floor = pb.createMultiBody(
            baseMass=0.0,
            baseVisualShapeIndex=vis,
            basePosition=[0.0, 0.0, -0.003],
            physicsClientId=self._cid,
        )

    def following_view(self) -> dict[str, Any]:
        """``eye`` and ``target`` (world, m) of the viewpoint that follows the base."""
        wMe = self.base_pose()  # type: ignore[attr-defined]
        R, t = wMe[:3, :3], wMe[:3, 3]
        eye = t + R @ np.array(FOLLOW_EYE)
        target = t + R @ np.array(FOLLOW_TARGET)
        return {"eye": eye.tolist(), "target": target.tolist()}

    def view_matrices(
        self, width: int, height: int, eye=None, target=None, fov_deg: float = 70.0
    ) -> tuple[list[float], list[float]]:
        """pybullet (view, projection) matrices (column-major 16-lists) of the external view;
        without ``eye`` and ``target``, the viewpoint that follows the base."""
        if eye is None or target is None:
            follow = self.following_view()
            eye = follow["eye"] if eye is None else eye
            target = follow["target"] if target is None else target
        return view_matrices(self._cid, width, height, eye, target, fov_deg, near=0.05, far=40.0)

    def project_external(self, points: np.ndarray, width: int, height: int, **view) -> np.ndarray:
        """Pixel positions (k, 2) (u right, v down) of world points (k, 3) in the external view
        (NaN behind its camera)."""
        return project(self.view_matrices(width, height, **view), points, width, height)

    def render_external(
        self, width: int = 320, height: int = 240, *, trajectory: bool = True, **view: Any
    ) -> np.ndarray:
        """External view (height, width, 3) uint8 RGB of the base in the scene.

        Rendered with pybullet's TinyRenderer (software; works in DIRECT mode) from the viewpoint
        that follows the base (``eye``, ``target``, ``fov_deg`` keywords override it). With
        ``trajectory``, the axle's path since the last reset is drawn on the floor.
        """
        self._add_floor()
        # mostly ambient light: a ceiling's photographs, lit from above, are seen from below
        light = {"lightAmbientCoeff": 0.85, "lightDiffuseCoeff": 0.25, "lightSpecularCoeff": 0.0}
        rgb = render(self._cid, width, height, self.view_matrices(width, height, **view), **light)
        trail = self.trajectory  # type: ignore[attr-defined]
        if trajectory and len(trail) > 1:
            pts3 = np.column_stack([trail, np.full(len(trail), 0.01)])
            draw_path(rgb, self.project_external(pts3, width, height, **view))
        return rgb

    def show_scene(self, scene: Any) -> None:
        """Show the photographs of ``scene`` (a :class:`vmserv.sim.scene.Scene`) on quads, for
        :meth:`external_view`."""
        for t in scene.textures:
            self.add_textured_quad(t.image_path, t.corners)

    def external_view(
        self, width: int, height: int, plan: Callable[[Any], np.ndarray] | None = None
    ) -> np.ndarray:
        """:meth:`render_external` with the axle's path, from the viewpoint that follows the
        base, and ``plan(self)`` (an RGB map of where the base is, smaller than the view) in its
        top-left corner, 2 px in."""
        view = self.render_external(width, height, trajectory=True)
        if plan is not None:
            small = plan(self)
            h, w = small.shape[:2]
            view[2 : 2 + h, 2 : 2 + w] = small
        return view

    def _close_view(self) -> None:
        if self._view_workdir is not None:
            shutil.rmtree(self._view_workdir, ignore_errors=True)
            self._view_workdir = None
