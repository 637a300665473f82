"""Recorded drives in ROS bags: their image frames and their calibration.

A bag is a ROS 2 bag folder (``metadata.yaml`` beside sqlite3 ``.db3`` or ``.mcap`` files) or a
ROS 1 ``.bag`` file, read through ``rosbags`` (pure Python: no ROS installation needed). A topic
of ``sensor_msgs/Image`` (the encodings of :mod:`vmserv.image_encodings`) or
``sensor_msgs/CompressedImage`` gives the frames, in the bag's order; a ``sensor_msgs/CameraInfo``
topic gives the calibration (:mod:`vmserv.geometry.camera_info`). Bags without message
definitions of their own are read with the ROS 2 Humble type store.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera_info import calibration_from_camera_info
from vmserv.image_encodings import grey_image

__all__ = [
    "IMAGE_TYPES",
    "ODOMETRY_TYPES",
    "bag_camera_info",
    "bag_frames",
    "bag_odometry",
    "bag_topics",
    "check_image_topic",
    "default_camera_info_topic",
    "is_bag",
]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
#: a base's odometry (REP 105: the base's pose in its odom frame)
ODOMETRY_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped")


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a ROS 2 bag folder (it has ``metadata.yaml``) or a ROS 1 ``.bag``."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or (p.suffix == ".bag" and p.is_file())


def default_camera_info_topic(image_topic: str) -> str:
    """The camera_info topic beside an image topic: ``/cam/image_raw`` -> ``/cam/camera_info``."""
    head, _, _ = image_topic.rpartition("/")
    return f"{head}/camera_info" if head else "camera_info"


@contextmanager
def _open(path: str | Path) -> Iterator[Any]:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - the ros extra is installed by scripts/setup.sh
        raise ValueError(
            f"bag {path}: reading bags needs the rosbags package (pip install 'vmserv[ros]')"
        ) from None
    p = Path(path)
    if not is_bag(p):
        raise ValueError(f"bag {p}: not a ROS 2 bag folder (with metadata.yaml) or a ROS 1 .bag")
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for damaged bags
        raise ValueError(f"bag {p}: cannot be read ({exc})") from None
    try:
        yield reader
    finally:
        reader.close()


def bag_topics(path: str | Path) -> dict[str, str]:
    """topic -> message type of every connection of a bag."""
    with _open(path) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def check_image_topic(path: str | Path, topic: str) -> None:
    """``ValueError`` unless ``topic`` is an image topic of the bag (naming the ones it has)."""
    with _open(path) as reader:
        _connections(reader, path, topic, IMAGE_TYPES)


def _connections(reader: Any, path: Any, topic: str, types: tuple[str, ...]) -> list[Any]:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        found = sorted({c.topic for c in reader.connections if c.msgtype in types})
        raise ValueError(
            f"bag {path}: no topic {topic!r} (its {' or '.join(t.split('/')[-1] for t in types)} "
            f"topics: {', '.join(found) or 'none'})"
        )
    bad = [c.msgtype for c in conns if c.msgtype not in types]
    if bad:
        raise ValueError(f"bag {path}: topic {topic!r} holds {bad[0]}, not {' or '.join(types)}")
    return conns


def _deserialised(reader: Any, conns: list[Any], path: Any, topic: str) -> Iterator[tuple]:
    """``(connection, message, what)`` of each message on ``conns`` in the bag's order, ``what``
    naming it for errors; a record that cannot be deserialised raises ``ValueError`` naming it."""
    for k, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
        what = f"bag {path}, {topic} message {k}"
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # a damaged record
            raise ValueError(f"{what}: cannot be deserialised ({exc})") from None
        yield conn, msg, what


def _decode(msg: Any, msgtype: str, what: str) -> np.ndarray:
    if msgtype.endswith("CompressedImage"):
        data = np.frombuffer(msg.data, dtype=np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
        if img is None:
            raise ValueError(f"{what}: the compressed image ({msg.format!r}) cannot be decoded")
        return img
    return grey_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, what)


def bag_frames(path: str | Path, topic: str) -> Iterator[tuple[int, int, np.ndarray]]:
    """``(index, stamp_ns, grey image)`` of every frame on ``topic``, in the bag's order.

    ``stamp_ns`` is the message header's stamp (nanoseconds).

    Raises
    ------
    ValueError
        Naming the bag, the topic and the message: a missing topic (listing the image topics),
        a topic of another type, a frame that cannot be read.
    """
    with _open(path) as reader:
        conns = _connections(reader, path, topic, IMAGE_TYPES)
        for k, (conn, msg, what) in enumerate(_deserialised(reader, conns, path, topic)):
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            yield k, stamp, _decode(msg, conn.msgtype, what)


def bag_camera_info(path: str | Path, topic: str) -> Calibration:
    """The calibration of the first ``sensor_msgs/CameraInfo`` message on ``topic``."""
    with _open(path) as reader:
        conns = _connections(reader, path, topic, (CAMERA_INFO_TYPE,))
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            return calibration_from_camera_info(msg, f"bag {path}, {topic}")
    raise ValueError(f"bag {path}: topic {topic!r} holds no message")


def bag_odometry(path: str | Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """``(stamps_ns (N,), xytheta (N, 3))`` of the base's poses on ``topic`` (``nav_msgs/Odometry``
    or ``geometry_msgs/PoseStamped``, REP 105's odom frame), sorted by stamp: the position on the
    floor and the heading (yaw) of the orientation.

    Raises
    ------
    ValueError
        Naming the bag and the topic: a missing topic (listing the odometry topics), another
        type, no message, a non-finite or non-unit orientation.
    """
    stamps, poses = [], []
    with _open(path) as reader:
        conns = _connections(reader, path, topic, ODOMETRY_TYPES)
        for conn, msg, what in _deserialised(reader, conns, path, topic):
            pose = msg.pose.pose if conn.msgtype.endswith("Odometry") else msg.pose
            q = pose.orientation
            qv = np.array([q.x, q.y, q.z, q.w], dtype=float)
            xy = np.array([pose.position.x, pose.position.y], dtype=float)
            norm = float(np.linalg.norm(qv)) if np.all(np.isfinite(qv)) else float("nan")
            if not (np.all(np.isfinite(xy)) and abs(norm - 1.0) < 1e-3):
                raise ValueError(f"{what}: the pose is not finite or its quaternion not unit")
            yaw = float(
                np.arctan2(2 * (qv[3] * qv[2] + qv[0] * qv[1]), 1 - 2 * (qv[1] ** 2 + qv[2] ** 2))
            )
            stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
            poses.append((xy[0], xy[1], yaw))
    if not stamps:
        raise ValueError(f"bag {path}: topic {topic!r} holds no message")
    order = np.argsort(np.array(stamps), kind="stable")
    return np.array(stamps, dtype=np.int64)[order], np.array(poses)[order]
