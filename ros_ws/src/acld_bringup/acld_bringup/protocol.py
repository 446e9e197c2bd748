"""What the experiment computes on the twin's model rather than from bags (no rclpy here).

For one stack and treatment, from the controller files the experiment designed at 20 C:

* the twin's own modes of every session's loop (:func:`twin_loop_modes`): the truth the report
  shows next to the modes identified from each bag;
* Figure 13, eq 18 over 10-60 C (:func:`robustness_rows`): for each law the margin
  ``min over frequency of (1 / |T|) / |Delta_m|`` of
  :mod:`acld_controller.robustness` (> 1: stability guaranteed) and the eigenvalue test of the
  sampled loop on the beam at each temperature;
* the disturbance each closed-loop session is driven with (:func:`choose_amplitudes`): the
  speaker's white-noise standard deviation and sine amplitude of a stack, treatment and
  temperature, chosen from the twin so that the predicted RMS actuator voltage of every loop
  of the comparison stays under :data:`VOLTAGE_BUDGET_FRACTION` of the limit (the loops stay
  linear by design; :func:`clipped_fraction_ok` is the check a recorded session must pass);
* the length of the spillover claim's sessions (:func:`spillover_white_length` of
  :func:`mode2_change_prediction`): long enough that the paired mode-2 change of each judged
  loop is predicted to clear the claim's +1 dB gate;
* the conclusion's stability-constrained PD (:func:`stability_constrained_pd`): the PD at the
  H-infinity design's damping with both gains scaled down (bisection on the scale) until the
  loop is stable on the beam at every temperature of 10-60 C; its 20 C first-mode damping.
  Where no stable PD reaches the H-infinity damping at 20 C (the design refuses ``pd_eq``),
  the scaling starts from the highest-damping stable PD of the rule instead
  (:func:`reachable_pd`), and the result says so (``start``).

:func:`model_evidence` does all three and is what the experiment's ``model`` step writes to
``RESULTS/model/STACK-TREATMENT.json``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup.evidence import paired_db, segment_band_powers
from acld_bringup.labels import PD_EQUAL
from acld_controller import loop
from acld_controller.controller_file import read_controller
from acld_controller.design import built_in_plant, loop_modes, structural_modes
from acld_controller.loop import close_loop
from acld_controller.pd import PdOptions, UnreachableDampingError, design_pd
from acld_controller.robustness import TEMPERATURES_C as MATRIX_TEMPERATURES_C
from acld_controller.robustness import eq18_bound, frequency_grid, law_response, voltage_response
from acld_core.contract import (
    ACTUATION_DELAY_S,
    DESIGN_TEMPERATURE_C,
    LAWS,
    SAMPLE_PERIOD_S,
)
from acld_core.linsys import fast_response
from acld_plant.waveforms import SpeakerSignal, white_noise_taps

#: Temperatures of eq 18 and of the stability constraint, C: the robustness matrix's (the
#: paper's 10-60 C) without the design point, where the uncertainty is zero and every designed
#: loop is stable by construction.
ROBUSTNESS_TEMPERATURES_C = tuple(t for t in MATRIX_TEMPERATURES_C if t != DESIGN_TEMPERATURE_C)
#: Points of the log frequency grid of eq 18 (refined around the modes).
GRID_POINTS = 300
#: Bisection steps on the PD gain scale.
BISECTION_STEPS = 10


@functools.lru_cache(maxsize=16)
def _plant(treatment: str, temperature_c: float, stack: str):
    """The built-in beam model (the designs' own), built once per process."""
    return built_in_plant(treatment, temperature_c, stack)


@functools.lru_cache(maxsize=16)
def _sampled(treatment: str, temperature_c: float, stack: str):
    """The beam at ``temperature_c`` as a 200 Hz law meets it, built once: the designer's own
    sampled plant (``acld_controller.loop.sampled_design_plant``: zero-order hold with its
    actuation delay)."""
    return loop.sampled_design_plant(_plant(treatment, temperature_c, stack), SAMPLE_PERIOD_S)


def scaled_law(K: Sequence[np.ndarray], scale: float) -> tuple[np.ndarray, ...]:
    """The law ``K = (A, B, C, D)`` with its output scaled by ``scale`` (all gains times scale)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in K)
    return A, B, scale * C, scale * D


def twin_loop_modes(
    stack: str, treatment: str, temperature_c: float, K: Sequence[np.ndarray] | None
) -> list[tuple[float, float] | None]:
    """Modes 1 and 2 (frequency Hz, damping) of the twin's loop: the beam at ``temperature_c``
    with the law ``K`` (None: open loop), sampled at 200 Hz; None where a mode has no
    closed-loop counterpart."""
    beam = _plant(treatment, temperature_c, stack)
    if K is None:
        modes: list[Any] = structural_modes(beam)[:2]
    else:
        modes = loop_modes(beam, tuple(np.asarray(m, dtype=float) for m in K))[1][:2]
    return [None if m is None else (float(m.frequency_hz), float(m.damping_ratio)) for m in modes]


#: A closed-loop pole belongs to an open-loop mode when its frequency is within this range of
#: the mode's (x the open-loop frequency).
POLE_WINDOW = (0.6, 1.6)
#: Poles with a smaller share of a mode's response are left out of its list.
MIN_POLE_SHARE = 0.01


def loop_pole_shares(
    stack: str,
    treatment: str,
    temperature_c: float,
    K: Sequence[np.ndarray] | None,
    actuation_delay_s: float = ACTUATION_DELAY_S,
    dt: float = SAMPLE_PERIOD_S,
) -> list[list[dict[str, float]]]:
    """The twin's closed-loop poles near open-loop modes 1 and 2, each with its share of the
    speaker -> tip response (``[[{frequency_hz, damping_ratio, share}, ...], [...]]``, the
    shares of one mode summing to 1, largest first).

    A loop can split one mode into two poles (the H-infinity loops put two near mode 1): one
    damping ratio then says little, the shares say which pole carries the response. A pole's
    share is its part of the impulse response's energy, ``2 |r|^2 / (1 - |z|^2)`` for the pole
    ``z`` with residue ``r`` of the sampled loop (conjugate pairs counted once, cross terms
    left out), among the poles within :data:`POLE_WINDOW` x the open-loop mode's frequency;
    poles under :data:`MIN_POLE_SHARE` are not listed.
    """
    beam = _plant(treatment, temperature_c, stack)
    sampled = loop.sampled_design_plant(beam, dt, actuation_delay_s)
    if K is None:
        A, B, C = sampled.A, sampled.B[:, [sampled.inputs.index("speaker_force")]], sampled.C
    else:
        closed = close_loop(sampled, tuple(np.asarray(m, dtype=float) for m in K))
        A, B, C = closed.A, closed.B[:, [0]], closed.C[[0]]
    z, V = np.linalg.eig(A)
    residue = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):  # the delay's pole at z = 0
        s_poles = np.log(z.astype(complex)) / dt
    out = []
    for mode in structural_modes(beam)[:2]:
        lo, hi = POLE_WINDOW[0] * mode.frequency_hz, POLE_WINDOW[1] * mode.frequency_hz
        near = [
            i
            for i in range(z.size)
            if z[i].imag > 0 and abs(z[i]) < 1 and lo <= abs(s_poles[i]) / (2 * math.pi) <= hi
        ]
        energy = {i: 2 * abs(residue[i]) ** 2 / (1 - abs(z[i]) ** 2) for i in near}
        total = sum(energy.values())
        poles = [
            {
                "frequency_hz": float(abs(s_poles[i]) / (2 * math.pi)),
                "damping_ratio": float(-s_poles[i].real / abs(s_poles[i])),
                "share": float(energy[i] / total) if total > 0 else float("nan"),
            }
            for i in near
        ]
        out.append(sorted((p for p in poles if p["share"] >= MIN_POLE_SHARE), key=lambda p: -p["share"]))
    return out


def robustness_rows(
    stack: str,
    treatment: str,
    laws: Mapping[str, Sequence[np.ndarray]],
    temperatures_c: Sequence[float] = ROBUSTNESS_TEMPERATURES_C,
) -> dict[str, list[tuple[float, float, bool]]]:
    """``{law: [(temperature C, eq 18 margin, stable), ...]}`` of each law designed at 20 C."""
    design = _plant(treatment, DESIGN_TEMPERATURE_C, stack)
    f = frequency_grid(design, SAMPLE_PERIOD_S, GRID_POINTS)
    g0 = voltage_response(design, f)
    responses = {
        law: law_response(tuple(np.asarray(m, dtype=float) for m in K), f) for law, K in laws.items()
    }
    bounds = {law: eq18_bound(g0, kf)["multiplicative"] for law, kf in responses.items()}
    rows: dict[str, list[tuple[float, float, bool]]] = {law: [] for law in laws}
    for temperature in temperatures_c:
        beam = _plant(treatment, temperature, stack)
        uncertainty = np.abs(voltage_response(beam, f) / g0 - 1.0)
        sampled = _sampled(treatment, temperature, stack)
        for law, K in laws.items():
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(uncertainty > 0, bounds[law] / uncertainty, np.inf)
            margin = float(np.min(ratio))
            stable = bool(close_loop(sampled, tuple(np.asarray(m, dtype=float) for m in K)).stable)
            rows[law].append((float(temperature), margin if math.isfinite(margin) else 1e300, stable))
    return rows


def stability_constrained_pd(
    stack: str,
    treatment: str,
    K: Sequence[np.ndarray],
    hinf_damping: float,
    temperatures_c: Sequence[float] = ROBUSTNESS_TEMPERATURES_C,
) -> dict[str, Any]:
    """The PD ``K`` (designed to the H-infinity damping) scaled down until stable at every
    temperature; ``{scale, bounded, damping_20c, open_loop_damping, hinf_damping, unstable_at}``.

    ``bounded`` is False when ``K`` itself is stable at every temperature (the constraint does
    not bind: the scale stays 1).
    """
    sampled = {t: _sampled(treatment, t, stack) for t in temperatures_c}

    def unstable(scale: float) -> list[float]:
        return [t for t, plant in sampled.items() if not close_loop(plant, scaled_law(K, scale)).stable]

    first = unstable(1.0)
    low, high = 0.0, 1.0
    if first:
        for _ in range(BISECTION_STEPS):
            middle = 0.5 * (low + high)
            if unstable(middle):
                high = middle
            else:
                low = middle
        scale = low
    else:
        scale = 1.0
    beam = _plant(treatment, DESIGN_TEMPERATURE_C, stack)
    open_loop = structural_modes(beam)[0].damping_ratio
    closed = loop_modes(beam, scaled_law(K, scale))[1][0] if scale > 0 else None
    if scale > 0 and closed is None:
        return {
            "error": f"the PD at {scale:.3g} x its gains has no first-mode counterpart at 20 C",
            "scale": scale,
            "open_loop_damping": float(open_loop),
            "hinf_damping": float(hinf_damping),
        }
    return {
        "scale": scale,
        "bounded": bool(first),
        "unstable_at": first,
        # scale 0: no PD gain is stable at every temperature, so what remains is open loop.
        "damping_20c": float(closed.damping_ratio) if closed is not None else float(open_loop),
        "open_loop_damping": float(open_loop),
        "hinf_damping": float(hinf_damping),
    }


def reachable_pd(stack: str, treatment: str, damping_target: float) -> dict[str, Any] | None:
    """The highest-damping stable PD of the rule on the 20 C beam when ``damping_target`` is out
    of its reach: ``{controller: (A, B, C, D), reach: PdReach.as_dict()}``; None when a PD
    reaches the target (the equal-damping PD then exists and is the experiment's ``pd_eq``)."""
    try:
        design_pd(_plant(treatment, DESIGN_TEMPERATURE_C, stack), PdOptions(damping_target=damping_target))
    except UnreachableDampingError as err:
        reach = {k: v if math.isfinite(v) else None for k, v in err.reach.as_dict().items()}
        return {"controller": err.best.controller, "reach": reach}
    return None


def model_evidence(
    stack: str,
    treatment: str,
    controller_files: Mapping[str, str | Path],
    session_temperatures_c: Sequence[float],
    actuation_delay_s: float = ACTUATION_DELAY_S,
) -> dict[str, Any]:
    """Everything above for one stack and treatment, as plain JSON.

    Parameters
    ----------
    controller_files : dict
        ``{law label: controller file}`` (``hinf``, ``pd``, ``pd_eq``, ...); without ``pd_eq``
        (its design refused: no stable PD reaches the H-infinity damping), the
        stability-constrained PD starts from :func:`reachable_pd`.
    session_temperatures_c : sequence of float
        Temperatures of the sessions whose twin loop modes are wanted, C.
    actuation_delay_s : float
        The sessions' actuation delay, s (the twin's loop poles, :func:`loop_pole_shares`).
    """
    laws = {law: read_controller(path) for law, path in controller_files.items()}
    matrices = {law: c.matrices for law, c in laws.items()}
    out: dict[str, Any] = {
        "stack": stack,
        "treatment": treatment,
        "twin_loop_modes": {},
        "twin_loop_poles": {},
    }
    for temperature in session_temperatures_c:
        out["twin_loop_modes"][f"{temperature:g}"] = {
            law: twin_loop_modes(stack, treatment, temperature, matrices.get(law))
            for law in ("off", *matrices)
        }
        out["twin_loop_poles"][f"{temperature:g}"] = {
            law: loop_pole_shares(stack, treatment, temperature, matrices.get(law), actuation_delay_s)
            for law in ("off", *matrices)
        }
    out["robustness"] = {
        law: [list(row) for row in rows]
        for law, rows in robustness_rows(
            stack, treatment, {law: K for law, K in matrices.items() if law in (*LAWS, PD_EQUAL)}
        ).items()
    }
    if "hinf" in laws:
        hinf_modes = laws["hinf"].meta.get("design", {}).get("closed_loop_modes") or [None]
        hinf_damping = hinf_modes[0]["damping_ratio"] if hinf_modes[0] else float("nan")
        if PD_EQUAL in matrices:
            out["constrained_pd"] = {
                **stability_constrained_pd(stack, treatment, matrices[PD_EQUAL], hinf_damping),
                "start": "equal_damping",
            }
        elif 0 < hinf_damping < 1:
            best = reachable_pd(stack, treatment, hinf_damping)
            if best is not None:
                out["constrained_pd"] = {
                    **stability_constrained_pd(stack, treatment, best["controller"], hinf_damping),
                    "start": "reachable_maximum",
                    "reachable": best["reach"],
                }
    return out


# --------------------------------------------------------------------------------------------
# The disturbance of the closed-loop sessions, chosen so that no loop saturates

#: The predicted RMS actuator voltage of every window of a closed-loop session stays under
#: this fraction of the voltage limit: a Gaussian voltage then reaches the limit at 4 standard
#: deviations (6e-5 of its samples), a sine's peak at 0.35 x the limit.
VOLTAGE_BUDGET_FRACTION = 0.25
#: Largest fraction of a session's voltage samples at the limit for its loop to count as the
#: linear loop a claim is about; above it the session is run again with the speaker's
#: amplitudes times :data:`RERUN_AMPLITUDE_FACTOR` (at most :data:`RERUN_ATTEMPTS` more times).
CLIPPED_FRACTION_TOLERANCE = 1e-3
RERUN_AMPLITUDE_FACTOR = 0.5
RERUN_ATTEMPTS = 2
#: The speaker's amplitudes are at most this multiple of the nominal ones (a larger force
#: raises the signal-to-noise ratio of a band over the laser noise, the open loop's included).
MAX_AMPLITUDE_FACTOR = 4.0
#: Derivative filter corner of every PD of the experiment, x the PD's target (first) mode: at
#: the rule's default (10 x) the laser noise through the derivative alone drives the
#: equal-damping PD's voltage to a large part of the limit, and on the stiff stack the 82 Hz
#: mode goes unstable before the H-infinity damping is reached.
PD_FILTER_RATIO = 3.0


@dataclass(frozen=True)
class VoltageGains:
    """How much RMS actuator voltage a loop puts out per unit of each disturbance (sampled
    loop at 200 Hz with the actuation delay, from the twin's model).

    Attributes
    ----------
    white_v_per_n : float
        RMS voltage per N standard deviation of the speaker's band-limited white force, V/N.
    sine_v_per_n : float
        RMS voltage per N peak of the speaker's sine at the drive frequency, V/N.
    noise_v_per_m : float
        RMS voltage per m standard deviation of the white laser noise (per sample), V/m.
    """

    white_v_per_n: float
    sine_v_per_n: float
    noise_v_per_m: float


def _impulse_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, samples: int) -> np.ndarray:
    """Impulse response of a discrete SISO system, shape (samples,)."""
    out = np.empty(samples)
    out[0] = float(D[0, 0])
    x = B[:, 0].copy()
    for k in range(1, samples):
        out[k] = float(C[0] @ x)
        x = A @ x
    return out


def voltage_gains(
    stack: str,
    treatment: str,
    temperature_c: float,
    K: Sequence[np.ndarray],
    drive_hz: float,
    white_band_hz: tuple[float, float],
    actuation_delay_s: float = ACTUATION_DELAY_S,
    dt: float = SAMPLE_PERIOD_S,
) -> VoltageGains:
    """:class:`VoltageGains` of the twin's beam at ``temperature_c`` (C) with the law ``K``.

    The loop is :func:`acld_controller.loop.close_loop` of the sampled beam (its inputs: the
    speaker force and the laser reading's additive noise, its second output the voltage). The
    white force is the speaker's own band filter (:func:`acld_plant.waveforms.white_noise_taps`
    of ``white_band_hz``, Hz) on unit white samples; its voltage variance is the sum of squares
    of the filtered impulse response, over 60 s (the slowest loop mode has decayed by then).
    """
    sampled = loop.sampled_design_plant(_plant(treatment, temperature_c, stack), dt, actuation_delay_s)
    closed = close_loop(sampled, tuple(np.asarray(m, dtype=float) for m in K))
    if not closed.stable:
        raise ValueError(f"the loop of {stack} {treatment} at {temperature_c:g} C is unstable")
    samples = round(60.0 / dt)
    A, B, C, D = closed.A, closed.B, closed.C, closed.D
    speaker = _impulse_response(A, B[:, [0]], C[[1]], D[[1]][:, [0]], samples)
    noise = _impulse_response(A, B[:, [1]], C[[1]], D[[1]][:, [1]], samples)
    taps = white_noise_taps(
        SpeakerSignal(kind="white", white_low_hz=white_band_hz[0], white_high_hz=white_band_hz[1])
    )
    white = np.convolve(speaker, taps)
    sine = abs(fast_response(A, B[:, [0]], C[[1]], D[[1]][:, [0]], np.array([drive_hz]), dt)[0, 0, 0])
    return VoltageGains(
        white_v_per_n=float(np.sqrt(np.sum(white**2))),
        sine_v_per_n=float(sine / math.sqrt(2.0)),
        noise_v_per_m=float(np.sqrt(np.sum(noise**2))),
    )


@dataclass(frozen=True)
class Amplitudes:
    """The speaker's disturbance of one stack, treatment and temperature, the same for every
    law (so that the loops are compared on the same force), and what it predicts.

    Attributes
    ----------
    white_n, sine_n : float
        White force standard deviation and sine peak, N.
    predicted_v : dict
        ``{law: {"white": RMS V, "sine": RMS V}}`` predicted for each window of each loop.
    budget_v : float
        The RMS voltage every window is kept under, V.
    binding : dict
        ``{"white": law, "sine": law}``: the loop that sets each amplitude ("" when the cap
        :data:`MAX_AMPLITUDE_FACTOR` does).
    noise_limited : list of str
        Laws whose laser noise alone exceeds the budget (no amplitude keeps them under it).
    """

    white_n: float
    sine_n: float
    predicted_v: dict[str, dict[str, float]]
    budget_v: float
    binding: dict[str, str]
    noise_limited: list[str]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def predicted_rms_v(gains: VoltageGains, white_n: float, sine_n: float, noise_m: float) -> dict[str, float]:
    """Predicted RMS voltage (V) of the white and the sine window of a loop: the speaker's and
    the laser noise's contributions add in power (independent signals)."""
    noise = (gains.noise_v_per_m * noise_m) ** 2
    return {
        "white": math.sqrt((gains.white_v_per_n * white_n) ** 2 + noise),
        "sine": math.sqrt((gains.sine_v_per_n * sine_n) ** 2 + noise),
    }


def choose_amplitudes(
    gains: Mapping[str, VoltageGains],
    noise_m: float,
    limit_v: float,
    nominal_white_n: float,
    nominal_sine_n: float,
    fraction: float = VOLTAGE_BUDGET_FRACTION,
    max_factor: float = MAX_AMPLITUDE_FACTOR,
) -> Amplitudes:
    """The largest speaker amplitudes (up to ``max_factor`` x the nominal ones) for which the
    predicted RMS voltage of every loop in ``gains`` (``{law: VoltageGains}``) stays under
    ``fraction`` x ``limit_v`` (V) with the laser noise ``noise_m`` (m per sample).

    A loop whose laser noise alone exceeds the budget cannot be kept under it by the force: it
    is listed in ``noise_limited`` and the amplitude is set by the other loops.
    """
    if not (0 < fraction <= 1 and limit_v > 0 and nominal_white_n > 0 and nominal_sine_n > 0):
        raise ValueError("fraction must be in (0, 1], the limit and the nominal amplitudes positive")
    budget = fraction * limit_v
    chosen = {"white": max_factor * nominal_white_n, "sine": max_factor * nominal_sine_n}
    binding = {"white": "", "sine": ""}
    noise_limited = []
    for law, g in gains.items():
        room = budget**2 - (g.noise_v_per_m * noise_m) ** 2
        if room <= 0:
            noise_limited.append(law)
            continue
        for window, per_n in (("white", g.white_v_per_n), ("sine", g.sine_v_per_n)):
            if per_n > 0 and math.sqrt(room) / per_n < chosen[window]:
                chosen[window] = math.sqrt(room) / per_n
                binding[window] = law
    predicted = {
        law: predicted_rms_v(g, chosen["white"], chosen["sine"], noise_m) for law, g in gains.items()
    }
    return Amplitudes(chosen["white"], chosen["sine"], predicted, budget, binding, noise_limited)


def clipped_fraction_ok(clipped: int, samples: int, tolerance: float = CLIPPED_FRACTION_TOLERANCE) -> bool:
    """Whether a session with ``clipped`` of ``samples`` voltage samples at the limit passes."""
    return samples > 0 and clipped / samples <= tolerance


# --------------------------------------------------------------------------------------------
# The spillover claim's record length, chosen so that its evidence can decide it

#: The sessions of the spillover claim (ACLD, 20 C, white) are made long enough that the
#: model's predicted 95 % half-width of each judged loop's paired mode-2 band change is at most
#: this fraction of the loop's predicted distance from the claim's +1 dB gate
#: (``acld_bringup.evidence.MATERIAL_DB``).
SPILLOVER_HALF_WIDTH_FRACTION = 0.5
#: ... but at most this many times the plan's 20 C white window (where it binds, the physics
#: sits so near the gate that the length to decide it is out of the protocol's reach).
MAX_WHITE_FACTOR = 4.0
#: Seeded records the predicted half-width is the RMS over.
PREDICTION_SEEDS = 3
#: The mode-2 band of the report, x the twin's f2 (``acld_bringup.metrics.SECOND_BAND``).
MODE2_BAND = (0.85, 1.15)


def _simulate(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Output of a discrete single-output system for inputs ``u`` (inputs, samples), shape (samples,)."""
    x = np.zeros(A.shape[0])
    out = np.empty(u.shape[1])
    for k in range(u.shape[1]):
        out[k] = float(C[0] @ x + D[0] @ u[:, k])
        x = A @ x + B @ u[:, k]
    return out


def mode2_change_prediction(
    stack: str,
    treatment: str,
    temperature_c: float,
    K: Sequence[np.ndarray],
    white_band_hz: tuple[float, float],
    white_n: float,
    noise_m: float,
    seconds: float,
    actuation_delay_s: float = ACTUATION_DELAY_S,
    dt: float = SAMPLE_PERIOD_S,
    seeds: int = PREDICTION_SEEDS,
) -> dict[str, float]:
    """The twin's mode-2 band change of the loop ``K`` against open loop (dB, positive = louder)
    and the 95 % half-width the report's paired estimate has at ``seconds`` of white record.

    ``change_db`` is exact: the band power of the laser reading (the force through the loop,
    the laser noise through ``1 + T_noise``) over the open loop's (the force through the beam,
    plus the noise), from the frequency responses over the band :data:`MODE2_BAND` x f2.
    ``half_width_db`` is the RMS over ``seeds`` seeded records of the twin's sampled loops, fed
    the same force and noise, of :func:`acld_bringup.evidence.paired_db`'s half-width on
    :func:`acld_bringup.evidence.segment_band_powers` (what the report computes from the bags).
    """
    beam = _plant(treatment, temperature_c, stack)
    f2 = structural_modes(beam)[1].frequency_hz
    band = (MODE2_BAND[0] * f2, MODE2_BAND[1] * f2)
    sampled = loop.sampled_design_plant(beam, dt, actuation_delay_s)
    closed = close_loop(sampled, tuple(np.asarray(m, dtype=float) for m in K))
    if not closed.stable:
        raise ValueError(f"the loop of {stack} {treatment} at {temperature_c:g} C is unstable")
    i = sampled.inputs.index("speaker_force")
    taps = white_noise_taps(
        SpeakerSignal(kind="white", white_low_hz=white_band_hz[0], white_high_hz=white_band_hz[1])
    )
    f = np.linspace(band[0], band[1], 2000)
    h_taps = np.abs(np.exp(-2j * math.pi * np.outer(f, np.arange(taps.size)) * dt) @ taps) ** 2
    g = fast_response(sampled.A, sampled.B[:, [i]], sampled.C[[0]], sampled.D[[0]][:, [i]], f, dt)[0, 0]
    t = fast_response(closed.A, closed.B, closed.C[[0]], closed.D[[0]], f, dt)[0]
    force, noise = white_n**2, noise_m**2
    open_power = np.sum(np.abs(g) ** 2 * h_taps * force + noise)
    closed_power = np.sum(np.abs(t[0]) ** 2 * h_taps * force + np.abs(1 + t[1]) ** 2 * noise)
    change = float(10 * math.log10(closed_power / open_power))
    n, warm = round(seconds / dt), round(5.0 / dt)
    widths = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        w = (
            white_n
            * np.convolve(rng.normal(size=n + warm + taps.size), taps)[taps.size : taps.size + n + warm]
        )
        r = noise_m * rng.normal(size=n + warm)
        ol = _simulate(sampled.A, sampled.B[:, [i]], sampled.C[[0]], sampled.D[[0]][:, [i]], w[None, :])
        cl = _simulate(closed.A, closed.B, closed.C[[0]], closed.D[[0]], np.vstack([w, r]))
        a = segment_band_powers(cl[warm:] + r[warm:], dt, band)
        b = segment_band_powers(ol[warm:] + r[warm:], dt, band)
        widths.append(paired_db(10 * np.log10(a), 10 * np.log10(b)).half_width)
    return {"change_db": change, "half_width_db": float(np.sqrt(np.mean(np.square(widths))))}


#: The lengths tried, x the plan's 20 C white window, shortest first (the last is the cap).
WHITE_FACTORS = (1.0, 1.5, 2.0, 3.0, MAX_WHITE_FACTOR)


def spillover_white_length(
    predict: Callable[[str, float], Mapping[str, float]],
    laws: Sequence[str],
    nominal_s: float,
    gate_db: float,
    fraction: float = SPILLOVER_HALF_WIDTH_FRACTION,
    factors: Sequence[float] = WHITE_FACTORS,
) -> dict[str, Any]:
    """The shortest white window (of ``factors`` x ``nominal_s``, s) at which every loop's
    predicted paired half-width is at most ``fraction`` x its predicted distance from
    ``gate_db``: ``{white_s, factor, binding, capped, predictions}``.

    ``predict(law, seconds)`` gives ``{change_db, half_width_db}`` (e.g.
    :func:`mode2_change_prediction`). The half-width does not fall as 1 / sqrt(length) by
    itself (the report's segments are 8 up to 41 s, longer rather than more), so each length
    is predicted, not extrapolated. ``capped``: even the longest does not meet the rule (the
    physics sits near the gate); ``binding``: the loop that set the length.
    """
    if not (0 < fraction <= 1 and factors and nominal_s > 0):
        raise ValueError("fraction must be in (0, 1], factors non-empty and nominal_s positive")
    pending = list(laws)
    predictions: dict[str, Mapping[str, float]] = {}
    binding = ""
    factor = float(factors[0])
    for factor in (float(f) for f in factors):
        still = []
        for law in pending:
            p = predict(law, nominal_s * factor)
            predictions[law] = {**p, "seconds": nominal_s * factor}
            if p["half_width_db"] > fraction * abs(p["change_db"] - gate_db):
                still.append(law)
        if factor > factors[0] and pending:
            binding = pending[0] if len(pending) == 1 else ", ".join(pending)
        pending = still
        if not pending:
            break
    return {
        "white_s": round(nominal_s * factor, 3),
        "factor": factor,
        "binding": binding,
        "capped": bool(pending),
        "predictions": predictions,
    }
