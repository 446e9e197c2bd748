"""Malformed bags given to ``era``, ``play`` and ``bag info``: a clear error, never a traceback.

Every bag here is written by the project's own writer from a simulated session (a two-mode
beam excited by white speaker force and white voltage, sampled at 200 Hz), then broken in one
way: empty, cut at a random byte offset, a signal topic of the wrong type, an input missing,
irregular stamps, garbage in place of the MCAP file. A well-formed twin of each bag is
identified successfully first, so every failure below is caused by the defect and nothing else.

The core is tested with hypothesis (the reader on a bag cut at any offset yields exactly a
prefix of what was written, and says why it stopped); the command lines are tested by running
them: exit code non-zero, a one-line reason on stderr naming the problem, no Python traceback.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from robustness_graph import FS, MODES, simulated_signals
from std_msgs.msg import Float64, String

import acld_bag as bag
from acld_bag.errors import BagError, EmptyBagError, TruncatedBagError

VECTOR = "geometry_msgs/msg/Vector3Stamped"
TIP, VOLTAGE, SPEAKER = "/acld/tip_displacement", "/acld/control_voltage", "/acld/speaker"
DT_NS = 5_000_000
CLI_TIMEOUT_S = 120.0


# --------------------------------------------------------------------------------------------
# A simulated session, written as the recorder would write it


def vector_cdr(stamp_ns: int, x: float = 0.0, z: float = 0.0) -> bytes:
    msg = Vector3Stamped()
    msg.header.stamp.sec = stamp_ns // 1_000_000_000
    msg.header.stamp.nanosec = stamp_ns % 1_000_000_000
    msg.vector.x = float(x)
    msg.vector.z = float(z)
    return serialize_message(msg)


def write_session(
    path: Path,
    seconds: float = 8.0,
    topics: tuple[str, ...] = (TIP, VOLTAGE, SPEAKER),
    types: dict[str, str] | None = None,
    stamps_ns: np.ndarray | None = None,
    chunk_size_bytes: int = 1 << 20,
) -> Path:
    """Write a session bag; ``types`` swaps a topic's type, ``stamps_ns`` replaces the grid."""
    signals = simulated_signals(seconds)
    count = signals[TIP].size
    stamps = np.arange(1, count + 1, dtype=np.int64) * DT_NS if stamps_ns is None else stamps_ns
    types = types or {}
    with bag.BagWriter(path, chunk_size_bytes=chunk_size_bytes) as writer:
        for topic in topics:
            writer.add_topic(topic, types.get(topic, VECTOR), [bag.qos_profile()])
        for k in range(count):
            stamp = int(stamps[k])
            for topic in topics:
                value = float(signals[topic][k])
                kind = types.get(topic, VECTOR)
                if kind == VECTOR:
                    data = vector_cdr(stamp, x=value, z=value)
                elif kind == "std_msgs/msg/Float64":
                    data = serialize_message(Float64(data=value))
                else:
                    data = serialize_message(String(data=f"{topic} sample {k}: {value!r} " * 3))
                writer.write(topic, data, 1_700_000_000_000_000_000 + stamp, stamp)
    return path


def written_messages(path: Path) -> list[tuple[str, bytes]]:
    messages, _ = bag.read_messages(path)
    return [(m.topic, m.data) for m in messages]


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """A well-formed 8 s session bag in small chunks (so cuts land in many places)."""
    return write_session(tmp_path_factory.mktemp("bags") / "session", chunk_size_bytes=8192)


@pytest.fixture(scope="module")
def layout(session) -> tuple[list[tuple[str, bytes]], list[tuple[int, int]]]:
    """The session's messages (topic, CDR bytes) in file order and its chunk layout."""
    return written_messages(session), chunk_layout(session)


def cut_copy(source: Path, target: Path, offset: int) -> Path:
    """A copy of bag ``source`` whose MCAP file keeps only its first ``offset`` bytes."""
    shutil.copytree(source, target)
    storage = target / f"{source.name}_0.mcap"
    data = storage.read_bytes()[:offset]
    storage.rename(target / f"{target.name}_0.mcap")
    (target / f"{target.name}_0.mcap").write_bytes(data)
    metadata = target / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace(f"{source.name}_0.mcap", f"{target.name}_0.mcap"))
    return target


def unfinalized_copy(source: Path, target: Path, offset: int) -> Path:
    """What a killed recorder leaves: the MCAP file cut at ``offset`` and no metadata.yaml."""
    cut_copy(source, target, offset)
    (target / "metadata.yaml").unlink()
    return target


# --------------------------------------------------------------------------------------------
# Core: the reader on cut files


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fraction=st.floats(min_value=0.0, max_value=1.0, exclude_max=True))
def test_reader_yields_an_exact_prefix_of_a_bag_cut_anywhere(session, layout, tmp_path_factory, fraction):
    full, chunks = layout
    size = (session / "session_0.mcap").stat().st_size
    offset = int(fraction * size)
    target = unfinalized_copy(session, tmp_path_factory.mktemp("cut") / "cut", offset)
    if offset < len(bag.MCAP_MAGIC):
        with pytest.raises(EmptyBagError, match="no MCAP header"):
            bag.BagReader(target)
        return
    info = bag.read_info(target)
    assert not info.finalized
    assert info.problem, "a cut bag must say why it ended"
    reader = bag.BagReader(target)  # strict: raises after the readable prefix
    prefix: list[tuple[str, bytes]] = []
    try:
        for message in reader.messages():
            prefix.append((message.topic, message.data))
    except TruncatedBagError as err:
        assert "truncated" in str(err)
        assert err.readable.message_count == len(prefix)
    else:  # only a cut inside the summary, after the last message, may read as whole
        assert prefix == full, f"a bag cut at {offset} of {size} bytes read without an error"
    assert prefix == full[: len(prefix)], "the readable part must be exactly what was written first"
    assert info.message_count == len(prefix)
    # A chunk is readable when it is whole: the prefix is every complete chunk before the cut.
    complete = [count for end, count in chunks if end <= offset]
    assert len(prefix) == (complete[-1] if complete else 0)


def chunk_layout(path: Path) -> list[tuple[int, int]]:
    """(end offset of each chunk record, messages in it and all chunks before), from the bytes.

    Walks the MCAP records (opcode u8, length u64 le, content) and counts each chunk's
    messages from the message index records that follow it (16 bytes per message).
    """
    data = (path / f"{path.name}_0.mcap").read_bytes()
    offset, layout, total = len(bag.MCAP_MAGIC), [], 0
    while offset + 9 <= len(data):
        opcode = data[offset]
        (length,) = struct.unpack_from("<Q", data, offset + 1)
        content = offset + 9
        if opcode == 0x06:  # Chunk
            layout.append([content + length, total])
        elif opcode == 0x07:  # MessageIndex: channel id u16, then u32 byte length of the entries
            (entries,) = struct.unpack_from("<I", data, content + 2)
            total += entries // 16
            layout[-1][1] = total
        elif opcode == 0x02:  # Footer
            break
        offset = content + length
    return [(end, count) for end, count in layout]


def test_reader_keeps_every_message_when_only_the_footer_is_cut(session, tmp_path):
    size = (session / "session_0.mcap").stat().st_size
    target = unfinalized_copy(session, tmp_path / "nofooter", size - len(bag.MCAP_MAGIC) - 1)
    info = bag.read_info(target)
    assert info.message_count == len(written_messages(session)) == 3 * 1600
    assert not info.finalized
    assert "not finalized" in info.problem or "ends early" in info.problem, info.problem


# --------------------------------------------------------------------------------------------
# Command lines


def run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def era(path: Path, *extra: str) -> subprocess.CompletedProcess:
    return run(["ros2", "run", "acld_identification", "era", str(path), "--json", *extra])


def bag_info(path: Path) -> subprocess.CompletedProcess:
    return run(["ros2", "bag", "info", str(path)])


def bag_cli(verb: str, path: Path, *extra: str) -> subprocess.CompletedProcess:
    return run([sys.executable, "-m", "acld_ros2cli.bag", verb, str(path), *extra])


def play(path: Path) -> subprocess.CompletedProcess:
    """The player node on ``path`` at 50 times real time (a good bag ends by itself)."""
    return run(
        ["ros2", "run", "acld_identification", "play", "--ros-args", "-p", f"bag:={path}", "-p", "rate:=50.0"]
    )


def assert_clear_refusal(result: subprocess.CompletedProcess, *words: str) -> None:
    """Non-zero exit, a reason on stderr that contains one of ``words``, no traceback."""
    text = result.stdout + result.stderr
    assert result.returncode != 0, f"exit code 0 for a bad bag:\n{text}"
    assert "Traceback" not in text, f"a traceback instead of an error message:\n{text}"
    assert result.stderr.strip(), f"no reason on stderr:\n{text}"
    lowered = result.stderr.lower()
    assert any(word.lower() in lowered for word in words), f"reason does not name {words}:\n{result.stderr}"


def test_the_well_formed_session_is_identified_and_described(session):
    """The control case: the same tools succeed on the bag before it is broken."""
    result = era(session)
    assert result.returncode == 0, result.stdout + result.stderr
    document = json.loads(result.stdout)
    # Noise of 0.1 um on about 100 um of motion: both modes come back within 1 %.
    found = sorted((mode["frequency_hz"], mode["damping_ratio"]) for mode in document["modes"])
    assert len(found) == len(MODES), document
    for (frequency, zeta), (true_frequency, true_zeta) in zip(found, MODES, strict=True):
        assert frequency == pytest.approx(true_frequency, rel=0.01)
        assert zeta == pytest.approx(true_zeta, rel=0.05)
    info = bag_info(session)
    assert info.returncode == 0, info.stdout + info.stderr
    assert "Messages:          4800" in info.stdout
    assert "not finalized" not in info.stdout.lower()


def test_empty_bags_are_refused_by_every_tool(tmp_path):
    empty_dir = tmp_path / "emptydir"
    empty_dir.mkdir()
    zero_file = tmp_path / "zerofile"
    zero_file.mkdir()
    (zero_file / "zerofile_0.mcap").write_bytes(b"")
    no_messages = tmp_path / "nomessages"
    with bag.BagWriter(no_messages) as writer:
        for topic in (TIP, VOLTAGE, SPEAKER):
            writer.add_topic(topic, VECTOR, [bag.qos_profile()])
    for path in (empty_dir, zero_file, no_messages):
        assert_clear_refusal(era(path), "empty", "no messages", "no samples", "no mcap header")
        assert_clear_refusal(play(path), "empty", "no messages", "no mcap header")
    for path in (empty_dir, zero_file):
        assert_clear_refusal(bag_info(path), "empty", "no mcap header")
    assert_clear_refusal(era(tmp_path / "does-not-exist"), "no bag", "not exist", "not found")
    assert_clear_refusal(bag_info(tmp_path / "does-not-exist"), "no bag", "not exist", "not found")


def test_garbage_in_place_of_a_bag_is_refused(tmp_path):
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage_0.mcap").write_bytes(np.random.default_rng(1).bytes(20_000))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n")
    for path in (garbage, foreign):
        for result in (era(path), bag_info(path), play(path)):
            assert_clear_refusal(result, "not an mcap", "sqlite3", "storage", "bad magic", "not a rosbag2")


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fraction=st.floats(min_value=0.002, max_value=0.98))
def test_truncated_bags_give_a_clear_error_in_era_and_play_and_info_says_not_finalized(
    session, tmp_path_factory, fraction
):
    size = (session / "session_0.mcap").stat().st_size
    target = unfinalized_copy(session, tmp_path_factory.mktemp("trunc") / "trunc", int(fraction * size))
    assert_clear_refusal(era(target), "truncated", "not finalized", "no mcap header", "empty", "no messages")
    assert_clear_refusal(play(target), "truncated", "not finalized", "no mcap header", "empty", "no messages")
    info = bag_info(target)
    text = info.stdout + info.stderr
    assert "Traceback" not in text, text
    assert "not finalized" in text.lower() or "no mcap header" in text.lower(), text
    assert info.returncode != 0, f"bag info exits 0 on a bag that was not finalized:\n{text}"


def test_wrong_topic_types_are_named(tmp_path):
    for topic, kind in ((TIP, "std_msgs/msg/String"), (VOLTAGE, "std_msgs/msg/Float64")):
        path = write_session(tmp_path / f"wrong{len(kind)}", seconds=3.0, types={topic: kind})
        result = era(path)
        assert_clear_refusal(result, topic)
        assert kind in result.stderr or "Vector3Stamped" in result.stderr, result.stderr
        # bag info lists what is there, type included; it is a valid bag.
        info = bag_info(path)
        assert info.returncode == 0 and kind in info.stdout, info.stdout + info.stderr


def test_missing_inputs_are_named(tmp_path):
    for missing in (SPEAKER, VOLTAGE, TIP):
        topics = tuple(t for t in (TIP, VOLTAGE, SPEAKER) if t != missing)
        path = write_session(tmp_path / f"missing{len(topics)}{missing.rsplit('/', 1)[-1]}", 3.0, topics)
        assert_clear_refusal(era(path), missing)


def test_non_uniform_sampling_is_refused(tmp_path):
    rng = np.random.default_rng(3)
    # Random intervals from 1 ms to 20 ms: nothing like a 200 Hz grid.
    stamps = np.cumsum(rng.integers(1_000_000, 20_000_000, size=int(3.0 * FS))).astype(np.int64)
    path = write_session(tmp_path / "irregular", 3.0, stamps_ns=stamps)
    assert_clear_refusal(era(path), "uniform", "irregular", "sampl")
    # Stamps that all repeat one instant: no sample period at all.
    path = write_session(tmp_path / "frozen", 3.0, stamps_ns=np.full(int(3.0 * FS), DT_NS, dtype=np.int64))
    assert_clear_refusal(era(path), "distinct stamps", "uniform", "sampl", "duplicate")


def test_bag_errors_are_oserrors_for_callers(tmp_path):
    """The reader's errors subclass OSError, so a shell can catch bad files in one place."""
    with pytest.raises(OSError):
        bag.BagReader(tmp_path / "absent")
    assert issubclass(BagError, OSError)
