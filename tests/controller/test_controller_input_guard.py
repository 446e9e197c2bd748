"""The controller's input guard, in-process: one laser sample per slot of the beam's grid, the
rest dropped and counted by reason; the flood alarm; a new grid only from a stream that
continues itself; and what it cannot stop (a forger on the grid, first)."""

from __future__ import annotations

import numpy as np
import pytest

from acld_controller.input_guard import (
    ACCEPTED,
    ANSWERED,
    CONFIRM_SAMPLES,
    OFF_GRID,
    OFF_TIMELINE,
    OUT_OF_ORDER,
    InputGuard,
)

DT = 0.005
DT_NS = 5_000_000
T0 = 1_797_000_000_123_456_789  # a realtime beam's origin on the wall clock, ns


def test_the_beams_stream_passes_a_10_khz_flood_untouched_and_every_forgery_is_counted():
    """2 s of the beam at 200 Hz under a 10 kHz flood of wall-clock stamps, stamps of 1970,
    zeros and copies of the beam's last stamp: every beam sample is admitted, nothing else."""
    rng = np.random.default_rng(26)
    guard = InputGuard(DT)
    events = []  # (arrival s, stamp ns, legit)
    for k in range(400):
        events.append((k * DT, T0 + k * DT_NS, True))
    kinds = {"wall": 0, "1970": 0, "zero": 0, "copy": 0}
    for j in range(20_000):
        at = j * 1e-4 + 1e-5 * rng.random()
        kind = ("wall", "1970", "zero", "copy")[j % 4]
        if kind == "wall":
            stamp = T0 + round(at * 1e9) + int(rng.integers(0, DT_NS))
            offset = (stamp - T0) % DT_NS
            if min(offset, DT_NS - offset) <= 1_000:
                stamp += 2_000  # (0.04 % of such stamps land on the grid: test_a_forger_on_the_grid...)
        elif kind == "1970":
            stamp = 1_000_000 * j + 7
        elif kind == "zero":
            stamp = 0
        else:
            stamp = T0 + int(at // DT) * DT_NS  # the beam's newest sample, again
            at += 1e-6  # after the beam's own
        kinds[kind] += 1
        events.append((at, stamp, False))
    events.sort(key=lambda e: e[0])
    verdicts = {True: [], False: []}
    for at, stamp, legit in events:
        verdicts[legit].append(guard.admit(stamp, at))
    assert verdicts[True] == [ACCEPTED] * 400
    assert ACCEPTED not in verdicts[False]
    assert guard.counts[ANSWERED] == kinds["copy"]
    foreign = kinds["wall"] + kinds["1970"] + kinds["zero"]
    assert guard.counts[OFF_GRID] + guard.counts[OFF_TIMELINE] == foreign
    assert guard.dropped == 20_000 and guard.counts[ACCEPTED] == 400 and guard.resyncs == 0


def test_each_drop_reason():
    guard = InputGuard(DT)
    assert guard.admit(T0, 0.0) == ACCEPTED  # the first sample sets the grid
    assert guard.admit(T0 + DT_NS, 0.005) == ACCEPTED
    assert guard.admit(T0 + DT_NS, 0.006) == ANSWERED
    assert guard.admit(T0 + DT_NS + 1_001, 0.006) == OFF_GRID
    assert guard.admit(T0 + 2 * DT_NS - 1_000, 0.007) == ACCEPTED  # within 1 us of the grid
    assert guard.admit(T0, 0.008) == OUT_OF_ORDER
    assert guard.admit(T0 + 500 * DT_NS, 0.009) == OFF_TIMELINE  # 2.5 s ahead
    assert guard.admit(T0 - 500 * DT_NS, 0.009) == OFF_TIMELINE
    assert guard.admit(T0 + 10 * DT_NS, 0.010) == ACCEPTED  # a gap the law bridges
    values = guard.diagnostic_values()
    assert values["input_dropped_samples"] == 5
    reasons = ("off_grid", "answered", "out_of_order", "off_timeline")
    assert [values[f"input_dropped_{r}"] for r in reasons] == [1, 1, 1, 2]


def test_the_flood_alarm_counts_arrivals_against_the_grid_in_both_clocks():
    guard = InputGuard(DT)
    for k in range(200):  # realtime: 1 s, 200 samples
        guard.admit(T0 + k * DT_NS, k * DT)
    quiet = guard.window(1.0)
    assert not quiet.alarm and quiet.arrivals == 200 and quiet.ratio == pytest.approx(1.0)
    for k in range(200, 1200):  # lockstep faster than the wall clock: 1000 steps in 1 s
        guard.admit(T0 + k * DT_NS, 1.0 + (k - 200) * 1e-3)
    fast = guard.window(2.0)
    assert not fast.alarm and fast.accepted == 1000
    for j in range(10_000):  # a 10 kHz flood beside the beam's 200 Hz
        guard.admit(j, 2.0 + j * 1e-4)
        if j % 50 == 0:
            guard.admit(T0 + (1200 + j // 50) * DT_NS, 2.0 + j * 1e-4)
    flood = guard.window(3.0)
    assert flood.alarm and flood.arrivals == 10_200 and flood.accepted == 200
    assert flood.ratio == pytest.approx(51.0)
    assert "10200 tip samples in 1.0 s, 51 x the 200 Hz sample grid (10000 dropped)" in flood.text(200.0)
    assert guard.alarms == 1
    assert not guard.window(3.0).alarm  # a new, empty window


def test_a_new_grid_needs_a_stream_that_continues_itself():
    guard = InputGuard(DT)
    for k in range(1, 11):
        assert guard.admit(k * DT_NS, k * 0.01) == ACCEPTED  # a lockstep beam
    # The beam restarts (its clock back to step 1) after 2 s: the old grid refuses the jump,
    # the new stream becomes the grid at its CONFIRM_SAMPLES-th sample.
    verdicts = [guard.admit(k * DT_NS + 3, 2.1 + k * 0.01) for k in range(1, 6)]
    assert verdicts[: CONFIRM_SAMPLES - 1] == [OUT_OF_ORDER] * (CONFIRM_SAMPLES - 1)
    assert verdicts[CONFIRM_SAMPLES - 1 :] == [ACCEPTED] * (6 - CONFIRM_SAMPLES)
    assert guard.resyncs == 1
    # After a silence the old stream, going on, is taken at once (a paused lockstep beam).
    assert guard.admit(6 * DT_NS + 3, 5.0) == ACCEPTED and guard.resyncs == 1


def test_a_forger_first_on_the_wire_loses_the_grid_once_it_cannot_continue_it():
    rng = np.random.default_rng(27)
    guard = InputGuard(DT)
    assert guard.admit(123_456_789, 0.0) == ACCEPTED  # a forged wall-clock stamp came first
    legit = []
    for k in range(1, 201):  # the beam's stream, with a flood of random stamps in between
        at = k * DT
        for _ in range(50):
            guard.admit(int(rng.integers(0, 10**15)), at - 1e-4 * rng.random())
        legit.append(guard.admit(k * DT_NS, at))
    first = legit.index(ACCEPTED)
    # Dropped until the forged grid has been silent for resync_s, then confirmed in 3 samples.
    assert first == round(guard.resync_s / DT) + CONFIRM_SAMPLES - 1 - 1
    assert legit[first:] == [ACCEPTED] * (200 - first)


def test_a_forger_on_the_grid_first_takes_the_slot():
    """What the guard cannot do: a forged sample on the grid, for the next slot, ahead of the
    beam's own is admitted and the beam's is dropped as answered (docs/robustness.md)."""
    guard = InputGuard(DT)
    assert guard.admit(T0, 0.0) == ACCEPTED
    assert guard.admit(T0 + DT_NS, 0.004) == ACCEPTED  # forged, plausible
    assert guard.admit(T0 + DT_NS, 0.005) == ANSWERED  # the beam's own


def test_arguments_are_checked():
    for kwargs in ({"dt_s": 0.0}, {"dt_s": float("nan")}, {"tolerance_ns": DT_NS}, {"flood_factor": 1.0}):
        with pytest.raises(ValueError):
            InputGuard(**{"dt_s": DT, **kwargs})
