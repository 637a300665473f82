"""``vmserv demo``: the whole pipeline on a scene, with the pybullet arm or the mobile base.

1. The default scene's image base is acquired and its memory built, once: both are cached under
   ``$VMSERV_CACHE`` (default ``~/.cache/vmserv``) in a folder keyed by a hash of the scene (its
   file and photographs), the acquisition settings and the vmserv version.
2. The initial image is rendered at the scene's ``demo.start`` pose and the desired one at
   ``demo.goal``; they share no point (checked through the memory).
3. The image path is planned through the memory (``vmserv.memory.planning.plan_path``).
4. The controller (``vmserv.control.controller.make_controller``) drives the arm
   (``vmserv.robots.arm``), the free camera or the mobile base (``vmserv.robots.mobile_base``,
   on the ``ceiling`` scene unless another is given; its tolerances :data:`MOBILE_TOLERANCES`,
   its ``plane_distance`` the ceiling's height above the camera, or on a floor the camera's
   height): the eye-in-hand image is rendered by the scene renderer from the robot's camera pose
   at each step. The video's left half is the robot's external view
   (:meth:`vmserv.robots.robot.Robot.external_view`): the arm seen from outside, or the base
   followed, with its place on the scene's plan
   (:class:`vmserv.experiments.floor_plan.FloorPlanView`).
5. Written to the output folder: ``demo.mp4`` (or ``demo.gif``), the figures
   (``fig5_reprojection.png``, ``fig6_principal_point.png``, ``camera_path_3d.png``,
   ``trajectory_2d.png``), ``summary.json``, the run's log (``run/``) and the path
   (``image_path.npz``).

The ground-truth poses (the base's ``poses.json``, the arm's camera pose) serve the figures and
the summary's errors only; the controller never sees them.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.control.replanning import DEFAULT_MAX_REPLANS, Replanner
from vmserv.control.servo import TERMINAL
from vmserv.robots.registry import MOBILE_TOLERANCES, robot_kind_tolerances

__all__ = [
    "DEFAULT_SCENES",
    "MOBILE_TOLERANCES",
    "DemoRecorder",
    "cache_root",
    "prepare_memory",
    "robot_controller_params",
    "run_demo",
]

_log = logging.getLogger(__name__)

#: Render a video frame every this many control steps.
FRAME_EVERY = 3
#: Frames per second of the video: with a frame every 3 steps of 0.04 s, it plays 3x faster
#: than the run.
VIDEO_FPS = 25.0
#: Size of each half of the video frame.
HALF_SIZE = (320, 240)
#: Dark border around the eye-in-hand image (fraction a side) where the reprojected points of
#: the next images show before they enter the field of view.
EYE_MARGIN = 0.2
#: Also save the frame of every this many steps as a PNG (frame_NNNN.png).
KEEP_FRAME_EVERY = 150
DT = 0.04
MAX_STEPS = 4000
#: the scene of each robot when none is given
DEFAULT_SCENES = {"arm": "default", "camera": "default", "mobile": "ceiling"}


def cache_root() -> Path:
    """``$VMSERV_CACHE`` or ``~/.cache/vmserv``."""
    env = os.environ.get("VMSERV_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "vmserv"


def _scene_key(scene: Any, settings: Any) -> str:
    import vmserv
    from vmserv.memory.build import DEFAULT_FEATURE_SETTINGS

    h = hashlib.sha256()
    if scene.path is not None:
        h.update(Path(scene.path).read_bytes())
    for t in scene.textures:
        h.update(Path(t.image_path).read_bytes())
        h.update(np.ascontiguousarray(t.corners).tobytes())
    h.update(json.dumps(settings.to_dict(), sort_keys=True).encode())
    h.update(json.dumps(DEFAULT_FEATURE_SETTINGS.to_dict(), sort_keys=True).encode())
    h.update(str(vmserv.__version__).encode())
    return h.hexdigest()[:16]


def prepare_memory(
    scene: Any, *, cache_dir: Path | None = None, fresh: bool = False, progress: bool = True
) -> tuple[Path, Path, bool]:
    """The cached base and memory of ``scene``: (base folder, memory folder, reused?).

    A folder is reused only when its ``complete`` marker exists (an interrupted build is
    redone); ``fresh`` rebuilds it.
    """
    from vmserv.memory.build import build_memory
    from vmserv.sim.acquisition import AcquisitionSettings, acquire

    settings = AcquisitionSettings.from_dict(scene.acquisition)
    root = (cache_dir or cache_root()) / f"demo-{_scene_key(scene, settings)}"
    base, mem, done = root / "base", root / "memory", root / "complete"
    if fresh and root.exists():
        shutil.rmtree(root)
    if done.is_file():
        return base, mem, True
    if root.exists():
        shutil.rmtree(root)
    root.mkdir(parents=True)
    _say(f"acquiring the image base of the scene into {base}", progress)
    acquire(scene, base, settings, overwrite=True, progress=progress)
    _say(f"building the visual memory into {mem}", progress)
    build_memory(base, mem, progress=progress)
    done.write_text(json.dumps({"settings": settings.to_dict()}) + "\n")
    return base, mem, False


def robot_controller_params(robot: str, scene: Any, start: np.ndarray) -> dict[str, float]:
    """Controller parameters beyond the defaults: the robot kind's tolerances (a mobile base's
    :data:`MOBILE_TOLERANCES`, ``vmserv.robots.registry.robot_kind_tolerances``) and the plane's
    distance from the scene: under a ceiling,
    ``plane_distance`` = the ceiling's height above the start camera (m); on a floor scene (every
    photograph on z = 0, :attr:`Scene.is_planar`), the start camera's height above it (the
    controller's default, 0.8 m, is the default scene's height only). A 3D scene keeps the
    default (its paths carry their own depths where they are not planar)."""
    params: dict[str, float] = robot_kind_tolerances(robot)
    height = float(np.asarray(start, dtype=float)[2, 3])
    ceiling = scene.ceiling_height
    if ceiling is not None:
        params["plane_distance"] = ceiling - height
    elif scene.is_planar and height > 0.0:
        params["plane_distance"] = height
    return params


def _say(msg: str, enabled: bool = True) -> None:
    if enabled:
        _log.info("[demo] %s", msg)


class DemoRecorder:
    """The ``on_step`` callback of the run: records tG_0 every step and writes video frames.

    Parameters
    ----------
    controller : the bound controller
    robot : the robot (a :class:`vmserv.robots.robot.Robot`); the left half of a frame is its
        ``external_view``
    writer : :class:`vmserv.experiments.video.FrameWriter`, or None for no video
    frame_every : write a frame every this many steps (and at the last step)
    plan : ``plan(robot) -> RGB``, the map a following external view insets, or None
    """

    def __init__(
        self,
        controller: Any,
        robot: Any,
        writer: Any = None,
        frame_every: int = FRAME_EVERY,
        plan: Callable[[Any], np.ndarray] | None = None,
    ) -> None:
        self.controller = controller
        self.robot = robot
        self.writer = writer
        self.frame_every = max(1, int(frame_every))
        self.plan = plan
        self.homographies: list[np.ndarray | None] = []
        self.robot_statuses: dict[str, int] = {}
        self.last_frame: np.ndarray | None = None
        self.frame_at: dict[int, np.ndarray] = {}
        self.frames_drawn: list[int] = []
        self.keep_frames: set[int] = set()
        self.render_ms = 0.0
        #: whether the controller still follows the first path (tG_0 is recorded only then)
        self.first_path = True

    def eye_in_hand(self, k: int, result: dict, image: np.ndarray) -> np.ndarray:
        from vmserv.experiments.video import draw_eye_in_hand

        ctl = self.controller
        _, tracked, _ = ctl.tracked_points()
        u0, v0, u1, v1 = ctl.free_area
        rep = []
        for i in range(max(int(result["attracted"]), 0), ctl.num_images):
            p = np.asarray(ctl.reprojected(i), dtype=float).reshape(-1, 2)
            out = (p[:, 0] < u0) | (p[:, 0] > u1) | (p[:, 1] < v0) | (p[:, 1] > v1)
            rep.append(p[out])
        rep_pts = np.vstack(rep) if rep else np.zeros((0, 2))
        text = [
            f"step {k}  {result['status'].name}  attracted {result['attracted']}",
            f"tracked {result['num_tracked']}  i* {result.get('i_star')}  "
            f"V {result.get('potential', float('nan')):.3g}",
        ]
        return draw_eye_in_hand(
            image,
            tracked=tracked,
            reprojected=rep_pts,
            free_area=(u0, v0, u1, v1),
            text=text,
            size=HALF_SIZE,
            margin=EYE_MARGIN,
        )

    def frame(self, k: int, result: dict, image: np.ndarray) -> np.ndarray:
        from vmserv.experiments.video import side_by_side

        t0 = time.perf_counter()
        right = self.eye_in_hand(k, result, image)
        left = self.robot.external_view(*HALF_SIZE, plan=self.plan)
        self.render_ms += 1e3 * (time.perf_counter() - t0)
        return side_by_side(left, right)

    def __call__(self, k: int, result: dict, wMc: np.ndarray, image: np.ndarray) -> None:
        G = self.controller.current_homography(0) if self.first_path else None
        self.homographies.append(None if G is None else np.array(G, dtype=float))
        st = self.robot.last_status()
        if st is not None:
            self.robot_statuses[st.value] = self.robot_statuses.get(st.value, 0) + 1
        terminal = result["status"] in TERMINAL
        if self.writer is None and k not in self.keep_frames and not terminal:
            return
        if k % self.frame_every == 0 or terminal or k in self.keep_frames:
            f = self.frame(k, result, image)
            self.frames_drawn.append(k)
            self.last_frame = f
            if k in self.keep_frames:
                self.frame_at[k] = f
            if self.writer is not None:
                self.writer.append(f)


@dataclass
class _Prepared:
    """The demo's inputs: the scene, the run conditions' view of it, the memory, the path."""

    robot: str
    scene: Any
    start: np.ndarray
    goal: np.ndarray
    conditions: Any
    view: Any
    base: Path
    #: the base views' ground-truth poses (``poses.json``), for the figures and the plan only
    ground_truth: dict[str, np.ndarray]
    memory: Path
    reused: bool
    memory_time_s: float
    desired: np.ndarray
    path: Any
    planning_time_s: float
    matches: list[int]


@dataclass
class _Ran:
    """What the run gives the figures and the summary."""

    run: Any
    recorder: DemoRecorder
    writer: Any
    video_path: Path | None
    controller_params: dict[str, Any]
    replanner: Any
    final_wMc: np.ndarray
    #: the largest value over the run of each of the robot's figures of the simulator's truth
    truth: dict[str, float]
    render_times: list[float] = field(default_factory=list)


def run_demo(
    out_dir: str | Path,
    robot: str = "arm",
    fresh: bool = False,
    progress: bool = True,
    *,
    scene: str | None = None,
    video: bool = True,
    max_steps: int = MAX_STEPS,
    cache_dir: str | Path | None = None,
    conditions: str | Path | None = None,
    seed: int | None = None,
    max_replans: int = DEFAULT_MAX_REPLANS,
) -> dict:
    """Run the demonstration; returns the summary (also written to ``out_dir/summary.json``).

    Parameters
    ----------
    out_dir : folder of the outputs (created)
    robot : ``"arm"`` (the pybullet arm), ``"camera"`` (the free-flying camera) or
        ``"mobile"`` (the differential-drive base)
    fresh : rebuild the cached image base and memory
    progress : progress bars and messages on stderr
    scene : the scene (a shipped scene's name or a scene file with a ``demo`` block); None:
        the robot's in :data:`DEFAULT_SCENES`
    video : write the video
    max_steps : bound on the control steps
    cache_dir : where the base and memory are cached (default :func:`cache_root`)
    conditions : run conditions of the robot's camera (a preset's name or a conditions file,
        :mod:`vmserv.sim.conditions`); the image base is acquired without them
    seed : the seed of the controller's random estimators and of the conditions' noise (None:
        the controller's default, and noise seed 1)
    max_replans : replans when the controller stalls or loses its path, as ``vmserv servo``
        (:mod:`vmserv.control.replanning`); 0: none. Figures 5 and 6 and the path images drawn
        on the trajectories are the first path's; the summary's ``replanning`` names each new
        path

    The summary's ``status`` is the run's final status (``CONVERGED`` on success).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    prep = _prepare(robot, scene, out, fresh, progress, cache_dir, conditions, seed)
    ran = _run(prep, out, video, max_steps, seed, max_replans, progress)
    _write_outputs(ran, out)
    _write_figures(prep, ran, out)
    summary = _summary(prep, ran, time.perf_counter() - t_start)
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def _prepare(
    robot: str,
    scene: str | None,
    out: Path,
    fresh: bool,
    progress: bool,
    cache_dir: str | Path | None,
    conditions: str | Path | None,
    seed: int | None,
) -> _Prepared:
    """The scene and its conditions, the cached memory, the initial and desired images and the
    path planned between them (saved as ``image_path.npz``)."""
    from vmserv.memory.planning import plan_path
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.sim.acquisition import load_poses
    from vmserv.sim.conditions import Conditions
    from vmserv.sim.scene import Scene

    if robot not in DEFAULT_SCENES:
        raise ValueError(f"--robot: expected one of {sorted(DEFAULT_SCENES)}, got {robot!r}")
    scene = DEFAULT_SCENES[robot] if scene is None else scene
    out.mkdir(parents=True, exist_ok=True)
    sc = Scene.load(scene)
    if "start" not in sc.demo or "goal" not in sc.demo:
        raise ValueError(f"scene {scene!r} has no demo start and goal poses")
    start, goal = sc.demo["start"], sc.demo["goal"]
    cond = Conditions.load(conditions) if conditions is not None else Conditions()
    view = cond.view(sc, start=start, goal=goal, seed=1 if seed is None else seed)

    t0 = time.perf_counter()
    base, mem_dir, reused = prepare_memory(
        sc, cache_dir=Path(cache_dir) if cache_dir else None, fresh=fresh, progress=progress
    )
    t_memory = time.perf_counter() - t0
    _say(f"{'reused' if reused else 'built'} the memory {mem_dir} ({t_memory:.1f} s)", progress)

    initial, desired = view.frame(start, 0), sc.render(goal)
    t0 = time.perf_counter()
    with VisualMemory.open(mem_dir) as memory:
        path = plan_path(memory, initial, desired)
    t_plan = time.perf_counter() - t0
    shared = np.intersect1d(path.point_ids[0], path.point_ids[-1])
    if len(shared):
        raise ValueError(
            f"the initial and desired images share {len(shared)} points: the demo wants a start "
            "and a goal far apart"
        )
    matches = [len(path.matching_set(i)) for i in range(path.num_images - 1)]
    _say(
        f"planned a path of {path.num_images} images ({t_plan:.1f} s): "
        f"{' -> '.join(path.names)}; matches {matches}",
        progress,
    )
    path.save(out / "image_path.npz")
    gt = load_poses(base / "poses.json")
    return _Prepared(
        robot, sc, start, goal, cond, view, base, gt, mem_dir, reused, t_memory, desired, path,
        t_plan, matches,
    )  # fmt: skip


def _run(
    prep: _Prepared,
    out: Path,
    video: bool,
    max_steps: int,
    seed: int | None,
    max_replans: int,
    progress: bool,
) -> _Ran:
    """The closed loop: the controller, the replanner and the robot (placed for the scene, its
    photographs in its external view), the video and the simulator's truth recorded a step."""
    from vmserv.control.controller import make_controller
    from vmserv.control.servo import run_servo
    from vmserv.experiments.video import FrameWriter
    from vmserv.robots.registry import make_robot

    ctl_params: dict[str, Any] = robot_controller_params(prep.robot, prep.scene, prep.start)
    if seed is not None:
        ctl_params["seed"] = seed
    ctl = make_controller(prep.path, **ctl_params)
    replan_with = partial(make_controller, **ctl_params)
    replanner = Replanner(
        prep.memory, prep.desired, replan_with, prep.path, max_replans=max_replans, dt=DT
    )
    rob = make_robot(prep.robot, prep.start, scene=prep.scene)
    writer = FrameWriter(out / "demo.mp4", fps=VIDEO_FPS) if video else None
    recorder = DemoRecorder(ctl, rob, writer, plan=_PlanInset(prep))
    recorder.keep_frames = set(range(0, max_steps, KEEP_FRAME_EVERY))
    truth: dict[str, float] = {}
    render_times: list[float] = []

    def on_step(k: int, result: dict, wMc: np.ndarray, image: np.ndarray) -> None:
        recorder(k, result, wMc, image)
        for name, value in rob.simulator_truth().items():
            truth[name] = max(truth.get(name, value), value)

    def render(wMc: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        image = prep.view(wMc)
        render_times.append(time.perf_counter() - t)
        return image

    def on_replan(k: int, new: Any) -> None:
        recorder.controller = new
        recorder.first_path = False

    try:
        run = run_servo(
            ctl, rob, render, dt=DT, max_steps=max_steps, goal=prep.goal, on_step=on_step,
            progress=progress, replanner=replanner, on_replan=on_replan,
        )  # fmt: skip
        final_wMc = rob.true_pose()
    finally:
        video_path = writer.close() if writer is not None else None
        rob.close()
    return _Ran(
        run, recorder, writer, video_path, ctl_params, replanner, final_wMc, truth, render_times
    )


class _PlanInset:
    """``plan(robot)``: the robot on the scene's plan with the base views and the goal
    (:class:`vmserv.experiments.floor_plan.FloorPlanView`, two fifths of a video half), made
    when a view first draws it (a view that follows the robot: the mobile base's)."""

    def __init__(self, prep: _Prepared) -> None:
        self._prep = prep
        self._view: Any = None

    def __call__(self, robot: Any) -> np.ndarray:
        if self._view is None:
            from vmserv.experiments.floor_plan import FloorPlanView

            p = self._prep
            inset = (HALF_SIZE[0] * 2 // 5, HALF_SIZE[1] * 2 // 5)
            views = list(p.ground_truth.values())
            self._view = FloorPlanView(p.scene, views=views, goal=p.goal, size=inset)
        return self._view.render(robot)


def _write_outputs(ran: _Ran, out: Path) -> None:
    """The run's log (``run/``), its kept frames, tG_0 a step and the paths of its replans."""
    import cv2

    ran.run.save(out / "run")
    recorder = ran.recorder
    if recorder.last_frame is not None:
        cv2.imwrite(str(out / "frame_last.png"), recorder.last_frame[..., ::-1])
    for k, f in sorted(recorder.frame_at.items()):
        cv2.imwrite(str(out / f"frame_{k:04d}.png"), f[..., ::-1])
    np.save(out / "run" / "homographies_0.npy", _stack(recorder.homographies))
    for n, replanned in enumerate(ran.replanner.paths[1:], start=1):
        replanned.save(out / f"image_path_replan{n}.npz")


def _write_figures(prep: _Prepared, ran: _Ran, out: Path) -> None:
    """Figures 5 and 6 of the first path, the camera's path in 3D and seen from above (the path
    images placed by the base's ground truth, for the figures only)."""
    from vmserv.experiments import figures

    gt, path, sc = prep.ground_truth, prep.path, prep.scene
    view_poses = [prep.start] + [gt[n] for n in path.names[1:-1] if n in gt] + [prep.goal]
    poses = np.array(ran.run.poses)
    figures.plot_reprojection_on_first_image(path, out / "fig5_reprojection.png")
    figures.plot_principal_point_trajectory(
        path, ran.recorder.homographies, out / "fig6_principal_point.png"
    )
    figures.plot_camera_path_3d(
        poses, out / "camera_path_3d.png", sc, view_poses=view_poses, goal=prep.goal
    )
    figures.plot_trajectories_2d(
        {f"{prep.robot} (proposed)": poses},
        out / "trajectory_2d.png",
        scene=sc,
        views=view_poses,
        title="camera trajectory over the scene (path images: ground truth)",
        base_views=list(gt.values()),
    )


def _summary(prep: _Prepared, ran: _Ran, wall_time_s: float) -> dict:
    """The run's summary, its final error from the simulator's truth, the path, the times, and
    the largest of each of the robot's figures of the simulator's truth."""
    from vmserv.geometry.poses import pose_distance

    summary = ran.run.summary()
    t_err, r_err = pose_distance(ran.final_wMc, prep.goal)
    recorder, writer, times = ran.recorder, ran.writer, ran.render_times
    summary.update(
        final_translation_error_m=t_err,
        final_rotation_error_deg=r_err,
        robot=prep.robot,
        scene=str(prep.scene.path),
        conditions=prep.conditions.to_dict(),
        controller_params=ran.controller_params,
        robot_statuses=recorder.robot_statuses,
        path_images=list(prep.path.names),
        path_matches=prep.matches,
        memory_reused=prep.reused,
        memory_time_s=prep.memory_time_s,
        planning_time_s=prep.planning_time_s,
        video=str(ran.video_path.name) if ran.video_path else None,
        video_frames=writer.frames_written if writer is not None else 0,
        eye_in_hand_render_ms_median=1e3 * float(np.median(times)) if times else 0,
        video_frame_ms_mean=recorder.render_ms / max(len(recorder.frames_drawn), 1),
        total_wall_time_s=wall_time_s,
    )
    summary.update(ran.truth)
    return summary


def _stack(Gs: list) -> np.ndarray:
    return np.array([np.full((3, 3), np.nan) if G is None else G for G in Gs])
