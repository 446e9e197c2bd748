"""Speaker signal generators and seeded noise sequences, as pure functions of the sample index.

Every value is a function of the sample time ``t`` (or its index ``k = round(t * fs)``), the
settings and the seed only, never of the call history, so lockstep runs are reproducible and a
node may skip or repeat samples without changing what the others see.

Signals (``amplitude_n`` in N):

=========  =====================================================================================
off        0 N.
sine       ``amplitude_n * sin(2 pi frequency_hz t)``; ``amplitude_n`` is the peak.
white      band-limited Gaussian noise: white Gaussian samples (seeded) through a linear-phase
           FIR band-pass (``scipy.signal.firwin``, Hamming window) whose -6 dB edges are
           ``white_low_hz`` and ``white_high_hz``, scaled so that the output's standard
           deviation is ``amplitude_n`` (the RMS, not the peak).
chirp      ``amplitude_n * sin(phase(tau))``, ``tau = t mod chirp_duration_s``: a sweep from
           ``chirp_start_hz`` to ``chirp_end_hz`` (``linear`` or ``logarithmic``), repeated.
impulse    one sample of ``amplitude_n`` every ``impulse_period_s`` (at sample indices that are
           multiples of ``round(impulse_period_s * fs)``), else 0 N. Held over one sample
           period by the beam, it is a force pulse of area ``amplitude_n / fs`` N s.
=========  =====================================================================================

Every value is finally clipped to ``+-force_limit_n`` (the amplitude limit of the speaker and
its amplifier); ``evaluate`` reports whether it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.signal import firwin

from acld_core.contract import SAMPLE_RATE_HZ, SPEAKER_SIGNALS
from acld_plant.errors import SpeakerSignalError

CHIRP_METHODS = ("linear", "logarithmic")
#: Noise stream tag of the speaker's white noise (the laser uses another one).
SPEAKER_NOISE_STREAM = 2


class GaussianSequence:
    """Standard normal numbers ``z_k`` that are a pure function of ``(seed, stream, k)``.

    Numbers are drawn in blocks of ``block_size`` from ``numpy.random.default_rng`` seeded with
    ``[seed, stream, block]``; the last two blocks used are cached, so sequential access costs
    one array lookup per sample.
    """

    def __init__(self, seed: int, stream: int = 0, block_size: int = 4096) -> None:
        for name, value in (("seed", seed), ("stream", stream)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
                raise SpeakerSignalError(f"{name} must be a non-negative integer, got {value!r}")
        if block_size < 1:
            raise SpeakerSignalError(f"block_size must be >= 1, got {block_size!r}")
        self.seed = int(seed)
        self.stream = int(stream)
        self.block_size = int(block_size)
        self._cache: dict[int, np.ndarray] = {}

    def block(self, index: int) -> np.ndarray:
        """Block ``index`` (any integer), shape (block_size,)."""
        cached = self._cache.get(index)
        if cached is None:
            # SeedSequence entropy must be non-negative: fold the sign into the block key.
            key = 2 * index if index >= 0 else -2 * index - 1
            cached = np.random.default_rng([self.seed, self.stream, key]).standard_normal(self.block_size)
            if len(self._cache) >= 2:
                self._cache.pop(next(iter(self._cache)))
            self._cache[index] = cached
        return cached

    def at(self, k: int) -> float:
        """``z_k`` for one integer index."""
        block, offset = divmod(int(k), self.block_size)
        return float(self.block(block)[offset])

    def window(self, start: int, count: int) -> np.ndarray:
        """``z_start ... z_{start+count-1}``, shape (count,)."""
        out = np.empty(count)
        filled = 0
        while filled < count:
            block, offset = divmod(start + filled, self.block_size)
            take = min(count - filled, self.block_size - offset)
            out[filled : filled + take] = self.block(block)[offset : offset + take]
            filled += take
        return out


@dataclass(frozen=True)
class SpeakerSignal:
    """Settings of one speaker signal; validated on construction (raises SpeakerSignalError).

    Attributes
    ----------
    kind : str
        One of ``SPEAKER_SIGNALS``.
    amplitude_n : float
        Peak (sine, chirp, impulse) or standard deviation (white) of the force, N, in
        ``[0, force_limit_n]``.
    frequency_hz : float
        Sine frequency, Hz, in ``(0, sample_rate_hz / 2)``.
    seed : int
        Seed of the white noise (non-negative).
    sample_rate_hz : float
        Sample rate of the signal, Hz.
    chirp_start_hz, chirp_end_hz : float
        Sweep range, Hz, each in ``(0, sample_rate_hz / 2)``.
    chirp_duration_s : float
        Length of one sweep, s (the sweep repeats).
    chirp_method : str
        ``linear`` or ``logarithmic``.
    impulse_period_s : float
        Time between impulses, s (at least one sample period).
    white_low_hz, white_high_hz : float
        Band of the white noise, Hz: ``0 <= low < high <= sample_rate_hz / 2``; a low edge of 0
        gives a low-pass, a high edge at Nyquist a high-pass.
    force_limit_n : float
        Clip of every value, N (positive).
    """

    kind: str = "off"
    amplitude_n: float = 0.01
    frequency_hz: float = 7.0
    seed: int = 0
    sample_rate_hz: float = SAMPLE_RATE_HZ
    chirp_start_hz: float = 1.0
    chirp_end_hz: float = 80.0
    chirp_duration_s: float = 10.0
    chirp_method: str = "linear"
    impulse_period_s: float = 2.0
    white_low_hz: float = 2.0
    white_high_hz: float = 80.0
    force_limit_n: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in SPEAKER_SIGNALS:
            raise SpeakerSignalError(f"signal must be one of {', '.join(SPEAKER_SIGNALS)}, got {self.kind!r}")
        if self.chirp_method not in CHIRP_METHODS:
            raise SpeakerSignalError(
                f"chirp_method must be one of {', '.join(CHIRP_METHODS)}, got {self.chirp_method!r}"
            )
        for item in fields(self):
            if item.name in ("kind", "chirp_method", "seed"):
                continue
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise SpeakerSignalError(f"{item.name} must be a finite number, got {value!r}")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise SpeakerSignalError(f"seed must be a non-negative integer, got {self.seed!r}")
        fs = self.sample_rate_hz
        nyquist = fs / 2
        checks = [
            ("sample_rate_hz", fs > 0, "positive"),
            ("force_limit_n", self.force_limit_n > 0, "positive"),
            (
                "amplitude_n",
                0 <= self.amplitude_n <= self.force_limit_n,
                f"in [0, force_limit_n = {self.force_limit_n}] N",
            ),
            ("frequency_hz", 0 < self.frequency_hz < nyquist, f"in (0, {nyquist}) Hz (Nyquist)"),
            ("chirp_start_hz", 0 < self.chirp_start_hz < nyquist, f"in (0, {nyquist}) Hz"),
            ("chirp_end_hz", 0 < self.chirp_end_hz < nyquist, f"in (0, {nyquist}) Hz"),
            ("chirp_duration_s", self.chirp_duration_s > 0, "positive"),
            (
                "impulse_period_s",
                self.impulse_period_s * fs >= 1 - 1e-9,
                f"at least one sample period ({1 / fs} s)",
            ),
            ("white_low_hz", 0 <= self.white_low_hz < nyquist, f"in [0, {nyquist}) Hz"),
            (
                "white_high_hz",
                self.white_low_hz < self.white_high_hz <= nyquist,
                f"in (white_low_hz = {self.white_low_hz}, {nyquist}] Hz",
            ),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise SpeakerSignalError(f"{name} = {getattr(self, name)!r} must be {expected}")
        if self.chirp_method == "logarithmic" and self.chirp_start_hz == self.chirp_end_hz:
            raise SpeakerSignalError("a logarithmic chirp needs chirp_start_hz != chirp_end_hz")


def white_noise_taps(spec: SpeakerSignal) -> np.ndarray:
    """FIR taps of the white-noise band filter, normalized to unit output variance, shape (L,).

    The length is odd and chosen from the narrowest transition (about 4 fs / width taps,
    between 31 and 1025), the window is Hamming.
    """
    fs = spec.sample_rate_hz
    nyquist = fs / 2
    low = spec.white_low_hz
    high = spec.white_high_hz
    widths = [spec.white_high_hz - spec.white_low_hz]
    if low > 0:
        widths.append(low)
    if high < nyquist:
        widths.append(nyquist - high)
    numtaps = int(min(1025, max(31, math.ceil(4 * fs / min(widths)))))
    numtaps += 1 - numtaps % 2
    if low > 0 and high < nyquist:
        taps = firwin(numtaps, [low, high], pass_zero=False, fs=fs)
    elif low > 0:
        taps = firwin(numtaps, low, pass_zero=False, fs=fs)
    elif high < nyquist:
        taps = firwin(numtaps, high, fs=fs)
    else:
        taps = np.ones(1)
    return taps / math.sqrt(float(np.sum(taps**2)))


class SignalGenerator:
    """Values of one :class:`SpeakerSignal` at sample indices or sample times (pure, seeded)."""

    def __init__(self, spec: SpeakerSignal) -> None:
        if not isinstance(spec, SpeakerSignal):
            raise SpeakerSignalError(f"spec must be a SpeakerSignal, got {type(spec).__name__}")
        self.spec = spec
        self._period_samples = max(1, round(spec.impulse_period_s * spec.sample_rate_hz))
        if spec.kind == "white":
            self._taps = white_noise_taps(spec)
            self._noise = GaussianSequence(spec.seed, stream=SPEAKER_NOISE_STREAM)
        self._block_size = 1024
        self._block_index: int | None = None
        self._block: np.ndarray | None = None

    def index_of(self, time_s: float) -> int:
        """Sample index of a sample time, ``round(time_s * sample_rate_hz)``."""
        return round(float(time_s) * self.spec.sample_rate_hz)

    def raw(self, index: int) -> float:
        """Unclipped value at sample ``index``, N."""
        spec = self.spec
        kind = spec.kind
        if kind == "off" or spec.amplitude_n == 0:
            return 0.0
        t = index / spec.sample_rate_hz
        if kind == "sine":
            return spec.amplitude_n * math.sin(2 * math.pi * spec.frequency_hz * t)
        if kind == "chirp":
            return spec.amplitude_n * math.sin(self._chirp_phase(t))
        if kind == "impulse":
            return spec.amplitude_n if index % self._period_samples == 0 else 0.0
        return spec.amplitude_n * self._white(index)

    def evaluate(self, index: int) -> tuple[float, bool]:
        """``(value N, clipped)`` at sample ``index``; value clipped to ``+-force_limit_n``."""
        value = self.raw(int(index))
        limit = self.spec.force_limit_n
        if value > limit:
            return limit, True
        if value < -limit:
            return -limit, True
        return value, False

    def sample(self, index: int) -> float:
        """Clipped value at sample ``index``, N."""
        return self.evaluate(index)[0]

    def value_at(self, time_s: float) -> float:
        """Clipped value at the sample time ``time_s`` (rounded to the sample grid), N."""
        return self.sample(self.index_of(time_s))

    def samples(self, start: int, count: int) -> np.ndarray:
        """Clipped values at indices ``start ... start+count-1``, shape (count,), N."""
        return np.array([self.sample(k) for k in range(start, start + count)])

    def _chirp_phase(self, t: float) -> float:
        spec = self.spec
        duration = spec.chirp_duration_s
        tau = math.fmod(t, duration)
        if tau < 0:
            tau += duration
        f0, f1 = spec.chirp_start_hz, spec.chirp_end_hz
        if spec.chirp_method == "linear":
            return 2 * math.pi * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / duration)
        growth = math.log(f1 / f0) / duration
        return 2 * math.pi * f0 * math.expm1(growth * tau) / growth

    def _white(self, index: int) -> float:
        block, offset = divmod(index, self._block_size)
        if block != self._block_index:
            start = block * self._block_size
            taps = self._taps
            history = taps.size - 1
            raw = self._noise.window(start - history, self._block_size + history)
            self._block = np.convolve(raw, taps, mode="valid")
            self._block_index = block
        return float(self._block[offset])
