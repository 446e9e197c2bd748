"""Two network namespaces joined by a veth pair: two "hosts" for network-fault tests.

    from support_netns import NetnsUnavailableError, veth_pair

    with veth_pair() as net:                       # or the ``netns_pair`` fixture of a test module
        listener = launch(net.a.command(["python", "peer.py"]), env=net.a.ros_env())
        ...
        net.link_down()                            # both ends down: the hosts cannot talk
        net.link_up()                              # both ends up again, routes restored

Each namespace holds a loopback interface and one end of the veth pair, with an address of a
private /30 (10.231.0.1 and 10.231.0.2 by default); the pair is created directly inside the two
namespaces, so nothing is added to, or routed through, the caller's network namespace. On exit,
every process still running in the namespaces is killed and both namespaces are deleted (which
deletes the veth pair), even when the body raised.

Needs root and a working ``ip netns``; otherwise :class:`NetnsUnavailableError` says why, and
tests turn it into a skip with that message.
"""

from __future__ import annotations

import ipaddress
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

#: Multicast range routed over the veth, so DDS's multicast discovery has a way out.
MULTICAST_ROUTE = "224.0.0.0/4"


class NetnsError(RuntimeError):
    """An ``ip`` command failed while setting up or changing the namespaces."""


class NetnsUnavailableError(NetnsError):
    """Network namespaces cannot be used here (not root, no ``ip``, or ``ip netns`` refused)."""


def _ip(args: Sequence[str], check: bool = True, timeout_s: float = 10.0) -> subprocess.CompletedProcess:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=timeout_s)
    if check and result.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)} failed ({result.returncode}): {result.stderr.strip()}")
    return result


def check_available() -> None:
    """Raise :class:`NetnsUnavailableError` with the reason when namespaces cannot be made here."""
    if os.geteuid() != 0:
        raise NetnsUnavailableError("network-namespace tests need root (ip netns add); running as a user")
    if shutil.which("ip") is None:
        raise NetnsUnavailableError("network-namespace tests need the 'ip' command (iproute2)")


@dataclass(frozen=True)
class Namespace:
    """One side of the pair: namespace name, veth interface, its address and the peer's."""

    name: str
    interface: str
    address: str
    peer_address: str
    prefix_length: int

    def command(self, args: Sequence[str]) -> list[str]:
        """``args`` run inside this namespace (``ip netns exec NAME ...``)."""
        return ["ip", "netns", "exec", self.name, *[str(a) for a in args]]

    def run(
        self, args: Sequence[str], timeout_s: float = 30.0, check: bool = True
    ) -> subprocess.CompletedProcess:
        """Run ``args`` inside this namespace to completion; NetnsError if it fails and ``check``."""
        result = subprocess.run(self.command(args), capture_output=True, text=True, timeout=timeout_s)
        if check and result.returncode != 0:
            raise NetnsError(f"{args} in {self.name} failed ({result.returncode}): {result.stderr.strip()}")
        return result

    def ros_env(self, extra: Mapping[str, str] | None = None) -> dict[str, str | None]:
        """Environment for a ROS process of this side that must discover the other side.

        Discovery is opened to the subnet, the peer is named as a static peer (unicast
        discovery does not depend on multicast), and Fast DDS is restricted to UDPv4, so every
        byte crosses the veth as it would between two machines (Fast DDS moves data through
        shared memory between participants it takes to be on one host, and both namespaces
        share this host's ``/dev/shm``). The loopback-only profile that ``./activate`` installs
        is removed (None), or no byte would leave the namespace's loopback.
        """
        env: dict[str, str | None] = {
            "FASTRTPS_DEFAULT_PROFILES_FILE": None,
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "ROS_STATIC_PEERS": self.peer_address,
            "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
        }
        env.update(extra or {})
        return env

    def pids(self) -> list[int]:
        result = _ip(["netns", "pids", self.name], check=False)
        return [int(p) for p in result.stdout.split() if p.isdigit()]


class VethPair:
    """Two namespaces ``a`` and ``b`` joined by a veth pair; see :func:`veth_pair`."""

    def __init__(self, a: Namespace, b: Namespace):
        self.a = a
        self.b = b

    @property
    def sides(self) -> tuple[Namespace, Namespace]:
        return (self.a, self.b)

    def link_down(self) -> None:
        """Take both ends of the veth down: no packet crosses until :meth:`link_up`."""
        for side in self.sides:
            _ip(["-n", side.name, "link", "set", side.interface, "down"])

    def link_up(self) -> None:
        """Bring both ends up and restore the multicast route (the kernel drops it on down)."""
        for side in self.sides:
            _ip(["-n", side.name, "link", "set", side.interface, "up"])
        for side in self.sides:
            _ip(["-n", side.name, "route", "replace", MULTICAST_ROUTE, "dev", side.interface])

    def link_is_up(self) -> bool:
        for side in self.sides:
            result = _ip(["-n", side.name, "-o", "link", "show", side.interface])
            if "state UP" not in result.stdout and "LOWER_UP" not in result.stdout:
                return False
        return True


def _delete(name: str) -> None:
    """Kill what still runs in namespace ``name`` (started by this test), then delete it."""
    for pid in _ip(["netns", "pids", name], check=False).stdout.split():
        if pid.isdigit():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
    for _ in range(20):  # bounded: a namespace whose processes are still exiting can stay busy
        if _ip(["netns", "delete", name], check=False).returncode == 0:
            return
        if name not in _ip(["netns", "list"], check=False).stdout.split():
            return
        time.sleep(0.1)


@contextmanager
def veth_pair(tag: str | None = None, subnet: str = "10.231.0.0/30") -> Iterator[VethPair]:
    """Create namespaces ``acld-<tag>-a`` and ``acld-<tag>-b`` joined by a veth pair.

    Parameters
    ----------
    tag
        Distinguishes concurrent users; default: this process's id.
    subnet
        The private IPv4 network of the link; its first two host addresses go to ``a`` and ``b``.

    Raises
    ------
    NetnsUnavailableError
        Not root, no ``ip``, or the kernel refused to create a namespace.
    NetnsError
        A later ``ip`` command failed (the namespaces are removed before it propagates).
    """
    check_available()
    try:
        network = ipaddress.ip_network(subnet)
    except ValueError as err:
        raise ValueError(f"subnet must be an IPv4 network like 10.231.0.0/30, got {subnet!r}") from err
    hosts = list(network.hosts())
    if len(hosts) < 2:
        raise ValueError(f"subnet {subnet!r} has fewer than two host addresses")
    tag = tag or str(os.getpid())
    names = (f"acld-{tag}-a", f"acld-{tag}-b")
    interfaces = ("acldv0", "acldv1")
    a = Namespace(names[0], interfaces[0], str(hosts[0]), str(hosts[1]), network.prefixlen)
    b = Namespace(names[1], interfaces[1], str(hosts[1]), str(hosts[0]), network.prefixlen)
    for name in names:  # leftovers of a run that was killed
        if name in _ip(["netns", "list"], check=False).stdout.split():
            _delete(name)
    created: list[str] = []
    try:
        for name in names:
            result = _ip(["netns", "add", name], check=False)
            if result.returncode != 0:
                raise NetnsUnavailableError(f"ip netns add {name} failed: {result.stderr.strip()}")
            created.append(name)
        # Created straight inside the namespaces: the caller's namespace never holds either end.
        _ip(
            [
                "link", "add", a.interface, "netns", a.name, "type", "veth",
                "peer", "name", b.interface, "netns", b.name,
            ]
        )  # fmt: skip
        for side in (a, b):
            _ip(["-n", side.name, "link", "set", "lo", "up"])
            _ip(
                [
                    "-n",
                    side.name,
                    "addr",
                    "add",
                    f"{side.address}/{side.prefix_length}",
                    "dev",
                    side.interface,
                ]
            )
            _ip(["-n", side.name, "link", "set", side.interface, "up"])
            _ip(["-n", side.name, "route", "replace", MULTICAST_ROUTE, "dev", side.interface])
        yield VethPair(a, b)
    finally:
        for name in reversed(created):
            _delete(name)
