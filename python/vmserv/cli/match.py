"""``vmserv match A B``: the verified matches of two images and their homography."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vmserv.cli.arguments import integer, number
from vmserv.cli.settings_options import add_feature_options, add_match_options, feature_options
from vmserv.geometry.camera import Camera
from vmserv.image_files import check_image_format
from vmserv.memory.homography_estimation import MAX_THRESHOLD_PX
from vmserv.memory.image_pair import PAIR_FEATURE_SETTINGS, PAIR_MATCH_SETTINGS, match_images
from vmserv.memory.match_drawing import draw_matches
from vmserv.sim.scene import load_grey_image

__all__ = ["register"]

_DESCRIPTION = (
    "Match two images: features, descriptor matching, a robust homography refined to the exact "
    "fit, or a fundamental matrix where the scene is not planar (--model). The homography maps "
    "B's pixels to A's (p_a ~ G p_b, the memory's convention). Exit "
    "status 0 when a model is found, 1 when none is."
)


def _check_size(image, camera: Camera, path: str, camera_path: str) -> None:
    h, w = image.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise ValueError(
            f"{path}: the image is {w}x{h}, the camera {camera_path} takes "
            f"{camera.width}x{camera.height} images"
        )


def _cmd_match(args: argparse.Namespace) -> int:
    if args.draw:
        check_image_format(args.draw, "--draw")
    a = load_grey_image(Path(args.a), "image A")
    b = load_grey_image(Path(args.b), "image B")
    intrinsics = None
    if args.camera:
        cam = Camera.load(args.camera)
        _check_size(a, cam, args.a, args.camera)
        _check_size(b, cam, args.b, args.camera)
        intrinsics = cam.to_dict()
    fs = feature_options(args).apply(PAIR_FEATURE_SETTINGS)
    ms = PAIR_MATCH_SETTINGS.replace(
        threshold_px=args.threshold,
        min_matches=args.min_matches,
        estimator=args.estimator,
        refine=not args.no_refine,
    )
    result = match_images(
        a, b, fs, ms, seed=args.seed, fundamental=args.model == "auto", camera=intrinsics
    )
    out = result.to_json_dict()
    if args.draw:
        out["drawing"] = str(draw_matches(a, b, result, args.draw))
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(
            f"{args.a} ~ G {args.b}: "
            + (
                f"{out['num_matches']} verified of {out['num_putative']} putative matches, "
                f"rms {out['rms_error_px']:.2f} px"
                if result.found
                else f"no homography ({out['num_putative']} putative matches)"
            )
        )
        if result.found:
            for row in out["homography"]:
                print("  " + " ".join(f"{x: .6g}" for x in row))
        if args.draw:
            print(f"wrote {out['drawing']}")
    return 0 if result.found else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv match``."""
    p = subparsers.add_parser(
        "match", help="match two images: verified matches and homography", description=_DESCRIPTION
    )
    p.add_argument("a", help="image A")
    p.add_argument("b", help="image B")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--draw", help="picture of the matches to write (.png, .jpg, ...)")
    p.add_argument(
        "--camera",
        help="camera.json of both images (their size is checked; its intrinsics serve the "
        "cheirality test of a fundamental matrix, else a nominal camera is assumed)",
    )
    add_feature_options(p, PAIR_FEATURE_SETTINGS, "interest points (default %(default)s)")
    add_match_options(p, PAIR_MATCH_SETTINGS, "verified matches for a model (default %(default)s)")
    p.add_argument(
        "--no-refine", action="store_true", help="skip the refinement to the exact homography"
    )
    p.add_argument(
        "--threshold",
        type=number(0.0, MAX_THRESHOLD_PX, above=True),
        default=PAIR_MATCH_SETTINGS.threshold_px,
        help="inlier threshold, pixels (default %(default)s)",
    )
    p.add_argument(
        "--model",
        choices=("homography", "auto"),
        default="auto",
        help="auto (default): a fundamental matrix where GRIC prefers it and its reconstruction "
        "passes the cheirality test (a non-planar scene, docs/nonplanar.md), else a homography; "
        "homography: a homography alone",
    )
    p.add_argument("--seed", type=integer(0), default=0, help="seed of the robust estimator")
    p.set_defaults(func=_cmd_match)
