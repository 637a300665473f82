"""The servo node ``vmserv_servo``: camera images in, velocity commands out (docs/ros.md).

Subscribes (relative names, so that namespaces and remapping apply):

- ``camera/image_raw`` (``sensor_msgs/Image``: mono8, rgb8, bgr8, rgba8, bgra8);
- ``camera/camera_info`` (``sensor_msgs/CameraInfo``: K, and D for ``plumb_bob`` or
  ``rational_polynomial``), paired with an image by stamp, else the latest.

Publishes:

- ``cmd_vel`` (``geometry_msgs/TwistStamped``), exactly one for every image, stamped with the
  image's stamp: the camera twist in the camera's optical frame (``frame_id`` the camera_info's)
  for ``camera`` and ``arm``; the base's ``linear.x`` and ``angular.z`` (``frame_id``
  ``base_frame``, REP 105's ``base_link`` by default) for ``mobile``; a zero twist stamped now
  when no image has come for ``image_timeout_s`` (then again every ``image_timeout_s``), and on
  SIGINT or SIGTERM before the node exits with status 0;
- ``~/status`` (``std_msgs/String``): a JSON object after every answer (fields of
  :meth:`vmserv.control.live_answers.Answer.record`, ``stamp_ns``, the stamp of the twist it goes
  with, and for an image ``latency_ms``, the time from its arrival to its twist's publication).

The frames are answered by :class:`vmserv.control.live_servo.LiveServo`, which holds every rule
of what is commanded when; this module only turns messages into its inputs and its answers into
messages. Parameters: each field of ``vmserv._core.ControllerParams`` (``--ros-args -p
NAME:=VALUE``, checked as on the command line), and the node's own (:data:`NODE_PARAMETERS`).
"""

from __future__ import annotations

import json
import logging
import signal
import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

from vmserv import _core
from vmserv.control.live_servo import Answer, LiveServo
from vmserv.geometry.camera_info import calibration_from_camera_info
from vmserv.geometry.poses import parse_pose
from vmserv.image_encodings import grey_image

__all__ = ["NODE_NAME", "NODE_PARAMETERS", "controller_parameter_names", "run_servo_node"]

_log = logging.getLogger(__name__)

NODE_NAME = "vmserv_servo"
#: the node's own parameters: name -> (default, description)
NODE_PARAMETERS: dict[str, tuple[Any, str]] = {
    "image_timeout_s": (0.5, "a zero twist when no image has come for this long (s)"),
    "base_frame": ("base_link", "frame_id of a mobile base's commands"),
    "camera_mount": ("", "mobile: eMc, the camera in the base frame, 'tx ty tz tux tuy tuz'"),
    "max_base_speed": (0.5, "mobile: the largest |v| (m/s)"),
    "max_base_turn_rate": (1.0, "mobile: the largest |omega| (rad/s)"),
    "max_holding_frames": (100, "frames the controller may hold the robot before it stops"),
    "intrinsics_tolerance": (0.01, "relative agreement of camera_info with the memory's camera"),
    "image_reliability": (
        "reliable",
        "QoS of the image subscriptions: reliable (image_transport's default) or best_effort "
        "(for a driver that publishes best-effort: sensor-data QoS)",
    ),
}
#: camera_info messages kept to pair with images by stamp
CAMERA_INFO_KEPT = 30


def controller_parameter_names() -> list[str]:
    """The fields of ``vmserv._core.ControllerParams`` but ``mode`` and ``method`` (options)."""
    params = _core.ControllerParams()
    return [
        n
        for n in dir(params)
        if not n.startswith("_") and n not in ("validate", "mode", "method")
        and not callable(getattr(params, n))
    ]  # fmt: skip


def _stamp_key(stamp: Any) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)


class ServoNode:
    """The node around a :class:`LiveServo` (see the module). Built by :func:`run_servo_node`.

    What differs in another node around a live controller (:mod:`vmserv.ros.repeat_node`): its
    :attr:`NAME`, its own :attr:`PARAMETERS`, the options it builds from them
    (:meth:`_options`) and the names of the parameters those read beyond them
    (:meth:`_option_names`)."""

    NAME = NODE_NAME
    PARAMETERS = NODE_PARAMETERS

    def __init__(self, node: Node, make_servo: Any) -> None:
        self.node = node
        p = {name: self._declare(name, default) for name, (default, _) in self.PARAMETERS.items()}
        options = self._options(p)
        unknown = sorted(set(self._given()) - set(self.PARAMETERS) - set(self._option_names()))
        if unknown:
            raise ValueError(f"ROS parameter {unknown[0]!r}: not a parameter of {self.NAME}")
        self.timeout_s = float(p["image_timeout_s"])
        if not np.isfinite(self.timeout_s) or self.timeout_s <= 0:
            raise ValueError(f"ROS parameter image_timeout_s: must be > 0, got {self.timeout_s}")
        if p["image_reliability"] not in ("best_effort", "reliable"):
            raise ValueError(
                "ROS parameter image_reliability: expected best_effort or reliable, got "
                f"{p['image_reliability']!r}"
            )
        self.base_frame = str(p["base_frame"])
        self.servo: LiveServo = make_servo(**options)
        reliability = (
            ReliabilityPolicy.RELIABLE
            if p["image_reliability"] == "reliable"
            else ReliabilityPolicy.BEST_EFFORT
        )
        self.sensor_qos = QoSProfile(depth=1, reliability=reliability)
        self._infos: dict[tuple[int, int], Any] = {}
        self._latest_info: Any = None
        self._qos_problem: str | None = None
        events = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos)
        node.create_subscription(
            CameraInfo, "camera/camera_info", self._on_info, self.sensor_qos, event_callbacks=events
        )
        node.create_subscription(
            Image, "camera/image_raw", self._on_image, self.sensor_qos, event_callbacks=events
        )
        self.cmd_pub = node.create_publisher(TwistStamped, "cmd_vel", 10)
        self.status_pub = node.create_publisher(String, "~/status", 10)
        self._last_image = time.monotonic()
        self._last_timeout = 0.0
        node.create_timer(min(0.05, self.timeout_s / 5.0), self._watchdog)

    def _options(self, p: dict[str, Any]) -> dict[str, Any]:
        """The live servo's options from the node's parameters ``p`` and the controller's."""
        defaults = _core.ControllerParams()
        overrides = {}
        for name in controller_parameter_names():
            value = self._declare(name, getattr(defaults, name))
            if value != getattr(defaults, name):
                overrides[name] = value
        mount = None
        if p["camera_mount"]:
            mount = parse_pose(p["camera_mount"], "ROS parameter camera_mount")
        return {
            "mount": mount,
            "qdot_max": (p["max_base_speed"], p["max_base_turn_rate"]),
            "max_holding_frames": p["max_holding_frames"],
            "intrinsics_tolerance": p["intrinsics_tolerance"],
            **overrides,
        }

    def _option_names(self) -> list[str]:
        return controller_parameter_names()

    # ------------------------------------------------------------------ parameters
    def _declare(self, name: str, default: Any) -> Any:
        """The parameter's value, of the default's type (an integer given for a float is read
        as a float: ``-p eps:=1`` works)."""
        try:
            value = self.node.declare_parameter(
                name, default, ParameterDescriptor(dynamic_typing=True)
            ).value
        except ParameterException as exc:
            raise ValueError(f"ROS parameter {name}: {exc}") from None
        kind = type(default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            what = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
            raise ValueError(
                f"ROS parameter {name}: expected {what.get(kind, kind.__name__)}, got {value!r}"
            )
        return value

    def _given(self) -> list[str]:
        overrides = getattr(self.node, "_parameter_overrides", {}) or {}
        return [n for n in overrides if not n.startswith("use_sim_time")]

    # ------------------------------------------------------------------ messages
    def _on_info(self, msg: CameraInfo) -> None:
        try:
            info = calibration_from_camera_info(msg, "camera_info")
        except ValueError as exc:
            info = exc
        self._latest_info = (msg.header.frame_id, info)
        self._infos[_stamp_key(msg.header.stamp)] = self._latest_info
        while len(self._infos) > CAMERA_INFO_KEPT:
            self._infos.pop(next(iter(self._infos)))

    def _on_image(self, msg: Image) -> None:
        t0 = time.perf_counter()
        self._last_image = time.monotonic()
        frame_id, answer = "", None
        info = self._infos.get(_stamp_key(msg.header.stamp), self._latest_info)
        try:
            if info is None:
                answer = self.servo.waiting("no camera_info received yet on camera/camera_info")
            else:
                frame_id, calibration = info
                if isinstance(calibration, ValueError):
                    answer = self.servo.error(str(calibration))
                else:
                    grey = grey_image(
                        msg.encoding, msg.height, msg.width, msg.step, msg.data, "camera/image_raw"
                    )
                    answer = self.servo.frame(grey, calibration, "camera/image_raw")
        except ValueError as exc:
            answer = self.servo.error(str(exc))
        except Exception as exc:  # never a crash between a camera and a robot: a safe stop
            _log.exception("unexpected error on an image")
            answer = self.servo.error(f"unexpected {type(exc).__name__}: {exc}")
        self._publish(answer, msg.header.stamp, frame_id, t0)
        self._last_image = (
            time.monotonic()
        )  # busy on it, not starved: the watchdog counts from here

    def _on_incompatible_qos(self, _info: Any) -> None:
        self._qos_problem = (
            "a camera publisher's QoS is incompatible with this node's (a best-effort camera: "
            "set -p image_reliability:=best_effort)"
        )
        _log.warning("%s: %s", NODE_NAME, self._qos_problem)

    def _watchdog(self) -> None:
        now = time.monotonic()
        idle = now - self._last_image
        if idle >= self.timeout_s and now - self._last_timeout >= self.timeout_s:
            self._last_timeout = now
            answer = self.servo.timeout(idle)
            if self._qos_problem is not None and not answer.stopped:
                answer = self.servo.error(f"no image for {idle:.3g} s: {self._qos_problem}")
            self._publish(answer, self.node.get_clock().now().to_msg(), "")

    def _publish(self, answer: Answer, stamp: Any, frame_id: str, t0: float | None = None) -> None:
        cmd = TwistStamped()
        cmd.header.stamp = stamp
        c = np.where(np.isfinite(answer.command), answer.command, 0.0)  # finite by contract
        if self.servo.robot == "mobile":
            cmd.header.frame_id = self.base_frame
            cmd.twist.linear.x, cmd.twist.angular.z = float(c[0]), float(c[1])
        else:
            cmd.header.frame_id = frame_id
            lin, ang = cmd.twist.linear, cmd.twist.angular
            lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (float(v) for v in c)
        self.cmd_pub.publish(cmd)
        record = answer.record()
        record["stamp_ns"] = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if t0 is not None:
            record["latency_ms"] = 1e3 * (time.perf_counter() - t0)
        self.status_pub.publish(String(data=json.dumps(record, allow_nan=False)))

    def shutdown(self, reason: str) -> None:
        """The final zero twist and status, delivered before the node goes."""
        self._publish(self.servo.shutdown(reason), self.node.get_clock().now().to_msg(), "")
        for pub in (self.cmd_pub, self.status_pub):
            pub.wait_for_all_acked(Duration(seconds=1.0))


def run_servo_node(make_servo: Any, ros_args: list[str], node_class: type = ServoNode) -> int:
    """Run the node until SIGINT or SIGTERM (then a zero twist, exit status 0).

    ``make_servo(**node_options) -> LiveServo`` builds the servo once the node's parameters are
    read; ``node_class`` is :class:`ServoNode` or another node around a live controller.
    """
    stop: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signal.Signals(signum).name)

    rclpy.init(args=["vmserv", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    name = node_class.NAME
    node = Node(name, automatically_declare_parameters_from_overrides=False)
    servo_node = None
    try:
        servo_node = node_class(node, make_servo)
        _log.info("%s: waiting for images on %s", name, node.resolve_topic_name("camera/image_raw"))
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.05)
        _log.info("%s: %s, stopping", name, stop[0])
        servo_node.shutdown(f"received {stop[0]}")
        return 0
    finally:
        if servo_node is not None:
            servo_node.servo.close()
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
