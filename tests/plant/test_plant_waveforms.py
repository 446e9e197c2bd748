"""Speaker signals: shapes, band of the white noise, determinism, amplitude limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from acld_plant.errors import SpeakerSignalError
from acld_plant.waveforms import GaussianSequence, SignalGenerator, SpeakerSignal

FS = 200.0


def test_off_is_zero_and_sine_follows_its_formula():
    assert SignalGenerator(SpeakerSignal(kind="off", amplitude_n=0.1)).samples(0, 100).tolist() == [0.0] * 100
    spec = SpeakerSignal(kind="sine", amplitude_n=0.2, frequency_hz=7.0)
    k = np.arange(1, 401)
    values = SignalGenerator(spec).samples(1, 400)
    np.testing.assert_allclose(values, 0.2 * np.sin(2 * math.pi * 7.0 * k / FS), rtol=0, atol=1e-13)
    assert SignalGenerator(spec).value_at(0.125) == pytest.approx(0.2 * math.sin(2 * math.pi * 7 * 0.125))


def _zero_crossings(values: np.ndarray) -> int:
    return int(np.count_nonzero(np.signbit(values[1:]) != np.signbit(values[:-1])))


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_sweeps_the_number_of_cycles_its_frequency_law_implies(method):
    fs, f0, f1, duration = 4000.0, 2.0, 60.0, 5.0
    spec = SpeakerSignal(
        kind="chirp",
        amplitude_n=0.1,
        sample_rate_hz=fs,
        chirp_start_hz=f0,
        chirp_end_hz=f1,
        chirp_duration_s=duration,
        chirp_method=method,
    )
    values = SignalGenerator(spec).samples(1, int(duration * fs) - 1)
    if method == "linear":
        cycles = (f0 + f1) / 2 * duration
    else:
        cycles = f0 * duration * (f1 / f0 - 1) / math.log(f1 / f0)
    assert _zero_crossings(values) == pytest.approx(2 * cycles, abs=2)
    # The sweep repeats: one period later the values are the same.
    generator = SignalGenerator(spec)
    np.testing.assert_allclose(
        generator.samples(10, 50), generator.samples(10 + int(duration * fs), 50), atol=1e-9
    )
    # Frequency at the end of the sweep: the last 0.2 s hold about f1 * 0.2 cycles.
    tail = values[-int(0.2 * fs) :]
    assert _zero_crossings(tail) / 2 == pytest.approx(f1 * 0.2, rel=0.1)


def test_impulse_is_one_sample_every_period():
    spec = SpeakerSignal(kind="impulse", amplitude_n=0.3, impulse_period_s=0.5)
    values = SignalGenerator(spec).samples(0, 1000)
    assert np.flatnonzero(values).tolist() == list(range(0, 1000, 100))
    assert set(values[values != 0].tolist()) == {0.3}


def test_white_noise_has_the_set_rms_and_its_band():
    spec = SpeakerSignal(kind="white", amplitude_n=0.05, seed=3, white_low_hz=5.0, white_high_hz=60.0)
    n = 200_000
    values = SignalGenerator(spec).samples(0, n)
    # Correlated samples: the band (55 Hz of 100) gives about n * 0.55 * 2 independent values;
    # a 3 % tolerance is many standard errors wide.
    assert np.std(values) == pytest.approx(0.05, rel=0.03)
    freqs, psd = welch(values, fs=FS, nperseg=2048)
    in_band = np.mean(psd[(freqs > 10) & (freqs < 55)])
    # A flat pass band: +-1.5 dB across it.
    band = psd[(freqs > 10) & (freqs < 55)]
    assert 10 * np.log10(band.max() / band.min()) < 3.0
    # Out of band at least 30 dB down (Hamming window side lobes are about -53 dB).
    assert np.mean(psd[freqs < 2.0]) < in_band * 1e-3
    assert np.mean(psd[freqs > 65.0]) < in_band * 1e-3


def test_white_noise_is_a_pure_function_of_seed_and_index():
    spec = SpeakerSignal(kind="white", amplitude_n=0.05, seed=11)
    sequential = SignalGenerator(spec).samples(0, 3000)
    jumping = SignalGenerator(spec)
    picks = [2999, 0, 1023, 1024, 2048, 17, 1500]  # block edges and random access
    assert [jumping.sample(k) for k in picks] == [sequential[k] for k in picks]
    assert np.array_equal(SignalGenerator(spec).samples(0, 3000), sequential)
    other = SignalGenerator(SpeakerSignal(kind="white", amplitude_n=0.05, seed=12)).samples(0, 3000)
    assert abs(np.corrcoef(other, sequential)[0, 1]) < 0.1
    # Time and index agree on the sample grid.
    assert jumping.value_at(1500 / FS) == sequential[1500]


def test_gaussian_sequence_blocks_are_reproducible_and_independent_of_access_order():
    a = GaussianSequence(5, stream=1, block_size=64)
    b = GaussianSequence(5, stream=1, block_size=64)
    forward = [a.at(k) for k in range(-70, 200)]
    backward = [b.at(k) for k in reversed(range(-70, 200))][::-1]
    assert forward == backward
    np.testing.assert_array_equal(a.window(-70, 270), forward)
    assert GaussianSequence(5, stream=2).at(0) != GaussianSequence(5, stream=1).at(0)


def test_values_are_clipped_to_the_force_limit_and_reported():
    spec = SpeakerSignal(kind="white", amplitude_n=0.25, force_limit_n=0.5, seed=1)
    generator = SignalGenerator(spec)
    results = [generator.evaluate(k) for k in range(20000)]
    values = np.array([value for value, _ in results])
    clipped = np.array([flag for _, flag in results])
    assert np.max(np.abs(values)) == 0.5
    # Beyond two standard deviations: 4.55 % of a Gaussian.
    assert np.mean(clipped) == pytest.approx(0.0455, abs=0.01)
    assert np.all(np.abs(values[clipped]) == 0.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "square"}, "signal must be one of"),
        ({"amplitude_n": 2.0, "force_limit_n": 1.0}, "amplitude_n"),
        ({"frequency_hz": 120.0}, "frequency_hz"),
        ({"chirp_end_hz": 100.0}, "chirp_end_hz"),
        ({"white_low_hz": 50.0, "white_high_hz": 40.0}, "white_high_hz"),
        ({"impulse_period_s": 0.001}, "impulse_period_s"),
        ({"seed": -1}, "seed"),
        ({"amplitude_n": math.nan}, "amplitude_n"),
        ({"chirp_method": "cubic"}, "chirp_method"),
    ],
)
def test_bad_specs_are_refused_with_the_setting_named(kwargs, match):
    with pytest.raises(SpeakerSignalError, match=match):
        SpeakerSignal(**kwargs)
