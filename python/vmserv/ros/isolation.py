"""DDS traffic kept on one machine: a network namespace with only the loopback interface.

ROS 2's discovery sends multicast, and a Fast DDS participant binds a socket on the machine's
outside address even with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. The project's own runs
(the tests, the benchmarks, ``vmserv ros demo``) therefore start their nodes inside a network
namespace of their own, where loopback is the only interface: :func:`isolated_command` wraps a
command so that it runs in a new one (``unshare --net``, which needs root or user namespaces),
brings ``lo`` up, checks that no other interface exists and sets ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` as a second guard. Every process the command starts
inherits the namespace, so nodes started by it see each other and nothing else.

``python -m vmserv.ros.isolation [--domain N] -- COMMAND...`` is that wrapper's inner half.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import socket
import struct
import subprocess
import sys

__all__ = [
    "isolated_command",
    "isolation_problem",
    "network_interfaces",
    "require_private_network",
]

#: ioctl requests of <linux/sockios.h> and IFF_UP of <net/if.h>
_SIOCGIFFLAGS, _SIOCSIFFLAGS, _IFF_UP = 0x8913, 0x8914, 0x1


def network_interfaces() -> list[str]:
    """The network interfaces of this process's network namespace (asked of the kernel:
    /sys/class/net shows the namespace sysfs was mounted in)."""
    return sorted(name for _, name in socket.if_nameindex())


def _loopback_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        req = struct.pack("16sH14x", b"lo", 0)
        flags = struct.unpack("16sH14x", fcntl.ioctl(s, _SIOCGIFFLAGS, req))[1]
        fcntl.ioctl(s, _SIOCSIFFLAGS, struct.pack("16sH14x", b"lo", flags | _IFF_UP))


def require_private_network() -> None:
    """``RuntimeError`` unless loopback is this process's only network interface."""
    found = network_interfaces()
    if found != ["lo"]:
        raise RuntimeError(
            f"ROS 2 runs here only in a private network namespace (interfaces seen: {found}); "
            "start it through vmserv.ros.isolation.isolated_command"
        )


def isolation_problem() -> str | None:
    """None when :func:`isolated_command` can run here, else why not."""
    if shutil.which("unshare") is None:
        return "the unshare command (util-linux) is missing"
    try:
        res = subprocess.run(isolated_command(["true"]), capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"a network namespace cannot be made: {exc}"
    if res.returncode != 0:
        return f"a network namespace cannot be made: {res.stderr.strip() or res.returncode}"
    return None


def isolated_command(argv: list[str], domain_id: int | None = None) -> list[str]:
    """``argv`` run in a new network namespace with only loopback (see the module)."""
    inner = [sys.executable, "-m", "vmserv.ros.isolation"]
    if domain_id is not None:
        inner += ["--domain", str(int(domain_id))]
    return ["unshare", "--net", "--", *inner, "--", *argv]


def _main(args: list[str]) -> int:
    domain = None
    if args[:1] == ["--domain"]:
        domain, args = args[1], args[2:]
    if args[:1] != ["--"] or len(args) < 2:
        print("usage: python -m vmserv.ros.isolation [--domain N] -- COMMAND...", file=sys.stderr)
        return 2
    _loopback_up()
    require_private_network()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if domain is not None:
        os.environ["ROS_DOMAIN_ID"] = domain
    os.execvp(args[1], args[1:])
    return 127  # pragma: no cover - execvp does not return


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
