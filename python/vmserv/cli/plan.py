"""``vmserv plan``: the image path from an initial to a desired image through a memory."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from vmserv.memory.planning import plan_path, summary
from vmserv.memory.visual_memory import VisualMemory

__all__ = ["register"]


def _read(path: str) -> np.ndarray:
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path}")
    return img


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
            _read(args.initial),
            _read(args.desired),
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
    p.add_argument("--k", type=int, default=5, help="neighbours a descriptor votes for")
    p.add_argument("--candidates", type=int, default=16, help="top images verified robustly")
    p.set_defaults(func=_cmd_plan)
