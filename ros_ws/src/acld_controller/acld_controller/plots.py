"""Figures of the design (the paper's Figures 10 to 13), for the design command and the report.

Each function takes already computed designs and plants and returns a matplotlib
``Figure`` (no pyplot, so no display is needed); :func:`save_design_figures` writes them all.
Frequencies in Hz, magnitudes in dB of SI units (m, V, N).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from acld_controller.hinf import HinfDesign, weight_responses
from acld_controller.loop import channel, close_loop, sampled_design_plant
from acld_controller.pd import PdDesign
from acld_controller.robustness import assess, frequency_grid, law_response
from acld_core.contract import SAMPLE_PERIOD_S, SPEAKER_FORCE
from acld_core.linsys import Matrices, PlantModel, frequency_response


def _db(values) -> np.ndarray:
    return 20.0 * np.log10(np.maximum(np.abs(values), 1e-300))


def _grid(dt: float) -> np.ndarray:
    return np.logspace(-1, math.log10(0.499 / dt), 800)


def figure_weights(hinf: HinfDesign) -> Figure:
    """Figure 10: inverse weights, |W1^-1| (noise units) and |W2^-1| (V per unit disturbance)."""
    f = np.logspace(-1, 3, 600)
    w = hinf.weights
    curves = weight_responses(w, hinf.prewarp_hz, w.w1_gain, f)
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    ax.semilogx(f, _db(curves["w1_inverse"]), label=r"$W_1^{-1}$ (sensitivity, noise units)")
    ax.semilogx(f, _db(curves["w2_inverse"]), label=r"$W_2^{-1}$ (control, V)")
    ax.axvline(hinf.prewarp_hz, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("frequency (Hz, w-plane)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"Weighting functions (W1 gain {w.w1_gain:.3g}, gamma {hinf.gamma:.3f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def figure_controllers(laws: dict[str, Matrices], dt: float = SAMPLE_PERIOD_S) -> Figure:
    """Figure 11: magnitude (and phase) of the realized discrete laws, V/m."""
    f = _grid(dt)
    fig = Figure(figsize=(7, 6))
    ax, ax_phase = fig.subplots(2, 1, sharex=True)
    for name, K in laws.items():
        response = law_response(K, f, dt)
        ax.semilogx(f, _db(response), label=name)
        ax_phase.semilogx(f, np.degrees(np.unwrap(np.angle(response))), label=name)
    ax.set_ylabel("|K| (dB re 1 V/m)")
    ax_phase.set_ylabel("phase (deg)")
    ax_phase.set_xlabel("frequency (Hz)")
    ax.set_title("H-infinity and PD controllers (tip displacement to voltage)")
    for a in (ax, ax_phase):
        a.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def figure_damping(
    plant: PlantModel,
    laws: dict[str, Matrices],
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> Figure:
    """Figure 12: speaker-to-tip response, open loop and closed loop, frequency and time domain
    (the sampled loop, the voltage acting ``actuation_delay_s`` after each sample)."""
    f = _grid(dt)
    sampled = sampled_design_plant(plant, dt, actuation_delay_s)
    i_d = channel(plant, SPEAKER_FORCE.name)
    open_response = frequency_response(sampled.A, sampled.B[:, [i_d]], sampled.C, sampled.D[:, [i_d]], f, dt)[
        0, 0
    ]
    fig = Figure(figsize=(7, 7))
    ax_f, ax_t = fig.subplots(2, 1)
    ax_f.semilogx(f, _db(open_response), color="k", label="open loop")
    steps = int(2.0 / dt)
    t = np.arange(steps) * dt
    ax_t.plot(t, _impulse(sampled, None, steps), color="k", lw=0.8, label="open loop")
    for name, K in laws.items():
        loop = close_loop(sampled, K)
        ax_f.semilogx(f, _db(loop.frequency_response(f)[0, 0]), label=name)
        ax_t.plot(t, _impulse(sampled, K, steps), lw=0.8, label=name)
    ax_f.set_xlabel("frequency (Hz)")
    ax_f.set_ylabel("tip / speaker (dB re 1 m/N)")
    ax_f.set_title("Damping: speaker force to tip displacement (sampled loop)")
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("tip displacement (m) per N s")
    for a in (ax_f, ax_t):
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    return fig


def _impulse(sampled: PlantModel, K: Matrices | None, steps: int) -> np.ndarray:
    """Tip response to a speaker impulse of 1 N s (one sample of 1/dt N), m."""
    if K is None:
        A, B, C, D = sampled.A, sampled.B[:, [channel(sampled, SPEAKER_FORCE.name)]], sampled.C, None
    else:
        loop = close_loop(sampled, K)
        A, B, C, D = loop.A, loop.B[:, [0]], loop.C[[0]], None
    del D
    x = B / sampled.dt
    out = np.empty(steps)
    out[0] = 0.0
    for k in range(1, steps):
        out[k] = float((C @ x)[0, 0])
        x = A @ x
    return out


#: Below this largest |Delta_m| a beam is the design plant itself (round-off, not uncertainty).
DESIGN_POINT_UNCERTAINTY = 1e-9


def figure_uncertainty(
    design_plant: PlantModel,
    laws: dict[str, Matrices],
    beams: dict[str, PlantModel] | None = None,
    dt: float = SAMPLE_PERIOD_S,
) -> Figure:
    """Figure 13: eq 18 bound 1/|T| for each law and the actual |Delta_m| of each beam.

    A beam equal to the design plant (the design temperature) has no uncertainty: it gets a
    legend entry saying so instead of a curve (its round-off has no place on a log axis).
    """
    f = frequency_grid(design_plant, dt, points=600)
    fig = Figure(figsize=(7, 4.8))
    ax = fig.add_subplot()
    for name, K in laws.items():
        result = assess(design_plant, design_plant, K, dt, f)
        ax.loglog(f, result["bound"], label=f"bound 1/|T|, {name}")
    first_law = next(iter(laws.values()))
    for label, beam in (beams or {}).items():
        result = assess(design_plant, beam, first_law, dt, f)
        if float(np.max(result["uncertainty"])) < DESIGN_POINT_UNCERTAINTY:
            ax.plot([], [], " ", label=f"{label}: the design point, |Delta_m| = 0 (not drawn)")
            continue
        ax.loglog(f, result["uncertainty"], ls="--", lw=0.9, label=f"|Delta_m| {label}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("magnitude (ratio, dimensionless)")
    ax.set_title(
        "Figure 13 - small-gain bound (eq 18) 1/|T| of each law and the actual\n"
        "multiplicative uncertainty |Delta_m| of the beam at each temperature "
        "(stable while |Delta_m| < 1/|T|)",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def save_design_figures(
    directory: str | Path,
    plant: PlantModel,
    hinf: HinfDesign | None,
    pd: PdDesign | None,
    beams: dict[str, PlantModel] | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> list[Path]:
    """Write figure10_weights.png ... figure13_uncertainty.png into ``directory``; return paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    laws: dict[str, Matrices] = {}
    if hinf is not None:
        laws["H-infinity"] = hinf.controller
    if pd is not None:
        laws["PD"] = pd.controller
    figures = []
    if hinf is not None:
        figures.append(("figure10_weights.png", figure_weights(hinf)))
    figures.append(("figure11_controllers.png", figure_controllers(laws, dt)))
    figures.append(("figure12_damping.png", figure_damping(plant, laws, dt, actuation_delay_s)))
    figures.append(("figure13_uncertainty.png", figure_uncertainty(plant, laws, beams, dt)))
    paths = []
    for name, fig in figures:
        path = directory / name
        fig.savefig(path, dpi=120, bbox_inches="tight")
        paths.append(path)
    return paths
