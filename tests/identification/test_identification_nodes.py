"""Recorder, player and the bag verbs as processes on a live graph, run as a user types them.

Only what needs DDS or a signal from outside: every message of a burst reaches the bag, SIGTERM
finalizes, SIGKILL leaves the last chunks. What the recorder decides (topics, stamps, splits,
the finalization line, a failed write, overwriting) is tested in-process in
test_identification_recorder_session.py, the refusal as typed in test_bag_cli_verbs.py.
"""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from support import readable_tips, wait_for

import acld_bag as bag
from acld_bag.errors import TruncatedBagError

pytestmark = pytest.mark.ros

TIP = "/acld/tip_displacement"


def _recorder(launch, path, *extra):
    selection = extra or ("--topics", TIP, "/clock")
    return launch(["ros2", "bag", "record", "-o", str(path), *selection], name="record")


def _publish_burst(ros, count, rate_hz=2000.0, recorders=1):
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from acld_ros.topics import ns_to_stamp

    # Reliable with a writer history deep enough for the whole burst: then a message can only
    # be lost by the subscriber, which is what the recorder promises not to do. (With the
    # contract's keep-last 10 a writer overwrites what a reader starved of CPU has not yet
    # acknowledged, whatever the reader does.)
    burst_qos = QoSProfile(
        depth=count, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
    )
    tip = ros.node.create_publisher(Vector3Stamped, TIP, burst_qos)
    clock = ros.node.create_publisher(Clock, "/clock", burst_qos)
    assert ros.spin_until(
        lambda: tip.get_subscription_count() >= recorders and clock.get_subscription_count() >= recorders,
        20.0,
    )
    ros.spin_for(0.5)
    period = 1.0 / rate_hz
    start = time.monotonic()
    for k in range(1, count + 1):
        msg = Vector3Stamped()
        msg.header.stamp = ns_to_stamp(k * 5_000_000)
        msg.vector.z = k * 1e-6
        tip.publish(msg)
        if k % 4 == 0:
            c = Clock()
            c.clock = ns_to_stamp(k * 5_000_000)
            clock.publish(c)
        while time.monotonic() < start + k * period:
            pass
    # Every message acknowledged by every recorder's reader (its queue holds the whole burst):
    # what is then missing from a bag was lost by the recorder, not still on its way.
    for publisher in (tip, clock):
        assert publisher.wait_for_all_acked(Duration(seconds=30)), "the burst was not acknowledged"
    return count, count // 4


def test_recorder_keeps_every_message_of_a_burst_and_rosbags_reads_them(launch, ros, tmp_path):
    path = tmp_path / "burst"
    recorder = _recorder(launch, path)
    n_tip, n_clock = _publish_burst(ros, 3000)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(20.0) == 0, recorder.output()
    messages, info = bag.read_messages(path)
    assert info.finalized
    assert info.topic(TIP).message_count == n_tip
    assert info.topic("/clock").message_count == n_clock
    assert info.topic(TIP).offered_qos_profiles[0]["reliability"] == "reliable"
    tip = [m for m in messages if m.topic == TIP]
    assert [m.publish_time_ns for m in tip] == [k * 5_000_000 for k in range(1, n_tip + 1)]
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        counts = {}
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == TIP:
                last = message
    assert counts[TIP] == n_tip and counts["/clock"] == n_clock
    assert last.vector.z == pytest.approx(n_tip * 1e-6)
    # The bag verbs: info prints the counts; play republishes every message.
    text = subprocess.run(
        ["ros2", "bag", "info", str(path)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert f"Count: {n_tip}" in text and "geometry_msgs/msg/Vector3Stamped" in text
    from geometry_msgs.msg import Vector3Stamped

    received = ros.collect(Vector3Stamped, TIP, 10000)
    player = launch(
        # --delay: a new participant can take a DDS announcement period (about 2 s) to be seen.
        ["ros2", "bag", "play", str(path), "--lockstep", "--delay", "4"],
        name="play",
    )
    ros.spin_until(lambda: len(received) >= n_tip or not player.alive(), 60.0)
    ros.spin_for(0.5)
    assert len(received) == n_tip, player.output()
    assert [m.header.stamp.nanosec for m in received[:3]] == [5_000_000, 10_000_000, 15_000_000]


def test_sigterm_finalizes_and_sigkill_leaves_the_last_chunks(launch, ros, tmp_path):
    finished = tmp_path / "term"
    killed = tmp_path / "killed"
    rec_term = _recorder(launch, finished)
    rec_kill = _recorder(launch, killed)
    n_tip, _ = _publish_burst(ros, 1000, rate_hz=400.0, recorders=2)
    # Every sample in closed chunks of both recordings (the chunk period is 1 s) before the kill.
    assert wait_for(lambda: readable_tips(killed) == n_tip == readable_tips(finished), 30.0)
    rec_kill.signal(signal.SIGKILL)
    rec_term.signal(signal.SIGTERM)
    assert rec_term.wait(20.0) == 0, rec_term.output()
    rec_kill.wait(5.0)
    info = bag.read_info(finished)
    assert info.finalized and (finished / "metadata.yaml").is_file()
    assert info.topic(TIP).message_count == n_tip
    assert not (killed / "metadata.yaml").exists()
    with pytest.raises(TruncatedBagError, match="readable prefix"):
        list(bag.BagReader(killed).messages())
    prefix = bag.read_info(killed)
    assert not prefix.finalized
    assert prefix.topic(TIP).message_count == n_tip
    # Playing the killed recording is refused with the readable prefix named.
    result = subprocess.run(
        ["ros2", "bag", "play", str(killed)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 2 and f"{TIP} {n_tip}" in result.stderr
