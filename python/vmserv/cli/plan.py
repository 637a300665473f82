"""``vmserv plan``: the image path from an initial to a desired image through a memory."""

from __future__ import annotations

import argparse
from pathlib import Path

from vmserv.cli.arguments import integer
from vmserv.memory.planning import plan_path, summary
from vmserv.memory.retrieval import MAX_VOTE_K
from vmserv.memory.visual_memory import VisualMemory
from vmserv.sim.scene import load_grey_image

__all__ = ["register"]


def _cmd_plan(args: argparse.Namespace) -> int:
    with VisualMemory.open(args.memory) as mem:
        names = []
        for role, given, file in (
            ("initial", args.initial_name, args.initial),
            ("desired", args.desired_name, args.desired),
        ):
            n = given or Path(file).name
            if not given and (n in mem.names or n in names):
                n = f"{role}:{n}"
            names.append(n)
        path = plan_path(
            mem,
            load_grey_image(Path(args.initial), "--initial"),
            load_grey_image(Path(args.desired), "--desired"),
            initial_name=names[0],
            desired_name=names[1],
            k=args.k,
            candidates=args.candidates,
        )
    out = path.save(args.out)
    print(summary(path))
    print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vmserv plan``."""
    p = subparsers.add_parser(
        "plan",
        help="plan the image path from an initial to a desired image",
        description="Locate both images in the memory, join them to its graph, run Dijkstra, "
        "and write the ImagePath (.npz) the controller reads.",
    )
    p.add_argument("memory", help="memory folder")
    p.add_argument("--initial", required=True, help="initial image file")
    p.add_argument("--desired", required=True, help="desired image file")
    p.add_argument("--out", required=True, help="ImagePath file to write (.npz)")
    p.add_argument("--initial-name", help="name of the initial image in the path (default: file)")
    p.add_argument("--desired-name", help="name of the desired image in the path (default: file)")
    p.add_argument(
        "--k", type=integer(1, MAX_VOTE_K), default=5, help="neighbours a descriptor votes for"
    )
    p.add_argument("--candidates", type=integer(1), default=16, help="top images verified robustly")
    p.set_defaults(func=_cmd_plan)
