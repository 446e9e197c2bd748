"""Network faults between two "hosts": network namespaces joined by a veth pair (issue 7, item 7).

The namespaces and the link are created by ``support_netns.veth_pair`` for each test and
deleted afterwards; all traffic stays inside them. The tests need root; elsewhere they are
skipped with the reason.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from support import wait_for
from support_netns import NetnsError, NetnsUnavailableError, veth_pair

PEER = str(Path(__file__).resolve().parent / "netns_peer.py")
TALKER_RATE_HZ = 50.0
HISTORY_DEPTH = 10  # SIGNAL_QOS keep-last depth: at most this many samples are re-sent after an outage

# Smallest frame one Vector3Stamped sample can cross the veth in: Ethernet 14 + IPv4 20 + UDP 8
# + RTPS header 20 + CDR payload 44 (encapsulation 4, stamp 8, empty frame_id 5 padded to 8,
# three doubles 24). A DATA submessage header comes on top, so this is a lower bound.
MIN_FRAME_BYTES = 14 + 20 + 8 + 20 + 44


def received(process) -> list[int]:
    return [int(line.split()[1]) for line in process.output().splitlines() if line.startswith("recv ")]


def sent(process) -> int:
    """The talker's last published sequence number (0 before the first)."""
    lines = [line for line in process.output().splitlines() if line.startswith("sent ")]
    return int(lines[-1].split()[1]) if lines else 0


def rx_bytes(namespace) -> int:
    out = namespace.run(["cat", f"/sys/class/net/{namespace.interface}/statistics/rx_bytes"]).stdout
    return int(out.strip())


def test_veth_pair_connects_two_namespaces_and_is_removed_afterwards():
    try:
        with veth_pair(tag=f"selftest{os.getpid()}") as net:
            names = (net.a.name, net.b.name)
            listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
            assert all(name in listed for name in names)
            # Each side sees only its loopback and its end of the pair, with its /30 address.
            links = net.a.run(["ip", "-o", "link", "show"]).stdout
            assert len(links.strip().splitlines()) == 2
            assert (
                f"inet {net.a.address}/30" in net.a.run(["ip", "-o", "addr", "show", net.a.interface]).stdout
            )
            assert net.link_is_up()
            net.link_down()
            assert not net.link_is_up()
            net.link_up()
            assert wait_for(net.link_is_up, timeout_s=5.0)
            raise KeyError("leave the block with an error")
    except NetnsUnavailableError as err:
        pytest.skip(f"network namespaces unavailable: {err}")
    except KeyError:
        pass
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(name in listed for name in names)


def test_bad_subnet_is_refused_before_anything_is_created():
    with pytest.raises(ValueError, match="fewer than two host addresses"):
        with veth_pair(tag=f"badnet{os.getpid()}", subnet="10.231.0.0/32"):
            pass
    with pytest.raises(ValueError, match="subnet"):
        with veth_pair(tag=f"badnet{os.getpid()}", subnet="not-a-network"):
            pass


def test_ip_failure_is_reported_with_the_command():
    try:
        with veth_pair(tag=f"ipfail{os.getpid()}") as net:
            with pytest.raises(NetnsError, match="no-such-interface"):
                net.a.run(["ip", "link", "set", "no-such-interface", "up"])
    except NetnsUnavailableError as err:
        pytest.skip(f"network namespaces unavailable: {err}")


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_dds_traffic_stops_when_the_link_goes_down_and_resumes_when_it_comes_back(netns_pair, launch):
    net = netns_pair
    listener = launch(
        net.b.command([sys.executable, PEER, "listener", "--lifetime", "150"]),
        name="listener",
        env=net.b.ros_env(),
    )
    talker = launch(
        net.a.command([sys.executable, PEER, "talker", "--rate", str(TALKER_RATE_HZ), "--lifetime", "150"]),
        name="talker",
        env=net.a.ros_env(),
    )
    # Discovery across the veth (the default LOCALHOST range would never find the peer).
    assert wait_for(lambda: len(received(listener)) >= 20, timeout_s=60.0), launch.logs()
    before = received(listener)
    # Every sample came through the veth: its receive counter holds at least their bytes.
    assert rx_bytes(net.b) >= len(before) * MIN_FRAME_BYTES

    net.link_down()
    down_at = sent(talker)
    # Samples already in the listener's socket buffer may still be printed: let 50 more be
    # published (1 s at the talker's rate) before counting.
    assert wait_for(lambda: sent(talker) >= down_at + 50, timeout_s=60.0), launch.logs()
    during_start = len(received(listener))
    rx_while_down = rx_bytes(net.b)
    assert wait_for(lambda: sent(talker) >= down_at + 200, timeout_s=60.0), launch.logs()
    during_end = len(received(listener))
    assert during_end == during_start, "samples crossed a link that was down"
    assert rx_bytes(net.b) == rx_while_down

    net.link_up()
    # More than the history depth must arrive: the retained backlog alone is at most 10.
    assert wait_for(lambda: len(received(listener)) > during_end + 2 * HISTORY_DEPTH, timeout_s=60.0), (
        launch.logs()
    )
    after = received(listener)[during_end:]
    # In order, without duplicates, and reaching past the samples lost in the outage.
    assert after == sorted(set(after))
    assert max(after) > max(before) + HISTORY_DEPTH


# --- the beam and the controller on two hosts -----------------------------------------------

WATCHDOG_S = 0.2
CONTROLLER = ["ros2", "run", "acld_controller", "hinf"]


def watched(process) -> list[tuple[str, str]]:
    """(kind, value) of every line of the watcher: ("applied", volts) or ("watchdog", True/False)."""
    lines = []
    for line in process.output().splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "applied":
            lines.append(("applied", parts[2]))
        elif len(parts) == 2 and parts[0] == "watchdog":
            lines.append(("watchdog", parts[1]))
    return lines


def controlled(lines: list[tuple[str, str]], since: int) -> bool:
    """After line ``since``: the beam reports its watchdog clear and applies non-zero voltages."""
    tail = lines[since:]
    applied = [float(v) for kind, v in tail if kind == "applied"]
    clear = any(kind == "watchdog" and v == "False" for kind, v in tail)
    return clear and len(applied) >= 20 and all(v != 0.0 for v in applied[-20:])


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_beam_goes_safe_when_the_link_to_the_controller_fails_and_control_resumes(netns_pair, launch):
    net = netns_pair
    lifetime = ["--lifetime", "350"]
    beam = launch(
        net.a.command(
            [
                "ros2", "run", "acld_plant", "beam", "--ros-args",
                "-p", "clock:=realtime", "-p", f"watchdog_timeout_s:={WATCHDOG_S}",
            ]
        ),
        name="beam",
        env=net.a.ros_env(),
    )  # fmt: skip
    watcher = launch(
        net.a.command([sys.executable, PEER, "watch", *lifetime]), name="watch", env=net.a.ros_env()
    )
    controller = launch(net.b.command(CONTROLLER), name="controller", env=net.b.ros_env())

    # Control across the veth: the watchdog clear and the controller's voltages applied.
    assert wait_for(lambda: controlled(watched(watcher), 0), timeout_s=240.0), launch.logs()

    net.link_down()
    down_at = len(watched(watcher))

    def tripped() -> int | None:
        lines = watched(watcher)
        for index in range(down_at, len(lines)):
            if lines[index] == ("watchdog", "True"):
                return index
        return None

    # The beam's own host still runs: it reports the watchdog and applies exactly 0 V.
    tripped_at = wait_for(tripped, timeout_s=15.0)
    assert tripped_at, launch.logs()

    def applied_since_trip() -> int:
        return sum(1 for kind, _ in watched(watcher)[tripped_at:] if kind == "applied")

    # Skip a few samples: one published just before the trip may be printed after its report.
    assert wait_for(lambda: applied_since_trip() >= 110, timeout_s=60.0), "the beam stopped publishing"
    lines = watched(watcher)
    up_at = len(lines)
    safe = [float(v) for kind, v in lines[tripped_at:up_at] if kind == "applied"][10:]
    assert len(safe) >= 100, "the beam stopped publishing while the link was down"
    assert all(v == 0.0 for v in safe), f"non-zero voltage applied while the controller was cut off: {safe}"

    net.link_up()
    assert wait_for(lambda: controlled(watched(watcher), up_at), timeout_s=120.0), launch.logs()
    assert beam.alive() and controller.alive(), launch.logs()
