"""SpeakerCore in-process: the force answering each /clock stamp, the wall sample grid, settings."""

from __future__ import annotations

import pytest

from acld_plant.errors import SpeakerSignalError
from acld_plant.speaker_core import SPEAKER_PARAMETERS, SpeakerCore
from acld_plant.waveforms import SignalGenerator, SpeakerSignal

DT_NS = 5_000_000


def core(**values):
    start = {spec.name: spec.default for spec in SPEAKER_PARAMETERS}
    start.update(values)
    return SpeakerCore(start)


def test_a_clock_stamp_is_answered_with_the_pure_signal_at_its_sample():
    speaker = core(signal="chirp", amplitude_n=0.1, chirp_start_hz=2.0, chirp_end_hz=40.0)
    chirp = SignalGenerator(
        SpeakerSignal(kind="chirp", amplitude_n=0.1, chirp_start_hz=2.0, chirp_end_hz=40.0)
    )
    assert [speaker.at_clock(k * DT_NS) for k in range(1, 61)] == [chirp.sample(k) for k in range(1, 61)]
    assert speaker.published == 60 and speaker.missed == 0


def test_wall_ticks_keep_to_the_sample_grid_and_count_what_they_skip():
    speaker = core(signal="sine", amplitude_n=0.05, frequency_hz=10.0)
    sine = SignalGenerator(SpeakerSignal(kind="sine", amplitude_n=0.05, frequency_hz=10.0))
    t0_wall, t0_mono = 1_000_000_000_000, 7_000_000_000
    speaker.start_wall(t0_wall, t0_mono)
    assert speaker.tick(t0_mono + DT_NS + 100_000) == (t0_wall + DT_NS, sine.sample(1))
    # 2.5 periods late: samples 2 and 3 are skipped, sample 4 published with its own stamp.
    assert speaker.tick(t0_mono + 4 * DT_NS + 2_500_000) == (t0_wall + 4 * DT_NS, sine.sample(4))
    assert (speaker.published, speaker.missed) == (2, 2)


def test_changes_are_checked_as_a_whole_and_take_effect_at_the_next_sample():
    speaker = core(signal="sine", amplitude_n=0.1)
    reason = speaker.check_change({"amplitude_n": 2.0})
    assert "amplitude_n" in reason and "force_limit_n" in reason
    assert speaker.check_change({"sample_rate_hz": 100.0}).startswith("sample_rate_hz is read-only")
    assert speaker.check_change({"amplitude_n": 2.0, "force_limit_n": 5.0}) is None  # together: fine
    assert speaker.apply({"signal": "impulse", "impulse_period_s": 0.1})
    impulse = SignalGenerator(SpeakerSignal(kind="impulse", amplitude_n=0.1, impulse_period_s=0.1))
    got = [speaker.at_clock(k * DT_NS) for k in range(61, 121)]
    assert got == [impulse.sample(k) for k in range(61, 121)]
    assert sum(value != 0 for value in got) == 3  # samples 80, 100, 120
    assert not speaker.apply({"use_sim_time": True})


def test_clipping_is_counted_and_inconsistent_start_values_are_refused():
    speaker = core(signal="white", amplitude_n=0.4, force_limit_n=0.5, seed=3)
    for k in range(2000):
        assert abs(speaker.at_clock(k * DT_NS)) <= 0.5
    assert speaker.clipped > 0
    with pytest.raises(SpeakerSignalError, match="amplitude_n"):
        core(amplitude_n=1.0, force_limit_n=0.5)
