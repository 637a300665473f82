"""pybullet's own output sent to the log: the one import of pybullet, and a guard around its calls.

pybullet prints at C level on the process's standard output (``pybullet build time: ...`` when
it is imported, a ``b3Warning[...]: No inertial data for link ...`` for every URDF link without
inertia when a model is loaded), where Python's ``sys.stdout`` redirection does not reach: a
command that prints JSON would print those lines before it. :func:`pybullet_output_to_log`
points file descriptor 1 at a temporary file while pybullet works, then logs each distinct line
once (INFO, on stderr through the command line's logging); :data:`pb` is pybullet imported so.
The robots import pybullet from here only.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["pb", "pybullet_output_to_log"]

_log = logging.getLogger(__name__)
_lock = threading.Lock()
_logged: set[str] = set()


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)  # every C stream, stdout's buffer included
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush
        pass


@contextlib.contextmanager
def pybullet_output_to_log() -> Iterator[None]:
    """While the block runs, what is written to file descriptor 1 goes to the log instead
    (each distinct line once a process), so that standard output holds only what vmserv
    prints itself."""
    with _lock, tempfile.TemporaryFile() as capture:
        sys.stdout.flush()
        _flush_c_stdout()
        saved = os.dup(1)
        try:
            os.dup2(capture.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdout()
                os.dup2(saved, 1)
        finally:
            os.close(saved)
        capture.seek(0)
        text = capture.read().decode("utf-8", "replace")
    for line in text.splitlines():
        line = line.strip()
        if line and line not in _logged:
            _logged.add(line)
            _log.info("pybullet: %s", line)


with pybullet_output_to_log():
    import pybullet as pb
