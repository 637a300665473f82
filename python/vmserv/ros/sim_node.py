"""The simulator as a node ``vmserv_sim``: a scene's camera on a robot, driven by ``cmd_vel``.

Publishes ``camera/image_raw`` (``sensor_msgs/Image``, mono8), ``camera/camera_info`` (the
scene's pinhole camera, ``frame_id`` ``camera_optical_frame``: REP 103's optical frame, z
forward, x right, y down) and ``~/pose`` (``geometry_msgs/PoseStamped``, the true camera pose
wMc in ``map``, for evaluation only), and for ``mobile`` ``odom`` (``nav_msgs/Odometry``: the
base's pose and the (v, omega) its wheels executed over the last step); applies ``cmd_vel``
(``geometry_msgs/TwistStamped``: a camera twist for ``camera``, the base's ``linear.x`` and
``angular.z`` for ``mobile``) to the robot. Stamps are the simulation's time, ``(k + 1) dt`` for
the k-th image.

- ``lockstep``: the first image waits for a subscriber, and the next image is published only
  when the command for the last one (a ``cmd_vel`` with its stamp) has come, or after
  ``timeout_s`` (then the robot holds still for that step; the first image's command may take
  :data:`FIRST_COMMAND_TIMEOUT_S`, the servo plans on it); the run is then the in-process
  loop's, step by step.
- otherwise the robot moves at ``rate`` Hz with the last command received (zero when none has
  come for ``timeout_s``), as a real robot does.

With ``out``, the run is written when the node stops: ``poses.npy`` (wMc of every image),
``commands.npy`` (the command applied after it) and ``sim.json``.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo, Image

from vmserv.geometry.poses import quaternion_from_rotation
from vmserv.robots.registry import make_robot

__all__ = ["NODE_NAME", "OPTICAL_FRAME", "SimNode", "camera_info_message", "run_sim_node"]

_log = logging.getLogger(__name__)

NODE_NAME = "vmserv_sim"
OPTICAL_FRAME = "camera_optical_frame"
WORLD_FRAME = "map"
#: lockstep: how long the first image's command may take (the servo locates and plans on it)
FIRST_COMMAND_TIMEOUT_S = 60.0


def camera_info_message(camera: dict, stamp: Any, frame_id: str = OPTICAL_FRAME) -> CameraInfo:
    """The ``sensor_msgs/CameraInfo`` of a pinhole camera mapping (px, py, u0, v0, size)."""
    msg = CameraInfo()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.width, msg.height = int(camera["width"]), int(camera["height"])
    px, py, u0, v0 = (float(camera[k]) for k in ("px", "py", "u0", "v0"))
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [px, 0.0, u0, 0.0, py, v0, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [px, 0.0, u0, 0.0, 0.0, py, v0, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


class SimNode:
    """The simulator node (see the module). Built by :func:`run_sim_node`."""

    def __init__(
        self,
        node: Node,
        scene: Any,
        start: np.ndarray,
        *,
        robot: str = "camera",
        rate: float = 25.0,
        lockstep: bool = False,
        timeout_s: float = 1.0,
    ) -> None:
        self.node, self.scene, self.kind = node, scene, robot
        self.robot = make_robot(robot, start)
        self._J = None
        if robot == "mobile":  # cmd_vel is the base's (v, omega): the camera twist is J qdot
            cVe, eJe = self.robot.robot_jacobian()[:2]
            self._J = cVe @ eJe
        self.dt, self.lockstep, self.timeout_s = 1.0 / rate, lockstep, timeout_s
        c = scene.camera
        self.camera = {k: getattr(c, k) for k in ("px", "py", "u0", "v0", "width", "height")}
        self.image_pub = node.create_publisher(Image, "camera/image_raw", 1)
        self.info_pub = node.create_publisher(CameraInfo, "camera/camera_info", 1)
        self.pose_pub = node.create_publisher(PoseStamped, "~/pose", 10)
        self.odom_pub = node.create_publisher(Odometry, "odom", 10) if robot == "mobile" else None
        node.create_subscription(TwistStamped, "cmd_vel", self._on_cmd, 10)
        self.k = 0
        self._cmd: tuple[tuple[int, int], np.ndarray, float] | None = None
        self.poses: list[np.ndarray] = []
        self.commands: list[np.ndarray] = []
        self.late = 0

    def _on_cmd(self, msg: TwistStamped) -> None:
        t, r = msg.twist.linear, msg.twist.angular
        if self._J is not None:
            twist = self._J @ np.array([t.x, r.z])
        else:
            twist = np.array([t.x, t.y, t.z, r.x, r.y, r.z])
        if np.all(np.isfinite(twist)):
            stamp = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
            self._cmd = (stamp, twist, time.monotonic())

    def stamp(self, k: int) -> Any:
        ns = int(round((k + 1) * self.dt * 1e9))
        s = self.node.get_clock().now().to_msg()
        s.sec, s.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        return s

    def publish(self) -> tuple[int, int]:
        """Render and publish the k-th image, its camera_info and its true pose."""
        wMc = self.robot.pose()
        stamp = self.stamp(self.k)
        img = np.ascontiguousarray(self.scene.render(wMc))
        msg = Image()
        msg.header.stamp, msg.header.frame_id = stamp, OPTICAL_FRAME
        msg.height, msg.width = img.shape
        msg.encoding, msg.is_bigendian, msg.step = "mono8", 0, img.shape[1]
        msg.data = img.tobytes()
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = stamp, WORLD_FRAME
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, wMc[:3, 3])
        q = quaternion_from_rotation(wMc[:3, :3])  # (x, y, z, w)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = map(float, q)
        self.info_pub.publish(camera_info_message(self.camera, stamp))
        self.image_pub.publish(msg)
        self.pose_pub.publish(pose)
        self.poses.append(np.array(wMc))
        return int(stamp.sec), int(stamp.nanosec)

    def apply(self, twist: np.ndarray) -> None:
        self.commands.append(np.array(twist))
        self.robot.apply_twist(twist, self.dt)
        self.k += 1
        if self.odom_pub is not None:
            self.publish_odometry()

    def publish_odometry(self) -> None:
        """The base's odometry after a step (REP 105: ``odom`` -> ``base_link``): its (x, y,
        theta) and the (v, omega) its wheels executed, stamped with the next image's time."""
        x, y, theta = self.robot.base_state
        v, w = (float(u) for u in self.robot.last_step.executed)
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id = self.stamp(self.k), "odom"
        msg.child_frame_id = "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        msg.pose.pose.orientation.z = math.sin(0.5 * theta)
        msg.pose.pose.orientation.w = math.cos(0.5 * theta)
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, w
        self.odom_pub.publish(msg)

    def wait_for_peers(self, stop: list) -> None:
        """Wait until the image has a subscriber and cmd_vel a publisher (lockstep: the first
        image is not lost to discovery)."""
        t_say = time.monotonic() + 5.0
        while not stop and not (
            self.image_pub.get_subscription_count() and self.node.count_publishers("cmd_vel")
        ):
            rclpy.spin_once(self.node, timeout_sec=0.05)
            if time.monotonic() > t_say:
                _log.info("%s: waiting for a subscriber of camera/image_raw", NODE_NAME)
                t_say += 30.0

    def step_lockstep(self, stop: list) -> None:
        key = self.publish()
        t0 = time.monotonic()
        # the first image's command comes after the servo has located and planned
        timeout = self.timeout_s if self.k else max(self.timeout_s, FIRST_COMMAND_TIMEOUT_S)
        while not stop and time.monotonic() - t0 < timeout:
            if self._cmd is not None and self._cmd[0] == key:
                break
            rclpy.spin_once(self.node, timeout_sec=0.01)
        if self._cmd is not None and self._cmd[0] == key:
            self.apply(self._cmd[1])
        else:
            self.late += 1
            self.apply(np.zeros(6))

    def step_rate(self, stop: list) -> None:
        t_next = time.monotonic() + self.dt
        self.publish()
        while not stop and time.monotonic() < t_next:
            rclpy.spin_once(self.node, timeout_sec=max(0.0, t_next - time.monotonic()))
        fresh = self._cmd is not None and time.monotonic() - self._cmd[2] < self.timeout_s
        self.apply(self._cmd[1] if fresh else np.zeros(6))

    def save(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        np.save(out / "poses.npy", np.array(self.poses))
        np.save(out / "commands.npy", np.array(self.commands))
        info = {"images": len(self.poses), "dt": self.dt, "lockstep": self.lockstep}
        info.update(robot=self.kind, late_commands=self.late)
        (out / "sim.json").write_text(json.dumps(info, indent=2) + "\n")


def run_sim_node(
    scene: Any,
    start: np.ndarray,
    ros_args: list[str],
    *,
    robot: str = "camera",
    rate: float = 25.0,
    lockstep: bool = False,
    timeout_s: float = 1.0,
    max_steps: int | None = None,
    out: str | Path | None = None,
) -> int:
    """Run the simulator node until SIGINT, SIGTERM or ``max_steps`` images; exit status 0."""
    stop: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signal.Signals(signum).name)

    rclpy.init(args=["vmserv", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = Node(NODE_NAME)
    sim = None
    try:
        sim = SimNode(
            node, scene, start, robot=robot, rate=rate, lockstep=lockstep, timeout_s=timeout_s
        )
        step = sim.step_lockstep if lockstep else sim.step_rate
        if lockstep:
            sim.wait_for_peers(stop)
        while not stop and (max_steps is None or sim.k < max_steps):
            step(stop)
        _log.info("%s: %d images published (%d without a command in time)", NODE_NAME, sim.k,
                  sim.late)  # fmt: skip
        return 0
    finally:
        if sim is not None:
            if out is not None:
                sim.save(Path(out))
            close = getattr(sim.robot, "close", None)
            if close is not None:
                close()
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
