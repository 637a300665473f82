"""Teach a route: drive it once, record it, keep its key frames, build their memory and landmarks.

In the simulator (:func:`record_drive`) a person's steering is the route-following law on the
base's true pose along the route file's waypoints (``vmserv._core.RouteFollowingLaw``, the law
the repeat uses on the pose it measures); every frame is recorded with the base's odometry. From
a recording (:func:`teach_from_recording`: the simulator's, or a video with its odometry), key
frames are picked (:func:`taught_keyframes`) by odometry, every ``max_spacing`` metres or
``max_turn_deg`` degrees, and sooner where the tracked overlap drops (the fraction of a key
frame's corners still tracked: ``vmserv.memory.image_sources.OverlapTracker``; no one homography
holds in a corridor), so that the key frames stay close enough for the repeat to hand over from
one to the next. Their memory is built
as any image folder's (``vmserv.memory.build``), and each key frame's landmarks are triangulated
(``vmserv.memory.taught_route``). See docs/teach_repeat.md.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import shutil
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vmserv import _core
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.memory.bag_source import (
    bag_camera_info,
    bag_frames,
    bag_odometry,
    default_camera_info_topic,
)
from vmserv.memory.build import build_memory
from vmserv.memory.features import FeatureSettings
from vmserv.memory.image_sources import OverlapTracker, SourceImage, read_video
from vmserv.memory.taught_route import (
    Keyframe,
    TaughtRoute,
    merge_landmarks,
    triangulate_landmarks,
)
from vmserv.memory.visual_memory import VisualMemory
from vmserv.progress import Progress
from vmserv.robots.registry import make_robot
from vmserv.schema import check_number
from vmserv.sim.conditions import Conditions, RunView
from vmserv.sim.route import Route
from vmserv.sim.scene import Scene

__all__ = [
    "DEFAULT_MAX_SPACING",
    "DEFAULT_MAX_TURN_DEG",
    "Recording",
    "compute_landmarks",
    "record_drive",
    "recording_from_bag",
    "teach",
    "teach_from_recording",
]

log = logging.getLogger(__name__)

DEFAULT_MAX_SPACING = 0.5  # m of odometry between key frames at most
DEFAULT_MAX_TURN_DEG = 15.0
DEFAULT_KEYFRAME_OVERLAP = 0.4
TEACH_LOOKAHEAD = 0.8  # m: the person's steering
RECORDING_CODEC = "FFV1"  # lossless, in a Matroska file
LANDMARK_NEIGHBOURS = 3  # key frames ahead and behind a key frame's landmarks are triangulated with
#: A taught route's features: DoG/SIFT as every new memory's, twice as many points a key frame
#: (its landmarks are the points that triangulate, a fraction of them).
TAUGHT_FEATURES = FeatureSettings(detector="dog", max_points=1000)


@dataclass
class Recording:
    """A drive on disk: ``frames.mkv``, ``odometry.csv`` (frame, t, x, y, theta), ``camera.json``,
    ``recording.json`` (the camera mount eMc, the rate), and from the simulator ``truth.npy``
    (the true wMc of every frame)."""

    folder: Path

    @property
    def video(self) -> Path:
        return self.folder / "frames.mkv"

    def odometry(self) -> np.ndarray:
        """(N, 3) x, y, theta of every frame."""
        path = self.folder / "odometry.csv"
        try:
            rows = list(csv.reader(path.read_text().splitlines()))
            data = np.array([[float(v) for v in r[2:5]] for r in rows[1:]])
        except (OSError, ValueError, IndexError) as exc:
            raise ValueError(f"{path}: not an odometry file ({exc})") from None
        if data.ndim != 2 or data.shape[1] != 3 or not np.all(np.isfinite(data)):
            raise ValueError(f"{path}: expected rows of finite frame, t, x, y, theta")
        return data

    def info(self) -> dict[str, Any]:
        return json.loads((self.folder / "recording.json").read_text())

    def truth(self) -> np.ndarray | None:
        path = self.folder / "truth.npy"
        return np.load(path) if path.is_file() else None


def record_drive(
    scene: Scene,
    route: Route,
    out: str | Path,
    *,
    rate: float = 25.0,
    conditions: Conditions | None = None,
    max_seconds: float | None = None,
    progress: bool = False,
) -> Recording:
    """Drive the mobile base along ``route`` in ``scene`` and record every frame.

    The base starts on the first waypoint looking along the first segment
    (:meth:`Route.start_pose`), its speed the route's, steered by the route-following law on its
    true pose (look-ahead ``TEACH_LOOKAHEAD``) until it stops on the last waypoint.
    """
    rate = check_number(rate, "rate", 1.0, 1000.0)
    dt = 1.0 / rate
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    limit = max_seconds if max_seconds is not None else 3.0 * route.length / route.speed + 30.0
    law = _core.RouteFollowingLaw(speed=route.speed, lookahead=TEACH_LOOKAHEAD)
    start = route.start_pose()
    robot = make_robot("mobile", start)
    view = RunView(scene, conditions or Conditions(), start=start, goal=start)
    cam = scene.camera
    writer = cv2.VideoWriter(
        str(folder / "frames.mkv"),
        cv2.VideoWriter_fourcc(*RECORDING_CODEC),
        rate,
        (cam.width, cam.height),
        False,
    )
    if not writer.isOpened():
        raise RuntimeError(f"{folder / 'frames.mkv'}: OpenCV cannot write {RECORDING_CODEC} video")
    J = robot.cVe @ robot.eJe
    rows, truth = [], []
    hint, steps = 0, int(limit * rate)
    try:
        with Progress(steps, "teach: driving", "frames", enabled=progress, logger=log) as bar:
            for i in range(steps):
                wMc = robot.pose()
                writer.write(view(wMc))
                x, y, th = robot.base_state
                rows.append((i, i * dt, x, y, th))
                truth.append(wMc)
                cmd = law.compute(route.waypoints, x, y, th, hint=hint)
                hint = cmd.segment
                bar.update(1)
                if cmd.arrived:
                    break
                robot.apply_twist(J @ np.array([cmd.v, cmd.omega]), dt)
            else:
                raise RuntimeError(
                    f"teach: the base did not reach the route's end in {limit:.0f} s"
                )
    finally:
        writer.release()
        robot.close()
    _write_odometry(folder, rows)
    np.save(folder / "truth.npy", np.array(truth))
    Camera.from_intrinsics(cam).save(folder / "camera.json")
    info = {
        "eMc": robot.eMc.tolist(),
        "rate": rate,
        "frames": len(rows),
        "route": route.to_dict(),
        "scene": str(scene.path) if scene.path else None,
        "conditions": (conditions or Conditions()).to_dict(),
    }
    (folder / "recording.json").write_text(json.dumps(info, indent=1) + "\n")
    log.info("teach: recorded %d frames over %.1f m", len(rows), _length(np.array(rows)[:, 2:4]))
    return Recording(folder)


def recording_from_bag(
    bag: str | Path,
    out: str | Path,
    *,
    topic: str,
    odometry_topic: str,
    eMc: np.ndarray,
    calibration: Calibration | None = None,
    camera_info_topic: str | None = None,
) -> Recording:
    """A recording folder from a ROS bag: its frames on ``topic`` (undistorted by ``calibration``
    or the bag's camera_info), each with the base's odometry on ``odometry_topic`` interpolated
    at the frame's stamp (frames outside the odometry's time span are dropped), and the camera
    mount ``eMc`` (the camera in ``base_link``, REP 103's optical frame)."""
    eMc = np.asarray(eMc, dtype=float)
    if eMc.shape != (4, 4) or not np.all(np.isfinite(eMc)):
        raise ValueError("mount: expected a finite pose of the camera in the base frame")
    calib = calibration or bag_camera_info(
        bag, camera_info_topic or default_camera_info_topic(topic)
    )
    undistort = calib.undistorter(what=f"bag {bag}")
    cam = undistort.target
    t_odo, odo = bag_odometry(bag, odometry_topic)
    heading = np.unwrap(odo[:, 2])
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(
        str(folder / "frames.mkv"),
        cv2.VideoWriter_fourcc(*RECORDING_CODEC),
        25.0,
        (cam.width, cam.height),
        False,
    )
    rows, first = [], None
    try:
        for _, stamp, image in bag_frames(bag, topic):
            if not t_odo[0] <= stamp <= t_odo[-1]:
                continue
            first = stamp if first is None else first
            x, y = (float(np.interp(stamp, t_odo, odo[:, j])) for j in (0, 1))
            th = float(math.remainder(np.interp(stamp, t_odo, heading), 2 * math.pi))
            writer.write(undistort.image(image, f"bag {bag}, {topic}"))
            rows.append((len(rows), (stamp - first) * 1e-9, x, y, th))
    finally:
        writer.release()
    if len(rows) < 2:
        raise ValueError(
            f"bag {bag}: fewer than two frames of {topic} within {odometry_topic}'s time span"
        )
    _write_odometry(folder, rows)
    cam.save(folder / "camera.json")
    info = {
        "eMc": eMc.tolist(),
        "frames": len(rows),
        "bag": str(bag),
        "topic": topic,
        "odometry_topic": odometry_topic,
    }
    (folder / "recording.json").write_text(json.dumps(info, indent=1) + "\n")
    log.info("teach: %d frames of %s with odometry from %s", len(rows), topic, odometry_topic)
    return Recording(folder)


def _write_odometry(folder: Path, rows: list[tuple]) -> None:
    """``folder/odometry.csv``: a row a frame (frame, t, x, y, theta), the header first."""
    with open(folder / "odometry.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "t", "x", "y", "theta"])
        w.writerows([(r[0], f"{r[1]:.4f}", *(repr(float(v)) for v in r[2:])) for r in rows])


def _taught_speed(info: dict[str, Any], odo: np.ndarray) -> float:
    """The route file's speed, or the recording's mean speed (its length over its duration,
    within 0.1 .. 1 m/s)."""
    if "route" in info:
        return float(info["route"]["speed"])
    rate = float(info.get("rate", 25.0))
    return float(np.clip(_length(odo[:, :2]) * rate / max(len(odo) - 1, 1), 0.1, 1.0))


def _length(xy: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def taught_keyframes(
    frames: Iterable[tuple[SourceImage, np.ndarray]],
    odometry: np.ndarray,
    overlap: float,
    max_spacing: float,
    max_turn: float,
) -> Iterator[SourceImage]:
    """The key frames of a drive: the first frame with corners to track, then each frame at
    ``max_spacing`` metres or ``max_turn`` radians of odometry from the last key frame, or
    whose tracked overlap with it (the fraction of its corners still tracked) dropped below
    ``overlap`` after a quarter of that spacing at least; the last frame closes the drive."""
    tracker = OverlapTracker(model="tracks")
    key: SourceImage | None = None
    last: SourceImage | None = None
    for im, image in frames:
        last = im
        if key is None:
            if tracker.reset(image):
                key = im
                yield im
            continue
        ov = tracker.update(image)
        a, b = odometry[key.index], odometry[im.index]
        dist = float(np.hypot(*(b[:2] - a[:2])))
        turn = abs(math.remainder(b[2] - a[2], 2 * math.pi))
        thin = ov < overlap and dist >= max_spacing / 4
        if (dist >= max_spacing or turn >= max_turn or thin) and tracker.reset(image):
            key = im
            yield im
    if last is not None and key is not None and last is not key:
        yield last


def teach_from_recording(
    recording: Recording,
    out: str | Path,
    *,
    speed: float | None = None,
    keyframe_overlap: float = DEFAULT_KEYFRAME_OVERLAP,
    max_spacing: float = DEFAULT_MAX_SPACING,
    max_turn_deg: float = DEFAULT_MAX_TURN_DEG,
    progress: bool = False,
    report: Callable[[str], None] | None = None,
) -> TaughtRoute:
    """Key frames, memory and landmarks of a recorded drive, written to the teach folder ``out``."""
    check_number(keyframe_overlap, "keyframe_overlap", 0.0, 1.0, above=True)
    check_number(max_spacing, "max_spacing", 0.0, 100.0, above=True)
    check_number(max_turn_deg, "max_turn_deg", 0.0, 180.0, above=True)
    folder = Path(out)
    odo = recording.odometry()
    info = recording.info()
    camera = Camera.load(recording.folder / "camera.json")
    eMc = np.array(info["eMc"], dtype=float)
    max_turn = math.radians(max_turn_deg)

    def frames():
        for i, image in enumerate(read_video(recording.video)):
            if i >= len(odo):
                raise ValueError(f"{recording.video}: more frames than {len(odo)} odometry rows")
            yield (
                SourceImage(f"frame_{i:06d}.png", f"{recording.video}#frame={i}", i, image=image),
                image,
            )

    images = folder / "keyframes" / "images"
    if images.exists():
        shutil.rmtree(images)
    images.mkdir(parents=True)
    camera.save(folder / "keyframes" / "camera.json")
    keyframes: list[Keyframe] = []
    with Progress(len(odo), "teach: key frames", "frames", enabled=progress, logger=log) as bar:
        last = 0
        for im in taught_keyframes(frames(), odo, keyframe_overlap, max_spacing, max_turn):
            name = f"{len(keyframes):04d}.png"
            cv2.imwrite(str(images / name), im.image)
            keyframes.append(Keyframe(name, im.index, tuple(float(v) for v in odo[im.index])))
            bar.update(im.index - last)
            last = im.index
    if len(keyframes) < 2:
        raise ValueError(f"{recording.video}: fewer than two key frames (nothing to repeat)")
    log.info("teach: %d key frames of %d frames", len(keyframes), len(odo))
    build_memory(
        folder / "keyframes",
        folder / "memory",
        feature_settings=TAUGHT_FEATURES,
        pairs="shortlist",
        progress=progress,
        report=report,
    )
    route = TaughtRoute(
        folder,
        keyframes,
        eMc,
        camera.to_dict(),
        speed if speed is not None else _taught_speed(info, odo),
        [],
        {"recording": str(recording.folder.resolve())},
    )
    compute_landmarks(route)
    counts = [len(lm.points) for lm in route.landmarks]
    log.info(
        "teach: landmarks per key frame: median %d, fewest %d (key frame %d)",
        int(np.median(counts)),
        min(counts),
        int(np.argmin(counts)),
    )
    route.save()
    return route


def compute_landmarks(route: TaughtRoute) -> None:
    """Each key frame's landmarks (``route.landmarks``), from its features matched to those of
    the key frames up to ``LANDMARK_NEIGHBOURS`` ahead and behind (the widest parallax kept)."""
    route.landmarks = []
    n = len(route)
    with VisualMemory.open(route.memory_folder) as vm:
        for k in range(n):
            estimates = []
            for d in range(1, LANDMARK_NEIGHBOURS + 1):
                for j in (k + d, k - d):
                    if 0 <= j < n:
                        aMb = np.linalg.inv(route.wMc(k)) @ route.wMc(j)
                        fa, fb = (
                            vm.features(route.keyframes[k].name),
                            vm.features(route.keyframes[j].name),
                        )
                        estimates.append(triangulate_landmarks(fa, fb, aMb, route.camera))
            route.landmarks.append(merge_landmarks(estimates, route.camera))


def teach(
    scene: Scene,
    route: Route,
    out: str | Path,
    *,
    rate: float = 25.0,
    progress: bool = False,
    **options: Any,
) -> TaughtRoute:
    """Drive ``route`` in ``scene`` (:func:`record_drive` into ``out/recording``), then teach
    from the recording (:func:`teach_from_recording`)."""
    recording = record_drive(scene, route, Path(out) / "recording", rate=rate, progress=progress)
    return teach_from_recording(recording, out, speed=route.speed, progress=progress, **options)
