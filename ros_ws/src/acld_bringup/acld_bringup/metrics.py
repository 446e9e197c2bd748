"""Per-session metrics of the experiment, computed from the recorded bags (no rclpy here).

A session's bag holds ``/acld/tip_displacement`` (z, m), ``/acld/control_voltage`` (x, V) and
``/acld/speaker`` (z, N), all stamped with the sample instant. :func:`load_session` aligns
them on the tip samples' stamps (arrays of shape (samples,)). Every metric a claim is judged on
carries its 95 % interval (:class:`acld_bringup.evidence.Interval`) or its signal-to-noise ratio;
where a metric cannot be computed, ``notes`` says why (no value is ever filled in from elsewhere):

========================  ============================================================  ======
metric                    how                                                           unit
========================  ============================================================  ======
modes 1 and 2:            OKID then ERA from every external input to the tip (the       Hz, 1
frequency, damping        speaker force; in an identification session also the
                          excitation voltage, and the better held-out fit of OKID/ERA
                          and subspace, as the era command), order from the stabilization diagram,
                          95 % intervals (:func:`acld_identification.identify.identify`),
                          reported only inside the physical range (damping in (0, 1),
                          frequency in (0, Nyquist)); each mode is the identified one
                          nearest the twin's mode for that stack, treatment and
                          temperature (within 15 %); broadband sessions only
tone amplitude            least-squares sinusoid at the drive frequency over the        m
                          second half of a sine session; interval from the residual
band powers               tip PSD (Welch, >= 16 averages) over 0.8..1.2 (mode 1) and    m^2
                          0.85..1.15 (mode 2) x the twin's mode frequency; interval
                          from non-overlapping segments; SNR against the laser noise
                          the session was run with
force                     the speaker force the window recorded: its RMS (broadband)     N
                          or its tone amplitude (sine); responses are compared per
                          unit of it (a run again at lower amplitude stays comparable)
attenuation               against the open-loop session of the same treatment,          dB
                          temperature, stack and signal, per unit force, paired
                          segment by segment (same seeds: the same disturbance,
                          :func:`acld_bringup.evidence.paired_db`): 20 log10 of the
                          tone amplitude ratio (sine) or 10 log10 of the mode-1 band
                          power ratio (broadband); positive = quieter than open loop
mode-2 change             10 log10 of the mode-2 band power ratio to open loop, per     dB
                          unit force, paired; positive = louder (spillover)
FRF peak change           model-free: the peak of the measured speaker -> tip transfer  dB
                          function |H1| in each mode's band against open loop's
                          (:func:`acld_bringup.evidence.frf_peak_db`), the interval by
                          the delete-one-block jackknife of the paired difference;
                          mode 1 positive = lower peak, mode 2 positive = higher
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

from acld_bag import BagReader
from acld_bag.errors import BagError
from acld_bringup.errors import MetricsError
from acld_bringup.evidence import (
    Interval,
    amplitude_db,
    band_power,
    frf_peak_db,
    jackknife_difference,
    noise_band_power,
    paired_db,
    power_db,
    segment_band_powers,
    segment_tone_amplitudes,
    spectrum,
    tone_amplitude,
)
from acld_core.aligned_signals import AlignedSignals, Series, align_series
from acld_core.contract import (
    BEAM_NODE,
    CONTROL_VOLTAGE,
    CONTROLLER_NODE,
    SIGNALS,
    SPEAKER_FORCE,
    SPEAKER_NODE,
    TIP_DISPLACEMENT,
)
from acld_core.errors import SignalError
from acld_core.safe_files import read_plain_yaml
from acld_identification.errors import IdentificationError
from acld_identification.identify import identify
from acld_identification.preprocessing import Signals, series_from_messages, session_parameters

#: Samples a broadband window needs before its modes are identified (5 s at 200 Hz).
MIN_IDENTIFICATION_SAMPLES = 1000
#: An identified mode is the twin's mode when its frequency is within this fraction of it.
MODE_MATCH_TOLERANCE = 0.15
#: Band powers: fractions of the twin's mode frequency (mode 1, mode 2).
FIRST_BAND = (0.8, 1.2)
SECOND_BAND = (0.85, 1.15)
BROADBAND_SIGNALS = ("white", "chirp", "impulse")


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
    """Align (stamp ns, value) lists on the tip stamps (:func:`acld_core.aligned_signals.align_series`)."""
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
        params["recorded"] = dict(session_parameters(bag, BEAM_NODE))
    except BagError as err:
        raise MetricsError(f"the parameters recorded in session {bag} are unreadable: {err}") from err
    return params


# --------------------------------------------------------------------------------------------
# Numbers from arrays


@dataclass(frozen=True)
class IdentifiedMode:
    """A mode identified from recorded data, with 95 % intervals (None when not computed).

    Attributes
    ----------
    frequency_hz, damping_ratio : float
    frequency_ci, damping_ci : Interval or None
        Delete-one-block jackknife intervals (:mod:`acld_identification.uncertainty`).
    """

    frequency_hz: float
    damping_ratio: float
    frequency_ci: Interval | None = None
    damping_ci: Interval | None = None


def physical_interval(value: float, low: float, high: float, top: float) -> Interval | None:
    """The 95 % interval of a quantity whose physical range is (0, ``top``): None when the
    interval is not computed or reaches beyond that range (it then says nothing the range does
    not already say)."""
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (value, low, high)):
        return None
    if not (0 < low and high < top):
        return None
    return Interval.from_bounds(value, low, high)


def identify_modes(
    u: np.ndarray,
    y: np.ndarray,
    dt: float,
    inputs: Sequence[str] = (SPEAKER_FORCE.name,),
    method: str = "okid-era",
) -> list[IdentifiedMode]:
    """Modes from the inputs ``u`` (samples,) or (inputs, samples) to the output ``y``
    (samples,): OKID then ERA, the order from the stabilization diagram, 95 % intervals
    (:func:`acld_identification.identify.identify`). ``inputs`` names the rows of ``u``: every
    external input of the session must be among them (an unmeasured one is noise to the fit).
    ``method``: :func:`acld_identification.identify.identify`'s (``auto``: the better held-out
    fit of OKID/ERA and subspace, as the ``era`` command identifies an identification session).

    Only modes the identification keeps (stable across orders, not spurious) are returned,
    ascending in frequency; an interval outside the physical range (damping (0, 1), frequency
    (0, Nyquist)) is left out (:func:`physical_interval`).
    """

    u = np.atleast_2d(np.asarray(u, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    if u.shape != (len(inputs), y.size) or y.size < MIN_IDENTIFICATION_SAMPLES:
        raise MetricsError(
            f"u must be ({len(inputs)}, samples) and y (samples,) with at least "
            f"{MIN_IDENTIFICATION_SAMPLES} samples, got {u.shape} and {y.shape}"
        )
    if not np.all(np.any(u, axis=1)):
        raise MetricsError("an input is identically zero: nothing to identify from it")
    signals = Signals(
        dt,
        tuple(inputs),
        (TIP_DISPLACEMENT.name,),
        [u - u.mean(axis=1, keepdims=True)],
        [(y - y.mean())[None, :]],
        0,
        [0],
        [],
    )
    try:
        result = identify(signals, validation_fraction=0.2, max_order=24, method=method)
    except IdentificationError as err:
        raise MetricsError(f"identification failed: {err}") from err
    out = []
    for mode, ci in zip(result.model.modes, result.intervals, strict=True):
        if mode.spurious:
            continue
        out.append(
            IdentifiedMode(
                float(mode.frequency_hz),
                float(mode.damping_ratio),
                physical_interval(float(mode.frequency_hz), float(ci[0][0]), float(ci[0][1]), 0.5 / dt),
                physical_interval(float(mode.damping_ratio), float(ci[1][0]), float(ci[1][1]), 1.0),
            )
        )
    return sorted(out, key=lambda m: m.frequency_hz)


def match_mode(modes: Sequence[IdentifiedMode], target_hz: float) -> IdentifiedMode | None:
    """The identified mode nearest ``target_hz`` within ``MODE_MATCH_TOLERANCE`` (None if none)."""
    near = [m for m in modes if abs(m.frequency_hz / target_hz - 1.0) <= MODE_MATCH_TOLERANCE]
    return min(near, key=lambda m: abs(m.frequency_hz - target_hz)) if near else None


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

    Interval-valued fields hold an :class:`Interval` (``{value, low, high, log}`` in JSON) or
    None; ``notes`` says for each missing one why. ``attenuation_db`` and ``mode2_change_db``
    are filled by :func:`attach_references` against the matching open-loop session;
    ``twin_*`` are the twin's own modes of the session's loop (the truth the identified ones
    are shown next to); ``segments`` describes live-swap sessions law by law. ``force_n`` is
    the recorded speaker force (RMS of a broadband window, tone amplitude of a sine one, N);
    ``*_segments_db`` the band powers (10 log10 of m^2 / N^2) and tone amplitudes (20 log10 of
    m / N) per unit force of each segment, the paired comparisons' data;
    ``identification_inputs`` the inputs the modes were identified from; ``frf_peaks_db`` the
    measured speaker -> tip FRF peak (dB of m/N) in the mode-1 and mode-2 bands and
    ``frf_peak_replicates_db`` their delete-one-block replicates; ``peak_reduction_db`` (mode
    1, positive = lower) and ``mode2_peak_change_db`` (positive = higher) against open loop.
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
    first_mode_hz: Interval | None = None
    first_mode_damping: Interval | None = None
    second_mode_hz: Interval | None = None
    second_mode_damping: Interval | None = None
    twin_first_mode_hz: float | None = None
    twin_first_mode_damping: float | None = None
    twin_second_mode_hz: float | None = None
    twin_second_mode_damping: float | None = None
    band_centres_hz: list[float] = field(default_factory=list)
    drive_frequency_hz: float | None = None
    tone_amplitude_m: Interval | None = None
    first_band_power_m2: Interval | None = None
    second_band_power_m2: Interval | None = None
    first_band_snr: float | None = None
    second_band_snr: float | None = None
    spectrum_averages: int | None = None
    attenuation_db: Interval | None = None
    mode2_change_db: Interval | None = None
    force_n: float | None = None
    first_band_segments_db: list[float] = field(default_factory=list)
    second_band_segments_db: list[float] = field(default_factory=list)
    tone_segments_db: list[float] = field(default_factory=list)
    identification_inputs: list[str] = field(default_factory=list)
    frf_peaks_db: list[float] = field(default_factory=list)
    frf_peak_replicates_db: list[list[float]] = field(default_factory=list)
    peak_reduction_db: Interval | None = None
    mode2_peak_change_db: Interval | None = None
    tip_rms_m: float = float("nan")
    tip_peak_m: float = float("nan")
    voltage_rms_v: float = float("nan")
    voltage_peak_v: float = float("nan")
    saturation_count: int | None = None
    voltage_coverage: float = 0.0
    notes: dict[str, str] = field(default_factory=dict)
    segments: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def value(self, name: str) -> float | None:
        """The point value of a field (an interval's value), None when missing."""
        item = getattr(self, name)
        return item.value if isinstance(item, Interval) else item


def _required(section: Mapping[str, Any], node: str, key: str) -> Any:
    if key not in section:
        raise MetricsError(f"the session's parameters hold no {node}.{key}")
    return section[key]


def session_metrics(
    name: str,
    signals: AlignedSignals,
    params: Mapping[str, Mapping[str, Any]],
    twin_modes_hz: tuple[float, float],
    kind: str = "closed_loop",
    swaps: Sequence[tuple[float, str]] = (),
    signal: str | None = None,
    law: str | None = None,
    twin_loop: Sequence[tuple[float, float] | None] = (),
) -> SessionMetrics:
    """Metrics of one session from its signals and its parameter file.

    Parameters
    ----------
    name : str
        Session name.
    signals : AlignedSignals
    params : dict
        ``{node: {param: value}}`` of the session (:func:`read_session_params`); the beam's
        ``treatment``, ``temperature_c`` and ``stack`` must be there.
    twin_modes_hz : (float, float)
        The twin's first two vibration modes (Hz) at the session's stack, treatment and
        temperature: the centres of the band powers and of the mode matching.
    kind : str
        ``identification``, ``closed_loop``, ``effort``, ``swap`` or ``redesign``.
    swaps : sequence of (time_s, law)
        Live swaps of the session; the record is cut into segments law by law.
    signal : str, optional
        The speaker signal of this part of the run (default: the parameter file's).
    law : str, optional
        The session's law label (e.g. ``pd_eq``; default: the controller node's ``controller``).
    twin_loop : sequence of (frequency Hz, damping) or None
        The twin's modes 1 and 2 with the session's controller (the truth shown beside the
        identified ones); empty when not known.
    """
    beam = dict(params.get(BEAM_NODE, {}))
    speaker = dict(params.get(SPEAKER_NODE, {}))
    controller = params.get(CONTROLLER_NODE)
    if law is None:
        law = str(_required(controller, CONTROLLER_NODE, "controller")) if controller is not None else "none"
    if signal is None:
        signal = str(_required(speaker, SPEAKER_NODE, "signal"))
    dt = signals.dt
    metrics = SessionMetrics(
        name=name,
        kind=kind,
        treatment=str(_required(beam, BEAM_NODE, "treatment")),
        temperature_c=float(_required(beam, BEAM_NODE, "temperature_c")),
        stack=str(_required(beam, BEAM_NODE, "stack")),
        law=law,
        signal=signal,
        duration_s=float(signals.time_s[-1] - signals.time_s[0] + dt),
        samples=int(signals.time_s.size),
    )
    recorded = dict(params.get("recorded", {}))
    limit = recorded.get("voltage_limit_v", beam.get("voltage_limit_v"))
    noise = recorded.get("sensor_noise_m", beam.get("sensor_noise_m"))
    metrics.tip_rms_m = rms(signals.tip_m)
    metrics.tip_peak_m = peak(signals.tip_m)
    metrics.voltage_rms_v = rms(signals.voltage_v)
    metrics.voltage_peak_v = peak(signals.voltage_v)
    metrics.saturation_count = saturation_count(signals.voltage_v, None if limit is None else float(limit))
    if metrics.saturation_count is None:
        metrics.notes["saturation_count"] = "the session's parameters hold no voltage_limit_v"
    metrics.voltage_coverage = signals.voltage_found / signals.time_s.size
    for index, truth in enumerate(twin_loop[:2]):
        if truth is not None:
            prefix = "twin_first_mode" if index == 0 else "twin_second_mode"
            setattr(metrics, f"{prefix}_hz", float(truth[0]))
            setattr(metrics, f"{prefix}_damping", float(truth[1]))
    f1, f2 = twin_modes_hz
    metrics.band_centres_hz = [float(f1), float(f2)]
    if signal in BROADBAND_SIGNALS and np.any(signals.speaker_n):
        modes: list[IdentifiedMode] = []
        if signals.time_s.size < MIN_IDENTIFICATION_SAMPLES:
            problem = (
                f"{signals.time_s.size} samples in the window, fewer than the "
                f"{MIN_IDENTIFICATION_SAMPLES} an identification needs"
            )
        else:
            problem = ""
            # An excitation voltage (identification sessions) is an input of its own; in
            # closed loop the voltage is the controller's answer, not an input.
            excited = kind == "identification" and bool(np.any(signals.voltage_v))
            inputs = (SPEAKER_FORCE.name, CONTROL_VOLTAGE.name) if excited else (SPEAKER_FORCE.name,)
            u = np.vstack([signals.speaker_n, signals.voltage_v]) if excited else signals.speaker_n
            metrics.identification_inputs = list(inputs)
            try:
                modes = identify_modes(u, signals.tip_m, dt, inputs, "auto" if excited else "okid-era")
            except MetricsError as err:  # identification failing is a finding, not a crash
                problem = str(err)
        for prefix, index in (("first_mode", 0), ("second_mode", 1)):
            target = metrics.twin_first_mode_hz if index == 0 else metrics.twin_second_mode_hz
            target = target or twin_modes_hz[index]
            found = match_mode(modes, target) if not problem else None
            if found is None:
                metrics.notes[prefix] = problem or (
                    f"no identified mode within {MODE_MATCH_TOLERANCE:.0%} of the twin's {target:.2f} Hz "
                    f"(identified: {', '.join(f'{m.frequency_hz:.1f}' for m in modes) or 'none'} Hz)"
                )
                continue
            setattr(metrics, f"{prefix}_hz", found.frequency_ci or None)
            setattr(metrics, f"{prefix}_damping", found.damping_ci or None)
            if found.damping_ci is None:
                metrics.notes[prefix] = (
                    f"identified at {found.frequency_hz:.2f} Hz, zeta {found.damping_ratio:.4f}, but its "
                    "interval was not computed or reaches beyond the physical range (0, 1)"
                )
    if signal == "sine":
        if "frequency_hz" in speaker:
            metrics.drive_frequency_hz = float(speaker["frequency_hz"])
            metrics.tone_amplitude_m = tone_amplitude(
                signals.time_s, signals.tip_m, metrics.drive_frequency_hz
            )
            if np.any(signals.speaker_n):
                force = tone_amplitude(signals.time_s, signals.speaker_n, metrics.drive_frequency_hz).value
                metrics.force_n = force
                try:
                    tones = segment_tone_amplitudes(signals.time_s, signals.tip_m, metrics.drive_frequency_hz)
                    metrics.tone_segments_db = [float(20 * np.log10(a / force)) for a in tones]
                except MetricsError as err:
                    metrics.notes["tone_segments_db"] = str(err)
        else:
            metrics.notes["tone_amplitude_m"] = "the session's parameters hold no speaker frequency_hz"
    elif signal in BROADBAND_SIGNALS:
        try:
            metrics.spectrum_averages = spectrum(signals.tip_m, dt)[2]
            for prefix, centre, (lo, hi) in (("first", f1, FIRST_BAND), ("second", f2, SECOND_BAND)):
                band = (lo * centre, hi * centre)
                power = band_power(signals.tip_m, dt, band)
                setattr(metrics, f"{prefix}_band_power_m2", power)
                if np.any(signals.speaker_n):
                    metrics.force_n = rms(signals.speaker_n)
                    per_force = segment_band_powers(signals.tip_m, dt, band) / metrics.force_n**2
                    setattr(
                        metrics, f"{prefix}_band_segments_db", [float(10 * np.log10(p)) for p in per_force]
                    )
                    try:
                        value, replicates = frf_peak_db(signals.speaker_n, signals.tip_m, dt, band)
                        metrics.frf_peaks_db.append(value)
                        metrics.frf_peak_replicates_db.append([float(r) for r in replicates])
                    except MetricsError as err:
                        metrics.notes["frf_peaks_db"] = str(err)
                if noise is not None and float(noise) > 0:
                    floor = noise_band_power(float(noise), dt, band)
                    setattr(metrics, f"{prefix}_band_snr", max(power.value - floor, 0.0) / floor)
                else:
                    metrics.notes[f"{prefix}_band_snr"] = "no laser noise in this session"
        except MetricsError as err:
            metrics.notes["band_power"] = str(err)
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
    reference itself keeps None. Attenuation is positive when quieter than open loop; the mode-2
    change is 10 log10(P2 / P2_open_loop), positive when the second mode got louder (spillover).
    Both are per unit of the recorded force and paired segment by segment
    (:func:`paired_response_db`); where the segments are missing, the ratio of the two
    estimates with their intervals in quadrature.
    """
    references = {
        (s.treatment, s.temperature_c, s.stack, s.signal): s
        for s in sessions
        if s.kind == "closed_loop" and s.law in ("off", "none")
    }
    for s in sessions:
        if s.kind not in ("closed_loop", "redesign") or s.law in ("off", "none"):
            continue
        ref = references.get((s.treatment, s.temperature_c, s.stack, s.signal))
        if ref is None:
            s.notes["attenuation_db"] = (
                "no open-loop session with the same treatment, temperature, stack and signal"
            )
            continue
        if s.signal == "sine":
            paired = paired_response_db(ref, s, "tone")
            if paired is not None:
                s.attenuation_db = paired
            elif s.tone_amplitude_m is not None and ref.tone_amplitude_m is not None:
                s.attenuation_db = amplitude_db(ref.tone_amplitude_m, s.tone_amplitude_m)
            else:
                s.notes["attenuation_db"] = "a tone amplitude is missing (this session's or open loop's)"
        elif s.first_band_power_m2 is not None and ref.first_band_power_m2 is not None:
            s.attenuation_db = paired_response_db(ref, s, "first_band") or power_db(
                ref.first_band_power_m2, s.first_band_power_m2
            )
            if s.second_band_power_m2 is not None and ref.second_band_power_m2 is not None:
                s.mode2_change_db = paired_response_db(s, ref, "second_band") or power_db(
                    s.second_band_power_m2, ref.second_band_power_m2
                )
            if len(s.frf_peaks_db) == 2 and len(ref.frf_peaks_db) == 2:
                s.peak_reduction_db = jackknife_difference(
                    ref.frf_peaks_db[0],
                    ref.frf_peak_replicates_db[0],
                    s.frf_peaks_db[0],
                    s.frf_peak_replicates_db[0],
                )
                s.mode2_peak_change_db = jackknife_difference(
                    s.frf_peaks_db[1],
                    s.frf_peak_replicates_db[1],
                    ref.frf_peaks_db[1],
                    ref.frf_peak_replicates_db[1],
                )
        else:
            s.notes["attenuation_db"] = "a band power is missing (this session's or open loop's)"


def paired_response_db(a: SessionMetrics, b: SessionMetrics, what: str) -> Interval | None:
    """``a``'s response per unit force minus ``b``'s, dB, paired segment by segment
    (:func:`acld_bringup.evidence.paired_db`): ``what`` is ``tone``, ``first_band`` or
    ``second_band``. None when a session has no such segments or their counts differ (records
    of different lengths are not the same disturbance)."""
    x = getattr(a, f"{what}_segments_db")
    y = getattr(b, f"{what}_segments_db")
    if len(x) < 3 or len(x) != len(y):
        return None
    return paired_db(x, y)
