"""``ros2 run acld_plant model``: build the beam model, print its modes, write plant.yaml and figures.

Examples::

    ros2 run acld_plant model --treatment acld --temperature 20 --json
    ros2 run acld_plant model --treatment acld --temperature 20 --out plant.yaml
    ros2 run acld_plant model --treatment acld acpcld --temperature 20 50 --bode fig7.png
    ros2 run acld_plant model --modulus-plot fig6.png
    ros2 run acld_plant model --compare-paper
    ros2 run acld_plant model --sensitivity --stack stiff --authority-plot authority.png

With ``--json`` the standard output is one JSON document: for one treatment and one
temperature the contract's keys ``treatment``, ``temperature_c``, ``n_states``, ``modes``
(poles with damping ratio 0.5 or more are not listed: see
``acld_plant.beam.vibration_modes``), plus ``stack``, ``n_elements``, ``tip_mass_kg``,
``core_model``, ``voltage_gain_db``, ``speaker_gain_db``, ``shear_lag_length_m``; for
several, ``{"models": [...]}`` of such objects. Exit status 2 for bad arguments (argparse)
or a refused model (message on stderr).

The what-would-it-take study of the layers designs controllers, so it is
``ros2 run acld_controller study`` (:mod:`acld_controller.study_cli`); ``--study`` here is
refused with one line naming it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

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

#: Options of the study, which is ``ros2 run acld_controller study``: refused here with one line.
STUDY_OPTIONS = ("--study", "--sweep", "--no-pd")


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
    for moved in STUDY_OPTIONS:  # refused with the command that has them
        parser.add_argument(moved, nargs="*", help=argparse.SUPPRESS)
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
    given = [flag for flag in STUDY_OPTIONS if getattr(args, flag[2:].replace("-", "_")) is not None]
    if given:
        parser.error(
            f"{given[0]} belongs to the study, which designs controllers: ros2 run acld_controller study"
        )
    if args.out is not None and (len(args.treatment) > 1 or len(args.temperature) > 1):
        parser.error("--out needs exactly one --treatment and one --temperature")
    try:
        return _run(args)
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


if __name__ == "__main__":
    sys.exit(main())
