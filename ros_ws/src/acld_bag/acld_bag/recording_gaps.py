"""What a recording is missing: gaps in the sample grid of its signal topics, and stalls.

The beam stamps every sample ``t0 + k dt`` (realtime) or ``t_k`` (lockstep), the controller
answers each with its stamp, and the speaker follows the same grid; so a signal topic whose
stamps lie on a grid of one period and skip ``n`` grid points lost ``n`` samples before the
bag (a stalled or overloaded recorder, a lost reliable history, a silent publisher).
:class:`GapDetector` learns each topic's period from its first stamps, checks that they lie on
its grid (a topic off any grid, such as the wall-clock excitation, is left unchecked and said
so), and lists every gap. :class:`StallWatch` measures the recorder's own pauses between
periodic ticks (a SIGSTOP, a swapped-out process). No rclpy here; times in integer ns.

The table goes into the bag's ``custom_data`` (:meth:`GapDetector.custom_data`), which
``ros2 bag info`` prints.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

#: Stamps from which a topic's period is learned (the median spacing of the first ones).
LEARN_STAMPS = 21
#: A stamp is on the grid when it is within this much of a multiple of the period, ns.
GRID_TOLERANCE_NS = 1_000
#: Gaps listed in the bag; beyond it only the totals are kept.
MAX_LISTED_GAPS = 200
#: custom_data keys of the table and its totals.
GAPS_KEY = "acld_recording.gaps"
MISSING_KEY = "acld_recording.missing_samples"
CHECKED_KEY = "acld_recording.checked_topics"
UNCHECKED_KEY = "acld_recording.unchecked_topics"
STALL_KEY = "acld_recording.longest_stall_s"
#: custom_data key of the time base of the log times: ``sim`` (the beam's /clock, lockstep)
#: or ``wall``.
TIME_KEY = "acld_recording.time"


@dataclass(frozen=True)
class Gap:
    """Samples missing on one topic between two recorded stamps (ns)."""

    topic: str
    after_ns: int
    before_ns: int
    missing: int

    def describe(self) -> str:
        return (
            f"{self.topic}: {self.missing} samples missing between {self.after_ns / 1e9:.3f} s "
            f"and {self.before_ns / 1e9:.3f} s"
        )


@dataclass
class _Track:
    learning: list[int] = field(default_factory=list)
    period_ns: int = 0
    last_ns: int | None = None
    on_grid: bool | None = None
    missing: int = 0


class GapDetector:
    """Gaps of the sample grid on ``topics``.

    Parameters
    ----------
    topics : iterable of str
        The signal topics to check (the others are ignored by :meth:`note`).
    """

    def __init__(self, topics: Iterable[str]) -> None:
        self._tracks = {topic: _Track() for topic in topics}
        self.gaps: list[Gap] = []
        self.gap_count = 0

    def note(self, topic: str, stamp_ns: int) -> Gap | None:
        """Take the stamp of one recorded message; the gap before it, if it closes one."""
        track = self._tracks.get(topic)
        if track is None or track.on_grid is False:
            return None
        if track.on_grid is None:
            track.learning.append(int(stamp_ns))
            if len(track.learning) >= LEARN_STAMPS:
                self._learn(topic, track)
            return None
        return self._step(topic, track, int(stamp_ns))

    def _learn(self, topic: str, track: _Track) -> None:
        stamps = track.learning
        steps = sorted(b - a for a, b in itertools.pairwise(stamps) if b > a)
        period = steps[len(steps) // 2] if steps else 0
        on_grid = period > 0 and all(
            abs((s - stamps[0]) - period * round((s - stamps[0]) / period)) <= GRID_TOLERANCE_NS
            for s in stamps
        )
        track.on_grid = on_grid
        track.period_ns = period
        if on_grid:
            learned, track.learning = stamps, []
            for stamp in learned:
                self._step(topic, track, stamp)

    def _step(self, topic: str, track: _Track, stamp_ns: int) -> Gap | None:
        last = track.last_ns
        if last is None or stamp_ns <= last:
            # The first stamp, or one at or before the last (a repeat, a restarted timeline):
            # the grid continues from the newest stamp.
            track.last_ns = stamp_ns if last is None else max(last, stamp_ns)
            return None
        track.last_ns = stamp_ns
        missing = round((stamp_ns - last) / track.period_ns) - 1
        if missing < 1:
            return None
        gap = Gap(topic, last, stamp_ns, missing)
        track.missing += missing
        self.gap_count += 1
        if len(self.gaps) < MAX_LISTED_GAPS:
            self.gaps.append(gap)
        return gap

    @property
    def missing_samples(self) -> int:
        """Samples missing over every checked topic."""
        return sum(track.missing for track in self._tracks.values())

    def checked(self) -> dict[str, float]:
        """Topic -> period (s) of every topic found on a grid."""
        return {t: track.period_ns / 1e9 for t, track in self._tracks.items() if track.on_grid}

    def unchecked(self) -> list[str]:
        """Topics whose stamps lie on no grid (nothing said about their gaps)."""
        return [t for t, track in self._tracks.items() if track.on_grid is False]

    def custom_data(self, longest_stall_s: float = 0.0) -> dict[str, str]:
        """The bag's record of it: totals, the checked topics, the gap table (JSON rows of
        topic, after_ns, before_ns, missing), the recorder's longest stall."""
        data = {
            MISSING_KEY: str(self.missing_samples),
            CHECKED_KEY: ",".join(self.checked()),
            GAPS_KEY: json.dumps(
                [[g.topic, g.after_ns, g.before_ns, g.missing] for g in self.gaps], separators=(",", ":")
            ),
            STALL_KEY: f"{longest_stall_s:.3f}",
        }
        if self.unchecked():
            data[UNCHECKED_KEY] = ",".join(self.unchecked())
        return data


def gaps_from_custom_data(custom_data: dict[str, str]) -> list[Gap] | None:
    """The gap table of a bag's custom_data; None when the bag has none (an older recorder,
    rosbag2) or it cannot be read."""
    text = custom_data.get(GAPS_KEY)
    if text is None:
        return None
    try:
        rows = json.loads(text)
        return [Gap(str(t), int(a), int(b), int(n)) for t, a, b, n in rows]
    except (ValueError, TypeError):
        return None


class StallWatch:
    """The recorder's own pauses: ticks expected every ``period_s`` that came late.

    Parameters
    ----------
    period_s : float
        The tick period, s.
    threshold_s : float
        A pause longer than this beyond the period counts as a stall, s.
    """

    def __init__(self, period_s: float, threshold_s: float = 0.5) -> None:
        self.period_s = float(period_s)
        self.threshold_s = float(threshold_s)
        self._last_s: float | None = None
        self.stalls = 0
        self.longest_s = 0.0
        self.total_s = 0.0

    def tick(self, now_s: float) -> float | None:
        """A tick at monotonic ``now_s``; the stall it ends (s), or None."""
        last, self._last_s = self._last_s, now_s
        if last is None:
            return None
        late = now_s - last - self.period_s
        if not math.isfinite(late) or late <= self.threshold_s:
            return None
        self.stalls += 1
        self.total_s += late
        self.longest_s = max(self.longest_s, late)
        return late
