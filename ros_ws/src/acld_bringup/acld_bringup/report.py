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
import html
import json
import math
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup import metrics as mx
from acld_bringup.errors import ExperimentError, MetricsError
from acld_core.contract import ACTIVE_TREATMENTS, SPEAKER_FORCE
from acld_core.errors import FormatError, SignalError
from acld_core.formats import read_manifest
from acld_core.signals import AlignedSignals

LAW_LABELS = {"off": "open loop", "pd": "PD", "hinf": "H-infinity", "none": "no controller", "swap": "swap"}
LAW_STYLES = {"off": ("0.45", "-"), "pd": ("tab:orange", "--"), "hinf": ("tab:blue", "-")}
TREATMENT_LABELS = {"acld": "ACLD", "acpcld": "AC/PCLD", "pcld": "PCLD", "bare": "bare"}
#: Figures 14 to 17 of the paper: (figure number, treatment, temperature in C).
CLOSED_LOOP_FIGURES = ((14, "acld", 20.0), (15, "acpcld", 20.0), (16, "acld", 50.0), (17, "acpcld", 50.0))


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
    from acld_plant.beam import beam_model, vibration_modes

    try:
        modes = vibration_modes(beam_model(treatment=treatment, temperature_c=temperature_c, stack=stack))
    except (ValueError, OSError):
        return None, None
    frequencies = [mode.frequency_hz for mode in modes[:2]]
    frequencies += [None] * (2 - len(frequencies))
    return frequencies[0], frequencies[1]


def compute_metrics(results: Path, manifest: Mapping[str, Any]):
    """Metrics of every recorded session (open-loop sessions first, as references).

    Returns the metrics, a list of problems (sessions whose bag could not be used) and the
    loaded ``{name: (AlignedSignals, params)}`` (each cut to the session's nominal length).
    """
    entries = [s for s in manifest.get("sessions", []) if s.get("status") == 0]
    problems = [
        f"{s['name']}: session failed (status {s.get('status')})" for s in manifest.get("sessions", [])
        if s.get("status") != 0
    ]  # fmt: skip
    loaded: dict[str, tuple[AlignedSignals, dict]] = {}
    bags: dict[str, tuple[AlignedSignals, dict]] = {}
    for entry in entries:
        bag = results / entry["bag"]
        try:
            if entry["bag"] not in bags:
                bags[entry["bag"]] = (mx.load_session(bag), mx.read_session_params(bag))
            signals, params = bags[entry["bag"]]
            if entry.get("window_s"):
                signals = signals.window(*(float(t) for t in entry["window_s"]))
            elif entry.get("duration_s"):
                signals = signals.first(float(entry["duration_s"]))
            loaded[entry["name"]] = (signals, params)
        except (MetricsError, SignalError) as err:
            problems.append(f"{entry['name']}: {err}")
    out: list[mx.SessionMetrics] = []
    ordered = sorted(
        (e for e in entries if e["name"] in loaded),
        key=lambda e: (
            0 if e.get("law") in ("off", None) and e.get("kind") == "closed_loop" else 1,
            e["name"],
        ),
    )
    # Open-loop white sessions first: they are the references of the others.
    ordered.sort(key=lambda e: 0 if e.get("law") == "off" and e.get("signal") == "white" else 1)
    for entry in ordered:
        signals, params = loaded[entry["name"]]
        f1, f2 = twin_mode_frequencies(entry["stack"], entry["treatment"], float(entry["temperature_c"]))
        m = mx.session_metrics(
            entry["name"],
            signals,
            params,
            kind=entry["kind"],
            first_mode_hz=f1,
            second_mode_hz=f2,
            swaps=[tuple(s) for s in entry.get("swaps", [])],
            signal=entry.get("signal"),
        )
        out.append(m)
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
    from acld_plant.viscoelastic import MATERIALS, complex_shear_modulus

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
    from acld_plant.beam import beam_model

    plt = _pyplot()
    frequency = np.logspace(0, 2, 400)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for treatment, color in (("acld", "tab:blue"), ("acpcld", "tab:red")):
        for temperature, style in ((20.0, "-"), (50.0, "--")):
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


def figure_identified_tf(figures: Path, identified: Mapping[str, Path], stack: str) -> dict[str, Path]:
    """Figure 9: open-loop transfer functions identified by ERA against the model (20 C), one
    figure per treatment, drawn by the identification package's plot."""
    from acld_core.formats import read_plant
    from acld_identification.plots import frequency_responses
    from acld_plant.beam import beam_model

    out = {}
    for treatment in ACTIVE_TREATMENTS:
        if treatment not in identified:
            continue
        plant = read_plant(identified[treatment])
        reference = beam_model(treatment, 20.0, stack)
        path = figures / f"fig09-identified-tf-{treatment}-{stack}.png"
        frequency_responses(path, plant, reference, f_max_hz=95.0)
        out[treatment] = path
    return out


def figure_closed_loop(
    path: Path,
    figure: int,
    treatment: str,
    temperature_c: float,
    stack: str,
    sessions: Mapping[str, AlignedSignals],
    by_name: Mapping[str, mx.SessionMetrics],
) -> Path | None:
    """Figures 14 to 17: tip response, time (sine at the first mode) and spectrum (white)."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    drawn = False
    for law in ("off", "pd", "hinf"):
        color, style = LAW_STYLES[law]
        sine = mx.session_name_for(stack, treatment, temperature_c, law, "sine")
        white = mx.session_name_for(stack, treatment, temperature_c, law, "white")
        if sine in sessions:
            s = sessions[sine]
            t = s.time_s
            keep = t >= t[-1] - 3.0
            label = LAW_LABELS[law]
            if by_name[sine].attenuation_db is not None and law != "off":
                label += f" ({by_name[sine].attenuation_db:+.1f} dB)"
            ax1.plot(t[keep], 1e3 * s.tip_m[keep], style, color=color, label=label, lw=1.2)
            drawn = True
        if white in sessions:
            s = sessions[white]
            f, p = mx.spectrum(s.tip_m, s.dt)
            label = LAW_LABELS[law]
            m = by_name[white]
            if m.first_mode_damping is not None:
                label += f" (zeta1 {m.first_mode_damping:.3f})"
            ax2.semilogx(f[1:], 10 * np.log10(p[1:]), style, color=color, label=label, lw=1.2)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    drive = next(
        (
            m.drive_frequency_hz
            for n, m in by_name.items()
            if n.startswith(f"{stack}-{treatment}-{temperature_c:.0f}C-") and m.drive_frequency_hz
        ),
        None,
    )  # fmt: skip
    ax1.set(
        xlabel="time (s)",
        ylabel="tip displacement (mm)",
        title=f"speaker sine at the first mode ({drive:.2f} Hz)" if drive else "speaker sine",
    )
    ax2.set(
        xlabel="frequency (Hz)", ylabel="tip displacement PSD (dB re 1 m^2/Hz)", title="speaker white noise"
    )
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(
        f"Figure {figure} - {TREATMENT_LABELS[treatment]} closed-loop response, H-infinity and PD "
        f"({temperature_c:g} C, {stack} stack)"
    )
    fig.tight_layout()
    return _save(fig, path)


def figure_effort(
    path: Path, sessions: Mapping[str, AlignedSignals], names: Mapping[str, str]
) -> Path | None:
    """Figure 18: control voltage of the H-infinity loops of ACLD and AC/PCLD after the same
    impulse into the controller's input."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    drawn = False
    for treatment, color in (("acld", "tab:blue"), ("acpcld", "tab:red")):
        name = names.get(treatment)
        if name not in sessions:
            continue
        s = sessions[name]
        t = s.time_s - s.time_s[0]
        ax1.plot(
            t,
            s.voltage_v,
            color=color,
            label=f"{TREATMENT_LABELS[treatment]} (RMS {mx.rms(s.voltage_v):.3g} V)",
        )
        ax2.plot(t, 1e6 * s.tip_m, color=color, label=TREATMENT_LABELS[treatment])
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax1.set(
        ylabel="control voltage (V)",
        title="Figure 18 - H-infinity control effort (same impulse into the controller)",
    )
    ax2.set(xlabel="time (s)", ylabel="tip displacement (um)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend()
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
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if scale != 1.0:
        value = value * scale
    return f"{value:{spec}}"


def results_table(rows: Sequence[mx.SessionMetrics]) -> str:
    """Markdown table of the sessions' metrics."""
    header = (
        "| session | treatment | T (C) | stack | law | signal | f1 (Hz) | zeta1 | attenuation at mode 1 (dB) "
        "| mode-2 change (dB) | tip RMS (mm) | tip peak (mm) | V RMS (V) | V peak (V) | saturated samples |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for m in rows:
        lines.append(
            f"| {m.name} | {TREATMENT_LABELS.get(m.treatment, m.treatment)} | {m.temperature_c:g} "
            f"| {m.stack} "
            f"| {LAW_LABELS.get(m.law, m.law)} | {m.signal} | {_cell(m.first_mode_hz, '.2f')} "
            f"| {_cell(m.first_mode_damping, '.4f')} | {_cell(m.attenuation_db, '+.1f')} "
            f"| {_cell(m.mode2_change_db, '+.1f')} "
            f"| {_cell(m.tip_rms_m, '.3f', 1e3)} | {_cell(m.tip_peak_m, '.3f', 1e3)} "
            f"| {_cell(m.voltage_rms_v, '.3g')} "
            f"| {_cell(m.voltage_peak_v, '.3g')} | {_cell(m.saturation_count, 'd')} |"
        )
    return header + "\n".join(lines) + "\n"


def claims_table(claims: Sequence[mx.Claim]) -> str:
    verdict = {True: "agrees", False: "does not agree", None: "not measured"}
    lines = ["| claim of the paper | stack | measured here | verdict |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.claim} | {c.stack} | {c.measured} | {verdict[c.agrees]} |")
    return "\n".join(lines) + "\n"


def _design_orders(manifest: Mapping[str, Any], stack: str) -> dict[str, tuple[int | None, int | None]]:
    orders = {}
    for key, record in (manifest.get("designs") or {}).items():
        parts = key.split("-")
        if len(parts) == 3 and parts[0] == stack and parts[2] == "hinf" and record.get("status") == 0:
            result = record.get("result") or {}
            orders[parts[1]] = (result.get("full_order"), result.get("reduced_order"))
    return orders


def _identified_plants(results: Path, manifest: Mapping[str, Any], stack: str) -> dict[str, Path]:
    out = {}
    for key, record in (manifest.get("identified") or {}).items():
        # era-<stack>-<treatment>
        parts = key.split("-")
        if record.get("status") == 0 and len(parts) == 3 and parts[1] == stack:
            out[parts[2]] = _resolve(results, record["files"]["plant"])
    return out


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


def first_mode_gap_db(identified: Mapping[str, Path]) -> dict[str, float | None]:
    """ACLD minus AC/PCLD peak gain (dB) near the first mode of the identified plants, per input."""
    from acld_core.formats import read_plant

    if not {"acld", "acpcld"} <= set(identified):
        return {}
    peaks: dict[str, dict[str, float]] = {}
    for treatment in ACTIVE_TREATMENTS:
        plant = read_plant(identified[treatment])
        frequency = np.linspace(*mx.FIRST_MODE_BAND_HZ, 600)
        response = np.abs(plant.frequency_response(frequency)[0])
        peaks[treatment] = {
            name.split("_")[0 if name == SPEAKER_FORCE.name else 1]: float(20 * np.log10(response[k].max()))
            for k, name in enumerate(plant.inputs)
        }
    gap: dict[str, float | None] = {}
    for name in ("voltage", "speaker"):
        if name in peaks["acld"] and name in peaks["acpcld"]:
            gap[name] = peaks["acld"][name] - peaks["acpcld"][name]
    return gap


def write_report(results: str | os.PathLike, figures_only: bool = False) -> Path:
    """Compute everything from the bags under ``results`` and write the report; its path."""

    results = Path(results)
    manifest = read_manifest(results)
    rows, problems, loaded = compute_metrics(results, manifest)
    (results / "metrics.json").write_text(json.dumps([m.as_dict() for m in rows], indent=1), encoding="utf-8")
    by_name = {m.name: m for m in rows}
    signals = {name: data for name, (data, _) in loaded.items() if name in by_name}
    figures = results / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    stacks = [s for s in manifest.get("plan", {}).get("stacks", []) if any(m.stack == s for m in rows)]
    made: dict[str, Path] = {}

    def attempt(key: str, make) -> None:
        try:
            path = make()
        except Exception as err:  # a figure that cannot be drawn is reported, the rest go on
            problems.append(f"figure {key}: {type(err).__name__}: {err}")
            return
        if path is not None:
            made[key] = path

    attempt("fig06", lambda: figure_core_modulus(figures / "fig06-core-modulus.png"))
    claims: list[mx.Claim] = []
    for stack in stacks:
        attempt(
            f"fig07-{stack}",
            lambda stack=stack: figure_model_tf(figures / f"fig07-model-tf-{stack}.png", stack),
        )
        identified = _identified_plants(results, manifest, stack)
        try:
            for treatment, path in figure_identified_tf(figures, identified, stack).items():
                made[f"fig09-{treatment}-{stack}"] = path
        except Exception as err:
            problems.append(f"figure 9 ({stack}): {type(err).__name__}: {err}")
        for number, path in copy_design_plots(results, figures, f"{stack}-acld-hinf").items():
            made[f"fig{number}-{stack}"] = path
        for number, treatment, temperature in CLOSED_LOOP_FIGURES:
            attempt(
                f"fig{number}-{stack}",
                lambda n=number, tr=treatment, te=temperature, st=stack: figure_closed_loop(
                    figures / f"fig{n}-{tr}-{te:.0f}C-{st}.png", n, tr, te, st, signals, by_name
                ),
            )
        gap: dict[str, float | None] = {}
        try:
            gap = first_mode_gap_db(identified)
        except Exception as err:
            problems.append(f"first-mode gap ({stack}): {err}")
        claims += mx.evaluate_claims(rows, stack, _design_orders(manifest, stack), gap)
    effort_names = {m.treatment: m.name for m in rows if m.kind == "effort"}
    attempt("fig18", lambda: figure_effort(figures / "fig18-control-effort.png", signals, effort_names))
    for m in rows:
        if m.kind == "swap":
            entry = next(e for e in manifest["sessions"] if e["name"] == m.name)
            attempt(
                "swap",
                lambda m=m, entry=entry: figure_swap(
                    figures / "swap-session.png", signals[m.name], m, entry["swaps"]
                ),
            )
    text = render_markdown(manifest, rows, claims, made, problems, results)
    path = results / "report.md"
    path.write_text(text, encoding="utf-8")
    (results / "report.html").write_text(render_html(text), encoding="utf-8")
    return path


FIGURE_TITLES = {
    "fig06": "Figure 6 - complex modulus of the viscoelastic core",
    "fig07": "Figure 7 - model transfer functions at 20 and 50 C",
    "fig09": "Figure 9 - open-loop transfer functions identified by ERA against the model",
    "fig10": "Figure 10 - weighting functions of the H-infinity design (ACLD)",
    "fig11": "Figure 11 - H-infinity and PD controllers (ACLD)",
    "fig12": "Figure 12 - simulated damping with the two controllers (ACLD)",
    "fig13": "Figure 13 - multiplicative uncertainty bound (ACLD)",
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


def render_markdown(
    manifest: Mapping[str, Any],
    rows: Sequence[mx.SessionMetrics],
    claims: Sequence[mx.Claim],
    figures: Mapping[str, Path],
    problems: Sequence[str],
    results: Path,
) -> str:
    plan = manifest.get("plan", {})
    out = ["# ACLD testbed: the paper's experiment, reproduced through the node graph", ""]
    out.append(
        f"{len(manifest.get('sessions', []))} sessions from "
        f"{len(manifest.get('runs', [])) or 'their'} graph runs (each run a bag under `bags/`; a "
        "closed-loop run plays white noise, then the sine at the first mode), "
        "in lockstep "
        f"({manifest.get('jobs', 1)} at a time); experiment wall time "
        f"{manifest.get('wall_s', float('nan')):.1f} s. "
        "Every number and curve below is computed from the bags (`metrics.json` holds them all)."
    )
    out.append("")
    out.append(
        f"Plan: treatments {', '.join(plan.get('treatments', []))}; temperatures "
        f"{', '.join(f'{t:g}' for t in plan.get('temperatures_c', []))} C; "
        f"stacks {', '.join(plan.get('stacks', []))}; "
        f"laws {', '.join(plan.get('laws', []))}; speaker signals {', '.join(plan.get('signals', []))}; "
        f"session lengths (sim s) {plan.get('durations_s', {})}."
    )
    out += ["", "## Claims of the paper against this testbed", "", claims_table(claims)]
    out += [
        "How each verdict is decided: damping from OKID/ERA on the white-noise sessions (ratio > 2 for both "
        "controllers on ACLD); spillover when the PD loop's tip power in the second-mode band exceeds "
        "open loop; the 50 C claim on the sine sessions at the first mode (PD below 0 dB, H-infinity "
        "above); effort when the RMS voltage ratio is within 0.3 to 0.7; the 20 dB gap within 14 to 26 dB "
        "on the identified tip/voltage "
        "transfer functions; model orders exactly 13 and 2.",
        "",
    ]
    out += ["## Results", "", results_table(rows)]
    out += [
        "Attenuation: against the open-loop session with the same treatment, temperature, stack and signal "
        "(same speaker seed), positive = quieter; sine sessions: tone amplitude at the drive frequency "
        "over the "
        "second half; white sessions: tip power within 0.8 to 1.2 times the open-loop first-mode frequency. "
        "Mode-2 change: tip power within 0.85 to 1.15 times the second-mode frequency, relative to "
        "open loop. "
        "Saturated samples: commands at the voltage limit.",
        "",
    ]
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
        title = figure_caption(key)
        out += [f"### {title}", "", f"![{title}]({rel})", ""]
    if problems:
        out += ["## Problems", ""] + [f"- {p}" for p in problems] + [""]
    return "\n".join(out)


def render_html(markdown: str) -> str:
    """A plain HTML rendering of the report (headings, tables, images, paragraphs)."""
    body: list[str] = []
    table: list[str] = []

    def flush_table() -> None:
        if not table:
            return
        rows = [
            r.strip().strip("|").split("|") for r in table if not set(r.replace("|", "").strip()) <= {"-"}
        ]
        body.append("<table border='1' cellspacing='0' cellpadding='3'>")
        for i, cells in enumerate(rows):
            tag = "th" if i == 0 else "td"
            body.append("<tr>" + "".join(f"<{tag}>{html.escape(c.strip())}</{tag}>" for c in cells) + "</tr>")
        body.append("</table>")
        table.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush_table()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("!["):
            alt, _, src = line[2:].partition("](")
            body.append(
                f"<p><img src='{html.escape(src.rstrip(')'))}' alt='{html.escape(alt)}' width='900'></p>"
            )
        elif line.startswith("- "):
            body.append(f"<li>{html.escape(line[2:])}</li>")
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    flush_table()
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>ACLD testbed report</title></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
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
    args = parser.parse_args(argv)
    try:
        path = write_report(Path(args.results))
    except (ExperimentError, FormatError, MetricsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
