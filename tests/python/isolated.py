"""Running code in a fresh interpreter, so that a crash or a hang fails one test instead of
killing the suite: the child's exit status, output and a timeout are checked by the caller."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def run_python(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``code`` (dedented) with this interpreter, ``tests/python`` on its path.

    A child that runs longer than ``timeout`` seconds is killed and the test fails, naming the
    hang; a child killed by a signal fails the test naming the signal.
    """
    paths = [str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    try:
        res = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(code)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            cwd=HERE,
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the child did not end within {timeout} s (a hang):\n{exc.stderr or ''}")
    if res.returncode < 0:
        name = signal.Signals(-res.returncode).name
        pytest.fail(f"the child was killed by {name}:\n{res.stdout}\n{res.stderr}")
    return res


def run_ok(code: str, timeout: float = 120.0) -> str:
    """Run ``code`` in a child (see :func:`run_python`) that must exit 0; its stdout."""
    res = run_python(code, timeout)
    assert res.returncode == 0, f"exit status {res.returncode}:\n{res.stdout}\n{res.stderr}"
    return res.stdout
