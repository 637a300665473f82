"""ROS bags written for the tests with rosbags: frames on an image topic, a camera_info topic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from rosbags.typesys import Stores, get_typestore  # noqa: E402

IMAGE_TOPIC = "/camera/image_raw"
INFO_TOPIC = "/camera/camera_info"


def _messages(ts, frames, camera: dict, distortion, encoding: str, ros1: bool):
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Image, Info = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"]
    Roi = T["sensor_msgs/msg/RegionOfInterest"]
    K = [camera["px"], 0, camera["u0"], 0, camera["py"], camera["v0"], 0, 0, 1]
    for k, frame in enumerate(frames):
        stamp_ns = 1_000_000_000 + 40_000_000 * k
        time = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        header = (
            Header(seq=k, stamp=time, frame_id="cam")
            if ros1
            else Header(stamp=time, frame_id="cam")
        )
        if encoding == "mono8":
            data, step = frame, frame.shape[1]
        else:  # bgr8, the three channels equal: the same grey
            data, step = np.repeat(frame[..., None], 3, axis=2), 3 * frame.shape[1]
        image = Image(
            header=header,
            height=frame.shape[0],
            width=frame.shape[1],
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=np.ascontiguousarray(data).reshape(-1),
        )
        info_fields = dict(
            header=header,
            height=camera["height"],
            width=camera["width"],
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
        )
        d, k_, r, p = (
            np.array(distortion, float),
            np.array(K, float),
            np.eye(3).reshape(-1),
            np.zeros(12),
        )
        if ros1:
            info = Info(D=d, K=k_, R=r, P=p, **info_fields)
        else:
            info = Info(d=d, k=k_, r=r, p=p, **info_fields)
        yield stamp_ns, image, info


def write_bag(
    path: Path,
    frames: list[np.ndarray],
    camera: dict,
    *,
    kind: str = "sqlite3",
    distortion=(0.0, 0.0, 0.0, 0.0, 0.0),
    encoding: str = "mono8",
) -> Path:
    """A bag of ``frames`` (grey) and their camera_info: ``kind`` sqlite3, mcap (ROS 2) or ros1."""
    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        img_t, info_t = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
        ci = writer.add_connection(IMAGE_TOPIC, img_t, typestore=ts)
        cc = writer.add_connection(INFO_TOPIC, info_t, typestore=ts)
        for stamp, image, info in _messages(ts, frames, camera, distortion, encoding, ros1):
            writer.write(cc, stamp, serialize(info, info_t))
            writer.write(ci, stamp, serialize(image, img_t))
    return path


ODOM_TOPIC = "/odom"


def write_drive_bag(
    path: Path, frames: list[np.ndarray], camera: dict, odometry: np.ndarray
) -> Path:
    """A ROS 2 bag of a drive: ``frames`` (grey, 25 a second) with their camera_info, and the
    base's odometry (``nav_msgs/Odometry`` in ``odom``, REP 105) at each frame's stamp and half
    way between frames (``odometry`` (N, 3) x, y, theta of each frame)."""
    from rosbags.rosbag2 import Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Odometry = T["nav_msgs/msg/Odometry"]
    Pose, PoseCov = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/PoseWithCovariance"]
    Twist, TwistCov = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]
    Point, Quat, Vec = (
        T["geometry_msgs/msg/Point"],
        T["geometry_msgs/msg/Quaternion"],
        T["geometry_msgs/msg/Vector3"],
    )

    def odom(stamp_ns: int, x: float, y: float, th: float):
        time = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        q = Quat(x=0.0, y=0.0, z=float(np.sin(th / 2)), w=float(np.cos(th / 2)))
        zero = Vec(x=0.0, y=0.0, z=0.0)
        return Odometry(
            header=Header(stamp=time, frame_id="odom"),
            child_frame_id="base_link",
            pose=PoseCov(
                pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=q), covariance=np.zeros(36)
            ),
            twist=TwistCov(twist=Twist(linear=zero, angular=zero), covariance=np.zeros(36)),
        )

    odo_t = "nav_msgs/msg/Odometry"
    with Writer(path, version=9) as writer:
        img_t, info_t = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
        ci = writer.add_connection(IMAGE_TOPIC, img_t, typestore=ts)
        cc = writer.add_connection(INFO_TOPIC, info_t, typestore=ts)
        co = writer.add_connection(ODOM_TOPIC, odo_t, typestore=ts)
        msgs = _messages(ts, frames, camera, (0.0,) * 5, "mono8", False)
        for k, (stamp, image, info) in enumerate(msgs):
            x, y, th = odometry[k]
            writer.write(co, stamp, ts.serialize_cdr(odom(stamp, x, y, th), odo_t))
            if k + 1 < len(odometry):  # half way: the interpolation must land on the frames'
                mid = (odometry[k] + odometry[k + 1]) / 2
                s = stamp + 20_000_000
                writer.write(co, s, ts.serialize_cdr(odom(s, *map(float, mid)), odo_t))
            writer.write(cc, stamp, ts.serialize_cdr(info, info_t))
            writer.write(ci, stamp, ts.serialize_cdr(image, img_t))
    return path
