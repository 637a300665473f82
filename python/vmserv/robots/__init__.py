"""Robots: what carries the camera and executes the servo loop's twists.

The area sits above ``geometry`` (poses, twists) and below ``control`` (the loop drives a
:class:`Robot`); it knows nothing of the memory or the experiments.

- :mod:`~vmserv.robots.robot`: the :class:`Robot` protocol, the per-step :class:`RobotStatus`,
  the input checks every robot shares.
- :mod:`~vmserv.robots.free_camera`: :class:`FreeFlyingCamera`, ViSP's simulated camera.
- :mod:`~vmserv.robots.arm`: ``PybulletArm``, the gantry-mounted iiwa (loads pybullet; imported
  lazily, on first use of ``vmserv.robots.PybulletArm``).
- :mod:`~vmserv.robots.mobile_base`: ``MobileBase``, a differential-drive Husky with a rigid
  camera mount (loads pybullet; imported lazily).
- :mod:`~vmserv.robots.registry`: the robot kinds (``--robot`` choices) and :func:`make_robot`;
  a new kind plugs in with :func:`register_robot_kind`.
"""

from __future__ import annotations

from typing import Any

from vmserv.robots.free_camera import FreeFlyingCamera
from vmserv.robots.registry import make_robot, register_robot_kind, robot_kinds
from vmserv.robots.robot import Robot, RobotStatus, check_pose, check_twist

__all__ = [
    "FreeFlyingCamera",
    "MobileBase",
    "PybulletArm",
    "Robot",
    "RobotStatus",
    "check_pose",
    "check_twist",
    "make_robot",
    "register_robot_kind",
    "robot_kinds",
]


def __getattr__(name: str) -> Any:
    if name == "PybulletArm":  # pybullet is loaded only when the arm is asked for
        from vmserv.robots.arm import PybulletArm

        return PybulletArm
    if name == "MobileBase":
        from vmserv.robots.mobile_base import MobileBase

        return MobileBase
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
