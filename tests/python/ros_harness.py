"""The ROS 2 tests' harness: every process that opens a ROS context runs in a private network
namespace with only loopback (``vmserv.ros.isolation``), with a ROS_DOMAIN_ID of its test's own.

A test asks :func:`run_scenario` for a scenario of ``ros_scenarios.py``: that script is started
inside a new namespace, starts the nodes as processes (they inherit the namespace), talks to
them through a probe node of its own, and prints what it saw as one JSON line; the test asserts
on it. There is no other way for a test to open a ROS context: ``ros_scenarios.py`` refuses to
run outside a private namespace. Without the ``ros`` extra or without the rights to make a
namespace, the tests skip, saying why.
"""

from __future__ import annotations

import functools
import itertools
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _domain_ids() -> itertools.count:
    """The domain ids of this process's scenarios: distinct within a run, between the workers of
    a run under pytest-xdist (worker k of n takes every n-th id from k), and between two runs at
    once on one machine (a block of 10 ids a run, by its pid or its xdist run id). The network
    namespaces do not separate /dev/shm, where Fast DDS keeps its shared-memory transport:
    distinct ids keep two scenarios apart whatever transport it uses."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")  # "gw0", "gw1", ... under pytest -n N
    if worker is None:
        return itertools.count(1 + (os.getpid() % 20) * 10)
    run = int(os.environ.get("PYTEST_XDIST_TESTRUNUID", "0"), 16) % 20
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    return itertools.count(1 + run * 10 + int(worker[2:]), workers)


_DOMAINS = _domain_ids()


@functools.cache
def _missing() -> str | None:
    try:
        import rclpy  # noqa: F401  (imported, not initialised: no context is opened here)
    except ImportError as exc:
        return f"the ros extra is not installed ({exc})"
    from vmserv.ros.isolation import isolation_problem

    problem = isolation_problem()
    return f"no private network namespace can be made here: {problem}" if problem else None


def require_ros() -> None:
    """Skip the test, saying why, when ROS 2 or a private namespace is not to be had."""
    missing = _missing()
    if missing is not None:
        pytest.skip(missing)


def run_scenario(name: str, timeout: float = 240.0, **args) -> dict:
    """Run scenario ``name`` of ros_scenarios.py with ``args`` in a private namespace; its
    JSON result."""
    require_ros()
    from vmserv.ros.isolation import isolated_command

    domain = next(_DOMAINS) % 230
    script = [sys.executable, str(HERE / "ros_scenarios.py"), name, json.dumps(args)]
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    # a session of its own: the scenario and every node it started end with it, whatever happens
    proc = subprocess.Popen(
        isolated_command(script, domain),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=HERE,
        env=env,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        pytest.fail(f"scenario {name} did not end within {timeout} s:\n{err[-4000:]}")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # any node left behind
        except ProcessLookupError:
            pass
    assert proc.returncode == 0, f"scenario {name} failed ({proc.returncode}):\n{err[-4000:]}"
    lines = out.strip().splitlines()
    assert lines, f"scenario {name} printed nothing:\n{err[-4000:]}"
    return json.loads(lines[-1])
