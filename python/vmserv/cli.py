"""The ``vmserv`` command line: ``vmserv COMMAND --help`` for each command.

Each command lives in the module of its concept; that module has ``register(subparsers)``, which
adds its sub-parser and sets ``func`` (called with the parsed arguments, returns the exit code).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute commands, in the order of ``vmserv --help``.
COMMAND_MODULES: list[str] = [
    "vmserv.sim.scene",
    "vmserv.memory.visual_memory",
    "vmserv.memory.planning",
    "vmserv.control.servo",
    "vmserv.experiments.demo",
    "vmserv.experiments.reproduce",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vmserv", description="Robot motion control from a visual memory."
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        import vmserv

        print(vmserv.__version__)
        return 0
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"vmserv {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
