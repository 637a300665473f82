"""The ``vmserv`` command line: ``vmserv COMMAND --help`` for each command.

The top of the package: the only place that knows argparse. One module an area of commands
(``scene``, ``memory``, ``plan``, ``servo``, ``demo``, ``reproduce``), each with
``register(subparsers)``, which adds its sub-parser and sets ``func`` (called with the parsed
arguments, returns the exit code). Choices that name a kind (``--robot``, ``--descriptor``) come
from the registries of the areas below, never from lists written here.

Output: results (tables, JSON, the files written) on stdout; messages through :mod:`logging` to
stderr, at INFO by default, DEBUG with ``--verbose``, warnings only with ``--quiet``; progress
bars only when stderr is a terminal (see :mod:`vmserv.progress`). Exit codes: 0 success, 1 a
command's negative outcome (not located, not converged), 2 bad input (the message names it).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

_log = logging.getLogger("vmserv")

# Modules that contribute commands, in the order of ``vmserv --help``.
COMMAND_MODULES: list[str] = [
    "vmserv.cli.scene",
    "vmserv.cli.memory",
    "vmserv.cli.plan",
    "vmserv.cli.servo",
    "vmserv.cli.demo",
    "vmserv.cli.reproduce",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vmserv", description="Robot motion control from a visual memory."
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    noise = parser.add_mutually_exclusive_group()
    noise.add_argument(
        "-v", "--verbose", dest="log_verbose", action="store_true", help="debug messages too"
    )
    noise.add_argument(
        "-q",
        "--quiet",
        dest="log_quiet",
        action="store_true",
        help="warnings and errors only (no progress)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


class _StderrHandler(logging.StreamHandler):
    """A handler that writes to the current ``sys.stderr`` (which tests may replace)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self):  # noqa: D401 - the handler's stream
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:  # the base class sets it; sys.stderr is used instead
        pass


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """Messages of the ``vmserv`` loggers to stderr: INFO, DEBUG (verbose) or WARNING (quiet)."""
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    if not any(isinstance(h, _StderrHandler) for h in _log.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        _log.addHandler(handler)
    _log.setLevel(level)
    _log.propagate = False


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_verbose, args.log_quiet)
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
        _log.error("vmserv %s: error: %s", args.command, exc)
        return 2


if __name__ == "__main__":
    sys.exit(main())
