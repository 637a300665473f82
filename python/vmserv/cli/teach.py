"""``vmserv teach`` and ``vmserv repeat``: drive a route once, let the mobile base repeat it."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from vmserv.cli.arguments import integer, number
from vmserv.control.repeat import repeat_route
from vmserv.control.teach import (
    DEFAULT_KEYFRAME_OVERLAP,
    DEFAULT_MAX_SPACING,
    DEFAULT_MAX_TURN_DEG,
    Recording,
    recording_from_bag,
    teach,
    teach_from_recording,
)
from vmserv.geometry.calibration import load_calibration
from vmserv.geometry.poses import parse_pose
from vmserv.memory.taught_route import TaughtRoute
from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.route import Route
from vmserv.sim.scene import Scene, resolve_scene_path

__all__ = ["register"]


def _print(summary: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")


def _cmd_teach(args: argparse.Namespace) -> int:
    options = {
        "keyframe_overlap": args.keyframe_overlap,
        "max_spacing": args.max_spacing,
        "max_turn_deg": args.max_turn,
    }
    progress = not args.json
    if args.bag is not None:
        if args.scene is not None or args.route is not None or args.recording is not None:
            raise ValueError("--bag teaches from a bag: drop SCENE, --route and --recording")
        for given, what in (
            (args.topic, "--topic"),
            (args.odom_topic, "--odom-topic"),
            (args.mount, "--mount"),
        ):
            if given is None:
                raise ValueError(f"--bag needs {what}")
        recording = recording_from_bag(
            args.bag,
            Path(args.out) / "recording",
            topic=args.topic,
            odometry_topic=args.odom_topic,
            eMc=parse_pose(args.mount, "--mount"),
            calibration=None if args.camera is None else load_calibration(args.camera),
            camera_info_topic=args.camera_info_topic,
        )
        route = teach_from_recording(recording, args.out, progress=progress, **options)
    elif args.recording is not None:
        if args.scene is not None or args.route is not None:
            raise ValueError("--recording teaches from a recording: drop SCENE and --route")
        route = teach_from_recording(
            Recording(Path(args.recording)), args.out, progress=progress, **options
        )
    else:
        if args.scene is None or args.route is None:
            raise ValueError("give SCENE and --route ROUTE.yaml (or --recording DIR)")
        scene = Scene.load(resolve_scene_path(args.scene))
        route = teach(
            scene, Route.load(args.route), args.out, rate=args.rate, progress=progress, **options
        )
    counts = [len(lm.points) for lm in route.landmarks]
    _print(
        {
            "teach": str(Path(args.out)),
            "keyframes": len(route),
            "route_length_m": float(route.arc_length[-1]),
            "landmarks_median": int(sorted(counts)[len(counts) // 2]),
            "landmarks_fewest": int(min(counts)),
        },
        args.json,
    )
    return 0


def _cmd_repeat(args: argparse.Namespace) -> int:
    if args.robot != "mobile":
        raise ValueError(f"--robot: the mobile base repeats a taught route, not {args.robot}")
    route = TaughtRoute.load(args.teach)
    scene_file = args.scene
    if scene_file is None:
        info = json.loads((Path(route.extra["recording"]) / "recording.json").read_text())
        scene_file = info.get("scene")
        if scene_file is None:
            raise ValueError("the route was not taught in a scene: give --scene")
    scene = Scene.load(resolve_scene_path(scene_file))
    start = None
    if args.start is not None:
        x, y, heading = args.start
        start = (x, y, math.radians(heading))
    summary = repeat_route(
        args.teach,
        scene,
        start=start,
        to=args.to,
        conditions=None if args.conditions is None else Conditions.load(args.conditions),
        speed=args.speed,
        rate=args.rate,
        out=args.out,
        progress=not args.json,
        seed=args.seed,
    )
    summary.pop("step_ms_by_keyframe", None)
    _print(summary, args.json)
    return 0 if summary["status"] == "ARRIVED" else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv teach`` and ``vmserv repeat``."""
    _add_teach(subparsers)
    _add_repeat(subparsers)


def _add_teach(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "teach",
        help="drive a route once with the mobile base and build its memory (teach and repeat)",
        description="Drive the mobile base along ROUTE.yaml's waypoints in SCENE (steered on its "
        "true pose, as a person would), record every frame with its odometry, keep key frames "
        "by tracked overlap and odometry spacing, build their memory and landmarks in --out "
        "(docs/teach_repeat.md). Or teach from a recording folder (frames.mkv, odometry.csv, "
        "camera.json, recording.json) with --recording, or from a ROS bag of a real drive "
        "(its image and odometry topics, the camera's mount) with --bag.",
    )
    p.add_argument("scene", nargs="?", help="scene YAML file or a shipped scene's name")
    p.add_argument("--route", help="the route file (YAML: speed, height, waypoints)")
    p.add_argument("--recording", help="teach from this recording folder instead")
    _add_bag_options(p)
    p.add_argument("--robot", default="mobile", choices=["mobile"], help="the robot driven")
    p.add_argument("--out", required=True, help="teach folder to write")
    p.add_argument(
        "--rate", type=number(1.0, 1000.0), default=25.0, help="frames a second (default 25)"
    )
    _add_keyframe_options(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_cmd_teach)


def _add_bag_options(p: argparse.ArgumentParser) -> None:
    """``vmserv teach --bag`` and the bag's topics, calibration and camera mount."""
    p.add_argument(
        "--bag", help="teach from a ROS bag instead (with --topic, --odom-topic, --mount)"
    )
    p.add_argument("--topic", help="with --bag: the image topic")
    p.add_argument(
        "--odom-topic", help="with --bag: the base's odometry (nav_msgs/Odometry or PoseStamped)"
    )
    p.add_argument(
        "--camera-info-topic", help="with --bag: the camera_info topic (default: beside --topic)"
    )
    p.add_argument("--camera", help="with --bag: a calibration file instead of the camera_info")
    p.add_argument(
        "--mount",
        help='with --bag: the camera in base_link, "tx ty tz tux tuy tuz" (REP 103 optical frame)',
    )


def _add_keyframe_options(p: argparse.ArgumentParser) -> None:
    """When ``vmserv teach`` keeps a key frame: overlap, spacing, turn."""
    p.add_argument(
        "--keyframe-overlap",
        type=number(0.0, 1.0, above=True),
        default=DEFAULT_KEYFRAME_OVERLAP,
        help=f"key frame when the overlap drops below this (default {DEFAULT_KEYFRAME_OVERLAP})",
    )
    p.add_argument(
        "--max-spacing",
        type=number(0.0, 100.0, above=True),
        default=DEFAULT_MAX_SPACING,
        help=f"... or after this many metres (default {DEFAULT_MAX_SPACING})",
    )
    p.add_argument(
        "--max-turn",
        type=number(0.0, 180.0, above=True),
        default=DEFAULT_MAX_TURN_DEG,
        help=f"... or this many degrees turned (default {DEFAULT_MAX_TURN_DEG})",
    )


def _add_repeat(subparsers: argparse._SubParsersAction) -> None:
    r = subparsers.add_parser(
        "repeat",
        help="repeat a taught route with the mobile base from its images",
        description="Locate the start view in the taught route's memory and follow its key "
        "frames to the last one (or --to) with the route-following law, each frame's pose "
        "measured relative to the key frame the base is at. Writes RUN/{summary.json, "
        "poses.npy, base.npy, steps.jsonl}; the errors come from the simulator's truth. Exit "
        "status 0 when ARRIVED, 1 otherwise.",
    )
    r.add_argument("teach", help="the teach folder (vmserv teach)")
    r.add_argument("--scene", help="the scene (default: the one the route was taught in)")
    r.add_argument("--robot", default="mobile", help="the robot (the mobile base)")
    r.add_argument(
        "--start",
        nargs=3,
        type=number(-1e4, 1e4),
        metavar=("X", "Y", "HEADING_DEG"),
        help="the base's start on the floor (default: the taught start)",
    )
    r.add_argument("--to", type=integer(1), help="the key frame to stop on (default: the last)")
    r.add_argument(
        "--conditions",
        metavar="FILE_OR_PRESET",
        help=f"run conditions (a YAML file or a preset: {', '.join(PRESETS)})",
    )
    r.add_argument(
        "--speed", type=number(0.0, 2.0, above=True), help="m/s (default: the taught speed)"
    )
    r.add_argument("--rate", type=number(1.0, 1000.0), default=25.0, help="frames a second")
    r.add_argument("--seed", type=integer(0), default=0, help="seed of the conditions' noise")
    r.add_argument("--out", required=True, help="run folder to write")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    r.set_defaults(func=_cmd_repeat)
