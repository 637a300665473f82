"""The robot kinds: where a new kind of robot plugs in, and the factory that builds one by name.

A kind is a name and a factory ``factory(start_wMc, **options) -> Robot``. The factories of the
arm and of the mobile base import :mod:`vmserv.robots.arm` / :mod:`vmserv.robots.mobile_base`
(hence pybullet) only when such a robot is asked for, so that the free camera, the command line
and the tests of other areas never load pybullet.

To add a kind (``MyRobot`` a class implementing :class:`vmserv.robots.robot.Robot`)::

    from vmserv.robots.registry import register_robot_kind

    def make_my_robot(start_wMc, **options):
        return MyRobot(start_wMc, **options)

    register_robot_kind("mine", make_my_robot, "my robot, its camera on a pan-tilt head")
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vmserv.robots.free_camera import FreeFlyingCamera
from vmserv.robots.robot import Robot, check_pose
from vmserv.schema import check_registration

__all__ = ["RobotFactory", "make_robot", "register_robot_kind", "robot_kind_help", "robot_kinds"]

RobotFactory = Callable[..., Robot]


@dataclass(frozen=True)
class _Kind:
    factory: RobotFactory
    description: str


_KINDS: dict[str, _Kind] = {}


def register_robot_kind(kind: str, factory: RobotFactory, description: str = "") -> None:
    """Make ``make_robot(kind, start_wMc, **options)`` call ``factory(start_wMc, **options)``.

    Parameters
    ----------
    kind : str
        A non-empty name (a command-line choice of ``--robot``); registering it again replaces it.
    factory : callable
        ``factory(start_wMc (4, 4), **options) -> Robot`` with its camera at ``start_wMc``.
    description : str
        One line for help texts.
    """
    _KINDS[check_registration(kind, "robot kind", factory, "factory")] = _Kind(factory, description)


def robot_kinds() -> list[str]:
    """The kinds :func:`make_robot` knows, sorted."""
    return sorted(_KINDS)


def robot_kind_help() -> str:
    """``"kind: description; ..."`` of every kind, for help texts."""
    return "; ".join(f"{k}: {_KINDS[k].description}" for k in robot_kinds())


def make_robot(kind: str, start_wMc: np.ndarray, **options: Any) -> Robot:
    """A robot of the given kind with its camera at ``start_wMc`` (4, 4).

    ``kind="arm"``: :class:`vmserv.robots.arm.PybulletArm` (``options`` are its keyword arguments);
    ``kind="mobile"``: :class:`vmserv.robots.mobile_base.MobileBase` (its mount taken from
    ``start_wMc``); ``kind="camera"``: :class:`vmserv.robots.free_camera.FreeFlyingCamera`.

    Raises
    ------
    ValueError
        For an unknown kind (the known ones are named), a start pose that is not rigid, or one
        the robot cannot reach.
    """
    if kind not in _KINDS:
        raise ValueError(f"unknown robot kind {kind!r}; known kinds: {', '.join(robot_kinds())}")
    return _KINDS[kind].factory(check_pose(start_wMc, "start_wMc"), **options)


def _make_arm(start_wMc: np.ndarray, **options: Any) -> Robot:
    from vmserv.robots.arm import PybulletArm  # pybullet is loaded only when an arm is asked for

    arm = PybulletArm(**options)
    try:
        arm.reset(start_wMc)
    except Exception:
        arm.close()
        raise
    return arm


def _make_mobile(start_wMc: np.ndarray, **options: Any) -> Robot:
    from vmserv.robots.mobile_base import MobileBase  # pybullet is loaded only when asked for

    return MobileBase(start_wMc, **options)


def _make_camera(start_wMc: np.ndarray) -> Robot:
    return FreeFlyingCamera(start_wMc)


register_robot_kind("arm", _make_arm, "a KUKA iiwa on an XY gantry, simulated in pybullet")
register_robot_kind(
    "mobile", _make_mobile, "a differential-drive Husky with a rigid camera, simulated in pybullet"
)
register_robot_kind("camera", _make_camera, "the free-flying camera (follows every twist)")
