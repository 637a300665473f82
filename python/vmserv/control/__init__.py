"""Control (Section III): the bound online controller and the closed loop around it.

Above ``memory`` (the controller is built from an :class:`~vmserv.memory.image_path.ImagePath`)
and ``robots`` (the loop drives a :class:`~vmserv.robots.robot.Robot`), below ``experiments``.
The control law itself runs in C++ (``vmserv._core.Controller``).

- :mod:`~vmserv.control.controller`: :func:`make_controller` and :func:`controller_params`
  (modes and comparison methods by name).
- :mod:`~vmserv.control.servo`: :func:`run_servo`, the loop render -> step -> twist -> robot,
  and :class:`ServoRun`, its log and summary (ground truth from the simulator).
"""

from __future__ import annotations

from vmserv.control.controller import METHODS, MODES, controller_params, make_controller
from vmserv.control.servo import ServoRun, run_servo

__all__ = ["METHODS", "MODES", "ServoRun", "controller_params", "make_controller", "run_servo"]
