"""The report's figures (matplotlib, Agg unless ``MPLBACKEND`` says otherwise): the paper's
Figures 6, 7, 9, 13 to 18 and the live swap, drawn from the physics core, the identified plants,
the model steps' evidence and the session signals; the design command's own plots copied;
the figures' titles and captions. Each function writes one PNG and returns its path.
"""

from __future__ import annotations

import functools
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup import evidence
from acld_bringup import metrics as mx
from acld_bringup.labels import LAW_LABELS, LAW_STYLES, PD_EFFORT, SESSION_LAWS, TREATMENT_LABELS
from acld_bringup.report_twin import twin_mode_frequencies
from acld_core.aligned_signals import AlignedSignals
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    DESIGN_TEMPERATURE_C,
    HOT_TEMPERATURE_C,
    SPEAKER_FORCE,
)
from acld_core.formats import read_plant
from acld_plant.beam import beam_model, vibration_modes
from acld_plant.viscoelastic import MATERIALS, complex_shear_modulus

#: Figures 14 to 17 of the paper: (figure number, treatment, temperature in C).
CLOSED_LOOP_FIGURES = (
    (14, "acld", DESIGN_TEMPERATURE_C),
    (15, "acpcld", DESIGN_TEMPERATURE_C),
    (16, "acld", HOT_TEMPERATURE_C),
    (17, "acpcld", HOT_TEMPERATURE_C),
)


def _pyplot():
    import matplotlib

    if not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def figure_core_modulus(path: Path, temperatures_c: Sequence[float] = (20.0, 35.0, 50.0)) -> Path:
    """Figure 6: shear modulus and loss factor of the core vs frequency at temperatures."""
    plt = _pyplot()
    material = MATERIALS["DYAD-606"]
    frequency = np.logspace(0, math.log10(200.0), 200)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for temperature in temperatures_c:
        modulus = np.asarray(complex_shear_modulus(frequency, temperature, material))
        ax1.loglog(frequency, modulus.real / 1e6, label=f"{temperature:g} C")
        ax2.semilogx(frequency, modulus.imag / modulus.real, label=f"{temperature:g} C")
    ax1.set(xlabel="frequency (Hz)", ylabel="storage shear modulus G' (MPa)", title="(a) core shear modulus")
    ax2.set(xlabel="frequency (Hz)", ylabel="loss factor G''/G' (1)", title="(b) core loss factor")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="temperature")
    fig.suptitle("Figure 6 - Complex modulus of the viscoelastic core (DYAD-606 model)")
    fig.tight_layout()
    return _save(fig, path)


def figure_model_tf(path: Path, stack: str) -> Path:
    """Figure 7: model transfer functions tip / voltage (and tip / speaker) at 20 and 50 C."""
    plt = _pyplot()
    frequency = np.logspace(0, 2, 400)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for treatment, color in (("acld", "tab:blue"), ("acpcld", "tab:red")):
        for temperature, style in ((DESIGN_TEMPERATURE_C, "-"), (HOT_TEMPERATURE_C, "--")):
            model = beam_model(treatment, temperature, stack)
            response = model.frequency_response(frequency)[0]
            label = f"{TREATMENT_LABELS[treatment]} {temperature:g} C"
            ax1.semilogx(frequency, 20 * np.log10(np.abs(response[1])), style, color=color, label=label)
            ax2.semilogx(frequency, 20 * np.log10(np.abs(response[0])), style, color=color, label=label)
    ax1.set(
        xlabel="frequency (Hz)",
        ylabel="|w_e / V_c| (dB re 1 m/V)",
        title="tip displacement / control voltage",
    )
    ax2.set(
        xlabel="frequency (Hz)", ylabel="|w_e / F| (dB re 1 m/N)", title="tip displacement / speaker force"
    )
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(f"Figure 7 - Model transfer functions of the treated beam ({stack} stack, 5 elements)")
    fig.tight_layout()
    return _save(fig, path)


def figure_identified_tf(
    figures: Path, identified: Mapping[str, Path], era: Mapping[str, Mapping[str, Any]], stack: str
) -> dict[str, Path]:
    """Figure 9: the open-loop transfer functions identified by ERA against the twin's model
    (20 C), one figure per treatment: magnitude per input, each identified mode's 95 %
    frequency interval shaded and its damping interval written beside the twin's value."""
    plt = _pyplot()
    out = {}
    for treatment in ACTIVE_TREATMENTS:
        if treatment not in identified:
            continue
        plant = read_plant(identified[treatment])
        reference = beam_model(treatment, DESIGN_TEMPERATURE_C, stack)
        f1, f2 = twin_mode_frequencies(stack, treatment, DESIGN_TEMPERATURE_C)
        truth = _twin_open_modes(stack, treatment)
        frequency = np.logspace(0, math.log10(95.0), 800)
        response = plant.frequency_response(frequency)
        ref = reference.frequency_response(frequency)
        fig, axes = plt.subplots(1, len(plant.inputs), figsize=(6 * len(plant.inputs), 4.6), squeeze=False)
        modes = (era.get(treatment) or {}).get("modes", [])
        method = identification_method(era.get(treatment) or {})
        for j, name in enumerate(plant.inputs):
            ax = axes[0, j]
            unit = "m/N" if name == SPEAKER_FORCE.name else "m/V"
            ax.loglog(frequency, np.abs(response[0, j]), color="tab:blue", label=f"identified ({method})")
            if name in reference.inputs:
                k = reference.inputs.index(name)
                ax.loglog(frequency, np.abs(ref[0, k]), "--", color="0.3", label="twin model")
            for index, mode in enumerate(modes):
                ci, zci = mode.get("frequency_hz_ci"), mode.get("damping_ratio_ci")
                if ci:
                    ax.axvspan(ci[0], ci[1], color="tab:orange", alpha=0.25, lw=0)
                ax.axvline(mode["frequency_hz"], color="tab:orange", lw=0.8)
                twin_text = ""
                match = [t for t in truth if abs(t[0] / mode["frequency_hz"] - 1) <= mx.MODE_MATCH_TOLERANCE]
                if match:
                    twin_text = f"\ntwin {match[0][0]:.2f} Hz, {match[0][1]:.4f}"
                zeta = f"zeta {mode['damping_ratio']:.4f}"
                if zci:
                    zeta += f" [{zci[0]:.4f}, {zci[1]:.4f}]"
                ax.text(
                    mode["frequency_hz"] * 1.04, 0.97 - 0.17 * (index % 4),
                    f"{mode['frequency_hz']:.2f} Hz\n{zeta}{twin_text}",
                    transform=ax.get_xaxis_transform(), fontsize=7, va="top",
                )  # fmt: skip
            for centre in (f1, f2):
                if centre:
                    ax.axvline(centre, color="0.5", lw=0.6, ls=":")
            ax.set(xlabel="frequency (Hz)", ylabel=f"|G| ({unit})", title=f"tip displacement / {name}")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8, loc="lower left")
        fig.suptitle(
            f"Figure 9 - open loop identified by {method} vs twin, {TREATMENT_LABELS[treatment]}, "
            f"{stack} stack, 20 C (shaded: 95 % frequency interval of each identified mode; dotted: twin "
            "modes 1 and 2)",
            fontsize=9,
        )
        fig.tight_layout()
        path = figures / f"fig09-identified-tf-{treatment}-{stack}.png"
        out[treatment] = _save(fig, path)
    return out


#: Display names of the identification methods (``era --json``'s ``method``).
METHOD_LABELS = {"okid-era": "OKID/ERA", "subspace": "subspace (PO-MOESP)"}


def identification_method(result: Mapping[str, Any]) -> str:
    """The method that identified a plant (the one ``auto`` picked), from ``era --json``."""
    method = str(result.get("method") or "unknown method")
    return METHOD_LABELS.get(method, method)


@functools.lru_cache(maxsize=16)
def _twin_open_modes(
    stack: str, treatment: str, temperature_c: float = DESIGN_TEMPERATURE_C
) -> tuple[tuple[float, float], ...]:
    modes = vibration_modes(beam_model(treatment=treatment, temperature_c=temperature_c, stack=stack))
    return tuple((m.frequency_hz, m.damping_ratio) for m in modes[:3])


#: Laws drawn in Figures 14 to 17, in order.
FIGURE_LAWS = SESSION_LAWS


def figure_closed_loop(
    path: Path,
    figure: int,
    treatment: str,
    temperature_c: float,
    stack: str,
    sessions: Mapping[str, AlignedSignals],
    by_name: Mapping[str, mx.SessionMetrics],
) -> Path | None:
    """Figures 14 to 17: tip response, time (sine at the first mode) and averaged spectrum
    (white, Welch with >= 16 averages), with the twin's mode-1 and mode-2 bands marked."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1, 1.4]})
    drawn = False
    averages = set()
    shown_s = 2.0  # the last 2 s of the sine window, or the whole window when shorter
    for law in FIGURE_LAWS:
        color, style = LAW_STYLES[law].color, LAW_STYLES[law].line
        sine = mx.session_name_for(stack, treatment, temperature_c, law, "sine")
        white = mx.session_name_for(stack, treatment, temperature_c, law, "white")
        if sine in sessions:
            s = sessions[sine]
            t = s.time_s
            shown_s = min(shown_s, float(t[-1] - t[0] + s.dt))
            keep = t >= t[-1] - shown_s
            label = LAW_LABELS[law]
            if by_name[sine].attenuation_db is not None:
                label += f" ({by_name[sine].attenuation_db.value:+.1f} dB)"
            ax1.plot(t[keep] - t[keep][0], 1e3 * s.tip_m[keep], style, color=color, label=label, lw=1.1)
            drawn = True
        if white in sessions:
            s = sessions[white]
            f, p, n = evidence.spectrum(s.tip_m, s.dt)
            averages.add(n)
            label = LAW_LABELS[law]
            m = by_name[white]
            if m.first_mode_damping is not None:
                label += f" (zeta1 {m.first_mode_damping.value:.3f})"
            ax2.loglog(f[1:], p[1:], style, color=color, label=label, lw=1.1)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    f1, f2 = twin_mode_frequencies(stack, treatment, temperature_c)
    for centre, (lo, hi), name in ((f1, mx.FIRST_BAND, "mode 1"), (f2, mx.SECOND_BAND, "mode 2")):
        if centre:
            ax2.axvspan(lo * centre, hi * centre, color="tab:green", alpha=0.12, lw=0)
            ax2.text(
                centre,
                0.98,
                f"{name}\n{centre:.1f} Hz",
                transform=ax2.get_xaxis_transform(),
                ha="center",
                va="top",
                fontsize=8,
            )
    drive = next(
        (
            m.drive_frequency_hz
            for n, m in by_name.items()
            if n.startswith(f"{stack}-{treatment}-{temperature_c:.0f}C-") and m.drive_frequency_hz
        ),
        None,
    )  # fmt: skip
    ax1.set(
        xlabel=f"time in the last {shown_s:.3g} s of the sine window (s)",
        ylabel="tip displacement (mm)",
        title=f"speaker sine at the first mode ({drive:.2f} Hz)" if drive else "speaker sine",
    )
    ax2.set(
        xlabel="frequency (Hz)",
        ylabel="tip displacement PSD (m^2/Hz)",
        xlim=(1.0, 100.0),
        title="speaker white noise: Welch PSD, " + "/".join(str(n) for n in sorted(averages)) + " averages",
    )
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(
        f"Figure {figure} - {TREATMENT_LABELS[treatment]} closed loop, open loop vs PD (own best and at the "
        f"H-infinity damping) vs H-infinity ({temperature_c:g} C, {stack} stack)"
    )
    fig.tight_layout()
    return _save(fig, path)


def figure_effort(
    path: Path, sessions: Mapping[str, AlignedSignals], rows: Sequence[mx.SessionMetrics]
) -> Path | None:
    """Figure 18: control voltage after the same impulse into the controller's input, ACLD vs
    AC/PCLD, per stack: H-infinity at its own best and the PD loops at equal damping."""
    plt = _pyplot()
    effort = [m for m in rows if m.kind == "effort" and m.name in sessions]
    stacks = sorted({m.stack for m in effort})
    if not stacks:
        return None
    laws = [law for law in ("hinf", PD_EFFORT) if any(m.law == law for m in effort)]
    fig, axes = plt.subplots(
        len(laws), len(stacks), figsize=(7 * len(stacks), 3 * len(laws)), squeeze=False, sharex=True
    )
    for j, stack in enumerate(stacks):
        for i, law in enumerate(laws):
            ax = axes[i, j]
            if not any(m.stack == stack and m.law == law for m in effort):
                # not run on this stack (the paper's own-best pair is the paper stack's): no
                # empty panel, a line that says so
                ax.text(0.5, 0.5, "not run on this stack", ha="center", va="center", transform=ax.transAxes)
                ax.set_axis_off()
                continue
            for treatment, color in (("acld", "tab:blue"), ("acpcld", "tab:red")):
                m = next(
                    (m for m in effort if m.stack == stack and m.treatment == treatment and m.law == law),
                    None,
                )
                if m is None:
                    continue
                s = sessions[m.name]
                t = s.time_s - s.time_s[0]
                keep = t < 2.0
                ax.plot(
                    t[keep],
                    s.voltage_v[keep],
                    color=color,
                    lw=1,
                    label=f"{TREATMENT_LABELS[treatment]} (RMS {m.voltage_rms_v:.3g} V)",
                )
            title = (
                "H-infinity, own best" if law == "hinf" else "PD at equal damping (ACLD H-infinity's zeta1)"
            )
            ax.set(title=f"{stack} stack: {title}", ylabel="control voltage (V)")
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        axes[-1, j].set_xlabel("time after the session start (s); impulse at 0.5 s")
    fig.suptitle("Figure 18 - control effort for the same impulse into the controller's input")
    fig.tight_layout()
    return _save(fig, path)


def figure_margins(path: Path, model: Mapping[tuple[str, str], Mapping[str, Any]], stack: str) -> Path | None:
    """Figure 13 as a verdict: eq 18 margin of each law (designed at 20 C) on the beam at
    10-60 C; above 1 the loop's stability is guaranteed, crosses mark an unstable loop."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    drawn = False
    for (s, treatment), document in sorted(model.items()):
        if s != stack:
            continue
        for law, rows in (document.get("robustness") or {}).items():
            known = LAW_STYLES.get(law)
            color, style = (known.color, known.line) if known else ("k", "-")
            t = [r[0] for r in rows]
            margin = [min(r[1], 1e6) for r in rows]
            marker = "o" if treatment == "acld" else "s"
            ax.semilogy(
                t,
                margin,
                style,
                color=color,
                marker=marker,
                label=f"{TREATMENT_LABELS[treatment]} {LAW_LABELS[law]}",
            )
            for temperature, value, stable in rows:
                if not stable:
                    ax.plot(temperature, min(value, 1e6), "x", color="k", ms=10)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.axhline(1.0, color="k", lw=1)
    # The design point: the model is the beam there, the uncertainty is zero, the margin unbounded.
    ax.axvline(DESIGN_TEMPERATURE_C, color="0.5", lw=0.8, ls=":")
    ax.text(
        DESIGN_TEMPERATURE_C,
        0.97,
        " 20 C: design point\n (no uncertainty,\n margin unbounded)",
        transform=ax.get_xaxis_transform(),
        fontsize=7,
        va="top",
    )
    ax.set(
        xlabel="beam temperature (C)",
        ylabel="eq 18 margin (ratio, dimensionless)",
        xlim=(5.0, 65.0),
    )
    ax.set_title(
        f"Figure 13 - robustness to the core's temperature, {stack} stack\n"
        "(margin = min over f of (1/|T|) / |Delta_m|; > 1: stability guaranteed by eq 18; x: unstable)",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return _save(fig, path)


def figure_swap(path: Path, signals: AlignedSignals, m: mx.SessionMetrics, swaps: Sequence[Sequence]) -> Path:
    """The live-swap session: tip and voltage with the law of each stretch."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    t = signals.time_s
    ax1.plot(t, 1e3 * signals.tip_m, color="k", lw=0.8)
    ax2.plot(t, signals.voltage_v, color="tab:blue", lw=0.8)
    for segment in m.segments:
        if "law" not in segment:
            continue
        for ax in (ax1, ax2):
            ax.axvline(segment["start_s"] + t[0], color="tab:red", lw=1)
        ax1.text(
            segment["start_s"] + t[0] + 0.2, ax1.get_ylim()[1] * 0.85,
            f"{LAW_LABELS.get(segment['law'], segment['law'])}\nRMS {1e3 * segment['tip_rms_m']:.3f} mm",
            fontsize=8, va="top",
        )  # fmt: skip
    ax1.set(
        ylabel="tip displacement (mm)",
        title="Live controller swap through the parameter service (ACLD, 20 C, white)",
    )
    ax2.set(xlabel="sim time (s)", ylabel="control voltage (V)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def copy_design_plots(results: Path, figures: Path, key: str) -> dict[str, Path]:
    """Figures 10 to 13 as the design command drew them (``--plots DIR``: figureNN_*.png)."""
    found: dict[str, Path] = {}
    plots = results / "designs" / f"{key}-plots"
    if not plots.is_dir():
        return found
    for png in sorted(plots.glob("figure*.png")):
        number = png.stem[len("figure") :].split("_", 1)[0]
        if number.isdigit() and number not in found:
            target = figures / f"fig{int(number):02d}-{key}.png"
            shutil.copyfile(png, target)
            found[f"{int(number):02d}"] = target
    return found


FIGURE_TITLES = {
    "fig06": "Figure 6 - complex modulus of the viscoelastic core",
    "fig07": "Figure 7 - model transfer functions at 20 and 50 C",
    "fig09": "Figure 9 - identified open-loop transfer functions against the twin, modes with 95 % intervals",
    "fig10": "Figure 10 - weighting functions of the H-infinity design (ACLD)",
    "fig11": "Figure 11 - H-infinity and PD controllers (ACLD)",
    "fig12": "Figure 12 - simulated damping with the two controllers (ACLD)",
    "fig13": "Figure 13 - eq 18 robustness margin of each law from 10 to 60 C",
    "fig13b": "Figure 13 - the H-infinity design's robustness bound against the uncertainty over temperature "
    "(the design command's plot)",
    "fig14": "Figure 14 - ACLD closed loop, 20 C",
    "fig15": "Figure 15 - AC/PCLD closed loop, 20 C",
    "fig16": "Figure 16 - ACLD closed loop, 50 C",
    "fig17": "Figure 17 - AC/PCLD closed loop, 50 C",
    "fig18": "Figure 18 - control effort, ACLD vs AC/PCLD",
    "swap": "Live controller swap",
}


def figure_caption(key: str) -> str:
    """``fig09-acld-paper`` -> "Figure 9 - ... (ACLD, paper stack)"."""
    number, *rest = key.split("-")
    title = FIGURE_TITLES.get(number, key)
    details = []
    for part in rest:
        if part in TREATMENT_LABELS:
            details.append(TREATMENT_LABELS[part])
        elif part in ("paper", "stiff"):
            details.append(f"{part} stack")
    return f"{title} ({', '.join(details)})" if details else title
