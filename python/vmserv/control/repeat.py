"""Repeat a taught route in the simulator: the mobile base, its camera's frames (under run
conditions if given), the route follower's commands, and what the run measured against the
simulator's truth.

The run folder, as ``vmserv servo`` writes one: ``summary.json`` (status, steps, the final error
to the end key frame's true pose, the lateral deviation from the taught path, the key frames
passed, the step's cost), ``poses.npy`` (wMc a step), ``base.npy`` (the base's x, y, theta a
step) and ``steps.jsonl`` (each step's answer).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.control.route_follower import FollowerStatus, RouteFollower
from vmserv.memory.taught_route import TaughtRoute, base_pose
from vmserv.memory.visual_memory import VisualMemory
from vmserv.progress import Progress
from vmserv.robots.registry import make_robot
from vmserv.schema import check_number
from vmserv.sim.conditions import Conditions, RunView
from vmserv.sim.route import distance_to_polyline
from vmserv.sim.scene import Scene

__all__ = ["REJOIN_DISTANCE", "repeat_route"]

log = logging.getLogger(__name__)

REJOIN_DISTANCE = 3.0  # m: the deviation "once the route is rejoined" is measured after this


def _heading(M: np.ndarray) -> float:
    return math.atan2(M[1, 0], M[0, 0])


def repeat_route(
    teach_dir: str | Path,
    scene: Scene,
    *,
    start: tuple[float, float, float] | None = None,
    to: int | None = None,
    conditions: Conditions | None = None,
    speed: float | None = None,
    rate: float = 25.0,
    out: str | Path | None = None,
    max_seconds: float | None = None,
    progress: bool = False,
    seed: int = 0,
) -> dict[str, Any]:
    """Repeat the route taught in ``teach_dir`` in ``scene`` from the base pose ``start``
    ((x, y, theta); default the taught start); the run's summary (also ``out/summary.json``)."""
    route = TaughtRoute.load(teach_dir)
    rate = check_number(rate, "rate", 1.0, 1000.0)
    dt = 1.0 / rate
    x0, y0, th0 = route.keyframes[0].odometry if start is None else start
    for name, v in (("start x", x0), ("start y", y0), ("start heading", th0)):
        check_number(v, name)
    start_wMc = base_pose(x0, y0, th0) @ route.eMc
    conditions = conditions or Conditions()
    recording = Path(route.extra.get("recording", route.folder / "recording"))
    truth = np.load(recording / "truth.npy") if (recording / "truth.npy").is_file() else None
    with VisualMemory.open(route.memory_folder) as vm:
        follower = RouteFollower(route, vm, to=to, speed=speed, dt=dt)
        end = follower.end
        goal_wMc = route.wMc(end)
        view = RunView(scene, conditions, start=start_wMc, goal=goal_wMc, seed=seed)
        robot = make_robot("mobile", start_wMc)
        J = robot.cVe @ robot.eJe
        limit = max_seconds or 3.0 * (route.arc_length[end] + 5.0) / follower.speed + 30.0
        poses, bases, answers = [], [], []
        t0 = time.perf_counter()
        try:
            image = view(robot.pose())
            k0 = follower.start(image)
            status = FollowerStatus.FOLLOWING
            odometry = (0.0, 0.0)  # the wheels' (v, omega) over the last period
            with Progress(
                int(limit * rate), "repeat", "steps", enabled=progress, logger=log
            ) as bar:
                for _ in range(int(limit * rate)):
                    poses.append(robot.pose())
                    bases.append(robot.base_state)
                    a = follower.step(image, odometry)
                    answers.append(a.record())
                    status = a.status
                    bar.update(1)
                    if status.done:
                        break
                    robot.apply_twist(J @ np.array([a.v, a.omega]), dt)
                    odometry = tuple(float(u) for u in robot.last_step.executed)
                    image = view(robot.pose())
                    if len(answers) % 25 == 0:
                        bar.set_postfix_str(f"key frame {a.keyframe}/{end}, {a.tracked} tracked")
                else:
                    status = "TIMEOUT"
            poses.append(robot.pose())
            bases.append(robot.base_state)
        finally:
            robot.close()
        seconds = time.perf_counter() - t0
    summary = _summary(route, truth, end, k0, str(status), poses, bases, answers, conditions)
    summary.update(
        {
            "start": [x0, y0, th0],
            "speed_m_s": follower.speed,
            "rate_hz": rate,
            "wall_seconds": seconds,
            "keyframes_passed": follower.passed,
        }
    )
    if out is not None:
        _write_run(Path(out), summary, poses, bases, answers)
    return summary


def _summary(route, truth, end, k0, status, poses, bases, answers, conditions) -> dict[str, Any]:
    P = np.array(poses)
    B = np.array(bases)
    s: dict[str, Any] = {
        "status": status,
        "steps": len(answers),
        "end_keyframe": end,
        "start_keyframe": k0,
        "keyframes": len(route),
        "conditions": conditions.to_dict(),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(B[:, :2], axis=0), axis=1))),
        "fewest_tracked": int(min((a["tracked"] for a in answers), default=0)),
        "holding_steps": int(sum(a["status"] == "HOLDING" for a in answers)),
        "reacquisitions": int(sum(bool(a["reacquired"]) for a in answers)),
    }
    ms = np.array([a["step_ms"] for a in answers if a["status"] != "ARRIVED"])
    if len(ms):
        s["step_ms"] = {
            "median": float(np.median(ms)),
            "p95": float(np.percentile(ms, 95)),
            "max": float(ms.max()),
            "rate_hz": float(1000.0 / np.mean(ms)),
        }
        by_kf: dict[int, list[float]] = {}
        for a in answers:
            by_kf.setdefault(int(a["keyframe"]), []).append(a["step_ms"])
        s["step_ms_by_keyframe"] = {str(k): float(np.median(v)) for k, v in sorted(by_kf.items())}
    if truth is not None:  # the simulator's truth of the teach: the taught path, the goal
        frame = route.keyframes[end].frame
        goal = truth[frame]
        final = P[-1]
        s["final_error_m"] = float(np.linalg.norm(final[:2, 3] - goal[:2, 3]))
        cam_heading = math.atan2(final[1, 2], final[0, 2]) - math.atan2(goal[1, 2], goal[0, 2])
        s["final_error_deg"] = abs(math.degrees(math.remainder(cam_heading, 2 * math.pi)))
        d = distance_to_polyline(B[:, :2], route.true_base_path(0, end))
        travelled = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(B[:, :2], axis=0), axis=1))]
        )
        later = d[travelled >= REJOIN_DISTANCE]
        s["lateral_deviation_m"] = {
            "max": float(d.max()),
            "rms": float(np.sqrt(np.mean(d**2))),
            "start": float(d[0]),
            "max_after_rejoin": float(later.max()) if len(later) else None,
            "rms_after_rejoin": float(np.sqrt(np.mean(later**2))) if len(later) else None,
        }
    return s


def _write_run(out: Path, summary, poses, bases, answers) -> None:
    out.mkdir(parents=True, exist_ok=True)
    np.save(out / "poses.npy", np.array(poses))
    np.save(out / "base.npy", np.array(bases))
    with open(out / "steps.jsonl", "w") as f:
        for a in answers:
            f.write(json.dumps(a) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
