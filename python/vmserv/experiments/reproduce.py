"""The experiments of Section IV as one command: ``vmserv reproduce``.

For the default scene and several seeded random scenes, a base is acquired, a memory built, and
the image path planned between the scene's demo start and goal images. Every comparison method
(``proposed``, ``interpolation`` = method (a), ``switching`` = method (b)) then servoes the
free-flying camera along that path, and along the same path with images b and f (path images 1
and N - 1) turned by 180 degrees about the optical axis. Every run uses the same controller
parameters (speed limits, perception, gains): the defaults of ``controller.hpp``.

Outputs (in the chosen folder): ``results.json``, ``results.md`` (the table, the means, the
ratios and whether each target of the paper's claims is met) and Figures 5-8 as PNG files.

The study's pieces, a module each: :mod:`~vmserv.experiments.study_settings` (seeds, methods,
dt, step cap), :mod:`~vmserv.experiments.random_scenes`, :mod:`~vmserv.experiments.rotated_views`,
:mod:`~vmserv.experiments.study` (the runs), :mod:`~vmserv.experiments.results` (targets and
``results.md``) and :mod:`~vmserv.experiments.study_figures` (Figures 5-8, drawn by
:mod:`~vmserv.experiments.figures`). Their public names are re-exported here.
"""

from __future__ import annotations

import json
from pathlib import Path

from vmserv.experiments.random_scenes import (
    random_scene,
    random_scene_spec,
    shared_textures,
    straight_route_min_coverage,
)
from vmserv.experiments.results import evaluate_targets, write_results_markdown
from vmserv.experiments.rotated_views import (
    pixel_rotation,
    rotate_path_image,
    rotated_indices,
    with_rotated_views,
)
from vmserv.experiments.study import run_experiments
from vmserv.experiments.study_figures import write_figures
from vmserv.experiments.study_settings import DEFAULT_SEEDS, MAX_STEPS, METHODS

__all__ = [
    "DEFAULT_SEEDS",
    "MAX_STEPS",
    "METHODS",
    "evaluate_targets",
    "pixel_rotation",
    "random_scene",
    "random_scene_spec",
    "rewrite_outputs",
    "rotate_path_image",
    "rotated_indices",
    "run_experiments",
    "shared_textures",
    "straight_route_min_coverage",
    "with_rotated_views",
    "write_results_markdown",
]


# --------------------------------------------------------------------------- CLI


#: The lists every results.json holds.
RESULT_LISTS = ("scenes", "runs")


def rewrite_outputs(out_dir: str | Path, figures: bool = True) -> dict:
    """Recompute the targets and rewrite ``results.md`` (and the figures) from the
    ``results.json`` and trajectories of an earlier run in ``out_dir``; no run is repeated."""
    out = Path(out_dir)
    f = out / "results.json"
    if not f.exists():
        raise FileNotFoundError(f"no results.json in {out}: run vmserv reproduce first")
    try:
        results = json.loads(f.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{f}: not valid JSON ({exc})") from None
    if not isinstance(results, dict) or not all(
        isinstance(results.get(k), list) for k in RESULT_LISTS
    ):
        raise ValueError(
            f"{f}: not the results of vmserv reproduce (expected an object with the lists "
            f"{', '.join(RESULT_LISTS)})"
        )
    results["targets"] = evaluate_targets(results)
    if figures and "default" in [s["scene"] for s in results["scenes"]]:
        results["figures"] = write_figures(out, results)
    f.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    write_results_markdown(results, out / "results.md")
    return results
