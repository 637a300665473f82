"""What a live controller (a servo or a repeat driven by frames from outside) answers, and the
answers that do not come from a step: :class:`Answer` and :class:`LiveAnswers`, the base of
:class:`vmserv.control.live_servo.LiveServo` and :class:`vmserv.control.live_repeat.LiveRepeat`.

A transport (:mod:`vmserv.ros.servo_node`) calls ``frame`` for each frame and these for the
rest: ``waiting`` (a frame that cannot be used yet), ``error`` (a frame it could not read),
``timeout`` (no frame for a while) and ``shutdown``. Each is a zero command with a status and a
reason; once the controller has stopped, every answer is its final one.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from vmserv.geometry.camera_info import same_intrinsics

__all__ = ["Answer", "LiveAnswers", "check_qdot_max"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Answer:
    """A live controller's answer to one frame (or to a timeout, a shutdown).

    Attributes
    ----------
    command : ndarray
        (6,) camera twist or (2,) base (v, omega); finite; zeros when stopped or waiting.
    status : str
        A ``ControllerStatus`` name or one of :data:`STATUSES`.
    step : int
        The controller's steps so far.
    tracked : int
        Points tracked in the last step.
    i_star : int
        The path image attracted (-1 before the first step).
    error_estimate : float or None
        The controller's norm of its error (its own estimate, not a ground truth).
    reason : str or None
        Why the command is zero (an error, a stop), else None.
    stopped : bool
        Whether the controller has stopped for good (every later answer is this one).
    step_ms : float or None
        The controller step's time on this frame (ms), when it stepped.
    extra : dict or None
        Fields of the status beyond these (the repeat's key frame and place on the route).
    """

    command: np.ndarray
    status: str
    step: int = 0
    tracked: int = 0
    i_star: int = -1
    error_estimate: float | None = None
    reason: str | None = None
    stopped: bool = False
    step_ms: float | None = None
    extra: dict[str, Any] | None = None

    def record(self) -> dict[str, Any]:
        """The status as a JSON object's fields (``reason`` only when there is one)."""
        out: dict[str, Any] = {
            "status": self.status,
            "step": self.step,
            "tracked": self.tracked,
            "i_star": self.i_star,
            "error_estimate": self.error_estimate,
            "stopped": self.stopped,
        }
        if self.reason is not None:
            out["reason"] = self.reason
        if self.step_ms is not None:
            out["step_ms"] = self.step_ms
        if self.extra:
            out.update(self.extra)
        return out


def check_qdot_max(qdot_max: Any) -> np.ndarray:
    """A mobile base's bounds of |v| (m/s) and |omega| (rad/s), (2,); ValueError unless two
    positive finite numbers."""
    qmax = np.asarray(qdot_max, dtype=float)
    if qmax.shape != (2,) or not np.all(np.isfinite(qmax)) or np.any(qmax <= 0):
        raise ValueError(f"qdot_max: expected two positive numbers, got {qdot_max!r}")
    return qmax


class LiveAnswers:
    """The answers of a live controller that are not a step's (see the module). A subclass
    sets ``robot`` and keeps ``_last`` (its last step's answer), ``_stopped``, its memory
    (``_memory``), the memory's calibration (``calibration``), the undistorter into its camera
    (``_undistort``) and the agreement asked of a frame's calibration (``_tolerance``)."""

    robot = "camera"
    _last: Answer
    _stopped: Answer | None = None

    # ------------------------------------------------------------------ state
    def zero(self) -> np.ndarray:
        """The zero command of this robot: (v, omega) of a mobile base, else a camera twist."""
        return np.zeros(2 if self.robot == "mobile" else 6)

    @property
    def stopped(self) -> Answer | None:
        """The final answer once the servo has stopped, else None."""
        return self._stopped

    @property
    def last(self) -> Answer:
        return self._last

    # ------------------------------------------------------------------ answers
    def close(self) -> None:
        """Close the memory."""
        self._memory.close()

    def _grey(self, image: np.ndarray, calibration: Any, what: str, whose: str) -> Any:
        """The frame undistorted into the memory's camera, or the ``ERROR`` answer saying why it
        cannot be: its calibration differs from ``whose`` camera, or it cannot be read."""
        mismatch = same_intrinsics(calibration, self.calibration, self._tolerance)
        if mismatch is not None:
            return self._hold("ERROR", f"camera_info does not match {whose} camera: {mismatch}")
        try:
            return self._undistort.image(image, what)
        except ValueError as exc:
            return self._hold("ERROR", str(exc))

    def _hold(self, status: str, reason: str, stopped: bool = False) -> Answer:
        """A zero command with the last step's figures."""
        a = self._last
        z = self.zero()
        return Answer(
            z, status, a.step, a.tracked, a.i_star, a.error_estimate, reason, stopped, extra=a.extra
        )

    def _stop(self, status: str, reason: str) -> Answer:
        self._stopped = self._hold(status, reason, stopped=True)
        _log.info("%s stopped: %s (%s)", type(self).__name__, status, reason)
        return self._stopped

    def timeout(self, seconds: float) -> Answer:
        """The answer when no frame has come for ``seconds``: a zero command."""
        if self._stopped is not None:
            return self._stopped
        return self._hold("IMAGE_TIMEOUT", f"no image for {seconds:.3g} s")

    def shutdown(self, reason: str = "shut down") -> Answer:
        """Stop for good (a signal, the transport closing): the final zero command."""
        if self._stopped is None:
            self._stop("SHUTDOWN", reason)
        return self._stopped

    def waiting(self, reason: str) -> Answer:
        """The answer to a frame that cannot be used yet (its calibration has not come)."""
        if self._stopped is not None:
            return self._stopped
        return self._hold("WAITING", reason)

    def error(self, reason: str) -> Answer:
        """The answer to a frame that could not be read (the transport's own checks)."""
        if self._stopped is not None:
            return self._stopped
        return self._hold("ERROR", reason)
