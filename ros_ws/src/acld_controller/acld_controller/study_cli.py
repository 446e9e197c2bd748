"""``ros2 run acld_controller study``: what would it take, the layer sweeps (model only, no nodes).

Examples::

    ros2 run acld_controller study --out study/            # the default maps: figure, table, JSON
    ros2 run acld_controller study --sweep h2=5e-4,2e-3,4e-3 g=0.3,1 --json

Without ``--sweep`` the default maps of :func:`acld_controller.study.default_sweeps`; with
``--sweep KEY=V1,V2 ...`` one grid around ``--stack`` (at most two parameters with several
values). It prints the table (``--json``: the whole study document) and with ``--out DIR``
writes ``DIR/study.png``, ``DIR/study.md`` and ``DIR/study.json``. Progress goes to stderr.
Exit status 2 with one line for a bad sweep or stack. The numbers are
:mod:`acld_controller.study`'s; docs/model-study.md reads them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from acld_controller import study
from acld_controller.errors import AcldControllerError
from acld_core.errors import AcldCoreError
from acld_plant.errors import AcldPlantError
from acld_plant.viscoelastic import SERIES_KINDS


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``study``."""
    parser = argparse.ArgumentParser(
        prog="study",
        description="What would it take: sweep the treatment's layers (model only).",
    )
    parser.add_argument("--stack", default="paper", help="base stack: paper, stiff or a stack file (YAML)")
    parser.add_argument(
        "--sweep",
        nargs="+",
        metavar="KEY=V1,V2",
        help="one grid around --stack, SI: h1 (m), e1 (Pa), h2 (m), g (core modulus factor)",
    )
    parser.add_argument("--elements", type=int, default=5, metavar="N", help="number of finite elements")
    parser.add_argument("--core-model", default="adf", choices=SERIES_KINDS, help="core realization")
    parser.add_argument("--no-pd", action="store_true", help="leave out the PD test (faster)")
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="write study.png, study.md and study.json here"
    )
    parser.add_argument("--json", action="store_true", help="print the whole study document as JSON")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_controller study``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} is a file; the study writes into a directory")
    try:
        return _run_study(args)
    except (study.StudyError, AcldControllerError, AcldPlantError, AcldCoreError) as err:
        print(f"study: {err}", file=sys.stderr)
        return 2


def _run_study(args: argparse.Namespace) -> int:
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
            print("study: no sweep varies a parameter, so there is no figure", file=sys.stderr)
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

    ``study`` is :mod:`acld_controller.study`; it names the swept parameters and formats their
    values.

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
