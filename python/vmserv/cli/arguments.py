"""Argument types and the parser of the ``vmserv`` command line.

Every number an option takes is parsed by :func:`integer` or :func:`number`, which apply the
package's one range check (:func:`vmserv.schema.check_int`, :func:`vmserv.schema.check_number`),
so that ``--k -3`` is refused by argparse as ``argument --k: expected an integer >= 1, got -3``.
:class:`Parser` prints such an error as one line (the usage stays in ``--help``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

from vmserv.schema import check_int, check_number

__all__ = ["Parser", "integer", "number"]


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line: ``PROG: error: MESSAGE (see --help)``."""

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        sys.stderr.write(f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")
        raise SystemExit(2)


def integer(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[minimum, maximum]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        try:
            return check_int(value, "", minimum, maximum)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "integer"
    return parse


def number(
    minimum: float | None = None, maximum: float | None = None, *, above: bool = False
) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in range (``> minimum`` when ``above``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        try:
            return check_number(value, "", minimum, maximum, above=above)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "number"
    return parse
