"""Several nodes started as processes and stopped together once the servo has stopped.

There are no ROS launch wheels on PyPI; :func:`launch` is the little that ``vmserv ros demo``
and the benchmarks need: start each command, listen to the servo node's ``~/status``, and when
it reports ``stopped`` (or the time is up, or a process ends) send SIGINT to every process,
wait for them, and return their exit statuses with the statuses heard. It opens a ROS context,
so it runs inside a private network namespace (:mod:`vmserv.ros.isolation`):
``python -m vmserv.ros.launch SPEC.json`` writes the result beside the spec.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from vmserv.ros.isolation import require_private_network

__all__ = ["launch", "servo_argv", "sim_argv"]

#: the command line of vmserv in this interpreter
VMSERV = [sys.executable, "-m", "vmserv.cli"]


def servo_argv(
    memory: str | Path, desired: str | Path, robot: str = "camera", params: dict | None = None
) -> list[str]:
    """The command of ``vmserv ros servo`` with ROS parameters ``params`` (name -> value)."""
    argv = VMSERV + ["ros", "servo", "--memory", str(memory), "--desired-image", str(desired)]
    argv += ["--robot", robot]
    if params:
        argv += ["--ros-args"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    return argv


def sim_argv(scene: str, start: Any, robot: str = "camera", *options: str) -> list[str]:
    """The command of ``vmserv ros sim``; ``start`` (4, 4) written to the last digit, so that a
    lockstep run starts where the same run in one process does."""
    from vmserv.geometry.poses import format_pose

    pose = format_pose(start, digits=17)
    return VMSERV + ["ros", "sim", scene, "--robot", robot, "--start", pose, *options]


def launch(
    processes: dict[str, list[str]],
    status_topic: str = "/vmserv_servo/status",
    timeout_s: float = 600.0,
    log_dir: str | Path | None = None,
    linger_s: float = 0.5,
) -> dict[str, Any]:
    """Run ``processes`` (name -> argv) until the servo stops; see the module.

    Returns
    -------
    dict
        ``returncodes`` (name -> exit status), ``statuses`` (every status object heard, in
        order), ``ended_by`` (``"stopped"``, ``"timeout"`` or ``"exit NAME"``).
    """
    require_private_network()
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    logs = Path(log_dir) if log_dir is not None else None
    if logs is not None:
        logs.mkdir(parents=True, exist_ok=True)
    statuses: list[dict] = []
    rclpy.init()
    node = Node("vmserv_launch")
    node.create_subscription(
        String, status_topic, lambda m: statuses.append(json.loads(m.data)), 100
    )
    procs: dict[str, subprocess.Popen] = {}
    files = []
    ended_by = "timeout"
    try:
        for name, argv in processes.items():
            out = open(logs / f"{name}.log", "w") if logs is not None else subprocess.DEVNULL  # noqa: SIM115
            if logs is not None:
                files.append(out)
            procs[name] = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if statuses and statuses[-1].get("stopped"):
                ended_by = "stopped"
                break
            done = [n for n, p in procs.items() if p.poll() is not None]
            if done:
                ended_by = f"exit {done[0]}"
                break
        t_linger = time.monotonic() + linger_s
        while time.monotonic() < t_linger:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in procs.items():
            try:
                codes[name] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        for f in files:
            f.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return {"returncodes": codes, "statuses": statuses, "ended_by": ended_by}


def _main(spec_file: str) -> int:
    spec_path = Path(spec_file)
    spec = json.loads(spec_path.read_text())
    result = launch(
        spec["processes"],
        spec.get("status_topic", "/vmserv_servo/status"),
        float(spec.get("timeout_s", 600.0)),
        spec.get("log_dir"),
    )
    spec_path.with_suffix(".result.json").write_text(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(_main(sys.argv[1]))
