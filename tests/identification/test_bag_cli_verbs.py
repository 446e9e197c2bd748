"""``ros2 bag record|play|info`` as a user types them: rosbag2's options, its refusals and its
info layout, and the testbed's lockstep replay under its own flag."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess

import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from support import start_talker, wait_for

import acld_bag as bag

ROS2 = shutil.which("ros2")
pytestmark = pytest.mark.skipif(ROS2 is None, reason="run through `make test` (source ./activate first)")

TIP = "/acld/tip_displacement"
SPEAKER = "/acld/speaker"
VECTOR = "geometry_msgs/msg/Vector3Stamped"
#: Log time of the first message: 2023-11-14 22:13:20.123456789 UTC.
FIRST_NS = 1_700_000_000_123_456_789
PERIOD_NS = 5_000_000


def ros2(*args: str, timeout: float = 60.0, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ROS2, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env={**os.environ, **(env or {})},
        check=False,
    )


def vector(stamp_ns: int, z: float) -> bytes:
    message = Vector3Stamped()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    message.vector.z = z
    return serialize_message(message)


def write_session(path, samples: int = 400):
    """200 Hz on the tip and the speaker topics and /clock from 1000 s, log times from FIRST_NS."""
    with bag.BagWriter(path) as writer:
        writer.add_topic(TIP, VECTOR, [bag.qos_profile(depth=10)])
        writer.add_topic(SPEAKER, VECTOR, [bag.qos_profile(depth=10)])
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock", [bag.qos_profile(depth=1)])
        for k in range(samples):
            log_ns = FIRST_NS + k * PERIOD_NS
            stamp_ns = 1000 * 1_000_000_000 + k * PERIOD_NS
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
            writer.write("/clock", serialize_message(clock), log_ns, stamp_ns)
            writer.write(TIP, vector(stamp_ns, k * 1e-6), log_ns, stamp_ns)
            writer.write(SPEAKER, vector(stamp_ns, -k * 1e-6), log_ns, stamp_ns)
    return path


# --------------------------------------------------------------------------------------------
# the command lines


@pytest.mark.parametrize("verb", ["record", "play", "info"])
def test_help_works_on_every_verb(verb):
    result = ros2("bag", verb, "-h")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: ros2 bag {verb}")


@pytest.mark.parametrize(
    "args",
    [
        ("play", "BAG", "--bogus-flag"),
        ("info", "BAG", "--bogus-flag"),
        ("record", "-a", "--bogus-flag"),
        ("play", "BAG", "--rate", "0"),
        ("play", "BAG", "--clock", "-5"),
        ("play", "BAG", "--clock", "--lockstep"),
        ("record", "-s", "sqlite3", "-a"),
    ],
)
def test_bad_options_are_refused_as_argparse_does(tmp_path, args):
    session = write_session(tmp_path / "s", samples=5)
    result = ros2("bag", *[str(session) if a == "BAG" else a for a in args])
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and result.stderr.splitlines()[-1] == errors[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "rosbag2").exists()


def test_record_needs_a_topic_selection_and_never_overwrites(tmp_path):
    nothing = ros2("bag", "record", "-o", str(tmp_path / "x"))
    assert nothing.returncode == 1
    assert "Need to specify at least one option out of --all" in nothing.stderr
    existing = tmp_path / "existing"
    existing.mkdir()
    refused = ros2("bag", "record", "-a", "-o", str(existing))
    assert refused.returncode == 1
    assert refused.stderr.strip() == f"[ERROR] [ros2bag]: Output folder '{existing}' already exists."
    assert list(existing.iterdir()) == []
    exclude = ros2("bag", "record", "--topics", TIP, "--exclude-regex", "x", "-o", str(tmp_path / "y"))
    assert exclude.returncode == 1 and "--exclude-regex argument requires" in exclude.stderr


def test_info_prints_rosbag2_layout_with_the_exact_start(tmp_path):
    session = write_session(tmp_path / "session")
    result = ros2("bag", "info", str(session), env={"TZ": "UTC"})
    assert result.returncode == 0, result.stderr
    lines = result.stdout.split("\n")
    assert lines[0] == ""
    size = (session / "session_0.mcap").stat().st_size
    assert lines[1:11] == [
        "Files:             session_0.mcap",
        f"Bag size:          {size / 1024:.1f} KiB",
        "Storage id:        mcap",
        "ROS Distro:        jazzy",
        "Duration:          1.995000000s",
        "Start:             Nov 14 2023 22:13:20.123456789 (1700000000.123456789)",
        "End:               Nov 14 2023 22:13:22.118456789 (1700000002.118456789)",
        "Messages:          1200",
        f"Topic information: Topic: {TIP} | Type: {VECTOR} | Count: 400 | Serialization Format: cdr",
        f"                   Topic: {SPEAKER} | Type: {VECTOR} | Count: 400 | Serialization Format: cdr",
    ]
    assert "Service:           0" in lines
    names = ros2("bag", "info", "-t", str(session)).stdout.split()
    assert names == [TIP, SPEAKER, "/clock"]


def test_info_of_a_missing_bag_is_argparse_s_refusal(tmp_path):
    result = ros2("bag", "info", str(tmp_path / "nope"))
    assert result.returncode == 2
    assert result.stderr.splitlines()[-1].endswith(f"Bag path '{tmp_path / 'nope'}' does not exist!")


# --------------------------------------------------------------------------------------------
# play and record on a live graph


def _subscribe(ros, message_type, topic, depth=5000):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    received: list = []
    ros.node.create_subscription(
        message_type, topic, received.append, QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    )
    return received


@pytest.mark.ros
def test_play_clock_publishes_the_playback_time_at_the_asked_rate(launch, ros, tmp_path):
    session = write_session(tmp_path / "session", samples=400)
    clocks = _subscribe(ros, Clock, "/clock")
    tips = _subscribe(ros, Vector3Stamped, TIP)
    speakers = _subscribe(ros, Vector3Stamped, SPEAKER)
    # --delay: a new participant can take a DDS announcement period (about 3 s) to be seen.
    player = launch(
        [ROS2, "bag", "play", str(session), "--clock", "100", "--topics", TIP, "/clock", "--delay", "4"],
        name="play",
    )
    assert ros.spin_until(lambda: not player.alive(), 60.0), player.output()
    ros.spin_for(0.5)
    assert player.popen.returncode == 0, player.output()
    assert len(tips) == 400 and speakers == []  # --topics: the speaker topic is not played
    stamps = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clocks]
    # /clock is the playback time (the bag's log times), not the bag's own /clock (from 1000 s).
    assert stamps and all(FIRST_NS <= s <= FIRST_NS + 400 * PERIOD_NS for s in stamps), stamps[:5]
    assert stamps == sorted(stamps)
    # 2 s of bag at 100 Hz are 200 ticks past the start; a loaded machine may skip some (the
    # player never bunches late ticks), so only a quarter is required.
    assert sum(1 for s in stamps if s > FIRST_NS) >= 50


@pytest.mark.ros
def test_play_start_offset_remap_and_lockstep(launch, ros, tmp_path):
    session = write_session(tmp_path / "session", samples=400)
    remapped = _subscribe(ros, Vector3Stamped, "/replayed/tip")
    originals = _subscribe(ros, Vector3Stamped, TIP)
    player = launch(
        [
            ROS2, "bag", "play", str(session), "--lockstep", "--start-offset", "1.0",
            "--remap", f"{TIP}:=/replayed/tip", "--delay", "4", "--progress-bar",
        ],
        name="play",
    )  # fmt: skip
    assert ros.spin_until(lambda: not player.alive(), 60.0), player.output()
    ros.spin_for(0.5)
    assert player.popen.returncode == 0, player.output()
    assert originals == []
    # --start-offset 1.0: the samples from 1 s into the bag on (k = 200 ... 399).
    assert [round(m.vector.z * 1e6) for m in remapped] == list(range(200, 400))
    assert " Bag Time " in player.output() and "Duration " in player.output()


@pytest.mark.ros
def test_play_loop_starts_again_until_stopped(launch, ros, tmp_path):
    session = write_session(tmp_path / "session", samples=40)
    tips = _subscribe(ros, Vector3Stamped, TIP)
    player = launch(
        [ROS2, "bag", "play", str(session), "--loop", "--rate", "4", "--topics", TIP], name="play"
    )
    assert ros.spin_until(lambda: len(tips) >= 100, 60.0), player.output()
    assert player.alive()
    values = [round(m.vector.z * 1e6) for m in tips[:100]]
    assert values[values.index(39) + 1] == 0  # after the last sample, the first again
    player.signal(signal.SIGINT)
    assert player.wait(20.0) is not None


@pytest.mark.ros
def test_ctrl_c_during_a_looped_short_playback_ends_without_a_traceback(launch, ros, tmp_path):
    """Ctrl-C (SIGINT to the terminal's process group) during `ros2 bag play BAG -l
    --playback-duration 1`: it ended in 'publisher's context is invalid', 5 of 5 times."""
    session = write_session(tmp_path / "session", samples=400)
    tips = _subscribe(ros, Vector3Stamped, TIP)
    for attempt in range(3):
        player = launch(
            [ROS2, "bag", "play", str(session), "-l", "--playback-duration", "1"], name=f"play{attempt}"
        )
        before = len(tips)
        assert ros.spin_until(lambda b=before: len(tips) >= b + 50, 60.0), player.output()
        player.signal(signal.SIGINT)
        assert player.wait(20.0) == 0, player.output()
        assert "Traceback" not in player.output() and "context is invalid" not in player.output()


@pytest.mark.ros
def test_record_regex_and_exclude_and_a_clean_stop_on_sigint(launch, tmp_path):
    start_talker(launch, tmp_path, "acld_bag_talker", {TIP: "vector", "/acld/noise": "string"}, 0.002)
    path = tmp_path / "recorded"
    recorder = launch(
        [ROS2, "bag", "record", "-e", "^/acld/", "--exclude-regex", "noise", "-o", str(path), "-d", "1"],
        name="record",
    )
    # The bag's first file is split after 1 s of recording: a second file means messages flow.
    assert wait_for(lambda: (path / "recorded_1.mcap").exists(), 60.0), recorder.output()
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.output()
    assert "Traceback" not in recorder.output() and "Error" not in recorder.output(), recorder.output()
    info = bag.read_info(path)
    assert info.finalized and len(info.storage_files) >= 2
    assert [t.name for t in info.topics] == [TIP]
    assert info.topic(TIP).message_count > 100


SIM_TALKER = """
import rclpy
from geometry_msgs.msg import Vector3Stamped
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("acld_sim_talker")
clock = node.create_publisher(Clock, "/clock", 10)
tip = node.create_publisher(Vector3Stamped, "/acld/tip_displacement", 100)
count = 0
def tick():
    global count
    count += 1
    now = Clock()
    now.clock.sec, now.clock.nanosec = 1000 + count // 200, (count % 200) * 5_000_000
    clock.publish(now)
    tip.publish(Vector3Stamped())
node.create_timer(0.005, tick)
print("up", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


@pytest.mark.ros
def test_record_use_sim_time_stamps_with_the_clock_topic(launch, tmp_path):
    script = tmp_path / "sim_talker.py"
    script.write_text(SIM_TALKER)
    talker = launch(["python3", str(script)], name="talker")
    assert wait_for(lambda: "up" in talker.output(), 20.0), talker.output()
    path = tmp_path / "sim"
    command = [ROS2, "bag", "record", "--use-sim-time", "--topics", TIP, "-o", str(path)]
    recorder = launch(command, name="record")
    assert wait_for(lambda: any(path.glob("*.mcap")) and (path / "sim_0.mcap").stat().st_size > 4096, 60.0)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.output()
    messages, info = bag.read_messages(path)
    assert info.topic(TIP).message_count == len(messages) > 0
    # Log times are the talker's /clock (from 1000 s), not the wall clock (about 1.8e9 s).
    assert all(1000e9 <= m.log_time_ns < 100_000e9 for m in messages), messages[0].log_time_ns
