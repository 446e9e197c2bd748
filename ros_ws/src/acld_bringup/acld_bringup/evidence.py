"""Estimates with their 95 % intervals, and the gates that turn them into verdicts (no rclpy here).

Every number a claim of the paper is judged on is an :class:`Interval`: a value and a 95 %
interval that is symmetric on a log scale (ratios, powers, damping ratios) or on a linear one
(decibels, differences). Intervals are combined in quadrature of their half-widths (independent
estimates, same level), which is the delta method for products and ratios.

A verdict is decided only when the interval lies wholly on one side of the claim's threshold
(:func:`side`); otherwise it is inconclusive and says why (:class:`Verdict`).

Spectra are Welch estimates (Hann window, 50 % overlap) with at least ``MIN_AVERAGES``
averages (:func:`welch_segment`); a band power's interval comes from the scatter of the band
power over non-overlapping segments of the same length (Student's t with segments - 1 degrees
of freedom, on the log of the mean).

Paired statistics (:func:`paired_db`). Two sessions of the same stack, treatment and
temperature run with the same speaker seed and amplitude and the same laser-noise seed: the
same disturbance, sample for sample. A comparison between them is made segment by segment
(the band power, or the tone amplitude, of each of the same non-overlapping stretches of both
records, :func:`segment_band_powers`, :func:`segment_tone_amplitudes`): the difference of the
two in dB per segment, its mean and Student's t interval over the segments. What the two
records share (the realization of the force) cancels in each difference, so the interval is
that of the difference itself, not the two intervals added in quadrature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import welch
from scipy.stats import t as student_t

from acld_bringup.errors import MetricsError
from acld_core.contract import INTERVAL_LEVEL

#: Fewest Welch averages of any spectrum the report shows or integrates.
MIN_AVERAGES = 16
#: Longest Welch segment, s (0.2 Hz resolution at 200 Hz).
MAX_SEGMENT_S = 5.12
#: Materiality of a change in decibels: a change is "louder" only when its interval lies
#: above +1 dB (26 % in power), "not louder" when it lies below.
MATERIAL_DB = 1.0
#: z of the two-sided 95 % normal interval.
Z95 = 1.959963984540054
DB_PER_NEPER_POWER = 10.0 / math.log(10.0)


@dataclass(frozen=True)
class Interval:
    """A value and its 95 % interval ``[low, high]`` (same unit as the value).

    ``log`` says whether the interval is symmetric in the log of the value (positive
    quantities: powers, amplitudes, damping ratios, their ratios) or in the value itself.
    """

    value: float
    low: float
    high: float
    log: bool = True

    def __post_init__(self) -> None:
        if not all(math.isfinite(x) for x in (self.value, self.low, self.high)):
            raise MetricsError(
                f"an interval needs finite numbers, got {self.value}, [{self.low}, {self.high}]"
            )
        if not self.low <= self.value <= self.high:
            raise MetricsError(f"interval [{self.low}, {self.high}] does not hold its value {self.value}")
        if self.log and self.low <= 0:
            raise MetricsError(f"a log-scale interval must be positive, got low = {self.low}")

    @property
    def half_width(self) -> float:
        """Half-width on the interval's own scale (natural log for ``log`` intervals)."""
        if self.log:
            return 0.5 * (math.log(self.high) - math.log(self.low))
        return 0.5 * (self.high - self.low)

    @property
    def relative_half_width(self) -> float:
        """Half the interval's width over the value (e.g. 0.1 for +-10 %)."""
        return 0.5 * (self.high - self.low) / abs(self.value) if self.value else math.inf

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "low": self.low, "high": self.high}

    def text(self, spec: str = ".3g", unit: str = "") -> str:
        return f"{self.value:{spec}}{unit} [{self.low:{spec}}, {self.high:{spec}}]"

    @classmethod
    def from_log(cls, value: float, half_width: float) -> Interval:
        """``value`` times / divided by ``exp(half_width)``."""
        return cls(value, value * math.exp(-half_width), value * math.exp(half_width), True)

    @classmethod
    def from_linear(cls, value: float, half_width: float) -> Interval:
        return cls(value, value - half_width, value + half_width, False)

    @classmethod
    def from_bounds(cls, value: float, low: float, high: float) -> Interval | None:
        """A log interval from reported bounds; None when a bound is missing, non-finite or
        does not hold the value (an interval that was not computed)."""
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (value, low, high)):
            return None
        if not (0 < low <= value <= high):
            return None
        return cls(float(value), float(low), float(high), True)


def ratio(a: Interval, b: Interval) -> Interval:
    """``a / b`` (log intervals, independent estimates)."""
    return Interval.from_log(a.value / b.value, math.hypot(a.half_width, b.half_width))


def power_db(a: Interval, b: Interval) -> Interval:
    """``10 log10(a / b)`` of two power estimates, dB (a linear interval)."""
    r = ratio(a, b)
    return Interval.from_linear(DB_PER_NEPER_POWER * math.log(r.value), DB_PER_NEPER_POWER * r.half_width)


def amplitude_db(a: Interval, b: Interval) -> Interval:
    """``20 log10(a / b)`` of two amplitude estimates, dB."""
    r = ratio(a, b)
    return Interval.from_linear(
        2 * DB_PER_NEPER_POWER * math.log(r.value), 2 * DB_PER_NEPER_POWER * r.half_width
    )


def paired_db(a_db: np.ndarray | list[float], b_db: np.ndarray | list[float]) -> Interval:
    """Mean of ``a_db - b_db`` over paired segments (dB) with its 95 % Student-t interval
    (segments - 1 degrees of freedom); a linear interval."""
    a = np.asarray(a_db, dtype=float)
    b = np.asarray(b_db, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or a.size < 3:
        raise MetricsError(
            f"paired segments must be two equal 1-D series of at least 3, got {a.shape} and {b.shape}"
        )
    d = a - b
    if not np.all(np.isfinite(d)):
        raise MetricsError("a paired segment is not a finite number of dB")
    half = (
        float(student_t.ppf(0.5 + INTERVAL_LEVEL / 2, d.size - 1)) * float(d.std(ddof=1)) / math.sqrt(d.size)
    )
    return Interval.from_linear(float(d.mean()), max(half, 1e-12))


def difference(a: Interval, b: Interval) -> Interval:
    """``a - b`` of two linear intervals (e.g. decibels)."""
    return Interval.from_linear(a.value - b.value, math.hypot(a.half_width, b.half_width))


def side(interval: Interval, threshold: float) -> int:
    """+1 when the interval lies wholly above ``threshold``, -1 wholly below, 0 when it holds it."""
    if interval.low > threshold:
        return 1
    if interval.high < threshold:
        return -1
    return 0


@dataclass(frozen=True)
class Verdict:
    """``agrees`` True / False when the evidence decides, None (inconclusive) with a reason."""

    agrees: bool | None
    gate: str
    reason: str = ""

    def text(self) -> str:
        if self.agrees is None:
            return f"inconclusive: {self.reason}" if self.reason else "inconclusive"
        return "agrees" if self.agrees else "does not agree"


def all_of(parts: list[Verdict], gate: str, missing: str = "no evidence") -> Verdict:
    """A claim made of parts: agrees when every part agrees, does not agree when one part is
    decided against, else inconclusive with the undecided parts' reasons; inconclusive with
    ``missing`` (why there is nothing to judge) when there are no parts."""
    if not parts:
        return Verdict(None, gate, missing)
    if any(p.agrees is False for p in parts):
        return Verdict(False, gate)
    if all(p.agrees is True for p in parts):
        return Verdict(True, gate)
    reasons = [p.reason for p in parts if p.agrees is None and p.reason] or ["no evidence"]
    return Verdict(None, gate, "; ".join(reasons))


def threshold_verdict(
    interval: Interval | None, threshold: float, above: bool, what: str, missing: str
) -> Verdict:
    """The claim "``what`` is above (``above``) / below ``threshold``", judged on ``interval``."""
    relation = ">" if above else "<"
    gate = f"95 % interval of {what} wholly {relation} {threshold:g}"
    if interval is None:
        return Verdict(None, gate, missing)
    s = side(interval, threshold)
    if s == 0:
        return Verdict(
            None,
            gate,
            f"the interval of {what} [{interval.low:.3g}, {interval.high:.3g}] holds {threshold:g}",
        )
    return Verdict((s > 0) == above, gate)


def within_verdict(interval: Interval | None, low: float, high: float, what: str, missing: str) -> Verdict:
    """The claim "``what`` lies within [low, high]"."""
    gate = f"95 % interval of {what} within [{low:g}, {high:g}] (agrees) or wholly outside (does not)"
    if interval is None:
        return Verdict(None, gate, missing)
    if low <= interval.low and interval.high <= high:
        return Verdict(True, gate)
    if interval.high < low or interval.low > high:
        return Verdict(False, gate)
    return Verdict(
        None,
        gate,
        f"the interval of {what} [{interval.low:.3g}, {interval.high:.3g}] straddles the range edge",
    )


# --------------------------------------------------------------------------------------------
# Spectra and band powers


def welch_segment(samples: int, max_segment: int) -> int:
    """Welch segment length (samples) with at least ``MIN_AVERAGES`` averages at 50 % overlap.

    ``averages = (samples - n) // (n / 2) + 1 >= MIN_AVERAGES`` holds for ``n <= 2 samples /
    (MIN_AVERAGES + 1)``; the segment is the longer of that and ``max_segment``'s lower one.
    """
    n = min(max_segment, (2 * samples) // (MIN_AVERAGES + 1))
    n -= n % 2
    if n < 16:
        raise MetricsError(
            f"{samples} samples are too few for a spectrum of {MIN_AVERAGES} averages (segments of at "
            "least 16 samples)"
        )
    return n


def welch_averages(samples: int, segment: int) -> int:
    return (samples - segment) // (segment // 2) + 1


def spectrum(y: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
    """One-sided PSD of ``y`` (Welch, Hann, 50 % overlap, >= MIN_AVERAGES averages).

    Returns frequencies (Hz), PSD (units^2 / Hz), both shape (bins,), and the number of averages.
    """
    y = np.asarray(y, dtype=float)
    n = welch_segment(y.size, round(MAX_SEGMENT_S / dt))
    f, p = welch(y - y.mean(), fs=1.0 / dt, nperseg=n, noverlap=n // 2)
    return f, p, welch_averages(y.size, n)


def band_power(y: np.ndarray, dt: float, band_hz: tuple[float, float]) -> Interval:
    """Mean square of ``y`` in ``band_hz`` (units^2) with its 95 % interval.

    The value is the Welch estimate (:func:`spectrum`); the interval comes from the band power of
    each non-overlapping segment of the same length (at least 8 of them): the standard error of
    their mean, relative, times Student's t with segments - 1 degrees of freedom, on a log scale.
    """
    y = np.asarray(y, dtype=float)
    f, p, _ = spectrum(y, dt)
    inside = (f >= band_hz[0]) & (f <= band_hz[1])
    if not np.any(inside):
        raise MetricsError(f"no spectral line in band {band_hz} Hz (resolution {f[1] - f[0]:.3g} Hz)")
    df = f[1] - f[0]
    value = float(np.sum(p[inside]) * df)
    powers_a = segment_band_powers(y, dt, band_hz)
    count = powers_a.size
    mean = float(powers_a.mean())
    if not (value > 0 and mean > 0):
        raise MetricsError(f"band {band_hz} Hz holds no power")
    se = float(powers_a.std(ddof=1)) / math.sqrt(count) / mean
    half = float(student_t.ppf(0.5 + INTERVAL_LEVEL / 2, count - 1)) * se
    return Interval.from_log(value, max(half, 1e-12))


def segment_band_powers(y: np.ndarray, dt: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Power of ``y`` in ``band_hz`` (units^2) in each non-overlapping segment of the Welch
    segment length of :func:`spectrum` (at least 8 of them), shape (segments,)."""
    y = np.asarray(y, dtype=float)
    n = welch_segment(y.size, round(MAX_SEGMENT_S / dt))
    count = y.size // n
    if count < 8:
        raise MetricsError(f"{count} non-overlapping segments: too few for a band-power interval (8 needed)")
    powers = []
    for k in range(count):
        f, pk = welch(y[k * n : (k + 1) * n] - y.mean(), fs=1.0 / dt, nperseg=n, noverlap=0)
        inside = (f >= band_hz[0]) & (f <= band_hz[1])
        if not np.any(inside):
            raise MetricsError(f"no spectral line in band {band_hz} Hz (resolution {f[1] - f[0]:.3g} Hz)")
        powers.append(float(np.sum(pk[inside]) * (f[1] - f[0])))
    return np.asarray(powers)


#: Tone segments of a sine window's settled part (fewer when a segment would hold fewer than
#: :data:`MIN_TONE_SEGMENT_SAMPLES` samples; at least 3).
TONE_SEGMENTS = 8
MIN_TONE_SEGMENT_SAMPLES = 20


def segment_tone_amplitudes(
    time_s: np.ndarray, y: np.ndarray, frequency_hz: float, settle_fraction: float = 0.5
) -> np.ndarray:
    """Least-squares amplitude of the sinusoid at ``frequency_hz`` in each of up to
    :data:`TONE_SEGMENTS` equal stretches of the part of ``y`` after ``settle_fraction`` of
    the record (the part :func:`tone_amplitude` fits), shape (segments,), units of ``y``."""
    time_s = np.asarray(time_s, dtype=float)
    y = np.asarray(y, dtype=float)
    start = int(settle_fraction * y.size)
    t, v = time_s[start:], y[start:]
    count = min(TONE_SEGMENTS, v.size // MIN_TONE_SEGMENT_SAMPLES)
    if count < 3:
        raise MetricsError(f"too few samples ({v.size}) after settling for 3 tone segments")
    w = 2 * math.pi * frequency_hz
    out = []
    for part_t, part_v in zip(np.array_split(t, count), np.array_split(v, count), strict=True):
        basis = np.column_stack([np.cos(w * part_t), np.sin(w * part_t), np.ones_like(part_t)])
        coef, *_ = np.linalg.lstsq(basis, part_v, rcond=None)
        out.append(float(math.hypot(coef[0], coef[1])))
    return np.asarray(out)


#: Blocks of a record for the FRF peak and its jackknife (one Hann segment per block).
FRF_BLOCKS = 4
#: Zero padding of each block's FFT (x the block length): the peak is read on a finer grid.
FRF_PADDING = 8


def frf_peak_db(
    u: np.ndarray, y: np.ndarray, dt: float, band_hz: tuple[float, float], blocks: int = FRF_BLOCKS
) -> tuple[float, np.ndarray]:
    """Peak of the measured transfer function ``|H1(f)| = |S_uy / S_uu|`` from ``u`` to ``y``
    in ``band_hz``, dB of (units of y / units of u), model-free, and its delete-one-block
    replicates, shape (blocks,).

    The record is cut into ``blocks`` equal blocks, each one Hann-windowed segment (FFT zero
    padded :data:`FRF_PADDING` x); the cross and auto spectra are summed over the blocks (all of
    them, or all but one for each replicate). The block length sets the resolution: a lightly
    damped peak narrower than it is read low. A band where ``u`` has no power on some line
    (in all the blocks a sum takes) has no transfer function: :class:`MetricsError`.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    n = min(u.size, y.size) // blocks
    if blocks < 3 or n < 64:
        raise MetricsError(f"{min(u.size, y.size)} samples are too few for {blocks} FRF blocks of 64 or more")
    window = np.hanning(n)
    nfft = FRF_PADDING * n
    f = np.fft.rfftfreq(nfft, dt)
    inside = (f >= band_hz[0]) & (f <= band_hz[1])
    if not np.any(inside):
        raise MetricsError(f"no FRF line in band {band_hz} Hz")
    suu, suy = [], []
    for b in range(blocks):
        ub = u[b * n : (b + 1) * n]
        yb = y[b * n : (b + 1) * n]
        U = np.fft.rfft(window * (ub - ub.mean()), nfft)[inside]
        Y = np.fft.rfft(window * (yb - yb.mean()), nfft)[inside]
        suu.append(np.abs(U) ** 2)
        suy.append(np.conj(U) * Y)
    Suu, Suy = np.array(suu), np.array(suy)

    def peak(keep: np.ndarray) -> float:
        force = Suu[keep].sum(axis=0)
        if not np.all(force > 0):  # a transfer function needs the input's power on every line
            raise MetricsError(
                f"no force power in band {band_hz[0]:.3g}-{band_hz[1]:.3g} Hz: no FRF peak there"
            )
        h = np.abs(Suy[keep].sum(axis=0)) / force
        return float(20 * np.log10(np.max(h)))

    everything = np.ones(blocks, dtype=bool)
    replicates = np.array([peak(np.arange(blocks) != k) for k in range(blocks)])
    return peak(everything), replicates


def jackknife_difference(a: float, a_replicates: np.ndarray, b: float, b_replicates: np.ndarray) -> Interval:
    """``a - b`` of two delete-one-block estimates from the same blocks of two records of the
    same disturbance (paired), with the jackknife's 95 % Student-t interval; linear."""
    ra = np.asarray(a_replicates, dtype=float)
    rb = np.asarray(b_replicates, dtype=float)
    if ra.shape != rb.shape or ra.ndim != 1 or ra.size < 3:
        raise MetricsError(
            f"jackknife replicates must be two equal series of 3 or more, got {ra.shape}, {rb.shape}"
        )
    d = ra - rb
    count = d.size
    se = math.sqrt((count - 1) / count * float(np.sum((d - d.mean()) ** 2)))
    half = float(student_t.ppf(0.5 + INTERVAL_LEVEL / 2, count - 1)) * se
    return Interval.from_linear(a - b, max(half, 1e-12))


def noise_band_power(sensor_noise_m: float, dt: float, band_hz: tuple[float, float]) -> float:
    """Mean square (m^2) a white laser noise of ``sensor_noise_m`` per sample puts in ``band_hz``."""
    nyquist = 0.5 / dt
    width = max(0.0, min(band_hz[1], nyquist) - max(band_hz[0], 0.0))
    return sensor_noise_m**2 * width / nyquist


def tone_amplitude(
    time_s: np.ndarray, y: np.ndarray, frequency_hz: float, settle_fraction: float = 0.5
) -> Interval:
    """Amplitude (units of ``y``) of the sinusoid at ``frequency_hz`` over the last part of ``y``,
    with its 95 % interval.

    Least squares on ``[cos, sin, 1]`` over the samples after ``settle_fraction`` of the record;
    the interval from the residual's standard deviation ``s``: the amplitude's standard error is
    ``s sqrt(2 / N)`` (white residual), on a log scale.
    """
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise MetricsError(f"frequency_hz must be a positive frequency in Hz, got {frequency_hz!r}")
    time_s = np.asarray(time_s, dtype=float)
    y = np.asarray(y, dtype=float)
    start = int(settle_fraction * y.size)
    t, v = time_s[start:], y[start:]
    if v.size < 8:
        raise MetricsError(f"too few samples ({v.size}) after settling for a tone fit")
    w = 2 * math.pi * frequency_hz
    basis = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, v, rcond=None)
    amplitude = float(math.hypot(coef[0], coef[1]))
    if amplitude <= 0:
        raise MetricsError(f"no tone at {frequency_hz} Hz in the record")
    residual = v - basis @ coef
    se = float(np.std(residual, ddof=3)) * math.sqrt(2.0 / v.size) / amplitude
    return Interval.from_log(amplitude, max(Z95 * se, 1e-12))
