"""Faults: a node of the running graph is killed (SIGKILL) or interrupted, and the others cope.

* The controller dies: the beam's watchdog puts the actuator at 0 V within
  ``watchdog_timeout_s`` of sample time, holds it there, and a restarted controller takes over.
* The beam dies: the controller says in /diagnostics that its input is stale and commands
  nothing harmful (nothing, or 0 V).
* The recorder dies: the bag is readable up to its last closed chunk, and ``ros2 bag info``
  says that it was not finalized; ``ros2 bag reindex`` finalizes it. Ctrl-C on the terminal
  (SIGINT to the whole process group) finalizes it. A recorder stopped for 4 s (SIGSTOP)
  reports exactly the samples it lost.

Times are judged in samples (the beam's sample clock), never against the wall clock.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Vector3Stamped
from robustness_graph import (
    APPLIED,
    SPEAKER,
    TIP,
    VOLTAGE,
    Timed,
    diagnostics_collector,
    latest,
    start,
    statuses,
)
from support import readable_tips

from acld_ros.topics import stamp_to_ns

pytestmark = pytest.mark.ros

FS = 200.0
WATCHDOG_S = 0.2
#: How long the stalled recorder is stopped, s (800 samples at 200 Hz).
STALL_S = 4.0


def kill(process) -> None:
    """SIGKILL to the process group (``ros2 run`` and its node): no cleanup of any kind."""
    process.signal(signal.SIGKILL)
    assert process.wait(10.0) is not None, "the process survived SIGKILL"


def stamps_and_values(samples: Timed, axis: str = "x", since: float = -math.inf) -> list[tuple[int, float]]:
    """(stamp ns, value) of the messages the probe received at or after monotonic time ``since``."""
    return [(stamp_to_ns(m.header.stamp), getattr(m.vector, axis)) for m in samples.since(since)]


def test_beam_watchdog_zeroes_the_actuator_when_the_controller_is_killed_and_a_new_one_takes_over(
    launch, ros
):
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    diagnostics = diagnostics_collector(ros)
    start(launch, "speaker", signal="sine", amplitude_n=0.001, frequency_hz=7.0)
    beam = start(launch, "beam", watchdog_timeout_s=WATCHDOG_S, sensor_noise_m=2e-6, voltage_limit_v=150.0)
    controller = start(launch, "hinf", name="controller1")
    assert ros.spin_until(lambda: len(volts) >= 200, 90.0), launch.logs()
    # The beam's own match with the controller can come a DDS announcement period after the
    # probe's (about 2 s here, more on a loaded machine): wait for its applied voltage.
    reached = ros.spin_until(lambda: any(v != 0.0 for _, v in stamps_and_values(applied)), 30.0)
    assert reached, "the controller never reached the beam"
    ros.spin_for(0.5)

    kill(controller)
    killed_at = time.monotonic()
    # Wait until the beam has applied 0 V for a whole watchdog period and more.
    limit = math.ceil(WATCHDOG_S * FS)

    def zero_run():
        recent = [v for _, v in stamps_and_values(applied)[-2 * limit :]]
        return len(recent) == 2 * limit and all(v == 0.0 for v in recent)

    assert ros.spin_until(zero_run, 20.0), stamps_and_values(applied)[-5:]
    last_stamp, last_value = stamps_and_values(volts)[-1]
    sequence = stamps_and_values(applied)
    # The applied voltage of sample k is reported stamped t_k; find the last commanded sample.
    start_index = next(i for i, (stamp, _) in enumerate(sequence) if stamp >= last_stamp)
    tail = [v for _, v in sequence[start_index:]]
    first_zero = tail.index(0.0)
    assert all(v == 0.0 for v in tail[first_zero:]), "the actuator left 0 V with no controller"
    # The watchdog counts whole samples without a valid command: ceil(timeout * rate) of them.
    assert first_zero <= limit + 2, (
        f"the last command (t = {last_stamp / 1e9:.3f} s, {last_value:.3g} V) was held for "
        f"{first_zero} samples; the watchdog allows {limit}"
    )
    status = ros.spin_until(
        lambda: (s := latest(diagnostics, "acld_beam")) and s[2]["watchdog_active"] == "True" and s, 5.0
    )
    assert status, latest(diagnostics, "acld_beam")
    assert int(status[2]["watchdog_trips"]) >= 1
    assert status[0] >= 1, "a tripped watchdog is at least a warning"

    # A killed publisher stays in the beam's graph until its DDS lease ends (5 s with the
    # project's profile); while it and the new controller are both there, the beam's
    # refuse-multiple policy holds 0 V. A user restarts after the beam counts no source.
    gone = ros.spin_until(
        lambda: (s := latest(diagnostics, "acld_beam")) and s[2]["voltage_publishers"] == "0", 60.0
    )
    assert gone, latest(diagnostics, "acld_beam")

    # A new controller: the beam follows it again, sample for sample.
    restarted = time.monotonic()
    start(launch, "hinf", name="controller2")
    # Once the beam is matched with the new controller (see above), 2 s of following it.
    taken_over = ros.spin_until(lambda: any(m.vector.x != 0.0 for m in applied.since(restarted)), 90.0)
    assert taken_over, launch.logs()
    following = time.monotonic()
    assert ros.spin_until(lambda: len(volts.since(following)) >= 400, 90.0), launch.logs()
    # In realtime the beam applies the newest command at each tick (the answer to sample k, or
    # the one before when it came late): every voltage applied is one the new controller sent.
    commands = {m.vector.x for m in volts.since(restarted)}
    followed = [m.vector.x for m in applied.since(restarted)[-200:]]
    foreign = [v for v in followed if v not in commands]
    assert len(foreign) <= 2, f"{len(foreign)} of {len(followed)} applied voltages were not commanded"
    assert any(v != 0.0 for v in followed)
    status = ros.spin_until(
        lambda: (s := latest(diagnostics, "acld_beam")) and s[2]["watchdog_active"] == "False" and s, 5.0
    )
    assert status, latest(diagnostics, "acld_beam")
    assert beam.alive()
    assert killed_at < restarted


def test_controller_reports_stale_input_and_commands_nothing_harmful_when_the_beam_is_killed(launch, ros):
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    tips = Timed(ros, Vector3Stamped, TIP)
    diagnostics = diagnostics_collector(ros)
    beam = start(launch, "beam")
    controller = start(launch, "hinf", voltage_limit_v=100.0)
    assert ros.spin_until(lambda: len(volts) >= 200, 90.0), launch.logs()
    kill(beam)
    killed_at = time.monotonic()
    # The beam stamps sample k with its wall-clock instant and publishes it at or after it: no
    # sample it sent is stamped after its death.
    died_by_ns = time.time_ns()
    ros.spin_for(4.0)
    # (A killed participant stays in the DDS graph until its lease expires, so the graph cannot
    # tell; samples can.) Any tip sample now comes from another graph on this domain.
    stray = tips.since(killed_at + 0.5)
    assert not stray, (
        f"{len(stray)} tip samples from another graph on ROS domain {os.environ['ROS_DOMAIN_ID']}"
    )
    assert controller.alive(), launch.logs()
    # What the controller commanded is judged by the sample each voltage answers (its stamp),
    # not by when the probe got it: an answer to a sample the beam sent before it died can
    # reach the probe late (a reliable writer repairing a lost packet, a starved process).
    # A command without a beam answers no sample: stamped after the death, or a stamp answered
    # twice.
    answered = stamps_and_values(volts)
    after = stamps_and_values(volts, since=killed_at + 0.5)
    invented = [(stamp, v) for stamp, v in after if stamp > died_by_ns and v != 0.0]
    assert not invented, f"{len(invented)} voltages commanded with no beam, e.g. {invented[:3]}"
    stamps = [stamp for stamp, _ in answered]
    assert len(stamps) == len(set(stamps)), "a sample answered twice"
    reports = statuses(diagnostics, "acld_controller")
    assert reports, "the controller published no diagnostics"
    level, message, values = reports[-1]
    text = (message + " " + " ".join(values)).lower()
    assert level >= 1 and any(word in text for word in ("stale", "no input", "no sample", "no tip")), (
        f"no stale-input report with the beam dead for 4 s: level {level}, {message!r}, {values}"
    )


def test_killed_recorder_leaves_a_bag_readable_up_to_its_last_chunk_and_reindex_recovers_it(
    launch, ros, tmp_path
):
    from rclpy.serialization import deserialize_message

    import acld_bag as bag

    tips = Timed(ros, Vector3Stamped, TIP)
    output = tmp_path / "killed"
    start(launch, "speaker", signal="white", amplitude_n=0.01)
    start(launch, "beam")
    recorder = start(launch, "record", output=str(output))
    assert ros.spin_until(lambda: output.exists() and len(tips) >= 200, 30.0), launch.logs()
    ros.spin_for(4.0)
    kill(recorder)
    killed_at = time.monotonic()

    info = bag.read_info(output)
    assert not info.finalized and info.problem
    with pytest.raises(bag.TruncatedBagError):
        bag.read_messages(output)
    messages, _ = bag.read_messages(output, allow_truncated=True)
    recorded = [
        stamp_to_ns(deserialize_message(m.data, Vector3Stamped).header.stamp)
        for m in messages
        if m.topic == TIP
    ]
    speaker_count = sum(1 for m in messages if m.topic == SPEAKER)
    assert recorded and speaker_count, bag.format_info(info)
    # What was recorded is an unbroken run of what the beam published (the probe saw it too)...
    assert all(b > a for a, b in itertools.pairwise(recorded))
    seen = [stamp_to_ns(m.header.stamp) for _, m in tips.items]
    inside = [stamp for stamp in seen if recorded[0] <= stamp <= recorded[-1]]
    assert inside and set(inside) <= set(recorded), "samples missing inside the recorded span"
    # ...and it reaches to within two chunk periods (1 s each) plus the flush timer of the kill.
    on_disk_by = [stamp_to_ns(m.header.stamp) for when, m in tips.items if when < killed_at - 2.5]
    assert recorded[-1] >= on_disk_by[-1], "messages of closed chunks are missing"

    result = subprocess.run(["ros2", "bag", "info", str(output)], capture_output=True, text=True, timeout=60)
    text = result.stdout + result.stderr
    assert "Traceback" not in text, text
    assert "not finalized" in text.lower(), text

    # `ros2 bag reindex` makes it a finalized bag that rosbags opens, with every message read above.
    from rosbags.highlevel import AnyReader

    done = subprocess.run(
        ["ros2", "bag", "reindex", str(output)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout.startswith(f"reindexed {output}: recovered"), done
    assert bag.read_info(output).finalized
    with AnyReader([output]) as reader:
        count = sum(1 for _ in reader.messages())
    assert count == len(messages)
    reindexed, _ = bag.read_messages(output)
    assert [(m.topic, m.data, m.log_time_ns) for m in reindexed] == [
        (m.topic, m.data, m.log_time_ns) for m in messages
    ]


def test_a_stalled_recorder_reports_every_sample_it_could_not_record(launch, ros, tmp_path):
    """SIGSTOP for STALL_S: tip samples published meanwhile are lost to the bag (the writer's
    history is 10 deep, the stopped process's socket buffers hold some more), and the bag,
    ``ros2 bag info``, the recorder's line and /diagnostics say how many, exactly the ones
    missing."""
    from rclpy.serialization import deserialize_message

    import acld_bag as bag
    from acld_bag.recording_gaps import gaps_from_custom_data

    tips = Timed(ros, Vector3Stamped, TIP)
    diagnostics = diagnostics_collector(ros)
    output = tmp_path / "stalled"
    start(launch, "beam")
    recorder = start(launch, "record", output=str(output))
    assert ros.spin_until(lambda: output.exists() and len(tips) >= 200, 30.0), launch.logs()
    ros.spin_for(1.0)
    # The node itself: `ros2 run` puts the node it starts in a process group of its own.
    (node_pid,) = map(int, Path(f"/proc/{recorder.pid}/task/{recorder.pid}/children").read_text().split())
    os.killpg(node_pid, signal.SIGSTOP)
    ros.spin_for(STALL_S)
    os.killpg(node_pid, signal.SIGCONT)
    ros.spin_for(2.0)

    def reported():
        status = latest(diagnostics, "acld_recorder")
        values = status[2] if status is not None else {}
        return int(values.get("missing_samples", 0)) > 0 and int(values.get("stalls", 0)) >= 1 and status

    warned = ros.spin_until(reported, 10.0)
    assert warned and warned[0] == 1 and "samples missing" in warned[1], latest(diagnostics, "acld_recorder")
    assert "stalled" in warned[1]
    assert recorder.stop() == 0, launch.logs()
    assert "samples missing in" in recorder.log_path.read_text()

    messages, info = bag.read_messages(output, [TIP])
    recorded = [stamp_to_ns(deserialize_message(m.data, Vector3Stamped).header.stamp) for m in messages]
    grid = range(recorded[0], recorded[-1] + 1, 5_000_000)
    absent = sorted(set(grid) - set(recorded))
    # What is lost depends on how much the stopped process's socket buffers held (a fresh-clone
    # run lost 140 of 400 samples in a 2 s stall): some, never a given number.
    assert absent, "the stall lost nothing: the test did not stall the recorder"
    table = [g for g in gaps_from_custom_data(info.custom_data) if g.topic == TIP]
    assert sum(g.missing for g in table) == len(absent)
    assert all(any(g.after_ns < t < g.before_ns for g in table) for t in absent)
    shown = subprocess.run(["ros2", "bag", "info", str(output)], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "Gaps:" in shown.stdout and "/acld/tip_displacement:" in shown.stdout


def test_ctrl_c_on_the_terminal_finalizes_the_bag(launch, ros, tmp_path):
    """A terminal sends SIGINT to the whole group: ``ros2 run`` and the recorder both get it."""
    import acld_bag as bag

    output = tmp_path / "interrupted"
    start(launch, "speaker", signal="white", amplitude_n=0.01)
    start(launch, "beam")
    recorder = start(launch, "record", output=str(output))

    assert ros.spin_until(lambda: readable_tips(output) > 0, 30.0), launch.logs()
    ros.spin_for(1.0)
    recorder.signal(signal.SIGINT)
    code = recorder.wait(30.0)
    log = recorder.output()
    assert "Traceback" not in log, log
    assert code == 0, log
    info = bag.read_info(output)
    assert info.finalized, bag.format_info(info)
    assert info.topic(TIP).message_count > 0
