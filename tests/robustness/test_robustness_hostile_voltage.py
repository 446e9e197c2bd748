"""Hostile neighbours on the actuator (issue 16): forged stamps, floods, a second publisher.

The beam applies a voltage only if its stamp is one of its own recent samples
(:class:`acld_plant.voltage_gate.VoltageGate`, tested here in-process), refuses and counts the
others, reports more than one publisher of the voltage topic at ERROR and, with
``voltage_source_policy`` ``refuse-multiple``, holds 0 V until one remains. Clamping shows in
the diagnostics level. All traffic stays on loopback, bounded in count and time.
"""

from __future__ import annotations

import math
import time

import pytest
from geometry_msgs.msg import Vector3Stamped
from robustness_graph import (
    APPLIED,
    DT_NS,
    SPEAKER,
    TIP,
    VOLTAGE,
    Timed,
    diagnostics_collector,
    latest,
    start,
    statuses,
    vector,
    wait_status,
)

from acld_plant.errors import SimulatorError
from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N
from acld_plant.voltage_gate import (
    ACCEPTED,
    DUPLICATE,
    EXPIRED,
    FORGED,
    MULTIPLE_SOURCES,
    VoltageGate,
)
from acld_ros.topics import SIGNAL_QOS, stamp_to_ns

ORIGIN = 1_797_000_000_000_000_000  # a realtime beam's t0 on the wall clock, ns


def gate_after(samples: int, window: int, policy: str = "refuse-multiple") -> VoltageGate:
    gate = VoltageGate(DT_NS, ORIGIN, window, policy)
    for k in range(samples):
        gate.published(ORIGIN + k * DT_NS)
    gate.set_publishers(1)
    return gate


# ------------------------------------------------------------------------------ in-process


def test_only_answers_to_the_beams_recent_samples_are_accepted():
    gate = gate_after(samples=100, window=20)
    newest = ORIGIN + 99 * DT_NS
    assert gate.judge(newest - 19 * DT_NS) == ACCEPTED  # the oldest sample still in the window
    assert gate.judge(newest - 20 * DT_NS) == EXPIRED  # one of ours, just out of the window
    assert gate.judge(newest - 25 * DT_NS) == EXPIRED
    assert gate.judge(newest - 19 * DT_NS) == DUPLICATE  # a second answer to the same sample
    assert gate.judge(newest - 30 * DT_NS + 1) == FORGED  # off the sample grid
    assert gate.judge(newest) == ACCEPTED
    assert gate.judge(newest - DT_NS) == EXPIRED  # older than the voltage last applied
    for forged in (0, 86_400 * 10**9, newest + DT_NS, ORIGIN - DT_NS, newest + 1, -DT_NS):
        assert gate.judge(forged) == FORGED, forged  # 1970, ahead, before the first sample
    stats = gate.stats()
    assert (stats.accepted, stats.expired, stats.duplicate, stats.forged) == (2, 3, 1, 7)
    assert stats.refused_stamps == 11


def test_a_flood_of_wall_clock_stamps_gets_nothing_through():
    gate = gate_after(samples=200, window=20)
    wall = ORIGIN + 199 * DT_NS + 1_234_567  # a foreign publisher stamping its own clock
    verdicts = [gate.judge(wall + k * 100_000) for k in range(50_000)]  # 10 kHz for 5 s
    assert ACCEPTED not in verdicts
    assert gate.stats().forged == 50_000


def test_refuse_multiple_holds_every_voltage_until_one_publisher_remains():
    gate = gate_after(samples=10, window=5)
    gate.set_publishers(2)
    assert gate.holding and gate.multiple_sources
    assert gate.judge(ORIGIN + 9 * DT_NS) == MULTIPLE_SOURCES
    assert gate.judge(ORIGIN + 3) == FORGED  # the stamp is judged first
    gate.set_publishers(1)
    assert not gate.holding
    assert gate.judge(ORIGIN + 9 * DT_NS) == ACCEPTED
    assert gate.stats().multiple_sources == 1


@pytest.mark.parametrize(("policy", "second"), [("first", DUPLICATE), ("any", ACCEPTED)])
def test_first_and_any_report_but_do_not_hold(policy, second):
    gate = gate_after(samples=10, window=5, policy=policy)
    gate.set_publishers(2)
    assert gate.multiple_sources and not gate.holding
    assert gate.judge(ORIGIN + 9 * DT_NS) == ACCEPTED
    assert gate.judge(ORIGIN + 9 * DT_NS) == second


def test_lockstep_window_is_the_step_awaited():
    gate = VoltageGate(DT_NS, 0, 1)
    gate.set_publishers(1)
    gate.published(DT_NS)
    gate.published(2 * DT_NS)
    assert gate.judge(DT_NS) == EXPIRED
    assert gate.judge(2 * DT_NS) == ACCEPTED
    assert gate.judge(2 * DT_NS) == DUPLICATE


def test_gate_arguments_are_checked():
    for kwargs, message in [
        ({"sample_period_ns": 0}, "sample_period_ns"),
        ({"window_samples": 0}, "window_samples"),
        ({"policy": "last"}, "policy"),
    ]:
        arguments = {"sample_period_ns": DT_NS, "origin_ns": 0, "window_samples": 1, **kwargs}
        with pytest.raises(SimulatorError, match=message):
            VoltageGate(**arguments)
    gate = VoltageGate(DT_NS, 0, 1)
    gate.published(DT_NS)
    with pytest.raises(SimulatorError, match="must increase"):
        gate.published(DT_NS)


# ------------------------------------------------------------------------------ nodes


def beam_values(ros, diagnostics, predicate, timeout_s: float = 15.0):
    """The beam's newest status once it satisfies ``predicate`` (None after ``timeout_s``)."""
    return wait_status(ros, diagnostics, "acld_beam", predicate, timeout_s)


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_realtime_beam_refuses_a_flood_of_forged_stamps_and_counts_it(launch, ros):
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    beam = start(launch, "beam", voltage_limit_v=200.0)
    assert ros.spin_until(lambda: len(applied) >= 20, 60.0), launch.logs()
    rogue = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    assert ros.spin_until(lambda: rogue.get_subscription_count() > 0, 10.0)
    flood_from = time.monotonic()
    sent = 0
    for k in range(3000):  # 150 V stamped with the rogue's clock, and stamps of 1970
        stamp = ros.node.get_clock().now().nanoseconds if k % 2 else 1_000_000 * k
        rogue.publish(vector(stamp, x=150.0))
        sent += 1
        if k % 50 == 0:
            ros.executor.spin_once(timeout_sec=0)
    flood_done = time.monotonic()
    assert ros.spin_until(lambda: len(applied.since(flood_done)) >= 40, 10.0), launch.logs()
    status = beam_values(ros, diagnostics, lambda s: int(s[2]["forged_inputs"]) > 0)
    assert status is not None, latest(diagnostics, "acld_beam")
    values = status[2]
    # Reliable keep-last 10 at the beam: some of the flood may be overwritten unread, but none
    # that was read is applied, and each one read is counted.
    assert int(values["accepted_inputs"]) == 0 and 0 < int(values["forged_inputs"]) <= sent
    assert int(values["stale_inputs"]) == int(values["forged_inputs"])
    assert all(m.vector.x == 0.0 for m in applied.since(flood_from)), "a forged voltage was applied"
    warned = [s for s in statuses(diagnostics, "acld_beam") if "none of this beam's samples" in s[1]]
    assert warned and all(s[0] == 1 for s in warned), statuses(diagnostics, "acld_beam")[-3:]
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_a_second_voltage_publisher_is_an_error_and_the_beam_holds_zero_until_one_remains(launch, ros):
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    controller = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)

    def answer(msg) -> None:  # a controller answering every sample with 7 V, stamped like it
        controller.publish(vector(stamp_to_ns(msg.header.stamp), x=7.0))

    ros.node.create_subscription(Vector3Stamped, TIP, answer, SIGNAL_QOS)
    beam = start(launch, "beam", watchdog_timeout_s=5.0)
    assert ros.spin_until(lambda: any(m.vector.x == 7.0 for _, m in applied.items), 60.0), launch.logs()

    # A stranger appears on the topic (it publishes nothing yet): ERROR, 0 V held.
    stranger = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    status = beam_values(ros, diagnostics, lambda s: s[2]["voltage_publishers"] == "2")
    assert status is not None, latest(diagnostics, "acld_beam")
    assert status[0] == 2 and "2 publishers on /acld/control_voltage" in status[1], status[:2]
    assert "actuator held at 0 V" in status[1]
    held_from = time.monotonic()
    assert ros.spin_until(lambda: len(applied.since(held_from)) >= 40, 10.0)
    assert all(m.vector.x == 0.0 for m in applied.since(held_from)), "the beam applied a voltage"
    refused = beam_values(ros, diagnostics, lambda s: int(s[2]["refused_multiple_sources"]) > 0)
    assert refused is not None

    # The stranger leaves: the controller's voltage is applied again.
    ros.node.destroy_publisher(stranger)
    assert beam_values(ros, diagnostics, lambda s: s[2]["voltage_publishers"] == "1") is not None
    released = time.monotonic()
    assert ros.spin_until(lambda: any(m.vector.x == 7.0 for m in applied.since(released)), 10.0)
    status = beam_values(ros, diagnostics, lambda s: s[0] == 0)
    assert status is not None, latest(diagnostics, "acld_beam")
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_a_publisher_of_another_type_on_the_voltage_topic_is_reported_and_takes_nothing(launch, ros):
    """A std_msgs/String publisher on /acld/control_voltage held the actuator at 0 V on 612 of
    1002 samples when every publisher counted: it is no source of voltages (DDS never
    delivers its messages to the beam), so it is reported and the controller keeps control."""
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    controller = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)

    def answer(msg) -> None:
        controller.publish(vector(stamp_to_ns(msg.header.stamp), x=7.0))

    ros.node.create_subscription(Vector3Stamped, TIP, answer, SIGNAL_QOS)
    beam = start(launch, "beam", watchdog_timeout_s=5.0)
    assert ros.spin_until(lambda: any(m.vector.x == 7.0 for _, m in applied.items), 60.0), launch.logs()
    # Another participant, as the neighbour did it (one participant cannot use two types).
    stranger = launch(["ros2", "topic", "pub", VOLTAGE, "std_msgs/msg/String", "{data: '0'}", "-r", "100"])
    status = beam_values(
        ros, diagnostics, lambda s: "std_msgs/msg/String" in s[2]["foreign_voltage_publishers"], 30.0
    )
    assert status is not None, latest(diagnostics, "acld_beam")
    assert status[2]["voltage_publishers"] == "1" and int(status[2]["refused_multiple_sources"]) == 0
    assert status[0] == 1 and "ignored: publishers of another type on /acld/control_voltage" in status[1]
    since = time.monotonic()
    assert ros.spin_until(lambda: len(applied.since(since)) >= 400, 20.0)
    assert stranger.alive(), stranger.output()
    assert {m.vector.x for m in applied.since(since)} == {7.0}, "control was denied"
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_policy_first_reports_the_second_publisher_and_applies_only_first_answers(launch, ros):
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    first = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    second = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)

    def answer(msg) -> None:  # two answers to every sample; only the first may be applied
        stamp = stamp_to_ns(msg.header.stamp)
        first.publish(vector(stamp, x=5.0))
        second.publish(vector(stamp, x=-5.0))

    ros.node.create_subscription(Vector3Stamped, TIP, answer, SIGNAL_QOS)
    beam = start(launch, "beam", voltage_source_policy="first", watchdog_timeout_s=5.0)
    status = beam_values(ros, diagnostics, lambda s: int(s[2]["duplicate_inputs"]) >= 20, 60.0)
    assert status is not None, launch.logs()
    assert status[0] == 2 and "the first answer to each sample applied" in status[1]
    assert status[2]["voltage_publishers"] == "2"
    since = time.monotonic()
    assert ros.spin_until(lambda: len(applied.since(since)) >= 40, 10.0)
    assert {m.vector.x for m in applied.since(since)} <= {5.0}, "a second answer was applied"
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_a_huge_speaker_force_is_clamped_and_the_level_says_so(launch, ros):
    diagnostics = diagnostics_collector(ros)
    tips = Timed(ros, Vector3Stamped, TIP)
    beam = start(launch, "beam")
    assert ros.spin_until(lambda: len(tips) >= 20, 60.0), launch.logs()
    speaker = ros.node.create_publisher(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    assert ros.spin_until(lambda: speaker.get_subscription_count() > 0, 10.0)
    for k in range(20):
        speaker.publish(vector(ros.node.get_clock().now().nanoseconds, z=1e6 * (-1) ** k))
        ros.spin_for(0.01)
    status = beam_values(ros, diagnostics, lambda s: int(s[2]["clamped_speaker"]) > 0)
    assert status is not None, latest(diagnostics, "acld_beam")
    limit = float(status[2]["speaker_force_limit_n"])
    assert limit == DEFAULT_SPEAKER_FORCE_LIMIT_N  # the paper stack's rig states no rating
    warned = [s for s in statuses(diagnostics, "acld_beam") if "speaker forces clamped" in s[1]]
    assert warned and all(s[0] == 1 for s in warned), statuses(diagnostics, "acld_beam")[-3:]
    assert f"+-{limit:g} N" in warned[-1][1]
    assert (
        math.isfinite(float(status[2]["speaker_force_n"]))
        and abs(float(status[2]["speaker_force_n"])) <= limit
    )
    speaker.publish(vector(ros.node.get_clock().now().nanoseconds, z=0.0))
    assert beam.alive()


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_forged_tip_readings_are_reported_and_their_answers_refused_by_the_beam(launch, ros):
    """0.9 m readings stamped with a stranger's clock: the controller reports the second
    publisher of the laser topic at ERROR; the readings are off the beam's sample grid, so the
    controller's input guard drops and counts them (acld_controller.input_guard) and answers
    none: the beam gets no answer to refuse; the actuator stays within its limit."""
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    beam = start(launch, "beam", voltage_limit_v=150.0)
    controller = start(launch, "hinf")
    assert ros.spin_until(lambda: len(volts) >= 100, 120.0), launch.logs()
    forger = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    assert ros.spin_until(lambda: forger.get_subscription_count() >= 1, 10.0)
    for _ in range(200):  # 1 s at 200 Hz
        forger.publish(vector(ros.node.get_clock().now().nanoseconds, z=0.9))
        ros.spin_for(0.005)

    def reported(status) -> bool:
        return status[0] == 2 and f"2 publishers on {TIP}" in status[1] and status[2]["tip_publishers"] == "2"

    status = wait_status(ros, diagnostics, "acld_controller", reported, 15.0)
    assert status is not None, latest(diagnostics, "acld_controller")
    dropped = wait_status(
        ros, diagnostics, "acld_controller", lambda s: int(s[2]["input_dropped_off_grid"]) >= 190, 15.0
    )
    assert dropped is not None, latest(diagnostics, "acld_controller")
    assert int(latest(diagnostics, "acld_beam")[2]["forged_inputs"]) <= 1  # one landing on the grid, at most
    values = [m.vector.x for _, m in applied.items]
    assert all(math.isfinite(v) and abs(v) <= 150.0 for v in values)
    ros.node.destroy_publisher(forger)
    status = wait_status(ros, diagnostics, "acld_controller", lambda s: s[2]["tip_publishers"] == "1", 15.0)
    assert status is not None, latest(diagnostics, "acld_controller")
    assert beam.alive() and controller.alive()


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_controller_saturation_makes_its_level_warn(launch, ros):
    diagnostics = diagnostics_collector(ros)
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    controller = start(launch, "hinf", voltage_limit_v=0.001)
    tip = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    sent = []

    def send() -> None:  # 1 mm readings: far beyond what 1 mV can answer
        sent.append((len(sent) + 1) * DT_NS)
        tip.publish(vector(sent[-1], z=1e-3 * (-1) ** len(sent)))

    ros.node.create_timer(DT_NS * 1e-9, send)
    assert ros.spin_until(lambda: len(volts) >= 20, 120.0), launch.logs()
    status = wait_status(ros, diagnostics, "acld_controller", lambda s: "saturated" in s[1], 15.0)
    assert status is not None, latest(diagnostics, "acld_controller")
    assert status[0] == 1 and "commands saturated at +-0.001 V in the last period" in status[1], status[:2]
    assert all(abs(m.vector.x) <= 0.001 for _, m in volts.items)
    assert controller.alive()


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_lockstep_beam_holds_zero_with_two_publishers_and_keeps_stepping(launch, ros):
    """In lockstep a refused answer still answers the step: the beam holds 0 V and steps on
    without waiting out its lockstep timeout."""
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    controller = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)

    def answer(msg) -> None:
        controller.publish(vector(stamp_to_ns(msg.header.stamp), x=3.0))

    ros.node.create_subscription(Vector3Stamped, TIP, answer, SIGNAL_QOS)
    beam = start(
        launch, "beam", clock="lockstep", lockstep_wait_for="control_voltage", lockstep_timeout_s=5.0
    )
    assert ros.spin_until(lambda: sum(m.vector.x == 3.0 for _, m in applied.items) >= 50, 90.0), launch.logs()
    stranger = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
    status = beam_values(ros, diagnostics, lambda s: s[2]["voltage_publishers"] == "2", 20.0)
    assert status is not None, latest(diagnostics, "acld_beam")
    held_from = time.monotonic()
    since_ns = round(float(status[2]["sim_time_s"]) * 1e9)  # the hold began before this status
    # 400 steps in the hold: with the lockstep timeout waited out each would take 5 s.
    assert ros.spin_until(lambda: len(applied.since(held_from)) >= 400, 60.0), launch.logs()
    held = [m.vector.x for _, m in applied.items if stamp_to_ns(m.header.stamp) > since_ns]
    assert len(held) >= 300 and set(held) == {0.0}, sorted(set(held))
    status = beam_values(ros, diagnostics, lambda s: int(s[2]["refused_multiple_sources"]) >= 300, 20.0)
    assert status is not None and status[0] == 2, latest(diagnostics, "acld_beam")
    assert int(status[2]["missed_samples"]) == 0, status[2]
    ros.node.destroy_publisher(stranger)
    released = time.monotonic()
    assert ros.spin_until(lambda: any(m.vector.x == 3.0 for m in applied.since(released)), 30.0)
    assert beam.alive()
