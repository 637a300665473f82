"""vmserv: robot motion control from a visual memory.

The C++ core (``vmserv._core``) holds the collineation geometry, the visibility potential, the
control law and the simulator; this package orchestrates memory construction, retrieval,
planning and the servo loop.
"""

from __future__ import annotations

try:
    from vmserv import _core
except ImportError as exc:  # pragma: no cover - exercised only on a broken install
    raise ImportError(
        "vmserv's compiled module vmserv._core is missing or failed to load "
        f"({exc}). Build it with `bash scripts/setup.sh` (see README.md)."
    ) from exc

from vmserv._core import (
    CameraIntrinsics,
    ControllerStatus,
    ControlMode,
    HomographyFit,
    Method,
    PlanarMotion,
    SceneRenderer,
    SimulatedCamera,
    compose_chain,
    decompose_collineation,
    decompose_collineation_all,
    depth_ratios,
    estimate_homography,
    homography_dlt,
    metric_from_pixel,
    normalize_collineation,
    partial_pose,
    pixel_from_metric,
    theta_u,
    transfer_errors,
    transfer_points,
)

__version__: str = _core.__version__

__all__ = [
    "CameraIntrinsics",
    "ControlMode",
    "ControllerStatus",
    "HomographyFit",
    "Method",
    "PlanarMotion",
    "SceneRenderer",
    "SimulatedCamera",
    "__version__",
    "compose_chain",
    "decompose_collineation",
    "decompose_collineation_all",
    "depth_ratios",
    "estimate_homography",
    "homography_dlt",
    "metric_from_pixel",
    "normalize_collineation",
    "partial_pose",
    "pixel_from_metric",
    "theta_u",
    "transfer_errors",
    "transfer_points",
]
