"""The pybullet arm seen from outside: photographs on the ground, decor, an external camera.

:class:`ArmExternalView` is a part of :class:`vmserv.robots.arm.PybulletArm` (its base class):
the textured quads of the scene's photographs, the ground and the gantry's frame, and the
external view (TinyRenderer) of the video's left half. It uses the arm's pybullet client
(``_cid``), work folder (``_workdir``), bodies (``_quads``, ``_decor``), gantry centre
(``_base_xy``), joint names and limits (``joint_names``, ``_lower``, ``_upper``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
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

__all__ = ["ArmExternalView"]

#: The viewpoint of a scene's external view, from the centre of its photographs (m): ``eye`` and
#: ``target`` offsets in x and y, their heights in z; the field of view (degrees).
SCENE_EYE = (0.3, -2.6, 2.4)
SCENE_TARGET = (0.0, 0.2, 0.6)
SCENE_FOV_DEG = 58.0


class ArmExternalView:
    """The external view of a :class:`~vmserv.robots.arm.PybulletArm` (a base class of it)."""

    _scene_view: dict[str, Any]

    def add_textured_quad(
        self, image_file: str | os.PathLike[str], corners: np.ndarray, *, z_offset: float = 1e-3
    ) -> int:
        """Show an image on a quad of the scene, for :meth:`render_external`; returns its body id.

        Parameters
        ----------
        image_file : path
            The photograph (any format OpenCV reads).
        corners : (4, 3) or (4, 2) float
            World positions (m) of the image's top-left, top-right, bottom-right and bottom-left
            corners (pixel rows go from the top edge to the bottom edge). (4, 2): on z = 0.
            A photograph lying face up, seen from above, then reads as in its file.
        z_offset : float
            Shift (m) toward the photograph's seen side (up for a floor photograph) so that the
            quad is drawn over the ground.
        """
        body = add_textured_quad(
            self._cid, self._workdir, len(self._quads), image_file, corners, offset=z_offset
        )
        self._quads.append(body)
        return body

    def show_scene(self, scene: Any) -> None:
        """Show the photographs of ``scene`` (a :class:`vmserv.sim.scene.Scene`) on quads and
        look at them from in front of the scene, high enough to see the arm, in
        :meth:`external_view`."""
        for t in scene.textures:
            self.add_textured_quad(t.image_path, t.corners)
        xmin, ymin, xmax, ymax = scene.bounds()
        bx, by = (xmin + xmax) / 2, (ymin + ymax) / 2
        self._scene_view = {
            "eye": [bx + SCENE_EYE[0], by + SCENE_EYE[1], SCENE_EYE[2]],
            "target": [bx + SCENE_TARGET[0], by + SCENE_TARGET[1], SCENE_TARGET[2]],
            "fov_deg": SCENE_FOV_DEG,
        }

    def external_view(
        self, width: int, height: int, plan: Callable[[Any], np.ndarray] | None = None
    ) -> np.ndarray:
        """:meth:`render_external` with the camera's path, from the viewpoint of the scene shown
        (:meth:`show_scene`; the default one otherwise). The view is fixed over the whole scene:
        ``plan`` is not drawn."""
        return self.render_external(width, height, trajectory=True, **self._scene_view)

    def _add_decor(self) -> None:
        """Ground plane, rails and posts of the gantry, sized to the current travel."""
        if self._decor:
            return
        bx, by = self._base_xy
        ix, iy = self.joint_names.index("gantry_x"), self.joint_names.index("gantry_y")
        x0, x1 = bx + self._lower[ix] - 0.3, bx + self._upper[ix] + 0.3
        # The bridge (URDF visual) spans +-1.45 m; longer y travel gets rails further out.
        y_rail = max(1.45, self._upper[iy] + 0.25, -self._lower[iy] + 0.25)
        ground_half = [max(abs(x0 - bx), abs(x1 - bx)) + 0.4, y_rail + 0.5, 0.001]

        def box(half, pos, rgba):
            vis = pb.createVisualShape(
                pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=self._cid
            )
            return pb.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=vis, basePosition=pos, physicsClientId=self._cid
            )

        self._decor.append(box(ground_half, [bx, by, -0.002], [0.42, 0.44, 0.47, 1]))
        grey = [0.5, 0.52, 0.56, 1]
        for sy in (-1.0, 1.0):
            y = by + sy * y_rail
            self._decor.append(box([(x1 - x0) / 2, 0.04, 0.04], [(x0 + x1) / 2, y, 2.21], grey))
            for x in (x0, x1):
                self._decor.append(box([0.04, 0.04, 1.125], [x, y, 1.125], grey))

    def view_matrices(
        self, width: int, height: int, eye=None, target=None, fov_deg: float = 55.0
    ) -> tuple[list[float], list[float]]:
        """pybullet (view, projection) matrices (column-major 16-lists) of the external view."""
        bx, by = self._base_xy
        eye = [bx + 1.0, by - 3.6, 3.0] if eye is None else list(eye)
        target = [bx, by + 0.1, 0.6] if target is None else list(target)
        return view_matrices(self._cid, width, height, eye, target, fov_deg)

    def project_external(self, points: np.ndarray, width: int, height: int, **view) -> np.ndarray:
        """Pixel positions (k, 2) (u right, v down) of world points (k, 3) in the external view
        (NaN behind its camera)."""
        return project(self.view_matrices(width, height, **view), points, width, height)

    def render_external(
        self, width: int = 320, height: int = 240, *, trajectory: bool = True, **view: Any
    ) -> np.ndarray:
        """External view (height, width, 3) uint8 RGB of the arm over the textured plane.

        Rendered with pybullet's TinyRenderer (software; works in DIRECT mode) from a fixed
        viewpoint (``eye``, ``target``, ``fov_deg`` keywords override it). With ``trajectory``,
        the camera's path since :meth:`reset` is drawn on the image.
        """
        self._add_decor()
        rgb = render(self._cid, width, height, self.view_matrices(width, height, **view))
        if trajectory and len(self._trail) > 1:
            draw_path(rgb, self.project_external(self.trajectory, width, height, **view))
        return rgb
