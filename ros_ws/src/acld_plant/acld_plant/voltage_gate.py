"""Which voltage commands the beam applies: answers to its own recent samples, from one source.

Owns :class:`VoltageGate`, its counters :class:`GateStats`, the verdicts of
:meth:`VoltageGate.judge` and the ``voltage_source_policy`` choices. Stamps in ns. The beam's
use of it is :mod:`acld_plant.beam_stepper`; the rules are in docs/model.md (Voltage sources).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Final

from acld_plant.errors import SimulatorError

#: Parameter ``voltage_source_policy`` of the beam: what it does with more than one publisher
#: on the voltage topic (see :class:`VoltageGate`).
VOLTAGE_SOURCE_POLICIES: Final = ("any", "first", "refuse-multiple")
#: Verdicts of :meth:`VoltageGate.judge`.
ACCEPTED: Final = "accepted"
FORGED: Final = "forged"
EXPIRED: Final = "expired"
DUPLICATE: Final = "duplicate"
MULTIPLE_SOURCES: Final = "multiple_sources"


@dataclass(frozen=True)
class GateStats:
    """Counters of a :class:`VoltageGate`.

    Attributes
    ----------
    accepted : int
        Voltages passed on to the actuator.
    forged : int
        Stamps that were never a sample of this beam: off its sample grid, ahead of its newest
        sample, before its first one, or a sample it never published.
    expired : int
        Stamps of its samples older than the window, or older than the voltage last accepted.
    duplicate : int
        Second answers to the sample last accepted (refused unless the policy is ``any``).
    multiple_sources : int
        Voltages refused because more than one publisher was on the topic
        (policy ``refuse-multiple``).
    publishers : int
        Publishers on the voltage topic at the last count.
    """

    accepted: int
    forged: int
    expired: int
    duplicate: int
    multiple_sources: int
    publishers: int

    @property
    def refused_stamps(self) -> int:
        """Voltages refused for their stamp (forged, expired or duplicate)."""
        return self.forged + self.expired + self.duplicate


class VoltageGate:
    """Which voltage commands the beam applies: answers to its own recent samples, one source.

    The contract stamps a voltage with the laser sample it answers, so a voltage is applied
    only if its stamp is one of the samples the beam published within the last
    ``window_samples`` sample periods (lockstep: 1, the step being awaited; realtime: the
    watchdog window). Every other voltage is refused and counted by kind (see
    :class:`GateStats`). With policy ``first`` or ``refuse-multiple`` only the first answer to
    a sample is applied; with ``any`` a later answer to the same sample replaces it. With
    ``refuse-multiple``, while more than one publisher is on the voltage topic
    (:meth:`set_publishers`), every voltage is refused and :attr:`holding` is True: the beam
    then holds its actuator at 0 V until one publisher remains.

    Parameters
    ----------
    sample_period_ns : int
        The beam's sample period, ns (positive).
    origin_ns : int
        Stamp of sample 0, ns: every sample's stamp is ``origin_ns + k * sample_period_ns``.
    window_samples : int
        Number of newest sample periods whose samples may be answered (>= 1).
    policy : str
        One of :data:`VOLTAGE_SOURCE_POLICIES`.
    """

    def __init__(
        self, sample_period_ns: int, origin_ns: int, window_samples: int, policy: str = "refuse-multiple"
    ) -> None:
        if (
            isinstance(sample_period_ns, bool)
            or not isinstance(sample_period_ns, int)
            or sample_period_ns <= 0
        ):
            raise SimulatorError(f"sample_period_ns must be a positive integer, got {sample_period_ns!r}")
        if policy not in VOLTAGE_SOURCE_POLICIES:
            raise SimulatorError(f"policy must be one of {VOLTAGE_SOURCE_POLICIES}, got {policy!r}")
        self.sample_period_ns = sample_period_ns
        self.origin_ns = int(origin_ns)
        self.policy = policy
        self.window_samples = 1
        self.set_window(window_samples)
        self._recent: deque[int] = deque()
        self._recent_set: set[int] = set()
        self._first_ns: int | None = None
        self._last_accepted_ns: int | None = None
        self._publishers = 0
        self._counts = dict.fromkeys((ACCEPTED, FORGED, EXPIRED, DUPLICATE, MULTIPLE_SOURCES), 0)

    def set_window(self, window_samples: int) -> None:
        """Set how many newest sample periods may be answered (>= 1)."""
        if isinstance(window_samples, bool) or not isinstance(window_samples, int) or window_samples < 1:
            raise SimulatorError(f"window_samples must be an integer >= 1, got {window_samples!r}")
        self.window_samples = window_samples

    def published(self, stamp_ns: int) -> None:
        """Record a sample the beam has just published (stamps strictly increasing)."""
        stamp_ns = int(stamp_ns)
        if self._recent and stamp_ns <= self._recent[-1]:
            raise SimulatorError(f"sample stamps must increase: {stamp_ns} after {self._recent[-1]} ns")
        if self._first_ns is None:
            self._first_ns = stamp_ns
        self._recent.append(stamp_ns)
        self._recent_set.add(stamp_ns)
        oldest_allowed = stamp_ns - (self.window_samples - 1) * self.sample_period_ns
        while self._recent[0] < oldest_allowed:
            self._recent_set.discard(self._recent.popleft())

    def set_publishers(self, count: int) -> None:
        """Record how many publishers the voltage topic has now."""
        self._publishers = max(0, int(count))

    @property
    def holding(self) -> bool:
        """True while policy ``refuse-multiple`` refuses every voltage (more than one source)."""
        return self.policy == "refuse-multiple" and self._publishers > 1

    @property
    def multiple_sources(self) -> bool:
        """True while more than one publisher is on the voltage topic."""
        return self._publishers > 1

    def judge(self, stamp_ns: int) -> str:
        """The verdict on a voltage stamped ``stamp_ns``: :data:`ACCEPTED` or why not.

        Stamps are judged first, so a verdict of :data:`MULTIPLE_SOURCES` means the stamp was
        a valid answer (a lockstep beam counts the step as answered) that the policy refused.
        """
        stamp_ns = int(stamp_ns)
        verdict = self._judge_stamp(stamp_ns)
        if verdict == ACCEPTED and self.holding:
            verdict = MULTIPLE_SOURCES
        elif verdict == ACCEPTED:
            self._last_accepted_ns = stamp_ns
        self._counts[verdict] += 1
        return verdict

    def _judge_stamp(self, stamp_ns: int) -> str:
        if stamp_ns in self._recent_set:
            last = self._last_accepted_ns
            if last is not None and stamp_ns < last:
                return EXPIRED
            if last is not None and stamp_ns == last and self.policy != "any":
                return DUPLICATE
            return ACCEPTED
        on_grid = (stamp_ns - self.origin_ns) % self.sample_period_ns == 0
        if (
            on_grid
            and self._recent
            and self._first_ns is not None
            and self._first_ns <= stamp_ns < self._recent[0]
        ):
            return EXPIRED
        return FORGED

    def stats(self) -> GateStats:
        """Snapshot of the counters."""
        c = self._counts
        return GateStats(
            accepted=c[ACCEPTED],
            forged=c[FORGED],
            expired=c[EXPIRED],
            duplicate=c[DUPLICATE],
            multiple_sources=c[MULTIPLE_SOURCES],
            publishers=self._publishers,
        )
