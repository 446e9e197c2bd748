"""What the beam does when time passes and inputs arrive: the two clock modes, without ROS.

:class:`BeamStepper` owns the sample clock of a :class:`~acld_plant.simulator.BeamSimulator`
and its :class:`~acld_plant.voltage_gate.VoltageGate`, and decides which sample is published when,
which inputs act and what is counted. It publishes through three callables given to it (the
node hands it functions that fill preallocated messages; tests hand it lists), so every rule
here is tested in-process (``tests/plant/test_plant_beam_stepper.py``).

Realtime (``lockstep=False``)
    Sample ``k`` is stamped ``t0_wall + k dt`` (a DAQ's sample clock) and is due at
    ``t0_mono + k dt`` on the steady clock. :meth:`BeamStepper.tick` closes every period that
    has elapsed (inputs held), publishes the newest sample, then the applied inputs of each;
    periods beyond one are counted as missed, so sim time keeps up with wall time.
Lockstep (``lockstep=True``)
    Sample ``k`` is stamped ``k dt`` (``k = 1, 2, ...``). :meth:`BeamStepper.begin_step`
    publishes ``/clock`` and the sample, then the node waits until :attr:`BeamStepper.answered`
    (every awaited input delivered a message stamped ``t_k``) or its timeout, and
    :meth:`BeamStepper.end_step` integrates to ``t_{k+1}``. Inputs with another stamp are
    stale and change nothing; a step not answered in time is missed (the last inputs stay held).

Publish, then integrate: in both modes a sample is published as soon as its state is known,
and whatever does not need the next inputs (the free response ``Phi x_k`` of the coming
period, the next sample's laser noise, the report of the inputs applied) is done after the
publication (:meth:`~acld_plant.simulator.BeamSimulator.begin_period`), so the sample path
is one small product, a dot product and the publication.

Actuation delay (``sim.actuation_delay_s``, ``d``): the voltage answering sample ``k`` acts from
``t_k + d``, the previous one until then, in both modes. In realtime a voltage cannot act
before it arrives: one that arrives later than ``t_k + d`` acts from the first internal step
after its arrival and is counted (:attr:`BeamStepper.late_voltages`); a speaker force acts from
the first internal step after its arrival too. The integration over a period with changes is
the exact ZOH over the internal steps (:meth:`~acld_plant.simulator.BeamSimulator.end_period`).

Voltages pass the gate first (answers to the beam's own recent samples from one source); a
voltage the gate refuses for its stamp is counted stale, one refused because several sources
publish is not (it still answers the awaited step).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from acld_plant.simulator import BeamSimulator
from acld_plant.voltage_gate import ACCEPTED, MULTIPLE_SOURCES, VoltageGate

#: How many timing values (voltage latency, publication lateness) are kept between two reports.
TIMING_CAPACITY = 2000

_VOLTAGE, _SPEAKER = 0, 1


@dataclass(frozen=True)
class TimingSummary:
    """Percentiles of the timings collected since the last report, ms (NaN when none)."""

    count: int
    p50_ms: float
    p99_ms: float
    max_ms: float


class TimingBuffer:
    """A preallocated buffer of timings in ms, summarized and emptied by each report."""

    def __init__(self, capacity: int = TIMING_CAPACITY) -> None:
        self._values = np.empty(capacity)
        self._count = 0

    def add(self, value_ms: float) -> None:
        """Keep one value (dropped when the buffer is full until the next report)."""
        if self._count < self._values.size:
            self._values[self._count] = value_ms
            self._count += 1

    def summary(self) -> TimingSummary:
        """p50 / p99 / max of the kept values (the lower-index order statistic), then empty."""
        count = self._count
        self._count = 0
        if count == 0:
            return TimingSummary(0, float("nan"), float("nan"), float("nan"))
        ordered = np.sort(self._values[:count])
        return TimingSummary(
            count,
            float(ordered[count // 2]),
            float(ordered[min(count - 1, (99 * count) // 100)]),
            float(ordered[-1]),
        )


class BeamStepper:
    """The beam's sample clock and input rules for one clock mode.

    Parameters
    ----------
    sim : BeamSimulator
        The plant; its ``start_time_s`` must be ``dt`` in lockstep (sample 1 first) and 0 in
        realtime.
    gate : VoltageGate
        Which voltages are applied; its window is 1 sample in lockstep.
    lockstep : bool
        The clock mode.
    publish_tip : callable (stamp_ns: int, tip_m: float) -> None
        Publishes a laser sample.
    publish_applied : callable (stamp_ns: int, voltage_v: float, force_n: float) -> None
        Publishes the inputs that acted over the period starting at ``stamp_ns``.
    publish_clock : callable (stamp_ns: int) -> None, optional
        Publishes ``/clock`` (lockstep).
    monotonic_ns : callable () -> int
        The steady clock, ns (realtime: the publication lateness is read from it).
    """

    def __init__(
        self,
        sim: BeamSimulator,
        gate: VoltageGate,
        lockstep: bool,
        publish_tip: Callable[[int, float], None],
        publish_applied: Callable[[int, float, float], None],
        publish_clock: Callable[[int], None] | None = None,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.sim = sim
        self.gate = gate
        self.lockstep = lockstep
        self.dt_ns = gate.sample_period_ns
        self._publish_tip = publish_tip
        self._publish_applied = publish_applied
        self._publish_clock = publish_clock
        self._monotonic_ns = monotonic_ns
        #: Samples published.
        self.published = 0
        #: Sample periods not served: lockstep steps not answered in time, realtime periods
        #: integrated without a publication.
        self.missed = 0
        #: Inputs refused for their stamp (voltages: forged, expired or duplicate).
        self.stale = 0
        #: Realtime: voltages that arrived later than their sample's instant plus the
        #: actuation delay (they act from the internal step after their arrival).
        self.late_voltages = 0
        self._substeps = sim.substeps
        self._step_ns = self.dt_ns / sim.substeps  # the internal step, ns
        self._delay_ns = sim.delay_steps * self._step_ns
        #: Stamp of the newest published sample, ns.
        self.last_stamp_ns = 0
        #: Realtime: stamp of a sample to the arrival of the voltage answering it, ms.
        self.voltage_latency = TimingBuffer()
        #: Realtime: how late each sample was published after its instant, ms.
        self.publish_lateness = TimingBuffer()
        # Lockstep: the stamp awaited (-1 between steps), inputs got and awaited.
        self._await_ns = -1
        self._got = [False, False]
        self._awaited = [False, False]
        # Realtime: the sample clock's origins.
        self._t0_wall_ns = 0
        self._t0_mono_ns = 0
        # The inputs applied over the last period integrated, published after the next sample.
        self._applied_pending = False
        self._applied_stamp_ns = 0
        self._applied_v = 0.0
        self._applied_force_n = 0.0

    # ------------------------------------------------------------------ inputs
    def on_voltage(self, stamp_ns: int, value: float, now_mono_ns: int = 0) -> str:
        """A voltage stamped ``stamp_ns`` (ns) arrived at ``now_mono_ns`` (steady clock, ns).

        Lockstep: it acts from ``t_k + actuation_delay_s`` (``now_mono_ns`` is not used).
        Realtime: the same if it arrived by then; if later, it acts from the first internal
        step after its arrival and is counted in :attr:`late_voltages`.
        Returns the gate's verdict (:data:`~acld_plant.voltage_gate.ACCEPTED` when it is applied).
        """
        verdict = self.gate.judge(stamp_ns)
        if self.lockstep and stamp_ns == self._await_ns and verdict in (ACCEPTED, MULTIPLE_SOURCES):
            self._got[_VOLTAGE] = True  # the step is answered, applied or not
        if verdict != ACCEPTED:
            if verdict != MULTIPLE_SOURCES:
                self.stale += 1
            return verdict
        if self.lockstep:
            self.sim.command_voltage(value)
            return verdict
        sample_mono_ns = self._mono_of(stamp_ns)
        self.voltage_latency.add((now_mono_ns - sample_mono_ns) * 1e-6)
        period_start_ns = self._t0_mono_ns + self.sim.sample_index * self.dt_ns
        if now_mono_ns - sample_mono_ns <= self._delay_ns:  # in time: from the sample + delay
            step = round((sample_mono_ns - period_start_ns + self._delay_ns) / self._step_ns)
        else:
            self.late_voltages += 1
            step = self._step_after(now_mono_ns, period_start_ns)
        self.sim.command_voltage(value, step)
        return verdict

    def on_speaker(self, stamp_ns: int, value: float, now_mono_ns: int = 0) -> bool:
        """A speaker force stamped ``stamp_ns`` (ns) arrived at ``now_mono_ns``; True when it acts.

        Lockstep: only the first force stamped with the awaited step acts, from ``t_k``.
        Realtime: the latest force acts, whatever its stamp, from the first internal step
        after its arrival.
        """
        if self.lockstep:
            if stamp_ns != self._await_ns or self._got[_SPEAKER]:
                self.stale += 1
                return False
            self._got[_SPEAKER] = True
            self.sim.apply_speaker_force(value)
            return True
        period_start_ns = self._t0_mono_ns + self.sim.sample_index * self.dt_ns
        self.sim.apply_speaker_force(value, self._step_after(now_mono_ns, period_start_ns))
        return True

    # ------------------------------------------------------------------ lockstep
    def begin_step(self) -> int:
        """Lockstep: publish ``/clock`` and the sample of the current step; its stamp (ns).

        Then, off the sample path: the inputs applied over the previous period are published
        and the plant's part of the next integration that needs no input is done.
        """
        stamp_ns = (self.sim.sample_index + 1) * self.dt_ns
        self._await_ns = stamp_ns
        self._got[_VOLTAGE] = self._got[_SPEAKER] = False
        if self._publish_clock is not None:
            self._publish_clock(stamp_ns)
        self._publish_sample(stamp_ns)
        self._after_sample()
        return stamp_ns

    def set_awaited(self, voltage: bool, speaker: bool) -> None:
        """Lockstep: which inputs the current step waits for (those that have a publisher)."""
        self._awaited[_VOLTAGE] = voltage
        self._awaited[_SPEAKER] = speaker

    @property
    def awaited_stamp_ns(self) -> int:
        """Lockstep: the stamp the current step waits for, ns (-1 between steps)."""
        return self._await_ns

    @property
    def answered(self) -> bool:
        """Lockstep: every awaited input of the current step has arrived."""
        got, awaited = self._got, self._awaited
        return (got[0] or not awaited[0]) and (got[1] or not awaited[1])

    def end_step(self) -> None:
        """Lockstep: close the step (missed if not answered) and integrate to the next sample.

        What acted over the period is published after the next sample (:meth:`begin_step`).
        """
        if not self.answered:
            self.missed += 1
        self._await_ns = -1
        self._end_period(self.last_stamp_ns)

    def finish(self) -> None:
        """Lockstep: the last step is closed; publish what acted over it (no next sample will)."""
        self._report_applied()

    # ------------------------------------------------------------------ realtime
    def start_realtime(self, t0_wall_ns: int, t0_mono_ns: int) -> None:
        """Realtime: set the sample clock's origins and publish sample 0."""
        self._t0_wall_ns = int(t0_wall_ns)
        self._t0_mono_ns = int(t0_mono_ns)
        self.gate.origin_ns = self._t0_wall_ns
        self._publish_sample(self._t0_wall_ns)
        self._after_sample()

    def next_due_mono_ns(self) -> int:
        """Realtime: the steady-clock instant of the next sample, ns."""
        return self._t0_mono_ns + (self.sim.sample_index + 1) * self.dt_ns

    def tick(self, now_mono_ns: int) -> None:
        """Realtime: close the period ending at the due sample, publish that sample, then the rest.

        The sample path is the end of the period (the inputs' share of the integration, the
        free response being done already) and the publication; after it come the report of
        the inputs applied, the lateness, and the input-free part of the next integration.
        One period per tick; a whole period or more of lag is integrated too (inputs held) and
        counted as missed. Call it at or after :meth:`next_due_mono_ns`.
        """
        sim = self.sim
        lag = (now_mono_ns - self._t0_mono_ns) // self.dt_ns - (sim.sample_index + 1)
        for _ in range(max(0, lag)):  # periods not served in time: integrated and reported
            self._end_period(self._t0_wall_ns + sim.sample_index * self.dt_ns)
            self._report_applied()
            self.missed += 1
        self._end_period(self._t0_wall_ns + sim.sample_index * self.dt_ns)
        k = sim.sample_index
        self._publish_sample(self._t0_wall_ns + k * self.dt_ns)
        self.publish_lateness.add((self._monotonic_ns() - self._t0_mono_ns - k * self.dt_ns) * 1e-6)
        self._after_sample()

    # ------------------------------------------------------------------ common
    def _mono_of(self, stamp_ns: int) -> int:
        return self._t0_mono_ns + (stamp_ns - self._t0_wall_ns)

    def _step_after(self, now_mono_ns: int, period_start_ns: int) -> int:
        """The first internal step of the current period after ``now_mono_ns`` (at most n)."""
        return min(int((now_mono_ns - period_start_ns) // self._step_ns) + 1, self._substeps)

    def _publish_sample(self, stamp_ns: int) -> None:
        self._publish_tip(stamp_ns, self.sim.measure())
        self.gate.published(stamp_ns)
        self.last_stamp_ns = stamp_ns
        self.published += 1

    def _end_period(self, stamp_ns: int) -> None:
        """Integrate the period opened by the sample stamped ``stamp_ns``; keep its report."""
        self._applied_v = self.sim.end_period()
        self._applied_stamp_ns = stamp_ns
        self._applied_force_n = self.sim.speaker_force_n
        self._applied_pending = True

    def _report_applied(self) -> None:
        if self._applied_pending:
            self._applied_pending = False
            self._publish_applied(self._applied_stamp_ns, self._applied_v, self._applied_force_n)

    def _after_sample(self) -> None:
        """What follows a publication: the report of the last period, the next free response."""
        self._report_applied()
        self.sim.begin_period()
