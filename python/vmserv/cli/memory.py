"""``vmserv memory {build,locate,show}``: build, query and draw a visual memory."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from vmserv.cli.arguments import integer, number
from vmserv.cli.settings_options import add_feature_options, add_match_options, feature_options
from vmserv.geometry.calibration import Calibration
from vmserv.geometry.camera import Camera
from vmserv.memory.build import build_memory
from vmserv.memory.build_settings import (
    AUTO_COMPACT_ABOVE,
    AUTO_INDEX_ABOVE,
    AUTO_SHORTLIST_ABOVE,
    DEFAULT_FEATURE_SETTINGS,
    INDEX_KINDS,
    PAIR_CHOICES,
    BuildSettings,
)
from vmserv.memory.distributed_build import build_memory_distributed
from vmserv.memory.graph_drawing import draw_graph
from vmserv.memory.image_path import ImagePath
from vmserv.memory.image_sources import DEFAULT_KEYFRAME_OVERLAP
from vmserv.memory.matching import MatchSettings
from vmserv.memory.retrieval import MAX_VOTE_K
from vmserv.memory.store import CODECS
from vmserv.memory.visual_memory import SCALE_QUERY_POINTS, VisualMemory
from vmserv.sim.scene import load_grey_image

__all__ = ["register"]

_log = logging.getLogger(__name__)

_BUILD_DEFAULTS = BuildSettings()

_DESCRIPTION = (
    "The visual memory: offline construction of the base graph, and locating a query in it."
)


def _build_settings(args: argparse.Namespace) -> BuildSettings:
    """The build's settings from its options (the feature options given replace those of the
    build's default, DoG/SIFT, or of a resumed store)."""
    return BuildSettings(
        camera=args.camera,
        topic=args.topic,
        camera_info_topic=args.camera_info_topic,
        every=args.every,
        keyframe_overlap=args.keyframe_overlap,
        feature_options=feature_options(args),
        match_settings=MatchSettings(
            min_matches=args.min_matches, estimator=args.estimator, refine=args.refine_homography
        ),
        pairs=args.pairs,
        shortlist_k=args.shortlist_k,
        descriptor_codec=args.descriptor_codec,
        index=args.index,
    )


def _cmd_build(args: argparse.Namespace) -> int:
    options = {"settings": _build_settings(args), "progress": not args.quiet}
    if args.workers is not None or args.scheduler is not None:
        rep = build_memory_distributed(
            args.dir, args.out, workers=args.workers, scheduler=args.scheduler, **options
        )
    else:
        rep = build_memory(args.dir, args.out, **options)
    print(
        f"memory {args.out}: {rep.num_images} images ({rep.new_images} new, "
        f"{rep.skipped_images} already done, {len(rep.failures)} unreadable), "
        f"{rep.candidate_pairs} pairs ({rep.new_pairs} matched now), {rep.num_edges} edges"
    )
    for path, reason in rep.failures:
        print(f"  skipped {path}: {reason}")
    return 0


def _locate_result(image: str, loc, top: int, time_ms: float) -> dict:
    return {
        "image": image,
        "status": loc.status,
        "ranked": [{"name": v.name, "votes": v.votes} for v in loc.ranked[:top]],
        "best": loc.best() if loc.located else None,
        "verified": [
            {"name": n, "matches": loc.verified[n].num_matches, "overlap": loc.overlap[n]}
            for n in loc.ranked_by_overlap()
        ],
        "time_ms": round(time_ms, 3),
    }


def _read_queries(files: list[str]) -> list:
    """Each query image, or the reason it cannot be read; one query, or all of them, unreadable
    is an error of the command (ValueError or OSError, as any bad input)."""
    out: list = []  # (H, W) uint8 images, or the reasons they cannot be read
    for f in files:
        try:
            out.append(load_grey_image(Path(f), "image"))
        except (OSError, ValueError) as exc:
            if len(files) == 1:
                raise
            out.append(str(exc))
    if all(isinstance(q, str) for q in out):
        raise ValueError(f"no query can be read: {out[0]}")
    return out


def _cmd_locate(args: argparse.Namespace) -> int:
    queries = _read_queries(args.image)  # all read first
    all_located = True
    failed: list[str] = []
    with VisualMemory.open(args.memory) as mem:
        mem.check_locate_options(args.k, args.candidates)
        cal = Calibration.of_memory(mem.camera, mem.store.get_meta("calibration"), args.memory)
        undistort = cal.undistorter(Camera.from_dict(mem.camera)) if cal.has_distortion else None
        t = time.perf_counter()
        index = mem.index  # loaded (or built) once, before the queries are timed
        _log.info(
            "memory %s: %s index of %d images ready in %.0f ms",
            args.memory,
            type(index).__name__,
            index.num_images,
            1e3 * (time.perf_counter() - t),
        )
        for file, img in zip(args.image, queries):
            if not isinstance(img, str):
                try:  # queries from the memory's real camera: undistorted as the base
                    if undistort is None:
                        mem.check_image_size(img, "query image")
                    else:
                        img = undistort.image(img, "query image")
                except ValueError as exc:
                    if len(args.image) == 1:
                        raise
                    img = str(exc)
            if isinstance(img, str):  # this query failed; the others are answered
                failed.append(f"{file}: {img}")
                if args.json:
                    print(json.dumps({"image": file, "status": "error", "error": img}), flush=True)
                else:
                    print(f"{file}: error: {img}", flush=True)
                continue
            t = time.perf_counter()
            loc = mem.locate(
                img, k=args.k, candidates=args.candidates, query_points=args.query_points
            )
            ms = 1e3 * (time.perf_counter() - t)
            all_located &= loc.located
            if args.json:
                print(json.dumps(_locate_result(file, loc, args.top, ms)), flush=True)
                continue
            best = f", best {loc.best()}" if loc.located else ""
            print(f"{file}: {loc.status}{best} ({ms:.1f} ms)")
            for v in loc.ranked[: args.top]:
                m = loc.verified.get(v.name)
                print(f"  {v.name}  {v.votes} votes" + (f", {m.num_matches} matches" if m else ""))
    if failed:
        raise ValueError(
            f"{len(failed)} of {len(args.image)} queries could not be located: {failed[0]}"
        )
    return 0 if all_located else 1


def _cmd_show(args: argparse.Namespace) -> int:
    path_names = None
    if args.path:
        path_names = ImagePath.load(args.path).names
    with VisualMemory.open(args.memory) as mem:
        poses = None
        src_poses = None
        if args.poses:
            src_poses = Path(args.poses)
        else:
            info = mem.store.image_info(mem.names[0]) if mem.names else None
            if info:
                src = Path(info["source_path"]).parent
                for cand in (src / "poses.json", src.parent / "poses.json"):
                    if cand.exists():
                        src_poses = cand
                        break
        if src_poses is not None and src_poses.exists():
            poses = json.loads(src_poses.read_text())
        out = draw_graph(mem, args.out, path_names, poses)
    print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv memory build|locate|show``."""
    p = subparsers.add_parser(
        "memory", help="build, query and draw a visual memory", description=_DESCRIPTION
    )
    sub = p.add_subparsers(dest="memory_command", metavar="SUBCOMMAND", required=True)
    _add_build(sub)
    _add_locate(sub)
    _add_show(sub)


def _add_build(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser(
        "build",
        help="build (or resume) a memory from a folder of images or a video",
        description="Build a memory from SOURCE: a folder, DIR/images/*.png (or DIR/*.png etc.) "
        "and DIR/camera.json ({px, py, u0, v0, width, height}), a video file with --camera, or a "
        "ROS bag with --topic (ROS 2 sqlite3/MCAP folder or ROS 1 .bag; the calibration from its "
        "camera_info unless --camera is given). "
        "Images are undistorted on reading when the calibration has distortion (docs/cameras.md). "
        "Re-running resumes.",
    )
    _add_source_options(b)
    add_feature_options(
        b,
        DEFAULT_FEATURE_SETTINGS,
        "interest points: dog (scale-invariant, the default of a new memory) or harris "
        "(one scale, the paper's); a resumed memory keeps its own (docs/perception.md)",
        resumed=True,
    )
    add_match_options(
        b, MatchSettings(), "verified matches for an edge (default %(default)s; the paper: 4)"
    )
    b.add_argument(
        "--refine-homography",
        action="store_true",
        help="refine each pair's homography to the exact fit (LM, inliers re-selected)",
    )
    _add_storage_options(b)
    cluster = b.add_mutually_exclusive_group()
    cluster.add_argument(
        "--workers",
        type=integer(1, 256),
        help="run the tasks on a local Dask cluster of this many worker processes",
    )
    cluster.add_argument(
        "--scheduler", help="run the tasks on the running Dask cluster at this address"
    )
    b.add_argument("--quiet", action="store_true", help="no progress bars")
    b.set_defaults(func=_cmd_build)


def _add_source_options(b: argparse.ArgumentParser) -> None:
    """The source, the memory folder, the camera and the images kept."""
    b.add_argument(
        "dir",
        metavar="SOURCE",
        help="image folder (as `vmserv scene acquire` writes it), video file (.mp4, .avi, ...) "
        "or ROS bag",
    )
    b.add_argument("--topic", help="a bag's sensor_msgs/Image (or CompressedImage) topic")
    b.add_argument(
        "--camera-info-topic",
        help="a bag's sensor_msgs/CameraInfo topic (default: camera_info beside --topic)",
    )
    b.add_argument("--out", required=True, help="memory folder to write")
    b.add_argument(
        "--camera",
        help="calibration file: camera.json, a ViSP camera XML (vpXmlParserCamera) or an OpenCV "
        "YAML/XML with camera_matrix and distortion_coefficients (default: SOURCE/camera.json)",
    )
    keep = b.add_mutually_exclusive_group()
    keep.add_argument("--every", type=integer(1), help="keep every k-th image or frame")
    keep.add_argument(
        "--keyframe-overlap",
        type=number(0.0, 1.0, above=True),
        help="keep key frames: a new one when the overlap with the last drops below this "
        f"fraction (a video's default: {DEFAULT_KEYFRAME_OVERLAP})",
    )


def _add_storage_options(b: argparse.ArgumentParser) -> None:
    """The pairs verified, how descriptors are stored, the retrieval index saved."""
    b.add_argument(
        "--pairs",
        choices=PAIR_CHOICES,
        default=_BUILD_DEFAULTS.pairs,
        help=f"pairs to match (auto: all up to {AUTO_SHORTLIST_ABOVE} images, else shortlist)",
    )
    b.add_argument(
        "--shortlist-k",
        type=integer(1),
        default=_BUILD_DEFAULTS.shortlist_k,
        help="candidates an image (shortlist)",
    )
    b.add_argument(
        "--descriptor-codec",
        choices=("auto", *CODECS),
        default="auto",
        help=f"how descriptors are stored (auto: float32 up to {AUTO_COMPACT_ABOVE} images, "
        "else uint8)",
    )
    b.add_argument(
        "--index",
        choices=INDEX_KINDS,
        default="auto",
        help=f"retrieval index saved in the memory (auto: vocabulary above {AUTO_INDEX_ABOVE} "
        "images, else none: FLANN votes built when the memory is opened)",
    )


def _add_locate(sub: argparse._SubParsersAction) -> None:
    loc = sub.add_parser(
        "locate",
        help="rank the base images query images see (retrieval + robust check)",
        description="Exit status 0 when every query is located, 1 when one is not. With "
        "--json, one JSON object a line and a query, with its time_ms (the locate, features "
        "included; the index is loaded once before).",
    )
    loc.add_argument("memory", help="memory folder")
    loc.add_argument("image", nargs="+", help="query image file(s)")
    loc.add_argument("--json", action="store_true", help="print one JSON object a query")
    loc.add_argument(
        "--k", type=integer(1, MAX_VOTE_K), default=5, help="neighbours a descriptor votes for"
    )
    loc.add_argument(
        "--candidates", type=integer(1), default=16, help="top images verified robustly"
    )
    loc.add_argument(
        "--query-points",
        type=integer(1),
        default=None,
        help="describe each query at its N strongest points (default: the memory's count, "
        f"{SCALE_QUERY_POINTS} for a memory located at scale)",
    )
    loc.add_argument("--top", type=integer(0), default=10, help="ranked images printed")
    loc.set_defaults(func=_cmd_locate)


def _add_show(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("show", help="draw the graph (and an image path) to a picture")
    s.add_argument("memory", help="memory folder")
    s.add_argument("--out", required=True, help="picture file (.png, .svg, .pdf)")
    s.add_argument("--path", help="an ImagePath .npz to highlight")
    s.add_argument(
        "--poses",
        help="poses.json for node placement (drawing only; default: beside the source images)",
    )
    s.set_defaults(func=_cmd_show)
