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

This module owns the metrics of every session, the manifest's records and the command; the
figures are :mod:`acld_bringup.report_figures`, the Markdown and HTML
:mod:`acld_bringup.report_markdown`, the twin's reference numbers
:mod:`acld_bringup.report_twin`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from acld_bringup import claim_scope, your_controllers
from acld_bringup import metrics as mx
from acld_bringup.claims import Claim, Evidence, evaluate_claims, unreachable_reason
from acld_bringup.errors import ExperimentError, MetricsError
from acld_bringup.labels import TREATMENT_LABELS
from acld_bringup.markdown_sections import insert_section
from acld_bringup.protocol import twin_loop_modes
from acld_bringup.report_figures import (
    CLOSED_LOOP_FIGURES,
    _pyplot,
    _save,
    copy_design_plots,
    figure_closed_loop,
    figure_core_modulus,
    figure_effort,
    figure_identified_tf,
    figure_margins,
    figure_model_tf,
    figure_swap,
    identification_method,
)
from acld_bringup.report_markdown import render_html, render_markdown, render_summary
from acld_bringup.report_twin import first_mode_gap_db, twin_mode_frequencies
from acld_controller.controller_file import read_controller
from acld_core.aligned_signals import AlignedSignals
from acld_core.contract import ACTIVE_TREATMENTS
from acld_core.errors import FormatError, SignalError
from acld_core.formats import read_manifest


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
