"""The robot kinds: where a new kind of robot plugs in, and the factory that builds one by name.

A kind is a name and a factory ``factory(start_wMc, **options) -> Robot`` (a
:class:`vmserv.robots.robot.Robot`: what differs between kinds, such as their external view, is
a method of the robot), with, when the kind needs them, the options that place a robot where
it reaches a scene and the controller's convergence tolerances its motion can meet. The
factories of the arm and of the mobile base import :mod:`vmserv.robots.arm` /
:mod:`vmserv.robots.mobile_base` (hence pybullet) only when such a robot is asked for, so that
the free camera, the command line and the tests of other areas never load pybullet.

To add a kind (``MyRobot`` a class implementing :class:`vmserv.robots.robot.Robot`)::

    from vmserv.robots.registry import register_robot_kind

    def make_my_robot(start_wMc, **options):
        return MyRobot(start_wMc, **options)

    register_robot_kind("mine", make_my_robot, "my robot, its camera on a pan-tilt head")

``make_robot(kind, start_wMc, scene=scene)`` builds a robot for a scene: placed by its kind's
``scene_options(scene)``, the scene's photographs shown in its external view.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vmserv.robots.free_camera import FreeFlyingCamera
from vmserv.robots.robot import Robot, check_pose
from vmserv.schema import check_registration

__all__ = [
    "MOBILE_TOLERANCES",
    "RobotFactory",
    "make_robot",
    "register_robot_kind",
    "robot_kind_help",
    "robot_kind_tolerances",
    "robot_kinds",
]

RobotFactory = Callable[..., Robot]

#: The mobile base's convergence tolerances (docs/mobile.md): a base's wheels and its unicycle
#: final law do not reach the free camera's 1 mm and 0.1 degree in a reasonable time.
MOBILE_TOLERANCES = {"converged_translation": 0.005, "converged_rotation_deg": 0.5}


@dataclass(frozen=True)
class _Kind:
    factory: RobotFactory
    description: str
    scene_options: Callable[[Any], dict[str, Any]] | None
    tolerances: dict[str, float]


_KINDS: dict[str, _Kind] = {}


def register_robot_kind(
    kind: str,
    factory: RobotFactory,
    description: str = "",
    *,
    scene_options: Callable[[Any], dict[str, Any]] | None = None,
    tolerances: dict[str, float] | None = None,
) -> None:
    """Make ``make_robot(kind, start_wMc, **options)`` call ``factory(start_wMc, **options)``.

    Parameters
    ----------
    kind : str
        A non-empty name (a command-line choice of ``--robot``); registering it again replaces it.
    factory : callable
        ``factory(start_wMc (4, 4), **options) -> Robot`` with its camera at ``start_wMc``.
    description : str
        One line for help texts.
    scene_options : callable, optional
        ``scene_options(scene) -> dict``: the factory's options that place the robot where it
        reaches ``scene`` (a :class:`vmserv.sim.scene.Scene`); None: the start pose suffices.
    tolerances : dict, optional
        The controller's convergence tolerances (``converged_translation``,
        ``converged_rotation_deg``) the robot's motion can meet, when not the controller's.
    """
    name = check_registration(kind, "robot kind", factory, "factory")
    if scene_options is not None and not callable(scene_options):
        raise ValueError(f"robot kind {kind!r}: scene_options must be callable")
    _KINDS[name] = _Kind(factory, description, scene_options, dict(tolerances or {}))


def robot_kinds() -> list[str]:
    """The kinds :func:`make_robot` knows, sorted."""
    return sorted(_KINDS)


def robot_kind_help() -> str:
    """``"kind: description; ..."`` of every kind, for help texts."""
    return "; ".join(f"{k}: {_KINDS[k].description}" for k in robot_kinds())


def robot_kind_tolerances(kind: str) -> dict[str, float]:
    """The convergence tolerances registered for ``kind`` (empty: the controller's own)."""
    return dict(_kind(kind).tolerances)


def _kind(kind: str) -> _Kind:
    if kind not in _KINDS:
        raise ValueError(f"unknown robot kind {kind!r}; known kinds: {', '.join(robot_kinds())}")
    return _KINDS[kind]


def make_robot(kind: str, start_wMc: np.ndarray, scene: Any = None, **options: Any) -> Robot:
    """A robot of the given kind with its camera at ``start_wMc`` (4, 4).

    With a ``scene`` (a :class:`vmserv.sim.scene.Scene`), the robot is placed by its kind's
    ``scene_options`` (``options`` given here win) and shows the scene's photographs in its
    external view (:meth:`~vmserv.robots.robot.Robot.show_scene`).

    ``kind="arm"``: :class:`vmserv.robots.arm.PybulletArm` (``options`` are its keyword arguments);
    ``kind="mobile"``: :class:`vmserv.robots.mobile_base.MobileBase` (its mount taken from
    ``start_wMc``); ``kind="camera"``: :class:`vmserv.robots.free_camera.FreeFlyingCamera`.

    Raises
    ------
    ValueError
        For an unknown kind (the known ones are named), a start pose that is not rigid, or one
        the robot cannot reach.
    """
    k = _kind(kind)
    if scene is not None and k.scene_options is not None:
        options = {**k.scene_options(scene), **options}
    robot = k.factory(check_pose(start_wMc, "start_wMc"), **options)
    if scene is not None:
        try:
            robot.show_scene(scene)
        except Exception:
            robot.close()
            raise
    return robot


def _make_arm(start_wMc: np.ndarray, **options: Any) -> Robot:
    from vmserv.robots.arm import PybulletArm  # pybullet is loaded only when an arm is asked for

    arm = PybulletArm(**options)
    try:
        arm.reset(start_wMc)
    except Exception:
        arm.close()
        raise
    return arm


def _arm_scene_options(scene: Any) -> dict[str, Any]:
    from vmserv.robots.arm import PybulletArm

    return PybulletArm.options_for_scene(scene)


def _make_mobile(start_wMc: np.ndarray, **options: Any) -> Robot:
    from vmserv.robots.mobile_base import MobileBase  # pybullet is loaded only when asked for

    return MobileBase(start_wMc, **options)


def _make_camera(start_wMc: np.ndarray) -> Robot:
    return FreeFlyingCamera(start_wMc)


register_robot_kind(
    "arm",
    _make_arm,
    "a KUKA iiwa on an XY gantry, simulated in pybullet",
    scene_options=_arm_scene_options,
)
register_robot_kind(
    "mobile",
    _make_mobile,
    "a differential-drive Husky with a rigid camera, simulated in pybullet",
    tolerances=MOBILE_TOLERANCES,
)
register_robot_kind("camera", _make_camera, "the free-flying camera (follows every twist)")
