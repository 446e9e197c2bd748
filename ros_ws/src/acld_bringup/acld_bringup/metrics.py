"""Per-session metrics of the experiment, computed from the recorded bags (no rclpy here).

A session's bag holds ``/acld/tip_displacement`` (z, m), ``/acld/control_voltage`` (x, V) and
``/acld/speaker`` (z, N), all stamped with the sample instant. :func:`load_session` aligns
them on the tip samples' stamps (arrays of shape (samples,)); the metrics are

========================  ============================================================  ======
metric                    how                                                           unit
========================  ============================================================  ======
first-mode frequency,     OKID (speaker force -> tip) then ERA on the recorded data     Hz, 1
damping ratio             (acld_identification); broadband sessions only (white,
                          chirp, impulse): a steady sine does not identify damping
tone amplitude            least-squares sinusoid at the drive frequency over the        m
                          second half of a sine session
first-mode band power     tip PSD (Welch) integrated over 0.8..1.2 x the reference      m^2
                          first-mode frequency
attenuation               against the open-loop session of the same treatment,          dB
                          temperature, stack and signal: 20 log10 of the tone
                          amplitude ratio (sine) or 10 log10 of the band power ratio
                          (broadband); positive = quieter than open loop
RMS / peak tip, voltage   over the whole session                                        m, V
saturation count          voltage samples at or beyond 0.999 x ``voltage_limit_v``     1
========================  ============================================================  ======
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import welch

from acld_bringup.errors import MetricsError
from acld_core.contract import ACTIVE_TREATMENTS, CONTROL_VOLTAGE, SIGNALS, SPEAKER_FORCE, TIP_DISPLACEMENT
from acld_core.errors import SignalError
from acld_core.safe_files import read_plain_yaml
from acld_core.signals import AlignedSignals, Series, align_series

#: Samples a broadband window needs before its modes are identified (5 s at 200 Hz).
MIN_IDENTIFICATION_SAMPLES = 1000
#: Band searched for the first mode, Hz (the treated beam's first mode is near 7 Hz).
FIRST_MODE_BAND_HZ = (3.0, 15.0)
#: Band searched for the second mode, Hz (about 47 Hz in the paper).
SECOND_MODE_BAND_HZ = (25.0, 90.0)
BROADBAND_SIGNALS = ("white", "chirp", "impulse")
#: Stamps below this (s) are sim time (lockstep), above it wall-clock time (realtime).


def session_name_for(
    stack: str, treatment: str, temperature_c: float, law: str, signal: str, kind: str = ""
) -> str:
    """A session's name: ``paper-acld-20C-hinf-sine``, prefixed by ``kind`` for special sessions."""
    base = f"{stack}-{treatment}-{temperature_c:.0f}C-{law}-{signal}"
    return f"{kind}-{base}" if kind else base


# --------------------------------------------------------------------------------------------
# Signals of one session


def align_signals(
    tip: Sequence[tuple[int, float]],
    voltage: Sequence[tuple[int, float]],
    speaker: Sequence[tuple[int, float]],
) -> AlignedSignals:
    """Align (stamp ns, value) lists on the tip stamps (:func:`acld_core.signals.align_series`)."""
    if len(tip) < 2:
        raise MetricsError(f"a session needs at least 2 tip samples, got {len(tip)}")

    def series(pairs: Sequence[tuple[int, float]]) -> Series:
        return np.array([p[0] for p in pairs], dtype=np.int64), np.array([p[1] for p in pairs], dtype=float)

    return align_series(
        {
            TIP_DISPLACEMENT.name: series(tip),
            CONTROL_VOLTAGE.name: series(voltage),
            SPEAKER_FORCE.name: series(speaker),
        }
    )


def load_session(bag: str | os.PathLike) -> AlignedSignals:
    """Read a session's bag (a truncated bag: its readable prefix) into aligned signals."""
    from acld_identification.bag import BagReader
    from acld_identification.errors import BagError
    from acld_identification.signals import series_from_messages

    try:
        reader = BagReader(bag, allow_truncated=True)
        names = (TIP_DISPLACEMENT.name, CONTROL_VOLTAGE.name, SPEAKER_FORCE.name)
        topics = [SIGNALS[name].topic for name in names]
        recorded = series_from_messages(reader.messages(topics), names)
        if recorded[TIP_DISPLACEMENT.name][0].size < 2:
            raise MetricsError(
                f"session bag {bag}: {recorded[TIP_DISPLACEMENT.name][0].size} tip samples, at least 2 needed"
            )
        return align_series(recorded, source=f"bag {bag}")
    except (BagError, SignalError) as err:
        raise MetricsError(f"cannot read session bag {bag}: {err}") from err


def read_session_params(bag: str | os.PathLike) -> dict[str, Any]:
    """The session's parameters as ``{node: {param: value}}``.

    From the parameter file ``BAG.params.yaml`` the graph wrote beside the bag (what each node
    was started with), plus ``"recorded"``: the beam's parameters as the bag recorded them
    (``/parameter_events``, rosbag2 custom data), i.e. the values the beam actually used.
    """
    bag = Path(bag)
    path = bag.with_name(bag.name + ".params.yaml")
    document = read_plain_yaml(path, f"parameter file of session {bag}", error=MetricsError) or {}
    if not isinstance(document, dict):
        raise MetricsError(f"parameter file {path} must hold a mapping of node names")
    params = {
        str(node): dict((entry or {}).get("ros__parameters") or {}) if isinstance(entry, dict) else {}
        for node, entry in document.items()
    }
    try:
        from acld_identification.signals import session_parameters

        params["recorded"] = dict(session_parameters(bag, "acld_beam"))
    except Exception:  # a bag without parameter records: the file alone
        params["recorded"] = {}
    return params


# --------------------------------------------------------------------------------------------
# Numbers from arrays


@dataclass(frozen=True)
class IdentifiedMode:
    """A mode identified from recorded data: frequency (Hz), damping ratio, EMAC and MPC (0..1)."""

    frequency_hz: float
    damping_ratio: float
    emac: float = float("nan")
    mpc: float = float("nan")


def identify_modes(
    u: np.ndarray, y: np.ndarray, dt: float, n_markov: int = 240, order: int | None = None
) -> list[IdentifiedMode]:
    """Modes from input ``u`` (samples,) to output ``y`` (samples,) by OKID then ERA.

    Only modes ERA grades as consistent (not spurious) are returned, ascending in frequency.
    """
    from acld_identification.era import era, remove_modes
    from acld_identification.okid import okid

    u = np.asarray(u, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if u.shape != y.shape or u.size < 4 * n_markov:
        raise MetricsError(
            f"u and y must have the same shape and at least {4 * n_markov} samples, "
            f"got {u.shape} and {y.shape}"
        )
    if not np.any(u):
        raise MetricsError("the input is identically zero: nothing to identify")
    # Scale to unit RMS for conditioning; frequencies and damping do not depend on scale.
    su, sy = float(np.std(u)) or 1.0, float(np.std(y)) or 1.0
    result = okid((u - u.mean())[None, :] / su, (y - y.mean())[None, :] / sy, n_markov=n_markov)
    realization = remove_modes(era(result.markov, dt, order=order, max_order=30))
    return [
        IdentifiedMode(m.frequency_hz, m.damping_ratio, m.emac, m.mpc)
        for m in realization.modes
        if not m.spurious
    ]


def pick_mode(modes: Sequence[IdentifiedMode], band_hz: tuple[float, float]) -> IdentifiedMode | None:
    """The identified mode in ``band_hz`` with the best EMAC x MPC (None if there is none)."""
    inside = [m for m in modes if band_hz[0] <= m.frequency_hz <= band_hz[1]]
    if not inside:
        return None

    def quality(mode: IdentifiedMode) -> float:
        value = mode.emac * mode.mpc
        return value if math.isfinite(value) else 0.0

    return max(inside, key=quality)


def tone_amplitude(
    time_s: np.ndarray, y: np.ndarray, frequency_hz: float, settle_fraction: float = 0.5
) -> float:
    """Amplitude (units of ``y``) of the sinusoid at ``frequency_hz`` over the last part of ``y``.

    Least squares on ``[cos, sin, 1]`` over the samples after ``settle_fraction`` of the record
    (the transient of a lightly damped mode has decayed by then in a long enough session).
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
    return float(math.hypot(coef[0], coef[1]))


def spectrum(y: np.ndarray, dt: float, segment_s: float = 5.12) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of ``y`` (Welch, Hann): frequencies (Hz) and PSD (units^2 / Hz)."""
    y = np.asarray(y, dtype=float)
    nperseg = int(min(y.size, max(16, round(segment_s / dt))))
    return welch(y - y.mean(), fs=1.0 / dt, nperseg=nperseg)


def band_power(y: np.ndarray, dt: float, band_hz: tuple[float, float]) -> float:
    """Mean-square of ``y`` in ``band_hz`` (units^2), from its Welch PSD."""
    f, p = spectrum(y, dt)
    inside = (f >= band_hz[0]) & (f <= band_hz[1])
    if not np.any(inside):
        raise MetricsError(f"no spectral line in band {band_hz} Hz (resolution {f[1] - f[0]:.3g} Hz)")
    return float(np.sum(p[inside]) * (f[1] - f[0]))


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def peak(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else float("nan")


def saturation_count(voltage_v: np.ndarray, limit_v: float | None) -> int | None:
    """Samples with ``|v| >= 0.999 limit_v`` (None when the limit is unknown)."""
    if limit_v is None or not (math.isfinite(limit_v) and limit_v > 0):
        return None
    return int(np.count_nonzero(np.abs(np.asarray(voltage_v)) >= 0.999 * limit_v))


# --------------------------------------------------------------------------------------------
# Metrics of one session


@dataclass
class SessionMetrics:
    """Everything the report shows about one session (SI units).

    ``attenuation_db``, ``mode2_change_db`` are filled by :func:`attach_references` against
    the matching open-loop session; ``segments`` describes live-swap sessions law by law.
    """

    name: str
    kind: str
    treatment: str
    temperature_c: float
    stack: str
    law: str
    signal: str
    duration_s: float
    samples: int
    first_mode_hz: float | None = None
    first_mode_damping: float | None = None
    second_mode_hz: float | None = None
    second_mode_damping: float | None = None
    drive_frequency_hz: float | None = None
    tone_amplitude_m: float | None = None
    first_band_power_m2: float | None = None
    second_band_power_m2: float | None = None
    attenuation_db: float | None = None
    mode2_change_db: float | None = None
    tip_rms_m: float = float("nan")
    tip_peak_m: float = float("nan")
    voltage_rms_v: float = float("nan")
    voltage_peak_v: float = float("nan")
    saturation_count: int | None = None
    voltage_coverage: float = 0.0
    segments: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def session_metrics(
    name: str,
    signals: AlignedSignals,
    params: Mapping[str, Mapping[str, Any]],
    kind: str = "closed_loop",
    first_mode_hz: float | None = None,
    second_mode_hz: float | None = None,
    swaps: Sequence[tuple[float, str]] = (),
    signal: str | None = None,
) -> SessionMetrics:
    """Metrics of one session from its signals and its parameter file.

    Parameters
    ----------
    name : str
        Session name (the bag's directory name).
    signals : AlignedSignals
    params : dict
        ``{node: {param: value}}`` of the session (:func:`read_session_params`).
    kind : str
        ``identification``, ``closed_loop``, ``effort`` or ``swap``.
    first_mode_hz, second_mode_hz : float, optional
        Centre of the band powers (Hz), e.g. the twin's modes; default: the modes identified
        here; without either the band power is None (never a paper value).
    swaps : sequence of (time_s, law)
        Live swaps of the session; the record is cut into segments law by law.
    signal : str, optional
        The speaker signal of this part of the run (default: the parameter file's).
    """
    beam = dict(params.get("acld_beam", {}))
    speaker = dict(params.get("acld_speaker", {}))
    controller = params.get("acld_controller")
    law = str(controller.get("controller", "off")) if controller is not None else "none"
    signal = str(signal if signal is not None else speaker.get("signal", "off"))
    dt = signals.dt
    metrics = SessionMetrics(
        name=name,
        kind=kind,
        treatment=str(beam.get("treatment", "acld")),
        temperature_c=float(beam.get("temperature_c", 20.0)),
        stack=str(beam.get("stack", "paper")),
        law=law,
        signal=signal,
        duration_s=float(signals.time_s[-1] - signals.time_s[0] + dt),
        samples=int(signals.time_s.size),
    )
    recorded = dict(params.get("recorded", {}))
    limit = recorded.get(
        "voltage_limit_v", beam.get("voltage_limit_v", (controller or {}).get("voltage_limit_v"))
    )
    metrics.tip_rms_m = rms(signals.tip_m)
    metrics.tip_peak_m = peak(signals.tip_m)
    metrics.voltage_rms_v = rms(signals.voltage_v)
    metrics.voltage_peak_v = peak(signals.voltage_v)
    metrics.saturation_count = saturation_count(signals.voltage_v, None if limit is None else float(limit))
    metrics.voltage_coverage = signals.voltage_found / signals.time_s.size
    if signal in BROADBAND_SIGNALS and np.any(signals.speaker_n):
        modes = []
        if signals.time_s.size < MIN_IDENTIFICATION_SAMPLES:
            metrics.segments.append(
                {
                    "identification_error": f"{signals.time_s.size} samples in the window, "
                    f"fewer than the {MIN_IDENTIFICATION_SAMPLES} an identification needs"
                }
            )
        else:
            try:
                modes = identify_modes(signals.speaker_n, signals.tip_m, dt)
            except Exception as err:  # identification failing is a finding, not a crash
                metrics.segments.append({"identification_error": str(err)})
        first = pick_mode(modes, FIRST_MODE_BAND_HZ)
        second = pick_mode(modes, SECOND_MODE_BAND_HZ)
        if first is not None:
            metrics.first_mode_hz, metrics.first_mode_damping = first.frequency_hz, first.damping_ratio
        if second is not None:
            metrics.second_mode_hz, metrics.second_mode_damping = second.frequency_hz, second.damping_ratio
    if signal == "sine":
        if "frequency_hz" in speaker:
            metrics.drive_frequency_hz = float(speaker["frequency_hz"])
            metrics.tone_amplitude_m = tone_amplitude(
                signals.time_s, signals.tip_m, metrics.drive_frequency_hz
            )
        else:
            metrics.segments.append({"tone_error": "the session's parameters hold no speaker frequency_hz"})
    # Band centres: the given modes (the twin's), else the ones identified here; never a
    # value from the paper. Without a centre the band power is not computed, and says why.
    f1 = first_mode_hz or metrics.first_mode_hz or metrics.drive_frequency_hz
    f2 = second_mode_hz or metrics.second_mode_hz
    if f1:
        metrics.first_band_power_m2 = band_power(signals.tip_m, dt, (0.8 * f1, 1.2 * f1))
    else:
        metrics.segments.append({"band_error": "no first-mode frequency known for this session"})
    if f2:
        metrics.second_band_power_m2 = band_power(signals.tip_m, dt, (0.85 * f2, 1.15 * f2))
    else:
        metrics.segments.append({"band_error": "no second-mode frequency known for this session"})
    if swaps:
        metrics.segments.extend(swap_segments(signals, law, swaps))
    return metrics


def swap_segments(
    signals: AlignedSignals, initial_law: str, swaps: Sequence[tuple[float, str]]
) -> list[dict]:
    """Tip and voltage RMS of each stretch between live swaps (the first second after a swap
    is left out so each stretch shows its law's steady state)."""
    t = signals.time_s - signals.time_s[0] + signals.dt
    edges = [(0.0, initial_law), *sorted(swaps)]
    out = []
    for i, (start, law) in enumerate(edges):
        stop = edges[i + 1][0] if i + 1 < len(edges) else float("inf")
        inside = (t >= start + (1.0 if i else 0.0)) & (t < stop)
        if np.count_nonzero(inside) < 10:
            continue
        out.append(
            {
                "law": law,
                "start_s": float(start),
                "stop_s": float(min(stop, t[-1])),
                "tip_rms_m": rms(signals.tip_m[inside]),
                "voltage_rms_v": rms(signals.voltage_v[inside]),
            }
        )
    return out


def attach_references(sessions: Sequence[SessionMetrics]) -> None:
    """Fill ``attenuation_db`` and ``mode2_change_db`` against the matching open-loop session.

    The reference is the closed-loop-matrix session with the same treatment, temperature,
    stack and signal and law ``off``; closed-loop and redesign sessions get the numbers, the
    reference itself keeps None. Attenuation is positive when quieter than open loop; the mode-2 change
    is 10 log10(P2 / P2_open_loop), positive when the second mode got louder (spillover).
    """
    references = {
        (s.treatment, s.temperature_c, s.stack, s.signal): s
        for s in sessions
        if s.kind == "closed_loop" and s.law in ("off", "none")
    }
    for s in sessions:
        ref = references.get((s.treatment, s.temperature_c, s.stack, s.signal))
        if ref is None or ref is s or s.kind not in ("closed_loop", "redesign"):
            continue
        if s.signal == "sine" and s.tone_amplitude_m and ref.tone_amplitude_m:
            s.attenuation_db = 20 * math.log10(ref.tone_amplitude_m / s.tone_amplitude_m)
        elif s.first_band_power_m2 and ref.first_band_power_m2:
            s.attenuation_db = 10 * math.log10(ref.first_band_power_m2 / s.first_band_power_m2)
        if s.second_band_power_m2 and ref.second_band_power_m2:
            s.mode2_change_db = 10 * math.log10(s.second_band_power_m2 / ref.second_band_power_m2)


# --------------------------------------------------------------------------------------------
# The paper's claims against what was measured


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and what this project measured for it on one stack.

    ``agrees`` is None when the sessions the claim needs were not run or gave no number.
    """

    claim: str
    stack: str
    measured: str
    agrees: bool | None
    values: dict[str, Any] = field(default_factory=dict)


def _find(sessions: Sequence[SessionMetrics], **match: Any) -> SessionMetrics | None:
    for s in sessions:
        if all(getattr(s, key) == value for key, value in match.items()):
            return s
    return None


def _fmt(value: float | None, spec: str = ".3g", unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:{spec}}{unit}"


def evaluate_claims(
    sessions: Sequence[SessionMetrics],
    stack: str,
    design_orders: Mapping[str, tuple[int | None, int | None]] | None = None,
    first_mode_gap_db: Mapping[str, float | None] | None = None,
) -> list[Claim]:
    """The paper's six claims evaluated on the sessions of one ``stack``.

    Parameters
    ----------
    sessions : sequence of SessionMetrics
        With references attached (:func:`attach_references`).
    stack : str
    design_orders : dict, optional
        ``{treatment: (full order, reduced order)}`` of the H-infinity designs.
    first_mode_gap_db : dict, optional
        ``{"voltage": dB, "speaker": dB}``: ACLD minus AC/PCLD peak gain at the first mode of
        the open-loop transfer functions identified from the data (tip per input).
    """
    on = [s for s in sessions if s.stack == stack]
    claims: list[Claim] = []

    # 1. Damping more than doubled at 20 C (both controllers, ACLD; AC/PCLD shown too).
    values: dict[str, Any] = {}
    parts, verdicts = [], []
    for treatment in ACTIVE_TREATMENTS:
        ol = _find(on, kind="closed_loop", treatment=treatment, temperature_c=20.0, law="off", signal="white")
        for law in ("pd", "hinf"):
            cl = _find(
                on, kind="closed_loop", treatment=treatment, temperature_c=20.0, law=law, signal="white"
            )
            ratio = None
            if ol and cl and ol.first_mode_damping and cl.first_mode_damping:
                ratio = cl.first_mode_damping / ol.first_mode_damping
            values[f"{treatment}_{law}_damping_ratio_gain"] = ratio
            if ol and cl:
                parts.append(
                    f"{treatment} {law}: zeta {_fmt(ol.first_mode_damping, '.4f')} -> "
                    f"{_fmt(cl.first_mode_damping, '.4f')} (x{_fmt(ratio, '.2f')})"
                )
            if treatment == "acld" and ratio is not None:
                verdicts.append(ratio > 2.0)
    claims.append(
        Claim(
            "Damping of the first mode more than doubled at 20 C by both controllers (ACLD)",
            stack,
            "; ".join(parts) or "sessions missing",
            all(verdicts) if len(verdicts) == 2 else None,
            values,
        )
    )

    # 2. PD spillover into mode 2 (ACLD, 20 C, white): mode-2 band louder than open loop.
    pd = _find(on, kind="closed_loop", treatment="acld", temperature_c=20.0, law="pd", signal="white")
    hinf = _find(on, kind="closed_loop", treatment="acld", temperature_c=20.0, law="hinf", signal="white")
    change_pd = pd.mode2_change_db if pd else None
    change_hinf = hinf.mode2_change_db if hinf else None
    claims.append(
        Claim(
            "PD amplifies the second mode (spillover), H-infinity does not",
            stack,
            f"second-mode band vs open loop (ACLD, 20 C, white): PD {_fmt(change_pd, '+.1f', ' dB')}, "
            f"H-infinity {_fmt(change_hinf, '+.1f', ' dB')}",
            None if change_pd is None else bool(change_pd > 0.0),
            {"pd_mode2_change_db": change_pd, "hinf_mode2_change_db": change_hinf},
        )
    )

    # 3. AC/PCLD at 50 C: PD worse than open loop, H-infinity still attenuates.
    values = {}
    parts = []
    verdict = None
    for signal in ("sine", "white"):
        pd = _find(on, kind="closed_loop", treatment="acpcld", temperature_c=50.0, law="pd", signal=signal)
        hinf = _find(
            on, kind="closed_loop", treatment="acpcld", temperature_c=50.0, law="hinf", signal=signal
        )
        a_pd = pd.attenuation_db if pd else None
        a_hinf = hinf.attenuation_db if hinf else None
        values[f"{signal}_pd_attenuation_db"] = a_pd
        values[f"{signal}_hinf_attenuation_db"] = a_hinf
        parts.append(f"{signal}: PD {_fmt(a_pd, '+.1f', ' dB')}, H-infinity {_fmt(a_hinf, '+.1f', ' dB')}")
        if signal == "sine" and a_pd is not None and a_hinf is not None:
            verdict = bool(a_pd < 0.0 and a_hinf > 0.0)
    claims.append(
        Claim(
            "AC/PCLD at 50 C: PD worse than open loop while H-infinity keeps attenuating",
            stack,
            "first-mode attenuation vs open loop (positive = quieter), " + "; ".join(parts),
            verdict,
            values,
        )
    )

    # 4. ACLD needs about half the control effort of AC/PCLD (impulse, H-infinity).
    acld = _find(on, kind="effort", treatment="acld")
    acpcld = _find(on, kind="effort", treatment="acpcld")
    ratio_rms = ratio_peak = None
    if acld and acpcld and acpcld.voltage_rms_v > 0 and acpcld.voltage_peak_v > 0:
        ratio_rms = acld.voltage_rms_v / acpcld.voltage_rms_v
        ratio_peak = acld.voltage_peak_v / acpcld.voltage_peak_v
    claims.append(
        Claim(
            "ACLD needs about half the control effort of AC/PCLD",
            stack,
            "same impulse into the H-infinity controller's input: voltage RMS ratio ACLD/AC-PCLD "
            f"{_fmt(ratio_rms, '.2f')}, "
            f"peak ratio {_fmt(ratio_peak, '.2f')}"
            + (f"; ACLD needs less: {'yes' if ratio_rms < 1 else 'no'}" if ratio_rms is not None else "")
            + (
                f" (RMS {acld.voltage_rms_v:.3g} V vs {acpcld.voltage_rms_v:.3g} V)"
                if acld and acpcld
                else ""
            ),
            None if ratio_rms is None else bool(0.3 <= ratio_rms <= 0.7),
            {"rms_ratio": ratio_rms, "peak_ratio": ratio_peak},
        )
    )

    # 5. About 20 dB between ACLD and AC/PCLD at the first mode.
    gap = dict(first_mode_gap_db or {})
    voltage_gap = gap.get("voltage")
    speaker_gap = gap.get("speaker")
    claims.append(
        Claim(
            "About 20 dB between ACLD and AC/PCLD at the first mode (identified open loop)",
            stack,
            "ACLD minus AC/PCLD peak gain at the first mode: "
            f"tip/voltage {_fmt(voltage_gap, '+.1f', ' dB')}, "
            f"tip/speaker force {_fmt(speaker_gap, '+.1f', ' dB')}",
            None if voltage_gap is None else bool(14.0 <= abs(voltage_gap) <= 26.0),
            {"voltage_gap_db": voltage_gap, "speaker_gap_db": speaker_gap},
        )
    )

    # 6. H-infinity controller of order 13, reduced to 2.
    orders = dict(design_orders or {})
    parts = [f"{t}: full {orders[t][0]}, reduced {orders[t][1]}" for t in sorted(orders)]
    verdict = None
    if orders:
        verdict = all(full == 13 and reduced == 2 for full, reduced in orders.values())
    claims.append(
        Claim(
            "H-infinity controller of order 13, reduced to order 2 (Schur balanced reduction)",
            stack,
            "; ".join(parts) or "designs missing",
            verdict,
            {t: list(o) for t, o in orders.items()},
        )
    )
    return claims
