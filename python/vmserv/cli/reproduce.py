"""``vmserv reproduce``: the experiments of Section IV."""

from __future__ import annotations

import argparse
from pathlib import Path

from vmserv.cli.arguments import integer
from vmserv.experiments.reproduce import (
    DEFAULT_SEEDS,
    MAX_STEPS,
    METHODS,
    rewrite_outputs,
    run_experiments,
    write_results_markdown,
)

__all__ = ["register"]


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if args.rewrite:
        res = rewrite_outputs(args.out)
        print(write_results_markdown(res))
        return 0
    seeds = tuple(args.seeds)
    methods = tuple(args.methods)
    max_steps = args.max_steps
    if args.quick:
        seeds = seeds[:1]
        max_steps = min(max_steps, 1500)
    res = run_experiments(
        args.out, seeds=seeds, methods=methods, progress=True, processes=args.processes,
        max_steps=max_steps,
    )  # fmt: skip
    print(write_results_markdown(res))
    print(f"wrote {Path(args.out) / 'results.md'} ({res['settings']['wall_time_s']:.0f} s)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="run the experiments of Section IV (all methods, plain and rotated b, f)",
        description=(
            "Run every method on the default scene and seeded random scenes, plain and with the "
            "path's images b and f rotated by 180 degrees; write results.json, results.md and "
            "Figures 5-8."
        ),
    )
    p.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    p.add_argument("--seeds", type=integer(0), nargs="*", default=list(DEFAULT_SEEDS),
                   help="seeds of the random scenes (default 1 2 3 4 5)")  # fmt: skip
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument(
        "--quick",
        action="store_true",
        help="the default scene and the first seed only, <= 1500 steps a run",
    )
    p.add_argument(
        "--rewrite",
        action="store_true",
        help="only rewrite results.md and the figures from OUT/results.json (no run)",
    )
    p.add_argument(
        "--processes", type=integer(1), default=None, help="worker processes (default 2)"
    )
    p.add_argument(
        "--max-steps", type=integer(1), default=MAX_STEPS, help="cap on the steps of a run"
    )
    p.set_defaults(func=_cmd_reproduce)
