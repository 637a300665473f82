"""Simulation: the scene (photographs on z = 0 or anywhere) and the image-base acquisition.

Above ``geometry`` (poses, the camera record), below ``memory`` (which reads the folders this
area writes, never the scene itself): the memory and the controller see images only, the
ground-truth poses written here serve evaluation.

- :mod:`~vmserv.sim.scene`: :class:`Scene`, its YAML file (validated), rendering, top views.
- :mod:`~vmserv.sim.texture_placement`: a texture's corners from its pose wMt or floor placement.
- :mod:`~vmserv.sim.acquisition`: a lawn-mower grid of jittered views written as an image base
  (``images/``, ``camera.json``, ``poses.json``, ``acquisition.json``).
"""

from __future__ import annotations

from vmserv.sim.acquisition import (
    AcquisitionResult,
    AcquisitionSettings,
    PlannedView,
    acquire,
    load_poses,
    plan_views,
)
from vmserv.sim.scene import (
    DEFAULT_SCENE,
    DEMO_POSES,
    Scene,
    Texture,
    default_scene_path,
    load_grey_image,
    resolve_scene_path,
)

__all__ = [
    "DEFAULT_SCENE",
    "DEMO_POSES",
    "AcquisitionResult",
    "AcquisitionSettings",
    "PlannedView",
    "Scene",
    "Texture",
    "acquire",
    "default_scene_path",
    "load_grey_image",
    "load_poses",
    "plan_views",
    "resolve_scene_path",
]
