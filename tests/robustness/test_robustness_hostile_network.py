"""Hostile neighbours on the network (issue 16): what ``./activate`` installs keeps the sockets
on loopback and leaves no shared memory for other users to read.

Checked on the socket table (``/proc/net/udp``, the table ``ss -uanp`` prints) of a running
beam node, and on the ``/dev/shm`` files its process maps or holds open.
"""

from __future__ import annotations

import os
import socket
import stat
import struct
from pathlib import Path

import pytest
from geometry_msgs.msg import Vector3Stamped
from robustness_graph import TIP, Timed
from test_robustness_security import activated

ROOT = Path(__file__).resolve().parents[2]
PROFILE = ROOT / "ros_ws" / "src" / "acld_bringup" / "config" / "fastdds_localhost.xml"


def udp_table() -> dict[int, tuple[str, int]]:
    """Socket inode -> (local IPv4 address, port) of every UDP socket of the host."""
    table = {}
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        address, port = fields[1].split(":")
        table[int(fields[9])] = (socket.inet_ntoa(struct.pack("<I", int(address, 16))), int(port, 16))
    return table


def udp6_inodes() -> set[int]:
    path = Path("/proc/net/udp6")
    if not path.exists():
        return set()
    return {int(line.split()[9]) for line in path.read_text().splitlines()[1:]}


def process_tree(root: int) -> list[int]:
    """``root`` and its descendants (``ros2 run`` starts the node in a process group of its own)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    tree, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, parent in parents.items() if parent in frontier]
        tree += frontier
    return tree


def open_files(pid: int) -> list[str]:
    targets = []
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            targets.append(os.readlink(fd))
        except OSError:
            continue
    try:
        targets += [
            line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text().splitlines() if "/" in line
        ]
    except OSError:
        pass
    return targets


def sockets_of(pids: list[int]) -> tuple[list[tuple[str, int]], int]:
    """UDP (IPv4) sockets of ``pids`` and the number of their UDP IPv6 sockets."""
    inodes = {
        int(target[len("socket:[") : -1])
        for pid in pids
        for target in open_files(pid)
        if target.startswith("socket:[")
    }
    table = udp_table()
    return sorted(table[i] for i in inodes if i in table), len(inodes & udp6_inodes())


def test_activate_installs_the_profile_unless_the_user_chose_otherwise():
    unset = {"ROS_AUTOMATIC_DISCOVERY_RANGE": None, "FASTRTPS_DEFAULT_PROFILES_FILE": None}
    assert activated(unset, "FASTRTPS_DEFAULT_PROFILES_FILE") == str(PROFILE)
    assert activated(unset, "ROS_AUTOMATIC_DISCOVERY_RANGE") == "SYSTEM_DEFAULT"
    localhost = {**unset, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert activated(localhost, "FASTRTPS_DEFAULT_PROFILES_FILE") == str(PROFILE)
    subnet = {**unset, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert activated(subnet, "FASTRTPS_DEFAULT_PROFILES_FILE") == "<unset>"
    assert activated(subnet, "ROS_AUTOMATIC_DISCOVERY_RANGE") == "SUBNET"
    own = {**unset, "FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/own-profile.xml"}
    assert activated(own, "FASTRTPS_DEFAULT_PROFILES_FILE") == "/etc/own-profile.xml"
    assert activated(own, "ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_with_the_installed_profile_every_socket_is_on_loopback_and_no_segment_is_readable(launch, ros):
    unset = {"ROS_AUTOMATIC_DISCOVERY_RANGE": None, "FASTRTPS_DEFAULT_PROFILES_FILE": None}
    env = {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": activated(unset, "ROS_AUTOMATIC_DISCOVERY_RANGE"),
        "FASTRTPS_DEFAULT_PROFILES_FILE": activated(unset, "FASTRTPS_DEFAULT_PROFILES_FILE"),
    }
    tips = Timed(ros, Vector3Stamped, TIP)
    args = ["ros2", "run", "acld_plant", "beam", "--ros-args", "-p", "clock:=realtime"]
    beam = launch(args, name="beam", env=env)
    # The beam talks to the probe (whose own participant is in LOCALHOST mode) over loopback.
    assert ros.spin_until(lambda: len(tips) >= 20, 60.0), launch.logs()
    pids = process_tree(beam.pid)
    sockets, udp6 = sockets_of(pids)
    assert sockets, f"no UDP socket found for {pids}"
    assert all(address == "127.0.0.1" for address, _ in sockets), sockets
    assert udp6 == 0
    segments = sorted({t for pid in pids for t in open_files(pid) if "/dev/shm/fastrtps" in t})
    readable = [
        s for s in segments if os.path.exists(s) and os.stat(s).st_mode & (stat.S_IRGRP | stat.S_IROTH)
    ]
    assert readable == [], readable
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_without_the_profile_localhost_mode_listens_on_every_interface(launch, ros):
    """Positive control of the socket table: rmw_fastrtps's own LOCALHOST mode binds 0.0.0.0
    and maps shared memory readable by others, which is why the profile exists."""
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTRTPS_DEFAULT_PROFILES_FILE": ""}
    tips = Timed(ros, Vector3Stamped, TIP)
    args = ["ros2", "run", "acld_plant", "beam", "--ros-args", "-p", "clock:=realtime"]
    beam = launch(args, name="beam", env=env)
    assert ros.spin_until(lambda: len(tips) >= 20, 60.0), launch.logs()
    pids = process_tree(beam.pid)
    sockets, _ = sockets_of(pids)
    assert any(address == "0.0.0.0" for address, _ in sockets), sockets
    segments = {t for pid in pids for t in open_files(pid) if "/dev/shm/fastrtps" in t}
    assert any(os.path.exists(s) and os.stat(s).st_mode & stat.S_IROTH for s in segments), segments
