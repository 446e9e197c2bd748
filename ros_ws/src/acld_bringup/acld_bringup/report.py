"""``ros2 run acld_bringup report``: results/report.md and its figures, computed from the bags.

Reads ``RESULTS/manifest.yaml`` (written by the experiment), computes every session's metrics
from its bag (:mod:`acld_bringup.metrics`), and writes

* ``RESULTS/metrics.json``: the metrics of every session;
* ``RESULTS/figures/*.png``: the paper's Figures 6, 7, 9, 10, 11, 13, 14 to 17 (per stack) and
  18, plus the live-swap session;
* ``RESULTS/report.md`` (and ``report.html``): the results table and the claims table.

Figures 6 and 7 come from the plant's physics core, Figures 10, 11 and 13 from the
controller designs (the design command's plots when it made them), Figure 9 from the plants
identified by ERA, Figures 14 to 18 from the session bags.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from markdown_it import MarkdownIt

from acld_bringup import claim_scope, evidence, your_controllers
from acld_bringup import metrics as mx
from acld_bringup.claims import Claim, Evidence, evaluate_claims, unreachable_reason
from acld_bringup.errors import ExperimentError, MetricsError
from acld_bringup.labels import LAW_LABELS, LAW_STYLES, PD_EFFORT, SESSION_LAWS, TREATMENT_LABELS
from acld_bringup.markdown_sections import insert_section
from acld_bringup.protocol import twin_loop_modes
from acld_controller.controller_file import read_controller
from acld_core.aligned_signals import AlignedSignals
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    CONTROL_VOLTAGE,
    DESIGN_TEMPERATURE_C,
    HOT_TEMPERATURE_C,
    SPEAKER_FORCE,
)
from acld_core.errors import FormatError, SignalError
from acld_core.formats import read_manifest, read_plant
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


# --------------------------------------------------------------------------------------------
# Metrics of every session


@functools.lru_cache(maxsize=64)
def twin_mode_frequencies(
    stack: str, treatment: str, temperature_c: float
) -> tuple[float | None, float | None]:
    """The twin's own first two vibration modes (Hz) at a session's stack, treatment and
    temperature: the centres of every session's band powers (None where the model has no such
    mode, e.g. an unknown stack)."""
    try:
        modes = vibration_modes(beam_model(treatment=treatment, temperature_c=temperature_c, stack=stack))
    except (ValueError, OSError):
        return None, None
    frequencies = [mode.frequency_hz for mode in modes[:2]]
    frequencies += [None] * (2 - len(frequencies))
    return frequencies[0], frequencies[1]


def _model_evidence(
    results: Path, manifest: Mapping[str, Any], problems: list[str] | None = None
) -> dict[tuple[str, str], dict[str, Any]]:
    """``{(stack, treatment): model evidence JSON}`` the experiment's model steps wrote; an
    unreadable file is a line in ``problems`` (the claims then name the model step as missing)."""
    out = {}
    for name, record in (manifest.get("model") or {}).items():
        if record.get("status") != 0:
            continue
        path = _resolve(results, record["files"]["evidence"])
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as err:
            if problems is not None:
                problems.append(f"{name}: its evidence file {path.name} is unreadable ({err})")
            continue
        out[(document["stack"], document["treatment"])] = document
    return out


def _twin_loop(
    entry: Mapping[str, Any], model: Mapping[tuple[str, str], Mapping[str, Any]], results: Path
) -> list[tuple[float, float] | None]:
    """The twin's modes 1 and 2 of the session's loop (from the model step, or computed here for
    the redesigned controllers); empty when unknown."""
    law = entry.get("law")
    document = model.get((entry["stack"], entry["treatment"]), {})
    stored = (document.get("twin_loop_modes") or {}).get(f"{float(entry['temperature_c']):g}", {})
    if entry.get("kind") == "closed_loop" and law in stored:
        return [tuple(m) if m else None for m in stored[law]]
    if entry.get("kind") == "identification":  # no controller: the beam's own modes
        return twin_loop_modes(entry["stack"], entry["treatment"], float(entry["temperature_c"]), None)
    if entry.get("kind") == "redesign" and entry.get("design"):
        path = results / "designs" / f"{entry['design']}.yaml"
        if path.exists():
            K = read_controller(path).matrices
            return twin_loop_modes(entry["stack"], entry["treatment"], float(entry["temperature_c"]), K)
    return []


def _bag_metrics(results: str, entries: list[dict], twin: dict[str, list]) -> tuple[list, list, dict]:
    """Metrics of the sessions of one bag (a task of the report's process pool)."""
    path = Path(results)
    problems: list[str] = []
    out: list[mx.SessionMetrics] = []
    loaded: dict[str, AlignedSignals] = {}
    bag = path / entries[0]["bag"]
    try:
        whole, params = mx.load_session(bag), mx.read_session_params(bag)
    except (MetricsError, SignalError) as err:
        return [], [f"{e['name']}: {err}" for e in entries], {}
    for entry in entries:
        try:
            if entry.get("window_s"):
                signals = whole.window(*(float(t) for t in entry["window_s"]))
            else:
                signals = whole.first(float(entry["duration_s"]))
            f1, f2 = twin_mode_frequencies(entry["stack"], entry["treatment"], float(entry["temperature_c"]))
            if f1 is None or f2 is None:
                raise MetricsError(
                    f"the twin has no first two modes for {entry['stack']}/{entry['treatment']}"
                )
            m = mx.session_metrics(
                entry["name"],
                signals,
                params,
                (f1, f2),
                kind=entry["kind"],
                swaps=[tuple(s) for s in entry.get("swaps", [])],
                signal=entry.get("signal"),
                law=entry.get("law") or "none",
                twin_loop=twin.get(entry["name"], []),
            )
        except (MetricsError, SignalError) as err:
            problems.append(f"{entry['name']}: {err}")
            continue
        out.append(m)
        loaded[entry["name"]] = signals
    return out, problems, loaded


def compute_metrics(results: Path, manifest: Mapping[str, Any], jobs: int = 2):
    """Metrics of every recorded session, the bags shared out over ``jobs`` processes.

    Returns the metrics (references attached), a list of problems (sessions whose bag could not
    be used) and the loaded ``{name: AlignedSignals}`` (each cut to its window).
    """
    entries = [s for s in manifest.get("sessions", []) if s.get("status") == 0]
    problems = [
        f"{s['name']}: session failed (status {s.get('status')})" for s in manifest.get("sessions", [])
        if s.get("status") != 0
    ]  # fmt: skip
    model = _model_evidence(results, manifest)
    twin = {e["name"]: _twin_loop(e, model, results) for e in entries}
    by_bag: dict[str, list[dict]] = {}
    for entry in entries:
        by_bag.setdefault(entry["bag"], []).append(dict(entry))
    out: list[mx.SessionMetrics] = []
    loaded: dict[str, AlignedSignals] = {}
    groups = list(by_bag.values())
    if jobs > 1 and len(groups) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            parts = list(pool.map(_bag_metrics, [str(results)] * len(groups), groups, [twin] * len(groups)))
    else:
        parts = [_bag_metrics(str(results), group, twin) for group in groups]
    for metrics, trouble, signals in parts:
        out.extend(metrics)
        problems.extend(trouble)
        loaded.update(signals)
    mx.attach_references(out)
    out.sort(key=lambda m: m.name)
    return out, problems, loaded


# --------------------------------------------------------------------------------------------
# Figures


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


# --------------------------------------------------------------------------------------------
# Tables and the report


def _cell(value: Any, spec: str = ".3g", scale: float = 1.0) -> str:
    if isinstance(value, evidence.Interval):
        return f"{value.value * scale:{spec}} [{value.low * scale:{spec}}, {value.high * scale:{spec}}]"
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if scale != 1.0:
        value = value * scale
    return f"{value:{spec}}"


def _vs_twin(identified: Any, twin: float | None, spec: str) -> str:
    """``identified [interval] / twin`` for the results table."""
    return f"{_cell(identified, spec)} / {_cell(twin, spec)}"


def results_table(rows: Sequence[mx.SessionMetrics]) -> str:
    """Markdown table of the sessions' metrics: identified modes (95 % intervals) next to the
    twin's, band powers' SNR, attenuation and mode-2 change with intervals."""
    header = (
        "| session | law | f1 (Hz): identified / twin | zeta1: identified / twin "
        "| f2 (Hz): identified / twin "
        "| zeta2: identified / twin | attenuation at mode 1 (dB) | mode-2 change (dB) "
        "| FRF peak lower at mode 1 / higher at mode 2 (dB) | band SNR mode 1 / 2 "
        "| tip RMS (mm) | V RMS (V) | V peak (V) | saturated samples |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for m in rows:
        snr = f"{_cell(m.first_band_snr, '.2g')} / {_cell(m.second_band_snr, '.2g')}"
        lines.append(
            f"| {m.name} | {LAW_LABELS.get(m.law, m.law)} "
            f"| {_vs_twin(m.first_mode_hz, m.twin_first_mode_hz, '.2f')} "
            f"| {_vs_twin(m.first_mode_damping, m.twin_first_mode_damping, '.4f')} "
            f"| {_vs_twin(m.second_mode_hz, m.twin_second_mode_hz, '.1f')} "
            f"| {_vs_twin(m.second_mode_damping, m.twin_second_mode_damping, '.4f')} "
            f"| {_cell(m.attenuation_db, '+.1f')} | {_cell(m.mode2_change_db, '+.1f')} "
            f"| {_cell(m.peak_reduction_db, '+.1f')} / {_cell(m.mode2_peak_change_db, '+.1f')} | {snr} "
            f"| {_cell(m.tip_rms_m, '.3f', 1e3)} | {_cell(m.voltage_rms_v, '.3g')} "
            f"| {_cell(m.voltage_peak_v, '.3g')} | {_cell(m.saturation_count, 'd')} |"
        )
    return header + "\n".join(lines) + "\n"


def notes_list(rows: Sequence[mx.SessionMetrics]) -> list[str]:
    """Why each missing metric is missing, one line per session that has any."""
    return [
        f"- {m.name}: " + "; ".join(f"{key}: {text}" for key, text in sorted(m.notes.items()))
        for m in rows
        if m.notes
    ]


#: The width the session lengths aim at: each damping interval within +-10 % of its value.
DAMPING_TARGET = 0.10


def interval_widths(rows: Sequence[mx.SessionMetrics]) -> list[str]:
    """Per broadband session, each mode's damping interval as +-% of its value against the
    +-10 % target (or why there is none)."""
    lines = []
    for m in rows:
        if m.signal not in mx.BROADBAND_SIGNALS or m.kind in ("swap", "effort"):
            continue
        parts = []
        for index, (name, note) in enumerate(
            (("first_mode_damping", "first_mode"), ("second_mode_damping", "second_mode"))
        ):
            interval = getattr(m, name)
            if interval is None:
                parts.append(f"zeta{index + 1}: none ({m.notes.get(note, 'not identified')})")
            else:
                width = interval.relative_half_width
                mark = "within" if width <= DAMPING_TARGET else "wider than"
                parts.append(f"zeta{index + 1} +-{100 * width:.2g} % ({mark} +-{100 * DAMPING_TARGET:.0f} %)")
        lines.append(f"- {m.name} ({m.duration_s:g} s): " + "; ".join(parts))
    return lines


def claims_table(claims: Sequence[Claim], heading: str = "claim of the paper") -> str:
    lines = [
        f"| {heading} | stack | measured here (95 % intervals in brackets) | gate | verdict |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| {c.claim} | {c.stack} | {c.measured} | {c.verdict.gate} | {c.verdict.text()} |")
    return "\n".join(lines) + "\n"


def _design_results(
    manifest: Mapping[str, Any],
) -> tuple[dict[str, dict], dict[str, str], dict[str, str]]:
    """``({design key: design JSON} of the successful designs, {key: failure reason}, {key:
    refusal})``: a refusal is a PD design to a damping target that no stable PD reaches (the
    design's JSON names the reachable maximum, :func:`claims.unreachable_reason`)."""
    done, failed, refused = {}, {}, {}
    for key, record in (manifest.get("designs") or {}).items():
        if record.get("status") == 0:
            done[key] = record.get("result") or {}
            continue
        failed[key] = f"design failed (status {record.get('status')}): {record.get('message', '')[-200:]}"
        why = unreachable_reason(key, record.get("result") or {})
        if why:
            refused[key] = why
    return done, failed, refused


def _identified(
    results: Path, manifest: Mapping[str, Any], stack: str
) -> tuple[dict[str, Path], dict[str, dict]]:
    """Identified plant files and ``era --json`` results of one stack, per treatment."""
    plants, era = {}, {}
    for key, record in (manifest.get("identified") or {}).items():
        # era-<stack>-<treatment>
        parts = key.split("-")
        if record.get("status") == 0 and len(parts) == 3 and parts[1] == stack:
            plants[parts[2]] = _resolve(results, record["files"]["plant"])
            era[parts[2]] = record.get("result") or {}
    return plants, era


def _resolve(results: Path, recorded: str) -> Path:
    """A file named in the manifest: absolute, relative to the results directory, or relative to
    the directory the experiment ran in."""
    path = Path(recorded)
    if path.is_absolute():
        return path
    inside = results / path
    if inside.exists() or not path.exists():
        return inside
    return path


def first_mode_gap_db(
    identified: Mapping[str, Path], era: Mapping[str, Mapping[str, Any]], stack: str
) -> dict[str, Any]:
    """``{"speaker": gap, "voltage": gap}``: :func:`first_mode_gap_path_db` of the identified
    open loop's speaker -> tip (the paper's Figure 9) and voltage -> tip responses."""
    return {
        "speaker": first_mode_gap_path_db(identified, era, stack, SPEAKER_FORCE.name),
        "voltage": first_mode_gap_path_db(identified, era, stack, CONTROL_VOLTAGE.name),
    }


def first_mode_gap_path_db(
    identified: Mapping[str, Path], era: Mapping[str, Mapping[str, Any]], stack: str, input_name: str
) -> dict[str, Any]:
    """ACLD minus AC/PCLD peak gain (dB) at the first mode of the transfer function from
    ``input_name`` to the tip: identified (with an interval) and the twin's.

    The peak of a lightly damped mode scales as 1 / zeta, so the identified gap's 95 % interval
    is taken from the two first-mode damping intervals (log half-widths in quadrature, x 20 /
    ln 10); gains' own scatter is smaller and left out.
    """
    out: dict[str, Any] = {
        "twin": _twin_peak_db("acld", stack, input_name) - _twin_peak_db("acpcld", stack, input_name)
    }
    if not {"acld", "acpcld"} <= set(identified):
        out["why"] = "an identification (era) of ACLD or AC/PCLD failed or was not run"
        return out
    peaks, halves = {}, []
    for treatment in ACTIVE_TREATMENTS:
        plant = read_plant(identified[treatment])
        f1 = twin_mode_frequencies(stack, treatment, DESIGN_TEMPERATURE_C)[0]
        modes = [
            m
            for m in (era.get(treatment) or {}).get("modes", [])
            if abs(m["frequency_hz"] / f1 - 1) <= mx.MODE_MATCH_TOLERANCE
        ]
        if not modes or not modes[0].get("damping_ratio_ci"):
            out["why"] = f"{treatment}: no identified first mode with a damping interval near {f1:.2f} Hz"
            return out
        z = evidence.Interval.from_bounds(modes[0]["damping_ratio"], *modes[0]["damping_ratio_ci"])
        if z is None:
            out["why"] = f"{treatment}: the first mode's damping interval does not hold its value"
            return out
        halves.append(z.half_width)
        frequency = np.linspace(0.8 * f1, 1.2 * f1, 400)
        column = plant.inputs.index(input_name)
        peaks[treatment] = float(20 * np.log10(np.abs(plant.frequency_response(frequency)[0, column]).max()))
    value = peaks["acld"] - peaks["acpcld"]
    out["identified"] = evidence.Interval.from_linear(
        value, 2 * evidence.DB_PER_NEPER_POWER * math.hypot(*halves)
    )
    return out


def _twin_peak_db(treatment: str, stack: str, input_name: str) -> float:
    """Peak gain (dB of the input's unit) of the twin's 20 C response from ``input_name`` to the
    tip within 0.8-1.2 x its first mode."""
    model = beam_model(treatment, DESIGN_TEMPERATURE_C, stack)
    f1 = twin_mode_frequencies(stack, treatment, DESIGN_TEMPERATURE_C)[0]
    frequency = np.linspace(0.8 * f1, 1.2 * f1, 800)
    column = model.inputs.index(input_name)
    return float(20 * np.log10(np.abs(model.frequency_response(frequency)[0, column]).max()))


def write_report(results: str | os.PathLike, jobs: int = 2, summary: str | os.PathLike | None = None) -> Path:
    """Compute everything from the bags under ``results`` and write the report; its path.

    ``summary``: also write :func:`render_summary` there (the claims, the observations and the
    protocol, for a page that quotes a run's numbers without copying them by hand)."""
    results = Path(results)
    manifest = read_manifest(results)
    rows, problems, signals = compute_metrics(results, manifest, jobs)
    (results / "metrics.json").write_text(json.dumps([m.as_dict() for m in rows], indent=1), encoding="utf-8")
    by_name = {m.name: m for m in rows}
    figures = results / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    stacks = [s for s in manifest.get("plan", {}).get("stacks", []) if any(m.stack == s for m in rows)]
    model = _model_evidence(results, manifest, problems)
    for name, record in (manifest.get("model") or {}).items():
        if record.get("status") != 0:
            problems.append(f"{name}: {record.get('message', 'failed')}")
    designs, failures, refused = _design_results(manifest)
    made: dict[str, Path] = {}
    captions: dict[str, str] = {}

    def attempt(key: str, make) -> None:
        try:
            path = make()
        except Exception as err:  # a figure that cannot be drawn is reported, the rest go on
            problems.append(f"figure {key}: {type(err).__name__}: {err}")
            return
        if path is not None:
            made[key] = path

    attempt("fig06", lambda: figure_core_modulus(figures / "fig06-core-modulus.png"))
    claims: list[Claim] = []
    for stack in stacks:
        attempt(
            f"fig07-{stack}",
            lambda stack=stack: figure_model_tf(figures / f"fig07-model-tf-{stack}.png", stack),
        )
        identified, era = _identified(results, manifest, stack)
        try:
            for treatment, path in figure_identified_tf(figures, identified, era, stack).items():
                made[f"fig09-{treatment}-{stack}"] = path
                captions[f"fig09-{treatment}-{stack}"] = (
                    f"Figure 9 - open loop identified by {identification_method(era.get(treatment) or {})} "
                    "against the twin, modes with 95 % intervals "
                    f"({TREATMENT_LABELS[treatment]}, {stack} stack)"
                )
        except Exception as err:
            problems.append(f"figure 9 ({stack}): {type(err).__name__}: {err}")
        for number, path in copy_design_plots(results, figures, f"{stack}-acld-hinf").items():
            # the design command's Figure 13 (its robustness bound over temperature) beside the
            # report's own eq 18 margins of every law
            made[f"fig{number}{'b' if number == '13' else ''}-{stack}"] = path
        attempt(
            f"fig13-{stack}", lambda st=stack: figure_margins(figures / f"fig13-margins-{st}.png", model, st)
        )
        for number, treatment, temperature in CLOSED_LOOP_FIGURES:
            attempt(
                f"fig{number}-{stack}",
                lambda n=number, tr=treatment, te=temperature, st=stack: figure_closed_loop(
                    figures / f"fig{n}-{tr}-{te:.0f}C-{st}.png", n, tr, te, st, signals, by_name
                ),
            )
        proof = Evidence(designs=designs, failures=failures, refused=refused)
        for treatment in ACTIVE_TREATMENTS:
            document = model.get((stack, treatment))
            if document is None:
                continue
            for law, rows_ in (document.get("robustness") or {}).items():
                proof.robustness[(treatment, law)] = [tuple(r) for r in rows_]
            if document.get("constrained_pd"):
                proof.constrained_pd[treatment] = document["constrained_pd"]
        try:
            proof.first_mode_gap_db = first_mode_gap_db(identified, era, stack)
        except Exception as err:
            problems.append(f"first-mode gap ({stack}): {type(err).__name__}: {err}")
            proof.first_mode_gap_db = {
                path: {"why": f"not computed: {err}"} for path in ("speaker", "voltage")
            }
        claims += evaluate_claims(rows, stack, proof)
    attempt("fig18", lambda: figure_effort(figures / "fig18-control-effort.png", signals, rows))
    for m in rows:
        if m.kind == "swap":
            entry = next(e for e in manifest["sessions"] if e["name"] == m.name)
            attempt(
                "swap",
                lambda m=m, entry=entry: figure_swap(
                    figures / "swap-session.png", signals[m.name], m, entry["swaps"]
                ),
            )
    yours = your_controllers.report_section(results, manifest, rows, signals, problems, _pyplot, _save)
    claims, outside = claim_scope.outside_plan(claims, manifest.get("plan", {}))
    text = render_markdown(manifest, rows, claims, made, problems, results, captions, model)
    text = insert_section(text, claim_scope.outside_section(outside), before="## Protocol and assumptions")
    text = insert_section(text, yours)
    path = results / "report.md"
    path.write_text(text, encoding="utf-8")
    (results / "report.html").write_text(render_html(text), encoding="utf-8")
    if summary is not None:
        Path(summary).parent.mkdir(parents=True, exist_ok=True)
        Path(summary).write_text(render_summary(manifest, claims), encoding="utf-8")
    return path


def render_summary(manifest: Mapping[str, Any], claims: Sequence[Claim]) -> str:
    """The claims and observations tables and the protocol of one run, in Markdown, headed by
    the run's plan (what ``report --summary`` writes)."""
    plan = manifest.get("plan", {})
    sessions = manifest.get("sessions", [])
    out = [
        "<!-- Generated by `ros2 run acld_bringup report --summary`: do not edit by hand. -->",
        "",
        f"Run: stacks {', '.join(plan.get('stacks', []))}; treatments "
        f"{', '.join(plan.get('treatments', []))}; "
        f"temperatures {', '.join(f'{t:g}' for t in plan.get('temperatures_c', []))} C; laws "
        f"{', '.join(plan.get('laws', []))}; session lengths (sim s) {plan.get('durations_s', {})}; "
        f"{len(sessions)} sessions in {len(manifest.get('runs', []))} graph runs.",
        "",
        claims_table([c for c in claims if c.paper]),
    ]
    observations = [c for c in claims if not c.paper]
    if observations:
        out += [
            "Observations (checks of this testbed, not claims of the paper):",
            "",
            claims_table(observations, "observation"),
        ]
    return "\n".join([*out, "Protocol and assumptions:", "", *protocol_section(manifest)[2:]])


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


#: The assumptions every session rests on, with where each comes from.
ASSUMPTIONS = (
    "actuator voltage limit {limit} V: an assumption (the paper states no limit; plausible for its "
    "PVDF layers at about 30 V/um), `acld_core.contract.VOLTAGE_LIMIT_V`, the beam's `voltage_limit_v`",
    "laser noise {noise} um per sample, white: the paper's laser accuracy (20 um over 0-1000 Hz, "
    "experimental set-up); its white spectrum is an assumption, the beam's `sensor_noise_m`",
    "speaker force in N: the paper gives the speaker's drive, not its force (no speaker gain); the "
    "force amplitudes here are the protocol's choice (below), the speaker's `amplitude_n`",
)


def protocol_section(manifest: Mapping[str, Any]) -> list[str]:
    """The protocol the sessions ran (from the manifest): assumptions with their source, the
    PD filter rule, the speaker's amplitudes chosen per group and what they predict, the
    clipped-fraction tolerance and the runs that ran again at lower amplitudes."""
    plan = manifest.get("plan", {})
    limit = plan.get("voltage_limit_v")
    noise = plan.get("sensor_noise_m")
    out = ["## Protocol and assumptions", ""]
    out += [
        "- "
        + a.format(
            limit=f"{float(limit):g}" if limit is not None else "?",
            noise=f"{1e6 * float(noise):g}" if noise is not None else "?",
        )
        for a in ASSUMPTIONS
    ]
    if "pd_filter_ratio" in plan:
        out.append(
            f"- every PD's derivative filter corner at {float(plan['pd_filter_ratio']):g} x its first mode "
            "(`acld_bringup.protocol.PD_FILTER_RATIO`)"
        )
    chosen = plan.get("amplitudes") or {}
    if chosen:
        fraction = plan.get("voltage_budget_fraction")
        out += [
            "",
            "The speaker's amplitudes of each closed-loop group (every law of a group gets the same "
            "force, the same seeds), chosen on the twin's model so that the predicted RMS voltage of "
            f"every window of every loop stays under {float(fraction or 0):g} x the limit "
            "(`acld_bringup.protocol.choose_amplitudes`):",
            "",
            "| group | white (N RMS) | sine (N peak) | set by | highest predicted RMS, white / sine (V) "
            "| laser noise alone over the budget |",
            "|---|---|---|---|---|---|",
        ]
        for group, a in sorted(chosen.items()):
            predicted = a.get("predicted_v") or {}
            white = max((v["white"] for v in predicted.values()), default=float("nan"))
            sine = max((v["sine"] for v in predicted.values()), default=float("nan"))
            binding = a.get("binding") or {}
            out.append(
                f"| {group} | {a['white_n']:.4g} | {a['sine_n']:.4g} | "
                f"{LAW_LABELS.get(binding.get('white', ''), binding.get('white') or 'the cap')} / "
                f"{LAW_LABELS.get(binding.get('sine', ''), binding.get('sine') or 'the cap')} | "
                f"{white:.3g} / {sine:.3g} | {', '.join(a.get('noise_limited') or []) or 'none'} |"
            )
    out += spillover_length_lines(plan.get("spillover_lengths") or {})
    tolerance = plan.get("clipped_fraction_tolerance")
    if tolerance is not None:
        reruns = [
            r
            for r in manifest.get("runs", [])
            if len(r.get("clipping") or []) > 1 or r.get("amplitude_factor", 1) != 1
        ]
        out += [
            "",
            f"A closed-loop run with more than {float(tolerance):g} of its voltage samples at the limit "
            "runs again with the speaker's amplitudes halved (at most twice); responses are compared per "
            "unit of the recorded force. "
            + (
                "Runs that ran again: "
                + "; ".join(
                    f"{r['name']} ("
                    + ", ".join(
                        f"x{c['amplitude_factor']:g}: {c['clipped']} of {c['samples']}" for c in r["clipping"]
                    )
                    + ")"
                    for r in reruns
                )
                if reruns
                else "No run needed it."
            ),
        ]
    return [*out, ""]


def spillover_length_lines(lengths: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The spillover group's white window of each stack and the twin's prediction that chose it
    (``plan.spillover_lengths``, :func:`acld_bringup.experiment_plan.spillover_lengths`)."""
    if not lengths:
        return []
    out = [
        "",
        "The white window of the spillover claim's sessions (ACLD, 20 C, every law), chosen on the "
        "twin so that each judged loop's predicted 95 % half-width of its paired mode-2 change is at "
        "most half its predicted distance from the +1 dB gate, trying 1 to 4 x the plan's window "
        "(`acld_bringup.protocol.spillover_white_length`):",
        "",
    ]
    for group, chosen in sorted(lengths.items()):
        predicted = "; ".join(
            f"{LAW_LABELS.get(law, law)} {p['change_db']:+.2f} dB, half-width {p['half_width_db']:.2f} dB "
            f"at {p['seconds']:g} s"
            for law, p in (chosen.get("predictions") or {}).items()
        )
        verdict = (
            "the longest window does not meet the rule: the twin's change sits this near the gate"
            if chosen.get("capped")
            else f"x{chosen['factor']:g} of the plan's {chosen['nominal_s']:g} s"
        )
        out.append(f"- {group}: {chosen['white_s']:g} s ({verdict}); twin: {predicted}")
    return out


def loop_poles_section(model: Mapping[tuple[str, str], Mapping[str, Any]]) -> list[str]:
    """The twin's closed-loop poles near modes 1 and 2 with their shares of the response, per
    stack, treatment, temperature and law (:func:`acld_bringup.protocol.loop_pole_shares`)."""
    rows = []
    for (stack, treatment), document in sorted(model.items()):
        for temperature, laws in sorted(
            (document.get("twin_loop_poles") or {}).items(), key=lambda x: float(x[0])
        ):
            for law in (*SESSION_LAWS, *(law for law in laws if law not in SESSION_LAWS)):
                if law not in laws:
                    continue
                cells = [
                    ", ".join(
                        f"{p['frequency_hz']:.2f} Hz / {p['damping_ratio']:.3f} ({100 * p['share']:.0f} %)"
                        for p in mode
                    )
                    or "-"
                    for mode in laws[law][:2]
                ]
                rows.append(
                    f"| {stack} | {TREATMENT_LABELS.get(treatment, treatment)} | {float(temperature):g} | "
                    f"{LAW_LABELS.get(law, law)} | " + " | ".join(cells) + " |"
                )
    if not rows:
        return []
    return [
        "### The loops' poles near each mode (twin)",
        "",
        "One damping ratio per loop can mislead: a loop may split a mode into two poles. The twin's "
        "closed-loop poles within 0.6-1.6 x each open-loop mode's frequency, with each pole's share of the "
        "speaker -> tip response (frequency / damping ratio (share)):",
        "",
        "| stack | treatment | C | law | near mode 1 | near mode 2 |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def render_markdown(
    manifest: Mapping[str, Any],
    rows: Sequence[mx.SessionMetrics],
    claims: Sequence[Claim],
    figures: Mapping[str, Path],
    problems: Sequence[str],
    results: Path,
    captions: Mapping[str, str] | None = None,
    model: Mapping[tuple[str, str], Mapping[str, Any]] | None = None,
) -> str:
    """The report in Markdown; ``captions`` overrides :func:`figure_caption` per figure key;
    ``model`` is the model steps' evidence (the loops' poles)."""
    plan = manifest.get("plan", {})
    delay = plan.get("actuation_delay_s")
    out = ["# ACLD testbed: the paper's experiment, reproduced through the node graph", ""]
    out.append(
        f"{len(manifest.get('sessions', []))} sessions from "
        f"{len(manifest.get('runs', [])) or 'their'} graph runs (each run a bag under `bags/`; a "
        "closed-loop run plays white noise, then the sine at the first mode), "
        "in lockstep "
        f"({manifest.get('jobs', 1)} at a time); experiment wall time "
        f"{manifest.get('wall_s', float('nan')):.1f} s. "
        "Every number and curve below is computed from the bags (`metrics.json` holds them all), "
        "except the model rows (eq 18, the stability-constrained PD, design orders and norms), "
        "computed on the designs and the twin's model."
    )
    out.append("")
    out.append(
        f"Plan: treatments {', '.join(plan.get('treatments', []))}; temperatures "
        f"{', '.join(f'{t:g}' for t in plan.get('temperatures_c', []))} C; "
        f"stacks {', '.join(plan.get('stacks', []))}; "
        f"laws {', '.join(plan.get('laws', []))} (the PD at its own best at "
        f"{', '.join(f'{t:g}' for t in plan.get('own_best_temperatures_c', []))} C only); "
        f"speaker: white noise up to {plan.get('white_high_hz', float('nan')):g} Hz, then the sine at "
        "the first mode, at the amplitudes chosen per group (see Protocol; nominal white "
        f"{plan.get('speaker_amplitude_n', float('nan')):g} N RMS, sine "
        f"{plan.get('sine_amplitude_n', float('nan')):g} N); "
        f"session lengths (sim s) {plan.get('durations_s', {})}."
    )
    if delay is not None:
        out += ["", f"Actuation delay {1e3 * float(delay):g} ms, in the beam and in every design."]
    out += [
        "",
        "## Claims of the paper against this testbed",
        "",
        claims_table([c for c in claims if c.paper]),
    ]
    out += [
        "Each verdict is decided only when the 95 % interval of its metric lies wholly on one side of the "
        "gate's threshold; otherwise it is inconclusive and says why. Loop claims are judged on the "
        "equal-damping pair (H-infinity and the PD designed to the same 20 C first-mode damping); the "
        "PD at its own best is shown beside it. Damping intervals: the identification's 95 % intervals "
        "(the output-error fit's covariance, or the delete-one-block jackknife in closed loop); "
        "band-power and tone intervals: segment scatter and fit residual. Comparisons between sessions "
        "(attenuation, mode-2 change, H-infinity against a PD) are paired: the same seeds and the same "
        "force, the difference per unit force segment by segment, its mean and Student-t interval; "
        "ratios of identified dampings combine the intervals in quadrature. Model rows are exact "
        "computations on the designs and the twin.",
        "",
    ]
    observations = [c for c in claims if not c.paper]
    if observations:
        out += [
            "## Observations (checks of this testbed, not claims of the paper)",
            "",
            claims_table(observations, "observation"),
        ]
    out += protocol_section(manifest)
    out += ["## Results", "", results_table(rows)]
    out += [
        "Identified values carry their 95 % interval; the twin's are its own modes with the session's "
        "controller (sampled loop). Attenuation: against the open-loop session with the same treatment, "
        "temperature, stack and signal (same speaker seed), positive = quieter; sine sessions: tone "
        "amplitude at the drive frequency over the second half; white sessions: tip power within 0.8 to 1.2 "
        "times the twin's first-mode frequency. Mode-2 change: tip power within 0.85 to 1.15 times the "
        "twin's "
        "second-mode frequency, relative to open loop. Band SNR: structural power over the laser noise's "
        "power in the band. FRF peak: the model-free peak of the measured speaker -> tip transfer "
        "function in each mode's band against open loop's (4 blocks, delete-one-block jackknife of the "
        "paired difference; a peak narrower than a block's resolution is read low, so a reduction from "
        "a lightly damped open loop is an underestimate). Saturated samples: commands at the voltage limit.",
        "",
    ]
    out += loop_poles_section(model or {})
    widths = interval_widths(rows)
    if widths:
        out += [
            "### Damping intervals against the session lengths",
            "",
            "The session lengths aim at damping intervals within +-10 % for both modes; what each "
            "broadband session reached:",
            "",
            *widths,
            "",
        ]
    notes = notes_list(rows)
    if notes:
        out += ["### Why a metric is missing", "", *notes, ""]
    swap = [m for m in rows if m.kind == "swap"]
    if swap:
        out += ["## Live controller swap", ""]
        for m in swap:
            for segment in m.segments:
                if "law" in segment:
                    out.append(
                        f"- {LAW_LABELS.get(segment['law'], segment['law'])} from {segment['start_s']:g} s: "
                        f"tip RMS {1e3 * segment['tip_rms_m']:.3f} mm, "
                        f"voltage RMS {segment['voltage_rms_v']:.3g} V"
                    )
        out.append("")
    out += ["## Figures", ""]
    for key in sorted(figures, key=lambda k: (k.startswith("swap"), k.split("-")[0], "stiff" in k, k)):
        rel = os.path.relpath(figures[key], results)
        title = (captions or {}).get(key) or figure_caption(key)
        out += [f"### {title}", "", f"![{title}]({rel})", ""]
    if problems:
        out += ["## Problems", ""] + [f"- {p}" for p in problems] + [""]
    return "\n".join(out)


def render_html(markdown: str) -> str:
    """The report in HTML, rendered by a CommonMark parser with tables (``markdown-it-py``)."""

    body = MarkdownIt("commonmark", {"html": False}).enable("table").render(markdown)
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>ACLD testbed report</title>\n"
        "<style>body{font-family:sans-serif;max-width:1400px;margin:auto}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #999;padding:3px;"
        "vertical-align:top}img{max-width:100%}code{background:#f3f3f3}</style></head><body>\n"
        + body
        + "</body></html>\n"
    )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup report",
        description="Write RESULTS/report.md and its figures from the experiment's bags.",
    )
    parser.add_argument("--results", default="results", help="results directory (default results)")
    parser.add_argument("--jobs", type=int, default=2, help="processes computing the metrics (default 2)")
    parser.add_argument(
        "--summary",
        metavar="FILE",
        help="also write the claims, observations and protocol of the run to FILE (Markdown)",
    )
    args = parser.parse_args(argv)
    try:
        path = write_report(Path(args.results), max(1, args.jobs), args.summary)
    except (ExperimentError, FormatError, MetricsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
