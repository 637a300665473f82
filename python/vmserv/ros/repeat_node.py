"""The repeat node ``vmserv_repeat``: camera images (and odometry) in, a mobile base's velocity
commands out, along a route taught with ``vmserv teach`` (docs/ros.md, docs/teach_repeat.md).

Subscribes (relative names, so that namespaces and remapping apply):

- ``camera/image_raw`` and ``camera/camera_info``, as ``vmserv_servo`` does
  (:mod:`vmserv.ros.servo_node`);
- ``odom`` (``nav_msgs/Odometry``, optional): the base's measured ``twist.linear.x`` and
  ``twist.angular.z``, which move the last pose to the next image's prediction; without it (or
  when the last one is older than ``odom_timeout_s``) the last command stands for it.

Publishes ``cmd_vel`` (``geometry_msgs/TwistStamped``: ``linear.x`` and ``angular.z`` in
``base_frame``, REP 105's ``base_link`` by default), exactly one for every image, stamped with the
image's stamp, zero on every stop, when no image has come for ``image_timeout_s`` and on SIGINT
or SIGTERM; and ``~/status`` (``std_msgs/String``), a JSON object after every answer: the fields
of :meth:`vmserv.control.live_answers.Answer.record` with the key frame the base is at, its
lateral and heading error to the taught path and the route still to go.

The frames are answered by :class:`vmserv.control.live_repeat.LiveRepeat`: every rule of what is
commanded when is there. The period between two images, over which the odometry is integrated,
comes from their stamps.
"""

from __future__ import annotations

import time
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image

from vmserv.ros.servo_node import ServoNode

__all__ = ["NODE_NAME", "REPEAT_PARAMETERS", "RepeatNode"]

NODE_NAME = "vmserv_repeat"
#: the node's parameters: name -> (default, description)
REPEAT_PARAMETERS: dict[str, tuple[Any, str]] = {
    "image_timeout_s": (0.5, "a zero twist when no image has come for this long (s)"),
    "odom_timeout_s": (0.5, "odometry older than this is not used (s)"),
    "base_frame": ("base_link", "frame_id of the commands"),
    "max_base_speed": (0.5, "the largest |v| (m/s); the route's speed is capped by it"),
    "max_base_turn_rate": (1.0, "the largest |omega| (rad/s)"),
    "max_lost_frames": (125, "images in a row without a pose after which the repeat ends"),
    "intrinsics_tolerance": (0.01, "relative agreement of camera_info with the route's camera"),
    "image_reliability": (
        "reliable",
        "QoS of the image subscriptions: reliable or best_effort (sensor-data QoS)",
    ),
}


class RepeatNode(ServoNode):
    """The node around a :class:`~vmserv.control.live_repeat.LiveRepeat` (see the module)."""

    NAME = NODE_NAME
    PARAMETERS = REPEAT_PARAMETERS

    def __init__(self, node: Node, make_repeat: Any) -> None:
        self._odom: tuple[float, float, float] | None = None  # v, omega, arrival (monotonic)
        super().__init__(node, make_repeat)
        node.create_subscription(Odometry, "odom", self._on_odom, 10)

    def _options(self, p: dict[str, Any]) -> dict[str, Any]:
        timeout = p["odom_timeout_s"]
        if not (timeout > 0 and timeout < float("inf")):
            raise ValueError(f"ROS parameter odom_timeout_s: must be > 0, got {timeout}")
        self.odom_timeout_s = float(timeout)
        return {
            "qdot_max": (p["max_base_speed"], p["max_base_turn_rate"]),
            "max_lost_frames": p["max_lost_frames"],
            "intrinsics_tolerance": p["intrinsics_tolerance"],
        }

    def _option_names(self) -> list[str]:
        return []

    def _on_odom(self, msg: Odometry) -> None:
        v, w = float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
        self._odom = (v, w, time.monotonic())

    def _on_image(self, msg: Image) -> None:
        stamp = msg.header.stamp
        self.servo.stamp = int(stamp.sec) + 1e-9 * int(stamp.nanosec)
        odom = self._odom
        if odom is not None and time.monotonic() - odom[2] <= self.odom_timeout_s:
            self.servo.odometry = (odom[0], odom[1])
        super()._on_image(msg)
