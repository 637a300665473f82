"""Figures 5-8 of ``vmserv reproduce``, drawn by :mod:`vmserv.experiments.figures` from the
default scene's path and the runs saved in the study's folder (so that ``--rewrite`` can redraw
them without running anything)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.experiments import figures
from vmserv.experiments.results import find_run
from vmserv.experiments.study_settings import METHOD_LABELS, METHODS
from vmserv.memory.image_path import ImagePath

__all__ = ["FIG8_RUNS", "path_view_positions", "write_figures"]

#: the runs of Fig. 8: (method, b and f rotated, label, line style)
FIG8_RUNS: tuple[tuple[str, bool, str, dict], ...] = (
    ("proposed", False, "proposed", {"color": "tab:blue"}),
    ("proposed", True, "proposed, b and f rotated", {"color": "tab:orange", "ls": "--"}),
    ("interpolation", True, "(a), b and f rotated", {"color": "tab:green", "lw": 1.0}),
    ("switching", True, "(b), b and f rotated", {"color": "tab:red", "lw": 1.0}),
)


def path_view_positions(scene_dir: Path, path: ImagePath, scene: Any) -> np.ndarray:
    """(N + 1, 3) camera centres (world, m) of the path's views: the base images' ground truth
    (``scene_dir/base/poses.json``), the demo start and goal for the query images. Evaluation
    only."""
    poses = json.loads((scene_dir / "base" / "poses.json").read_text())
    out = []
    for k, n in enumerate(path.names):
        if k == 0:
            out.append(scene.demo["start"][:3, 3])
        elif k == path.num_images - 1:
            out.append(scene.demo["goal"][:3, 3])
        else:
            out.append(np.asarray(poses[n.split("@")[0]][:3], float))
    return np.array(out)


def write_figures(out: Path, results: dict) -> dict[str, str]:
    """Figures 5-8 for the default scene, written into ``out``; returns {figure: file name}.

    Fig. 5 needs the default scene's path (``out/scenes/default/path.npz``), Fig. 6 the proposed
    plain run's tG_0 (``runs/proposed_plain_tG0.npy``), Figs. 7 and 8 the runs' poses named in
    ``results["runs"]``; a figure whose runs are missing is not drawn.
    """
    from vmserv.sim.scene import Scene

    scene_dir = out / "scenes" / "default"
    scene = Scene.default()
    path = ImagePath.load(scene_dir / "path.npz")
    views = path_view_positions(scene_dir, path, scene)

    def traj(method: str, rotated: bool) -> np.ndarray | None:
        r = find_run(results["runs"], "default", method, rotated)
        return None if r is None else np.load(out / r["trajectory_file"])

    files: dict[str, str] = {}
    files["fig5"] = figures.plot_reprojection_on_first_image(
        path, out / "fig5_reprojection.png"
    ).name
    tG0 = scene_dir / "runs" / "proposed_plain_tG0.npy"
    if find_run(results["runs"], "default", "proposed", False) is not None and tG0.exists():
        files["fig6"] = figures.plot_principal_point_trajectory(
            path, np.load(tG0), out / "fig6_principal_point.png"
        ).name
    t7 = {METHOD_LABELS[m]: T for m in METHODS if (T := traj(m, False)) is not None}
    if t7:
        files["fig7"] = figures.plot_trajectories_2d(
            t7,
            out / "fig7_methods.png",
            scene,
            views,
            "Camera trajectories of the three methods (default scene)",
        ).name
    t8, styles = {}, {}
    for method, rotated, name, style in FIG8_RUNS:
        if (T := traj(method, rotated)) is not None:
            t8[name], styles[name] = T, style
    if t8:
        files["fig8"] = figures.plot_trajectories_2d(
            t8,
            out / "fig8_rotated.png",
            scene,
            views,
            "Plain and rotated (b, f turned by 180 deg) paths",
            styles=styles,
        ).name
    return files
