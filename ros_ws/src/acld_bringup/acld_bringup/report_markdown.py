"""The report's text: the results, claims and interval tables, the protocol, spillover-length
and loop-poles sections, the whole report in Markdown (:func:`render_markdown`) and HTML
(:func:`render_html`), and the run summary ``report --summary`` writes (:func:`render_summary`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from markdown_it import MarkdownIt

from acld_bringup import evidence
from acld_bringup import metrics as mx
from acld_bringup.claims import Claim
from acld_bringup.labels import LAW_LABELS, SESSION_LAWS, TREATMENT_LABELS
from acld_bringup.report_figures import figure_caption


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
