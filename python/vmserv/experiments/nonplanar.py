"""The controller in a non-planar world against today's planar law (docs/nonplanar.md).

:func:`compare_laws` builds a 3D scene's memory (cached as the demo's), plans the image path
between the scene's ``demo`` start and goal and runs, on the free-flying camera:

- the non-planar law (the path's local 3D structure: PnP geometry, 2.5D final servo) and the
  planar law (the structure ignored: the current collineations) on that path;
- both laws on a path through the same views whose points lie on every surface, its structure
  from simulator truth (:func:`vmserv.testing.ground_truth_path_3d`): the planned path keeps
  only the points its edges verified, this one every Harris point the views see;
- the faults, with the non-planar law on the planned path: a flat box over the right half of the
  image (where the attracted points enter while the camera turns right) for 4 s, and 2 px of
  Gaussian tracking noise.

Each run is summarized (status, the message of its last step, path length, rotation, final error
against the simulator's truth, fewest tracked points, the statuses seen); the top view of the
runs goes to ``comparison_top.png``, everything to ``comparison.json``. Ground truth serves the
summaries and the truth path only; the controller never sees it.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

_log = logging.getLogger(__name__)

#: the occluding box: the image's right half, from this step ...
BOX_FROM = 40
#: ... to this one (4 s at 0.04 s a step)
BOX_TO = 140
#: the tracking noise of the noise fault [px]
NOISE_PX = 2.0


def hide_right_half(k: int, image: np.ndarray) -> np.ndarray:
    """The fault's frame filter: a flat grey box over the right half from BOX_FROM to BOX_TO."""
    if BOX_FROM <= k < BOX_TO:
        image = image.copy()
        image[:, image.shape[1] // 2 :] = 128
    return image


def _summary(run: Any, final_wMc: np.ndarray, goal: np.ndarray) -> dict[str, Any]:
    from vmserv.geometry.poses import pose_distance

    s = run.summary()
    t_err, r_err = pose_distance(final_wMc, goal)
    return {
        "status": s["status"],
        "message": run.steps[-1]["message"] if run.steps else "",
        "steps": s["iterations"],
        "path_length_m": s["path_length_m"],
        "total_rotation_deg": s["total_rotation_deg"],
        "final_translation_error_m": t_err,
        "final_rotation_error_deg": r_err,
        "min_tracked": s["min_visible_points"],
        "statuses": dict(Counter(st["status"].name for st in run.steps)),
        "nonfinite_twists": int(
            sum(not np.all(np.isfinite(np.asarray(st["twist"]))) for st in run.steps)
        ),
    }


def compare_laws(
    scene: str = "corner",
    out_dir: str | Path = "out/nonplanar",
    *,
    cache_dir: str | Path | None = None,
    max_steps: int = 2500,
    faults: bool = True,
    progress: bool = False,
) -> dict[str, Any]:
    """Run the comparison on ``scene`` (a scene with a ``demo`` block); returns the summaries
    (also written to ``out_dir/comparison.json``) with the figure ``comparison_top.png``."""
    from vmserv.experiments import figures
    from vmserv.sim.scene import Scene

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = Scene.load(scene)
    planned, every, views = _paths(sc, out, cache_dir, progress)
    results: dict[str, Any] = {}
    trajectories: dict[str, np.ndarray] = {}
    for name, (path, planar, kw) in _jobs(planned, every, faults).items():
        summary, poses = _run_law(sc, path, planar, max_steps, **kw)
        results[name] = summary
        trajectories[name] = poses
        _log.info(
            "[nonplanar] %s: %s after %d steps, %.2f m, error %.1f mm %.2f deg",
            name,
            summary["status"],
            summary["steps"],
            summary["path_length_m"],
            1e3 * summary["final_translation_error_m"],
            summary["final_rotation_error_deg"],
        )
    shown = {k: v for k, v in trajectories.items() if "fault" not in k}
    figures.plot_trajectories_2d(
        {k: shown[k] for k in list(shown)[:4]},
        out / "comparison_top.png",
        sc,
        views=views,
        title="the corner: the two laws from the same start (top view)",
    )
    report = {"scene": str(sc.path), "path": _path_report(planned, every), "runs": results}
    with open(out / "comparison.json", "w") as f:
        json.dump(report, f, indent=2)
    return report


def _paths(
    sc: Any, out: Path, cache_dir: str | Path | None, progress: bool
) -> tuple[Any, Any, list[np.ndarray]]:
    """(the path planned through the scene's cached memory (saved as ``image_path.npz``), the
    path through the same views with the points of every surface (simulator truth), the views'
    poses)."""
    from vmserv.experiments.demo import prepare_memory
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.sim.acquisition import load_poses
    from vmserv.testing import ground_truth_path_3d

    start, goal = sc.demo["start"], sc.demo["goal"]
    base, mem_dir, _ = prepare_memory(
        sc, cache_dir=Path(cache_dir) if cache_dir else None, progress=progress
    )
    with VisualMemory.open(mem_dir) as memory:
        planned = plan_path(memory, sc.render(start), sc.render(goal))
    planned.save(out / "image_path.npz")
    gt = load_poses(base / "poses.json")
    views = [start] + [gt[n] for n in planned.names[1:-1]] + [goal]
    return planned, ground_truth_path_3d(sc, views), views


def _jobs(planned: Any, every: Any, faults: bool) -> dict[str, tuple[Any, bool, dict]]:
    """``{name: (path, planar law?, controller options)}`` of the runs compared."""
    jobs: dict[str, tuple[Any, bool, dict]] = {
        "non-planar law, planned path": (planned, False, {}),
        "planar law, planned path": (planned, True, {}),
        "non-planar law, points on every surface": (every, False, {}),
        "planar law, points on every surface": (every, True, {}),
    }
    if faults:
        jobs["non-planar law, box over half the image"] = (
            planned,
            False,
            {"frame_filter": hide_right_half},
        )
        jobs[f"non-planar law, {NOISE_PX:g} px tracking noise"] = (
            planned,
            False,
            {"tracking_noise_px": NOISE_PX},
        )
    return jobs


def _run_law(
    sc: Any, path: Any, planar: bool, max_steps: int, **kw: Any
) -> tuple[dict, np.ndarray]:
    """One run of the free camera from the scene's demo start: its summary and poses (N, 4, 4)
    (``kw``: the controller's options, and a ``frame_filter``)."""
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.robots.registry import make_robot

    start, goal = sc.demo["start"], sc.demo["goal"]
    frame_filter = kw.pop("frame_filter", None)
    ctl = make_controller(path, planar=planar, **kw)
    robot = make_robot("camera", start)
    r = run_servo(ctl, robot, sc.render, goal=goal, max_steps=max_steps, frame_filter=frame_filter)
    return _summary(r, robot.pose(), goal), np.array(r.poses)


def _path_report(planned: Any, every: Any) -> dict[str, Any]:
    """The planned path's images, models, structure and matches, and the points of both paths."""
    return {
        "names": planned.names,
        "edge_models": planned.edge_models,
        "structure_status": planned.structure.status if planned.structure else None,
        "matches": [len(planned.matching_set(i)) for i in range(planned.num_images - 1)],
        "points_every_surface": [len(p) for p in every.points],
        "points_planned": [len(p) for p in planned.points],
    }
