"""``ros2 run acld_plant model``: build the beam model, print its modes, write plant.yaml and figures.

Examples::

    ros2 run acld_plant model --treatment acld --temperature 20 --json
    ros2 run acld_plant model --treatment acld --temperature 20 --out plant.yaml
    ros2 run acld_plant model --treatment acld acpcld --temperature 20 50 --bode fig7.png
    ros2 run acld_plant model --modulus-plot fig6.png
    ros2 run acld_plant model --compare-paper
    ros2 run acld_plant model --sensitivity --stack stiff --authority-plot authority.png
    ros2 run acld_plant model --study --out study/            # what would it take (figure, table)
    ros2 run acld_plant model --study --sweep h2=5e-4,2e-3,4e-3 g=0.3,1 --json

With ``--json`` the standard output is one JSON document: for one treatment and one
temperature the contract's keys ``treatment``, ``temperature_c``, ``n_states``, ``modes``
(poles with damping ratio 0.5 or more are not listed: see
``acld_plant.beam.vibration_modes``), plus ``stack``, ``n_elements``, ``tip_mass_kg``,
``core_model``, ``voltage_gain_db``, ``speaker_gain_db``, ``shear_lag_length_m``; for
several, ``{"models": [...]}`` of such objects. Exit status 2 for bad arguments (argparse)
or a refused model (message on stderr).

``--study`` runs the what-would-it-take study (model only, no nodes): the default maps of
``default_sweeps``, or with ``--sweep KEY=V1,V2 ...`` one grid around ``--stack`` (at most two
parameters with several values). It prints the table (or with ``--json`` the whole study
document) and with ``--out DIR`` writes ``DIR/study.png`` (the maps), ``DIR/study.md`` (the
table) and ``DIR/study.json``. Progress goes to stderr (tqdm).

The study designs PD controllers, so it belongs to ``acld_controller`` (``acld_controller.study``),
which builds on this package; this package does not import it. The command finds the study
through the entry point ``study`` of the group :data:`STUDY_GROUP` (registered in
acld_controller's ``setup.py``), as ``ros2`` finds its verbs. When no installed package
provides it, ``--study`` is refused with one line naming the package to install (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import numpy as np

from acld_core.contract import ACTIVE_TREATMENTS, CONTROL_VOLTAGE, SPEAKER_FORCE, TREATMENTS
from acld_core.errors import AcldCoreError
from acld_core.formats import write_plant
from acld_core.linsys import PlantModel
from acld_plant.beam import (
    beam_model,
    first_mode_gain_db,
    paper_comparison,
    shear_lag_length,
    temperature_sensitivity,
    vibration_modes,
)
from acld_plant.errors import AcldPlantError
from acld_plant.viscoelastic import SERIES_KINDS

#: Entry point group of the study ``--study`` runs, and the entry point's name in it.
STUDY_GROUP = "acld_plant.model_study"
STUDY_ENTRY_POINT = "study"
#: The package that provides the study (named when none is installed).
STUDY_PACKAGE = "acld_controller"
#: What the command uses of the study.
STUDY_INTERFACE = ("parse_sweep", "default_sweeps", "run_study", "StudyError", "value_text", "axis_name")


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``model``."""
    parser = argparse.ArgumentParser(
        prog="model",
        description="Finite-element model of the ACLD / AC-PCLD beam as a continuous-time state space.",
    )
    parser.add_argument("--treatment", nargs="+", default=["acld"], choices=TREATMENTS, help="treatment(s)")
    parser.add_argument(
        "--temperature", nargs="+", type=float, default=[20.0], metavar="C", help="core temperature(s), C"
    )
    parser.add_argument("--stack", default="paper", help="paper, stiff or a stack file (YAML)")
    parser.add_argument("--elements", type=int, default=5, metavar="N", help="number of finite elements")
    parser.add_argument("--tip-mass", type=float, metavar="KG", help="tip mass, kg (default: calibrated)")
    parser.add_argument("--core-model", default="adf", choices=SERIES_KINDS, help="core realization")
    parser.add_argument("--out", type=Path, help="write the plant file (one treatment and temperature only)")
    parser.add_argument("--bode", type=Path, metavar="FIG", help="Bode plot from both inputs (PNG/PDF/SVG)")
    parser.add_argument("--modulus-plot", type=Path, metavar="FIG", help="core modulus, loss factor (Fig. 6)")
    parser.add_argument("--compare-paper", action="store_true", help="predicted versus measured table")
    parser.add_argument("--sensitivity", action="store_true", help="modes and authority from 10 to 60 C")
    parser.add_argument("--authority-plot", type=Path, metavar="FIG", help="authority vs temperature figure")
    parser.add_argument(
        "--study", action="store_true", help="what would it take: sweep the treatment's layers (model only)"
    )
    parser.add_argument(
        "--sweep",
        nargs="+",
        metavar="KEY=V1,V2",
        help="the study's grid around --stack, SI: h1 (m), e1 (Pa), h2 (m), g (core modulus factor)",
    )
    parser.add_argument("--no-pd", action="store_true", help="study: leave out the PD test (faster)")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    return parser


def summarize(model: PlantModel, stack: str | Path = "paper") -> dict[str, Any]:
    """Contract JSON of one model (plus a few extra diagnostic keys); ``stack`` as built."""
    meta = model.meta
    summary: dict[str, Any] = {
        "treatment": meta["treatment"],
        "temperature_c": meta["temperature_c"],
        "n_states": model.n_states,
        "modes": [
            {"frequency_hz": mode.frequency_hz, "damping_ratio": mode.damping_ratio}
            for mode in vibration_modes(model)
        ],
        "stack": meta["stack"],
        "n_elements": meta["n_elements"],
        "tip_mass_kg": meta["tip_mass_kg"],
        "speaker_position_m": meta["speaker_position_m"],
        "core_model": meta.get("core_model", {}).get("kind"),
    }
    speaker_db, _ = first_mode_gain_db(model, SPEAKER_FORCE.name)
    summary["speaker_gain_db"] = speaker_db
    if model.B[:, 1].any():
        summary["voltage_gain_db"] = first_mode_gain_db(model, CONTROL_VOLTAGE.name)[0]
    if meta["treatment"] != "bare":
        f1 = vibration_modes(model)[0].frequency_hz
        summary["shear_lag_length_m"] = shear_lag_length(stack, meta["temperature_c"], f1)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_plant model``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    study = args.study or args.sweep is not None
    if study:
        others = [
            flag
            for flag, given in (
                ("--bode", args.bode),
                ("--modulus-plot", args.modulus_plot),
                ("--compare-paper", args.compare_paper),
                ("--sensitivity", args.sensitivity),
                ("--authority-plot", args.authority_plot),
                ("--tip-mass", args.tip_mass),
            )
            if given
        ]
        if others:
            parser.error(f"--study cannot be combined with {', '.join(others)}")
        if args.out is not None and args.out.exists() and not args.out.is_dir():
            parser.error(f"--out {args.out} is a file; the study writes into a directory")
    elif args.no_pd:
        parser.error("--no-pd is a --study option")
    elif args.out is not None and (len(args.treatment) > 1 or len(args.temperature) > 1):
        parser.error("--out needs exactly one --treatment and one --temperature")
    try:
        return _run_study(args) if study else _run(args)
    except (AcldPlantError, AcldCoreError) as err:
        print(f"model: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    if args.compare_paper:
        comparison = paper_comparison(args.stack, args.elements)
        print(json.dumps(comparison, indent=2) if args.json else _comparison_text(comparison))
        return 0
    if args.sensitivity or args.authority_plot:
        temps = tuple(args.temperature) if len(args.temperature) > 1 else (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
        treatments = tuple(t for t in args.treatment if t in ACTIVE_TREATMENTS) or ACTIVE_TREATMENTS
        if len(args.treatment) == 1 and args.treatment[0] == "acld":
            treatments = ACTIVE_TREATMENTS
        rows = temperature_sensitivity(args.stack, temps, args.elements, treatments)
        if args.authority_plot:
            from acld_plant.plots import authority_figure

            series = {t: [r["voltage_gain_db"] for r in rows if r["treatment"] == t] for t in treatments}
            title = f"first-mode authority, stack {args.stack}"
            authority_figure(args.authority_plot, temps, series, title=title)
        document = {"stack": str(args.stack), "rows": rows}
        print(json.dumps(document, indent=2) if args.json else _sensitivity_text(rows))
        return 0
    if args.modulus_plot:
        from acld_plant.plots import modulus_figure

        modulus_figure(args.modulus_plot)
    models = []
    labels = []
    for treatment in args.treatment:
        for temperature in args.temperature:
            model = beam_model(
                treatment, temperature, args.stack, args.elements, args.tip_mass, core_model=args.core_model
            )
            models.append(model)
            labels.append(f"{treatment} {temperature:g} C")
    if args.out is not None:
        write_plant(args.out, models[0])
    if args.bode is not None:
        from acld_plant.plots import bode_figure

        bode_figure(args.bode, models, labels)
    summaries = [summarize(model, args.stack) for model in models]
    if args.json:
        document = summaries[0] if len(summaries) == 1 else {"models": summaries}
        print(json.dumps(document, indent=2))
    else:
        for summary in summaries:
            print(_summary_text(summary))
    return 0


def _summary_text(summary: dict[str, Any]) -> str:
    lines = [
        f"{summary['treatment']} at {summary['temperature_c']:g} C, stack {summary['stack']}, "
        f"{summary['n_elements']} elements, {summary['n_states']} states, "
        f"tip mass {summary['tip_mass_kg'] * 1e3:.2f} g",
    ]
    for k, mode in enumerate(summary["modes"][:6], start=1):
        lines.append(f"  mode {k}: {mode['frequency_hz']:9.3f} Hz  damping {mode['damping_ratio']:.4f}")
    if "voltage_gain_db" in summary:
        lines.append(f"  first-mode gain from voltage: {summary['voltage_gain_db']:.2f} dB re 1 m/V")
    lines.append(f"  first-mode gain from speaker: {summary['speaker_gain_db']:.2f} dB re 1 m/N")
    if "shear_lag_length_m" in summary:
        lines.append(f"  shear-lag length at mode 1: {summary['shear_lag_length_m'] * 1e3:.2f} mm")
    return "\n".join(lines)


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}"


def _comparison_text(comparison: dict[str, Any]) -> str:
    lines = [
        f"stack {comparison['stack']}, {comparison['n_elements']} elements, "
        f"{comparison['temperature_c']:g} C, "
        f"calibrated tip mass {comparison['tip_mass_kg'] * 1e3:.2f} g",
        f"{'quantity':55s} {'measured':>10s} {'predicted':>10s}",
    ]
    for row in comparison["rows"]:
        lines.append(f"{row['quantity']:55s} {_fmt(row['measured']):>10s} {_fmt(row['predicted']):>10s}")
    return "\n".join(lines)


def _sensitivity_text(rows: list[dict[str, Any]]) -> str:
    header = f"{'treatment':9s} {'T (C)':>6s} {'f1 (Hz)':>8s} {'zeta1':>7s} {'f2 (Hz)':>8s} {'zeta2':>7s} "
    header += f"{'V gain dB':>10s} {'F gain dB':>10s} {'lag (mm)':>9s} {'|G| MPa':>8s} {'eta':>6s}"
    lines = [header]
    for r in rows:
        lines.append(
            f"{r['treatment']:9s} {r['temperature_c']:6.1f} {r['f1_hz']:8.3f} {r['zeta1']:7.4f} "
            f"{r['f2_hz']:8.2f} {r['zeta2']:7.4f} {r['voltage_gain_db']:10.2f} "
            f"{r['speaker_gain_db']:10.2f} {r['shear_lag_length_m'] * 1e3:9.2f} "
            f"{r['core_modulus_pa'] / 1e6:8.2f} {r['core_loss_factor']:6.3f}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# --study: what would it take
# --------------------------------------------------------------------------------------------


class StudyUnavailableError(AcldPlantError):
    """No installed package provides the study, or the one that does cannot be loaded."""


def find_study() -> Any:
    """The study module an installed package registers as ``study`` in :data:`STUDY_GROUP`.

    It provides :data:`STUDY_INTERFACE`: ``parse_sweep``, ``default_sweeps``, ``run_study``,
    ``StudyError`` and the display of the swept parameters, ``value_text`` and ``axis_name``
    (see ``acld_controller.study``).

    Raises
    ------
    StudyUnavailableError
        No package provides the entry point (the message names :data:`STUDY_PACKAGE`), or
        loading it fails (the message gives the error).
    """
    found = [point for point in entry_points(group=STUDY_GROUP) if point.name == STUDY_ENTRY_POINT]
    if not found:
        raise StudyUnavailableError(
            f"--study needs the {STUDY_PACKAGE} package, which provides the study (entry point "
            f"{STUDY_ENTRY_POINT!r} of {STUDY_GROUP}); install {STUDY_PACKAGE} (in this workspace: "
            "make build, then source ./activate)"
        )
    point = found[0]
    try:
        study = point.load()
    except Exception as err:  # an installed but broken provider: say which and why
        raise StudyUnavailableError(
            f"--study: the study {point.value} cannot be loaded ({type(err).__name__}: {err})"
        ) from None
    missing = [name for name in STUDY_INTERFACE if not hasattr(study, name)]
    if missing:
        raise StudyUnavailableError(f"--study: {point.value} is not a study (it lacks {', '.join(missing)})")
    return study


def _run_study(args: argparse.Namespace) -> int:
    study = find_study()
    if args.sweep is not None:
        sweep = study.parse_sweep(args.sweep, args.stack, name=f"sweep around {args.stack}")
        if len(sweep.varied) > 2:
            raise study.StudyError(
                f"--sweep varies {', '.join(sweep.varied)}; at most two parameters have several values "
                "(the figure is a map): run one sweep per pair"
            )
        sweeps = [sweep]
    else:
        sweeps = study.default_sweeps()
    n_points = sum(sweep.n_points for sweep in sweeps)
    from tqdm import tqdm

    started, cpu_started = time.perf_counter(), time.process_time()
    with tqdm(total=n_points, desc="model study", unit="point", file=sys.stderr, disable=None) as bar:

        def progress(name: str) -> None:
            bar.set_postfix_str(name, refresh=False)
            bar.update(1)

        document = study.run_study(sweeps, args.elements, args.core_model, not args.no_pd, progress)
    document["elapsed_s"] = time.perf_counter() - started
    document["cpu_s"] = time.process_time() - cpu_started
    table = study_table(document)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "study.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
        (args.out / "study.md").write_text(table + "\n", encoding="utf-8")
        drawn = study_figure(args.out / "study.png", document, study)
        if not drawn:
            print("model: no sweep varies a parameter, so there is no figure", file=sys.stderr)
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(table)
        print()
        print(_study_summary_text(document))
    return 0


_VERDICT_TEXT = {"gap_about_20db": "gap", "pd_worse_than_open_loop": "PD"}


def study_table(document: dict[str, Any]) -> str:
    """The study's rows as one Markdown table (treated beam: ACLD; the 50 C change: AC/PCLD)."""
    header = (
        "| sweep | variant | f1 at 20 C (Hz) | zeta1 at 20 C | ACLD - AC/PCLD at mode 1 (dB) | "
        "AC/PCLD f1 20 -> 50 C (%) | AC/PCLD zeta1 50 C / 20 C | PD zeta1 at 50 C / open loop | "
        "shear lag at 20 C (mm) | paper's finding |"
    )
    lines = [header, "|" + "---|" * 10]
    for row in document["rows"]:
        if row.get("error") is not None:
            lines.append(f"| {row['sweep']} | {row['name']} | refused: {row['error']} |" + " |" * 7)
            continue
        verdicts = [text for key, text in _VERDICT_TEXT.items() if row.get(key)]
        pd_text = _pd_text(row)
        lines.append(
            f"| {row['sweep']} | {row['name']} | {row['acld_f1_20_hz']:.3f} | {row['acld_zeta1_20']:.4f} | "
            f"{row['gap_20_db']:.1f} | {row['acpcld_f1_change_pct']:+.2f} | "
            f"{row['acpcld_zeta1_ratio']:.2f} | "
            f"{pd_text} | {row['shear_lag_20_m'] * 1e3:.1f} | {', '.join(verdicts) or '-'} |"
        )
    return "\n".join(lines)


def _pd_text(row: dict[str, Any]) -> str:
    """The PD column: the 50 C damping over open loop, ``unstable``, or why there is no test."""
    if "pd_valid" not in row:
        return "-"
    if not row["pd_valid"]:
        return "rule fails at 20 C"
    if not row["pd_stable_50"]:
        return f"unstable ({_instability_text(row)})"
    return f"{row['pd_ratio_50']:.2f}"


def _instability_text(row: dict[str, Any]) -> str:
    mode = row["pd_unstable_mode_hz_50"]
    pole = f"{row['pd_unstable_pole_hz_50']:.0f} Hz"
    return pole if mode is None else f"mode {mode:.0f} Hz"


def _pd_cell_text(row: dict[str, Any]) -> str:
    """The PD panel's cell: the ratio, ``unstable`` and the mode, or ``no test``."""
    if not row["pd_valid"]:
        return "no test"
    if not row["pd_stable_50"]:
        mode = row["pd_unstable_mode_hz_50"] or row["pd_unstable_pole_hz_50"]
        return f"unstable\n{mode:.0f} Hz"
    return f"{row['pd_ratio_50']:.3g}"


def _study_summary_text(document: dict[str, Any]) -> str:
    lines = []
    low, high = document["criteria"]["gap_band_db"]
    for item in document["summary"]:
        lines.append(f"{item['sweep']}: {item['n_points']} points, {item['n_refused']} refused")
        if "largest_gap" in item:
            gap = item["largest_gap"]
            lines.append(f"  largest gap {gap['gap_20_db']:.1f} dB at {gap['name']}")
            met = item["gap_about_20db"]
            lines.append(f"  gap within {low:g} to {high:g} dB: {', '.join(met) if met else 'nowhere'}")
            drop = item["largest_f1_drop"]
            lines.append(
                f"  largest AC/PCLD f1 change 20 -> 50 C {drop['acpcld_f1_change_pct']:+.2f} % "
                f"(zeta1 x{drop['acpcld_zeta1_ratio']:.2f}) at {drop['name']}"
            )
        if "weakest_pd_at_50" in item:
            weakest = item["weakest_pd_at_50"]
            lines.append(
                f"  weakest 20 C PD at 50 C: zeta1 {weakest['pd_ratio_50']:.2f} x open loop "
                f"at {weakest['name']}"
            )
            worse = item["pd_worse_than_open_loop"]
            failed = item["pd_rule_failed"]
            lines.append(f"  PD rule fails at 20 C (no test): {', '.join(failed) if failed else 'nowhere'}")
            lines.append(f"  PD worse than open loop at 50 C: {', '.join(worse) if worse else 'nowhere'}")
    lines.append(
        f"{len(document['rows'])} points, {document['n_elements']} elements, {document['core_model']} core: "
        f"{document['elapsed_s']:.1f} s wall, {document['cpu_s']:.1f} s CPU"
    )
    return "\n".join(lines)


#: Panels of the study figure: (row key, title, colour map, verdict key or None).
_PANELS = (
    ("gap_20_db", "ACLD - AC/PCLD at mode 1, 20 C (dB)", "viridis", "gap_about_20db"),
    ("acpcld_f1_change_pct", "AC/PCLD f1, 20 -> 50 C (%)", "magma", None),
    ("acpcld_zeta1_ratio", "AC/PCLD zeta1, 50 C / 20 C", "cividis", None),
    ("pd_ratio_50", "20 C PD at 50 C: zeta1 / open loop", "plasma", "pd_worse_than_open_loop"),
)


_ROW_KEYS = {"h1": "h1_m", "e1": "e1_pa", "h2": "h2_m", "g": "g"}


def _ticks(study: Any, key: str, values: list[float], base: dict[str, Any] | None) -> list[str]:
    own = None if base is None else base[_ROW_KEYS[key]]
    return [study.value_text(key, v, digits=3) + ("*" if v == own else "") for v in values]


def _panel_value(row: dict[str, Any], key: str) -> float:
    if row.get("error") or row.get(key) is None:
        return math.nan
    if key == "pd_ratio_50" and not (row["pd_valid"] and row["pd_stable_50"]):
        return math.nan
    return float(row[key])


def study_figure(path: Path, document: dict[str, Any], study: Any) -> bool:
    """Draw one row of panels per sweep (a map for two varied parameters, curves for one).

    ``study`` is the module :func:`find_study` returns; it names the swept parameters and
    formats their values.

    Cells (points) meeting a panel's verdict are outlined in red; the base stack's value is
    starred on each axis. Returns False when no sweep varies a parameter (nothing drawn).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    low, high = document["criteria"]["gap_band_db"]
    sweeps = [sweep for sweep in document["sweeps"] if sweep["varied"]]
    if not sweeps:
        return False
    panels = [panel for panel in _PANELS if any(panel[0] in row for row in document["rows"])]
    fig, axes = plt.subplots(
        len(sweeps), len(panels), figsize=(4.3 * len(panels), 3.9 * len(sweeps)), squeeze=False
    )
    for r, sweep in enumerate(sweeps):
        rows = [row for row in document["rows"] if row["sweep"] == sweep["name"]]
        base = next((row for row in rows if row["name"] == row["base_stack"]), None)
        varied = sweep["varied"]
        grids = [sweep["values"][key] for key in varied]
        for c, (key, title, cmap, verdict) in enumerate(panels):
            ax = axes[r, c]
            values = np.array([_panel_value(row, key) for row in rows], dtype=float)
            met = np.array([bool(verdict and row.get(verdict)) for row in rows])
            if len(varied) == 1:
                x = np.array(grids[0])
                ax.semilogx(x, values, "o-")
                ax.plot(x[met], values[met], "o", color="red", markersize=9, fillstyle="none")
                ax.set_xticks(x, _ticks(study, varied[0], list(x), base), rotation=45, fontsize=7)
                ax.minorticks_off()
                ax.set_xlabel(study.axis_name(varied[0]))
                if key == "gap_20_db":
                    ax.axhspan(low, high, color="green", alpha=0.15)
                if key == "pd_ratio_50":
                    ax.axhline(1.0, color="red", linestyle="--", linewidth=1)
                ax.grid(True, alpha=0.3)
            else:
                shape = (len(grids[0]), len(grids[1]))
                z = values.reshape(shape).T
                image = ax.imshow(z, origin="lower", aspect="auto", cmap=cmap)
                fig.colorbar(image, ax=ax, fraction=0.046, pad=0.03)
                for i in range(shape[0]):
                    for j in range(shape[1]):
                        k = i * shape[1] + j
                        text = "refused" if rows[k].get("error") else f"{values[k]:.3g}"
                        if key == "pd_ratio_50" and not rows[k].get("error"):
                            text = _pd_cell_text(rows[k])
                        red, green, blue, _ = image.cmap(image.norm(values[k]))
                        light = not np.isfinite(values[k]) or 0.299 * red + 0.587 * green + 0.114 * blue > 0.5
                        ax.text(
                            i,
                            j,
                            text,
                            ha="center",
                            va="center",
                            fontsize=6.5,
                            color="black" if light else "white",
                        )
                        if met[k]:
                            outline = plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, edgecolor="red")
                            outline.set_linewidth(2)
                            ax.add_patch(outline)
                x_ticks = _ticks(study, varied[0], grids[0], base)
                ax.set_xticks(range(shape[0]), x_ticks, rotation=45, fontsize=7)
                ax.set_yticks(range(shape[1]), _ticks(study, varied[1], grids[1], base), fontsize=7)
                ax.set_xlabel(study.axis_name(varied[0]))
                ax.set_ylabel(study.axis_name(varied[1]))
            ax.set_title(f"{sweep['name']}\n{title}", fontsize=8)
    fig.suptitle(
        "What would it take: red = the paper's finding (gap within "
        f"{low:g} to {high:g} dB; PD worse than open loop); * = the base stack; "
        "no test = the PD rule fails at 20 C",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


if __name__ == "__main__":
    sys.exit(main())
