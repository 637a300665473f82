"""The controller driven by frames that arrive from outside: a camera driver, a ROS topic.

:class:`LiveServo` answers every frame with exactly one command and a status, whatever the
frame holds. The first good frame is located in the memory and the image path planned from it
to the desired image, as ``vmserv servo`` does; the controller then steps on every frame. It is
the transport-independent half of the ROS node (:mod:`vmserv.ros.servo_node`): a transport
turns its messages into a grey image and a :class:`~vmserv.geometry.calibration.Calibration`,
and the answer back into its own message.

Safety rules, each a zero command with a status saying why:

- a frame whose calibration differs from the memory's (size, intrinsics, distortion), a frame of
  another size than its calibration, a frame that cannot be read: ``ERROR`` and its reason; the
  next good frame is answered as usual;
- no frame for a while (the transport's watchdog calls :meth:`LiveServo.timeout`):
  ``IMAGE_TIMEOUT``;
- ``CONVERGED``, ``STALLED``, a status that holds the robot for more than
  ``max_holding_frames`` frames, a non-finite twist or a shutdown: the servo stops, and every
  later frame gets a zero command and that final status.

Commands: for a free camera or an arm, the camera twist (6,) (v, omega) in the camera frame; for
a mobile base, its (v, omega) (2,), the laws solved on the base's velocities (the controller's
robot Jacobian, ``J = cVe eJe`` of the camera mount ``eMc``).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from vmserv import _core
from vmserv.control.controller import controller_params, make_controller
from vmserv.control.live_answers import Answer, LiveAnswers, check_qdot_max
from vmserv.control.replay import memory_calibration
from vmserv.control.servo import HOLDING, TERMINAL
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.geometry.poses import velocity_twist_matrix
from vmserv.memory.planning import plan_path
from vmserv.memory.visual_memory import VisualMemory
from vmserv.robots.robot import check_pose
from vmserv.schema import check_int, check_number

__all__ = ["ROBOT_KINDS", "STATUSES", "Answer", "LiveServo"]

_log = logging.getLogger(__name__)

#: the robots a live servo commands: what its command is
ROBOT_KINDS = {
    "camera": "camera twist (6,)",
    "arm": "camera twist (6,)",
    "mobile": "base (v, omega) (2,)",
}
#: the statuses of a live servo beyond the controller's (ControllerStatus names)
STATUSES = ("WAITING", "ERROR", "IMAGE_TIMEOUT", "SHUTDOWN")


class LiveServo(LiveAnswers):
    """The controller on frames from outside (see the module).

    Parameters
    ----------
    memory : str or Path
        The memory folder.
    desired_image : ndarray
        (H, W) uint8, taken by the memory's camera (undistorted as the memory's images are).
    robot : str
        One of :data:`ROBOT_KINDS`.
    mount : (4, 4) array_like, optional
        For ``robot="mobile"`` (required): ``eMc``, the camera in the base frame (x forward,
        z up, at the axle's centre on the floor).
    qdot_max : (2,) array_like
        For ``robot="mobile"``: the bounds of |v| (m/s) and |omega| (rad/s).
    mode, method : str
        As ``vmserv.control.controller.make_controller``.
    max_holding_frames : int
        Frames the controller may hold the robot (lost features, no geometry) before it stops.
    intrinsics_tolerance : float
        The relative agreement asked of a frame's calibration with the memory's.
    **params
        Controller parameters (``vmserv._core.ControllerParams`` fields), checked here.

    Raises
    ------
    ValueError
        For bad parameters, a desired image of another size than the memory's camera, a mobile
        robot without a mount.
    """

    def __init__(
        self,
        memory: str | Path,
        desired_image: np.ndarray,
        *,
        robot: str = "camera",
        mount: Any = None,
        qdot_max: Any = (0.5, 1.0),
        mode: str = "default",
        method: str = "proposed",
        max_holding_frames: int = 100,
        intrinsics_tolerance: float = 0.01,
        **params: Any,
    ) -> None:
        if robot not in ROBOT_KINDS:
            raise ValueError(f"robot: expected one of {', '.join(ROBOT_KINDS)}, got {robot!r}")
        check_int(max_holding_frames, "max_holding_frames", 1)
        check_number(intrinsics_tolerance, "intrinsics_tolerance", 0.0, above=True)
        controller_params(mode, method, **params)  # checked now, not at the first frame
        self.robot = robot
        self._mode, self._method, self._params = mode, method, dict(params)
        self._jacobian = None
        if robot == "mobile":
            if mount is None:
                raise ValueError(
                    "robot mobile: the camera mount eMc is required (the camera's pose in the "
                    "base frame)"
                )
            eMc = check_pose(mount, "mount")
            qmax = check_qdot_max(qdot_max)
            cVe = velocity_twist_matrix(np.linalg.inv(eMc))
            self._jacobian = (
                cVe,
                np.array(_core.UnicycleBase.eJe()),
                qmax,
                _core.RobotKind.UNICYCLE,
            )
        self._max_holding = max_holding_frames
        self._tolerance = intrinsics_tolerance
        self._memory = VisualMemory.open(memory)
        try:
            self.calibration = memory_calibration(self._memory)
            target = Camera.from_dict(self._memory.camera)
            undistort = self.calibration.undistorter(target, f"the memory {memory}")
            self._desired = undistort.image(np.ascontiguousarray(desired_image), "desired image")
        except Exception:
            self._memory.close()
            raise
        self._undistort = undistort
        self._controller: Any = None
        self.path: Any = None
        self._last: Answer = Answer(self.zero(), "WAITING")
        self._stopped: Answer | None = None
        self._holding = 0

    def frame(self, image: np.ndarray, calibration: Calibration, what: str = "image") -> Answer:
        """Answer one frame: (H, W) uint8 grey, taken by a camera of ``calibration``."""
        if self._stopped is not None:
            return self._stopped
        grey = self._grey(image, calibration, what, "the memory's")
        if isinstance(grey, Answer):
            return grey
        if self._controller is None:
            try:
                self._start(grey)
            except ValueError as exc:  # not located, no route
                return self._hold("ERROR", f"cannot plan from this image: {exc}")
        t0 = time.perf_counter()
        res = self._controller.step(grey)
        return self._answer(res, 1e3 * (time.perf_counter() - t0))

    def _start(self, grey: np.ndarray) -> None:
        self.path = plan_path(self._memory, grey, self._desired)
        ctl = make_controller(self.path, self._mode, self._method, **self._params)
        if self._jacobian is not None:
            ctl.set_robot_jacobian(*self._jacobian)
        self._controller = ctl
        _log.info("live servo: image path of %d images planned", len(self.path.names))

    def _answer(self, res: dict, step_ms: float) -> Answer:
        status = res["status"]
        command = np.asarray(
            res["robot_velocity" if self._jacobian is not None else "twist"], dtype=float
        )
        if command.shape != self.zero().shape or not np.all(np.isfinite(command)):
            return self._stop("ERROR", f"the controller gave a bad command {command.tolist()}")
        self._last = Answer(
            command,
            status.name,
            int(res["step"]),
            int(res["num_tracked"]),
            int(res["i_star"]),
            float(res["error_norm"]) if np.isfinite(res["error_norm"]) else None,
            step_ms=step_ms,
        )
        if status in TERMINAL:
            return self._stop(status.name, res["message"] or status.name.lower())
        self._holding = self._holding + 1 if status in HOLDING else 0
        if self._holding > self._max_holding:
            return self._stop(status.name, f"held for {self._holding} frames: {res['message']}")
        if status in HOLDING:
            return self._hold(status.name, res["message"] or status.name.lower())
        return self._last
