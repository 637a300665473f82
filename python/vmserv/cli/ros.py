"""``vmserv ros servo|repeat|sim|demo``: vmserv as ROS 2 nodes (docs/ros.md).

Arguments after ``--ros-args`` go to ROS (remapping ``-r``, parameters ``-p``, namespaces).
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

from vmserv.cli.arguments import integer, number

__all__ = ["register"]


def _cmd_servo(args: argparse.Namespace) -> int:
    from vmserv.control.live_servo import LiveServo
    from vmserv.memory.visual_memory import VisualMemory
    from vmserv.ros.servo_node import run_servo_node
    from vmserv.sim.scene import load_grey_image

    desired = load_grey_image(Path(args.desired_image), "--desired-image")
    VisualMemory.open(args.memory).close()  # a missing or damaged memory: said before ROS starts
    make = partial(
        LiveServo, args.memory, desired, robot=args.robot, mode=args.mode, method=args.method
    )
    return run_servo_node(make, args.ros_args)


def _cmd_repeat(args: argparse.Namespace) -> int:
    from vmserv.control.live_repeat import LiveRepeat
    from vmserv.memory.taught_route import TaughtRoute
    from vmserv.ros.repeat_node import RepeatNode
    from vmserv.ros.servo_node import run_servo_node

    route = TaughtRoute.load(args.teach)  # a missing or damaged teach folder: said before ROS
    if args.to is not None and args.to >= len(route):
        raise ValueError(f"--to: key frame {args.to} does not exist ({len(route)} key frames)")
    make = partial(LiveRepeat, args.teach, to=args.to, speed=args.speed)
    return run_servo_node(make, args.ros_args, node_class=RepeatNode)


def _cmd_sim(args: argparse.Namespace) -> int:
    from vmserv.geometry.poses import parse_pose
    from vmserv.ros.sim_node import run_sim_node
    from vmserv.sim.scene import Scene

    scene = Scene.load(args.scene)
    start = parse_pose(args.start, "--start")
    return run_sim_node(
        scene,
        start,
        args.ros_args,
        robot=args.robot,
        rate=args.rate,
        lockstep=args.lockstep,
        timeout_s=args.timeout,
        max_steps=args.max_steps,
        out=args.out,
    )


def _cmd_demo(args: argparse.Namespace) -> int:
    from vmserv.ros.demo import run_ros_demo

    summary = run_ros_demo(args.out, max_steps=args.max_steps, progress=not args.log_quiet)
    print(json.dumps(summary, indent=2))
    return 0 if summary["status"] == "CONVERGED" else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv ros servo|repeat|sim|demo``."""
    p = subparsers.add_parser(
        "ros",
        help="vmserv as ROS 2 nodes: the servo between a camera and a robot, the simulator",
        description="ROS 2 nodes (docs/ros.md). Arguments after --ros-args go to ROS.",
    )
    sub = p.add_subparsers(dest="ros_command", metavar="SUBCOMMAND", required=True)
    _add_servo(sub)
    _add_repeat(sub)
    _add_sim(sub)
    _add_demo(sub)


def _add_servo(sub: argparse._SubParsersAction) -> None:
    from vmserv.control.controller import METHODS, MODES
    from vmserv.control.live_servo import ROBOT_KINDS

    s = sub.add_parser(
        "servo",
        help="the servo node vmserv_servo: camera/image_raw + camera_info in, cmd_vel out",
        description="Subscribe camera/image_raw and camera/camera_info, locate the first image "
        "in the memory, plan the path to --desired-image, and answer every image with one "
        "geometry_msgs/TwistStamped on cmd_vel (the image's stamp) and a JSON status on "
        "~/status. Controller parameters as ROS parameters (--ros-args -p eps:=0.002). Runs "
        "until SIGINT or SIGTERM (then a zero twist, exit 0).",
    )
    s.add_argument("--memory", required=True, help="memory folder (vmserv memory build)")
    s.add_argument("--desired-image", required=True, help="the desired view (an image file)")
    s.add_argument(
        "--robot",
        choices=list(ROBOT_KINDS),
        default="camera",
        help="what cmd_vel commands: the camera twist (camera, arm) or a mobile base's "
        "linear.x and angular.z (mobile; give -p camera_mount:='tx ty tz tux tuy tuz')",
    )
    s.add_argument("--mode", default="default", choices=list(MODES))
    s.add_argument("--method", default="proposed", choices=list(METHODS))
    s.set_defaults(func=_cmd_servo)


def _add_repeat(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "repeat",
        help="the repeat node vmserv_repeat: a taught route driven again from camera images",
        description="Subscribe camera/image_raw, camera/camera_info and (optional) odom "
        "(nav_msgs/Odometry), locate the first image on the route taught in TEACH, and answer "
        "every image with one geometry_msgs/TwistStamped on cmd_vel (linear.x, angular.z; the "
        "image's stamp) and a JSON status on ~/status, until the route's end (ARRIVED). Runs "
        "until SIGINT or SIGTERM (then a zero twist, exit 0).",
    )
    r.add_argument("teach", help="the teach folder (vmserv teach)")
    r.add_argument("--to", type=integer(1), help="the key frame to stop on (default: the last)")
    r.add_argument(
        "--speed",
        type=number(0.0, 2.0, above=True),
        help="forward speed (m/s; default: the route's, capped by -p max_base_speed)",
    )
    r.set_defaults(func=_cmd_repeat)


def _add_sim(sub: argparse._SubParsersAction) -> None:
    m = sub.add_parser(
        "sim",
        help="the simulator node vmserv_sim: a scene's camera on a robot driven by cmd_vel",
        description="Publish the rendered camera/image_raw, camera/camera_info and the true "
        "pose ~/pose; apply cmd_vel to the robot. --lockstep: the next image only once the "
        "command for the last one has come (or after --timeout).",
    )
    m.add_argument("scene", help="scene YAML file, or a shipped scene's name ('default')")
    m.add_argument("--start", required=True, help='start pose wMc "tx ty tz tux tuy tuz"')
    m.add_argument("--robot", choices=["camera", "mobile"], default="camera")
    m.add_argument("--rate", type=number(0.0, 1000.0, above=True), default=25.0, help="Hz")
    m.add_argument("--lockstep", action="store_true", help="wait for each image's command")
    m.add_argument(
        "--timeout",
        type=number(0.0, 3600.0, above=True),
        default=1.0,
        help="seconds to wait for a command (lockstep), or after which the last one is dropped",
    )
    m.add_argument("--max-steps", type=integer(1), help="stop after this many images")
    m.add_argument("--out", help="folder to write poses.npy, commands.npy, sim.json at the end")
    m.set_defaults(func=_cmd_sim)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    d = sub.add_parser(
        "demo",
        help="the simulator and the servo as two ROS 2 nodes on the default scene",
        description="Run vmserv ros sim and vmserv ros servo in a private network namespace "
        "(loopback only) until the servo stops; write summary.json and figures to --out. Exit "
        "0 when the run converges.",
    )
    d.add_argument("--out", default="out/ros_demo", help="output folder (default: out/ros_demo)")
    d.add_argument("--max-steps", type=integer(1), default=4000, help="images at most")
    d.set_defaults(func=_cmd_demo)
