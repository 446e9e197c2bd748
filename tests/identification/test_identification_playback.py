"""The player's decisions without ROS: topic selection, the played stretch, bag time from wall
time at a playback factor that changes while playing, gaps skipped, refusals at start."""

from __future__ import annotations

import pytest

from acld_core.contract import CLOCK_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
from acld_identification.playback import (
    DEFAULT_MAX_GAP_S,
    PlaybackClock,
    PlayOptions,
    rate_problem,
    start_problem,
)

S = 1_000_000_000  # ns per s


def test_topic_selection_follows_rosbag2s_options_and_drops_the_bags_clock_when_clocking():
    assert PlayOptions().plays(TIP_TOPIC) and PlayOptions().plays(CLOCK_TOPIC)
    assert not PlayOptions(clock_hz=100.0).plays(CLOCK_TOPIC)
    only = PlayOptions(topics=(TIP_TOPIC,))
    assert only.plays(TIP_TOPIC) and not only.plays(VOLTAGE_TOPIC)
    assert not PlayOptions(regex="voltage").plays(TIP_TOPIC)
    assert not PlayOptions(exclude_regex="tip").plays(TIP_TOPIC)
    assert not PlayOptions(exclude_topics=(TIP_TOPIC,)).plays(TIP_TOPIC)


def test_the_window_starts_at_the_offset_and_lasts_the_duration():
    assert PlayOptions().window(5 * S) == (5 * S, None)
    assert PlayOptions(start_offset_s=1.5, playback_duration_s=2.0).window(5 * S) == (
        int(6.5 * S),
        int(8.5 * S),
    )


def test_bag_time_runs_at_the_rate_and_does_not_jump_when_the_rate_changes():
    clock = PlaybackClock(first_ns=100 * S, rate=2.0, now_ns=0)
    assert clock.bag_now(1 * S) == 102 * S
    # Three seconds in at rate 2, then rate 0.5: bag time continues from 106 s at half speed.
    clock.set_rate(0.5, now_ns=3 * S)
    assert clock.bag_now(3 * S) == 106 * S
    assert clock.bag_now(5 * S) == 107 * S
    # A message recorded at 108 s is due 2 s of wall time later at rate 0.5.
    assert clock.wait_s(108 * S, now_ns=5 * S) == pytest.approx(2.0)
    assert clock.wait_s(106 * S, now_ns=5 * S) == pytest.approx(-2.0)


def test_a_gap_longer_than_max_gap_is_skipped_and_a_shorter_one_waited_through():
    clock = PlaybackClock(first_ns=0, rate=1.0, now_ns=0, max_gap_s=DEFAULT_MAX_GAP_S)
    assert clock.skip_gap(0, now_ns=0) == 0
    assert clock.skip_gap(9 * S, now_ns=0) == 0  # 9 s: waited through
    assert clock.wait_s(9 * S, now_ns=0) == pytest.approx(9.0)
    # 20 s after the previous message: skipped, the message is due now.
    assert clock.skip_gap(29 * S, now_ns=9 * S) == 20 * S
    assert clock.wait_s(29 * S, now_ns=9 * S) == 0.0
    assert clock.bag_now(10 * S) == 30 * S
    waiting = PlaybackClock(first_ns=0, rate=1.0, now_ns=0, max_gap_s=0.0)
    waiting.skip_gap(0, now_ns=0)
    assert waiting.skip_gap(100 * S, now_ns=0) == 0  # 0: every gap is waited through


def test_refusals_at_start_name_the_value():
    assert rate_problem(1.0) is None
    assert rate_problem(0.0) == "rate must be a positive factor, got 0.0"
    assert "rate = 2000000.0 is outside" in rate_problem(2e6)
    assert start_problem(1.0, 0.0, lockstep=True) is None
    assert start_problem(1.0, 100.0, lockstep=True) == (
        "lockstep publishes /clock from the recorded stamps; clock_hz must be 0 with it"
    )
    assert "clock_hz = 20000.0 is outside" in start_problem(1.0, 2e4, lockstep=False)
