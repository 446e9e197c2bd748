"""The controller's input guard: one laser sample per slot of the beam's sample grid (no rclpy).

Any participant of the ROS domain may publish on ``/acld/tip_displacement`` with the right
type, and the controller cannot tell who sent a sample. What it can tell is whether a sample
fits the beam's stream: the beam stamps sample k at ``t0 + k dt`` (lockstep: ``k dt``;
realtime: ``t0`` on the wall clock), once per sample, in order. :class:`InputGuard` admits one
sample per slot of that grid, first come, and drops (and counts, by reason):

* ``off_grid``: a stamp more than :data:`GRID_TOLERANCE_NS` from the grid (a foreign clock);
* ``answered``: a second sample for a slot already answered (a replay, a copy);
* ``out_of_order``: a slot older than the last one admitted;
* ``off_timeline``: a slot more than ``max_jump_slots`` away from the last one, either way
  (a stamp of 1970 or 2038).

The grid (its phase ``t0 mod dt`` and the slot) is taken from the first sample. After
``resync_s`` of wall time without an admitted sample (a restarted beam, a reset sim clock, a
forger's sample taken first), a new grid is adopted from the first stream of
:data:`CONFIRM_SAMPLES` samples that continue one another on a grid (the same phase, slots
increasing by at most ``max_jump_slots``); the old grid still admits its next sample
meanwhile. A stream that goes on is never displaced by a jump, and a foreign clock's stamps
(a new phase each) never form such a stream.

The guard also measures the arrival rate: :meth:`InputGuard.window` closes a window of
arrivals and raises the flood alarm when more than ``flood_factor`` x the grid's samples
arrived in it (the grid's count is the larger of the samples admitted and the window's wall
time over ``dt``: a lockstep beam may step faster or slower than the wall clock).

What it cannot do: a forger that stamps its samples on the grid, for the next slot, before the
beam's sample arrives takes that slot (the beam's own sample is then dropped as ``answered``);
only a secured domain (DDS security: authenticated, access-controlled participants) keeps such
a writer out. See docs/robustness.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: Verdicts of :meth:`InputGuard.admit`.
ACCEPTED = "accepted"
OFF_GRID = "off_grid"
ANSWERED = "answered"
OUT_OF_ORDER = "out_of_order"
OFF_TIMELINE = "off_timeline"
DROP_REASONS = (OFF_GRID, ANSWERED, OUT_OF_ORDER, OFF_TIMELINE)

#: Largest distance of a stamp from the grid, ns: the beam's stamps are integer nanoseconds
#: ``t0 + k dt`` exactly; a foreign clock lands this close by chance 2 x 1 us / 5 ms = 0.04 %
#: of the time.
GRID_TOLERANCE_NS = 1_000
#: Largest jump of the slot, either way, taken as the same stream: the law's longest bridged
#: gap (``acld_controller.law.Controller``'s ``max_gap_samples``, 1 s at 200 Hz).
MAX_JUMP_SLOTS = 200
#: Wall time without an admitted sample after which the next sample sets the grid again, s.
RESYNC_S = 0.5
#: Samples continuing one another that a new grid needs after a silence.
CONFIRM_SAMPLES = 3
#: Candidate streams kept while a new grid is sought (the least recently continued go first).
MAX_CANDIDATES = 256
#: Arrivals above this multiple of the grid's samples in a window raise the flood alarm.
FLOOD_FACTOR = 1.5
#: Fewer arrivals in a window never raise the alarm (a start-up burst of a queue's depth).
MIN_FLOOD_ARRIVALS = 50


@dataclass(frozen=True)
class FloodWindow:
    """The arrivals of one window of :meth:`InputGuard.window`.

    Attributes
    ----------
    arrivals : int
        Samples that arrived in the window.
    accepted : int
        Of them, admitted.
    elapsed_s : float
        The window's wall time, s.
    expected : float
        The grid's samples in the window: ``max(accepted, elapsed_s / dt)``.
    alarm : bool
        ``arrivals > flood_factor * expected`` (and at least the minimum count).
    """

    arrivals: int
    accepted: int
    elapsed_s: float
    expected: float
    alarm: bool

    @property
    def ratio(self) -> float:
        """Arrivals over the grid's samples (0 for an empty window)."""
        return self.arrivals / self.expected if self.expected > 0 else 0.0

    def text(self, rate_hz: float) -> str:
        """One line for the diagnostics message."""
        return (
            f"input flood: {self.arrivals} tip samples in {self.elapsed_s:.1f} s, "
            f"{self.ratio:.0f} x the {rate_hz:g} Hz sample grid ({self.arrivals - self.accepted} dropped)"
        )


class InputGuard:
    """Admits one sample per slot of a ``dt_s`` sample grid (see the module's text).

    Parameters
    ----------
    dt_s : float
        The grid's period, s.
    tolerance_ns : int
        Largest distance of an admitted stamp from the grid, ns.
    max_jump_slots : int
        Largest slot jump taken as the same stream.
    resync_s : float
        Wall time without an admitted sample after which the grid is set again, s.
    flood_factor : float
        Arrivals over grid samples above which a window raises the flood alarm.
    min_flood_arrivals : int
        Fewest arrivals of a window that may raise the alarm.
    """

    def __init__(
        self,
        dt_s: float,
        tolerance_ns: int = GRID_TOLERANCE_NS,
        max_jump_slots: int = MAX_JUMP_SLOTS,
        resync_s: float = RESYNC_S,
        flood_factor: float = FLOOD_FACTOR,
        min_flood_arrivals: int = MIN_FLOOD_ARRIVALS,
    ):
        period_ns = round(dt_s * 1e9) if math.isfinite(dt_s) else 0
        if period_ns <= 0:
            raise ValueError(f"dt_s must be a positive period in s, got {dt_s!r}")
        if not 0 <= tolerance_ns < period_ns // 2:
            raise ValueError(f"tolerance_ns must lie in [0, {period_ns // 2}) ns, got {tolerance_ns!r}")
        if max_jump_slots < 1 or not (resync_s > 0 and flood_factor > 1 and min_flood_arrivals >= 1):
            raise ValueError(
                "max_jump_slots and min_flood_arrivals must be >= 1, resync_s > 0 and flood_factor > 1"
            )
        self.dt_s = float(dt_s)
        self.period_ns = period_ns
        self.tolerance_ns = int(tolerance_ns)
        self.max_jump_slots = int(max_jump_slots)
        self.resync_s = float(resync_s)
        self.flood_factor = float(flood_factor)
        self.min_flood_arrivals = int(min_flood_arrivals)
        self.phase_ns: int | None = None
        self.last_slot: int | None = None
        self._last_accepted_s = -math.inf
        #: Samples of each verdict so far.
        self.counts = dict.fromkeys((ACCEPTED, *DROP_REASONS), 0)
        #: Times the grid was set again after a silence.
        self.resyncs = 0
        #: Windows that raised the flood alarm.
        self.alarms = 0
        #: While a new grid is sought: ``{phase bucket: [phase ns, last slot, samples]}``.
        self._candidates: dict[int, list[int]] = {}
        self._buckets = -(-self.period_ns // max(self.tolerance_ns, 1))
        self._window_start_s: float | None = None
        self._window_arrivals = 0
        self._window_accepted = 0

    @property
    def dropped(self) -> int:
        return sum(self.counts[reason] for reason in DROP_REASONS)

    def admit(self, stamp_ns: int, now_s: float) -> str:
        """The verdict on a sample stamped ``stamp_ns`` (ns) arriving at wall time ``now_s``
        (s, monotonic): :data:`ACCEPTED` or one of :data:`DROP_REASONS`."""
        verdict = self._judge(int(stamp_ns), float(now_s))
        self.counts[verdict] += 1
        if self._window_start_s is None:
            self._window_start_s = float(now_s)
        self._window_arrivals += 1
        if verdict == ACCEPTED:
            self._window_accepted += 1
            self._last_accepted_s = float(now_s)
        return verdict

    def _judge(self, stamp_ns: int, now_s: float) -> str:
        if self.phase_ns is None or self.last_slot is None:
            self.phase_ns = stamp_ns % self.period_ns
            self.last_slot = (stamp_ns - self.phase_ns) // self.period_ns
            return ACCEPTED
        verdict, slot = self._on_grid(stamp_ns, self.phase_ns, self.last_slot)
        if verdict == ACCEPTED:
            self.last_slot = slot
            self._candidates.clear()
        elif now_s - self._last_accepted_s >= self.resync_s and self._adopt(stamp_ns):
            return ACCEPTED
        return verdict

    def _on_grid(self, stamp_ns: int, phase_ns: int, last_slot: int) -> tuple[str, int]:
        """(verdict, slot) of a stamp against the grid of ``phase_ns`` whose last slot is
        ``last_slot``."""
        offset = (stamp_ns - phase_ns) % self.period_ns
        if min(offset, self.period_ns - offset) > self.tolerance_ns:
            return OFF_GRID, last_slot
        slot = (stamp_ns - phase_ns + self.period_ns // 2) // self.period_ns
        gap = slot - last_slot
        if gap == 0:
            return ANSWERED, slot
        if abs(gap) > self.max_jump_slots:
            return OFF_TIMELINE, slot
        if gap < 0:
            return OUT_OF_ORDER, slot
        return ACCEPTED, slot

    def _adopt(self, stamp_ns: int) -> bool:
        """After a silence: continue the candidate stream the stamp belongs to, or start one;
        True when that stream has :data:`CONFIRM_SAMPLES` samples and becomes the grid."""
        phase = stamp_ns % self.period_ns
        bucket = round(phase / max(self.tolerance_ns, 1)) % self._buckets
        for key in ((bucket - 1) % self._buckets, bucket, (bucket + 1) % self._buckets):
            candidate = self._candidates.get(key)
            if candidate is None:
                continue
            verdict, slot = self._on_grid(stamp_ns, candidate[0], candidate[1])
            if verdict == OFF_GRID:
                continue
            if verdict != ACCEPTED:
                return False
            del self._candidates[key]  # continued: the most recent again
            candidate[1], candidate[2] = slot, candidate[2] + 1
            if candidate[2] >= CONFIRM_SAMPLES:
                self.phase_ns, self.last_slot = candidate[0], slot
                self.resyncs += 1
                self._candidates.clear()
                return True
            self._candidates[key] = candidate
            return False
        if len(self._candidates) >= MAX_CANDIDATES:
            del self._candidates[next(iter(self._candidates))]
        self._candidates[bucket] = [phase, (stamp_ns - phase) // self.period_ns, 1]
        return False

    def window(self, now_s: float) -> FloodWindow:
        """Close the arrival window at wall time ``now_s`` (s, monotonic) and start the next."""
        start = self._window_start_s if self._window_start_s is not None else float(now_s)
        elapsed = max(float(now_s) - start, 0.0)
        expected = max(float(self._window_accepted), elapsed / self.dt_s)
        arrivals = self._window_arrivals
        alarm = arrivals >= self.min_flood_arrivals and arrivals > self.flood_factor * expected
        out = FloodWindow(arrivals, self._window_accepted, elapsed, expected, alarm)
        self.alarms += alarm
        self._window_start_s = float(now_s)
        self._window_arrivals = self._window_accepted = 0
        return out

    def diagnostic_values(self) -> dict[str, Any]:
        """The guard's counters for ``/diagnostics``."""
        return {
            "input_dropped_samples": self.dropped,
            **{f"input_dropped_{reason}": self.counts[reason] for reason in DROP_REASONS},
            "input_resyncs": self.resyncs,
            "input_flood_alarms": self.alarms,
        }
