"""BeamStepper in-process: which stamps are published, which inputs act, what is counted (no ROS).

The stepper publishes through callables; here they append to lists, and a steady clock is
faked, so every rule of the two clock modes is checked in numbers against a plain
BeamSimulator run with the same inputs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_core.linsys import PlantModel
from acld_plant.beam_stepper import BeamStepper, TimingBuffer
from acld_plant.simulator import BeamSimulator
from acld_plant.voltage_gate import (
    ACCEPTED,
    DUPLICATE,
    EXPIRED,
    FORGED,
    MULTIPLE_SOURCES,
    VoltageGate,
)

FS = 200.0
DT_NS = 5_000_000
T0_WALL = 1_700_000_000_000_000_000  # a realtime origin on the wall clock, ns
T0_MONO = 50_000_000_000  # and on the steady clock, ns


def two_mode_plant() -> PlantModel:
    """Modes at 7 and 47 Hz; inputs (N, V); y = q1 + q2 (m)."""
    w = 2 * math.pi * np.array([7.0, 47.0])
    z = np.array([0.02, 0.03])
    A = np.zeros((4, 4))
    A[:2, 2:] = np.eye(2)
    A[2:, :2] = -np.diag(w**2)
    A[2:, 2:] = -np.diag(2 * z * w)
    B = np.zeros((4, 2))
    B[2:, 0] = [1.0, 0.5]
    B[2:, 1] = [-2e-3, 1e-3]
    C = np.array([[1.0, 1.0, 0.0, 0.0]])
    return PlantModel(A=A, B=B, C=C, D=np.zeros((1, 2)))


class Recorder:
    """The stepper's sinks: every publication in order."""

    def __init__(self):
        self.tips: list[tuple[int, float]] = []
        self.applied: list[tuple[int, float, float]] = []
        self.clocks: list[int] = []
        self.events: list[str] = []

    def tip(self, stamp_ns, value):
        self.tips.append((stamp_ns, value))
        self.events.append("tip")

    def apply(self, stamp_ns, volts, force):
        self.applied.append((stamp_ns, volts, force))
        self.events.append("applied")

    def clock(self, stamp_ns):
        self.clocks.append(stamp_ns)
        self.events.append("clock")


def lockstep(policy="refuse-multiple", noise=1e-6, **sim_args):
    sim = BeamSimulator(two_mode_plant(), sensor_noise_m=noise, seed=4, start_time_s=1 / FS, **sim_args)
    out = Recorder()
    stepper = BeamStepper(sim, VoltageGate(DT_NS, 0, 1, policy), True, out.tip, out.apply, out.clock)
    return stepper, out


def test_lockstep_publishes_k_dt_waits_for_both_inputs_and_equals_the_core_run():
    stepper, out = lockstep()
    rng = np.random.default_rng(11)
    volts, forces = rng.normal(0, 30, 60), rng.normal(0, 0.02, 60)
    for k in range(60):
        stamp = stepper.begin_step()
        assert stamp == (k + 1) * DT_NS == stepper.awaited_stamp_ns
        stepper.set_awaited(True, True)
        assert not stepper.answered
        assert stepper.on_voltage(stamp, volts[k]) == ACCEPTED
        assert not stepper.answered  # the speaker is awaited too
        assert stepper.on_speaker(stamp, forces[k])
        assert stepper.answered
        stepper.end_step()
        assert stepper.awaited_stamp_ns == -1
    stepper.begin_step()  # sample 61: after it, the report of period 60
    assert out.clocks == [(k + 1) * DT_NS for k in range(61)]
    assert [stamp for stamp, _ in out.tips] == out.clocks
    # Applied inputs of each period, stamped with the sample that opened it.
    assert out.applied == [((k + 1) * DT_NS, volts[k], forces[k]) for k in range(60)]
    # Publish, then integrate: /clock and sample k + 1 go out before the report of period k.
    assert out.events[:7] == ["clock", "tip", "clock", "tip", "applied", "clock", "tip"]
    # The same numbers as the core with the same inputs: bit for bit.
    core = BeamSimulator(two_mode_plant(), sensor_noise_m=1e-6, seed=4, start_time_s=1 / FS)
    assert [value for _, value in out.tips[:60]] == list(core.run(forces, volts))
    assert (stepper.published, stepper.missed, stepper.stale) == (61, 0, 0)


def test_lockstep_finish_reports_the_last_step_so_n_steps_give_n_of_each_signal():
    """A session of N steps (lockstep_duration_s): finish() publishes the inputs applied over
    step N, which no next sample would report; N clocks, samples and reports, nothing more."""
    stepper, out = lockstep()
    volts = np.linspace(-5.0, 5.0, 20)
    for k in range(20):
        stamp = stepper.begin_step()
        stepper.set_awaited(True, False)
        stepper.on_voltage(stamp, volts[k])
        stepper.end_step()
    assert len(out.applied) == 19  # period 20 is reported after a sample 21 only
    stepper.finish()
    assert out.clocks == [stamp for stamp, _ in out.tips] == [(k + 1) * DT_NS for k in range(20)]
    assert [(stamp, v) for stamp, v, _ in out.applied] == [((k + 1) * DT_NS, volts[k]) for k in range(20)]
    stepper.finish()  # nothing pending: nothing more
    assert len(out.applied) == 20 and (stepper.published, stepper.missed) == (20, 0)


def test_lockstep_stale_and_late_inputs_change_nothing_and_a_step_without_answer_is_missed():
    stepper, out = lockstep(noise=0.0)
    stepper.begin_step()
    stepper.set_awaited(True, True)
    stepper.on_voltage(DT_NS, 12.0)
    stepper.on_speaker(DT_NS, 0.01)
    stepper.end_step()
    stamp = stepper.begin_step()  # step 2
    # Old stamps, stamps ahead or off the grid, a second force for the step: stale, not applied.
    assert stepper.on_voltage(DT_NS, 99.0) == EXPIRED
    assert stepper.on_voltage(3 * DT_NS, 99.0) == FORGED
    assert stepper.on_voltage(stamp + 1, 99.0) == FORGED
    assert not stepper.on_speaker(DT_NS, 5.0)
    assert stepper.on_speaker(stamp, 0.02)
    assert not stepper.on_speaker(stamp, 0.03)
    assert stepper.stale == 5
    assert not stepper.answered  # the voltage of step 2 never came
    stepper.end_step()
    assert stepper.missed == 1
    stamp = stepper.begin_step()
    # The last good voltage stays held over the missed step; the new force acts.
    assert out.applied[-1] == (2 * DT_NS, 12.0, 0.02)
    # A second answer to an answered step is a duplicate (policy refuse-multiple).
    assert stepper.on_voltage(stamp, 1.0) == ACCEPTED
    assert stepper.on_voltage(stamp, 2.0) == DUPLICATE
    stepper.set_awaited(True, False)  # no speaker publisher: the voltage alone answers
    assert stepper.answered
    stepper.end_step()
    stepper.begin_step()
    assert out.applied[-1] == (3 * DT_NS, 1.0, 0.02)
    assert (stepper.missed, stepper.stale) == (1, 6)


def test_lockstep_with_several_sources_answers_the_step_but_holds_zero_volts():
    stepper, out = lockstep(noise=0.0)
    stepper.gate.set_publishers(2)
    stepper.sim.hold_zero_voltage()
    stamp = stepper.begin_step()
    stepper.set_awaited(True, False)
    assert stepper.on_voltage(stamp, 40.0) == MULTIPLE_SOURCES
    assert stepper.answered and stepper.stale == 0
    stepper.end_step()
    stepper.begin_step()
    assert out.applied == [(DT_NS, 0.0, 0.0)] and stepper.missed == 0


def test_lockstep_free_run_without_publishers_steps_on():
    stepper, out = lockstep(noise=0.0)
    for _ in range(3):
        stepper.begin_step()
        stepper.set_awaited(False, False)
        assert stepper.answered
        stepper.end_step()
    assert [stamp for stamp, _ in out.tips] == [DT_NS, 2 * DT_NS, 3 * DT_NS] and stepper.missed == 0
    assert [stamp for stamp, _, _ in out.applied] == [DT_NS, 2 * DT_NS]


class FakeClock:
    def __init__(self, now_ns):
        self.now_ns = now_ns

    def __call__(self):
        return self.now_ns


def realtime(watchdog_timeout_s=0.1):
    sim = BeamSimulator(two_mode_plant(), sensor_noise_m=0.0, watchdog_timeout_s=watchdog_timeout_s)
    out = Recorder()
    clock = FakeClock(T0_MONO)
    gate = VoltageGate(DT_NS, 0, sim.watchdog_samples)
    stepper = BeamStepper(sim, gate, False, out.tip, out.apply, monotonic_ns=clock)
    stepper.start_realtime(T0_WALL, T0_MONO)
    return stepper, out, clock


def test_realtime_stamps_are_the_wall_sample_grid_and_a_late_tick_counts_the_missed_periods():
    stepper, out, clock = realtime()
    assert out.tips == [(T0_WALL, 0.0)]  # sample 0 at the origin
    assert stepper.next_due_mono_ns() == T0_MONO + DT_NS
    clock.now_ns = T0_MONO + DT_NS + 300_000  # 0.3 ms late
    stepper.tick(clock.now_ns)
    assert out.tips[-1][0] == T0_WALL + DT_NS
    # 2.6 periods late: periods 2 and 3 are integrated and counted missed, sample 4 published.
    clock.now_ns = T0_MONO + 4 * DT_NS + 600_000
    stepper.tick(clock.now_ns)
    assert [stamp for stamp, _ in out.tips] == [T0_WALL + k * DT_NS for k in (0, 1, 4)]
    assert [stamp for stamp, _, _ in out.applied] == [T0_WALL + k * DT_NS for k in range(4)]
    assert stepper.sim.sample_index == 4 and stepper.missed == 2 and stepper.published == 3
    # Publish, then integrate: each sample goes out before the report of the period it closes
    # (the periods missed are reported as they are integrated).
    assert out.events == ["tip", "tip", "applied", "applied", "applied", "tip", "applied"]
    assert stepper.next_due_mono_ns() == T0_MONO + 5 * DT_NS
    lateness = stepper.publish_lateness.summary()
    assert lateness.count == 2 and lateness.max_ms == pytest.approx(0.6)
    assert lateness.p50_ms == pytest.approx(0.6)
    assert stepper.publish_lateness.summary().count == 0  # emptied by the report


def test_realtime_voltages_answer_recent_samples_and_their_latency_is_measured():
    stepper, out, clock = realtime(watchdog_timeout_s=0.01)  # a window of 2 samples
    for k in (1, 2, 3):
        clock.now_ns = T0_MONO + k * DT_NS
        stepper.tick(clock.now_ns)
    # The answer to sample 3 arrives 1.5 ms after its instant: applied, latency 1.5 ms.
    assert stepper.on_voltage(T0_WALL + 3 * DT_NS, 25.0, T0_MONO + 3 * DT_NS + 1_500_000) == ACCEPTED
    assert stepper.on_voltage(T0_WALL + DT_NS, 5.0, T0_MONO + 3 * DT_NS + 1_600_000) == EXPIRED
    assert stepper.on_voltage(T0_WALL + 7 * DT_NS, 5.0, T0_MONO + 3 * DT_NS + 1_700_000) == FORGED
    assert stepper.stale == 2
    assert stepper.on_speaker(123, 0.05)  # realtime: the latest force acts, whatever its stamp
    clock.now_ns = T0_MONO + 4 * DT_NS
    stepper.tick(clock.now_ns)
    assert out.applied[-1] == (T0_WALL + 3 * DT_NS, 25.0, 0.05)
    latency = stepper.voltage_latency.summary()
    assert latency.count == 1 and latency.p50_ms == pytest.approx(1.5)


def test_timing_buffer_keeps_its_capacity_and_reports_order_statistics():
    buffer = TimingBuffer(capacity=100)
    for value in range(150):
        buffer.add(float(value))
    summary = buffer.summary()
    assert (summary.count, summary.p50_ms, summary.p99_ms, summary.max_ms) == (100, 50.0, 99.0, 99.0)
    empty = buffer.summary()
    assert empty.count == 0 and math.isnan(empty.p50_ms)


def test_lockstep_steps_without_answer_trip_the_watchdog_in_sample_time_and_an_answer_recovers():
    # The probe of a controller that stops answering samples 60..119: each such step times out
    # (missed), the held 40 V stays for the watchdog's 20 samples, then 0 V until answers resume.
    stepper, out = lockstep(noise=0.0, watchdog_timeout_s=0.1)
    quiet_from, resume_at = 60, 120
    for k in range(1, 200):
        stamp = stepper.begin_step()
        stepper.set_awaited(True, False)
        if not quiet_from <= k < resume_at:
            stepper.on_voltage(stamp, 40.0)
        stepper.end_step()
    stepper.begin_step()
    volts = [v for _, v, _ in out.applied]
    last_command, limit = quiet_from - 1, round(0.1 * FS)
    assert volts[: last_command + limit - 1] == [40.0] * (last_command + limit - 1)
    assert volts[last_command + limit - 1 : resume_at - 1] == [0.0] * (resume_at - last_command - limit)
    assert volts[resume_at - 1 :] == [40.0] * (200 - resume_at)
    assert stepper.missed == resume_at - quiet_from
    assert stepper.sim.stats().watchdog_trips == 1


def test_lockstep_with_an_actuation_delay_equals_the_core_with_the_same_delay():
    sim = BeamSimulator(two_mode_plant(), sensor_noise_m=0.0, start_time_s=1 / FS, actuation_delay_s=0.002)
    out = Recorder()
    stepper = BeamStepper(sim, VoltageGate(DT_NS, 0, 1), True, out.tip, out.apply, out.clock)
    volts = np.r_[np.zeros(5), np.full(40, 60.0)]
    for v in volts:
        stamp = stepper.begin_step()
        stepper.set_awaited(True, False)
        stepper.on_voltage(stamp, v, now_mono_ns=10**15)  # the arrival time plays no part
        stepper.end_step()
    stepper.begin_step()
    assert stepper.late_voltages == 0
    core = BeamSimulator(two_mode_plant(), sensor_noise_m=0.0, start_time_s=1 / FS, actuation_delay_s=0.002)
    assert [tip for _, tip in out.tips[:45]] == list(core.run(np.zeros(45), volts))
    undelayed = BeamSimulator(two_mode_plant(), sensor_noise_m=0.0).run(np.zeros(45), volts)
    assert abs(out.tips[6][1]) < abs(undelayed[6])  # the first period of the step acts 2 ms late
    # The applied report of period k: the voltage answering sample k (acting from t_k + 2 ms).
    assert [v for _, v, _ in out.applied] == list(volts)


def test_realtime_voltages_in_time_act_from_the_delay_and_late_ones_from_their_arrival():
    sim = BeamSimulator(two_mode_plant(), sensor_noise_m=0.0, actuation_delay_s=0.002)
    out = Recorder()
    clock = FakeClock(T0_MONO)
    stepper = BeamStepper(
        sim, VoltageGate(DT_NS, 0, sim.watchdog_samples), False, out.tip, out.apply, monotonic_ns=clock
    )
    stepper.start_realtime(T0_WALL, T0_MONO)
    sim.state = np.array([1e-4, -1e-5, 2e-3, 0.0])
    x = sim.state
    # Sample 0's answer arrives 1.5 ms after its instant: in time, acts from 2 ms.
    stepper.on_voltage(T0_WALL, 30.0, T0_MONO + 1_500_000)
    # A speaker force arriving 0.4 ms into the period acts from the first internal step, 1 ms.
    stepper.on_speaker(T0_WALL, 0.1, T0_MONO + 400_000)
    clock.now_ns = T0_MONO + DT_NS
    stepper.tick(clock.now_ns)
    expected = internal_steps(sim, x, [(0, 0), (0.1, 0), (0.1, 30), (0.1, 30), (0.1, 30)])
    np.testing.assert_allclose(sim.state, expected, rtol=1e-12, atol=1e-18)
    assert stepper.late_voltages == 0
    # Sample 1's answer arrives 2.3 ms after its instant: late, acts from 3 ms; counted.
    x = sim.state
    stepper.on_voltage(T0_WALL + DT_NS, -10.0, T0_MONO + DT_NS + 2_300_000)
    clock.now_ns = T0_MONO + 2 * DT_NS
    stepper.tick(clock.now_ns)
    expected = internal_steps(sim, x, [(0.1, 30), (0.1, 30), (0.1, 30), (0.1, -10), (0.1, -10)])
    np.testing.assert_allclose(sim.state, expected, rtol=1e-12, atol=1e-18)
    assert stepper.late_voltages == 1
    # An answer to sample 2 that arrives only in period 3 acts from its arrival there.
    clock.now_ns = T0_MONO + 3 * DT_NS
    stepper.tick(clock.now_ns)
    x = sim.state
    stepper.on_voltage(T0_WALL + 2 * DT_NS, 5.0, T0_MONO + 3 * DT_NS + 100_000)
    clock.now_ns = T0_MONO + 4 * DT_NS
    stepper.tick(clock.now_ns)
    expected = internal_steps(sim, x, [(0.1, -10)] + [(0.1, 5)] * 4)
    np.testing.assert_allclose(sim.state, expected, rtol=1e-12, atol=1e-18)
    assert stepper.late_voltages == 2
    assert [v for _, v, _ in out.applied] == [30.0, -10.0, -10.0, 5.0]


def internal_steps(sim, x, schedule):
    """Reference: the internal ZOH steps of one period, ``schedule[j]`` = (N, V) at step j."""
    Ad, Bd = sim.internal_matrices
    for u in schedule:
        x = Ad @ x + Bd @ np.asarray(u, dtype=float)
    return x
