"""Controller start-up: ``ros2 run acld_controller hinf`` to its first answered sample.

Run by ``run.py`` (``--only startup``); ``python bench/controller_startup.py`` runs the same
probe by hand. Measured (:mod:`controller_startup`):

* the default model (the package's shipped designs), ``startup.runs`` starts (default 5);
* a combination the package does not ship (``design_temperature_c`` 25 C) with an empty
  design cache: the node refuses to start, naming the design command (time to its exit);
* that design command (``design --node-cache``, both laws designed into a fresh cache), once;
* the same combination from that cache, ``startup.runs`` starts;
* where the time of a start goes, in a fresh interpreter without ``ros2 run``
  (``--breakdown``), ``startup.breakdown_runs`` times (default 3).
"""

from __future__ import annotations

import os
import shlex
import statistics
import subprocess
import time
from typing import Any

from controller_startup import BESIDE, PHASES, breakdown, starts
from harness import BenchContext

TITLE = "Controller start-up: start to first answered sample"
ORDER = 12
#: The combination not shipped with the package (the shipped ones are at 20 C).
NOT_SHIPPED = ["-p", "design_temperature_c:=25.0"]


def _seconds(values: list[float]) -> dict[str, str]:
    return {
        "min": f"{min(values):.2f} s",
        "median": f"{statistics.median(values):.2f} s",
        "max": f"{max(values):.2f} s",
    }


def run(ctx: BenchContext) -> dict[str, Any]:
    options = {k.removeprefix("startup."): v for k, v in ctx.options.items() if k.startswith("startup.")}
    runs = int(options.get("runs", 1 if ctx.quick else 5))
    breakdown_runs = int(options.get("breakdown_runs", 1 if ctx.quick else 3))
    domain = ctx.domain_id
    saved = {key: os.environ.get(key) for key in ctx.env}
    os.environ.update(ctx.env)  # the probe's own context joins the run's domain and transport
    try:
        return _measure(ctx, runs, breakdown_runs, domain)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _measure(ctx: BenchContext, runs: int, breakdown_runs: int, domain: int) -> dict[str, Any]:
    shipped = starts(runs, [], domain)
    if not all(start.answered for start in shipped):
        raise RuntimeError(f"the controller did not start on the shipped designs: {shipped[-1].line}")
    (refused,) = starts(1, NOT_SHIPPED, domain)
    if refused.answered or "--node-cache" not in refused.line:
        raise RuntimeError(f"a combination not shipped was not refused with the command: {refused}")
    command = refused.line.split("`")[1]
    cache = ctx.work_dir / "design-cache"
    start = time.perf_counter()
    made = subprocess.run(
        shlex.split(command), env={**ctx.env, "ACLD_CACHE_DIR": str(cache)}, capture_output=True, text=True
    )
    design_s = time.perf_counter() - start
    if made.returncode != 0:
        raise RuntimeError(f"{command} failed: {made.stderr.strip()}")
    cached = starts(runs, NOT_SHIPPED, domain, str(cache))
    rows = [
        {"start": label, "runs": str(len(measured)), **_seconds([s.seconds for s in measured])}
        for label, measured in (
            ("default model (shipped designs)", shipped),
            ("25 C, empty cache: refused (to exit)", [refused]),
            ("25 C after the design command (cache)", cached),
        )
    ]
    phases = breakdown(breakdown_runs, domain)
    phase_rows = [
        {"phase": label, "runs": str(breakdown_runs), **_seconds([row[key] for row in phases])}
        for key, label in (*PHASES, *BESIDE)
    ]
    return {
        "rows": rows,
        "tables": [{"title": "Where a start's time goes (default model, in-process)", "rows": phase_rows}],
        "notes": [
            "Start to first answered sample: a probe publishes a tip sample every 5 ms and waits "
            "for the first /acld/control_voltage of `ros2 run acld_controller hinf` (process start "
            "to that sample; a refused start: to the process's exit).",
            f"The design command the refusal names, run once into a fresh cache: `{command}`, "
            f"{design_s:.1f} s (both laws designed).",
        ],
        "data": {
            "shipped_s": [s.seconds for s in shipped],
            "refused_s": refused.seconds,
            "refusal": refused.line,
            "design_command": command,
            "design_command_s": design_s,
            "cached_s": [s.seconds for s in cached],
            "breakdown": phases,
        },
    }
