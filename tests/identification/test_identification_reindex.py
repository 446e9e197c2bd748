"""``ros2 bag reindex``: a bag whose recorder died is made readable by rosbags and mcap again.

A killed recorder is reproduced exactly: a writer that closed some chunks and holds an open
one, its storage file copied at that moment (what the disk holds after SIGKILL), no
metadata.yaml. The reindexed bag must hold every message of the closed chunks, bit for bit,
with their log and publish times, and nothing else.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message

import acld_bag as bag
from acld_bag.errors import BagError, BagNotFoundError, EmptyBagError
from acld_bag.reindex import UNFINALIZED_SUFFIX, reindex

VECTOR = "geometry_msgs/msg/Vector3Stamped"
TIP = "/acld/tip_displacement"
VOLTAGE = "/acld/control_voltage"
ROS2 = shutil.which("ros2") or "ros2"


def vector(k: int) -> bytes:
    msg = Vector3Stamped()
    msg.header.stamp.sec = k // 200
    msg.header.stamp.nanosec = (k % 200) * 5_000_000
    msg.vector.z = 1e-4 * k
    return serialize_message(msg)


def write(writer: bag.BagWriter, first: int, last: int) -> list[tuple[str, bytes, int, int]]:
    written = []
    for k in range(first, last + 1):
        for topic in (TIP, VOLTAGE):
            data = vector(k)
            entry = (
                topic,
                data,
                2_000_000_000 + 5_000_000 * k + (topic == VOLTAGE),
                bag.leading_stamp_ns(data),
            )
            writer.write(*entry)
            written.append(entry)
    return written


def killed_bag(tmp_path, closed: int = 300, open_chunk: int = 120):
    """A bag as a SIGKILLed recorder leaves it: ``closed`` samples per topic in closed chunks,
    ``open_chunk`` more in the chunk it held open, no footer, no metadata.yaml."""
    live = tmp_path / "live" / "session"
    writer = bag.BagWriter(live, chunk_period_s=60.0, custom_data={"treatment": "acld"})
    writer.add_topic(TIP, VECTOR, [bag.qos_profile(depth=10)])
    writer.add_topic(VOLTAGE, VECTOR, [bag.qos_profile(depth=10)])
    kept = write(writer, 1, closed // 2)
    writer.flush()
    kept += write(writer, closed // 2 + 1, closed)
    writer.flush()
    lost = write(writer, closed + 1, closed + open_chunk)
    dead = tmp_path / "session"
    dead.mkdir()
    shutil.copyfile(live / "session_0.mcap", dead / "session_0.mcap")
    writer.close()
    return dead, kept, lost


def recorded(path) -> list[tuple[str, bytes, int, int]]:
    messages, _ = bag.read_messages(path)
    return [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in messages]


def test_a_killed_recording_is_recovered_whole_up_to_its_last_closed_chunk(tmp_path):
    dead, kept, lost = killed_bag(tmp_path)
    before = (dead / "session_0.mcap").read_bytes()
    with pytest.raises(BagError):
        bag.read_messages(dead)  # not finalized: refused without --allow-truncated
    report = reindex(dead)
    assert report.rewritten == ("session_0.mcap",) and report.kept == ("session_0.mcap" + UNFINALIZED_SUFFIX,)
    assert "without an MCAP footer" in report.problems[0]
    assert report.info.finalized and report.info.problem == ""
    assert recorded(dead) == kept  # every complete message, bit for bit, times included
    assert report.info.message_count == len(kept) and len(lost) == 240
    assert (dead / ("session_0.mcap" + UNFINALIZED_SUFFIX)).read_bytes() == before  # nothing thrown away
    metadata = yaml.safe_load((dead / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["message_count"] == 600 and metadata["relative_file_paths"] == ["session_0.mcap"]
    assert metadata["starting_time"]["nanoseconds_since_epoch"] == kept[0][2]
    assert metadata["duration"]["nanoseconds"] == kept[-1][2] - kept[0][2]
    assert {
        t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]
    } == {
        TIP: 300,
        VOLTAGE: 300,
    }
    assert report.info.topic(TIP).type_description_hash == bag.type_hash(VECTOR)


def test_rosbags_and_mcaps_own_reader_open_the_reindexed_bag(tmp_path):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    dead, kept, _ = killed_bag(tmp_path)
    reindex(dead)
    with AnyReader([dead]) as reader:
        seen = [(c.topic, raw) for c, _, raw in reader.messages()]
    assert sorted(seen) == sorted((topic, data) for topic, data, _, _ in kept)
    with (dead / "session_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary().statistics.message_count == 600
        assert sum(1 for _ in reader.iter_messages()) == 600


def test_a_finalized_bag_keeps_its_files_and_gets_the_same_metadata(tmp_path):
    path = tmp_path / "good"
    with bag.BagWriter(path, custom_data={"treatment": "acpcld"}) as writer:
        writer.add_topic(TIP, VECTOR, [bag.qos_profile(depth=10)])
        write_list = [(TIP, vector(k), 1_000 + k, k) for k in range(50)]
        for entry in write_list:
            writer.write(*entry)
    written = yaml.safe_load((path / "metadata.yaml").read_text())
    storage = (path / "good_0.mcap").read_bytes()
    (path / "metadata.yaml").unlink()
    report = reindex(path)
    assert report.rewritten == () and report.info.finalized
    assert yaml.safe_load((path / "metadata.yaml").read_text()) == written  # custom_data from the file
    assert (path / "good_0.mcap").read_bytes() == storage


def test_a_split_bag_rewrites_only_its_unfinished_last_file(tmp_path):
    live = tmp_path / "live" / "split"
    writer = bag.BagWriter(live, max_file_duration_ns=500_000_000, chunk_period_s=60.0)
    writer.add_topic(TIP, VECTOR)
    kept = [(TIP, vector(k), 5_000_000 * k, k) for k in range(1, 251)]
    for entry in kept:
        writer.write(*entry)
    writer.flush()
    writer.write(TIP, vector(251), 5_000_000 * 251, 251)  # in the open chunk: lost
    dead = tmp_path / "split"
    shutil.copytree(live, dead)
    writer.close()
    files = sorted(p.name for p in dead.glob("*.mcap"))
    assert len(files) == 3
    firsts = {name: (dead / name).read_bytes() for name in files[:-1]}
    report = reindex(dead)
    assert report.rewritten == (files[-1],)
    assert all((dead / name).read_bytes() == data for name, data in firsts.items())
    assert recorded(dead) == kept
    assert (
        len(yaml.safe_load((dead / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["files"]) == 3
    )


def test_what_is_not_a_bag_is_one_line(tmp_path):
    with pytest.raises(BagNotFoundError, match="no bag at"):
        reindex(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(EmptyBagError, match="holds no .mcap file"):
        reindex(tmp_path / "empty")


def test_ros2_bag_reindex_as_typed_then_info_succeeds(tmp_path):
    dead, kept, _ = killed_bag(tmp_path)
    info = subprocess.run([ROS2, "bag", "info", str(dead)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 1 and "not finalized" in info.stderr
    done = subprocess.run([ROS2, "bag", "reindex", str(dead)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"reindexed {dead}: recovered 600 messages")
    assert "session_0.mcap: session_0.mcap ends without an MCAP footer" in done.stdout
    info = subprocess.run([ROS2, "bag", "info", str(dead)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    assert "Messages:          600\n" in info.stdout
    missing = subprocess.run(
        [ROS2, "bag", "reindex", str(tmp_path / "nope")], capture_output=True, text=True, timeout=60
    )
    assert missing.returncode == 2 and "does not exist" in missing.stderr
