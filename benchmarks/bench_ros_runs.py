"""Closed loops over ROS 2 beside the same runs in one process.

Three runs, each with the simulator node and the servo node as two processes in a private
network namespace (vmserv.ros.launch), and the same task run by ``run_servo`` in this process:

- the free camera on the default scene, the demo's start and goal, ``--lockstep``;
- the same at 25 Hz without lockstep (the robot moves with the last twist received);
- the mobile base under the ceiling, the last 3.5 m of the L, ``--lockstep``.

Prints, for each: status, controller steps, path length and final error (the simulator's truth,
at the image the servo stopped on) over ROS and in one process, and the largest difference
between the two runs' poses, image by image (at 25 Hz the images are not the steps: the first
image's planning lets images go by). Run:
``.venv/bin/python benchmarks/bench_ros_runs.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from vmserv.control.controller import make_controller  # noqa: E402
from vmserv.control.servo import run_servo  # noqa: E402
from vmserv.experiments.demo import MOBILE_TOLERANCES, prepare_memory  # noqa: E402
from vmserv.geometry.poses import format_pose, pose_distance, pose_from_vector  # noqa: E402
from vmserv.memory.planning import plan_path  # noqa: E402
from vmserv.memory.visual_memory import VisualMemory  # noqa: E402
from vmserv.robots.mobile_base import mount_from_start  # noqa: E402
from vmserv.robots.registry import make_robot  # noqa: E402
from vmserv.ros.isolation import isolated_command  # noqa: E402
from vmserv.ros.launch import servo_argv, sim_argv  # noqa: E402
from vmserv.sim.scene import Scene  # noqa: E402


def over_ros(out: Path, scene: str, mem: Path, start, goal, robot: str, sim_opts, params) -> dict:
    cv2.imwrite(str(out / "desired.png"), Scene.load(scene).render(goal))
    sim_options = ["--out", str(out / "sim"), *sim_opts]
    spec = {
        "processes": {
            "servo": servo_argv(mem, out / "desired.png", robot, params),
            "sim": sim_argv(scene, start, robot, *sim_options),
        },
        "timeout_s": 900,
        "log_dir": str(out / "logs"),
    }
    (out / "launch.json").write_text(json.dumps(spec))
    cmd = [sys.executable, "-m", "vmserv.ros.launch", str(out / "launch.json")]
    subprocess.run(isolated_command(cmd, 61), check=True, capture_output=True)
    res = json.loads((out / "launch.result.json").read_text())
    final = next((s for s in res["statuses"] if s.get("stopped")), None)
    poses = np.load(out / "sim" / "poses.npy")
    dt = json.loads((out / "sim" / "sim.json").read_text())["dt"]
    # the run ends at the image the servo stopped on: the k-th image is stamped (k + 1) dt
    n = round(final["stamp_ns"] * 1e-9 / dt) if final else len(poses)
    steps = final["step"] + 1 if final else 0
    return {
        "status": final["status"] if final else "NOT_STOPPED",
        "poses": poses[:n],
        "steps": steps,
    }


def in_process(scene: str, mem: Path, start, goal, robot: str, params) -> dict:
    sc = Scene.load(scene)
    with VisualMemory.open(mem) as m:
        path = plan_path(m, sc.render(start), sc.render(goal))
    rob = make_robot(robot, start)
    try:
        run = run_servo(make_controller(path, **params), rob, sc.render, goal=goal, max_steps=3000)
    finally:
        getattr(rob, "close", lambda: None)()
    return {"status": run.status, "poses": np.array(run.poses), "steps": len(run.poses)}


def row(name: str, r: dict, goal) -> str:
    P = r["poses"]
    length = float(np.sum(np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)))
    t, a = pose_distance(P[-1], goal)
    error = f"{1e3 * t:6.2f} mm {a:5.2f} deg"
    return f"{name:42s} {r['status']:10s} {r['steps']:5d} {length:7.3f} m {error}"


def main() -> None:
    default, ceiling = Scene.load("default"), Scene.load("ceiling")
    _, mem_default, _ = prepare_memory(default, progress=False)
    _, mem_ceiling, _ = prepare_memory(ceiling, progress=False)
    leg = (
        pose_from_vector([0.5, 3.0, 0.3, 0, 0, 0]),
        pose_from_vector([3.0, 4.0, 0.3, 0, 0, -np.pi / 2]),
    )
    mobile = dict(MOBILE_TOLERANCES, plane_distance=2.1)
    mount = {"camera_mount": format_pose(mount_from_start(leg[0])[1], 17)}
    runs = [
        ("default, camera, lockstep", "default", mem_default, default.demo["start"],
         default.demo["goal"], "camera", ["--lockstep"], {}, {}),
        ("default, camera, 25 Hz", "default", mem_default, default.demo["start"],
         default.demo["goal"], "camera", ["--rate", "25"], {}, {}),
        ("ceiling L's end, mobile, lockstep", "ceiling", mem_ceiling, leg[0], leg[1], "mobile",
         ["--lockstep"], mobile, mount),
    ]  # fmt: skip
    print(f"{'run':42s} {'status':10s} {'steps':>5s} {'path':>9s} {'final error':>17s}")
    for name, scene, mem, start, goal, robot, sim_opts, params, node_only in runs:
        with tempfile.TemporaryDirectory() as tmp:
            ros = over_ros(
                Path(tmp), scene, mem, start, goal, robot, sim_opts, {**params, **node_only}
            )
        one = in_process(scene, mem, start, goal, robot, params)
        print(row(f"{name} (ROS 2)", ros, goal), flush=True)
        print(row(f"{name} (one process)", one, goal))
        n = min(len(ros["poses"]), len(one["poses"]))
        diff = float(np.abs(ros["poses"][:n] - one["poses"][:n]).max())
        print(f"{'':42s} largest pose difference over {n} steps: {diff:.3g}", flush=True)


if __name__ == "__main__":
    main()
