"""The free-flying camera: a camera with no body, which follows every twist exactly."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vmserv import _core
from vmserv.robots.robot import RobotStatus, check_pose, check_twist

__all__ = ["FreeFlyingCamera"]

#: The grey level of the free camera's external view.
BLANK_GREY = 60


class FreeFlyingCamera:
    """ViSP's simulated camera (``vmserv.SimulatedCamera``): ``wMc -> wMc @ expmap(twist * dt)``.

    Parameters
    ----------
    start_wMc : (4, 4) array_like
        The camera's pose in the world frame; ``ValueError`` if it is not a rigid transformation.
    """

    def __init__(self, start_wMc: np.ndarray) -> None:
        self._cam = _core.SimulatedCamera(check_pose(start_wMc, "start_wMc"))

    def pose(self) -> np.ndarray:
        """``wMc`` (4, 4) float64, a copy."""
        return np.array(self._cam.pose)

    def apply_twist(self, twist: np.ndarray, dt: float) -> RobotStatus:
        """Move by the camera-frame twist (6,) for ``dt`` seconds; always ``RobotStatus.OK``."""
        v, step = check_twist(twist, dt)
        self._cam.apply_twist(v, step)
        return RobotStatus.OK

    def reset(self, wMc: np.ndarray) -> None:
        """Put the camera at ``wMc`` (4, 4)."""
        self._cam.set_pose(check_pose(wMc))

    def close(self) -> None:
        """Nothing to release (for symmetry with the arm)."""

    def last_status(self) -> RobotStatus | None:
        """None: the free camera keeps no status (it follows every twist)."""
        return None

    def true_pose(self) -> np.ndarray:
        """``wMc`` (4, 4): the camera's pose is its model's."""
        return self.pose()

    def simulator_truth(self) -> dict[str, float]:
        """None: the camera moves exactly as its model says."""
        return {}

    def show_scene(self, scene: Any) -> None:
        """Nothing to show: the camera has no external view."""

    def external_view(
        self, width: int, height: int, plan: Callable[[Any], np.ndarray] | None = None
    ) -> np.ndarray:
        """A uniform grey (height, width, 3) uint8 image: the camera has no body to see."""
        return np.full((int(height), int(width), 3), BLANK_GREY, np.uint8)
