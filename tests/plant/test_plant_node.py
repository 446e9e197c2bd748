"""The beam and speaker nodes on loopback: what needs processes, end to end.

The rules of the beam (which stamps are published, which inputs act, stale and missed inputs,
the watchdog, the guards, the parameter checks) are tested in-process in
``test_plant_beam_stepper.py``, ``test_plant_beam_parameters.py`` and
``test_plant_simulator.py``. These tests check the wiring: the realtime rate on the wall clock,
two lockstep runs of separate processes giving the same numbers, the lockstep start held for
discovery, parameters through the ROS services, a temperature change in a running node, the
speaker on ``/clock`` and on its timer, and start errors as one line.

Each test starts the installed nodes (``make build`` first) with ``ros2 run`` and talks to them
from the ``ros`` probe. Where a controller is needed, the probe answers each tip sample itself
with a voltage stamped like the sample (a small proportional law), as the lockstep protocol
asks of a controller.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rosgraph_msgs.msg import Clock

from acld_core.contract import ACTUATION_DELAY_S
from acld_plant.waveforms import SignalGenerator, SpeakerSignal
from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, stamp_to_ns

pytestmark = pytest.mark.ros

FS = 200.0
DT_NS = 5_000_000
#: The beam's default actuation delay, s.
DELAY_S = ACTUATION_DELAY_S
TIP, VOLTAGE, SPEAKER, APPLIED = (
    "/acld/tip_displacement",
    "/acld/control_voltage",
    "/acld/speaker",
    "/acld/applied_voltage",
)


def beam(launch, name="beam", **params):
    args = ["ros2", "run", "acld_plant", "beam", "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return launch(args, name=name)


def speaker(launch, name="speaker", **params):
    args = ["ros2", "run", "acld_plant", "speaker", "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return launch(args, name=name)


class Responder:
    """Answers each tip sample k with ``law(k, y)`` volts stamped like the sample."""

    def __init__(self, ros, law):
        self.law = law
        self.samples: list[tuple[int, float]] = []
        self._node = ros.node
        self._pub = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
        self._sub = ros.node.create_subscription(Vector3Stamped, TIP, self._on_tip, SIGNAL_QOS)

    def close(self):
        self._node.destroy_subscription(self._sub)
        self._node.destroy_publisher(self._pub)

    def _on_tip(self, msg):
        stamp = stamp_to_ns(msg.header.stamp)
        self.samples.append((stamp, msg.vector.z))
        value = self.law(len(self.samples), msg.vector.z)
        if value is None:
            return
        answer = Vector3Stamped()
        answer.header.stamp = msg.header.stamp
        answer.vector.x = float(value)
        self._pub.publish(answer)


def logs(launch) -> str:
    """The output of every process started so far (also of those already stopped)."""
    return "\n".join(f"--- {p.args} ---\n{p.log_path.read_text(errors='replace')}" for p in launch.processes)


def beam_status(array: DiagnosticArray) -> dict | None:
    for status in array.status:
        if status.name == "acld_beam":
            return {kv.key: kv.value for kv in status.values}
    return None


def latest_beam_values(diagnostics: list) -> dict:
    for array in reversed(diagnostics):
        values = beam_status(array)
        if values is not None:
            return values
    return {}


def set_parameter(ros, node: str, name: str, value: float | str):
    """Set one parameter through the node's SetParameters service; returns the result."""
    client = ros.node.create_client(SetParameters, f"/{node}/set_parameters")
    if isinstance(value, str):
        parameter_value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    request = SetParameters.Request()
    request.parameters = [Parameter(name=name, value=parameter_value)]
    return ros.call(client, request, timeout_s=15.0).results[0]


def get_parameter(ros, node: str, name: str):
    client = ros.node.create_client(GetParameters, f"/{node}/get_parameters")
    return ros.call(client, GetParameters.Request(names=[name]), timeout_s=15.0).values[0]


def test_realtime_beam_publishes_at_the_sample_rate(launch, ros):
    tips: list[tuple[int, float]] = []  # (stamp ns, arrival s on the probe's wall clock)
    ros.node.create_subscription(
        Vector3Stamped, TIP, lambda m: tips.append((stamp_to_ns(m.header.stamp), time.time())), SIGNAL_QOS
    )
    diagnostics = ros.collect(DiagnosticArray, "/diagnostics")
    process = beam(launch)
    assert ros.spin_until(lambda: len(tips) >= 5, 30.0), logs(launch)
    tips.clear()
    reports = []

    def enough():
        found = [(stamp_to_ns(a.header.stamp) * 1e-9, beam_status(a)) for a in diagnostics]
        reports[:] = [(wall, values) for wall, values in found if values]
        return len(reports) >= 3 and len(tips) >= 400

    assert ros.spin_until(enough, 30.0), f"{len(tips)} samples, {len(reports)} reports\n{logs(launch)}"
    stamps = np.array([stamp for stamp, _ in tips])
    arrivals = np.array([arrival for _, arrival in tips])
    # Samples are stamped on the 5 ms sample clock: every interval is a whole number of
    # periods, most of them exactly one (a longer one is a sample the node counted as missed).
    intervals = np.diff(stamps)
    assert np.all(intervals % DT_NS == 0) and np.all(intervals > 0)
    assert np.median(intervals) == DT_NS
    # The sample clock keeps pace with the wall clock: 200 samples per second of arrivals.
    stamp_span = (stamps[-1] - stamps[0]) * 1e-9
    assert stamp_span == pytest.approx(arrivals[-1] - arrivals[0], rel=0.05, abs=0.05)
    # Between two diagnostics reports the plant advanced as much sim time as wall time passed,
    # and every 5 ms period is either a published sample or counted as missed.
    (wall_a, a), (wall_b, b) = reports[1], reports[-1]
    sim_elapsed = float(b["sim_time_s"]) - float(a["sim_time_s"])
    assert sim_elapsed == pytest.approx(wall_b - wall_a, rel=0.05, abs=0.02)
    periods = int(b["samples"]) - int(a["samples"]) + int(b["missed_samples"]) - int(a["missed_samples"])
    assert periods == pytest.approx(sim_elapsed * FS, abs=1)
    assert float(b["rate_hz"]) <= FS * 1.05
    assert float(b["publish_lateness_p50_ms"]) >= 0.0
    assert b["clock"] == "realtime"
    assert process.alive()


def lockstep_run(launch, ros, run: int, samples: int = 400):
    """One lockstep run: beam + speaker (white noise) + the probe's P law; returns its records."""
    responder = Responder(ros, lambda k, y: -2000.0 * y + 0.5 * math.sin(k / 7))
    forces = ros.collect(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    applied = ros.collect(Vector3Stamped, APPLIED, SIGNAL_QOS)
    clocks = ros.collect(Clock, "/clock", SIGNAL_QOS)
    speaker(launch, name=f"speaker{run}", use_sim_time="true", signal="white", amplitude_n=0.02, seed=5)
    # The beam waits for the speaker, not for this probe: be matched with the speaker first
    # (discovery of a new participant can take a DDS announcement period, about 2 s here).
    ros.spin_until(lambda: ros.node.count_publishers(SPEAKER) > 0, 30.0)
    ros.spin_for(0.5)
    process = beam(
        launch,
        name=f"beam{run}",
        clock="lockstep",
        seed=3,
        lockstep_wait_for="control_voltage,speaker",
        sensor_noise_m=2e-5,
    )
    ros.spin_until(lambda: len(responder.samples) >= samples and len(applied) >= samples - 1, 60.0)
    process.stop()
    ros.spin_for(0.3)  # drain what is still in flight
    for other in launch.processes:
        other.stop()
    responder.close()
    return responder.samples[:samples], forces, applied, clocks


def test_lockstep_runs_are_deterministic_and_follow_the_protocol(launch, ros):
    first = lockstep_run(launch, ros, 1)
    second = lockstep_run(launch, ros, 2)
    for samples, forces, applied, clocks in (first, second):
        assert len(samples) == 400, logs(launch)
        # Sample k is stamped t_k = k dt, k = 1, 2, ...; /clock carries the same instants.
        assert [stamp for stamp, _ in samples] == [k * DT_NS for k in range(1, 401)]
        assert [stamp_to_ns(c.clock) for c in clocks[:400]] == [k * DT_NS for k in range(1, 401)]
        # The speaker answered every clock with its pure white-noise value at t_k.
        generator = SignalGenerator(SpeakerSignal(kind="white", amplitude_n=0.02, seed=5))
        assert len(forces) > 300
        for force in forces:
            assert force.vector.z == generator.sample(stamp_to_ns(force.header.stamp) // DT_NS)
        # The beam applied exactly what was commanded for each sample (no miss, no clamp) and
        # the speaker's force of the same sample.
        law = [-2000.0 * y + 0.5 * math.sin(k / 7) for k, (_, y) in enumerate(samples, start=1)]
        applied_by_stamp = {stamp_to_ns(a.header.stamp): (a.vector.x, a.vector.z) for a in applied}
        for k in range(1, 400):
            assert applied_by_stamp[k * DT_NS] == (law[k - 1], generator.sample(k))
    # Same seeds, same graph: identical published values.
    assert [y for _, y in first[0]] == [y for _, y in second[0]]
    assert np.std([y for _, y in first[0]]) > 1e-5  # the beam moved (not a trivially equal zero run)


def test_lockstep_beam_holds_its_first_step_until_every_laser_subscriber_is_matched(launch, ros):
    responder = Responder(ros, lambda k, y: 0.0)  # the first laser subscriber, pacing the steps
    process = beam(launch, clock="lockstep", lockstep_wait_subscribers=2, lockstep_timeout_s=2.0)
    assert ros.spin_until(lambda: "waiting for 2 subscriptions" in process.output(), 30.0), logs(launch)
    ros.spin_for(1.5)
    assert responder.samples == []  # one subscriber of two: the beam has not stepped
    late = ros.collect(Vector3Stamped, TIP, SIGNAL_QOS)  # the second one, matched late
    # Both readers are callbacks of this probe: wait for both (the late one can be ahead).
    assert ros.spin_until(lambda: len(late) >= 50 and len(responder.samples) >= 50, 30.0), logs(launch)
    # Both subscribers have the run from its first sample on.
    expected = [k * DT_NS for k in range(1, 51)]
    assert [stamp for stamp, _ in responder.samples[:50]] == expected
    assert [stamp_to_ns(m.header.stamp) for m in late[:50]] == expected
    responder.close()


def test_out_of_range_temperature_is_refused_with_a_reason(launch, ros):
    beam(launch)
    result = set_parameter(ros, "acld_beam", "temperature_c", 75.0)
    assert result.successful is False
    assert "temperature_c" in result.reason and "60" in result.reason
    assert get_parameter(ros, "acld_beam", "temperature_c").double_value == 20.0
    result = set_parameter(ros, "acld_beam", "n_elements", 8.0)  # read-only (and wrongly typed)
    assert result.successful is False and result.reason
    # Every parameter is described: structural ones read-only, ranges and units given.
    client = ros.node.create_client(DescribeParameters, "/acld_beam/describe_parameters")
    names = [
        "treatment",
        "stack",
        "temperature_c",
        "n_elements",
        "clock",
        "sample_rate_hz",
        "voltage_limit_v",
    ]
    described = {d.name: d for d in ros.call(client, DescribeParameters.Request(names=names)).descriptors}
    assert {name for name, d in described.items() if d.read_only} == {
        "treatment",
        "stack",
        "n_elements",
        "clock",
        "sample_rate_hz",
    }
    temperature_range = described["temperature_c"].floating_point_range[0]
    assert (temperature_range.from_value, temperature_range.to_value) == (10.0, 60.0)
    assert " V" in described["voltage_limit_v"].description and "C" in described["temperature_c"].description


def test_runtime_temperature_change_is_seamless_and_changes_the_plant(launch, ros):
    from acld_plant.beam import beam_model
    from acld_plant.simulator import BeamSimulator

    responder = Responder(ros, lambda k, y: 30.0 * math.sin(2 * math.pi * 6.0 * k / FS))
    applied = ros.collect(Vector3Stamped, APPLIED, SIGNAL_QOS)
    diagnostics = ros.collect(DiagnosticArray, "/diagnostics")
    beam(launch, clock="lockstep", lockstep_wait_for="control_voltage", sensor_noise_m=0.0, stack="stiff")
    assert ros.spin_until(lambda: len(responder.samples) >= 100, 60.0), logs(launch)
    result = set_parameter(ros, "acld_beam", "temperature_c", 50.0)
    assert result.successful, result.reason

    def changed():
        values = latest_beam_values(diagnostics)
        return values if values.get("plant_changes") == "1" else None

    values = ros.spin_until(changed, 10.0)
    assert values and float(values["temperature_c"]) == 50.0, latest_beam_values(diagnostics)
    switch_ns = round(float(values["plant_changed_at_s"]) * 1e9)
    switch = switch_ns // DT_NS  # the first sample period integrated by the 50 C model
    ros.spin_until(lambda: len(responder.samples) >= switch + 200 and len(applied) >= switch + 199, 30.0)
    measured = np.array([y for _, y in responder.samples[: switch + 199]])
    volts = {stamp_to_ns(a.header.stamp) // DT_NS: a.vector.x for a in applied}
    commands = np.array([volts[k] for k in range(1, switch + 200)])
    # Replay offline: the node must equal the core simulator switched at the same sample.
    replay = BeamSimulator(
        beam_model("acld", 20.0, "stiff"), sensor_noise_m=0.0, start_time_s=1 / FS, actuation_delay_s=DELAY_S
    )
    expected = list(replay.run(np.zeros(switch - 1), commands[: switch - 1]))
    state = replay.state
    replay.set_plant(beam_model("acld", 50.0, "stiff"))
    expected += list(replay.run(np.zeros(200), commands[switch - 1 : switch + 199]))
    # Equal to rounding: the node's process and this one need not sum a 200-state model's
    # products in the same order (BLAS kernels follow the arrays' memory alignment): up to a few
    # 1e-9 relative, while a switch one sample off changes the response by about 1e-3 of its
    # size and a delay one internal step off by percent.
    np.testing.assert_allclose(measured, expected, rtol=1e-7, atol=1e-7 * np.max(np.abs(expected)))
    # No jump: the first reading of the new plant continues the old one's trend, while the plant
    # that stayed at 20 C would have gone on differently.
    stay = BeamSimulator(beam_model("acld", 20.0, "stiff"), sensor_noise_m=0.0, actuation_delay_s=DELAY_S)
    stay.state = state
    stay.command_voltage(commands[switch - 2], act_step=0)  # the voltage held into the switch
    unchanged = stay.run(np.zeros(200), commands[switch - 1 : switch + 199])
    assert measured[switch - 1] == pytest.approx(unchanged[0], rel=1e-7)  # same rounding as above
    after = measured[switch - 1 :]
    assert np.max(np.abs(after - unchanged)) > 1e-3 * np.max(np.abs(unchanged))


def test_lockstep_beam_applies_each_voltage_after_the_actuation_delay(launch, ros):
    from acld_plant.beam import beam_model
    from acld_plant.simulator import BeamSimulator

    # A voltage step answering sample 11 on: with the 2 ms delay each voltage acts from
    # t_k + 2 ms, the previous one until then, and the beam equals the core with that delay.
    responder = Responder(ros, lambda k, y: 0.0 if k <= 10 else 100.0)
    applied = ros.collect(Vector3Stamped, APPLIED, SIGNAL_QOS)
    diagnostics = ros.collect(DiagnosticArray, "/diagnostics")
    beam(
        launch,
        clock="lockstep",
        lockstep_wait_for="control_voltage",
        sensor_noise_m=0.0,
        actuation_delay_s=0.002,
    )
    assert ros.spin_until(lambda: len(responder.samples) >= 61 and len(applied) >= 60, 60.0), logs(launch)
    volts = np.array([0.0] * 10 + [100.0] * 50)
    # The applied report of period k is the voltage answering sample k (it acts from t_k + d).
    by_stamp = {stamp_to_ns(a.header.stamp): a.vector.x for a in applied}
    assert [by_stamp[k * DT_NS] for k in range(1, 61)] == list(volts)
    measured = np.array([y for _, y in responder.samples[:61]])
    model = beam_model("acld", 20.0, "paper")
    delayed = BeamSimulator(model, sensor_noise_m=0.0, start_time_s=1 / FS, actuation_delay_s=0.002)
    expected = np.r_[delayed.run(np.zeros(60), volts), delayed.measure()]
    # Equal to rounding: the node's process and this one may sum in another order (BLAS), a
    # 1e-9 relative difference; a delay one internal step off changes the response by percent.
    np.testing.assert_allclose(measured, expected, rtol=1e-7, atol=1e-7 * np.max(np.abs(expected)))
    undelayed = BeamSimulator(model, sensor_noise_m=0.0, start_time_s=1 / FS)
    prompt = np.r_[undelayed.run(np.zeros(60), volts), undelayed.measure()]
    assert measured[10] == prompt[10] == 0.0  # sample 11 is read before its answer acts
    # One period after the step the delayed beam has moved 3/5 of a period's worth less.
    assert 0 < abs(measured[11]) < 0.8 * abs(prompt[11])
    assert np.max(np.abs(measured - prompt)) > 0.01 * np.max(np.abs(prompt))

    def reported():
        values = latest_beam_values(diagnostics)
        return values if "actuation_delay_s" in values else None

    values = ros.spin_until(reported, 10.0)
    assert values and float(values["actuation_delay_s"]) == 0.002 and values["late_voltages"] == "0"
    responder.close()


def test_speaker_follows_clock_under_sim_time_and_switches_signals_at_run_time(launch, ros):
    forces = ros.collect(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    clock = ros.node.create_publisher(Clock, "/clock", SIGNAL_QOS)
    speaker(
        launch, use_sim_time="true", signal="chirp", amplitude_n=0.1, chirp_start_hz=2.0, chirp_end_hz=40.0
    )
    assert ros.spin_until(
        lambda: clock.get_subscription_count() > 0 and ros.node.count_publishers(SPEAKER), 30.0
    )
    ros.spin_for(0.3)

    def tick(first: int, count: int) -> list[tuple[int, float]]:
        start = len(forces)
        for k in range(first, first + count):
            clock.publish(Clock(clock=ns_to_stamp(k * DT_NS)))
            ros.spin_until(
                lambda k=k: any(stamp_to_ns(f.header.stamp) == k * DT_NS for f in forces[start:]), 5.0
            )
        return [(stamp_to_ns(f.header.stamp) // DT_NS, f.vector.z) for f in forces[start:]]

    # One force per clock message, stamped with it, valued as the pure generator at t_k.
    chirp = SignalGenerator(
        SpeakerSignal(kind="chirp", amplitude_n=0.1, chirp_start_hz=2.0, chirp_end_hz=40.0)
    )
    got = tick(1, 60)
    assert got == [(k, chirp.sample(k)) for k in range(1, 61)]
    # An amplitude beyond the limit and an unknown signal are refused, with the reason.
    result = set_parameter(ros, "acld_speaker", "amplitude_n", 2.0)
    assert not result.successful and "amplitude_n" in result.reason and "force_limit_n" in result.reason
    result = set_parameter(ros, "acld_speaker", "signal", "square")
    assert not result.successful and "signal must be one of" in result.reason
    # A switch at run time takes effect at the next clock.
    assert set_parameter(ros, "acld_speaker", "signal", "impulse").successful
    assert set_parameter(ros, "acld_speaker", "impulse_period_s", 0.1).successful
    impulse = SignalGenerator(SpeakerSignal(kind="impulse", amplitude_n=0.1, impulse_period_s=0.1))
    got = tick(61, 60)
    assert got == [(k, impulse.sample(k)) for k in range(61, 121)]
    assert sum(value != 0 for _, value in got) == 3  # samples 80, 100, 120


def test_lockstep_speaker_publishes_only_once_it_sees_the_laser_takers(launch, ros):
    """Rule 2 of acld_core.lockstep: its writer is created when the takers are known, so it is
    matched to every reader known by then (here the probe's) from its first sample."""
    forces = ros.collect(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    clock = ros.node.create_publisher(Clock, "/clock", SIGNAL_QOS)
    process = speaker(launch, use_sim_time="true", signal="white", lockstep_wait_subscribers=1)
    assert ros.spin_until(lambda: "waiting for 1 subscriptions" in process.output(), 30.0), logs(launch)
    ros.spin_for(0.5)
    assert ros.node.count_publishers(SPEAKER) == 0  # no taker of the laser samples yet
    taker = ros.collect(Vector3Stamped, TIP, SIGNAL_QOS)
    assert ros.spin_until(lambda: ros.node.count_publishers(SPEAKER) > 0, 30.0), logs(launch)
    assert ros.spin_until(lambda: clock.get_subscription_count() > 0, 30.0), logs(launch)
    assert forces == [] and taker == []
    clock.publish(Clock(clock=ns_to_stamp(DT_NS)))
    assert ros.spin_until(lambda: len(forces) >= 1, 10.0), logs(launch)
    white = SignalGenerator(SpeakerSignal(kind="white"))
    assert [(stamp_to_ns(f.header.stamp), f.vector.z) for f in forces] == [(DT_NS, white.sample(1))]


def test_realtime_speaker_publishes_on_its_wall_timer(launch, ros):
    forces = ros.collect(Vector3Stamped, SPEAKER, SIGNAL_QOS)
    speaker(launch, signal="sine", amplitude_n=0.05, frequency_hz=10.0)
    assert ros.spin_until(lambda: len(forces) >= 5, 30.0), logs(launch)
    forces.clear()
    assert ros.spin_until(lambda: len(forces) >= 200, 10.0)
    intervals = np.diff([stamp_to_ns(f.header.stamp) for f in forces])
    assert np.all(intervals % DT_NS == 0) and np.median(intervals) == DT_NS  # the 5 ms sample clock
    values = np.array([f.vector.z for f in forces])
    # 200 samples of a 10 Hz sine at 200 Hz: the peak is reached within sin(pi/20) of 1.
    assert np.max(np.abs(values)) <= 0.05
    assert np.max(values) >= 0.05 * math.cos(math.pi / 20) - 1e-12


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"temperature_c": "30"}, "decimal point"),
        ({"internal_rate_hz": "1100.0"}, "integer multiple"),
        ({"actuation_delay_s": "0.0015"}, "multiple of the internal step"),
        ({"stack": "no-such-stack"}, "no-such-stack"),
    ],
)
def test_beam_refuses_bad_start_parameters_with_a_clear_error(launch, params, message):
    process = beam(launch, **params)
    assert process.wait(60.0) == 2, logs(launch)
    output = process.output()
    assert "error:" in output and message in output and "Traceback" not in output
