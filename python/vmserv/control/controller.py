"""The bound online controller (Section III.B), built from an
:class:`~vmserv.memory.image_path.ImagePath`.

The control law runs in C++ (``vmserv._core.Controller``); this module builds it from a path and
named parameters. Modes: ``"default"`` (the law with the additions that make it converge, see
docs/method.md) and ``"paper"`` (the law as written).
"""

from __future__ import annotations

from typing import Any

from vmserv import _core
from vmserv.geometry.camera import Camera
from vmserv.memory.image_path import ImagePath

MODES = {"default": _core.ControlMode.DEFAULT, "paper": _core.ControlMode.PAPER}
METHODS = {
    "proposed": _core.Method.PROPOSED,
    "interpolation": _core.Method.INTERPOLATION,
    "switching": _core.Method.SWITCHING,
}


def controller_params(
    mode: str = "default", method: str = "proposed", **overrides: Any
) -> _core.ControllerParams:
    """Controller parameters: the defaults of controller_params.hpp, ``mode``, ``method`` and any
    field overridden.

    Raises
    ------
    ValueError
        For an unknown mode, an unknown parameter name or an invalid value.
    """
    if mode not in MODES:
        raise ValueError(f"controller mode: expected one of {sorted(MODES)}, got {mode!r}")
    if method not in METHODS:
        raise ValueError(f"controller method: expected one of {sorted(METHODS)}, got {method!r}")
    params = _core.ControllerParams()
    params.mode = MODES[mode]
    params.method = METHODS[method]
    for name, value in overrides.items():
        if name.startswith("_") or not hasattr(params, name) or name == "validate":
            raise ValueError(f"controller parameter: unknown name {name!r}")
        try:
            setattr(params, name, value)
        except TypeError as exc:
            raise ValueError(f"controller parameter {name}: bad value {value!r} ({exc})") from exc
    params.validate()
    return params


def make_controller(
    path: ImagePath, mode: str = "default", method: str = "proposed", **overrides: Any
) -> _core.Controller:
    """The controller for ``path``; see :func:`controller_params` for the parameters."""
    params = controller_params(mode, method, **overrides)
    return _core.Controller(
        path.points,
        path.point_ids,
        path.collineations,
        Camera.from_dict(path.camera).to_intrinsics(),
        params,
        path.images or None,
    )
