"""The one aligner of recorded signals: grid, duplicates, gaps, matching by stamp or hold."""

from __future__ import annotations

import numpy as np
import pytest

from acld_core.aligned_signals import AlignedSignals, align_series
from acld_core.errors import SignalError

DT_NS = 5_000_000


def grid(n: int, start: int = 1) -> np.ndarray:
    return (np.arange(n, dtype=np.int64) + start) * DT_NS


def test_a_voltage_stamped_with_its_sample_is_matched_by_stamp_and_a_missing_one_is_absent():
    stamps = grid(100)
    tip = (stamps, np.linspace(0, 1, 100))
    answered = np.delete(np.arange(100), [10, 11])  # two samples never answered
    voltage = (stamps[answered], answered * 0.5)
    aligned = align_series({"tip_displacement": tip, "control_voltage": voltage})
    assert aligned.matching["control_voltage"] == "stamp"
    seen = aligned.seen("control_voltage")
    assert not seen[10] and not seen[11] and seen.sum() == 98
    assert aligned["control_voltage"][12] == 6.0 and aligned["control_voltage"][10] == 0.0
    assert [issue.kind for issue in aligned.issues] == ["missing control_voltage"] * 2


def test_a_force_on_its_own_clock_is_held_and_absent_before_its_first_sample():
    stamps = grid(100)
    force_stamps = stamps[5:] - DT_NS // 2  # between the tip samples, from sample 4 on
    aligned = align_series(
        {"tip_displacement": (stamps, np.zeros(100)), "speaker_force": (force_stamps, np.arange(95.0))}
    )
    assert aligned.matching["speaker_force"] == "hold"
    assert not aligned.seen("speaker_force")[:5].any() and aligned.seen("speaker_force")[5:].all()
    assert aligned["speaker_force"][5] == 0.0 and aligned["speaker_force"][99] == 94.0


def test_duplicates_keep_the_first_sample_and_gaps_and_jitter_are_reported_where_they_end():
    stamps = grid(50)
    stamps = np.concatenate([stamps[:20], stamps[19:20], stamps[22:]])  # a duplicate, then a gap
    stamps[30] += DT_NS // 2  # jitter: 7.5 ms then 2.5 ms
    values = np.arange(stamps.size, dtype=float)
    aligned = align_series({"tip_displacement": (stamps, values)})
    kinds = {(issue.kind, issue.index) for issue in aligned.issues}
    assert ("duplicate", 20) in kinds and ("gap", 20) in kinds
    assert aligned["tip_displacement"][19] == 19.0  # the first of the two samples at t_20
    assert {kind for kind, _ in kinds} == {"duplicate", "gap", "jitter"}


def test_session_time_starts_at_the_first_step_for_simulated_stamps_even_when_recorded_late():
    late = align_series({"tip_displacement": (grid(300, start=101), np.zeros(300))})
    assert late.origin_s == pytest.approx(0.005)
    assert late.window(0.0, 1.0).samples == 100
    wall = align_series({"tip_displacement": (1_700_000_000_000_000_000 + grid(10), np.zeros(10))})
    assert wall.origin_s == pytest.approx(wall.time_s[0])


def test_bad_shapes_and_too_few_samples_are_refused_with_the_reason():
    with pytest.raises(SignalError, match="at least 2 needed"):
        align_series({"tip_displacement": (grid(1), np.zeros(1))})
    with pytest.raises(SignalError, match="must be equal 1-D shapes"):
        align_series({"tip_displacement": (grid(5), np.zeros(4))})
    with pytest.raises(SignalError, match="must have shape"):
        AlignedSignals(grid(3), ("a",), np.zeros((2, 3)), np.zeros((2, 3), dtype=bool))
    aligned = align_series({"tip_displacement": (grid(5), np.zeros(5))})
    with pytest.raises(SignalError, match="no signal 'speaker_force'"):
        aligned.seen("speaker_force")
