"""Malformed messages on every input topic: refused or handled, counted in /diagnostics, no crash.

Inputs and who reads them: ``/acld/control_voltage`` and ``/acld/speaker`` (the beam),
``/acld/tip_displacement`` (the controller, the recorder, the identifier), ``/clock`` (the
speaker under sim time). Each is sent NaN, infinities, huge values, stamps that jump back or
far ahead, duplicate stamps, bytes that are not CDR at all, and a burst of 10,000 messages.
What must hold: the node is alive afterwards and still does its job, every voltage that reaches
the actuator is finite and within the limit, and what was refused is counted in /diagnostics.

The beam's voltage guard is first checked on the simulator core with hypothesis against a
reference of the rules (the node is only a shell around it).
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import time

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from robustness_graph import (
    APPLIED,
    CLOCK,
    DT_NS,
    MODES,
    SPEAKER,
    TIP,
    VOLTAGE,
    Timed,
    diagnostics_collector,
    latest,
    simulated_signals,
    start,
    vector,
    wait_status,
)
from rosgraph_msgs.msg import Clock
from support import readable_tips, wait_for

from acld_core.linsys import PlantModel
from acld_plant.simulator import BeamSimulator
from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, stamp_to_ns

#: Values no sensor or controller should send: not finite, or absurdly large but finite.
NON_FINITE = (math.nan, math.inf, -math.inf)
HUGE = (1e300, -1e300, 1.7e308, -1.7e308)
#: A publisher deep enough that a burst is not dropped on the sending side.
BURST_QOS = QoSProfile(depth=10_000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
BURST = 10_000
#: The latest stamp a builtin_interfaces/Time holds (int32 seconds): January 2038.
FAR_AHEAD_NS = (2**31 - 1) * 10**9
#: Bytes that are not a Vector3Stamped in CDR (empty, header only, a frame_id longer than the data).
GARBAGE = (
    b"",
    b"\x00\x01\x00\x00",
    b"\x00\x01\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00\xff\xff\xff\x7f" + b"a" * 9,
)


# --------------------------------------------------------------------------------------------
# Core: the voltage guard against a reference of its rules


def tiny_plant() -> PlantModel:
    w = 2 * math.pi * 7.0
    return PlantModel(
        A=[[0.0, 1.0], [-(w**2), -2 * 0.02 * w]], B=[[0.0, 0.0], [1.0, 0.01]], C=[[1.0, 0.0]], D=[[0.0, 0.0]]
    )


any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(NON_FINITE + HUGE),
    st.floats(min_value=-300.0, max_value=300.0),
)
events = st.lists(
    st.one_of(
        st.tuples(st.just("volt"), any_float),
        st.tuples(st.just("force"), any_float),
        st.tuples(st.just("limit"), st.floats(min_value=0.5, max_value=500.0)),
        st.tuples(st.just("step"), st.integers(min_value=1, max_value=30)),
    ),
    max_size=60,
)


@settings(max_examples=200, deadline=None)
@given(events=events, limit=st.floats(min_value=1.0, max_value=400.0), timeout_samples=st.integers(1, 20))
def test_applied_voltage_is_finite_within_the_limit_and_the_watchdog_rules_hold(
    events, limit, timeout_samples
):
    sim = BeamSimulator(
        tiny_plant(), sensor_noise_m=0.0, voltage_limit_v=limit, watchdog_timeout_s=timeout_samples / 200.0
    )
    held, last_valid_k, refused, clamped, refused_force = 0.0, None, 0, 0, 0
    for kind, value in events:
        if kind == "volt":
            accepted = sim.command_voltage(value)
            if not math.isfinite(value):
                assert not accepted
                refused += 1
            else:
                assert accepted
                if abs(value) > limit:
                    clamped += 1
                held = min(max(value, -limit), limit)
                last_valid_k = sim.sample_index
        elif kind == "force":
            assert sim.apply_speaker_force(value) == math.isfinite(value)
            refused_force += not math.isfinite(value)
        elif kind == "limit":
            limit = value
            sim.set_voltage_limit(limit)
            held = min(max(held, -limit), limit)
        else:
            for _ in range(value):
                k = sim.sample_index
                applied = sim.advance()
                expired = last_valid_k is not None and k - last_valid_k >= sim.watchdog_samples
                expected = 0.0 if (last_valid_k is None or expired) else held
                if expired:
                    held, last_valid_k = 0.0, None
                assert math.isfinite(applied) and abs(applied) <= limit
                assert applied == expected
    stats = sim.stats()
    assert (stats.refused_voltage, stats.clamped_voltage, stats.refused_speaker) == (
        refused,
        clamped,
        refused_force,
    )


def test_a_huge_but_finite_speaker_force_does_not_destroy_the_beam_state():
    """1.7e308 N is a finite float: whatever the beam does with it, its state must stay finite."""
    from acld_plant.beam import beam_model

    model = beam_model(treatment="acld", temperature_c=20.0, stack="paper", n_elements=5, tip_mass_kg=None)
    sim = BeamSimulator(model, sensor_noise_m=0.0)
    sim.apply_speaker_force(1.7e308)
    sim.advance()
    sim.apply_speaker_force(0.0)
    readings = []
    for _ in range(5):
        sim.advance()
        readings.append(sim.measure())
    assert all(math.isfinite(r) for r in readings), f"tip readings {readings} after a 1.7e308 N force"
    assert np.all(np.isfinite(sim.state))


# --------------------------------------------------------------------------------------------
# Nodes


def publish_spaced(ros, publisher, messages, spin_s: float = 0.01) -> None:
    """Publish one at a time, spinning in between (reliable, nothing dropped by the depth)."""
    for message in messages:
        publisher.publish(message)
        ros.spin_for(spin_s)


def counter(status, key: str) -> int:
    return int(float(status[2][key])) if status is not None and key in status[2] else -1


def now_ns(ros) -> int:
    return ros.node.get_clock().now().nanoseconds


@pytest.mark.ros
def test_beam_refuses_clamps_and_counts_bad_inputs_and_survives_a_burst(launch, ros):
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    tips = Timed(ros, Vector3Stamped, TIP)
    beam = start(launch, "beam", voltage_limit_v=100.0, watchdog_timeout_s=5.0)
    assert ros.spin_until(lambda: len(tips) >= 20, 30.0), launch.logs()
    voltage = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    speaker = ros.node.create_publisher(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    assert ros.spin_until(lambda: voltage.get_subscription_count() and speaker.get_subscription_count(), 10)
    before = wait_status(ros, diagnostics, "acld_beam", lambda s: "refused_inputs" in s[2], 10.0)
    assert before is not None, launch.logs()

    # The beam applies only answers to its own recent samples (the contract: a voltage carries
    # the stamp of the sample it answers), one per sample, in order: each probe answers the
    # newest sample, a sample no earlier probe answered.
    answered = [0]

    def answer(x: float) -> Vector3Stamped:
        assert ros.spin_until(
            lambda: tips.items and stamp_to_ns(tips.items[-1][1].header.stamp) > answered[0], 5.0
        )
        answered[0] = stamp_to_ns(tips.items[-1][1].header.stamp)
        return vector(answered[0], x=x)

    def publish_answers(publisher, values) -> None:
        for value in values:
            publisher.publish(answer(value))
            ros.spin_for(0.01)

    t = now_ns(ros)
    publish_answers(voltage, [42.0, *NON_FINITE, *HUGE])
    odd_stamps = [
        vector(0, x=10.0),
        vector(t - 10**12, x=11.0),
        vector(FAR_AHEAD_NS, x=12.0),
        vector(t + 1, x=13.0),  # off the beam's sample grid
    ]
    bad_forces = [vector(t + k, z=v) for k, v in enumerate(NON_FINITE)]
    publish_spaced(ros, voltage, odd_stamps)
    publish_spaced(ros, speaker, bad_forces)
    publish_spaced(ros, voltage, GARBAGE)
    publish_spaced(ros, speaker, GARBAGE)
    sent_at = time.monotonic()

    def counted():
        status = latest(diagnostics, "acld_beam")
        return (
            counter(status, "refused_inputs") - counter(before, "refused_inputs") >= len(NON_FINITE)
            and counter(status, "refused_speaker") - counter(before, "refused_speaker") >= len(bad_forces)
            and counter(status, "forged_inputs") - counter(before, "forged_inputs") >= len(odd_stamps)
            and status
        )

    after = ros.spin_until(counted, 10.0)
    assert after, f"bad inputs not counted: before {before}, after {latest(diagnostics, 'acld_beam')}"
    assert counter(after, "refused_inputs") - counter(before, "refused_inputs") == len(NON_FINITE)
    assert counter(after, "refused_speaker") - counter(before, "refused_speaker") == len(bad_forces)
    assert counter(after, "clamped_inputs") - counter(before, "clamped_inputs") == len(HUGE)
    assert counter(after, "forged_inputs") - counter(before, "forged_inputs") == len(odd_stamps)
    # Forged stamps change nothing: the last valid answer (-1.7e308 V, clamped) still holds.
    assert ros.spin_until(lambda: len(applied.since(sent_at)) >= 5, 5.0)
    assert [m.vector.x for m in applied.since(sent_at)[2:5]] == [-100.0] * 3
    volts = [m.vector.x for _, m in applied.items]
    assert all(math.isfinite(v) and abs(v) <= 100.0 for v in volts), sorted(volts)[:3] + sorted(volts)[-3:]
    assert 100.0 in volts and -100.0 in volts, "the huge commands were clamped to the limit"

    # A burst of 10,000 commands, every fourth not finite, none answering a sample of the
    # beam's: the beam keeps sampling and refuses them as forged.
    burst = ros.node.create_publisher(Vector3Stamped, VOLTAGE, BURST_QOS)
    ros.spin_until(lambda: burst.get_subscription_count(), 10.0)
    values = [math.nan if k % 4 == 0 else (-1) ** k * 1e6 for k in range(BURST)]
    t = now_ns(ros)
    for k, value in enumerate(values):
        burst.publish(vector(t + 1 + 2 * k, x=value))  # odd nanoseconds: never on the 5 ms grid
        if k % 500 == 0:
            ros.executor.spin_once(timeout_sec=0)
    burst_done = time.monotonic()
    assert ros.spin_until(lambda: len(tips.since(burst_done)) >= 100, 20.0), launch.logs()
    assert beam.alive(), launch.logs()
    final = wait_status(
        ros,
        diagnostics,
        "acld_beam",
        lambda s: counter(s, "forged_inputs") > counter(after, "forged_inputs"),
        10,
    )
    forged = counter(final, "forged_inputs") - counter(after, "forged_inputs")
    # Reliable, keep-last 10 at the beam: some of the burst may be overwritten before it is
    # read, but every one that was read is refused as forged, none refused or clamped as a value.
    assert 1 <= forged <= BURST, final
    assert counter(final, "refused_inputs") == counter(after, "refused_inputs")
    assert counter(final, "clamped_inputs") == counter(after, "clamped_inputs")
    volts = [m.vector.x for _, m in applied.items]
    assert all(math.isfinite(v) and abs(v) <= 100.0 for v in volts)
    tip_values = [m.vector.z for _, m in tips.items]
    assert all(math.isfinite(v) for v in tip_values)


@pytest.mark.ros
def test_beam_survives_a_huge_speaker_force(launch, ros):
    tips = Timed(ros, Vector3Stamped, TIP)
    beam = start(launch, "beam")
    assert ros.spin_until(lambda: len(tips) >= 20, 30.0), launch.logs()
    speaker = ros.node.create_publisher(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    ros.spin_until(lambda: speaker.get_subscription_count(), 10.0)
    speaker.publish(vector(now_ns(ros), z=1.7e308))
    ros.spin_for(0.05)
    speaker.publish(vector(now_ns(ros), z=0.0))
    sent = time.monotonic()
    assert ros.spin_until(lambda: len(tips.since(sent)) >= 40, 10.0), launch.logs()
    later = [m.vector.z for m in tips.since(sent)]
    assert beam.alive()
    assert all(math.isfinite(z) for z in later), f"tip displacement after a 1.7e308 N force: {later[:5]}"


@pytest.mark.ros
def test_lockstep_beam_counts_duplicate_backward_and_future_stamps_as_stale(launch, ros):
    """In lockstep only the answer stamped t_k counts: every other stamp is stale and ignored."""
    samples = 120
    pub = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    applied = ros.collect(Vector3Stamped, APPLIED, SIGNAL_QOS)
    diagnostics = diagnostics_collector(ros)
    injected = 0

    def on_tip(msg):
        nonlocal injected
        stamp = stamp_to_ns(msg.header.stamp)
        k = stamp // DT_NS
        if k > samples:
            return
        pub.publish(vector(stamp, x=float(k)))  # the good answer u_k = k volts
        if k % 10 == 0:  # then junk for the same step, none of which may be applied
            for junk in (stamp, stamp - 3 * DT_NS, FAR_AHEAD_NS, 0):
                pub.publish(vector(junk, x=-999.0))
                injected += 1

    ros.node.create_subscription(Vector3Stamped, TIP, on_tip, SIGNAL_QOS)
    start(launch, "beam", clock="lockstep", lockstep_wait_for="control_voltage", lockstep_timeout_s=2.0)
    assert ros.spin_until(lambda: len(applied) >= samples, 60.0), launch.logs()
    by_step = {stamp_to_ns(m.header.stamp) // DT_NS: m.vector.x for m in applied}
    assert [by_step[k] for k in range(1, samples)] == [float(k) for k in range(1, samples)]
    status = wait_status(ros, diagnostics, "acld_beam", lambda s: int(s[2]["samples"]) >= samples, 10.0)
    assert status is not None
    # Each junk message arrives while step k or k + 1 is awaited and is not that step's first
    # answer: every one is stale, and nothing else is.
    status = wait_status(ros, diagnostics, "acld_beam", lambda s: int(s[2]["stale_inputs"]) >= injected, 10.0)
    assert status is not None, latest(diagnostics, "acld_beam")
    assert int(status[2]["stale_inputs"]) == injected == 4 * (samples // 10)


@pytest.mark.ros
def test_controller_handles_bad_tip_samples_and_keeps_controlling(launch, ros):
    diagnostics = diagnostics_collector(ros)
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    start(launch, "speaker", signal="sine", amplitude_n=0.0005, frequency_hz=7.0)
    start(launch, "beam", voltage_limit_v=150.0, watchdog_timeout_s=0.1)
    controller = start(launch, "hinf", voltage_limit_v=100.0)
    assert ros.spin_until(lambda: len(volts) >= 200, 90.0), launch.logs()
    tip = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    ros.spin_until(lambda: tip.get_subscription_count() >= 1, 10.0)
    before = wait_status(ros, diagnostics, "acld_controller", lambda s: "rejected_samples" in s[2], 10)
    assert before is not None

    def stamp_now():
        return now_ns(ros)

    nan_like = [vector(stamp_now() + k * DT_NS, z=v) for k, v in enumerate(NON_FINITE)]
    publish_spaced(ros, tip, nan_like)
    # Bytes that are not CDR, from a publisher of their own: the middleware drops them, and
    # (Fast DDS of these wheels) drops every later message of the same writer too.
    junk = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    ros.spin_until(lambda: junk.get_subscription_count() >= 1, 10.0)
    publish_spaced(ros, junk, GARBAGE)
    t = stamp_now()
    publish_spaced(ros, tip, [vector(t - 10 * 10**9, z=1e-4), vector(t, z=1e-4), vector(t, z=1e-4)])

    def refused(s) -> int:
        """Samples refused for their value (rejected) or stamp (the input guard: these are
        stamped with the probe's clock, off the beam's sample grid)."""
        return counter(s, "rejected_samples") + counter(s, "input_dropped_samples")

    sent = len(nan_like) + 3
    status = wait_status(
        ros, diagnostics, "acld_controller", lambda s: refused(s) - refused(before) >= sent, 10.0
    )
    assert status is not None, f"NaN samples not counted: {latest(diagnostics, 'acld_controller')}"
    assert refused(status) - refused(before) == sent

    # Huge displacements: refused, or saturated; counted either way. Stamped a few samples
    # ahead, each on a sample of its own, so that none is older than a beam sample the
    # controller has just taken (that one would only count as out of order).
    ahead = stamp_now() + 2 * DT_NS
    publish_spaced(ros, tip, [vector(ahead + k * DT_NS, z=v) for k, v in enumerate(HUGE)])
    counted = wait_status(
        ros,
        diagnostics,
        "acld_controller",
        lambda s: refused(s) + counter(s, "saturation_count")
        >= refused(status) + counter(status, "saturation_count") + len(HUGE),
        10.0,
    )
    assert counted is not None, f"huge samples not counted: {latest(diagnostics, 'acld_controller')}"
    # A stamp in 2038 (the largest a Time holds), then the beam's own samples go on.
    publish_spaced(ros, tip, [vector(FAR_AHEAD_NS, z=1e-4)])
    injected_at = time.monotonic()
    ros.spin_until(lambda: len(volts.since(injected_at)) >= 400, 10.0)
    answers = [m.vector.x for m in volts.since(injected_at)]
    assert controller.alive(), launch.logs()
    every = [m.vector.x for _, m in volts.items]
    assert all(math.isfinite(v) and abs(v) <= 100.0 for v in every), "a voltage left the limit or was NaN"
    assert all(math.isfinite(m.vector.x) and abs(m.vector.x) <= 150.0 for _, m in applied.items)
    assert len(answers) >= 400, (
        f"the controller answered {len(answers)} of the beam's samples after one sample stamped far "
        f"ahead; diagnostics {latest(diagnostics, 'acld_controller')}"
    )

    # A burst of 10,000 samples: each newer than the last, all answered or counted.
    burst = ros.node.create_publisher(Vector3Stamped, TIP, BURST_QOS)
    ros.spin_until(lambda: burst.get_subscription_count() >= 1, 10.0)
    t = stamp_now()
    for k in range(BURST):
        burst.publish(vector(t + k * DT_NS, z=1e-5 * math.sin(k / 5)))
        if k % 500 == 0:
            ros.executor.spin_once(timeout_sec=0)
    ros.spin_for(1.0)
    assert controller.alive(), launch.logs()
    assert all(math.isfinite(m.vector.x) and abs(m.vector.x) <= 100.0 for _, m in volts.items)


@pytest.mark.ros
def test_speaker_answers_every_clock_even_odd_ones(launch, ros):
    forces = ros.collect(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    diagnostics = diagnostics_collector(ros)
    speaker = start(
        launch, "speaker", use_sim_time="true", signal="white", amplitude_n=0.1, force_limit_n=0.3
    )
    clock = ros.node.create_publisher(Clock, CLOCK, SIGNAL_QOS)
    assert ros.spin_until(lambda: clock.get_subscription_count() >= 1, 30.0), launch.logs()
    assert ros.spin_until(lambda: ros.node.count_publishers(SPEAKER) >= 1, 10.0)
    ros.spin_for(0.5)
    stamps = [DT_NS, 2 * DT_NS, 2 * DT_NS, DT_NS, 10**15, FAR_AHEAD_NS, 3 * DT_NS]
    publish_spaced(ros, clock, [Clock(clock=ns_to_stamp(s)) for s in stamps], 0.02)
    assert ros.spin_until(lambda: len(forces) >= len(stamps), 10.0), launch.logs()
    assert [stamp_to_ns(f.header.stamp) for f in forces] == stamps
    # A burst of 10,000 clocks: the speaker keeps the newest (keep-last 10), answers what it
    # takes, counts every answer, and afterwards answers every clock again.
    burst = ros.node.create_publisher(Clock, CLOCK, BURST_QOS)
    ros.spin_until(lambda: burst.get_subscription_count() >= 1, 10.0)
    for k in range(BURST):
        burst.publish(Clock(clock=ns_to_stamp((k % 977 + 1) * DT_NS)))
        if k % 500 == 0:
            ros.executor.spin_once(timeout_sec=0)
    burst.wait_for_all_acked(Duration(seconds=30.0))
    ros.spin_for(1.0)
    assert speaker.alive(), launch.logs()
    forces.clear()
    after = [(10_000 + k) * DT_NS for k in range(5)]
    publish_spaced(ros, clock, [Clock(clock=ns_to_stamp(s)) for s in after], 0.02)
    assert ros.spin_until(lambda: [stamp_to_ns(f.header.stamp) for f in forces][-5:] == after, 10.0), [
        stamp_to_ns(f.header.stamp) for f in forces
    ]
    assert all(math.isfinite(f.vector.z) and abs(f.vector.z) <= 0.3 for f in forces)
    status = wait_status(ros, diagnostics, "acld_speaker", lambda s: int(s[2]["samples"]) >= 12, 5)
    assert status is not None, latest(diagnostics, "acld_speaker")


def fields(msg: Vector3Stamped) -> tuple:
    """Stamp and the bit patterns of x, y, z (NaN equal to itself, -0.0 distinct from 0.0)."""
    v = msg.vector
    return msg.header.stamp.sec, msg.header.stamp.nanosec, struct.pack("<3d", v.x, v.y, v.z)


@pytest.mark.ros
def test_recorder_keeps_every_message_of_a_burst_value_for_value(launch, ros, tmp_path):
    from rclpy.serialization import deserialize_message

    import acld_bag as bag

    output = tmp_path / "burst"
    recorder = start(launch, "record", output=str(output))
    pub = ros.node.create_publisher(Vector3Stamped, TIP, BURST_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 30.0), launch.logs()
    ros.spin_for(0.5)
    values = [math.nan, math.inf, -math.inf, 1.7e308, -0.0, 5e-324]
    stamps = [0, FAR_AHEAD_NS - BURST, 5, 5, 4, 10**15]
    sent = []
    for k in range(BURST):
        message = vector(stamps[k % len(stamps)] + k, z=values[k % len(values)])
        sent.append(fields(message))
        pub.publish(message)
        if k % 500 == 0:
            ros.executor.spin_once(timeout_sec=0)
    # Delivery of a burst is repaired by DDS over several seconds: wait until every message is
    # acknowledged, then until the recorder has written the whole burst into closed chunks (an
    # acknowledged message may still wait in the reader's queue), then stop the recorder
    # (SIGINT to the node alone; Ctrl-C on a terminal is the fault tests' business).
    assert pub.wait_for_all_acked(Duration(seconds=60.0))
    assert wait_for(lambda: readable_tips(output) >= BURST, 30.0, interval_s=0.25), (
        f"{readable_tips(output)} of {BURST} in the recording's closed chunks; {launch.logs()}"
    )
    os.kill(recorder.pid, signal.SIGINT)
    assert recorder.wait(20.0) == 0, launch.logs()
    messages, info = bag.read_messages(output)
    assert info.finalized
    recorded = [fields(deserialize_message(m.data, Vector3Stamped)) for m in messages if m.topic == TIP]
    assert len(recorded) == BURST, f"{len(recorded)} of {BURST} recorded"
    assert recorded == sent


@pytest.mark.ros
def test_identifier_refuses_non_finite_samples_with_a_reason(launch, ros):
    from std_srvs.srv import Trigger

    identifier = start(launch, "identifier", output=str(launch.log_dir / "plant.yaml"))
    pubs = {t: ros.node.create_publisher(Vector3Stamped, t, BURST_QOS) for t in (TIP, VOLTAGE, SPEAKER)}
    assert ros.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()), 30.0), launch.logs()
    signals = simulated_signals(8.0)
    bad = 800  # one laser sample in the middle is NaN
    for k in range(signals[TIP].size):
        stamp = (k + 1) * DT_NS
        tip_value = math.nan if k == bad else signals[TIP][k]
        pubs[TIP].publish(vector(stamp, z=tip_value))
        pubs[VOLTAGE].publish(vector(stamp, x=signals[VOLTAGE][k]))
        pubs[SPEAKER].publish(vector(stamp, z=signals[SPEAKER][k]))
        if k % 200 == 0:
            ros.executor.spin_once(timeout_sec=0)
    assert all(p.wait_for_all_acked(Duration(seconds=60.0)) for p in pubs.values())
    for garbage in GARBAGE:
        pubs[TIP].publish(garbage)
    ros.spin_for(1.0)
    assert identifier.alive(), f"the identifier died on malformed samples:\n{launch.logs()}"
    client = ros.node.create_client(Trigger, "/acld_identification/identify")
    response = ros.call(client, Trigger.Request(), timeout_s=60.0)
    assert identifier.alive(), launch.logs()
    # Either the NaN sample is refused with a reason that names it, or it is dropped and the
    # two modes of the record still come out (the same data without the NaN identifies them).
    if not response.success:
        assert any(word in response.message.lower() for word in ("nan", "finite")), response.message
    else:
        document = json.loads(response.message)
        found = sorted(mode["frequency_hz"] for mode in document["modes"])
        assert found == pytest.approx([f for f, _ in MODES], rel=0.02), document
