"""The closed loop: render -> controller step -> apply the twist to the robot -> repeat.

The run's log keeps, per step, the camera pose (ground truth from the simulator), the twist, the
status and the controller's figures. The ground-truth errors of the summary come from the
simulator, never from the controller.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from vmserv._core import ControllerStatus
from vmserv.control.replanning import PATH_LOST, Replanner
from vmserv.geometry.poses import pose_distance, rotation_angle
from vmserv.progress import Progress
from vmserv.robots.robot import Robot
from vmserv.schema import check_int, check_number

_log = logging.getLogger(__name__)

#: statuses after which the loop stops
TERMINAL = frozenset({ControllerStatus.CONVERGED, ControllerStatus.STALLED})
#: statuses in which the controller holds the camera still, waiting to recover
HOLDING = frozenset(
    {
        ControllerStatus.FEATURES_LOST,
        ControllerStatus.GEOMETRY_FAILED,
        ControllerStatus.NON_POSITIVE_DEPTH,
        ControllerStatus.NUMERICAL_FAILURE,
        ControllerStatus.INVALID_INPUT,
        ControllerStatus.INITIAL_VIEW_MISMATCH,
    }
)


@dataclass
class ServoRun:
    """The outcome and log of a closed-loop run.

    ``status`` is the name of the last controller status (``"CONVERGED"``, ``"STALLED"``, ...) or
    ``"MAX_STEPS"``; ``steps`` holds the controller's results, whose ``"status"`` is a
    :class:`~vmserv.ControllerStatus`.
    """

    status: str
    steps: list[dict] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    goal: np.ndarray | None = None
    wall_time_s: float = 0.0
    #: the replans' record (:meth:`vmserv.control.replanning.Replanner.summary`), None when the
    #: run was not given a replanner
    replanning: dict | None = None

    def summary(self) -> dict:
        poses = np.array(self.poses) if self.poses else np.zeros((0, 4, 4))
        length = float(np.sum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)))
        rot = 0.0
        for a, b in zip(poses[:-1], poses[1:]):
            rot += rotation_angle(a[:3, :3].T @ b[:3, :3])
        out: dict[str, Any] = {
            "status": self.status,
            "iterations": len(self.steps),
            "path_length_m": length,
            "total_rotation_deg": float(np.degrees(rot)),
            "min_visible_points": int(min((s["num_tracked"] for s in self.steps), default=0)),
            "max_linear_speed_m_s": float(
                max((np.linalg.norm(s["twist"][:3]) for s in self.steps), default=0.0)
            ),
            "wall_time_s": self.wall_time_s,
        }
        if self.goal is not None and len(poses):
            t_err, r_err = pose_distance(poses[-1], self.goal)
            out["final_translation_error_m"] = t_err
            out["final_rotation_error_deg"] = r_err
        if self.replanning is not None:
            out.update(self.replanning)
        return out

    def save(self, out_dir: str | Path) -> Path:
        """Write ``log.json`` (per-step figures), ``poses.npy`` and ``summary.json``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        np.save(out / "poses.npy", np.array(self.poses))
        with open(out / "log.json", "w") as f:
            json.dump([_jsonable(s) for s in self.steps], f)
        with open(out / "summary.json", "w") as f:
            json.dump(self.summary(), f, indent=2)
        return out


def _jsonable(d: dict) -> dict:
    """A step's result as JSON values: arrays as lists, enumerations by name."""
    return {k: _json_value(v) for k, v in d.items()}


def _json_value(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, Enum):
        return v.name
    return v


def _check_loop(controller: Any, dt: float, max_steps: int) -> None:
    """``ValueError`` for a step count or a period out of range, or a period that is not the
    controller's (its stall test counts seconds in steps of it)."""
    check_int(max_steps, "max_steps", 1)
    check_number(dt, "dt", 0.0, above=True)
    ctl_dt = getattr(getattr(controller, "params", None), "dt", None)
    if ctl_dt is not None and abs(ctl_dt - dt) > 1e-9 * dt:
        raise ValueError(
            f"dt: the loop's period {dt} s is not the controller's dt {ctl_dt} s (its stall test "
            f"counts seconds in steps of it): make the controller with dt={dt}"
        )


def _recorded(
    run: ServoRun,
    k: int,
    res: dict,
    wMc: np.ndarray,
    image: np.ndarray,
    on_step: Callable[[int, dict, np.ndarray, np.ndarray], None] | None,
    bar: Progress,
) -> np.ndarray:
    """The step's pose and result appended to the run, passed to ``on_step`` and shown on the
    progress bar; its twist, checked finite."""
    twist = np.asarray(res["twist"], dtype=float)
    if not np.all(np.isfinite(twist)):  # the controller guarantees this; check anyway
        raise RuntimeError(f"step {k}: non-finite twist {twist}")
    run.poses.append(np.array(wMc))
    run.steps.append(dict(res))
    if on_step is not None:
        on_step(k, res, wMc, image)
    bar.update(1)
    bar.set_postfix_str(f"{res['status'].name} a={res['attracted']} tracked={res['num_tracked']}")
    return twist


def _replanned(
    replanner: Replanner,
    k: int,
    image: np.ndarray,
    controller: Any,
    res: dict,
    reason: str,
    robot_jacobian: Callable[[], tuple] | None,
) -> Any | None:
    """The controller of a new plan from this frame (the robot's Jacobian passed to it), or
    None when the replan gave no path."""
    new = replanner.replan(k, image, controller, res, reason)
    if new is not None and robot_jacobian is not None:
        new.set_robot_jacobian(*robot_jacobian())
    return new


def run_servo(
    controller: Any,
    robot: Robot,
    render: Callable[[np.ndarray], np.ndarray],
    *,
    dt: float = 0.04,
    max_steps: int = 4000,
    goal: np.ndarray | None = None,
    max_holding_steps: int = 100,
    frame_filter: Callable[[int, np.ndarray], np.ndarray] | None = None,
    on_step: Callable[[int, dict, np.ndarray, np.ndarray], None] | None = None,
    progress: bool = False,
    replanner: Replanner | None = None,
    on_replan: Callable[[int, Any], None] | None = None,
) -> ServoRun:
    """Run the loop until CONVERGED, STALLED, too long a hold, or ``max_steps``.

    Parameters
    ----------
    controller
        A bound ``vmserv._core.Controller`` (or anything with ``step(image) -> dict``).
    robot
        The robot; its ``pose()`` is the ground truth logged. One with ``robot_jacobian() ->
        (cVe, eJe, qdot_max, kind)`` (a mobile base: ``RobotKind.UNICYCLE``) has it passed to
        the controller (``set_robot_jacobian``): every twist is one the robot can execute.
    render
        wMc (4, 4) -> (H, W) uint8 camera image.
    frame_filter
        Optional (step, image) -> image, to inject faults (occlusion, noise, blank frames).
    on_step
        Optional callback (step, result, wMc, image), e.g. to write video frames.
    replanner
        Optional :class:`~vmserv.control.replanning.Replanner`: where the loop would stop with
        STALLED or after too long a hold, or when the path is lost (``PATH_LOST``, see that
        module), and while it has replans left, it plans again from the current frame; the
        loop goes on from the robot's pose with the new controller (that step's twist is not
        applied). Without one, or with none left, the loop is exactly the loop without.
    on_replan
        Optional callback (step, new controller) after each replan that gave a new path.
    """
    _check_loop(controller, dt, max_steps)
    robot_jacobian = getattr(robot, "robot_jacobian", None)
    if robot_jacobian is not None:
        controller.set_robot_jacobian(*robot_jacobian())
    run = ServoRun(status="MAX_STEPS", goal=goal)  # until the loop stops
    holding = lost = 0  # steps on end of a hold, of a lost path (with a replanner)
    t0 = time.perf_counter()
    bar = Progress(max_steps, "servo", "steps", enabled=progress, logger=_log)
    try:
        for k in range(max_steps):
            wMc = robot.pose()
            image = render(wMc) if frame_filter is None else frame_filter(k, render(wMc))
            res = controller.step(image)
            twist = _recorded(run, k, res, wMc, image, on_step, bar)
            status = res["status"]
            lost = lost + 1 if replanner is not None and replanner.observe(res) else 0
            holding = holding + 1 if status in HOLDING else 0
            stop = status in TERMINAL or holding > max_holding_steps
            lost_path = replanner is not None and lost >= replanner.lost_steps
            if status != ControllerStatus.CONVERGED and (stop or lost_path):
                if replanner is not None and replanner.can_replan:
                    reason = status.name if stop else PATH_LOST
                    new = _replanned(replanner, k, image, controller, res, reason, robot_jacobian)
                    lost = 0
                    if new is not None:
                        controller, holding = new, 0
                        if on_replan is not None:
                            on_replan(k, controller)
                        continue  # the next frame from the same pose, to the new controller
            if stop:
                run.status = status.name
                break
            robot.apply_twist(twist, dt)
    finally:
        bar.close()
        if replanner is not None:
            run.replanning = replanner.summary()
    run.wall_time_s = time.perf_counter() - t0
    return run
