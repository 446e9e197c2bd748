"""Your controllers in the experiment: ``experiment --law NAME=FILE`` and the report's section.

``--law lqg=lqg.npz`` (repeatable) adds the law of a controller file (YAML, ``.npz`` or
``.mat``, as :mod:`acld_controller.controller_file` reads them) to every closed-loop group of
the experiment's plan: one more graph run per stack, treatment and temperature, with the same
speaker force and seeds as the group's built-in laws (the amplitudes are chosen from the
built-in laws only, so the paper's sessions do not change), the controller node starting on
the file's law. :func:`parse_law_options` checks every option before any session runs: the
name (:data:`acld_core.contract.LAW_NAME_PATTERN`, not a name of the experiment's own), the
file (read, discretized at the node's period, and stabilizing the design model of every stack
and treatment of the plan, as the node checks it), and that the file's law has that name.

The report's "Your controllers" section (:func:`report_section`) shows each of them beside
H-infinity and the PD at its own best of the same group, from the bags as every session: the
identified damping of modes 1 and 2 and the model-free FRF peak change at each mode against
open loop (95 % intervals), the band RMS at each mode, the actuator voltage's RMS and the
fraction of its samples at the limit, and the paired difference of the response per unit
force against H-infinity and against the PD (same seeds, segment by segment), with one figure
per group drawing them beside open loop, the PD and H-infinity. The paper's claims are judged
on the paper's laws only: these sessions are no part of them.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from acld_bringup import evidence
from acld_bringup import metrics as mx
from acld_bringup.labels import LAW_LABELS, LAW_STYLES, TREATMENT_LABELS
from acld_bringup.markdown_sections import insert_section
from acld_controller.bank import check_controller_file
from acld_controller.design import built_in_plant
from acld_controller.loop import sampled_design_plant
from acld_core.aligned_signals import AlignedSignals
from acld_core.contract import CONTROLLERS, DESIGN_TEMPERATURE_C, LAW_NAME_PATTERN, SAMPLE_PERIOD_S

__all__ = ["LawOptionError", "insert_section", "parse_law_options", "report_section"]

#: Names a law of yours cannot take: the experiment's own law labels and session words.
RESERVED_NAMES = frozenset((*CONTROLLERS, *LAW_LABELS, "excite", "impulse"))
#: The built-in laws each of yours is compared with, paired (H-infinity, the PD at its own best).
REFERENCE_LAWS = ("hinf", "pd")
#: Line colours of your laws in the figures, in order (the built-in laws keep theirs).
COLOURS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
#: The section's heading.
HEADING = "## Your controllers"


class LawOptionError(ValueError):
    """A ``--law`` option that cannot run (the message is the one line the user sees)."""


def parse_law_options(
    texts: Sequence[str],
    beams: Sequence[tuple[str, str]],
    actuation_delay_s: float,
    dt: float = SAMPLE_PERIOD_S,
) -> tuple[tuple[str, str], ...]:
    """``(name, absolute file path)`` of each ``--law NAME=FILE``, checked.

    Parameters
    ----------
    texts : sequence of str
        The options' values, ``NAME=FILE``.
    beams : sequence of (stack, treatment)
        The plan's beams: the law must stabilize the 20 C design model of each (the check the
        controller node makes when it loads the file).
    actuation_delay_s : float
        The plan's actuation delay, s (part of the design model).
    dt : float
        The node's sample period, s.

    Raises
    ------
    LawOptionError
        With one line saying what is wrong with which option.
    """
    out: list[tuple[str, str]] = []
    plants: dict[tuple[str, str], Any] = {}
    for text in texts:
        name, sep, file = text.partition("=")
        if not sep or not name or not file:
            raise LawOptionError(f"--law expects NAME=FILE such as lqg=lqg.npz, got {text!r}")
        if not re.fullmatch(LAW_NAME_PATTERN, name):
            raise LawOptionError(
                f"--law {text}: the name must match {LAW_NAME_PATTERN} (a letter, then letters, digits, "
                f"_ - or ., at most 64 characters), got {name!r}"
            )
        if name in RESERVED_NAMES:
            raise LawOptionError(
                f"--law {text}: {name!r} is a name of the experiment's own laws "
                f"({', '.join(sorted(RESERVED_NAMES))}); give yours another"
            )
        if any(name == seen for seen, _ in out):
            raise LawOptionError(f"--law {text}: the name {name!r} is given twice")
        path = Path(file).expanduser().resolve()
        for beam in beams:
            if beam not in plants:
                plants[beam] = sampled_design_plant(
                    built_in_plant(beam[1], DESIGN_TEMPERATURE_C, beam[0]), dt, actuation_delay_s
                )
            checked = check_controller_file(str(path), dt, plants[beam])
            if isinstance(checked, str):
                raise LawOptionError(f"--law {text} ({beam[0]} stack, {beam[1]}): {checked}")
            if checked.law != name:
                raise LawOptionError(
                    f"--law {text}: the file's law is named {checked.law!r}, not {name!r} "
                    f"(write --law {checked.law}={file}, or save the file with law={name!r})"
                )
        out.append((name, str(path)))
    return tuple(out)


# --------------------------------------------------------------------------------------------
# The report's section


def user_laws(manifest: Mapping[str, Any]) -> dict[str, str]:
    """``{name: controller file}`` of the run's laws of yours (none in a run without them)."""
    return dict((manifest.get("plan") or {}).get("user_laws") or {})


def _cell(value: Any, spec: str, scale: float = 1.0) -> str:
    if isinstance(value, evidence.Interval):
        return f"{value.value * scale:{spec}} [{value.low * scale:{spec}}, {value.high * scale:{spec}}]"
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value * scale:{spec}}"


def band_rms_um(power: evidence.Interval | None) -> str:
    """A band power (m^2, with its interval) as an RMS, um, with the interval's square roots."""
    if power is None:
        return "-"
    root = [1e6 * math.sqrt(max(v, 0.0)) for v in (power.value, power.low, power.high)]
    return f"{root[0]:.3g} [{root[1]:.3g}, {root[2]:.3g}]"


def clipped_fraction(m: mx.SessionMetrics) -> float | None:
    """Fraction of the window's voltage samples at the limit (None when the limit is unknown)."""
    if m.saturation_count is None or m.samples <= 0:
        return None
    return m.saturation_count / m.samples


def paired_vs(m: mx.SessionMetrics, reference: mx.SessionMetrics | None) -> evidence.Interval | None:
    """``m``'s response per unit force minus ``reference``'s, dB (negative: ``m`` quieter),
    paired segment by segment: the mode-1 band of a white window, the tone of a sine one."""
    if reference is None:
        return None
    what = "tone" if m.signal == "sine" else "first_band"
    return mx.paired_response_db(m, reference, what)


def _group(m: mx.SessionMetrics) -> tuple[str, str, float]:
    return (m.stack, m.treatment, m.temperature_c)


def comparison_rows(rows: Sequence[mx.SessionMetrics], laws: Sequence[str]) -> list[str]:
    """Markdown rows: each closed-loop window of a law of yours, with H-infinity and the PD at
    its own best of the same group and signal before it."""
    closed = [m for m in rows if m.kind == "closed_loop"]
    find = {(_group(m), m.signal, m.law): m for m in closed}
    out = []
    for m in sorted(
        (m for m in closed if m.law in laws), key=lambda m: (_group(m), m.signal, laws.index(m.law))
    ):
        group = _group(m)
        for law in (*REFERENCE_LAWS, m.law):
            s = find.get((group, m.signal, law))
            if s is None or (law in REFERENCE_LAWS and any(r.startswith(f"| {s.name} |") for r in out)):
                continue
            versus = [paired_vs(s, find.get((group, m.signal, ref))) if law not in REFERENCE_LAWS else None
                      for ref in REFERENCE_LAWS]  # fmt: skip
            out.append(
                f"| {s.name} | {LAW_LABELS.get(s.law, s.law)} "
                f"| {_cell(s.first_mode_damping, '.4f')} | {_cell(s.second_mode_damping, '.4f')} "
                f"| {_cell(s.peak_reduction_db, '+.1f')} / {_cell(s.mode2_peak_change_db, '+.1f')} "
                f"| {_cell(s.attenuation_db, '+.1f')} "
                f"| {band_rms_um(s.first_band_power_m2)} / {band_rms_um(s.second_band_power_m2)} "
                f"| {_cell(s.voltage_rms_v, '.3g')} | {_cell(clipped_fraction(s), '.2g')} "
                f"| {_cell(versus[0], '+.1f')} | {_cell(versus[1], '+.1f')} |"
            )
    return out


def figure_group(
    path: Path,
    stack: str,
    treatment: str,
    temperature_c: float,
    laws: Sequence[str],
    signals: Mapping[str, AlignedSignals],
    by_name: Mapping[str, mx.SessionMetrics],
    pyplot: Callable[[], Any],
    save: Callable[[Any, Path], Path],
) -> Path | None:
    """Your laws beside open loop, the PD at its own best and H-infinity in one group: the tip
    response to the sine at the first mode (its last 2 s) and the Welch spectrum of the white
    window, as Figures 14 to 17 draw them; ``pyplot()`` and ``save(fig, path)`` are the
    report's figure helpers."""
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1, 1.4]})
    drawn = False
    styles = {law: (LAW_STYLES[law].color, LAW_STYLES[law].line) for law in ("off", *REFERENCE_LAWS)}
    styles.update({law: (COLOURS[i % len(COLOURS)], "-") for i, law in enumerate(laws)})
    for law, (color, line) in styles.items():
        label = LAW_LABELS.get(law, law)
        sine = mx.session_name_for(stack, treatment, temperature_c, law, "sine")
        white = mx.session_name_for(stack, treatment, temperature_c, law, "white")
        if sine in signals:
            s = signals[sine]
            keep = s.time_s >= s.time_s[-1] - 2.0
            attenuation = by_name[sine].attenuation_db if sine in by_name else None
            text = label + (f" ({attenuation.value:+.1f} dB)" if attenuation is not None else "")
            ax1.plot(s.time_s[keep] - s.time_s[keep][0], 1e3 * s.tip_m[keep], line, color=color, label=text)
            drawn = True
        if white in signals:
            s = signals[white]
            f, p, _ = evidence.spectrum(s.tip_m, s.dt)
            zeta = by_name[white].first_mode_damping if white in by_name else None
            text = label + (f" (zeta1 {zeta.value:.3f})" if zeta is not None else "")
            ax2.loglog(f[1:], p[1:], line, color=color, label=text, lw=1.1 if law in laws else 0.9)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax1.set(xlabel="time in the last 2 s of the sine window (s)", ylabel="tip displacement (mm)")
    ax2.set(xlabel="frequency (Hz)", ylabel="tip displacement PSD (m^2/Hz)", xlim=(1.0, 100.0))
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    where = f"{TREATMENT_LABELS.get(treatment, treatment)}, {temperature_c:g} C, {stack} stack"
    fig.suptitle(f"Your controllers beside open loop, PD and H-infinity - {where}")
    fig.tight_layout()
    return save(fig, path)


def report_section(
    results: Path,
    manifest: Mapping[str, Any],
    rows: Sequence[mx.SessionMetrics],
    signals: Mapping[str, AlignedSignals],
    problems: list[str],
    pyplot: Callable[[], Any] | None = None,
    save: Callable[[Any, Path], Path] | None = None,
) -> list[str]:
    """The "Your controllers" section in Markdown lines (empty without laws of yours); its
    figures go to ``results/figures`` (drawn with the report's ``pyplot`` and ``save``; none
    without them), a figure that cannot be drawn is a line in ``problems``."""
    files = user_laws(manifest)
    if not files:
        return []
    laws = list(files)
    table = comparison_rows(rows, laws)
    out = [
        HEADING,
        "",
        "Your laws (`experiment --law NAME=FILE`), each in every closed-loop group of the plan with the "
        "same speaker force and seeds as the built-in laws, beside H-infinity and the PD at its own best; "
        "from the bags, as every session. No claim of the paper rests on them.",
        "",
        *(f"- {name}: `{path}`" for name, path in files.items()),
        "",
    ]
    if not table:
        out += ["No session of your laws has metrics (see Problems).", ""]
        return out
    out += [
        "| session | law | zeta1 | zeta2 | FRF peak lower at mode 1 / higher at mode 2 (dB) "
        "| attenuation at mode 1 (dB) | band RMS mode 1 / 2 (um) | V RMS (V) | clipped fraction "
        "| minus H-infinity (dB, paired) | minus PD (dB, paired) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *table,
        "",
        "95 % intervals in brackets. Damping: identified from the window (closed loop: the delete-one-block "
        "jackknife). FRF peak and attenuation: against the group's open loop, positive = lower. Band RMS: "
        "the tip's RMS within 0.8-1.2 x the twin's first mode and 0.85-1.15 x its second. Clipped fraction: "
        "voltage samples at the limit. Minus H-infinity / PD: this law's response per unit force minus "
        "theirs (mode-1 band of the white window, tone of the sine window), paired segment by segment; "
        "negative = quieter than they are.",
        "",
    ]
    by_name = {m.name: m for m in rows}
    figures = results / "figures"
    groups = sorted({_group(m) for m in rows if m.kind == "closed_loop" and m.law in laws})
    for stack, treatment, temperature in groups if pyplot is not None and save is not None else []:
        name = f"your-controllers-{stack}-{treatment}-{temperature:.0f}C.png"
        try:
            path = figure_group(
                figures / name, stack, treatment, temperature, laws, signals, by_name, pyplot, save
            )
        except Exception as err:  # a figure that cannot be drawn is reported, the rest go on
            problems.append(f"figure {name}: {type(err).__name__}: {err}")
            continue
        if path is not None:
            title = (
                f"Your controllers, {TREATMENT_LABELS.get(treatment, treatment)}, {temperature:g} C, "
                f"{stack} stack"
            )
            out += [f"### {title}", "", f"![{title}]({os.path.relpath(path, results)})", ""]
    return out
