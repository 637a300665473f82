"""Running the study of ``vmserv reproduce``: for every scene a base, a memory and a path; then
every method servoes the free-flying camera along the path, plain and with b and f rotated.

Every run writes its camera poses wMc (``runs/<method>_<case>.npy``), the controller's tG_0 a
step (``runs/<method>_<case>_tG0.npy``, NaN where it had none, for Fig. 6) and its summary
(``runs/<method>_<case>.json``) in its scene's folder.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.experiments.random_scenes import (
    default_scene_dir,
    random_scene_spec,
    shared_textures,
    straight_route_min_coverage,
)
from vmserv.experiments.results import evaluate_targets, write_results_markdown
from vmserv.experiments.rotated_views import rotated_indices, with_rotated_views
from vmserv.experiments.study_figures import write_figures
from vmserv.experiments.study_settings import DEFAULT_SEEDS, DT, MAX_STEPS, METHODS
from vmserv.memory.image_path import ImagePath
from vmserv.progress import Progress, track
from vmserv.schema import check_int

_log = logging.getLogger(__name__)

__all__ = ["run_experiments"]


@dataclass(frozen=True)
class _SceneJob:
    name: str
    spec: dict
    base_dir: str
    out_dir: str


def _scene_jobs(out: Path, seeds: Sequence[int]) -> list[_SceneJob]:
    from vmserv.sim.scene import default_scene_path
    from vmserv.yaml_files import load_yaml

    default = default_scene_path()
    jobs = [
        _SceneJob(
            "default",
            load_yaml(default),
            str(default.parent),
            str(out / "scenes" / "default"),
        )
    ]
    for s in seeds:
        jobs.append(
            _SceneJob(
                f"seed{s}",
                random_scene_spec(s),
                str(default_scene_dir()),
                str(out / "scenes" / f"seed{s}"),
            )
        )
    return jobs


def _worker_init() -> None:
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover
        pass


def _prepare_scene(job: _SceneJob) -> dict:
    """Acquire the base, build the memory (kept and resumed between runs), plan the path."""
    import yaml

    from vmserv.memory.build import PAPER_FEATURE_SETTINGS, build_memory
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.sim.acquisition import acquire
    from vmserv.sim.scene import Scene

    t0 = time.perf_counter()
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.yaml").write_text(yaml.safe_dump(job.spec, sort_keys=False), encoding="utf-8")
    scene = Scene.from_dict(job.spec, base_dir=job.base_dir)
    base = out / "base"
    if not (base / "poses.json").exists():
        acquire(scene, base, overwrite=True, progress=False)
    build_memory(  # the paper's Harris points: Section IV's results as they were
        base,
        out / "memory",
        feature_settings=PAPER_FEATURE_SETTINGS,
        progress=False,
        report=lambda line: None,
    )
    path_file = out / "path.npz"
    if not path_file.exists():
        with VisualMemory.open(out / "memory") as memory:
            path = plan_path(
                memory, scene.render(scene.demo["start"]), scene.render(scene.demo["goal"])
            )
        path.save(path_file)
    path = ImagePath.load(path_file)
    return {
        "scene": job.name,
        "num_images": path.num_images,
        "names": path.names,
        "rotated_images": rotated_indices(path.num_images),
        "shared_textures": shared_textures(scene),
        "route_min_coverage": straight_route_min_coverage(scene),
        "description": job.spec.get("description", ""),
        "prepare_s": time.perf_counter() - t0,
    }


@dataclass(frozen=True)
class _RunJob:
    scene: str
    spec: dict
    base_dir: str
    scene_dir: str
    method: str
    rotated: bool
    max_steps: int


def _run_one(job: _RunJob) -> dict:
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.robots.free_camera import FreeFlyingCamera
    from vmserv.sim.scene import Scene

    scene = Scene.from_dict(job.spec, base_dir=job.base_dir)
    path = ImagePath.load(Path(job.scene_dir) / "path.npz")
    if job.rotated:
        path = with_rotated_views(path)
    start, goal = scene.demo["start"], scene.demo["goal"]
    controller = make_controller(path, method=job.method)
    homographies: list[np.ndarray] = []  # the controller's tG_0 a step, for Fig. 6

    def keep_tG0(k: int, result: dict, wMc: np.ndarray, image: np.ndarray) -> None:
        G = controller.current_homography(0)
        homographies.append(np.full((3, 3), np.nan) if G is None else np.array(G, float))

    run = run_servo(
        controller,
        FreeFlyingCamera(start),
        scene.render,
        dt=DT,
        max_steps=job.max_steps,
        goal=goal,
        on_step=keep_tG0,
    )
    record = {"scene": job.scene, "method": job.method, "rotated": job.rotated, **run.summary()}
    record["converged"] = record["status"] == "CONVERGED"
    record["last_message"] = str(run.steps[-1].get("message", "")) if run.steps else ""
    case = "rotated" if job.rotated else "plain"
    rel = Path("runs") / f"{job.method}_{case}.npy"
    (Path(job.scene_dir) / "runs").mkdir(parents=True, exist_ok=True)
    np.save(Path(job.scene_dir) / rel, np.array(run.poses))
    np.save(Path(job.scene_dir) / rel.with_name(rel.stem + "_tG0.npy"), np.array(homographies))
    record["trajectory_file"] = str(Path("scenes") / job.scene / rel)
    record["trajectory_points"] = len(run.poses)
    with open(Path(job.scene_dir) / rel.with_suffix(".json"), "w") as f:
        json.dump(record, f, indent=1)
    return record


def run_experiments(
    out_dir: str | Path,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    methods: Sequence[str] = METHODS,
    progress: bool = True,
    *,
    processes: int | None = None,
    max_steps: int = MAX_STEPS,
    figures: bool = True,
) -> dict:
    """Run every method on the default scene and the seeded scenes, plain and with b and f
    rotated; write ``results.json``, ``results.md`` and the figures into ``out_dir``.

    Parameters
    ----------
    out_dir : folder of the outputs; scene bases, memories and paths are kept in
        ``out_dir/scenes`` and reused by the next call.
    seeds : seeds of the random scenes (:func:`random_scene`).
    methods : subset of :data:`METHODS`.
    progress : progress of the scenes and the runs (vmserv.progress).
    processes : worker processes (default: min(2, CPU count)).
    max_steps : cap on the steps of each run.
    figures : write Figures 5-8.

    Returns
    -------
    dict
        ``{"scenes": [...], "runs": [...], "targets": {...}, "settings": {...}}`` as saved in
        ``results.json``.
    """
    from vmserv.control.controller import METHODS as KNOWN

    check_int(max_steps, "max_steps", 1)

    for m in methods:
        if m not in KNOWN:
            raise ValueError(f"reproduce: unknown method {m!r}; known: {', '.join(METHODS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = _scene_jobs(out, seeds)
    workers = processes or max(1, min(2, os.cpu_count() or 1))
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=_worker_init) as pool:
        scenes = list(
            track(
                pool.imap(_prepare_scene, jobs),
                total=len(jobs),
                desc="scenes (base, memory, path)",
                unit="scenes",
                enabled=progress,
                logger=_log,
            )
        )
        runs = _servo_runs(pool, _run_jobs(jobs, scenes, methods, max_steps), progress)
    results = {
        "settings": {
            "seeds": list(seeds),
            "methods": list(methods),
            "dt": DT,
            "max_steps": max_steps,
            "processes": workers,
            "controller": "defaults of controller.hpp, mode 'default', the same for every method",
            "robot": "free-flying camera",
        },
        "scenes": scenes,
        "runs": _in_study_order(runs, jobs, methods),
    }
    _write_results(out, results, figures, t0)
    return results


def _run_jobs(
    jobs: list[_SceneJob], scenes: list[dict], methods: Sequence[str], max_steps: int
) -> list[_RunJob]:
    """A run a method, scene and case (rotated only where the path has images to rotate), the
    longest methods first."""
    run_jobs = []
    order = {"interpolation": 0, "switching": 1, "proposed": 2}  # longest runs first
    for m in sorted(methods, key=lambda m: order.get(m, 3)):
        for job, info in zip(jobs, scenes):
            for rotated in (False, True):
                if rotated and not info["rotated_images"]:
                    continue
                run_jobs.append(
                    _RunJob(job.name, job.spec, job.base_dir, job.out_dir, m, rotated, max_steps)
                )
    return run_jobs


def _servo_runs(pool: Any, run_jobs: list[_RunJob], progress: bool) -> list[dict]:
    """The records of the runs, as the workers of ``pool`` finish them."""
    runs = []
    bar = Progress(len(run_jobs), "servo runs", "runs", enabled=progress, logger=_log)
    for rec in pool.imap_unordered(_run_one, run_jobs):
        runs.append(rec)
        bar.set_postfix_str(f"{rec['scene']} {rec['method']} {rec['status']}")
        bar.update(1)
    bar.close()
    return runs


def _in_study_order(runs: list[dict], jobs: list[_SceneJob], methods: Sequence[str]) -> list:
    """``runs`` sorted by scene, then method as given, then case (plain first)."""
    key = {(j.name, m, r): k for k, (j, m, r) in enumerate(
        (j, m, r) for j in jobs for m in methods for r in (False, True)
    )}  # fmt: skip
    return sorted(runs, key=lambda r: key[(r["scene"], r["method"], r["rotated"])])


def _write_results(out: Path, results: dict, figures: bool, t0: float) -> None:
    """The targets into ``results``, then ``results.json``, the figures (for a study with the
    default scene) and ``results.md``; the wall time since ``t0`` in the settings."""
    results["targets"] = evaluate_targets(results)
    results["settings"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    if figures and "default" in [s["scene"] for s in results["scenes"]]:
        results["figures"] = write_figures(out, results)
    results["settings"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    write_results_markdown(results, out / "results.md")
