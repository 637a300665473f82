"""``vmserv scene {render,top,acquire}``: the scene simulator on the command line."""

from __future__ import annotations

import argparse
from pathlib import Path

from vmserv.cli.arguments import integer, number
from vmserv.geometry.poses import format_pose, parse_pose
from vmserv.image_files import check_image_format, write_image
from vmserv.sim.conditions import PRESETS, Conditions
from vmserv.sim.scene import DEMO_POSES, Scene

__all__ = ["register"]


def _output_file(text: str) -> Path:
    """The picture file ``--out`` names, its folder created; the format checked first."""
    out = Path(text)
    check_image_format(out, "--out")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _cmd_render(args: argparse.Namespace) -> int:
    scene = Scene.load(args.scene)
    if args.pose is not None and args.demo is not None:
        raise ValueError("give either --pose or --demo, not both")
    if args.demo is not None:
        if args.demo not in scene.demo:
            raise ValueError(f"the scene has no demo.{args.demo} pose")
        wMc = scene.demo[args.demo]
    elif args.pose is not None:
        wMc = parse_pose(args.pose, "--pose")
    else:
        raise ValueError(
            'give the camera pose with --pose "tx ty tz tux tuy tuz" or --demo start|goal'
        )
    out = _output_file(args.out)
    if args.conditions is not None:  # the pose rendered: the occluders' start and goal frames
        c = Conditions.load(args.conditions)
        image = c.view(scene, start=wMc, goal=wMc, seed=args.seed).frame(wMc, args.step)
    else:
        image = scene.render(wMc)
    write_image(out, image, "--out")
    print(
        f"wrote {out} ({image.shape[1]}x{image.shape[0]}, pose {format_pose(wMc, 4)}, "
        f"{100 * scene.coverage(wMc):.0f}% textured)"
    )
    return 0


def _cmd_top(args: argparse.Namespace) -> int:
    scene = Scene.load(args.scene)
    out = _output_file(args.out)
    if not scene.is_planar and scene.ceiling_height is None:
        return _draw_3d(scene, out)
    image = scene.top_view(metres_per_pixel=args.mm_per_pixel / 1000.0, margin=args.margin)
    write_image(out, image, "--out")
    print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}, {args.mm_per_pixel} mm per pixel)")
    return 0


def _draw_3d(scene: Scene, out: Path) -> int:
    from vmserv.experiments.figures import plot_scene_3d
    from vmserv.sim.acquisition import AcquisitionSettings, plan_views

    views = plan_views(scene, AcquisitionSettings.from_dict(scene.acquisition))
    base = [v.wMc for v in views if v.kept]
    path = plot_scene_3d(
        scene,
        out,
        base,
        start=scene.demo.get("start"),
        goal=scene.demo.get("goal"),
        title=scene.description or (scene.path.parent.name if scene.path else ""),
    )
    print(f"wrote {path} (3D figure: {len(scene.textures)} textures, {len(base)} base views)")
    return 0


def _cmd_acquire(args: argparse.Namespace) -> int:
    from vmserv.sim.acquisition import AcquisitionSettings, acquire

    scene = Scene.load(args.scene)
    settings = AcquisitionSettings.from_dict(scene.acquisition)
    overrides = {
        k: getattr(args, k) for k in ("seed", "spacing", "height") if getattr(args, k) is not None
    }
    settings = settings.replace(**overrides)
    result = acquire(scene, args.out, settings, overwrite=args.force, progress=not args.quiet)
    print(
        f"wrote {len(result.images)} images to {Path(args.out) / 'images'} "
        f"(skipped {result.skipped} poses seeing under {100 * settings.min_coverage:.0f}% texture)"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv scene {render,top,acquire}``."""
    scene_help = "scene file (YAML), or a scene shipped with vmserv: 'default', 'room'"
    p = subparsers.add_parser(
        "scene",
        help="the scene simulator: render views, acquire an image base",
        description="The scene simulator: photographs on the plane z = 0 or anywhere in space "
        "seen by a simulated camera. Poses are wMc 6-vectors 'tx ty tz tux tuy tuz' (metres, "
        "theta-u radians); a camera at height h looking straight down is 'x y h 3.14159265 0 0'.",
    )
    sub = p.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda a: (p.print_help(), 0)[1])

    r = sub.add_parser(
        "render",
        help="render the view from one camera pose to a PNG",
        description="Render the grey view of SCENE from a camera pose wMc.",
    )
    r.add_argument("scene", metavar="SCENE", help=scene_help)
    r.add_argument("--pose", help='camera pose wMc "tx ty tz tux tuy tuz" (metres, radians)')
    r.add_argument(
        "--demo", choices=list(DEMO_POSES), help="use the scene's demo start or goal pose"
    )
    r.add_argument("--out", required=True, help="output image file (.png)")
    r.add_argument(
        "--conditions",
        metavar="FILE_OR_PRESET",
        help=f"render under run conditions: a YAML file or a preset ({', '.join(PRESETS)})",
    )
    r.add_argument(
        "--step", type=integer(0), default=0, help="with --conditions: the run's step to render"
    )
    r.add_argument("--seed", type=integer(0), default=1, help="with --conditions: the noise's seed")
    r.set_defaults(func=_cmd_render)

    t = sub.add_parser(
        "top",
        help="draw the whole scene: a top view, or a 3D figure of a 3D scene",
        description="Render a planar SCENE seen from straight above, without perspective; draw "
        "a 3D scene as a 3D figure (its photographs, base views, demo start and goal).",
    )
    t.add_argument("scene", metavar="SCENE", help=scene_help)
    t.add_argument("--out", required=True, help="output image file (.png)")
    t.add_argument(
        "--mm-per-pixel",
        type=number(0.0, above=True),
        default=4.0,
        help="resolution (default 4 mm)",
    )
    t.add_argument("--margin", type=number(0.0), default=0.1, help="border around the textures (m)")
    t.set_defaults(func=_cmd_top)

    a = sub.add_parser(
        "acquire",
        help="acquire an image base: rendered views over the textured regions",
        description="Render an image base of SCENE to DIR: images/NNNN.png, camera.json "
        "(intrinsics), poses.json (ground-truth wMc, for evaluation only) and acquisition.json "
        "(the settings and the grid cell of each view). Settings come from the scene's "
        "'acquisition' block; the options below override them.",
    )
    a.add_argument("scene", metavar="SCENE", help=scene_help)
    a.add_argument("--out", required=True, metavar="DIR", help="output directory")
    a.add_argument("--seed", type=integer(0), help="seed of the pose jitter")
    a.add_argument(
        "--spacing", type=number(0.0, above=True), help="distance between neighbouring views (m)"
    )
    a.add_argument(
        "--height", type=number(0.0, above=True), help="camera height above the plane (m)"
    )
    a.add_argument("--force", action="store_true", help="replace an existing base in DIR")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=_cmd_acquire)
