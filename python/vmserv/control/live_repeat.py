"""The repeat of a taught route driven by frames that arrive from outside: a ROS topic.

:class:`LiveRepeat` answers every frame with exactly one (v, omega) command and a status, as
:class:`vmserv.control.live_servo.LiveServo` does for the servo, and with the same answers
(:class:`~vmserv.control.live_answers.Answer`): it is the transport-independent half of the ROS
node :mod:`vmserv.ros.repeat_node`. The first good frame is located in the route's memory and
the base's pose measured against its key frames (:meth:`RouteFollower.start`); the route
follower then steps on every frame, with the base's odometry when the transport has it.

Safety rules, each a zero command with a status saying why:

- a frame whose calibration differs from the route's camera, a frame that cannot be read, a
  first frame that cannot be located on the route: ``ERROR`` and its reason (the next frame is
  tried again);
- a frame whose pose cannot be measured: ``HOLDING``; ``max_lost_frames`` of them in a row end
  the repeat with ``LOST``;
- no frame for a while: ``IMAGE_TIMEOUT``;
- ``ARRIVED``, ``LOST``, a non-finite command or a shutdown: the repeat stops, and every later
  frame gets a zero command and that final status.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.control.live_answers import Answer, LiveAnswers, check_qdot_max
from vmserv.control.replay import memory_calibration
from vmserv.control.route_follower import FollowerAnswer, FollowerStatus, RouteFollower
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.memory.taught_route import TaughtRoute
from vmserv.memory.visual_memory import VisualMemory
from vmserv.schema import check_int, check_number

__all__ = ["LiveRepeat"]

_log = logging.getLogger(__name__)


class LiveRepeat(LiveAnswers):
    """The route follower on frames from outside (see the module).

    Parameters
    ----------
    teach_dir : str or Path
        The teach folder (``vmserv teach``).
    to : int, optional
        The key frame to stop on (default the last).
    speed : float, optional
        Forward speed (m/s; default the route's).
    qdot_max : (2,) array_like
        The bounds of |v| (m/s) and |omega| (rad/s); the route's speed is capped by the first.
    intrinsics_tolerance : float
        The relative agreement asked of a frame's calibration with the route's camera.
    max_lost_frames : int
        Frames in a row without a pose after which the repeat ends (``LOST``).

    Raises
    ------
    ValueError
        For a teach folder that cannot be read, or bad parameters.
    """

    robot = "mobile"

    def __init__(
        self,
        teach_dir: str | Path,
        *,
        to: int | None = None,
        speed: float | None = None,
        qdot_max: Any = (0.5, 1.0),
        intrinsics_tolerance: float = 0.01,
        max_lost_frames: int = 125,
    ) -> None:
        qmax = check_qdot_max(qdot_max)
        self._tolerance = check_number(
            intrinsics_tolerance, "intrinsics_tolerance", 0.0, above=True
        )
        self.route = TaughtRoute.load(teach_dir)
        self._memory = VisualMemory.open(self.route.memory_folder)
        try:
            speed = self.route.speed if speed is None else speed
            self.follower = RouteFollower(
                self.route,
                self._memory,
                to=to,
                speed=min(check_number(speed, "speed", 0.0, above=True), float(qmax[0])),
                max_angular_speed=float(qmax[1]),
                max_lost_frames=check_int(max_lost_frames, "max_lost_frames", 1),
            )
            self.calibration = memory_calibration(self._memory)
            target = Camera.from_dict(self._memory.camera)
            self._undistort = self.calibration.undistorter(target, f"the route {teach_dir}")
        except Exception:
            self._memory.close()
            raise
        self._qmax = qmax
        self._started = False
        self._steps = 0
        #: the base's (v, omega) measured by its wheels since the last frame, set by the
        #: transport (an odometry topic); None: the last command stands for it
        self.odometry: tuple[float, float] | None = None
        #: the frame's time (s), set by the transport (the image's stamp): the period between two
        #: frames over which the odometry moves the last pose; None: the follower's dt
        self.stamp: float | None = None
        self._last_stamp: float | None = None
        self._last = Answer(self.zero(), "WAITING")
        self._stopped: Answer | None = None

    def frame(self, image: np.ndarray, calibration: Calibration, what: str = "image") -> Answer:
        """Answer one frame: (H, W) uint8 grey, taken by a camera of ``calibration``."""
        if self._stopped is not None:
            return self._stopped
        grey = self._grey(image, calibration, what, "the route's")
        if isinstance(grey, Answer):
            return grey
        odometry, self.odometry = self.odometry, None
        if self.stamp is not None and self._last_stamp is not None:
            period = self.stamp - self._last_stamp
            if math.isfinite(period) and 1e-3 <= period <= 1.0:
                self.follower.dt = period
        self._last_stamp, self.stamp = self.stamp, None
        if not self._started:
            try:
                k = self.follower.start(grey)
            except ValueError as exc:  # not located, no pose against the key frames
                return self._hold("ERROR", f"cannot start the repeat from this image: {exc}")
            self._started = True
            _log.info("live repeat: started at key frame %d of %d", k, len(self.route))
            odometry = (0.0, 0.0)  # the start frame's own: the base has not moved since
        return self._answer(self.follower.step(grey, odometry))

    def _answer(self, a: FollowerAnswer) -> Answer:
        self._steps += 1
        command = np.clip(np.array([a.v, a.omega], dtype=float), -self._qmax, self._qmax)
        extra = {
            "keyframe": a.keyframe,
            "inliers": a.inliers,
            "reacquired": a.reacquired,
            **{k: getattr(a, k) for k in ("lateral", "heading", "remaining")
               if math.isfinite(getattr(a, k))},
        }  # fmt: skip
        self._last = Answer(
            command, str(a.status), self._steps, a.tracked, step_ms=a.step_ms, extra=extra
        )
        if not np.all(np.isfinite(command)):
            return self._stop("ERROR", f"the route follower gave a bad command {command.tolist()}")
        if a.status is FollowerStatus.ARRIVED:
            return self._stop("ARRIVED", f"on key frame {a.keyframe}, the route's end")
        if a.status is FollowerStatus.LOST:
            return self._stop("LOST", "no pose against the key frames for too many frames")
        if a.status is FollowerStatus.HOLDING:
            return self._hold("HOLDING", "no pose against the key frames on this frame")
        return self._last
