"""``vmserv demo``: the whole pipeline on a scene, with the pybullet arm or another robot."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from vmserv.cli.arguments import integer
from vmserv.control.replanning import DEFAULT_MAX_REPLANS
from vmserv.experiments.demo import run_demo
from vmserv.experiments.teach_repeat import run_teach_repeat_demo
from vmserv.robots.registry import robot_kinds
from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.scene import Scene, resolve_scene_path

__all__ = ["register"]

_log = logging.getLogger(__name__)


def _taught_scene(args: argparse.Namespace) -> Scene | None:
    """The mobile base's scene when it has a teaching route (route.yaml beside it)."""
    if args.robot != "mobile" or args.scene is None:
        return None
    scene = Scene.load(resolve_scene_path(args.scene))
    return scene if (Path(scene.path).parent / "route.yaml").is_file() else None


def _cmd_demo(args: argparse.Namespace) -> int:
    taught = _taught_scene(args)
    if taught is not None:  # teach the scene's route, then repeat it
        conditions = None if args.conditions is None else Conditions.load(args.conditions)
        summary = run_teach_repeat_demo(
            args.out, taught, conditions=conditions, progress=not args.quiet
        )
        summary.pop("step_ms_by_keyframe", None)
        print(json.dumps(summary, indent=2))
        if summary["status"] != "ARRIVED":
            _log.warning("vmserv demo: the repeat ended with status %s", summary["status"])
        return 0 if summary["status"] == "ARRIVED" else 1
    summary = run_demo(
        args.out,
        robot=args.robot,
        scene=args.scene,
        fresh=args.rebuild,
        progress=not args.quiet,
        video=not args.no_video,
        conditions=args.conditions,
        max_replans=args.max_replans,
    )
    print(json.dumps(summary, indent=2))
    ok = summary["status"] == "CONVERGED"
    if not ok:
        _log.warning("vmserv demo: the run ended with status %s", summary["status"])
    return 0 if ok else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv demo``."""
    p = subparsers.add_parser(
        "demo",
        help="the whole pipeline on a scene, on the pybullet arm or the mobile base, with a video",
        description="Acquire a scene's image base and build its memory (cached), plan an image "
        "path between two views that share no point, run the controller on the robot, and write "
        "a video, the figures and summary.json to --out. The scene is the default one for the "
        "arm and the camera, the ceiling for the mobile base, unless --scene names another. "
        "A mobile base in a scene with a teaching route (route.yaml beside it: 'building') "
        "teaches the route and repeats it instead (docs/teach_repeat.md). "
        "Exit 0 when the run converges, 1 otherwise.",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument(
        "--robot", choices=robot_kinds(), default="arm", help="robot carrying the camera"
    )
    p.add_argument(
        "--scene",
        default=None,
        help="a shipped scene's name or a scene.yaml with a demo block (default: 'default' for "
        "the arm and the camera, 'ceiling' for the mobile base)",
    )
    p.add_argument(
        "--rebuild", action="store_true", help="rebuild the cached image base and memory"
    )
    p.add_argument(
        "--conditions",
        metavar="FILE_OR_PRESET",
        help="run conditions of the robot's camera: a YAML file or a preset "
        f"({', '.join(PRESETS)}); docs/conditions.md",
    )
    p.add_argument(
        "--max-replans",
        type=integer(0),
        default=DEFAULT_MAX_REPLANS,
        help="replans when the controller stalls or loses its path (default "
        f"{DEFAULT_MAX_REPLANS}; 0: none; docs/conditions.md)",
    )
    p.add_argument("--no-video", action="store_true", help="skip the video")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)
