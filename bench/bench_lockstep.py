"""Lockstep speed of the full graph (issue 7, item 2).

Beam (``clock:=lockstep``, 200 Hz sample time), speaker (white noise), H-infinity controller
and, unless ``--option lockstep.record=0``, the recorder, the last three with
``use_sim_time:=true``. A passive probe (``loop_probe.py lockstep``) follows ``/clock``:
simulated seconds per wall second over the measuring window, and steps per second.

Each lockstep step is at least one round trip (the beam publishes the sample, the controller
answers, the beam goes on), so the ping-pong's round trips per second in the same run is the
bound the steps per second are compared with.

Options: ``lockstep.record=0|1`` (default 1), ``lockstep.warmup_s`` (default 3).
Default duration 30 s of wall time.
"""

from __future__ import annotations

from typing import Any

from graph_nodes import cpu_table, measure_graph
from harness import BenchContext, ratio

from acld_core.contract import BEAM_NODE

TITLE = "Lockstep speed of the full graph"
ORDER = 20
DEFAULT_DURATION_S = 30.0
SAMPLE_RATE_HZ = 200.0
TARGET_REALTIME_FACTOR = 8.0
TARGET_BOUND_FRACTION = 0.5


def run(ctx: BenchContext) -> dict[str, Any]:
    record = ctx.options.get("lockstep.record", "1") not in ("0", "false", "no")
    warmup = float(ctx.options.get("lockstep.warmup_s", "3"))
    duration = ctx.duration(DEFAULT_DURATION_S, quick_s=5.0)
    probe_args = ["--rate-hz", str(SAMPLE_RATE_HZ)]
    data, cpu, names = measure_graph(ctx, "lockstep", duration, warmup, record, probe_args)
    base = ctx.baseline
    bound = ratio(data["steps_per_s"], base.round_trips_per_s) if base else float("nan")
    beam = data.get("diagnostics", {}).get(BEAM_NODE, {})
    rows = [
        {"quantity": "simulated s per wall s", "value": f"{data['realtime_factor']:.2f}"},
        {"quantity": "steps per second", "value": f"{data['steps_per_s']:.0f}"},
        {
            "quantity": "ping-pong round trips per second (same run)",
            "value": f"{base.round_trips_per_s:.0f}" if base else "not run",
        },
        {"quantity": "steps per second / ping-pong round trips per second", "value": f"{bound:.2f}"},
        {
            "quantity": "simulated / wall time measured",
            "value": f"{data['sim_s']:.1f} s / {data['wall_s']:.1f} s",
        },
        {"quantity": "beam: missed samples (lockstep timeouts)", "value": beam.get("missed_samples", "?")},
        {"quantity": "beam: stale inputs", "value": beam.get("stale_inputs", "?")},
        {"quantity": "/clock going backwards", "value": str(data["clock_backwards"])},
    ]
    cpu_rows = cpu_table(cpu, names, data["steps_per_s"])
    targets = [
        {
            "target": f"at least {TARGET_REALTIME_FACTOR:g} x real time",
            "met": data["realtime_factor"] >= TARGET_REALTIME_FACTOR,
            "detail": f"{data['realtime_factor']:.2f} x",
        }
    ]
    if base:
        targets.append(
            {
                "target": f"at least {TARGET_BOUND_FRACTION:g} of the ping-pong bound",
                "met": bound >= TARGET_BOUND_FRACTION,
                "detail": f"{bound:.2f}",
            }
        )
    return {
        "rows": rows,
        "tables": [{"title": "CPU per node in lockstep (same run)", "rows": cpu_rows}],
        "targets": targets,
        "notes": [
            f"Graph: {', '.join(names)}; lockstep at {SAMPLE_RATE_HZ:g} Hz sample time; "
            f"{duration:g} s of wall time measured after the first step and a {warmup:g} s warm-up. "
            "CPU per node: user + system time of its process tree over the measuring window, as a "
            "percentage of one core and as CPU s per 1000 steps."
        ],
        "data": {**data, "cpu_percent": cpu, "nodes": names, "duration_s": duration},
    }
