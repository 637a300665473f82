"""The ``vmserv`` command line: ``vmserv COMMAND --help`` for each command.

The top of the package: the only place that knows argparse. One module an area of commands
(``scene``, ``memory``, ``match``, ``plan``, ``servo``, ``demo``, ``reproduce``), each with
``register(subparsers)``, which adds its sub-parser and sets ``func`` (called with the parsed
arguments, returns the exit code). Choices that name a kind (``--robot``, ``--descriptor``) come
from the registries of the areas below, never from lists written here.

Output: results (tables, JSON, the files written) on stdout; messages through :mod:`logging` to
stderr, at INFO by default, DEBUG with ``--verbose``, warnings only with ``--quiet``; progress
bars only when stderr is a terminal (see :mod:`vmserv.progress`). Exit codes: 0 success, 1 a
command's negative outcome (not located, not converged), 2 bad input or a file that cannot be
read or written (one line names it), 3 an unexpected error, 130 interrupted. Errors are one
line on stderr; ``vmserv --debug COMMAND`` lets them through with their traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import sqlite3
import sys

from vmserv.cli.arguments import Parser

__all__ = ["COMMAND_MODULES", "build_parser", "describe_error", "main"]

_log = logging.getLogger("vmserv")

# Modules that contribute commands, in the order of ``vmserv --help``.
COMMAND_MODULES: list[str] = [
    "vmserv.cli.scene",
    "vmserv.cli.memory",
    "vmserv.cli.match",
    "vmserv.cli.plan",
    "vmserv.cli.servo",
    "vmserv.cli.teach",
    "vmserv.cli.demo",
    "vmserv.cli.reproduce",
    "vmserv.cli.ros",
]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vmserv", description="Robot motion control from a visual memory.")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    parser.add_argument(
        "--debug", action="store_true", help="let errors through with their traceback"
    )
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


def describe_error(exc: BaseException) -> tuple[str, int]:
    """(one-line message, exit code) of an error that ends a command."""
    if isinstance(exc, OSError) and exc.strerror:
        reason = "no space left on device" if exc.errno == errno.ENOSPC else exc.strerror
        return (f"{exc.filename}: {reason}" if exc.filename else reason), 2
    if isinstance(exc, (ValueError, OSError)):
        return str(exc), 2
    if isinstance(exc, sqlite3.Error):
        return f"SQLite error: {exc}", 2
    if isinstance(exc, MemoryError):
        return f"not enough memory ({exc or 'an allocation failed'})", 2
    return f"unexpected {type(exc).__name__}: {exc} (vmserv --debug shows the traceback)", 3


def _command_name(args: argparse.Namespace) -> str:
    words = [args.command] + [
        getattr(args, k)
        for k in ("memory_command", "scene_command", "ros_command")
        if getattr(args, k, None)
    ]
    return "vmserv " + " ".join(words)


def main(argv: list[str] | None = None) -> int:
    """Run ``vmserv ARGS``; return the exit status (see the module's description)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # ROS's own arguments, passed to rclpy as they are
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version of a sub-parser, or a usage error
        return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 2
    if ros_args and args.command != "ros":
        _log.error("vmserv: error: --ros-args is for the vmserv ros commands")
        return 2
    args.ros_args = ros_args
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
    except KeyboardInterrupt:
        if args.debug:
            raise
        _log.error("%s: interrupted", _command_name(args))
        return 130
    except Exception as exc:
        if args.debug:
            raise
        text, code = describe_error(exc)
        _log.error("%s: error: %s", _command_name(args), " ".join(text.split()))
        return code


if __name__ == "__main__":
    sys.exit(main())
