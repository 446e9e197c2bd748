"""``ros2 run acld_bringup experiment --study temperature``: the temperature-robustness map.

The paper measures its controllers at two temperatures; this study measures them from 10 to
60 C every 5 C, on both stacks and both treatments, open loop and each law designed at 20 C:
the PD at its own best, the PD at the H-infinity design's 20 C first-mode damping (``pd_eq``)
and H-infinity. Every point is one lockstep graph session of white speaker force (the
experiment's session, :func:`acld_bringup.experiment_plan.closed_loop_sessions`, at the 20 C
white length at every temperature), run as a task of :mod:`acld_bringup.engine`.

From the bags (:func:`acld_bringup.report.compute_metrics`): the first two modes' frequency and
damping with their 95 % intervals next to the twin's modes of the same loop, RMS voltage and
samples at the voltage limit; closed-loop stability from the record (bounded: no limit cycle on
the voltage rail, no growth of the tip response, the first mode identified with a positive
damping interval) next to the twin's eigenvalue test; and the eq 18 margin of each law at each temperature
(:func:`acld_bringup.protocol.robustness_rows`, computed on the designs and the twin).

Writes ``RESULTS/temperature-study.md`` (the tables), ``RESULTS/temperature-study.json`` and
``RESULTS/figures/temperature-STACK.png`` (per stack: damping of modes 1 and 2 against the
temperature per law, the eq 18 margin against the temperature), beside the experiment's
``manifest.yaml``, ``bags/``, ``designs/`` and ``logs/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup import engine as engine_module
from acld_bringup.cli import comma_temperatures
from acld_bringup.evidence import Interval
from acld_bringup.experiment_plan import Durations, Plan, design_key, model_first_mode_hz
from acld_bringup.experiment_runner import Experiment
from acld_bringup.labels import CONTROLLED_LAWS, LAW_LABELS, LAW_STYLES, SESSION_LAWS, TREATMENT_LABELS
from acld_bringup.protocol import robustness_rows
from acld_bringup.report import compute_metrics
from acld_bringup.report_figures import _pyplot
from acld_controller.controller_file import read_controller
from acld_controller.design import built_in_plant
from acld_core.contract import ACTIVE_TREATMENTS, CONTROLLER_OFF, DESIGN_TEMPERATURE_C, STACKS
from acld_core.formats import read_manifest, write_manifest
from acld_core.parameters import comma_list

#: The map's temperatures, C: 10 to 60 every 5.
GRID_C = tuple(float(t) for t in range(10, 61, 5))
#: The laws of every point: the session laws (open loop, the PD at its own best, the PD at the
#: H-infinity design's damping, H-infinity).
STUDY_LAWS = SESSION_LAWS
#: A record whose tip RMS over its last quarter exceeds this multiple of its first quarter's
#: is growing: unstable.
GROWTH_LIMIT = 3.0
#: A record with more than this fraction of its samples at the voltage limit is a limit cycle
#: on the rail (unstable); fewer clipped samples under white noise are counted, not judged.
LIMIT_CYCLE_FRACTION = 0.5
REPORT = "temperature-study.md"
DATA = "temperature-study.json"


def study_plan(
    temperatures_c: Sequence[float] = GRID_C,
    stacks: Sequence[str] = STACKS,
    treatments: Sequence[str] = ACTIVE_TREATMENTS,
    scale: float = 1.0,
    laws: Sequence[str] = STUDY_LAWS,
) -> Plan:
    """The experiment's plan for the map: white sessions only, every law (of ``laws``) at every
    temperature, the 20 C white length everywhere (both modes' damping is judged at every
    point), no identification, effort or swap sessions."""
    durations = Durations().scaled(scale)
    return Plan(
        treatments=tuple(treatments),
        temperatures_c=tuple(float(t) for t in temperatures_c),
        stacks=tuple(stacks),
        laws=tuple(laws),
        signals=("white",),
        identification=False,
        effort=False,
        swap=False,
        durations=dataclasses.replace(durations, white_hot_s=durations.white_s),
        own_best_temperatures_c=tuple(float(t) for t in temperatures_c),
    )


# --------------------------------------------------------------------------------------------
# The numbers of each point (pure: from metrics, signals and model rows)


def growth_ratio(tip_m: np.ndarray) -> float:
    """Tip RMS over the last quarter of a record over that of its first quarter (1)."""
    tip = np.asarray(tip_m, dtype=float)
    quarter = tip.size // 4
    if quarter < 2:
        return float("nan")
    first = float(np.sqrt(np.mean(tip[:quarter] ** 2)))
    last = float(np.sqrt(np.mean(tip[-quarter:] ** 2)))
    return last / first if first > 0 else float("inf")


def bag_stability(
    saturation_count: int | None,
    samples: int,
    growth: float,
    first_mode_damping: Interval | None,
    why: str = "",
) -> str:
    """The loop's stability as the record shows it: ``unstable: ...`` (a tip response that
    grows, or a voltage at the limit for more than :data:`LIMIT_CYCLE_FRACTION` of the record:
    a limit cycle on the rail), ``stable`` (bounded, the first mode identified with its whole damping interval
    above 0) or ``inconclusive: <reason>``. A few samples clipped at the limit under white
    noise are not instability (they are counted in their own column)."""
    if math.isfinite(growth) and growth > GROWTH_LIMIT:
        return f"unstable: tip RMS grows {growth:.1f}x from the first to the last quarter"
    if saturation_count and samples and saturation_count > LIMIT_CYCLE_FRACTION * samples:
        return f"unstable: {saturation_count} of {samples} samples at the voltage limit"
    if not math.isfinite(growth):
        return "inconclusive: record too short"
    if first_mode_damping is None:
        return f"inconclusive: {why or 'first mode not identified'}"
    if first_mode_damping.low > 0:
        return "stable"
    return "inconclusive: the first mode's damping interval reaches 0"


def open_loop_stable(stack: str, treatment: str, temperature_c: float) -> bool:
    """True when every pole of the twin's beam alone (the built-in model at ``temperature_c``)
    lies strictly in the left half-plane."""
    beam = built_in_plant(treatment, temperature_c, stack)
    return bool(np.max(np.linalg.eigvals(beam.A).real) < 0.0)


def point_row(
    metrics: Any,
    tip_m: np.ndarray | None,
    margin: tuple[float, float, bool] | None,
    twin_stable_open_loop: bool | None = None,
) -> dict[str, Any]:
    """One point of the map as plain JSON from its session's metrics
    (:class:`acld_bringup.metrics.SessionMetrics`), its tip record (samples,), its law's eq 18
    row ``(temperature C, margin, stable on the twin)`` (None for open loop) and, for an
    open-loop point, whether the twin's beam alone is stable (:func:`open_loop_stable`)."""

    def interval(item: Interval | None) -> dict[str, float] | None:
        return item.as_dict() if item is not None else None

    growth = growth_ratio(tip_m) if tip_m is not None else float("nan")
    twin_stable: bool | None = margin[2] if margin is not None else None
    if metrics.law == CONTROLLER_OFF:
        twin_stable = twin_stable_open_loop
    return {
        "stack": metrics.stack,
        "treatment": metrics.treatment,
        "temperature_c": metrics.temperature_c,
        "law": metrics.law,
        "session": metrics.name,
        "f1_hz": interval(metrics.first_mode_hz),
        "zeta1": interval(metrics.first_mode_damping),
        "f2_hz": interval(metrics.second_mode_hz),
        "zeta2": interval(metrics.second_mode_damping),
        "twin_f1_hz": metrics.twin_first_mode_hz,
        "twin_zeta1": metrics.twin_first_mode_damping,
        "twin_f2_hz": metrics.twin_second_mode_hz,
        "twin_zeta2": metrics.twin_second_mode_damping,
        "growth": growth,
        "stable_bags": bag_stability(
            metrics.saturation_count,
            metrics.samples,
            growth,
            metrics.first_mode_damping,
            metrics.notes.get("first_mode", ""),
        ),
        "stable_twin": twin_stable,
        "eq18_margin": margin[1] if margin is not None else None,
        "voltage_rms_v": metrics.voltage_rms_v,
        "saturation_count": metrics.saturation_count,
        "notes": dict(metrics.notes),
    }


def margins(
    results: Path,
    stacks: Sequence[str],
    treatments: Sequence[str],
    temperatures_c: Sequence[float],
    laws_run: Sequence[str] = CONTROLLED_LAWS,
) -> tuple[dict[tuple[str, str, str], dict[float, tuple[float, float, bool]]], list[str]]:
    """``{(stack, treatment, law): {temperature: (temperature, eq 18 margin, stable)}}`` of the
    designs under ``results/designs`` (:func:`acld_bringup.protocol.robustness_rows`) of the
    controlled laws among ``laws_run`` (the plan's), and the problems met: a law the plan did
    not run has no design to miss."""
    out: dict[tuple[str, str, str], dict[float, tuple[float, float, bool]]] = {}
    problems = []
    for stack in stacks:
        for treatment in treatments:
            laws = {}
            for law in (law for law in CONTROLLED_LAWS if law in laws_run):
                path = results / "designs" / f"{design_key(stack, treatment, law)}.yaml"
                if path.exists():
                    laws[law] = read_controller(path).matrices
                else:
                    problems.append(f"eq 18 {stack}/{treatment}/{law}: no design file {path.name}")
            if not laws:
                continue
            try:
                rows = robustness_rows(stack, treatment, laws, temperatures_c)
            except Exception as err:
                problems.append(f"eq 18 {stack}/{treatment}: {type(err).__name__}: {err}")
                continue
            for law, items in rows.items():
                out[(stack, treatment, law)] = {row[0]: row for row in items}
    return out, problems


def study_rows(results: Path, jobs: int = 2) -> tuple[list[dict[str, Any]], list[str], dict[str, Any]]:
    """Every point of the map from the study's results directory: (rows, problems, manifest)."""
    manifest = read_manifest(results)
    plan = manifest.get("plan", {})
    metrics, problems, signals = compute_metrics(results, manifest, jobs)
    stacks, treatments = plan.get("stacks", []), plan.get("treatments", [])
    temperatures = [float(t) for t in plan.get("temperatures_c", [])]
    eq18, trouble = margins(results, stacks, treatments, temperatures, plan.get("laws", CONTROLLED_LAWS))
    problems = list(problems) + trouble
    rows = []
    for m in metrics:
        margin = eq18.get((m.stack, m.treatment, m.law), {}).get(float(m.temperature_c))
        tip = signals[m.name].tip_m if m.name in signals else None
        alone = m.law == CONTROLLER_OFF
        twin_open = open_loop_stable(m.stack, m.treatment, float(m.temperature_c)) if alone else None
        rows.append(point_row(m, tip, margin, twin_open))
    order = {law: i for i, law in enumerate(STUDY_LAWS)}
    rows.sort(key=lambda r: (r["stack"], r["treatment"], r["temperature_c"], order.get(r["law"], 9)))
    return rows, problems, manifest


# --------------------------------------------------------------------------------------------
# Table and figures


def _ci(item: Mapping[str, float] | None, spec: str) -> str:
    if not item:
        return "-"
    return f"{item['value']:{spec}} [{item['low']:{spec}}, {item['high']:{spec}}]"


def _num(value: float | None, spec: str) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:{spec}}"


def _margin(value: float | None) -> str:
    if value is None:
        return "-"
    return "> 1e6" if value >= 1e6 else f"{value:.3g}"


def table(rows: Sequence[Mapping[str, Any]], stack: str, treatment: str) -> str:
    """The markdown table of one stack and treatment."""
    lines = [
        "| T (C) | law | f1 (Hz) bags [95 %] | f1 twin | zeta1 bags [95 %] | zeta1 twin | f2 (Hz) bags "
        "| f2 twin | zeta2 bags | zeta2 twin | stability (bags) | stable (twin) | eq 18 margin | "
        "V RMS (V) | saturated |",
        "|---:|---|---|---:|---|---:|---|---:|---|---:|---|---|---:|---:|---:|",
    ]
    for r in rows:
        if r["stack"] != stack or r["treatment"] != treatment:
            continue
        twin = {True: "yes", False: "**no**", None: "-"}[r["stable_twin"]]
        lines.append(
            f"| {r['temperature_c']:g} | {LAW_LABELS.get(r['law'], r['law'])} | {_ci(r['f1_hz'], '.3f')} | "
            f"{_num(r['twin_f1_hz'], '.3f')} | {_ci(r['zeta1'], '.4f')} | {_num(r['twin_zeta1'], '.4f')} | "
            f"{_ci(r['f2_hz'], '.2f')} | {_num(r['twin_f2_hz'], '.2f')} | {_ci(r['zeta2'], '.4f')} | "
            f"{_num(r['twin_zeta2'], '.4f')} | {r['stable_bags']} | {twin} | {_margin(r['eq18_margin'])} | "
            f"{_num(r['voltage_rms_v'], '.3g')} | {_num(r['saturation_count'], 'd')} |"
        )
    return "\n".join(lines)


def figure(path: Path, rows: Sequence[Mapping[str, Any]], stack: str) -> Path | None:
    """Per stack: damping of modes 1 and 2 against the temperature per law and treatment
    (identified with 95 % intervals as points, the twin's as lines), and the eq 18 margin
    (crosses: the twin's loop unstable there)."""
    mine = [r for r in rows if r["stack"] == stack]
    treatments = [t for t in ACTIVE_TREATMENTS if any(r["treatment"] == t for r in mine)]
    if not mine or not treatments:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(3, len(treatments), figsize=(6.5 * len(treatments), 11), squeeze=False)
    for j, treatment in enumerate(treatments):
        for i, (key, twin, title) in enumerate(
            (("zeta1", "twin_zeta1", "first mode"), ("zeta2", "twin_zeta2", "second mode"))
        ):
            ax = axes[i, j]
            for law in STUDY_LAWS:
                color, marker = LAW_STYLES[law].color, LAW_STYLES[law].marker
                points = [r for r in mine if r["treatment"] == treatment and r["law"] == law]
                if not points:
                    continue
                t_twin = [r["temperature_c"] for r in points if r[twin] is not None]
                ax.plot(t_twin, [r[twin] for r in points if r[twin] is not None], "-", color=color, lw=1.2)
                seen = [r for r in points if r[key]]
                if seen:
                    value = np.array([r[key]["value"] for r in seen])
                    low = np.array([r[key]["low"] for r in seen])
                    high = np.array([r[key]["high"] for r in seen])
                    ax.errorbar(
                        [r["temperature_c"] for r in seen],
                        value,
                        yerr=[value - low, high - value],
                        fmt=marker,
                        color=color,
                        ms=4,
                        capsize=2,
                        label=LAW_LABELS[law],
                    )
            ax.set(
                title=f"{TREATMENT_LABELS.get(treatment, treatment)}: damping of the {title}",
                xlabel="beam temperature (C)",
                ylabel="damping ratio (1)",
            )
            ax.grid(True, alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8, title="bags [95 %]; lines: twin", title_fontsize=8)
        ax = axes[2, j]
        for law in CONTROLLED_LAWS:
            color, marker = LAW_STYLES[law].color, LAW_STYLES[law].marker
            # At the design temperature the plant is the design plant: no uncertainty, no margin
            # to draw (the table says "> 1e6").
            points = [
                r
                for r in mine
                if r["treatment"] == treatment
                and r["law"] == law
                and r["eq18_margin"] is not None
                and r["eq18_margin"] < 1e6
            ]
            if not points:
                continue
            t = [r["temperature_c"] for r in points]
            margin = [r["eq18_margin"] for r in points]
            ax.semilogy(t, margin, "-", marker=marker, color=color, ms=4, label=LAW_LABELS[law])
            for r, value in zip(points, margin, strict=True):
                if r["stable_twin"] is False:
                    ax.plot(r["temperature_c"], value, "x", color="k", ms=10)
        ax.axhline(1.0, color="k", lw=1)
        ax.set(
            title=f"{TREATMENT_LABELS.get(treatment, treatment)}: eq 18 margin "
            f"(> 1: guaranteed; x: unstable; none at {DESIGN_TEMPERATURE_C:g} C)",
            xlabel="beam temperature (C)",
            ylabel="min over f of (1/|T|) / |Delta_m| (1)",
        )
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Temperature-robustness map, {stack} stack (laws designed at {DESIGN_TEMPERATURE_C:g} C)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cost(tasks: Sequence[Mapping[str, Any]], manifest: Mapping[str, Any]) -> dict[str, Any]:
    """Wall and CPU of the study from the engine's task reports: CPU seconds (task threads and
    their subprocesses, on the workers) per simulated second of the sessions."""
    runs = {r["name"]: r for r in manifest.get("runs", [])}
    simulated = sum(float(r["duration_s"]) for r in runs.values() if r.get("status") == 0)
    session_cpu = sum(t["cpu_s"] for t in tasks if t["label"].split()[-1] in runs)
    total_cpu = sum(t["cpu_s"] for t in tasks)
    return {
        "simulated_s": simulated,
        "session_cpu_s": session_cpu,
        "all_tasks_cpu_s": total_cpu,
        "cpu_s_per_simulated_s": session_cpu / simulated if simulated else None,
        "all_cpu_s_per_simulated_s": total_cpu / simulated if simulated else None,
    }


def write_study_report(
    results: Path, jobs: int = 2, run_info: Mapping[str, Any] | None = None
) -> tuple[Path, list[str]]:
    """The study's tables (``temperature-study.md``), data and figures from ``results``; the
    markdown's path and the problems met."""
    rows, problems, manifest = study_rows(results, jobs)
    info = dict(run_info or {})
    figures = {}
    for stack in manifest.get("plan", {}).get("stacks", []):
        try:
            made = figure(results / "figures" / f"temperature-{stack}.png", rows, stack)
        except Exception as err:
            problems.append(f"figure {stack}: {type(err).__name__}: {err}")
            continue
        if made is not None:
            figures[stack] = made
    (results / DATA).write_text(
        json.dumps({"run": info, "points": rows, "problems": problems}, indent=1), encoding="utf-8"
    )
    plan = manifest.get("plan", {})
    out = [
        "# Temperature-robustness map",
        "",
        f"{len(rows)} points: stacks {', '.join(plan.get('stacks', []))}; treatments "
        f"{', '.join(plan.get('treatments', []))}; temperatures "
        f"{', '.join(f'{t:g}' for t in plan.get('temperatures_c', []))} C; laws "
        f"{', '.join(LAW_LABELS.get(law, law) for law in plan.get('laws', []))}, each designed at "
        f"{DESIGN_TEMPERATURE_C:g} C. "
        f"Each point is one lockstep session of white speaker force "
        f"({plan.get('durations_s', {}).get('white_s', float('nan')):g} sim s, "
        f"{plan.get('speaker_amplitude_n', float('nan')):g} N RMS up to "
        f"{plan.get('white_high_hz', float('nan')):g} Hz), actuation delay "
        + (
            f"{1e3 * float(plan['actuation_delay_s']):g} ms."
            if "actuation_delay_s" in plan
            else "not recorded in the manifest."
        ),
        "",
    ]
    if info:
        load = info.get("load_average")
        out += [
            f"Run: {info.get('sessions', '?')} sessions on {info.get('workers', '?')} workers "
            f"({info.get('where', '?')}), {info.get('wall_s', float('nan')):.0f} s wall"
            + (
                f" (1-minute load average {load[0]:.1f} at the start, {load[1]:.1f} at the end)"
                if load
                else ""
            )
            + f"; {_num(info.get('cpu_s_per_simulated_s'), '.2f')} CPU s per simulated s in the sessions "
            f"({_num(info.get('all_cpu_s_per_simulated_s'), '.2f')} with the designs and the model steps), "
            "measured on the workers as each task thread's CPU plus that of the processes it waited for "
            "(getrusage).",
            "",
        ]
    out += [
        "Identified (bags): speaker force to tip displacement as `era` identifies it (order from the "
        "stabilization diagram; 95 % intervals from the output-error fit's covariance, or the "
        "delete-one-block jackknife in closed loop), each mode matched to the twin's mode of the same "
        "loop. Twin: the sampled loop's own modes. Stability (bags): unstable when more than "
        f"{LIMIT_CYCLE_FRACTION:.0%} of the samples sit at the voltage limit or the tip RMS grows more "
        f"than {GROWTH_LIMIT:g}x over the record, stable when bounded with the first mode identified "
        "and its damping interval above 0, else inconclusive. Stable (twin): the eigenvalues of the "
        "sampled loop (open loop: of the beam alone). eq 18 margin: min over frequency of (1/|T|)/|Delta_m| "
        "of the law on the 20 C design plant against the beam at that temperature (> 1: stability "
        "guaranteed by the small-gain bound).",
        "",
    ]
    for stack, path in figures.items():
        out += [f"![{stack} stack]({os.path.relpath(path, results)})", ""]
    for stack in plan.get("stacks", []):
        for treatment in plan.get("treatments", []):
            out += [f"## {stack} stack, {TREATMENT_LABELS.get(treatment, treatment)}", ""]
            out += [table(rows, stack, treatment), ""]
    if problems:
        out += ["## Problems", "", *[f"- {p}" for p in problems], ""]
    path = results / REPORT
    path.write_text("\n".join(out), encoding="utf-8")
    return path, problems


# --------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The study's options (for ``experiment --study temperature``)."""
    parser.add_argument(
        "--results", default="results-temperature", help="results directory (default results-temperature)"
    )
    parser.add_argument(
        "--temperatures",
        default=",".join(f"{t:g}" for t in GRID_C),
        help="C, comma-separated (default 10 to 60 every 5)",
    )
    parser.add_argument("--stacks", default=",".join(STACKS))
    parser.add_argument("--treatments", default=",".join(ACTIVE_TREATMENTS))
    parser.add_argument(
        "--laws", default=",".join(STUDY_LAWS), help=f"some of {', '.join(STUDY_LAWS)} (default all)"
    )
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every session length (default 1)")
    parser.add_argument("--jobs", type=int, default=2, help="workers of the local Dask cluster (default 2)")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this existing Dask cluster instead (workers with the workspace installed)",
    )
    parser.add_argument(
        "--return-bags",
        action="store_true",
        help="workers send each session's files back and the client writes them under --results "
        "(no shared storage needed)",
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="only re-make the tables and figures from the bags already under --results",
    )
    parser.add_argument("--no-progress", action="store_true")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup experiment --study temperature",
        description="The temperature-robustness map: every law designed at 20 C, sessions from 10 to 60 C.",
    )
    add_arguments(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the study the parsed options describe; 0 when every session and design succeeded,
    1 when some failed (the rest is still reported), 2 for bad options or no engine."""
    try:
        temperatures = comma_temperatures(args.temperatures)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for option, chosen, known in (
        ("--stacks", comma_list(args.stacks), STACKS),
        ("--treatments", comma_list(args.treatments), ACTIVE_TREATMENTS),
        ("--laws", comma_list(args.laws), STUDY_LAWS),
    ):
        unknown = [c for c in chosen if c not in known]
        if unknown or not chosen:
            print(f"error: {option} must name some of {', '.join(known)}, got {chosen!r}", file=sys.stderr)
            return 2
    if not temperatures or not all(math.isfinite(t) for t in temperatures):
        print(
            f"error: --temperatures must be finite numbers in C, got {args.temperatures!r}", file=sys.stderr
        )
        return 2
    if not (math.isfinite(args.scale) and args.scale > 0):
        print(f"error: --scale must be positive, got {args.scale}", file=sys.stderr)
        return 2
    if args.scheduler is None and args.jobs < 1:
        print(f"error: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    plan = study_plan(
        temperatures, comma_list(args.stacks), comma_list(args.treatments), args.scale, comma_list(args.laws)
    )
    results = Path(args.results)
    if args.report_only:
        try:
            manifest = read_manifest(results)
        except Exception as err:
            print(f"error: no study under {results}: {err}", file=sys.stderr)
            return 2
        path, _ = write_study_report(results, max(1, args.jobs), manifest.get("study"))
        print(path)
        return 0
    tasks: list[dict[str, Any]] = []
    load_start = os.getloadavg()[0]
    start = time.monotonic()
    experiment = Experiment(
        plan, results, jobs=args.jobs, progress=not args.no_progress, scheduler=args.scheduler
    )
    try:
        with engine_module.options(
            return_files=args.return_bags, on_task=lambda report: tasks.append(dataclasses.asdict(report))
        ):
            manifest = experiment.run(model_first_mode_hz)
    except engine_module.EngineError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    wall = time.monotonic() - start
    info = {
        "wall_s": wall,
        "load_average": [load_start, os.getloadavg()[0]],
        "sessions": len(manifest["runs"]),
        "workers": len({t["worker"] for t in tasks}),
        "where": args.scheduler or f"local cluster of {args.jobs}",
        "return_bags": bool(args.return_bags),
        **cost(tasks, manifest),
        "tasks": tasks,
    }
    manifest["study"] = {k: v for k, v in info.items() if k != "tasks"}
    write_manifest(results, manifest)
    failed = [r["name"] for r in manifest["runs"] if r["status"] != 0]
    failed += [name for name, d in manifest["designs"].items() if d["status"] != 0]
    path, problems = write_study_report(results, max(1, args.jobs), info)
    print(
        f"[temperature study] {len(manifest['runs'])} sessions, {wall:.1f} s wall, "
        f"{_num(info['cpu_s_per_simulated_s'], '.2f')} CPU s per simulated s; {path}"
        + (f"; failed: {', '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    return 0 if not failed else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``[--study temperature] OPTIONS``: parse and :func:`run`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    if "--study" in argv:
        at = argv.index("--study")
        name = argv[at + 1] if at + 1 < len(argv) else ""
        if name != "temperature":
            print(f"error: --study must be 'temperature', got {name!r}", file=sys.stderr)
            return 2
        del argv[at : at + 2]
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
