"""Robustness to the viscoelastic core's temperature, the paper's eq 18, and control effort.

Small-gain test (eq 18). With the controller F = -K (paper convention, ``u2 = F y2``) and the
design plant G (voltage to tip, sampled), the loop stays stable for every stable perturbed
plant ``G + Delta_a`` with::

    |Delta_a(e^{jwT})| < 1 / |F (1 + G F)^-1|        for all w up to the Nyquist frequency,

which is eq 18 as printed: the bound on an *additive* perturbation in m/V. For a SISO loop it is
the same test as the multiplicative form the paper names, because ``Delta_a = Delta_m G``::

    |Delta_m| < 1 / |G F (1 + G F)^-1| = 1 / |T|.

This module reports the multiplicative form (dimensionless, the paper's Figure 13 axis):
``bound(w) = 1 / |T(e^{jwT})|`` and the actual ``|Delta_m(w)| = |G_T / G_20 - 1|`` between the
beam at temperature T and the 20 C design model. ``guaranteed`` means ``|Delta_m| < bound`` at
every frequency of the grid (sufficient, not necessary); ``stable`` is the eigenvalue test of
the sampled loop with the beam at T. Both plants are stable, as the small-gain theorem needs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from acld_controller.design import built_in_plant, cached_design, design_controller, loop_modes
from acld_controller.errors import DesignError
from acld_controller.hinf import HinfWeights
from acld_controller.loop import channel, close_loop, design_delay, sampled_design_plant
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    CONTROL_VOLTAGE,
    DESIGN_TEMPERATURE_C,
    LAWS,
    SAMPLE_PERIOD_S,
    STACKS,
)
from acld_core.linsys import Matrices, PlantModel, fast_response

#: Temperatures of the robustness matrix, C: the paper's span, 10 to 60 C, every 10 C (the
#: design temperature among them; acld_bringup.protocol's eq 18 grid is these without it).
TEMPERATURES_C = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)


def frequency_grid(plant: PlantModel, dt: float = SAMPLE_PERIOD_S, points: int = 800) -> np.ndarray:
    """Log grid from 0.1 Hz to just below Nyquist, refined around the plant's modes, Hz."""
    nyquist = 0.5 / dt
    grid = [np.logspace(-1, math.log10(0.999 * nyquist), points)]
    for mode in plant.modes():
        if mode.frequency_hz < nyquist and mode.damping_ratio < 0.5:
            width = max(mode.damping_ratio, 1e-3) * mode.frequency_hz
            grid.append(np.clip(mode.frequency_hz + width * np.linspace(-6, 6, 121), 0.1, 0.999 * nyquist))
    return np.unique(np.concatenate(grid))


def voltage_response(
    plant: PlantModel,
    frequency_hz: np.ndarray,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> np.ndarray:
    """Sampled response voltage -> tip at ``frequency_hz``, m/V, shape (frequencies,): ZOH with
    the voltage acting ``actuation_delay_s`` after each sample (default
    :func:`~acld_controller.loop.design_delay`)."""
    sampled = sampled_design_plant(plant, dt, actuation_delay_s)
    iv = channel(plant, CONTROL_VOLTAGE.name)
    response = fast_response(sampled.A, sampled.B[:, [iv]], sampled.C, sampled.D[:, [iv]], frequency_hz, dt)
    return response[0, 0]


def law_response(K: Matrices, frequency_hz: np.ndarray, dt: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """Discrete voltage law response at ``frequency_hz``, V/m, shape (frequencies,)."""
    return fast_response(*K, frequency_hz, dt)[0, 0]


def eq18_bound(G: np.ndarray, K: np.ndarray) -> dict[str, np.ndarray]:
    """Eq 18 from responses G (m/V) and K (V/m): additive and multiplicative bounds.

    Returns ``additive`` = 1 / |F (1 + G F)^-1| (m/V, eq 18 as printed, F = -K) and
    ``multiplicative`` = 1 / |T| with T = G F / (1 + G F).
    """
    F = -np.asarray(K)
    G = np.asarray(G)
    with np.errstate(divide="ignore"):
        additive = np.abs(1.0 + G * F) / np.abs(F)
        multiplicative = np.abs(1.0 + G * F) / np.abs(G * F)
    return {"additive": additive, "multiplicative": multiplicative}


_G0_MEMO: list = []


def _design_response(plant: PlantModel, f: np.ndarray, dt: float, delay: float | None = None) -> np.ndarray:
    """voltage_response of the design plant, remembered (it is the same for every temperature)."""
    for cached_plant, cached_f, cached_dt, response in _G0_MEMO:
        if (
            cached_plant is plant
            and cached_dt == (dt, delay)
            and cached_f.shape == f.shape
            and np.array_equal(cached_f, f)
        ):
            return response
    response = voltage_response(plant, f, dt, delay)
    _G0_MEMO.insert(0, (plant, f, (dt, delay), response))
    del _G0_MEMO[4:]
    return response


@dataclass(frozen=True)
class RobustnessCase:
    """One row of the robustness matrix."""

    treatment: str
    stack: str
    law: str
    temperature_c: float
    guaranteed: bool
    stable: bool
    margin: float
    open_loop_damping: float | None
    closed_loop_damping: float | None

    def as_dict(self) -> dict:
        return asdict(self)


def assess(
    design_plant: PlantModel,
    beam: PlantModel,
    K: Matrices,
    dt: float = SAMPLE_PERIOD_S,
    frequency_hz: np.ndarray | None = None,
    actuation_delay_s: float | None = None,
) -> dict:
    """Eq 18 against the actual uncertainty of ``beam`` w.r.t. ``design_plant``, and stability.

    Returns ``frequency_hz``, ``bound`` (1/|T|), ``uncertainty`` (|Delta_m|), ``additive_bound``
    (eq 18 as printed, m/V), ``margin`` (min of bound / uncertainty; > 1 guarantees),
    ``guaranteed`` and ``stable``.
    """
    f = frequency_grid(design_plant, dt) if frequency_hz is None else np.asarray(frequency_hz, dtype=float)
    delay = design_delay(design_plant, actuation_delay_s)
    G0 = _design_response(design_plant, f, dt, delay)
    GT = voltage_response(beam, f, dt, delay)
    Kf = law_response(K, f, dt)
    bounds = eq18_bound(G0, Kf)
    uncertainty = np.abs(GT / G0 - 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(uncertainty > 0, bounds["multiplicative"] / uncertainty, np.inf)
    margin = float(np.min(ratio))
    stable = close_loop(sampled_design_plant(beam, dt, delay), K).stable
    return {
        "frequency_hz": f,
        "bound": bounds["multiplicative"],
        "additive_bound": bounds["additive"],
        "uncertainty": uncertainty,
        "margin": margin,
        "guaranteed": bool(margin > 1.0),
        "stable": bool(stable),
    }


def robustness_matrix(
    treatments=ACTIVE_TREATMENTS,
    stacks=STACKS,
    laws=LAWS,
    temperatures_c=TEMPERATURES_C,
    design_temperature_c: float = DESIGN_TEMPERATURE_C,
    dt: float = SAMPLE_PERIOD_S,
    cache_dir=None,
    progress=None,
    actuation_delay_s: float | None = None,
) -> list[RobustnessCase]:
    """Design each law at ``design_temperature_c`` and test it on the beam at each temperature.

    ``progress`` (optional) is called with a short label before each case. Designs come from
    :func:`acld_controller.design.cached_design`.
    """
    rows = []
    for stack in stacks:
        for treatment in treatments:
            design_plant = built_in_plant(treatment, design_temperature_c, stack)
            f = frequency_grid(design_plant, dt)
            for law in laws:
                controller, _ = cached_design(design_plant, law, None, dt, cache_dir, actuation_delay_s)
                K = controller.matrices
                for temperature in temperatures_c:
                    if progress is not None:
                        progress(f"{stack}/{treatment}/{law}/{temperature:g} C")
                    beam = built_in_plant(treatment, temperature, stack)
                    result = assess(design_plant, beam, K, dt, f, actuation_delay_s)
                    open_modes, closed_modes = loop_modes(beam, K, dt, actuation_delay_s)
                    rows.append(
                        RobustnessCase(
                            treatment=treatment,
                            stack=stack,
                            law=law,
                            temperature_c=float(temperature),
                            guaranteed=result["guaranteed"],
                            stable=result["stable"],
                            margin=result["margin"],
                            open_loop_damping=open_modes[0].damping_ratio if open_modes else None,
                            closed_loop_damping=(
                                closed_modes[0].damping_ratio if closed_modes and closed_modes[0] else None
                            ),
                        )
                    )
    return rows


def impulse_effort(
    plant: PlantModel,
    K: Matrices,
    amplitude: float = 1e-3,
    duration_s: float = 2.0,
    dt=SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
):
    """Voltage (V) of the closed loop after a one-sample impulse of ``amplitude`` into the law.

    The impulse is added to the controller's input (the paper's 1 mV into the controller,
    Figure 18; here in the controller's input unit, m). Returns the voltage sequence, shape
    (samples,). The ACLD/AC-PCLD ratio does not depend on ``amplitude`` (linear loop).
    """
    if not (math.isfinite(amplitude) and amplitude != 0):
        raise DesignError(f"amplitude must be finite and nonzero, got {amplitude!r}")
    loop = close_loop(sampled_design_plant(plant, dt, actuation_delay_s), K)
    steps = round(duration_s / dt)
    x = np.zeros((loop.A.shape[0], 1))
    out = np.empty(steps)
    for k in range(steps):
        r = amplitude if k == 0 else 0.0
        out[k] = float((loop.C[1] @ x)[0] + loop.D[1, 1] * r)
        x = loop.A @ x + loop.B[:, [1]] * r
    return out


@dataclass(frozen=True)
class EffortComparison:
    """ACLD vs AC/PCLD H-infinity control effort at the same first-mode damping (Figure 18)."""

    damping_acld: float
    damping_acpcld: float
    authority_fraction_acpcld: float
    peak_voltage_acld_v: float
    peak_voltage_acpcld_v: float
    rms_voltage_acld_v: float
    rms_voltage_acpcld_v: float

    @property
    def peak_ratio(self) -> float:
        """Peak voltage ACLD / AC-PCLD (the paper reports about 1/2)."""
        return self.peak_voltage_acld_v / self.peak_voltage_acpcld_v

    @property
    def rms_ratio(self) -> float:
        return self.rms_voltage_acld_v / self.rms_voltage_acpcld_v

    def as_dict(self) -> dict:
        return {**asdict(self), "peak_ratio": self.peak_ratio, "rms_ratio": self.rms_ratio}


def matched_effort(
    stack: str = "paper",
    temperature_c: float = DESIGN_TEMPERATURE_C,
    impulse: float = 1e-3,
    rtol: float = 0.03,
    max_designs: int = 8,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> EffortComparison:
    """Design H-infinity for ACLD (default weights), then for AC/PCLD with the W1 gain fixed
    its authority fraction adjusted (bracket, then log-scale bisection; at most ``max_designs``
    designs, the closest kept) until its first-mode damping matches the ACLD's within
    ``rtol``; compare the voltages after an impulse of
    ``impulse`` (controller-input units, m) into each controller with the loop closed."""
    acld = built_in_plant("acld", temperature_c, stack)
    acpcld = built_in_plant("acpcld", temperature_c, stack)
    reference = design_controller(acld, "hinf", actuation_delay_s=actuation_delay_s)
    goal = reference.summary["closed_loop_modes"][0]["damping_ratio"]

    def damping(fraction: float):
        design = design_controller(
            acpcld,
            "hinf",
            hinf_weights=HinfWeights(authority_fraction=fraction),
            actuation_delay_s=actuation_delay_s,
        )
        return design, design.summary["closed_loop_modes"][0]["damping_ratio"]

    # The damping falls as the authority fraction grows (a larger design disturbance per volt),
    # not smoothly (the W1 selection changes regime): bracket, then bisect in log scale.
    fraction = 1.0
    design, zeta = damping(fraction)
    used = 1
    low = high = None  # fractions giving too much / too little damping
    best = (abs(zeta / goal - 1), fraction, design, zeta)
    while abs(zeta / goal - 1) > rtol and used < max_designs:
        if zeta > goal:
            low = fraction
        else:
            high = fraction
        if low is not None and high is not None:
            fraction = math.sqrt(low * high)
        else:
            fraction = fraction * 1.4 if zeta > goal else fraction / 1.4
        design, zeta = damping(fraction)
        used += 1
        if abs(zeta / goal - 1) < best[0]:
            best = (abs(zeta / goal - 1), fraction, design, zeta)
    _, fraction, design, zeta = best
    v_acld = impulse_effort(
        acld, reference.controller.matrices, impulse, dt=dt, actuation_delay_s=actuation_delay_s
    )
    v_acpcld = impulse_effort(
        acpcld, design.controller.matrices, impulse, dt=dt, actuation_delay_s=actuation_delay_s
    )
    return EffortComparison(
        damping_acld=goal,
        damping_acpcld=zeta,
        authority_fraction_acpcld=fraction,
        peak_voltage_acld_v=float(np.max(np.abs(v_acld))),
        peak_voltage_acpcld_v=float(np.max(np.abs(v_acpcld))),
        rms_voltage_acld_v=float(np.sqrt(np.mean(v_acld**2))),
        rms_voltage_acpcld_v=float(np.sqrt(np.mean(v_acpcld**2))),
    )
