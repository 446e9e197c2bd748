"""The recorder's decisions in-process (RecorderSession, StopSignals): real MCAP bytes on disk.

Which topics are subscribed to, the stamps each message is logged with, splits by duration and
size, the finalization line, the beam's parameters in custom_data, a write that fails on a file
size limit (a real EFBIG from the kernel, the in-process stand-in for a full disk), and SIGINT /
SIGTERM as a stop request that is ignored while the bag is finalized. The process tests
(tests/identification/test_identification_nodes.py) keep what needs DDS and a signal from outside.
"""

from __future__ import annotations

import os
import resource
import signal

import pytest
import yaml

import acld_bag as bag
from acld_bag.errors import BagExistsError
from acld_core.aligned_signals import decode_vector3_stamped, encode_vector3_stamped
from acld_core.stop_signals import StopSignals
from acld_identification.recorder_session import RecorderSession, RecordSelection

TIP = "/acld/tip_displacement"
VECTOR = "geometry_msgs/msg/Vector3Stamped"
T0 = 1_700_000_000_000_000_000  # a receive time, ns
PERIOD = 5_000_000  # 200 Hz, ns


def _tip(k: int) -> bytes:
    """Sample k at 200 Hz: stamp k * 5 ms, z = 1e-6 k m."""
    return encode_vector3_stamped(k * PERIOD, 0.0, 0.0, 1e-6 * k, "tip")


def _session(tmp_path, name="session", **kwargs) -> RecorderSession:
    session = RecorderSession(tmp_path / name, **kwargs)
    for topic, type_name in session.contract_topics():
        session.track(topic, type_name)
    return session


def test_topics_the_node_form_and_the_ros2_bag_form_subscribe_to(tmp_path):
    graph = [
        ("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"], 3),
        ("/diagnostics", ["diagnostic_msgs/msg/DiagnosticArray"], 2),
        ("/lab/notes", ["std_msgs/msg/String"], 1),
        ("/lab/_hidden", ["std_msgs/msg/String"], 1),
        ("/lab/silent", ["std_msgs/msg/String"], 0),  # no publisher: no QoS to match yet
        ("/lab/service", ["example_interfaces/srv/AddTwoInts"], 1),
        (TIP, [VECTOR], 1),
    ]
    node_form = _session(tmp_path, "node")  # the contract topics are tracked from the start
    assert node_form.to_subscribe(graph) == [
        ("/parameter_events", "rcl_interfaces/msg/ParameterEvent"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ]
    by_regex = RecordSelection(regex="^/lab/", exclude_topics=("/lab/service",), contract=False)
    assert RecorderSession(tmp_path / "regex", by_regex).to_subscribe(graph) == [
        ("/lab/notes", "std_msgs/msg/String")
    ]
    everything = RecordSelection(all_topics=True, include_hidden=True, exclude_regex="notes", contract=False)
    assert [t for t, _ in RecorderSession(tmp_path / "all", everything).to_subscribe(graph)] == [
        "/parameter_events",
        "/diagnostics",
        "/lab/_hidden",
        TIP,
    ]


def test_the_contract_topics_are_subscribed_at_start_with_the_laser_topic_last(tmp_path):
    # Rule 1 of the lockstep start: whoever sees the laser subscription has matched the others.
    topics = [topic for topic, _ in RecorderSession(tmp_path / "node").contract_topics()]
    assert topics[-1] == TIP
    assert set(topics) == {TIP, "/acld/control_voltage", "/acld/speaker", "/acld/applied_voltage", "/clock"}
    two = RecordSelection(topics=(TIP, "/acld/speaker"), contract=False)  # ros2 bag record TIP SPEAKER
    assert [t for t, _ in RecorderSession(tmp_path / "two", two).contract_topics()] == ["/acld/speaker", TIP]


def test_messages_are_written_untouched_with_their_stamps(tmp_path):
    session = _session(tmp_path)
    asked = []

    def offered():
        asked.append(True)
        return [bag.qos_profile(depth=10)]

    assert not session.record(TIP, _tip(0), 0, offered)  # sim time before /clock: not written
    for k in range(1, 201):
        assert session.record(TIP, _tip(k), T0 + k * PERIOD + 700_000, offered)
    assert len(asked) == 1 and session.received == 200
    line = session.finish()
    assert line.startswith(f"recorded 200 messages to {tmp_path / 'session'} (")
    messages = list(bag.BagReader(tmp_path / "session").messages())
    assert [m.data for m in messages] == [_tip(k) for k in range(1, 201)]
    assert [m.publish_time_ns for m in messages] == [k * PERIOD for k in range(1, 201)]
    assert [m.log_time_ns for m in messages] == [T0 + k * PERIOD + 700_000 for k in range(1, 201)]
    assert decode_vector3_stamped(messages[-1].data) == (200 * PERIOD, 0.0, 0.0, pytest.approx(2e-4))
    topic = bag.read_info(tmp_path / "session").topic(TIP)
    assert topic.message_count == 200 and topic.offered_qos_profiles[0]["depth"] == 10
    assert not session.record(TIP, _tip(201), T0 + 201 * PERIOD)  # finalized: nothing more


def test_an_existing_bag_is_never_overwritten(tmp_path):
    (tmp_path / "session").mkdir()
    with pytest.raises(BagExistsError, match="already exists; refusing to overwrite it"):
        RecorderSession(tmp_path / "session")


@pytest.mark.parametrize(
    ("split", "files"), [({"max_bag_duration_s": 1}, 4), ({"max_bag_size": 20_000}, None)]
)
def test_splits_by_duration_and_size_read_back_whole(tmp_path, split, files):
    session = _session(tmp_path, **split)
    n = 700  # 3.5 s at 200 Hz
    for k in range(n):
        session.record(TIP, _tip(k), T0 + k * PERIOD)
    session.finish()
    storage = sorted((tmp_path / "session").glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    if files is not None:
        assert len(storage) == files  # 0-1 s, 1-2 s, 2-3 s, 3-3.5 s
    else:
        assert len(storage) > 1 and all(f.stat().st_size < 20_000 + 3 * (1 << 20) for f in storage)
    metadata = yaml.safe_load((tmp_path / "session" / "metadata.yaml").read_text())
    listed = metadata["rosbag2_bagfile_information"]["relative_file_paths"]
    assert listed == [p.name for p in storage]
    messages = list(bag.BagReader(tmp_path / "session").messages())
    assert [m.data for m in messages] == [_tip(k) for k in range(n)]


def test_the_beam_parameters_go_to_custom_data_newest_first(tmp_path):
    session = _session(tmp_path, custom_data={"operator": "lab"})
    session.note_parameters("/acld_beam", {"temperature_c": 35.0, "treatment": "acld", "seed": 3})
    # The answer to the question asked at start arrives after the event: the event is newer.
    session.note_parameters("acld_beam", {"temperature_c": 20.0, "stack": "paper"}, newer=False)
    session.note_parameters("/acld_speaker", {"temperature_c": 99.0})  # not the beam's
    session.note_parameters("/acld_beam", {"clock": None})  # a type the bag does not keep
    session.record(TIP, _tip(1), T0)
    session.finish()
    custom = yaml.safe_load((tmp_path / "session" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]["custom_data"]
    assert {k: v for k, v in custom.items() if not k.startswith("acld_recording.")} == {
        "operator": "lab",
        "acld_beam.temperature_c": "35.0",
        "acld_beam.treatment": "acld",
        "acld_beam.stack": "paper",
    }
    assert custom["acld_recording.time"] == "wall" and custom["acld_recording.missing_samples"] == "0"


@pytest.fixture
def file_size_limit():
    """Limit the size of every file this process writes (RLIMIT_FSIZE); a write past it fails
    with EFBIG, as a write on a full disk fails with ENOSPC. Restored after the test."""
    previous_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    previous = resource.getrlimit(resource.RLIMIT_FSIZE)

    def limit(n_bytes: int) -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, previous[1]))

    try:
        yield limit
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, previous)
        signal.signal(signal.SIGXFSZ, previous_handler)


def test_a_failed_write_stops_the_recording_and_the_prefix_stays_readable(tmp_path, file_size_limit):
    session = RecorderSession(tmp_path / "session", chunk_period_s=0.001)
    session.track(TIP, VECTOR)
    file_size_limit(64 * 1024)
    written = 0
    for k in range(20_000):
        if not session.record(TIP, _tip(k), T0 + k * PERIOD):
            break
        written += 1
        session.tick()
    assert not session.recording and 0 < written < 20_000
    assert session.failure == (
        f"recording to {tmp_path / 'session'} stopped at message {written + 1}, whose write failed: "
        "File too large"
    )
    assert not session.record(TIP, _tip(0), T0)  # nothing more after the failure
    line = session.finish()  # the summary does not fit either
    assert line.startswith(f"error: {session.failure}; finalizing failed too: File too large; ")
    assert "the bag is not finalized, readable: " in line
    file_size_limit(resource.RLIM_INFINITY)
    readable = list(bag.BagReader(tmp_path / "session", allow_truncated=True).messages())
    # The message whose write raised may be whole on disk (its chunk fitted, the index after
    # it did not), never more.
    assert 0 < len(readable) <= written + 1
    assert [m.data for m in readable] == [_tip(k) for k in range(len(readable))]


def test_stop_signals_are_requests_and_are_held_while_finalizing():
    before = signal.getsignal(signal.SIGINT)
    with StopSignals() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested  # delivered on return from os.kill, in this (main) thread
        held = StopSignals()  # a fresh request flag, same handlers
        with held, held.held():
            os.kill(os.getpid(), signal.SIGINT)  # ignored: no KeyboardInterrupt, no request
        assert not held.requested
    assert signal.getsignal(signal.SIGINT) is before
