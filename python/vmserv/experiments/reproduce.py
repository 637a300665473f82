"""The experiments of Section IV as one command: ``vmserv reproduce``.

For the default scene and several seeded random scenes, a base is acquired, a memory built, and
the image path planned between the scene's demo start and goal images. Every comparison method
(``proposed``, ``interpolation`` = method (a), ``switching`` = method (b)) then servoes the
free-flying camera along that path, and along the same path with images b and f (path images 1
and N - 1) turned by 180 degrees about the optical axis. Every run uses the same controller
parameters (speed limits, perception, gains): the defaults of ``controller.hpp``.

Outputs (in the chosen folder): ``results.json``, ``results.md`` (the table, the means, the
ratios and whether each target of the paper's claims is met) and Figures 5-8 as PNG files.
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.memory.image_path import ImagePath
from vmserv.schema import check_int

__all__ = [
    "DEFAULT_SEEDS",
    "MAX_STEPS",
    "METHODS",
    "evaluate_targets",
    "pixel_rotation",
    "random_scene",
    "random_scene_spec",
    "rotate_path_image",
    "run_experiments",
    "straight_route_min_coverage",
    "write_results_markdown",
]

_log = logging.getLogger(__name__)

#: the seeds of the random scenes of ``vmserv reproduce``
DEFAULT_SEEDS: tuple[int, ...] = (1, 2, 3, 4, 5)
#: the methods compared, in the order of the table
METHODS: tuple[str, ...] = ("proposed", "interpolation", "switching")
METHOD_LABELS = {
    "proposed": "proposed",
    "interpolation": "(a) interpolation + IBVS",
    "switching": "(b) switching IBVS",
}
#: control period of every run [s]
DT = 0.04
#: cap on the steps of a run (120 s of motion); a run stopped there is recorded as MAX_STEPS
MAX_STEPS = 3000
#: the targets of the issue: proposed path <= this times method (a)'s
TARGET_RATIO_A = 0.8
#: proposed path and rotation with rotated b and f within this fraction of the unrotated run
TARGET_ROTATED_CHANGE = 0.02
#: "rotate much more": a baseline's rotation with rotated b and f at least this times proposed's
TARGET_ROTATION_FACTOR = 2.0

# Random scenes: photographs 0.52 m wide laid on a grid of this pitch (as the default scene).
_PHOTO_WIDTH = 0.52
_PITCH = 0.535
_HEIGHT = 0.8


# --------------------------------------------------------------------------- rotated path images


def pixel_rotation(camera: dict) -> np.ndarray:
    """The (3, 3) pixel map of a 180-degree turn about the optical axis: (u, v) -> (2 u0 - u,
    2 v0 - v). It is its own inverse."""
    u0, v0 = float(camera["u0"]), float(camera["v0"])
    return np.array([[-1.0, 0.0, 2.0 * u0], [0.0, -1.0, 2.0 * v0], [0.0, 0.0, 1.0]])


def rotate_path_image(path: ImagePath, i: int) -> ImagePath:
    """A copy of ``path`` whose image ``i`` is replaced by the same view turned by 180 degrees
    about the optical axis (the camera's pose turned about its z axis).

    The image's pixels are mapped by R: (u, v) -> (2 u0 - u, 2 v0 - v), exact about the principal
    point; its points are mapped the same way (ids kept), and the two collineations touching it
    become G_{i-1} R^-1 and R G_i, so that every other image's relation to the rest of the path is
    unchanged. Pixels of the turned image whose source falls outside the original image repeat
    its border.

    Parameters
    ----------
    path : ImagePath
    i : int
        Index of the image to turn, 0 <= i < path.num_images.

    Returns
    -------
    ImagePath
    """
    import cv2

    n = path.num_images
    if not 0 <= i < n:
        raise ValueError(f"rotate_path_image: image index {i} outside [0, {n - 1}]")
    R = pixel_rotation(path.camera)
    R_inv = R  # a half turn is its own inverse
    points = [p.copy() for p in path.points]
    p = points[i]
    points[i] = np.column_stack([R[0, 2] - p[:, 0], R[1, 2] - p[:, 1]])
    Gs = [G.copy() for G in path.collineations]
    if i > 0:
        Gs[i - 1] = Gs[i - 1] @ R_inv
    if i < n - 1:
        Gs[i] = R @ Gs[i]
    images = [im.copy() for im in path.images]
    if images:
        img = np.ascontiguousarray(images[i])
        h, w = img.shape[:2]
        images[i] = cv2.warpAffine(
            img,
            R[:2],
            (w, h),
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_REPLICATE,
        )
    names = list(path.names)
    names[i] = f"{names[i]}@rot180"
    meta = dict(path.meta)
    meta["rotated_images"] = sorted(set(meta.get("rotated_images", [])) | {i})
    return ImagePath(
        names=names,
        points=points,
        point_ids=[ids.copy() for ids in path.point_ids],
        collineations=Gs,
        camera=dict(path.camera),
        images=images,
        meta=meta,
    )


def rotated_indices(num_images: int) -> list[int]:
    """The images turned in the rotated case: b = 1 and f = N - 1 (N + 1 images); none when the
    path has no intermediate image."""
    last = num_images - 2
    if last < 1:
        return []
    return sorted({1, last})


def with_rotated_views(path: ImagePath) -> ImagePath:
    """``path`` with images b and f (:func:`rotated_indices`) turned by 180 degrees."""
    for i in rotated_indices(path.num_images):
        path = rotate_path_image(path, i)
    return path


# --------------------------------------------------------------------------- random scenes


def _default_scene_dir() -> Path:
    from vmserv.sim.scene import default_scene_path

    return default_scene_path().parent


def _photos() -> list[str]:
    return sorted(f"photos/{p.name}" for p in (_default_scene_dir() / "photos").glob("*.png"))


def _layout_cells(rng: np.random.Generator) -> tuple[str, list[tuple[int, int]], tuple, tuple]:
    """(kind, grid cells (col, row), start cell, goal cell) of a U or an L."""
    kind = str(rng.choice(["U", "L"]))
    if kind == "U":
        left, right = [(2, 2), (2, 1), (1, 2)][int(rng.integers(3))]
        cells = [(c, 0) for c in range(4)]
        cells += [(0, r) for r in range(1, left + 1)] + [(3, r) for r in range(1, right + 1)]
        start, goal = (0, left), (3, right)
    else:
        up, right = [(2, 3), (3, 2), (3, 3), (3, 4), (4, 3)][int(rng.integers(5))]
        cells = [(0, r) for r in range(up + 1)] + [(c, 0) for c in range(1, right + 1)]
        start, goal = (0, up), (right, 0)
    if rng.random() < 0.5:  # mirror left-right
        cmax = max(c for c, _ in cells)
        cells = [(cmax - c, r) for c, r in cells]
        start, goal = (cmax - start[0], start[1]), (cmax - goal[0], goal[1])
    if rng.random() < 0.5:
        start, goal = goal, start
    return kind, cells, start, goal


def _cell_centre(cell: tuple[int, int]) -> np.ndarray:
    return np.array([_PHOTO_WIDTH / 2 + cell[0] * _PITCH, _PHOTO_WIDTH / 2 + cell[1] * _PITCH])


def random_scene_spec(seed: int) -> dict:
    """The scene-file mapping of :func:`random_scene` (image paths relative to the default
    scene's folder). Layouts are drawn from the seed's generator until one meets the conditions
    of :func:`random_scene`."""
    from vmserv.sim.scene import Scene

    rng = np.random.default_rng([20021, int(seed)])
    for _ in range(100):
        spec = _draw_scene_spec(rng, int(seed))
        scene = Scene.from_dict(spec, base_dir=_default_scene_dir())
        if not shared_textures(scene) and straight_route_min_coverage(scene) == 0.0:
            return spec
    raise RuntimeError(f"random scene: no valid layout drawn for seed {seed}")  # pragma: no cover


def _draw_scene_spec(rng: np.random.Generator, seed: int) -> dict:
    from vmserv.geometry.poses import look_down_pose, vector_from_pose

    photos = _photos()
    kind, cells, start_cell, goal_cell = _layout_cells(rng)
    if len(cells) > len(photos):
        raise ValueError(f"random scene: {len(cells)} cells but only {len(photos)} photographs")
    chosen = rng.permutation(len(photos))[: len(cells)]
    textures = []
    for cell, k in zip(cells, chosen):
        centre = _cell_centre(cell) + rng.uniform(-0.02, 0.02, 2)
        yaw = 90.0 * int(rng.integers(4)) + float(rng.uniform(-6.0, 6.0))
        textures.append(
            {
                "image": photos[int(k)],
                "center": [round(float(centre[0]), 4), round(float(centre[1]), 4)],
                "width": _PHOTO_WIDTH,
                "yaw_deg": round(yaw, 2),
            }
        )
    demo = {}
    for role, cell in (("start", start_cell), ("goal", goal_cell)):
        xy = _cell_centre(cell) + rng.uniform(-0.03, 0.03, 2)
        yaw = float(rng.uniform(-0.1, 0.1))
        M = look_down_pose(float(xy[0]), float(xy[1]), _HEIGHT, yaw=yaw)
        demo[role] = [round(float(x), 6) for x in vector_from_pose(M)]
    return {
        "description": f"random {kind}-shaped layout of {len(cells)} photographs, seed {seed}",
        "camera": {"width": 640, "height": 480, "px": 600.0, "py": 600.0, "u0": 320.0, "v0": 240.0},
        "background": 128,
        "textures": textures,
        "acquisition": {
            "height": _HEIGHT,
            "spacing": 0.2,
            "position_jitter": 0.02,
            "height_jitter": 0.03,
            "yaw_jitter_deg": 10.0,
            "tilt_jitter_deg": 5.0,
            "min_coverage": 0.15,
            "seed": int(seed),
        },
        "demo": demo,
    }


def random_scene(seed: int):
    """A seeded random scene: a U- or L-shaped layout of 6-8 photographs of the default scene's
    folder (which photograph, its position and yaw jittered), around an empty area that the
    straight route from the demo start to the demo goal crosses; the start and goal views share no
    photograph. The same seed gives the same scene.

    Returns
    -------
    vmserv.sim.scene.Scene
    """
    from vmserv.sim.scene import Scene

    return Scene.from_dict(random_scene_spec(seed), base_dir=_default_scene_dir())


def shared_textures(scene: Any) -> list[int]:
    """Indices of the textures seen (at any sampled pixel) from both demo poses."""
    one = 1.0 / (32 * 24)
    a = set(scene.visible_textures(scene.demo["start"], min_fraction=one))
    b = set(scene.visible_textures(scene.demo["goal"], min_fraction=one))
    return sorted(a & b)


def straight_route_min_coverage(scene: Any, samples: int = 41) -> float:
    """The least fraction of texture seen by a camera looking down at the demo's height along
    the straight route from the demo start to the demo goal (0: the route crosses a zone where
    the camera sees nothing)."""
    from vmserv.geometry.poses import look_down_pose

    a, b = scene.demo["start"][:3, 3], scene.demo["goal"][:3, 3]
    cov = []
    for s in np.linspace(0.0, 1.0, samples):
        p = (1 - s) * a + s * b
        cov.append(scene.coverage(look_down_pose(p[0], p[1], p[2])))
    return float(min(cov))


# --------------------------------------------------------------------------- the runs


@dataclass(frozen=True)
class _SceneJob:
    name: str
    spec: dict
    base_dir: str
    out_dir: str


def _scene_jobs(out: Path, seeds: Sequence[int]) -> list[_SceneJob]:
    import yaml

    from vmserv.sim.scene import default_scene_path

    default = default_scene_path()
    jobs = [
        _SceneJob(
            "default",
            yaml.safe_load(default.read_text(encoding="utf-8")),
            str(default.parent),
            str(out / "scenes" / "default"),
        )
    ]
    for s in seeds:
        jobs.append(
            _SceneJob(
                f"seed{s}",
                random_scene_spec(s),
                str(_default_scene_dir()),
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

    from vmserv.memory.build import build_memory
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
    build_memory(base, out / "memory", progress=False, report=lambda line: None)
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

    def record(k: int, result: dict, wMc: np.ndarray, image: np.ndarray) -> None:
        G = controller.current_homography(0)
        homographies.append(np.full((3, 3), np.nan) if G is None else np.array(G, float))

    run = run_servo(
        controller,
        FreeFlyingCamera(start),
        scene.render,
        dt=DT,
        max_steps=job.max_steps,
        goal=goal,
        on_step=record,
    )
    record = {"scene": job.scene, "method": job.method, "rotated": job.rotated, **run.summary()}
    record["converged"] = record["status"] == "CONVERGED"
    record["last_message"] = str(run.steps[-1].get("message", "")) if run.steps else ""
    case = "rotated" if job.rotated else "plain"
    traj = np.array([P[:3, 3] for P in run.poses]) if run.poses else np.zeros((0, 3))
    rel = Path("runs") / f"{job.method}_{case}.npy"
    (Path(job.scene_dir) / "runs").mkdir(parents=True, exist_ok=True)
    np.save(Path(job.scene_dir) / rel, np.array(run.poses))
    np.save(Path(job.scene_dir) / rel.with_name(rel.stem + "_tG0.npy"), np.array(homographies))
    record["trajectory_file"] = str(Path("scenes") / job.scene / rel)
    record["trajectory_points"] = len(traj)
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
    from vmserv.progress import Progress, track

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
        run_jobs = []
        order = {"interpolation": 0, "switching": 1, "proposed": 2}  # longest runs first
        for m in sorted(methods, key=lambda m: order.get(m, 3)):
            for job, info in zip(jobs, scenes):
                for rotated in (False, True):
                    if rotated and not info["rotated_images"]:
                        continue
                    run_jobs.append(
                        _RunJob(
                            job.name, job.spec, job.base_dir, job.out_dir, m, rotated, max_steps
                        )
                    )
        runs = []
        bar = Progress(len(run_jobs), "servo runs", "runs", enabled=progress, logger=_log)
        for rec in pool.imap_unordered(_run_one, run_jobs):
            runs.append(rec)
            bar.set_postfix_str(f"{rec['scene']} {rec['method']} {rec['status']}")
            bar.update(1)
        bar.close()
    key = {(j.name, m, r): k for k, (j, m, r) in enumerate(
        (j, m, r) for j in jobs for m in methods for r in (False, True)
    )}  # fmt: skip
    runs.sort(key=lambda r: key[(r["scene"], r["method"], r["rotated"])])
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
        "runs": runs,
    }
    results["targets"] = evaluate_targets(results)
    results["settings"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    if figures and "default" in [s["scene"] for s in scenes]:
        results["figures"] = write_figures(out, results)
    results["settings"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    write_results_markdown(results, out / "results.md")
    return results


# --------------------------------------------------------------------------- the table


def _find(runs: list[dict], scene: str, method: str, rotated: bool) -> dict | None:
    for r in runs:
        if r["scene"] == scene and r["method"] == method and r["rotated"] == rotated:
            return r
    return None


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _means(runs: list[dict], scenes: list[str], method: str, rotated: bool) -> dict[str, float]:
    rs = [_find(runs, s, method, rotated) for s in scenes]
    keys = (
        "path_length_m",
        "total_rotation_deg",
        "final_translation_error_m",
        "final_rotation_error_deg",
        "iterations",
    )
    return {k: _mean([r[k] for r in rs]) for k in keys}


def evaluate_targets(results: dict) -> dict:
    """The means over scenes and whether each target of the paper's claims is met.

    A run stopped early must not count as a short path, so each mean is taken over the scenes
    on which the runs it compares all converged:

    - ``path_vs_a``: mean proposed path <= 0.8 x method (a)'s, plain paths, over the scenes where
      every method converged on the plain path (``scenes_plain``);
    - ``path_vs_b``: mean proposed path < method (b)'s, same scenes;
    - ``rotated_invariance``: the proposed method's mean path and mean total rotation change by at
      most 2% when images b and f are rotated, over the scenes where it converged in both cases
      (``scenes_proposed``);
    - ``baselines_rotate_more``: with b and f rotated, each baseline's mean total rotation is at
      least 2x proposed's and larger than its own plain mean, over ``scenes_proposed``. Here a
      baseline's run that stopped (STALLED, FEATURES_LOST, MAX_STEPS) counts with the rotation it
      made until it stopped: the total rotation only grows along a run, so that is a lower bound
      (``means_rotated`` holds these means, over all runs of those scenes).
    """
    runs = results["runs"]
    methods = [m for m in METHODS if any(r["method"] == m for r in runs)]
    scenes = [s["scene"] for s in results["scenes"]]

    def ok(s: str, ms: Sequence[str], cases: Sequence[bool]) -> bool:
        rs = [_find(runs, s, m, rot) for m in ms for rot in cases]
        return all(r is not None and r["converged"] for r in rs)

    s_plain = [s for s in scenes if ok(s, methods, (False,))]
    s_both = [s for s in scenes if ok(s, methods, (False, True))]
    s_prop = [s for s in scenes if ok(s, ["proposed"], (False, True))]
    converged = {
        m: {
            case: sum(
                1 for s in scenes if (r := _find(runs, s, m, rot)) is not None and r["converged"]
            )
            for rot, case in ((False, "plain"), (True, "rotated"))
        }
        for m in methods
    }
    out: dict[str, Any] = {
        "num_scenes": len(scenes),
        "scenes_plain": s_plain,
        "scenes_both": s_both,
        "scenes_proposed": s_prop,
        "converged": converged,
        "means_plain": {m: _means(runs, s_plain, m, False) for m in methods},
        "means_rotated": {
            m: {"plain": _means(runs, s_prop, m, False), "rotated": _means(runs, s_prop, m, True)}
            for m in methods
        },
        "targets": {},
    }
    if "proposed" not in methods:
        return out

    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else float("nan")

    def change(a: float, b: float) -> float:
        return (a - b) / b if b > 0 else float("nan")

    t = out["targets"]
    mp = out["means_plain"]
    if s_plain and "interpolation" in methods:
        r = ratio(mp["proposed"]["path_length_m"], mp["interpolation"]["path_length_m"])
        t["path_vs_a"] = {
            "text": f"mean proposed path <= {TARGET_RATIO_A} x (a)",
            "value": r,
            "met": bool(r <= TARGET_RATIO_A),
        }
    if s_plain and "switching" in methods:
        r = ratio(mp["proposed"]["path_length_m"], mp["switching"]["path_length_m"])
        t["path_vs_b"] = {"text": "mean proposed path < (b)", "value": r, "met": bool(r < 1.0)}
    if s_prop:
        a, b = _means(runs, s_prop, "proposed", False), _means(runs, s_prop, "proposed", True)
        dp = change(b["path_length_m"], a["path_length_m"])
        dr = change(b["total_rotation_deg"], a["total_rotation_deg"])
        per_scene = []
        for s in s_prop:
            ra, rb = _find(runs, s, "proposed", False), _find(runs, s, "proposed", True)
            per_scene.append(
                max(
                    abs(change(rb["path_length_m"], ra["path_length_m"])),
                    abs(change(rb["total_rotation_deg"], ra["total_rotation_deg"])),
                )
            )
        t["rotated_invariance"] = {
            "text": (
                f"proposed path and rotation with rotated b, f within {TARGET_ROTATED_CHANGE:.0%}"
            ),
            "path_change": dp,
            "rotation_change": dr,
            "path_change_m": b["path_length_m"] - a["path_length_m"],
            "rotation_change_deg": b["total_rotation_deg"] - a["total_rotation_deg"],
            "worst_scene_change": float(max(per_scene)),
            "met": bool(abs(dp) <= TARGET_ROTATED_CHANGE and abs(dr) <= TARGET_ROTATED_CHANGE),
        }
    factors = {}
    met = True
    mb = out["means_rotated"]
    for m in ("interpolation", "switching"):
        if m not in methods or not s_prop:
            continue
        rot_m = mb[m]["rotated"]["total_rotation_deg"]
        f = ratio(rot_m, mb["proposed"]["rotated"]["total_rotation_deg"])
        factors[m] = f
        met = met and f >= TARGET_ROTATION_FACTOR and rot_m > mb[m]["plain"]["total_rotation_deg"]
    if factors:
        t["baselines_rotate_more"] = {
            "text": (
                f"with rotated b, f, (a) and (b) rotate >= {TARGET_ROTATION_FACTOR:g} x proposed "
                "(and more than unrotated; stopped runs as lower bounds)"
            ),
            "factors": factors,
            "met": bool(met),
        }
    return out


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}"


def write_results_markdown(results: dict, out_path: str | Path | None = None) -> str:
    """The results table as Markdown; written to ``out_path`` if given. ``results`` needs
    ``scenes`` and ``runs`` (and ``targets``, else computed)."""
    ev = results.get("targets") or evaluate_targets(results)
    runs = results["runs"]
    methods = [m for m in METHODS if any(r["method"] == m for r in runs)]
    lines = ["# Results of `vmserv reproduce`", ""]
    st = results.get("settings", {})
    if st:
        lines += [
            f"Scenes: {ev['num_scenes']} (the default and seeds {st.get('seeds')}); robot: "
            f"{st.get('robot', 'free-flying camera')}; dt = {st.get('dt', DT)} s; at most "
            f"{st.get('max_steps', MAX_STEPS)} steps a run; controller: "
            f"{st.get('controller', 'defaults')}.",
            "",
        ]
    lines += [
        "## Every run",
        "",
        "| scene | images | method | b, f rotated | status | final error (mm, deg) | "
        "path (m) | rotation (deg) | min visible points | iterations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    n_images = {s["scene"]: s.get("num_images", "-") for s in results["scenes"]}
    for s in results["scenes"]:
        for m in methods:
            for rot in (False, True):
                r = _find(runs, s["scene"], m, rot)
                if r is None:
                    continue
                err = (
                    f"{1000 * r['final_translation_error_m']:.1f}, "
                    f"{r['final_rotation_error_deg']:.2f}"
                    if "final_translation_error_m" in r
                    else "-"
                )
                lines.append(
                    f"| {s['scene']} | {n_images[s['scene']]} | {METHOD_LABELS[m]} | "
                    f"{'yes' if rot else 'no'} | {r['status']} | {err} | "
                    f"{_fmt(r['path_length_m'])} | {_fmt(r['total_rotation_deg'], 1)} | "
                    f"{r['min_visible_points']} | {r['iterations']} |"
                )
    lines += [
        "",
        "## Means over scenes",
        "",
        f"Plain paths, over the {len(ev['scenes_plain'])} scenes on which every method converged "
        f"({', '.join(ev['scenes_plain']) or 'none'}); converged: runs that converged out of "
        f"{ev['num_scenes']} scenes.",
        "",
        "| method | converged (plain, b and f rotated) | path (m) | rotation (deg) | "
        "final error (mm, deg) | iterations |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        mp = ev["means_plain"][m]
        c = ev["converged"][m]
        lines.append(
            f"| {METHOD_LABELS[m]} | {c['plain']}, {c['rotated']} | {_fmt(mp['path_length_m'])} | "
            f"{_fmt(mp['total_rotation_deg'], 1)} | "
            f"{_fmt(1000 * mp['final_translation_error_m'], 1)}, "
            f"{_fmt(mp['final_rotation_error_deg'], 2)} | {_fmt(mp['iterations'], 0)} |"
        )
    lines += [
        "",
        f"Plain and rotated, over the {len(ev['scenes_proposed'])} scenes on which the proposed "
        f"method converged in both cases ({', '.join(ev['scenes_proposed']) or 'none'}), every "
        "run included: a run that stopped counts with the path and rotation it made until it "
        "stopped (lower bounds, since both only grow along a run).",
        "",
        "| method | path (m) | path, b and f rotated | rotation (deg) | "
        "rotation, b and f rotated |",
        "|---|---|---|---|---|",
    ]
    for m in methods:
        mp, mr = ev["means_rotated"][m]["plain"], ev["means_rotated"][m]["rotated"]
        lines.append(
            f"| {METHOD_LABELS[m]} | {_fmt(mp['path_length_m'])} | {_fmt(mr['path_length_m'])} | "
            f"{_fmt(mp['total_rotation_deg'], 1)} | {_fmt(mr['total_rotation_deg'], 1)} |"
        )
    t = ev["targets"]
    lines += ["", "## Targets", ""]
    if not t:
        lines.append("No target can be evaluated (no scene on which the runs converged).")
    else:
        lines += ["| target | measured | met |", "|---|---|---|"]

        def yes(x: dict) -> str:
            return "**met**" if x["met"] else "**not met**"

        if "path_vs_a" in t:
            lines.append(
                f"| {t['path_vs_a']['text']} | proposed / (a) = {_fmt(t['path_vs_a']['value'])} "
                f"| {yes(t['path_vs_a'])} |"
            )
        if "path_vs_b" in t:
            lines.append(
                f"| {t['path_vs_b']['text']} | proposed / (b) = {_fmt(t['path_vs_b']['value'])} "
                f"| {yes(t['path_vs_b'])} |"
            )
        ri = t.get("rotated_invariance")
        if ri:
            lines.append(
                f"| {ri['text']} | path {100 * ri['path_change']:+.1f}% "
                f"({ri['path_change_m']:+.3f} m), rotation {100 * ri['rotation_change']:+.1f}% "
                f"({ri['rotation_change_deg']:+.2f} deg) "
                f"(worst scene {100 * ri['worst_scene_change']:.1f}%) | {yes(ri)} |"
            )
        if "baselines_rotate_more" in t:
            br = t["baselines_rotate_more"]
            fs = ", ".join(
                f"{'(a)' if k == 'interpolation' else '(b)'} {_fmt(v, 1)}x"
                for k, v in br["factors"].items()
            )
            lines.append(f"| {br['text']} | {fs} | {yes(br)} |")
    lines.append("")
    text = "\n".join(lines)
    if out_path is not None:
        Path(out_path).write_text(text, encoding="utf-8")
    return text


# --------------------------------------------------------------------------- figures


def _path_views(scene_dir: Path, path: ImagePath, scene: Any) -> np.ndarray:
    """(N + 1, 3) camera centres of the path's views (base images' ground truth; the demo poses
    for the query images)."""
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


def _top_view_axes(ax: Any, scene: Any) -> None:
    img = scene.top_view(metres_per_pixel=0.006, margin=0.15)
    xmin, ymin, xmax, ymax = scene.bounds()
    m = 0.15
    ax.imshow(img, cmap="gray", extent=(xmin - m, xmax + m, ymin - m, ymax + m), alpha=0.55)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")


def plot_methods_2d(
    trajs: dict[str, np.ndarray],
    out_png: str | Path,
    scene: Any = None,
    views: np.ndarray | None = None,
    title: str = "",
    styles: dict[str, dict] | None = None,
) -> Path:
    """XY trajectories (each (n, 3) camera centres, metres) over the scene's top view; the
    path's view centres as numbered dots. Written as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.0), dpi=90)
    if scene is not None:
        _top_view_axes(ax, scene)
    if views is not None:
        ax.plot(views[:, 0], views[:, 1], ":", color="0.3", lw=1)
        ax.scatter(views[:, 0], views[:, 1], s=22, color="k", zorder=3)
        for k, v in enumerate(views):
            ax.annotate(chr(ord("a") + k) if k < 26 else str(k), v[:2], xytext=(4, 4),
                        textcoords="offset points", fontsize=8)  # fmt: skip
    box = None
    if scene is not None:  # keep the scene in view; a trajectory leaving it is labelled so
        xmin, ymin, xmax, ymax = scene.bounds()
        box = (xmin - 0.3, ymin - 0.3, xmax + 0.3, ymax + 0.3)
    for name, tr in trajs.items():
        style = {"lw": 1.6, **(styles or {}).get(name, {})}
        label = name
        if box is not None and len(tr):
            out = (tr[:, 0] < box[0]) | (tr[:, 1] < box[1]) | (tr[:, 0] > box[2])
            if np.any(out | (tr[:, 1] > box[3])):
                label += " (leaves the figure)"
        ax.plot(tr[:, 0], tr[:, 1], label=label, **style)
    if box is not None:
        ax.set_xlim(box[0], box[2])
        ax.set_ylim(box[1], box[3])
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return Path(out_png)


def _chain_to_first(path: ImagePath) -> list[np.ndarray]:
    """0G_i for every image i (pixels of image i -> pixels of image 0)."""
    Hs = [np.eye(3)]
    for G in path.collineations:
        Hs.append(Hs[-1] @ G)
    return [H / H[2, 2] for H in Hs]


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    q = np.column_stack([pts, np.ones(len(pts))]) @ H.T
    return q[:, :2] / q[:, 2:3]


def plot_reprojection_first_image(path: ImagePath, out_png: str | Path) -> Path:
    """Fig. 5: every path image's points and borders transferred onto the first image plane."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w, h = path.camera["width"], path.camera["height"]
    border = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1], [0, 0]], float)
    fig, ax = plt.subplots(figsize=(7.0, 5.0), dpi=90)
    if path.images:
        ax.imshow(path.images[0], cmap="gray", extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    cmap = plt.get_cmap("viridis")
    for i, H in enumerate(_chain_to_first(path)):
        c = cmap(i / max(1, path.num_images - 1))
        b = _apply(H, border)
        ax.plot(b[:, 0], b[:, 1], color=c, lw=1.2, label=chr(ord("a") + i) if i < 26 else str(i))
        p = _apply(H, path.points[i])
        ax.scatter(p[:, 0], p[:, 1], s=2, color=c)
    ax.set_aspect("equal")
    ax.invert_yaxis() if not path.images else None
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.legend(fontsize=7, ncol=2, loc="best")
    ax.set_title("Points and image borders projected onto the first image plane", fontsize=10)
    ax.autoscale()
    if path.images:
        ax.set_ylim(ax.get_ylim()[0], ax.get_ylim()[1])
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return Path(out_png)


def principal_point_in_first_image(poses: np.ndarray, first_wMc: np.ndarray, camera: dict):
    """(n, 2) pixels of image 0 where the principal point of each pose (4, 4) meets the plane
    z = 0 (ground truth, for the figure only)."""
    from vmserv.testing import lift_to_plane, project_plane

    K = np.array([[camera["px"], 0, camera["u0"]], [0, camera["py"], camera["v0"]], [0, 0, 1.0]])
    pp = np.array([[camera["u0"], camera["v0"]]])
    xy = np.array([lift_to_plane(pp, P, K)[0] for P in poses])
    return project_plane(xy, first_wMc, K)


def plot_principal_point_first_image(
    path: ImagePath, poses: np.ndarray, out_png: str | Path
) -> Path:
    """Fig. 6: the principal point's trajectory on the first image plane, with the path images'
    borders and principal points transferred there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cam = path.camera
    w, h = cam["width"], cam["height"]
    border = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1], [0, 0]], float)
    traj = principal_point_in_first_image(poses, poses[0], cam)
    fig, ax = plt.subplots(figsize=(7.0, 5.0), dpi=90)
    cmap = plt.get_cmap("viridis")
    for i, H in enumerate(_chain_to_first(path)):
        c = cmap(i / max(1, path.num_images - 1))
        b = _apply(H, border)
        ax.plot(b[:, 0], b[:, 1], color=c, lw=0.8, alpha=0.7)
        q = _apply(H, np.array([[cam["u0"], cam["v0"]]]))[0]
        ax.scatter([q[0]], [q[1]], color=c, s=25, zorder=3)
        ax.annotate(chr(ord("a") + i) if i < 26 else str(i), q, xytext=(4, 4),
                    textcoords="offset points", fontsize=8)  # fmt: skip
    ax.plot(traj[:, 0], traj[:, 1], "r-", lw=1.6, label="principal point")
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("u (px, first image)")
    ax.set_ylabel("v (px, first image)")
    ax.legend(fontsize=8, loc="best")
    ax.set_title("Principal point trajectory projected onto the first image plane", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return Path(out_png)


def write_figures(out: Path, results: dict) -> dict[str, str]:
    """Figures 5-8 for the default scene; returns {figure: file name}."""
    from vmserv.sim.scene import Scene

    scene_dir = out / "scenes" / "default"
    scene = Scene.default()
    path = ImagePath.load(scene_dir / "path.npz")
    views = _path_views(scene_dir, path, scene)

    def traj(method: str, rotated: bool) -> np.ndarray | None:
        r = _find(results["runs"], "default", method, rotated)
        if r is None:
            return None
        return np.load(out / r["trajectory_file"])

    files: dict[str, str] = {}
    fig5 = out / "fig5_reprojection.png"
    fig6 = out / "fig6_principal_point.png"
    try:
        from vmserv.experiments import figures as shared  # the figure module, when it exists
    except ImportError:
        shared = None
    if shared is not None and hasattr(shared, "plot_reprojection_on_first_image"):
        shared.plot_reprojection_on_first_image(path, fig5)
    else:
        plot_reprojection_first_image(path, fig5)
    files["fig5"] = fig5.name
    P = traj("proposed", False)
    H_file = scene_dir / "runs" / "proposed_plain_tG0.npy"
    has_shared = shared is not None and hasattr(shared, "plot_principal_point_trajectory")
    if has_shared and H_file.exists():
        Hs = [None if not np.isfinite(H).all() else H for H in np.load(H_file)]
        shared.plot_principal_point_trajectory(path, Hs, fig6)
        files["fig6"] = fig6.name
    elif P is not None and len(P):
        plot_principal_point_first_image(path, P, fig6)
        files["fig6"] = fig6.name
    labels = {m: METHOD_LABELS[m] for m in METHODS}
    t7 = {labels[m]: T[:, :3, 3] for m in METHODS if (T := traj(m, False)) is not None}
    if t7:
        plot_methods_2d(t7, out / "fig7_methods.png", scene, views,
                        "Camera trajectories of the three methods (default scene)")  # fmt: skip
        files["fig7"] = "fig7_methods.png"
    t8, styles = {}, {}
    for m, rot, name, style in (
        ("proposed", False, "proposed", {"color": "tab:blue"}),
        ("proposed", True, "proposed, b and f rotated", {"color": "tab:orange", "ls": "--"}),
        ("interpolation", True, "(a), b and f rotated", {"color": "tab:green", "lw": 1.0}),
        ("switching", True, "(b), b and f rotated", {"color": "tab:red", "lw": 1.0}),
    ):
        T = traj(m, rot)
        if T is not None:
            t8[name] = T[:, :3, 3]
            styles[name] = style
    if t8:
        plot_methods_2d(t8, out / "fig8_rotated.png", scene, views,
                        "Plain and rotated (b, f turned by 180 deg) paths", styles)  # fmt: skip
        files["fig8"] = "fig8_rotated.png"
    return files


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
