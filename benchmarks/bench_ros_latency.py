"""The servo node's latency: from an image received to its twist published, beside the bare
controller step on the same frames, in one run.

1. Frames: a closed-loop run of the free camera on the default scene (the demo's start and goal,
   the demo's cached memory), ``--frames`` steps (default 1000) of 640x480; the controller is
   kept stepping past its goal (a convergence test it cannot meet, no stall test), so that every
   frame is a step.
2. Over ROS 2, in a private network namespace (vmserv.ros.isolation): a probe publishes the
   frames one at a time to ``vmserv ros servo`` (the same parameters) and waits for each twist;
   the node reports in its status the time from the image's arrival to its twist's publication
   (``latency_ms``).
3. In this process: a fresh controller steps through the same frames, timed.

Prints p50 and p99 of both and the node's addition at p50 (target: at most 1 ms). Run:
``.venv/bin/python benchmarks/bench_ros_latency.py [--frames N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the nodes have it (PLATFORM_NOTES)

#: controller parameters of both runs: no convergence, no stall, every frame a step
PARAMS = {"converged_translation": 1e-9, "stall_time": 1e5}
TARGET_ADDED_MS = 1.0


def record(n: int, out: Path) -> tuple[Path, Path, np.ndarray]:
    """(memory, desired image file, frames (n, 480, 640)) of the closed-loop run."""
    import cv2

    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.experiments.demo import prepare_memory
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.robots.free_camera import FreeFlyingCamera
    from vmserv.sim.scene import Scene

    sc = Scene.load("default")
    _, mem, _ = prepare_memory(sc, progress=False)
    start, goal = sc.demo["start"], sc.demo["goal"]
    desired = out / "desired.png"
    cv2.imwrite(str(desired), sc.render(goal))
    with VisualMemory.open(mem) as m:
        path = plan_path(m, sc.render(start), sc.render(goal))
    frames: list[np.ndarray] = []
    run_servo(
        make_controller(path, **PARAMS), FreeFlyingCamera(start), sc.render, max_steps=n,
        on_step=lambda k, r, wMc, img: frames.append(img),
    )  # fmt: skip
    return mem, desired, np.array(frames)


def bare_steps(mem: Path, desired: Path, frames: np.ndarray) -> list[float]:
    """ms of each controller step on the frames (planned from the first, as the node does)."""
    import cv2

    from vmserv.control.controller import make_controller
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory

    with VisualMemory.open(mem) as m:
        path = plan_path(m, frames[0], cv2.imread(str(desired), cv2.IMREAD_GRAYSCALE))
    ctl = make_controller(path, **PARAMS)
    out = []
    for f in frames:
        t0 = time.perf_counter()
        ctl.step(f)
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def over_ros(mem: str, desired: str, frames_file: str) -> dict:
    """Inside the namespace: the node, fed frame by frame; its statuses' latency_ms."""
    from vmserv.ros.isolation import require_private_network

    require_private_network()
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String

    from vmserv.ros.sim_node import camera_info_message
    from vmserv.sim.scene import Scene

    frames = np.load(frames_file)
    params = [f"{k}:={v}" for k, v in PARAMS.items()]
    cmd = [sys.executable, "-m", "vmserv.cli", "ros", "servo", "--memory", mem]
    cmd += ["--desired-image", desired, "--ros-args"] + sum((["-p", p] for p in params), [])
    servo = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("bench_probe")
    qos = QoSProfile(depth=10)
    statuses: list[dict] = []
    node.create_subscription(
        String, "/vmserv_servo/status", lambda m: statuses.append(json.loads(m.data)), qos
    )
    image_pub = node.create_publisher(Image, "camera/image_raw", qos)
    info_pub = node.create_publisher(CameraInfo, "camera/camera_info", qos)
    c = Scene.load("default").camera
    cam = {k: getattr(c, k) for k in ("px", "py", "u0", "v0", "width", "height")}
    try:
        while not (image_pub.get_subscription_count() and node.count_publishers("cmd_vel")):
            rclpy.spin_once(node, timeout_sec=0.05)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        latencies = []
        for k, f in enumerate(frames):
            stamp = node.get_clock().now().to_msg()
            stamp.sec, stamp.nanosec = k + 1, 0
            info_pub.publish(camera_info_message(cam, stamp))
            msg = Image()
            msg.header.stamp = stamp
            msg.height, msg.width = f.shape
            msg.encoding, msg.step, msg.data = "mono8", f.shape[1], f.tobytes()
            image_pub.publish(msg)
            want = (k + 1) * 1_000_000_000
            t_end = time.monotonic() + 60.0
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.01)
                got = [s for s in statuses if s.get("stamp_ns") == want and "latency_ms" in s]
                if got:
                    latencies.append((got[0]["latency_ms"], got[0].get("step_ms", np.nan)))
                    break
    finally:
        servo.terminate()
        servo.wait(timeout=20)
        node.destroy_node()
        rclpy.try_shutdown()
    return {"latency_ms": latencies, "statuses": [s["status"] for s in statuses[-3:]]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument(
        "--inner", nargs=3, metavar=("MEMORY", "DESIRED", "FRAMES"), help=argparse.SUPPRESS
    )
    a = ap.parse_args()
    if a.inner:
        print(json.dumps(over_ros(*a.inner)))
        return
    from vmserv.ros.isolation import isolated_command

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        print(f"recording {a.frames} frames of the default scene's closed loop ...", flush=True)
        mem, desired, frames = record(a.frames, out)
        np.save(out / "frames.npy", frames)
        print("the node, over ROS 2 in a private network namespace ...", flush=True)
        inner = [
            sys.executable,
            __file__,
            "--inner",
            str(mem),
            str(desired),
            str(out / "frames.npy"),
        ]
        res = subprocess.run(isolated_command(inner, 77), capture_output=True, text=True)
        if res.returncode != 0:
            sys.exit(f"the ROS run failed:\n{res.stderr[-3000:]}")
        ros = json.loads(res.stdout.strip().splitlines()[-1])
        print("the bare controller on the same frames ...", flush=True)
        bare = bare_steps(mem, desired, frames)
    lat = np.array(ros["latency_ms"][1:])  # the first image is located and planned on
    node, in_node = lat[:, 0], lat[:, 1]
    step = np.array(bare[1:])
    print(f"frames: {len(frames)} of {frames.shape[2]}x{frames.shape[1]}, answered over ROS: "
          f"{len(ros['latency_ms'])}")  # fmt: skip
    rows = (
        ("node: image in -> twist out", node),
        ("its controller step", in_node),
        ("the bare step, this process", step),
        ("node minus its step, a frame", node - in_node),
    )
    for name, v in rows:
        print(f"{name:30s} p50 {np.percentile(v, 50):7.2f} ms   p99 {np.percentile(v, 99):7.2f} ms")
    added = float(np.percentile(node - in_node, 50))
    verdict = "met" if added <= TARGET_ADDED_MS else "NOT met"
    print(f"the node adds {added:.2f} ms at p50 (target <= {TARGET_ADDED_MS} ms: {verdict})")


if __name__ == "__main__":
    main()
