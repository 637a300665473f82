"""The bound online controller (Section III.B), built from an
:class:`~vmserv.memory.image_path.ImagePath`.

The control law runs in C++ (``vmserv._core.Controller``); this module builds it from a path and
named parameters. Modes: ``"default"`` (the law with the additions that make it converge, see
docs/method.md) and ``"paper"`` (the law as written).
"""

from __future__ import annotations

from typing import Any

import numpy as np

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


def path_structure(path: ImagePath) -> Any | None:
    """The path's local 3D structure the controller runs on, or None for a planar path.

    Raises
    ------
    ValueError
        If the path has a structure whose chain broke (its ``status`` is not ``"ok"``): the
        message says where and why, rather than servoing on half a structure.
    """
    structure = getattr(path, "structure", None)
    if structure is None:
        return None
    status = str(getattr(structure, "status", "ok"))
    if status != "ok":
        raise ValueError(f"image path: its local 3D structure is unusable: {status}")
    return structure


def make_controller(
    path: ImagePath,
    mode: str = "default",
    method: str = "proposed",
    *,
    planar: bool = False,
    **overrides: Any,
) -> _core.Controller:
    """The controller for ``path``; see :func:`controller_params` for the parameters.

    A path with a local 3D structure (``path.structure``, its ``depths`` and ``poses``) runs the
    non-planar geometry (the current pose by PnP on the points' 3D positions, reprojection from
    them, per-point depths) and the 2.5D final servo; a path without one runs the planar geometry
    (the current collineations). ``planar=True`` ignores the structure: the planar law on the
    same path, for comparison.
    """
    params = controller_params(mode, method, **overrides)
    structure = None if planar else path_structure(path)
    extra: dict[str, Any] = {}
    if structure is not None:
        extra = {
            "depths": [np.asarray(d, dtype=np.float64) for d in structure.depths],
            "poses": [np.asarray(P, dtype=np.float64) for P in structure.poses],
        }
    return _core.Controller(
        path.points,
        path.point_ids,
        path.collineations,
        Camera.from_dict(path.camera).to_intrinsics(),
        params,
        path.images or None,
        **extra,
    )
