"""Scenarios of the ROS 2 tests, run by ros_harness.run_scenario inside a private network
namespace: ``python ros_scenarios.py NAME ARGS_JSON``. Each starts real nodes as processes
(``python -m vmserv.cli ros ...``), drives or watches them through a probe node, and prints one
JSON line of what it saw. The test asserts; the scenario only records."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np

from vmserv.ros.isolation import require_private_network

require_private_network()  # before any ROS context: nothing leaves the namespace

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from vmserv.geometry.poses import parse_pose  # noqa: E402
from vmserv.ros.sim_node import camera_info_message  # noqa: E402
from vmserv.sim.scene import Scene  # noqa: E402

VMSERV = [sys.executable, "-m", "vmserv.cli"]
#: every node process started, killed if the scenario fails
STARTED: list[subprocess.Popen] = []
RELIABLE = QoSProfile(depth=100)


def key(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Probe(Node):
    """Records every cmd_vel, status and (optionally) image, with its arrival time."""

    def __init__(self, images: bool = False, node: str = "vmserv_servo") -> None:
        super().__init__("probe")
        self.node_name = node
        self.t0 = time.monotonic()
        self.cmds: list[dict] = []
        self.statuses: list[dict] = []
        self.images: list[int] = []
        self.create_subscription(TwistStamped, "cmd_vel", self._cmd, RELIABLE)
        self.create_subscription(String, f"/{node}/status", self._status, RELIABLE)
        if images:
            self.create_subscription(
                Image, "camera/image_raw", lambda m: self.images.append(key(m.header.stamp)), 100
            )

    def _cmd(self, m: TwistStamped) -> None:
        t, r = m.twist.linear, m.twist.angular
        self.cmds.append(
            {
                "stamp": key(m.header.stamp),
                "frame_id": m.header.frame_id,
                "twist": [t.x, t.y, t.z, r.x, r.y, r.z],
                "t": time.monotonic() - self.t0,
            }
        )

    def _status(self, m: String) -> None:
        s = json.loads(m.data)
        s["t"] = time.monotonic() - self.t0
        self.statuses.append(s)

    def wait_for_servo(self, seconds: float = 60.0) -> None:
        """Until the servo's cmd_vel and status publishers are discovered (and a margin for
        their matching)."""
        found = self.spin_for(
            seconds,
            until=lambda: (
                self.count_publishers("cmd_vel")
                and self.count_publishers(f"/{self.node_name}/status")
            ),
        )
        if not found:
            raise RuntimeError("the servo node's publishers were not discovered")
        self.spin_for(0.5)

    def spin_for(self, seconds: float, until=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.01)
            if until is not None and until():
                return True
        return False


def stop(proc: subprocess.Popen, probe: Probe, seconds: float = 20.0) -> int:
    """SIGINT, spinning the probe while the process ends; its exit status."""
    proc.send_signal(signal.SIGINT)
    end = time.monotonic() + seconds
    while proc.poll() is None and time.monotonic() < end:
        rclpy.spin_once(probe, timeout_sec=0.01)
    if proc.poll() is None:
        proc.kill()
    probe.spin_for(0.3)
    return proc.wait()


def start(argv: list[str]) -> subprocess.Popen:
    STARTED.append(subprocess.Popen(argv))
    return STARTED[-1]


def servo_command(a: dict, *ros: str) -> list[str]:
    cmd = VMSERV + ["ros", "servo", "--memory", a["memory"], "--desired-image", a["desired"]]
    return cmd + ["--ros-args", *ros]


# ---------------------------------------------------------------------- closed loop


def closed_loop(a: dict) -> dict:
    """The sim node (lockstep) and the servo node until the servo stops."""
    rclpy.init()
    probe = Probe(images=True)
    servo = start(servo_command(a))
    probe.wait_for_servo()  # then no answer is published before the probe hears it
    sim = start(
        VMSERV + ["ros", "sim", a["scene"], "--start", a["start"], "--lockstep"]
        + ["--max-steps", str(a["max_steps"]), "--out", a["out"]]
    )  # fmt: skip
    probe.spin_for(a["wait_s"], until=lambda: probe.statuses and probe.statuses[-1]["stopped"])
    probe.spin_for(0.5)
    codes = {"sim": stop(sim, probe)}
    probe.spin_for(0.5)  # the answers to the sim's last images
    codes["servo"] = stop(servo, probe)
    return {"images": probe.images, "cmds": probe.cmds, "statuses": probe.statuses,
            "returncodes": codes}  # fmt: skip


def repeat_loop(a: dict) -> dict:
    """The sim node (lockstep, the mobile base, its odometry) and the repeat node on a taught
    route until the repeat stops."""
    rclpy.init()
    probe = Probe(images=True, node="vmserv_repeat")
    repeat = start(VMSERV + ["ros", "repeat", a["teach"], "--ros-args", *a.get("ros", [])])
    probe.wait_for_servo()
    sim = start(
        VMSERV + ["ros", "sim", a["scene"], "--start", a["start"], "--robot", "mobile"]
        + ["--lockstep", "--max-steps", str(a["max_steps"]), "--out", a["out"]]
    )  # fmt: skip
    probe.spin_for(a["wait_s"], until=lambda: probe.statuses and probe.statuses[-1]["stopped"])
    probe.spin_for(0.5)
    codes = {"sim": stop(sim, probe)}
    probe.spin_for(0.5)
    codes["repeat"] = stop(repeat, probe)
    return {"images": probe.images, "cmds": probe.cmds, "statuses": probe.statuses,
            "returncodes": codes}  # fmt: skip


# ---------------------------------------------------------------------- the servo alone


class Camera:
    """The probe's camera: publishes camera_info then the image, with one stamp."""

    def __init__(self, probe: Probe, scene: Scene) -> None:
        self.probe, self.scene = probe, scene
        c = scene.camera
        self.cam = {k: getattr(c, k) for k in ("px", "py", "u0", "v0", "width", "height")}
        self.info_pub = probe.create_publisher(CameraInfo, "camera/camera_info", RELIABLE)
        self.image_pub = probe.create_publisher(Image, "camera/image_raw", RELIABLE)

    def send(self, k: int, grey: np.ndarray, kind: str) -> int:
        stamp = self.probe.get_clock().now().to_msg()
        stamp.sec, stamp.nanosec = k + 1, 0
        info = camera_info_message(self.cam, stamp)
        if kind == "nan_k":
            info.k = [float("nan")] + list(info.k)[1:]
        if kind == "k_mismatch":
            info.k = [500.0] + list(info.k)[1:]
        img = Image()
        img.header.stamp, img.header.frame_id = stamp, "camera_optical_frame"
        img.height, img.width = grey.shape
        img.encoding, img.step, data = "mono8", grey.shape[1], grey
        if kind == "rgb8":
            img.encoding, img.step = "rgb8", 3 * grey.shape[1]
            data = np.repeat(grey[..., None], 3, axis=2)
        elif kind == "bad_encoding":
            img.encoding, img.step = "yuv422", 2 * grey.shape[1]
            data = np.zeros((grey.shape[0], 2 * grey.shape[1]), np.uint8)
        elif kind == "wrong_size":
            data = grey[::2, ::2].copy()
            img.height, img.width = data.shape
            img.step = data.shape[1]
        img.data = b"" if kind == "empty" else np.ascontiguousarray(data).tobytes()
        self.info_pub.publish(info)
        self.probe.spin_for(0.05)  # camera_info first, as a driver sends it
        self.image_pub.publish(img)
        return key(stamp)


def servo_alone(a: dict) -> dict:
    """The servo node fed by the probe: each kind of frame in turn, a pause, then SIGINT."""
    rclpy.init()
    probe = Probe()
    cam = Camera(probe, Scene.load(a["scene"]))
    # final_gain:=1, an integer for a float parameter, is read as 1.0
    params = ["-p", f"image_timeout_s:={a['image_timeout_s']}", "-p", "final_gain:=1"]
    servo = start(servo_command(a, *params))
    probe.spin_for(60.0, until=lambda: cam.image_pub.get_subscription_count() > 0)
    probe.wait_for_servo()
    grey = cam.scene.render(parse_pose(a["start"]))
    answers = []
    for k, kind in enumerate(a["frames"]):
        stamp = cam.send(k, grey, kind)
        n = len(probe.cmds)
        probe.spin_for(
            60.0, until=lambda s=stamp, n=n: any(c["stamp"] == s for c in probe.cmds[n:])
        )
        probe.spin_for(0.1)  # its status follows the twist
        answers.append({"kind": kind, "stamp": stamp})
    t_last = probe.cmds[-1]["t"] if probe.cmds else 0.0
    probe.spin_for(a["pause_s"])  # no image: the watchdog
    stamp = cam.send(len(a["frames"]), grey, "good")
    probe.spin_for(30.0, until=lambda: any(c["stamp"] == stamp for c in probe.cmds))
    answers.append({"kind": "good", "stamp": stamp})
    probe.spin_for(0.3)
    n_before_signal = len(probe.cmds)
    code = stop(servo, probe)
    return {"answers": answers, "cmds": probe.cmds, "statuses": probe.statuses,
            "t_last_answer": t_last, "after_signal": probe.cmds[n_before_signal:],
            "returncode": code}  # fmt: skip


def bad_parameters(a: dict) -> dict:
    """The servo node (the repeat node when ``teach`` is given) started with each set of bad
    parameters: its exit status and last line."""
    out = []
    for params in a["cases"]:
        ros = sum((["-p", p] for p in params), [])
        if "teach" in a:
            argv = VMSERV + ["ros", "repeat", a["teach"], "--ros-args", *ros]
        else:
            argv = servo_command(a, *ros)
        res = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        lines = res.stderr.strip().splitlines()
        out.append({"params": params, "code": res.returncode, "last": lines[-1] if lines else ""})
    return {"cases": out}


SCENARIOS = {
    "closed_loop": closed_loop,
    "repeat_loop": repeat_loop,
    "servo_alone": servo_alone,
    "bad_parameters": bad_parameters,
}

if __name__ == "__main__":
    try:
        result = SCENARIOS[sys.argv[1]](json.loads(sys.argv[2]))
    finally:
        for p in STARTED:
            if p.poll() is None:
                p.kill()
        rclpy.try_shutdown()
    print(json.dumps(result))
