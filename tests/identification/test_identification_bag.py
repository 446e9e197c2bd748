"""Bag writer and reader: rosbag2 layout, read back by rosbags and by the project's reader."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

import acld_bag as bag
from acld_bag.errors import (
    BagExistsError,
    BagNotFoundError,
    EmptyBagError,
    ForeignBagError,
    TruncatedBagError,
)

VECTOR = "geometry_msgs/msg/Vector3Stamped"
CLOCK = "rosgraph_msgs/msg/Clock"


def _vector(k: int) -> bytes:
    msg = Vector3Stamped()
    msg.header.stamp.sec = k // 200
    msg.header.stamp.nanosec = (k % 200) * 5_000_000
    msg.header.frame_id = "tip"
    msg.vector.z = 1e-4 * k
    return serialize_message(msg)


def _write_bag(path, n=500, chunk_size_bytes=1 << 20):
    with bag.BagWriter(path, custom_data={"treatment": "acld"}, chunk_size_bytes=chunk_size_bytes) as writer:
        writer.add_topic("/acld/tip_displacement", VECTOR, [bag.qos_profile(depth=10)])
        writer.add_topic("/clock", CLOCK, [bag.qos_profile(depth=1)])
        for k in range(1, n + 1):
            clock = Clock()
            clock.clock.sec = k // 200
            clock.clock.nanosec = (k % 200) * 5_000_000
            data = serialize_message(clock)
            writer.write("/clock", data, 1_000_000_000 + 10 * k, bag.leading_stamp_ns(data))
            data = _vector(k)
            log_ns = 1_000_000_000 + 10 * k + 1
            writer.write("/acld/tip_displacement", data, log_ns, bag.leading_stamp_ns(data))
    return path


def test_written_bag_has_rosbag2_layout_and_ros2_profile(tmp_path):
    path = _write_bag(tmp_path / "session")
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "session_0.mcap"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == 1000
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == {
        "/acld/tip_displacement": 500,
        "/clock": 500,
    }
    from mcap.reader import make_reader

    with (path / "session_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 1000
        assert {s.name: s.encoding for s in summary.schemas.values()} == {VECTOR: "ros2msg", CLOCK: "ros2msg"}
        schema = next(s for s in summary.schemas.values() if s.name == VECTOR).data.decode()
        assert "=" * 80 + "\nMSG: std_msgs/msg/Header\n" in schema
        assert "MSG: geometry_msgs/msg/Vector3\n" in schema and "MSG: builtin_interfaces/msg/Time\n" in schema
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        assert all(chunk.compression == "zstd" for chunk in summary.chunk_indexes)
        records = list(reader.iter_metadata())
        assert [r.name for r in records] == ["rosbag2"]
        assert yaml.safe_load(records[0].metadata["serialized_metadata"])["message_count"] == 1000


def test_rosbags_reads_every_message_with_the_right_type(tmp_path):
    from rosbags.highlevel import AnyReader

    path = _write_bag(tmp_path / "session")
    seen = {}
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {"/acld/tip_displacement": VECTOR, "/clock": CLOCK}
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            seen.setdefault(connection.topic, []).append(msg)
    assert len(seen["/acld/tip_displacement"]) == 500 and len(seen["/clock"]) == 500
    assert [round(m.vector.z / 1e-4) for m in seen["/acld/tip_displacement"]] == list(range(1, 501))
    assert seen["/clock"][-1].clock.sec == 2 and seen["/clock"][-1].clock.nanosec == 500_000_000


def test_own_reader_returns_the_bytes_written(tmp_path):
    path = _write_bag(tmp_path / "session")
    messages, info = bag.read_messages(path, topics=["/acld/tip_displacement"])
    assert info.finalized and info.problem == ""
    assert info.topic("/clock").message_count == 500
    assert [m.data for m in messages] == [_vector(k) for k in range(1, 501)]
    assert all(m.type == VECTOR for m in messages)
    assert messages[0].publish_time_ns == 5_000_000
    assert deserialize_message(messages[-1].data, Vector3Stamped).vector.z == pytest.approx(0.05)
    assert info.custom_data == {"treatment": "acld"}
    text = bag.format_info(info)
    assert "Count: 500" in text and "NOT FINALIZED" not in text


def test_writer_refuses_to_overwrite(tmp_path):
    path = _write_bag(tmp_path / "session", n=3)
    before = (path / "session_0.mcap").read_bytes()
    with pytest.raises(BagExistsError, match="refusing to overwrite"):
        bag.BagWriter(path)
    assert (path / "session_0.mcap").read_bytes() == before


def test_killed_writer_leaves_bag_readable_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "killed"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path[:0] = {sys.path!r}
        import acld_bag as bag
        writer = bag.BagWriter({str(path)!r})
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        payload = bytes([0, 1, 0, 0]) + bytes(8)
        for k in range(300):
            writer.write("/clock", payload, 10 + k, 10 + k)
        writer.flush()
        for k in range(300, 350):
            writer.write("/clock", payload, 10 + k, 10 + k)
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    result = subprocess.run([sys.executable, "-c", script], check=False)
    assert result.returncode == -9
    assert not (path / "metadata.yaml").exists()
    with pytest.raises(TruncatedBagError, match="readable prefix: 300 messages") as caught:
        list(bag.BagReader(path).messages())
    assert caught.value.readable.message_count == 300
    info = bag.read_info(path)
    assert not info.finalized and info.message_count == 300 and "not finalized" in info.problem
    assert "NOT FINALIZED" in bag.format_info(info)


def test_truncated_file_reports_the_readable_prefix(tmp_path):
    path = _write_bag(tmp_path / "session", n=5000, chunk_size_bytes=8192)
    storage = path / "session_0.mcap"
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(TruncatedBagError) as caught:
        list(bag.BagReader(path).messages())
    readable = caught.value.readable
    assert 0 < readable.message_count < 10000
    assert f"{readable.message_count} messages" in str(caught.value)
    # What is readable is exactly the first messages written, in order.
    prefix = list(bag.BagReader(path, allow_truncated=True).messages(["/acld/tip_displacement"]))
    assert [m.data for m in prefix] == [_vector(k) for k in range(1, len(prefix) + 1)]


def test_missing_empty_and_foreign_bags_are_refused(tmp_path):
    with pytest.raises(BagNotFoundError, match="no bag at"):
        bag.BagReader(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(EmptyBagError, match="empty"):
        bag.BagReader(tmp_path / "empty")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "foreign_0.mcap").write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(ForeignBagError, match="not an MCAP file"):
        bag.BagReader(foreign)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("hello")
    with pytest.raises(ForeignBagError, match="not a rosbag2 bag"):
        bag.BagReader(other)
    nothing = tmp_path / "nothing"
    with bag.BagWriter(nothing) as writer:
        writer.add_topic("/clock", CLOCK)
    with pytest.raises(EmptyBagError, match="no messages"):
        bag.read_messages(nothing)


def test_foreign_profile_is_refused(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "json"
    path.mkdir()
    with (path / "json_0.mcap").open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="test")
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, 1, b"{}", 1)
        writer.finish()
    with pytest.raises(ForeignBagError, match="profile"):
        list(bag.BagReader(path).messages())


def test_a_split_bag_is_written_file_after_file_and_read_back_whole(tmp_path):
    path = tmp_path / "split"
    stamps = range(1, 601)
    with bag.BagWriter(path, max_file_duration_ns=1_000_000_000) as writer:
        writer.add_topic("/acld/tip_displacement", VECTOR, [bag.qos_profile(depth=10)])
        for k in stamps:  # 200 Hz for 3 s: a file per second of log time from its first message
            writer.write("/acld/tip_displacement", _vector(k), k * 5_000_000, k * 5_000_000)
    files = sorted(p.name for p in path.glob("*.mcap"))
    assert files == ["split_0.mcap", "split_1.mcap", "split_2.mcap"]
    metadata = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["relative_file_paths"] == files
    assert [f["message_count"] for f in metadata["files"]] == [200, 200, 200]
    messages, info = bag.read_messages(path)
    assert [m.log_time_ns for m in messages] == [k * 5_000_000 for k in stamps]
    assert info.finalized and info.storage_files == tuple(path / name for name in files)
    summary = bag.read_info(path)
    assert summary.message_count == 600 and summary.topic("/acld/tip_displacement").message_count == 600
    assert (summary.start_ns, summary.end_ns) == (5_000_000, 3_000_000_000)
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == 600


def test_a_split_by_size_starts_a_new_file_past_the_size(tmp_path):
    path = tmp_path / "bysize"
    with bag.BagWriter(path, chunk_size_bytes=4096, max_file_size_bytes=20_000) as writer:
        writer.add_topic("/acld/tip_displacement", VECTOR, [bag.qos_profile(depth=10)])
        for k in range(1, 2001):
            writer.write("/acld/tip_displacement", _vector(k), k * 5_000_000, k * 5_000_000)
    files = sorted(path.glob("*.mcap"))
    assert len(files) > 1
    # A file is closed at the first message past the size: no file grows far beyond it.
    assert all(f.stat().st_size < 20_000 + 3 * 4096 + 8192 for f in files)
    assert bag.read_info(path).message_count == 2000


def test_info_comes_from_the_summary_and_gives_the_exact_start(tmp_path):
    path = tmp_path / "exact"
    first_ns = 1_700_000_000_123_456_789
    with bag.BagWriter(path) as writer:
        writer.add_topic("/acld/tip_displacement", VECTOR, [bag.qos_profile(depth=10)])
        for k in range(300):
            writer.write("/acld/tip_displacement", _vector(k), first_ns + k * 5_000_001, first_ns)
    storage = path / "exact_0.mcap"
    # Damage the data section: a reader that scanned the messages would stop there; the
    # summary (at the end of the file) is intact and is all that read_info needs.
    data = bytearray(storage.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 64] = bytes(64)
    storage.write_bytes(bytes(data))
    info = bag.read_info(path)
    assert info.finalized and info.message_count == 300
    assert info.start_ns == first_ns and info.end_ns == first_ns + 299 * 5_000_001
    text = bag.format_info(info)
    assert "(1700000000.123456789)" in text
    assert "Duration:          1.495000299s" in text
