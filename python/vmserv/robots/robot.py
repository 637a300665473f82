"""The robot interface the servo loop drives: the protocol, the step statuses, input checks.

A robot carries a camera. The servo loop reads the camera pose ``wMc`` (4, 4), renders or
acquires the image from it, and commands a camera twist ``[vx vy vz wx wy wz]`` (camera frame,
m/s and rad/s) for ``dt`` seconds. A robot that follows the twist exactly moves its camera from
``wMc`` to ``wMc @ expmap(twist * dt)`` (ViSP's ``vpExponentialMap::direct``); a robot that
cannot (a joint limit, a singularity) moves less, along the same direction, and says so in the
returned :class:`RobotStatus`.

Implementations: :class:`vmserv.robots.arm.PybulletArm` (a KUKA iiwa on an XY gantry, simulated in
pybullet), :class:`vmserv.robots.mobile_base.MobileBase` (a differential-drive base with a rigid
camera, simulated in pybullet; its camera moves with 2 DOF, docs/mobile.md) and
:class:`vmserv.robots.free_camera.FreeFlyingCamera`; build one by kind with
:func:`vmserv.robots.registry.make_robot`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Robot", "RobotStatus", "check_pose", "check_twist"]


class RobotStatus(enum.StrEnum):
    """What a robot did with the last commanded twist (one status a step, as MoveIt Servo).

    ``OK``: the twist was followed exactly. ``JOINT_LIMIT``: the joint velocity vector was scaled
    down (its direction kept) so that every joint stays inside its position limits minus a margin
    and within its velocity limit. ``SINGULARITY_SLOWDOWN``: the motion was slowed because it
    approaches a singular configuration. ``SINGULARITY_HALT``: the motion would enter a singular
    configuration; the robot did not move. ``WHEEL_LIMIT``: a mobile base's wheel speeds were
    scaled down (direction kept) to their speed or acceleration limits. ``BLOCKED``: the motion
    would leave the base's workspace; it did not move. Invalid input (wrong shape, non-finite
    values, dt <= 0) raises ``ValueError`` instead of returning a status.
    """

    OK = "OK"
    JOINT_LIMIT = "JOINT_LIMIT"
    SINGULARITY_SLOWDOWN = "SINGULARITY_SLOWDOWN"
    SINGULARITY_HALT = "SINGULARITY_HALT"
    WHEEL_LIMIT = "WHEEL_LIMIT"
    BLOCKED = "BLOCKED"


@runtime_checkable
class Robot(Protocol):
    """The interface the servo loop drives, and what an experiment asks of a simulated robot.

    Methods
    -------
    pose() -> (4, 4) float64
        ``wMc``: the camera's pose in the world frame (a copy).
    apply_twist(twist, dt) -> RobotStatus
        Move the camera by ``twist`` (6,) (camera frame, m/s and rad/s) for ``dt`` seconds.
    reset(wMc) -> None
        Put the camera at the pose ``wMc`` (4, 4); ``ValueError`` if the robot cannot reach it.
    close() -> None
        Release the robot (its simulator); the robot is not used afterwards.
    last_status() -> RobotStatus or None
        The status of the last :meth:`apply_twist` (or of the reset before it); None for a
        robot that keeps none (the free camera, which always follows).
    true_pose() -> (4, 4) float64
        ``wMc`` as the simulator has it, for evaluation only (a mobile base's :meth:`pose` is
        its model's; the controller never sees this one).
    simulator_truth() -> dict
        Figures of the simulator's truth now (for example a base's wheel speeds), by name; a
        run's summary reports each one's largest value over the run. Empty for a robot whose
        motion is exactly its model's.
    show_scene(scene) -> None
        Show the photographs of ``scene`` (a :class:`vmserv.sim.scene.Scene`) in the external
        view, seen from where the view of that scene looks (nothing for the free camera).
    external_view(width, height, plan=None) -> (height, width, 3) uint8
        The robot seen from outside (RGB), the camera's path drawn on it: the arm from a fixed
        viewpoint over the scene, the mobile base from a viewpoint that follows it and insets
        ``plan(robot)`` (an RGB map of where the robot is) in its top-left corner; the free
        camera, which has no body, a uniform grey image. A fixed view ignores ``plan``.
    """

    def pose(self) -> np.ndarray: ...

    def apply_twist(self, twist: np.ndarray, dt: float) -> RobotStatus: ...

    def reset(self, wMc: np.ndarray) -> None: ...

    def close(self) -> None: ...

    def last_status(self) -> RobotStatus | None: ...

    def true_pose(self) -> np.ndarray: ...

    def simulator_truth(self) -> dict[str, float]: ...

    def show_scene(self, scene: Any) -> None: ...

    def external_view(
        self, width: int, height: int, plan: Callable[[Any], np.ndarray] | None = None
    ) -> np.ndarray: ...


def check_twist(twist: Any, dt: Any) -> tuple[np.ndarray, float]:
    """Validated twist (6,) float64 and time step; ``ValueError`` naming the bad argument."""
    arr = np.asarray(twist, dtype=float)
    if arr.shape != (6,):
        raise ValueError(f"twist must have shape (6,) [vx vy vz wx wy wz], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"twist must be finite, got {arr.tolist()}")
    try:
        step = float(dt)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}") from exc
    if not np.isfinite(step) or step <= 0.0:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return arr.copy(), step


def check_pose(wMc: Any, name: str = "wMc") -> np.ndarray:
    """Validated copy of a rigid transformation (4, 4); ``ValueError`` naming ``name``."""
    m = np.asarray(wMc, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"{name} must be a (4, 4) pose, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be finite")
    r = m[:3, :3]
    if (
        np.abs(r.T @ r - np.eye(3)).max() > 1e-6
        or np.linalg.det(r) < 0
        or np.abs(m[3] - [0, 0, 0, 1]).max() > 1e-12
    ):
        raise ValueError(f"{name} must be a rigid transformation (rotation + translation)")
    return m.copy()
