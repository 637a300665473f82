"""``vmserv servo``: plan an image path and servo a simulated robot along it."""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

from vmserv.cli.arguments import integer, number
from vmserv.control.controller import METHODS, MODES, make_controller
from vmserv.control.replanning import DEFAULT_MAX_REPLANS, Replanner
from vmserv.control.replay import replay_recording
from vmserv.control.servo import ServoRun, run_servo
from vmserv.experiments.demo import robot_controller_params
from vmserv.geometry.calibration import load_calibration
from vmserv.geometry.poses import parse_pose
from vmserv.memory.image_path import ImagePath
from vmserv.memory.planning import plan_path, summary
from vmserv.memory.visual_memory import VisualMemory
from vmserv.robots.registry import make_robot, robot_kind_help, robot_kinds
from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.scene import Scene, load_grey_image

__all__ = ["register"]


def _save_path(args: argparse.Namespace, path: ImagePath) -> Path:
    """RUN_DIR made, the image path saved in it (and summarised unless --json); RUN_DIR."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path.save(out / "image_path.npz")
    if not args.json:
        print(summary(path))
    return out


def _report(
    args: argparse.Namespace, out: Path, run: ServoRun, path: ImagePath, settings: dict
) -> dict:
    """The run saved in RUN_DIR with its summary (the run's, then ``settings``, then the path's
    images) as summary.json, printed as JSON or a line a key; the summary."""
    run.save(out)
    s = run.summary()
    s.update(settings)
    s["path_images"] = path.names
    with open(out / "summary.json", "w") as f:
        json.dump(s, f, indent=2)
    if args.json:
        print(json.dumps(s))
    else:
        for key, value in s.items():
            print(f"{key}: {value}")
    return s


def _cmd_replay(args: argparse.Namespace) -> int:
    given_args = ((args.scene, "SCENE"), (args.start, "--start"), (args.goal, "--goal"))
    for given, what in (*given_args, (args.conditions, "--conditions")):
        if given is not None:
            raise ValueError(f"--replay runs no scene: drop {what} (give --desired-image)")
    if args.max_replans is not None:
        raise ValueError("--max-replans is for a closed loop: drop it with --replay")
    desired = load_grey_image(Path(args.desired_image), "--desired-image")
    calibration = load_calibration(args.camera) if args.camera else None
    path, run = replay_recording(
        args.memory,
        args.replay,
        desired,
        calibration=calibration,
        calibration_name=args.camera or "",
        topic=args.topic,
        mode=args.mode,
        method=args.method,
        seed=args.seed,
        max_steps=args.max_steps,
        progress=not args.json,
    )
    out = _save_path(args, path)
    _report(args, out, run, path, {"method": args.method, "mode": args.mode})
    return 0 if run.steps else 1


def _cmd_servo(args: argparse.Namespace) -> int:
    if args.replay:
        return _cmd_replay(args)
    if args.camera:
        raise ValueError("--camera is for --replay (a simulated camera is the scene's)")
    if args.topic:
        raise ValueError("--topic is for --replay BAG")
    for given, what in ((args.scene, "scene"), (args.start, "--start")):
        if given is None:
            raise ValueError(f"the following arguments are required: {what}")
    scene = Scene.load(args.scene)
    start = parse_pose(args.start, "--start")
    goal = parse_pose(args.goal, "--goal") if args.goal else None
    conditions = Conditions.load(args.conditions) if args.conditions else Conditions()
    # the run's world (conditions) for the robot's camera; the memory's for the desired image
    view = conditions.view(scene, start=start, goal=goal, seed=args.seed)
    initial = view.frame(start, 0)
    desired = (
        load_grey_image(Path(args.desired_image), "--desired-image")
        if args.desired_image
        else scene.render(goal)
    )
    with VisualMemory.open(args.memory) as mem:
        path = plan_path(mem, initial, desired)
    out = _save_path(args, path)
    # the loop's period, and the plane's distance from the scene (a ceiling's height above the
    # camera) rather than the default that fits the floor
    params = robot_controller_params(args.robot, scene, start)
    controller_for = partial(
        make_controller, mode=args.mode, method=args.method, seed=args.seed, dt=args.dt, **params
    )
    ctl = controller_for(path)
    max_replans = DEFAULT_MAX_REPLANS if args.max_replans is None else args.max_replans
    replanner = Replanner(
        args.memory, desired, controller_for, path, max_replans=max_replans, dt=args.dt
    )
    robot_opts = {}
    if args.robot == "arm":
        x0, y0, x1, y1 = scene.bounds()
        robot_opts["base_xy"] = ((x0 + x1) / 2, (y0 + y1) / 2)
    robot = make_robot(args.robot, start, **robot_opts)
    try:
        run = run_servo(
            ctl, robot, view, dt=args.dt, max_steps=args.max_steps, goal=goal,
            progress=not args.json, replanner=replanner,
        )  # fmt: skip
    finally:
        close = getattr(robot, "close", None)
        if close is not None:
            close()
    for n, replanned in enumerate(replanner.paths[1:], start=1):
        replanned.save(out / f"image_path_replan{n}.npz")
    settings = {"method": args.method, "mode": args.mode, "robot": args.robot}
    extra = {"plane_distance": ctl.params.plane_distance, "conditions": conditions.to_dict()}
    s = _report(args, out, run, path, {**settings, **extra})
    return 0 if s["status"] == "CONVERGED" else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv servo``."""
    p = subparsers.add_parser(
        "servo",
        help="plan an image path in a memory and servo a simulated camera or arm along it",
        description=(
            "Render the initial image at --start, the desired one at --goal (or read "
            "--desired-image), plan the image path in the memory, and run the controller in the "
            "loop with the simulated robot. Writes RUN_DIR/{image_path.npz, log.json, poses.npy, "
            "summary.json}. Errors against the goal come from the simulator (ground truth). "
            "Exit status 0 when CONVERGED, 1 otherwise. With --replay RECORDING (no SCENE, "
            "no --start): the controller runs open-loop on the recorded frames, from the first "
            "frame to --desired-image, and log.json holds its twist, status and tracked points "
            "per frame (exit status 0 when frames were replayed)."
        ),
    )
    p.add_argument("scene", nargs="?", help="scene YAML file, or 'default'")
    p.add_argument("--memory", required=True, help="memory folder (vmserv memory build)")
    p.add_argument("--start", help='start pose wMc "tx ty tz tux tuy tuz" (required with SCENE)')
    p.add_argument(
        "--replay",
        metavar="RECORDING",
        help="replay a recording (an image folder, a video, a ROS bag with --topic) open-loop "
        "instead of simulating (docs/cameras.md)",
    )
    p.add_argument(
        "--camera",
        help="with --replay: the recording camera's calibration file (default: the memory's)",
    )
    p.add_argument("--topic", help="with --replay BAG: the bag's image topic")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--goal", help='goal pose wMc "tx ty tz tux tuy tuz" (the errors are measured to it)'
    )
    target.add_argument(
        "--desired-image",
        help="desired image file instead of rendering at --goal (no ground-truth error then)",
    )
    p.add_argument("--out", required=True, help="run folder to write")
    p.add_argument("--method", default="proposed", choices=list(METHODS))
    p.add_argument("--mode", default="default", choices=list(MODES))
    p.add_argument("--robot", default="camera", choices=robot_kinds(), help=robot_kind_help())
    p.add_argument("--dt", type=number(0.0, above=True), default=0.04, help="control period (s)")
    p.add_argument(
        "--max-steps", type=integer(1), default=4000, help="steps (frames with --replay)"
    )
    p.add_argument(
        "--conditions",
        metavar="FILE_OR_PRESET",
        help="run conditions of the camera's world (lighting, noise, removed textures, "
        f"occluders): a YAML file or a preset ({', '.join(PRESETS)}); docs/conditions.md",
    )
    p.add_argument(
        "--max-replans",
        type=integer(0),
        default=None,
        help="replans when the controller stalls or loses its path: the current image located "
        "again, the edges that failed dropped, a new path to the same desired image (default "
        f"{DEFAULT_MAX_REPLANS}; 0: none; docs/conditions.md)",
    )
    p.add_argument("--seed", type=integer(0), default=1, help="seed of the random estimators")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_cmd_servo)
