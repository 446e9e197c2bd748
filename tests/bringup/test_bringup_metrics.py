"""Session metrics on synthetic arrays: each number against the value the signal was built with."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from acld_bringup import metrics as mx
from acld_bringup.errors import MetricsError
from acld_bringup.evidence import Interval
from acld_core.errors import SignalError

DT = 0.005


def _signals(tip, voltage=None, speaker=None):
    n = len(tip)
    stamps = [(k + 1) * 5_000_000 for k in range(n)]
    voltage = np.zeros(n) if voltage is None else voltage
    speaker = np.zeros(n) if speaker is None else speaker
    return mx.align_signals(
        list(zip(stamps, tip, strict=True)),
        list(zip(stamps, voltage, strict=True)),
        list(zip(stamps, speaker, strict=True)),
    )


def test_tone_amplitude_recovers_a_sinusoid_under_noise():
    t = np.arange(1, 1201) * DT
    rng = np.random.default_rng(0)
    y = 1.3e-3 * np.sin(2 * math.pi * 6.64 * t + 0.4) + 2e-5 * rng.standard_normal(t.size) + 1e-4
    # Least squares over 600 samples: the amplitude error is about sigma * sqrt(2 / 600).
    tone = mx.tone_amplitude(t, y, 6.64)
    assert tone.value == pytest.approx(1.3e-3, abs=4 * 2e-5 * math.sqrt(2 / 600))


def test_band_power_of_white_noise_is_its_share_of_the_variance():
    rng = np.random.default_rng(1)
    y = rng.standard_normal(200_000)
    # White noise of unit variance spreads evenly over 0..100 Hz: 10 Hz of band holds 0.1.
    assert mx.band_power(y, DT, (20.0, 30.0)).value == pytest.approx(0.1, rel=0.05)
    with pytest.raises(MetricsError, match="too few"):
        mx.band_power(y[:64], DT, (20.0, 20.01))


def test_identified_mode_of_a_damped_oscillator_driven_by_white_noise():
    w = 2 * math.pi * 7.0
    num, den, _ = cont2discrete(([0.3 * w * w], [1.0, 2 * 0.03 * w, w * w]), DT)
    rng = np.random.default_rng(2)
    u = 0.004 * rng.standard_normal(4000)
    y = lfilter(np.ravel(num), np.ravel(den), u) + 2e-6 * rng.standard_normal(u.size)
    mode = mx.match_mode(mx.identify_modes(u, y, DT), 7.0)
    assert mode is not None
    assert mode.frequency_hz == pytest.approx(7.0, rel=0.01)
    assert mode.damping_ratio == pytest.approx(0.03, rel=0.2)
    # The jackknife interval holds the truth and the estimate.
    assert mode.damping_ci is not None and mode.damping_ci.low < 0.03 < mode.damping_ci.high
    assert mx.match_mode(mx.identify_modes(u, y, DT), 20.0) is None  # nothing near 20 Hz
    with pytest.raises(MetricsError, match="identically zero"):
        mx.identify_modes(np.zeros(2000), y[:2000], DT)


def test_rms_peak_saturation_and_windows():
    tip = np.array([1.0, -2.0, 2.0, -1.0] * 50) * 1e-4
    voltage = np.array([0.0, 200.0, -200.0, 50.0] * 50)
    s = _signals(tip, voltage)
    assert mx.rms(s.tip_m) == pytest.approx(1e-4 * math.sqrt(2.5))
    assert mx.peak(s.voltage_v) == 200.0
    assert mx.saturation_count(s.voltage_v, 200.0) == 100
    assert mx.saturation_count(s.voltage_v, None) is None
    part = s.window(0.1, 0.2)  # samples 20..39 of the 5 ms grid
    assert part.time_s.size == 20 and part.time_s[0] == pytest.approx(s.time_s[20])
    assert s.first(0.5).time_s.size == 100
    assert s.voltage_found == 200 and s.speaker_found == 200
    with pytest.raises(SignalError, match="start_s < stop_s"):
        s.window(0.2, 0.1)


def _metrics(name, law, signal, tone=None, p1=None, p2=None, kind="closed_loop"):
    m = mx.SessionMetrics(name, kind, "acld", 20.0, "paper", law, signal, 10.0, 2000)
    narrow = 0.01  # +-1 % intervals
    m.tone_amplitude_m = Interval.from_log(tone, narrow) if tone else None
    m.first_band_power_m2 = Interval.from_log(p1, narrow) if p1 else None
    m.second_band_power_m2 = Interval.from_log(p2, narrow) if p2 else None
    return m


def test_attenuation_and_mode2_change_are_against_the_matching_open_loop():
    ol_sine = _metrics("a", "off", "sine", tone=1e-3)
    cl_sine = _metrics("b", "hinf", "sine", tone=1e-4)
    ol_white = _metrics("c", "off", "white", p1=4e-9, p2=1e-10)
    cl_white = _metrics("d", "pd", "white", p1=1e-9, p2=2e-10)
    swap = _metrics("e", "off", "white", p1=1e-9, p2=2e-10, kind="swap")
    lonely = _metrics("f", "hinf", "white", p1=1e-9, p2=2e-10)
    lonely.temperature_c = 50.0  # no open loop at 50 C
    mx.attach_references([ol_sine, cl_sine, ol_white, cl_white, swap, lonely])
    assert cl_sine.attenuation_db.value == pytest.approx(20.0)  # amplitude / 10
    # Two +-1 % amplitudes: +-sqrt(2) % in the ratio, 20 log10(e) x 0.01 sqrt(2) dB.
    assert cl_sine.attenuation_db.half_width == pytest.approx(20 / math.log(10) * 0.01 * math.sqrt(2))
    assert cl_white.attenuation_db.value == pytest.approx(10 * math.log10(4))
    assert cl_white.mode2_change_db.value == pytest.approx(10 * math.log10(2))  # louder: spillover
    assert ol_sine.attenuation_db is None and swap.attenuation_db is None
    assert lonely.attenuation_db is None and "no open-loop session" in lonely.notes["attenuation_db"]


def test_windows_stay_in_session_time_when_the_recording_starts_late():
    # Lockstep stamps are t_k = k dt; a recorder that matched late starts at k = 101.
    stamps = [(k + 1) * 5_000_000 for k in range(100, 400)]
    tip = [(stamp, 1e-4) for stamp in stamps]
    s = mx.align_signals(tip, [], [])
    assert s.origin_s == pytest.approx(DT)
    # Session time [0, 1) s holds steps 1..200; only 101..200 were recorded.
    assert s.window(0.0, 1.0).time_s.size == 100
    assert s.first(1.0).time_s.size == 100
    wall = mx.align_signals([(1_700_000_000_000_000_000 + k * 5_000_000, 0.0) for k in range(10)], [], [])
    assert wall.origin_s == pytest.approx(wall.time_s[0])  # realtime: wall stamps, first sample


def test_nothing_falls_back_to_a_default_or_a_paper_value():
    """The beam's treatment, temperature and stack come from the session's parameters or the
    session is refused; too short a window gives no modes and says why; the bands are centred
    on the twin's modes."""
    rng = np.random.default_rng(3)
    n = 600  # 3 s: fewer samples than an identification needs
    tip, speaker = 1e-5 * rng.standard_normal(n), rng.standard_normal(n)
    signals = _signals(tip, speaker=speaker)
    params = {
        "acld_beam": {"treatment": "acld", "temperature_c": 20.0, "stack": "paper", "sensor_noise_m": 1e-6},
        "acld_speaker": {"signal": "white"},
    }
    short = mx.session_metrics("s", signals, params, (6.6, 46.8))
    assert short.first_mode_damping is None and short.second_mode_damping is None
    assert "fewer than the 1000" in short.notes["first_mode"]
    assert short.second_band_power_m2.value == pytest.approx(
        mx.band_power(tip, DT, (0.85 * 46.8, 1.15 * 46.8)).value
    )
    assert short.band_centres_hz == [6.6, 46.8]
    for missing in ("treatment", "temperature_c", "stack"):
        beam = {k: v for k, v in params["acld_beam"].items() if k != missing}
        with pytest.raises(MetricsError, match=f"acld_beam.{missing}"):
            mx.session_metrics("s", signals, {**params, "acld_beam": beam}, (6.6, 46.8))
    assert short.saturation_count is None and "voltage_limit_v" in short.notes["saturation_count"]


def test_the_code_holds_no_fallback_frequency():
    """No paper value (47 Hz, 6.76 Hz) or fixed search band is left in the metrics."""
    import inspect

    source = inspect.getsource(mx)
    for forbidden in ("47.0", "6.76", "FIRST_MODE_BAND_HZ", "SECOND_MODE_BAND_HZ", "pick_mode"):
        assert forbidden not in source, forbidden


def test_the_band_centres_are_the_twins_own_modes():
    from acld_bringup.report_twin import twin_mode_frequencies
    from acld_plant.beam import beam_model, vibration_modes

    f1, f2 = twin_mode_frequencies("paper", "acld", 20.0)
    modes = vibration_modes(beam_model(treatment="acld", temperature_c=20.0, stack="paper"))
    assert (f1, f2) == (modes[0].frequency_hz, modes[1].frequency_hz)
    assert 5.0 < f1 < 9.0 and 30.0 < f2 < 70.0  # the treated beam's first two bending modes
    assert twin_mode_frequencies("no-such-stack", "acld", 20.0) == (None, None)


def _two_mode_response(u: np.ndarray, gains: tuple[float, float]) -> np.ndarray:
    """Modes at 7 Hz (zeta 0.02) and 40 Hz (zeta 0.01) with the two modal gains, driven by u."""
    y = np.zeros(u.size)
    for f, zeta, g in ((7.0, 0.02, gains[0]), (40.0, 0.01, gains[1])):
        w = 2 * math.pi * f
        num, den, _ = cont2discrete(([g * w * w], [1.0, 2 * zeta * w, w * w]), DT)
        y += lfilter(np.ravel(num), np.ravel(den), u)
    return y


def test_both_inputs_of_an_identification_session_identify_its_modes_within_5_percent():
    """A speaker force and an excitation voltage both drive the tip (the voltage far harder):
    from both inputs the first mode comes within 5 % of the truth in frequency and damping with
    the truth inside its intervals; an interval is never wider than the physical range."""
    rng = np.random.default_rng(5)
    force = 0.008 * rng.standard_normal(6000)
    volts = 40.0 * rng.standard_normal(6000)
    y = _two_mode_response(force, (0.05, 0.01)) + _two_mode_response(volts, (2e-5, 4e-6))
    y += 2e-6 * rng.standard_normal(y.size)
    modes = mx.identify_modes(np.vstack([force, volts]), y, DT, ("speaker_force", "control_voltage"))
    first = mx.match_mode(modes, 7.0)
    assert first is not None and first.damping_ci is not None and first.frequency_ci is not None
    assert first.frequency_hz == pytest.approx(7.0, rel=0.05)
    assert first.damping_ratio == pytest.approx(0.02, rel=0.05)
    assert first.damping_ci.low < 0.02 < first.damping_ci.high
    for mode in modes:
        if mode.damping_ci is not None:
            assert 0 < mode.damping_ci.low and mode.damping_ci.high < 1
    with pytest.raises(MetricsError, match="must be"):
        mx.identify_modes(force, y, DT, ("speaker_force", "control_voltage"))


def test_an_interval_beyond_the_physical_range_is_not_reported():
    assert mx.physical_interval(0.02, 0.01, 0.03, 1.0) == Interval(0.02, 0.01, 0.03)
    assert mx.physical_interval(0.0, 0.0, 5e89, 1.0) is None  # what an unidentified mode gives
    assert mx.physical_interval(0.5, 0.1, 1.2, 1.0) is None
    assert mx.physical_interval(7.0, float("nan"), 8.0, 100.0) is None


def test_attenuation_is_paired_per_unit_force_when_both_sessions_have_segments():
    ol = _metrics("a", "off", "white", p1=4e-9, p2=1e-10)
    cl = _metrics("b", "hinf", "white", p1=1e-9, p2=2e-10)
    # the same disturbance: the closed loop 6 dB quieter in each segment, +-0.1 dB scatter
    scatter = [0.1, -0.1, 0.05, -0.05, 0.0, 0.1, -0.1, 0.0]
    ol.first_band_segments_db = [-40.0 + k for k in range(8)]
    cl.first_band_segments_db = [-46.0 + k + e for k, e in enumerate(scatter)]
    ol.second_band_segments_db = [-60.0] * 8
    cl.second_band_segments_db = [-58.0 + e for e in scatter]
    mx.attach_references([ol, cl])
    assert cl.attenuation_db.value == pytest.approx(6.0)
    assert cl.attenuation_db.half_width < 0.1  # the segments' common part cancels
    assert cl.mode2_change_db.value == pytest.approx(2.0)
    # without segments, the unpaired ratio of the two band powers
    ol.first_band_segments_db, cl.first_band_segments_db = [], []
    mx.attach_references([ol, cl])
    assert cl.attenuation_db.value == pytest.approx(10 * math.log10(4))


def test_two_input_intervals_cover_the_truth_in_at_least_90_percent_of_20_seeded_sessions():
    """Nominal 95 % intervals of both modes' frequency and damping, identified from both inputs
    with noise at a tenth of the tip's RMS: each covers the truth in at least 18 of 20 seeded
    sessions, and every estimate is within 5 % of the truth."""
    truth = {7.0: 0.02, 40.0: 0.01}
    covered = {(f, what): 0 for f in truth for what in ("frequency", "damping")}
    for seed in range(20):
        rng = np.random.default_rng(1000 + seed)
        force = 0.008 * rng.standard_normal(6000)
        volts = 40.0 * rng.standard_normal(6000)
        y = _two_mode_response(force, (0.05, 0.01)) + _two_mode_response(volts, (2e-5, 4e-6))
        y += 0.1 * y.std() * rng.standard_normal(y.size)
        modes = mx.identify_modes(np.vstack([force, volts]), y, DT, ("speaker_force", "control_voltage"))
        for f, zeta in truth.items():
            mode = mx.match_mode(modes, f)
            assert mode is not None and mode.frequency_ci is not None and mode.damping_ci is not None
            assert mode.frequency_hz == pytest.approx(f, rel=0.05)
            assert mode.damping_ratio == pytest.approx(zeta, rel=0.05)
            covered[(f, "frequency")] += mode.frequency_ci.low <= f <= mode.frequency_ci.high
            covered[(f, "damping")] += mode.damping_ci.low <= zeta <= mode.damping_ci.high
    assert all(count >= 18 for count in covered.values()), covered
