"""Intervals and gates: each estimate's interval covers the truth it was built with, and a verdict
is decided only when the interval lies on one side of the gate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_bringup import evidence as ev
from acld_bringup.errors import MetricsError

DT = 0.005


def test_band_power_interval_covers_the_variance_share_of_white_noise():
    # Unit white noise spreads evenly over 0..100 Hz: 10 Hz of band holds 0.1 of the variance.
    covered = 0
    for seed in range(200):
        y = np.random.default_rng(seed).standard_normal(20_000)
        power = ev.band_power(y, DT, (20.0, 30.0))
        assert power.low < power.value < power.high
        covered += power.low <= 0.1 <= power.high
    # A 95 % interval covers 90-99 % of 200 seeded draws: fewer is too narrow, all too wide.
    assert 180 <= covered <= 198
    y = np.random.default_rng(0).standard_normal(200_000)
    assert ev.band_power(y, DT, (20.0, 30.0)).value == pytest.approx(0.1, rel=0.03)


def test_spectra_have_at_least_16_averages_or_refuse():
    f, p, averages = ev.spectrum(np.random.default_rng(1).standard_normal(4000), DT)
    assert averages >= ev.MIN_AVERAGES and f[-1] == pytest.approx(100.0)
    _, _, long_averages = ev.spectrum(np.random.default_rng(1).standard_normal(40_000), DT)
    assert long_averages >= ev.MIN_AVERAGES  # segments capped at 5.12 s: more averages
    with pytest.raises(MetricsError, match="too few"):
        ev.spectrum(np.zeros(100), DT)


def test_tone_amplitude_interval_from_the_fit_residual():
    t = np.arange(1, 1201) * DT
    covered, widths = 0, []
    for seed in range(200):
        noise = 2e-5 * np.random.default_rng(seed).standard_normal(t.size)
        tone = ev.tone_amplitude(t, 1.3e-3 * np.sin(2 * math.pi * 6.64 * t + 0.4) + noise, 6.64)
        widths.append(tone.high - tone.low)
        covered += tone.low <= 1.3e-3 <= tone.high
    assert 180 <= covered <= 198
    # 600 samples after settling: standard error sigma sqrt(2 / 600) = 1.15e-6 m; each width
    # scatters with its residual's estimate (about +-6 % for 600 samples), their mean does not.
    expected = 2 * 1.96 * 2e-5 * math.sqrt(2 / 600)
    assert np.mean(widths) == pytest.approx(expected, rel=0.02)
    assert all(w == pytest.approx(expected, rel=0.25) for w in widths)


def test_ratios_and_decibels_add_half_widths_in_quadrature():
    a = ev.Interval.from_log(4.0, 0.3)
    b = ev.Interval.from_log(1.0, 0.4)
    r = ev.ratio(a, b)
    assert r.value == 4.0 and r.half_width == pytest.approx(0.5)
    db = ev.power_db(a, b)
    assert db.value == pytest.approx(10 * math.log10(4)) and db.half_width == pytest.approx(
        0.5 * 10 / math.log(10)
    )
    assert ev.amplitude_db(a, b).value == pytest.approx(20 * math.log10(4))
    d = ev.difference(ev.Interval.from_linear(3.0, 0.3), ev.Interval.from_linear(1.0, 0.4))
    assert (d.value, d.half_width) == (2.0, pytest.approx(0.5))


def test_a_verdict_is_decided_only_when_the_interval_is_on_one_side():
    above = ev.threshold_verdict(ev.Interval.from_log(3.0, 0.1), 2.0, True, "gain", "none")
    below = ev.threshold_verdict(ev.Interval.from_log(1.5, 0.1), 2.0, True, "gain", "none")
    straddling = ev.threshold_verdict(ev.Interval.from_log(2.1, 0.3), 2.0, True, "gain", "none")
    missing = ev.threshold_verdict(None, 2.0, True, "gain", "the session was not run")
    assert above.text() == "agrees" and below.text() == "does not agree"
    assert straddling.agrees is None and straddling.text().startswith("inconclusive: the interval of gain")
    assert missing.text() == "inconclusive: the session was not run"
    assert "wholly > 2" in above.gate
    inside = ev.within_verdict(ev.Interval.from_log(0.5, 0.1), 0.3, 0.7, "ratio", "none")
    outside = ev.within_verdict(ev.Interval.from_log(0.9, 0.1), 0.3, 0.7, "ratio", "none")
    edge = ev.within_verdict(ev.Interval.from_log(0.7, 0.1), 0.3, 0.7, "ratio", "none")
    assert (inside.agrees, outside.agrees, edge.agrees) == (True, False, None)
    parts = [above, straddling]
    assert ev.all_of(parts, "g").agrees is None and ev.all_of([above, below], "g").agrees is False
    # A claim with no parts at all is inconclusive for the reason given, under its gate.
    assert ev.all_of([], "g", "no design") == ev.Verdict(None, "g", "no design")
    assert ev.all_of([], "g").text() == "inconclusive: no evidence"
    assert ev.all_of([above, above], "g") == ev.Verdict(True, "g")


def test_intervals_refuse_what_is_no_interval():
    with pytest.raises(MetricsError, match="does not hold"):
        ev.Interval(1.0, 2.0, 3.0)
    with pytest.raises(MetricsError, match="finite"):
        ev.Interval(float("nan"), 0.0, 1.0)
    assert ev.Interval.from_bounds(0.02, float("nan"), 0.03) is None
    assert ev.Interval.from_bounds(0.02, 0.01, 0.03).relative_half_width == pytest.approx(0.5)


def test_laser_noise_power_in_a_band():
    # 20 um per sample, white over 0..100 Hz: 10 Hz of band holds a tenth of (20 um)^2.
    assert ev.noise_band_power(2e-5, DT, (40.0, 50.0)) == pytest.approx(4e-11)


def _resonance(force: np.ndarray, frequency_hz: float = 7.0, zeta: float = 0.02) -> np.ndarray:
    """A lightly damped mode's response (discrete resonator) to ``force``."""
    from scipy.signal import lfilter

    r = math.exp(-zeta * 2 * math.pi * frequency_hz * DT)
    theta = 2 * math.pi * frequency_hz * DT * math.sqrt(1 - zeta**2)
    return lfilter([1.0], [1.0, -2 * r * math.cos(theta), r * r], force)


def test_paired_band_power_difference_finds_a_known_gain_and_its_interval_covers_it():
    """Two loops driven by the same force: b is a at -6 dB plus a laser noise of its own.
    The paired difference finds +6 dB, its interval covers it in 90-100 % of 20 seeded
    sessions, and it is several times narrower than the two band powers' intervals in
    quadrature (the force's realization cancels in each segment's difference)."""
    truth = 6.0
    gain = 10 ** (-truth / 20)
    covered, ratios = 0, []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        force = rng.standard_normal(8000)
        s = _resonance(force)
        noise = 0.01 * s.std()
        a = s + noise * rng.standard_normal(s.size)
        b = gain * s + noise * rng.standard_normal(s.size)
        band = (5.6, 8.4)
        paired = ev.paired_db(
            10 * np.log10(ev.segment_band_powers(a, DT, band)),
            10 * np.log10(ev.segment_band_powers(b, DT, band)),
        )
        unpaired = ev.power_db(ev.band_power(a, DT, band), ev.band_power(b, DT, band))
        covered += paired.low <= truth <= paired.high
        ratios.append(unpaired.half_width / paired.half_width)
        assert abs(paired.value - truth) < 0.1
    assert covered >= 18
    assert min(ratios) > 5


def test_paired_tone_difference_finds_a_known_attenuation():
    """A tone at -3.5 dB in b against a, each with its own laser noise: the paired segment
    difference covers 3.5 dB in at least 18 of 20 seeded sessions and decides "> +1 dB"."""
    t = np.arange(1000) * DT
    truth, covered = 3.5, 0
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        phase = rng.uniform(0, 2 * math.pi)
        tone = 1e-3 * np.sin(2 * math.pi * 6.6 * t + phase)
        a = tone + 2e-5 * rng.standard_normal(t.size)
        b = 10 ** (-truth / 20) * tone + 2e-5 * rng.standard_normal(t.size)
        d = ev.paired_db(
            20 * np.log10(ev.segment_tone_amplitudes(t, a, 6.6)),
            20 * np.log10(ev.segment_tone_amplitudes(t, b, 6.6)),
        )
        covered += d.low <= truth <= d.high
        assert ev.side(d, ev.MATERIAL_DB) == 1
    assert covered >= 18


def test_paired_difference_refuses_what_is_not_paired():
    with pytest.raises(MetricsError):
        ev.paired_db([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(MetricsError):
        ev.paired_db([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(MetricsError):
        ev.paired_db([1.0, float("nan"), 3.0], [1.0, 2.0, 3.0])
    # a constant difference is exact: an interval of (almost) zero width around it
    exact = ev.paired_db([1.0, 2.0, 3.0, 4.0], [0.5, 1.5, 2.5, 3.5])
    assert exact.value == pytest.approx(0.5) and exact.half_width < 1e-9


def test_the_measured_frf_peak_reduction_finds_a_doubled_damping():
    """Mode at 7 Hz, damping 0.05 against 0.10 on the same force: the peak of |H1| drops by
    6.0 dB; the paired jackknife interval covers it in at least 16 of 20 seeded records (the
    block's resolution reads a peak slightly low: a few tenths of a dB here)."""
    truth = 20 * math.log10(0.10 * math.sqrt(1 - 0.10**2) / (0.05 * math.sqrt(1 - 0.05**2)))
    covered, values = 0, []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        force = rng.standard_normal(6000)
        a = _resonance(force, zeta=0.05) + 1e-3 * rng.standard_normal(force.size)
        b = _resonance(force, zeta=0.10) + 1e-3 * rng.standard_normal(force.size)
        band = (5.6, 8.4)
        d = ev.jackknife_difference(*ev.frf_peak_db(force, a, DT, band), *ev.frf_peak_db(force, b, DT, band))
        covered += d.low <= truth <= d.high
        values.append(d.value)
    assert covered >= 16
    assert float(np.mean(values)) == pytest.approx(truth, abs=0.6)
    with pytest.raises(MetricsError):
        ev.frf_peak_db(force[:100], a[:100], DT, band)


def test_a_band_without_force_power_has_no_frf_peak_and_says_so():
    """A force with no power in the band (here constant: its mean is removed per block) used to
    give 0 / 0 and a RuntimeWarning; it is a MetricsError naming the band, and no warning."""
    import warnings

    rng = np.random.default_rng(3)
    tip = 1e-4 * rng.standard_normal(4000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MetricsError, match=r"no force power in band 5\.6-8\.4 Hz"):
            ev.frf_peak_db(np.full(4000, 0.01), tip, DT, (5.6, 8.4))
        # Power in one block only: the delete-one replicate without it has none.
        force = np.zeros(4000)
        force[:1000] = rng.standard_normal(1000)
        with pytest.raises(MetricsError, match="no force power in band"):
            ev.frf_peak_db(force, tip, DT, (5.6, 8.4))
        value, replicates = ev.frf_peak_db(rng.standard_normal(4000), tip, DT, (5.6, 8.4))
    assert np.isfinite(value) and np.all(np.isfinite(replicates))
