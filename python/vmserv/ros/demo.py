"""``vmserv ros demo``: the simulator node and the servo node as two processes, over ROS 2.

The default scene's memory is prepared as ``vmserv demo`` prepares it (the same cache); the
desired image is rendered at the scene's demo goal and written to the output folder. Then, in a
private network namespace (:mod:`vmserv.ros.isolation`), :mod:`vmserv.ros.launch` starts
``vmserv ros sim`` (lockstep: reproducible) and ``vmserv ros servo`` with the free camera and
stops both when the servo reports that it has stopped. Written: ``summary.json`` (the status,
the ground-truth final error from the simulator's poses, the path length, the steps, the
node's latency from an image to its twist), ``camera_path_3d.png``, ``trajectory_2d.png``,
``status.jsonl`` (every status the servo published), ``sim/`` (poses, commands) and the nodes'
logs in ``logs/``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.ros.isolation import isolated_command, isolation_problem
from vmserv.ros.launch import servo_argv, sim_argv

__all__ = ["run_ros_demo"]


def run_ros_demo(
    out_dir: str | Path,
    *,
    scene: str = "default",
    max_steps: int = 4000,
    timeout_s: float = 900.0,
    progress: bool = True,
    cache_dir: str | Path | None = None,
    domain_id: int | None = None,
) -> dict[str, Any]:
    """Run the demonstration over ROS 2; returns the summary (also ``out_dir/summary.json``)."""
    import cv2

    from vmserv.control.servo import ServoRun
    from vmserv.experiments import figures
    from vmserv.experiments.demo import prepare_memory
    from vmserv.sim.scene import Scene

    problem = isolation_problem()
    if problem is not None:
        raise RuntimeError(f"vmserv ros demo runs its nodes in a private network: {problem}")
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    sc = Scene.load(scene)
    if "start" not in sc.demo or "goal" not in sc.demo:
        raise ValueError(f"scene {scene!r} has no demo start and goal poses")
    start, goal = sc.demo["start"], sc.demo["goal"]
    _, mem, _ = prepare_memory(
        sc, cache_dir=Path(cache_dir) if cache_dir else None, progress=progress
    )
    desired = out / "desired.png"
    cv2.imwrite(str(desired), sc.render(goal))
    scene_arg = str(sc.path) if sc.path is not None else scene
    sim_options = ["--lockstep", "--max-steps", str(max_steps), "--out", str(out / "sim")]
    spec = {
        "processes": {
            "sim": sim_argv(scene_arg, start, "camera", *sim_options),
            "servo": servo_argv(mem, desired, "camera"),
        },
        "timeout_s": timeout_s,
        "log_dir": str(out / "logs"),
    }
    spec_file = out / "launch.json"
    spec_file.write_text(json.dumps(spec, indent=2) + "\n")
    domain = domain_id if domain_id is not None else 1 + os.getpid() % 200
    t0 = time.perf_counter()
    cmd = isolated_command([sys.executable, "-m", "vmserv.ros.launch", str(spec_file)], domain)
    res = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    result_file = spec_file.with_suffix(".result.json")
    if res.returncode != 0 or not result_file.is_file():
        raise RuntimeError(f"vmserv ros demo: the launch failed: {res.stderr.strip()[-2000:]}")
    result = json.loads(result_file.read_text())
    statuses = result["statuses"]
    with open(out / "status.jsonl", "w") as f:
        for s in statuses:
            f.write(json.dumps(s) + "\n")
    poses = np.load(out / "sim" / "poses.npy")
    final = next((s for s in reversed(statuses) if s.get("stopped")), None)
    run = ServoRun(status=final["status"] if final else "NOT_STOPPED", poses=list(poses), goal=goal)
    latencies = [s["latency_ms"] for s in statuses if "latency_ms" in s]
    figures.plot_camera_path_3d(poses, out / "camera_path_3d.png", sc, goal=goal)
    figures.plot_trajectories_2d(
        {"camera over ROS 2": poses}, out / "trajectory_2d.png", scene=sc,
        title="camera trajectory over the scene (ROS 2 nodes)",
    )  # fmt: skip
    summary = _summary(run, poses, result, final, latencies, wall)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _summary(
    run: Any, poses: np.ndarray, result: dict, final: dict | None, latencies: list, wall: float
) -> dict[str, Any]:
    from vmserv.geometry.poses import pose_distance

    length = float(np.sum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)))
    t_err, r_err = pose_distance(poses[-1], run.goal)
    out: dict[str, Any] = {
        "status": run.status,
        "reason": final.get("reason") if final else None,
        "images": int(len(poses)),
        "controller_steps": final["step"] + 1 if final else None,
        "path_length_m": length,
        "final_translation_error_m": t_err,
        "final_rotation_error_deg": r_err,
        "node_latency_ms_p50": float(np.percentile(latencies, 50)) if latencies else None,
        "node_latency_ms_p99": float(np.percentile(latencies, 99)) if latencies else None,
        "ended_by": result["ended_by"],
        "returncodes": result["returncodes"],
        "wall_time_s": wall,
    }
    return out
