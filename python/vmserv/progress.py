"""Progress of long loops: a bar on a terminal, a few log lines otherwise.

On a terminal (stderr is a TTY) a :mod:`tqdm` bar shows the progress. When stderr goes to a file
or a pipe, a bar would write a line at every refresh (thousands of carriage returns in a log);
instead the progress is logged at INFO level: when a quarter, a half and three quarters are done,
and a summary at the end (count, time, the last status). Nothing is shown when ``enabled`` is
false or when the logger does not show INFO (``vmserv --quiet``).

This module is at the base of the package, beside ``_core``: it imports no other area.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

__all__ = ["Progress", "track"]

T = TypeVar("T")


class Progress:
    """A progress report over ``total`` items, used as a context manager.

    Parameters
    ----------
    total : int
        Items expected (0 when unknown).
    desc : str
        What is counted (``"features"``, ``"servo"``).
    unit : str
        Unit of an item, for the messages.
    enabled : bool
        False: report nothing.
    logger : logging.Logger, optional
        Where the lines go when stderr is not a terminal (default: this module's logger).
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str = "",
        *,
        enabled: bool = True,
        logger: logging.Logger | None = None,
    ) -> None:
        self.total = max(int(total), 0)
        self.desc = desc
        self.unit = unit
        self.count = 0
        self.postfix = ""
        self._log = logger or logging.getLogger(__name__)
        self._t0 = time.perf_counter()
        self._next_quarter = 1
        self._bar: Any = None
        self._closed = False
        self._active = enabled and self._log.isEnabledFor(logging.INFO)
        if self._active and _stderr_is_a_terminal():
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total or None, desc=desc, unit=unit or "it", leave=False, file=sys.stderr
            )

    def update(self, n: int = 1) -> None:
        """``n`` more items done."""
        self.count += n
        if self._bar is not None:
            self._bar.update(n)
        elif self._active and self.total:
            while self._next_quarter < 4 and self.count * 4 >= self._next_quarter * self.total:
                self._log.info("%s: %d/%d %s", self.desc, self.count, self.total, self.unit)
                self._next_quarter += 1

    def set_postfix_str(self, text: str) -> None:
        """The current status, shown beside the bar (and in the closing line)."""
        self.postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        """Remove the bar, or log the summary line."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self._active:
            seconds = time.perf_counter() - self._t0
            extra = f" ({self.postfix})" if self.postfix else ""
            self._log.info(
                "%s: %d %s in %.1f s%s", self.desc, self.count, self.unit, seconds, extra
            )

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def track(
    items: Iterable[T],
    total: int | None = None,
    desc: str = "",
    unit: str = "",
    *,
    enabled: bool = True,
    logger: logging.Logger | None = None,
) -> Iterator[T]:
    """Iterate over ``items`` with a :class:`Progress` report (``total`` defaults to len)."""
    if total is None:
        total = len(items) if hasattr(items, "__len__") else 0  # type: ignore[arg-type]
    with Progress(total, desc, unit, enabled=enabled, logger=logger) as bar:
        for item in items:
            yield item
            bar.update(1)


def _stderr_is_a_terminal() -> bool:
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())
