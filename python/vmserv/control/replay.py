"""Replay: the controller run open-loop on a recorded sequence (a video or an image folder).

No robot moves: every frame of the recording is given to the controller in turn, and its
answer (the twist it would command, its status, the points it tracks) is logged as a servo run
is (:class:`~vmserv.control.servo.ServoRun`'s files, without poses). The image path is planned
from the first frame to the desired image. Frames and desired image are undistorted to the
memory's pinhole camera with the recording camera's calibration (by default the one the memory
was built with), so that the controller sees what it would see live.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.control.controller import make_controller
from vmserv.control.servo import ServoRun
from vmserv.geometry.calibration import Calibration, Undistorter
from vmserv.geometry.camera import Camera
from vmserv.memory.image_path import ImagePath
from vmserv.memory.image_sources import ImageSource, SourceImage
from vmserv.memory.planning import plan_path
from vmserv.memory.visual_memory import VisualMemory
from vmserv.progress import Progress
from vmserv.schema import check_int

__all__ = ["ReplayRun", "memory_calibration", "replay_frames", "replay_recording"]

_log = logging.getLogger(__name__)


@dataclass
class ReplayRun(ServoRun):
    """The controller's answers to each frame of a recording (no poses: nothing moved).

    Each step is the controller's result plus ``frame`` (the frame's name), ``frame_index``,
    ``tracked_ids`` (N,), ``tracked_points`` (N, 2) pinhole pixels, ``tracked_from`` (N,) (the
    path image each point came from) and, with lens distortion, ``tracked_points_raw`` (N, 2)
    (where the points lie on the recorded frame).
    """

    source: str = ""

    def summary(self) -> dict:
        statuses = [s["status"].name for s in self.steps]
        first = {}
        for k, name in enumerate(statuses):
            first.setdefault(name, k)
        return {
            "status": self.status,
            "open_loop": True,
            "source": self.source,
            "iterations": len(self.steps),
            "status_counts": dict(Counter(statuses)),
            "first_converged_frame": first.get("CONVERGED"),
            "min_visible_points": int(min((s["num_tracked"] for s in self.steps), default=0)),
            "max_linear_speed_m_s": float(
                max((np.linalg.norm(s["twist"][:3]) for s in self.steps), default=0.0)
            ),
            "wall_time_s": self.wall_time_s,
        }


def replay_frames(
    controller: Any,
    frames: Iterable[tuple[SourceImage, np.ndarray]],
    *,
    max_steps: int | None = None,
    undistorter: Undistorter | None = None,
    source: str = "",
    progress: bool = False,
) -> ReplayRun:
    """Step ``controller`` on every frame, in order (open loop).

    Parameters
    ----------
    controller
        A bound ``vmserv._core.Controller``.
    frames : iterable of (SourceImage, ndarray)
        The frames and their (H, W) uint8 images in the controller's (pinhole) camera.
    max_steps : int, optional
        Stop after this many frames.
    undistorter : Undistorter, optional
        The recording's undistortion; with distortion, the tracked points are also logged on
        the recorded frame (``tracked_points_raw``).

    Returns
    -------
    ReplayRun
        ``status``: the last frame's status name.
    """
    if max_steps is not None:
        check_int(max_steps, "max_steps", 1)
    raw = undistorter is not None and undistorter.calibration.has_distortion
    run = ReplayRun(status="NO_FRAME", source=source)
    bar = Progress(max_steps or 0, "replay", "frames", enabled=progress, logger=_log)
    t0 = time.perf_counter()
    try:
        for k, (im, img) in enumerate(frames):
            if max_steps is not None and k >= max_steps:
                break
            res = dict(controller.step(img))
            twist = np.asarray(res["twist"], dtype=float)
            if not np.all(np.isfinite(twist)):  # the controller guarantees this; check anyway
                raise RuntimeError(f"frame {im.path}: non-finite twist {twist}")
            ids, pts, idx = controller.tracked_points()
            res.update(
                frame=im.name,
                frame_index=im.index,
                tracked_ids=np.asarray(ids),
                tracked_points=np.asarray(pts),
                tracked_from=np.asarray(idx),
            )
            if raw:
                src = undistorter.target
                res["tracked_points_raw"] = undistorter.calibration.distort_points(pts, src)
            run.steps.append(res)
            run.status = res["status"].name
            bar.update(1)
            bar.set_postfix_str(f"{run.status} tracked={res['num_tracked']}")
    finally:
        bar.close()
    run.wall_time_s = time.perf_counter() - t0
    return run


def memory_calibration(memory: VisualMemory) -> Calibration:
    """The calibration a memory was built with (its pinhole camera when it records none)."""
    where = f"memory {memory.folder}"
    return Calibration.of_memory(memory.camera, memory.store.get_meta("calibration"), where)


def replay_recording(
    memory: str | Path,
    recording: str | Path,
    desired_image: np.ndarray,
    *,
    calibration: Calibration | None = None,
    calibration_name: str = "",
    desired_name: str = "--desired-image",
    topic: str | None = None,
    mode: str = "default",
    method: str = "proposed",
    seed: int = 1,
    max_steps: int | None = None,
    progress: bool = False,
) -> tuple[ImagePath, ReplayRun]:
    """Plan from a recording's first frame to ``desired_image`` and replay the recording.

    Parameters
    ----------
    memory : str or Path
        The memory folder.
    recording : str or Path
        A video file, an image folder or a ROS bag (``vmserv.memory.image_sources.ImageSource``).
    topic : str, optional
        A bag's image topic.
    desired_image : ndarray
        (H, W) uint8, taken by the recording's camera (undistorted like the frames).
    calibration : Calibration, optional
        The recording camera's; default :func:`memory_calibration`.

    Returns
    -------
    (ImagePath, ReplayRun)

    Raises
    ------
    ValueError
        Naming the file: a frame or the desired image of another size than the calibration's,
        an undecodable frame or video; NotLocatedError when the first frame or the desired image
        is not found in the memory.
    """
    src = ImageSource(recording, topic)
    with VisualMemory.open(memory) as mem:
        cal = calibration if calibration is not None else memory_calibration(mem)
        target = Camera.from_dict(mem.camera)
        undistort = cal.undistorter(target, calibration_name or f"the memory {mem.folder}")
        desired = undistort.image(np.ascontiguousarray(desired_image), desired_name)
        frames = src.frames(undistort)
        first = next(frames, None)
        if first is None:
            raise ValueError(f"replay: {recording} holds no image")
        path = plan_path(mem, first[1], desired)
    ctl = make_controller(path, mode=mode, method=method, seed=seed)
    run = replay_frames(
        ctl,
        itertools.chain([first], frames),
        max_steps=max_steps,
        undistorter=undistort,
        source=str(recording),
        progress=progress,
    )
    return path, run
