"""Experiments: the demonstration and the experiments of Section IV, their figures and video.

The highest area below the command line: it composes every other area (scene, memory, planning,
controller, robots) into runs and writes their figures; no other area imports it.

- :mod:`~vmserv.experiments.demo`: :func:`run_demo`, the whole pipeline on the default scene.
- :mod:`~vmserv.experiments.reproduce`: :func:`run_experiments`, every method on several scenes,
  split by concept into ``study`` (the runs), ``random_scenes``, ``rotated_views``, ``results``
  (targets and ``results.md``), ``study_figures`` and ``study_settings``.
- :mod:`~vmserv.experiments.figures`: the one figure module (Figures 5-8 and trajectories) of both
  the demo and the study; :mod:`~vmserv.experiments.video`: the demo's frames.

Its modules load matplotlib and video writers; they are imported on first use of a name here.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["run_demo", "run_experiments"]

_LAZY = {"run_demo": "vmserv.experiments.demo", "run_experiments": "vmserv.experiments.reproduce"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
