"""Run the ACLD testbed benchmarks and write ``bench/results.md`` (what ``make bench`` does).

Usage::

    python bench/run.py                       # every benchmark, default durations
    python bench/run.py --quick               # smoke run: a few seconds each
    python bench/run.py --only latency        # the baseline plus the named benchmarks
    python bench/run.py --duration 600        # every measuring duration set to 600 s
    python bench/run.py --option soak.duration_s=600   # one benchmark's duration
    python bench/run.py --list                # what would run

``results.md`` and ``results.json`` keep the sections of benchmarks not rerun (``--fresh``
forgets them); each section names the run (date, command, machine) it comes from.

Interface of a benchmark (also in ``bench/README.md``)
-------------------------------------------------------
A benchmark is a module ``bench/bench_<name>.py``; ``<name>`` is what ``--only``/``--skip``
take. ``run.py`` imports it (``bench/`` is on ``sys.path``, so ``from harness import ...``
works) and looks for:

``TITLE`` : str
    Heading of its section in ``results.md``.
``ORDER`` : int, optional
    Benchmarks run in ascending ``ORDER`` (default 50), then by name. The ping-pong baseline
    has 0 and always runs first unless ``--no-baseline``.
``run(ctx: harness.BenchContext) -> dict``
    Does the measurement. ``ctx.duration(default_s, quick_s)`` is the measuring time to use
    (``--option <name>.duration_s``, else ``--duration``, else quick or default),
    ``ctx.quick`` asks for a smoke run, ``ctx.seed`` seeds every generator, ``ctx.env`` is the
    environment for child processes (a ROS domain of this run, discovery on localhost),
    ``ctx.work_dir`` a scratch directory, ``ctx.baseline`` the ping-pong result of this run
    (``harness.Baseline``: ``rtt_p50_s``, ``rtt_p99_s``, ``rtt_p999_s``, ``rtt_max_s``,
    ``round_trips_per_s``) or None, ``ctx.options`` the ``--option KEY=VALUE`` strings.
    It returns a dict with any of these keys:

    ``rows``: list of dict
        One table; the keys of the first row are the columns, values are printed with ``str``
        (format numbers yourself, with their unit).
    ``tables``: list of ``{"title": str, "rows": list of dict}``
        More tables, each under its own title.
    ``targets``: list of ``{"target": str, "met": bool, "detail": str}``
        The issue's targets and whether this run met them.
    ``notes``: list of str
        How it was measured (sizes, durations, what the numbers include).
    ``data``: JSON-serialisable
        The raw numbers, written to ``bench/results.json`` under the benchmark's name.

    It raises ``harness.BenchSkipError("reason")`` when a prerequisite is missing (the reason is
    printed in ``results.md``); any other exception marks the benchmark failed, the run goes
    on and ``run.py`` exits with status 1.

Benchmarks must bound every loop and every wait, stop every process they start (use
``harness.Child``), and keep traffic on this host.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import random
import re
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path
from types import ModuleType
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
if str(BENCH_DIR) not in sys.path:
    sys.path.insert(0, str(BENCH_DIR))

from harness import (  # noqa: E402
    Baseline,
    BenchContext,
    BenchSkipError,
    machine_description,
    now_utc,
)

BASELINE = "pingpong"


def discover(bench_dir: Path = BENCH_DIR) -> dict[str, ModuleType]:
    """Import every ``bench_<name>.py`` in ``bench_dir``; returns {name: module} in run order."""
    modules: list[tuple[int, str, ModuleType]] = []
    for path in sorted(bench_dir.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        module = importlib.import_module(path.stem)
        if not callable(getattr(module, "run", None)):
            raise SystemExit(f"run.py: {path.name} has no run(ctx) function")
        modules.append((int(getattr(module, "ORDER", 50)), name, module))
    modules.sort(key=lambda item: (item[0], item[1]))
    return {name: module for _, name, module in modules}


def select(available: dict[str, ModuleType], args: argparse.Namespace) -> list[str]:
    unknown = [n for n in (args.only or []) + (args.skip or []) if n not in available]
    if unknown:
        raise SystemExit(f"run.py: unknown benchmark(s) {unknown}; available: {sorted(available)}")
    names = [n for n in available if not args.only or n in args.only]
    names = [n for n in names if n not in (args.skip or [])]
    if args.no_baseline:
        names = [n for n in names if n != BASELINE]
    elif BASELINE in available and BASELINE not in names:
        names.insert(0, BASELINE)
    return names


def parse_options(pairs: list[str]) -> dict[str, str]:
    options: dict[str, str] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"run.py: --option expects KEY=VALUE, got {pair!r}")
        options[key] = value
    return options


def render_table(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return []
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(str(row.get(c, "")) for c in columns) + " |")
    return lines


RESULTS_FORMAT = "acld-bench-results/1"


def load_previous(path: Path) -> dict[str, Any]:
    """The results file of earlier runs (``results.json``), or an empty one if absent or foreign."""
    empty: dict[str, Any] = {"format": RESULTS_FORMAT, "runs": {}, "entries": {}}
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return empty
    except (OSError, json.JSONDecodeError) as err:
        print(f"[bench] {path} is unreadable ({err}): its sections are not kept", file=sys.stderr)
        return empty
    if not isinstance(data, dict) or data.get("format") != RESULTS_FORMAT:
        print(
            f"[bench] {path} is not in the {RESULTS_FORMAT} layout: its sections are not kept",
            file=sys.stderr,
        )
        return empty
    return data


#: Hand-made measurements kept with a benchmark's section (``notes/NAME.md``: alternating runs
#: of two commits, say), so that regenerating the section does not drop them.
NOTES_DIR = BENCH_DIR / "notes"
#: How a section names an earlier run whose figures it shows (peers not rerun, say).
RUN_REFERENCE = re.compile(r"\(run (\d+)\)")


def runs_referenced(entries: dict[str, Any]) -> set[str]:
    """The runs the sections come from, and every earlier run their text cites as ``(run N)``."""
    used = {str(e["run"]) for e in entries.values()}
    for entry in entries.values():
        used.update(RUN_REFERENCE.findall(json.dumps(entry.get("body", {}), default=str)))
    return used


def render_entry(entry: dict[str, Any], run: dict[str, Any], notes_dir: Path = NOTES_DIR) -> list[str]:
    lines = ["", f"## {entry['title']} (`{entry['name']}`)", ""]
    lines.append(f"Run {entry['run']}: {run['date']}, `{run['command']}`.")
    lines.append("")
    if entry["status"] == "skipped":
        return [*lines, f"Skipped: {entry['reason']}"]
    if entry["status"] == "failed":
        return [*lines, f"Failed: {entry['reason']}"]
    body = entry["body"]
    lines += render_table(body.get("rows", []))
    for table in body.get("tables", []):
        lines += ["", f"### {table['title']}", "", *render_table(table["rows"])]
    if body.get("targets"):
        target_rows = [
            {"target": t["target"], "met": "yes" if t["met"] else "**no**", "detail": t.get("detail", "")}
            for t in body["targets"]
        ]
        lines += ["", *render_table(target_rows)]
    for note in body.get("notes", []):
        lines += ["", note]
    notes = notes_dir / f"{entry['name']}.md"
    if notes.is_file():
        lines += ["", notes.read_text(encoding="utf-8").strip()]
    lines += ["", f"Wall time of this benchmark: {entry['wall_s']:.0f} s."]
    return lines


def render(results: dict[str, Any], order: list[str]) -> str:
    """``results.md`` from the merged results: the runs, then one section per benchmark."""
    lines = [
        "# Benchmark results",
        "",
        "Written by `bench/run.py`. Each section comes from the run named in it; a benchmark of",
        "the node graph is always compared with the ping-pong baseline of its own run.",
        "",
        "| run | date | command | machine |",
        "|---|---|---|---|",
    ]
    for run_id, run in sorted(results["runs"].items(), key=lambda item: int(item[0])):
        machine = ", ".join(f"{k}: {v}" for k, v in run["machine"].items())
        lines.append(f"| {run_id} | {run['date']} | `{run['command']}` | {machine} |")
    entries = results["entries"]
    names = [n for n in order if n in entries] + sorted(n for n in entries if n not in order)
    for name in names:
        lines += render_entry(entries[name], results["runs"][str(entries[name]["run"])])
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description="Run the ACLD testbed benchmarks.")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run these (plus the baseline)")
    parser.add_argument("--skip", nargs="+", metavar="NAME", help="do not run these")
    parser.add_argument("--no-baseline", action="store_true", help="do not run the ping-pong baseline")
    parser.add_argument("--duration", type=float, help="measuring time of every benchmark, s")
    parser.add_argument("--quick", action="store_true", help="smoke run: short durations, small sizes")
    parser.add_argument("--seed", type=int, default=1, help="seed of every random generator (default 1)")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID to use (default: random in 1..101)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="ctx.options")
    parser.add_argument("--out", type=Path, default=BENCH_DIR / "results.md", help="Markdown results file")
    parser.add_argument("--keep", action="store_true", help="keep the scratch directories")
    parser.add_argument(
        "--fresh", action="store_true", help="forget earlier results (default: keep the sections not rerun)"
    )
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        parser.error(f"--domain-id must be in 0..232, got {args.domain_id}")
    available = discover()
    names = select(available, args)
    if args.list:
        for name in names:
            print(f"{name:20s} {getattr(available[name], 'TITLE', name)}")
        return 0

    domain_id = args.domain_id if args.domain_id is not None else random.SystemRandom().randint(1, 101)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env.pop("ROS_STATIC_PEERS", None)
    options = parse_options(args.option)
    machine = machine_description()  # before the benchmarks load the machine themselves
    run_started = now_utc()
    baseline: Baseline | None = None
    results: list[dict[str, Any]] = []
    failed = False
    scratch_root = Path(tempfile.mkdtemp(prefix="acld-bench-"))
    try:
        for name in names:
            module = available[name]
            work_dir = scratch_root / name
            work_dir.mkdir()
            ctx = BenchContext(
                duration_override_s=args.duration,
                quick=args.quick,
                seed=args.seed,
                domain_id=domain_id,
                env=env,
                work_dir=work_dir,
                baseline=baseline,
                options=options,
                name=name,
            )
            title = getattr(module, "TITLE", name)
            ctx.log(f"{name}: {title}")
            started = time.monotonic()
            entry: dict[str, Any] = {"name": name, "title": title}
            try:
                body = module.run(ctx)
                if not isinstance(body, dict):
                    raise TypeError(f"bench_{name}.run returned {type(body).__name__}, expected dict")
                entry.update(status="ok", body=body)
                if name == BASELINE:
                    baseline = Baseline.from_result(body["data"])
            except BenchSkipError as skip:
                entry.update(status="skipped", reason=str(skip))
            except Exception as err:  # one failing benchmark must not lose the others' results
                failed = True
                entry.update(status="failed", reason=f"{type(err).__name__}: {err}")
                traceback.print_exc(file=sys.stderr)
            entry["wall_s"] = time.monotonic() - started
            ctx.log(f"{name}: {entry['status']} in {entry['wall_s']:.0f} s")
            results.append(entry)
    finally:
        if args.keep:
            print(f"[bench] scratch directories kept in {scratch_root}", file=sys.stderr)
        else:
            shutil.rmtree(scratch_root, ignore_errors=True)

    json_path = args.out.with_suffix(".json")
    merged = {"format": RESULTS_FORMAT, "runs": {}, "entries": {}} if args.fresh else load_previous(json_path)
    run_id = str(max((int(r) for r in merged["runs"]), default=0) + 1)
    merged["runs"][run_id] = {
        "date": run_started,
        "command": " ".join(["python bench/run.py", *argv]),
        "machine": machine,
    }
    for entry in results:
        merged["entries"][entry["name"]] = {**entry, "run": int(run_id)}
    # Runs no section comes from or cites any more are dropped.
    used = runs_referenced(merged["entries"])
    merged["runs"] = {r: v for r, v in merged["runs"].items() if r in used}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render(merged, list(available)))
    json_path.write_text(json.dumps(merged, indent=2, default=str) + "\n")
    print(f"[bench] wrote {args.out}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
