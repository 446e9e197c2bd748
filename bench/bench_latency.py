"""Control-loop latency in realtime mode, and CPU use per node at 200 Hz (issue 7, items 1 and 5).

The graph runs as a user runs it: beam (realtime clock, 200 Hz), speaker (white noise),
H-infinity controller and, unless ``--option latency.record=0``, the recorder. A passive probe
(``loop_probe.py latency``) on the same host takes, for every tip sample, the wall time at
which the answering voltage (same stamp) reaches it, minus the sample's stamp. The figures are
reported next to, and as ratios to, the bare ping-pong round trip of the same run: the loop is
two DDS hops with the controller in between, the ping-pong two hops with nothing in between.

Options: ``latency.record=0|1`` (default 1), ``latency.warmup_s`` (default 5).
Default duration 120 s; ``--duration 600`` is the record run of the issue.
"""

from __future__ import annotations

from typing import Any

from graph_nodes import cpu_table, measure_graph
from harness import BenchContext, ratio

from acld_core.contract import BEAM_NODE

TITLE = "Control-loop latency (realtime) and CPU per node"
ORDER = 10
DEFAULT_DURATION_S = 120.0
TARGET_P99_RATIO = 1.5
TARGET_P999_S = 2e-3
TARGET_CPU_PERCENT = 5.0
PERIOD_S = 1 / 200.0


def run(ctx: BenchContext) -> dict[str, Any]:
    record = ctx.options.get("latency.record", "1") not in ("0", "false", "no")
    warmup = float(ctx.options.get("latency.warmup_s", "5"))
    duration = ctx.duration(DEFAULT_DURATION_S, quick_s=5.0)
    data, cpu, names = measure_graph(ctx, "realtime", duration, warmup, record)
    return report(ctx, data, cpu, names, duration)


def _reference(base, name: str) -> str:
    """The fastest ping-pong's figure ``name`` (s) in ms, with the executor that gave it."""
    if not base:
        return "not run"
    executor = base.executor_of(name)
    return f"{getattr(base, name) * 1e3:.3f} ms" + (f" ({executor})" if executor else "")


def report(ctx: BenchContext, data: dict, cpu: dict[str, float], names, duration: float) -> dict[str, Any]:
    ms = 1e3
    base = ctx.baseline
    rows = []
    for key, label in (("p50", "p50"), ("p99", "p99"), ("p999", "p99.9"), ("max", "max")):
        value = data.get(f"loop_{key}_s", float("nan"))
        reference = getattr(base, f"rtt_{key}_s") if base else float("nan")
        rows.append(
            {
                "quantity": f"sample to voltage, {label}",
                "loop": f"{value * ms:.3f} ms",
                "ping-pong RTT (fastest)": _reference(base, f"rtt_{key}_s"),
                "ratio": f"{ratio(value, reference):.2f}" if base else "",
            }
        )
    counts = [
        {"quantity": "tip samples in the window", "value": str(data["samples"])},
        {"quantity": "answered / missed", "value": f"{data['answered']} / {data['missed']}"},
        {
            "quantity": f"answered later than one period ({PERIOD_S * ms:g} ms)",
            "value": str(data.get("late_answers", "not counted")),
        },
        {"quantity": "duplicate answers", "value": str(data["duplicate_answers"])},
        {"quantity": "tip samples the beam skipped (stamp gaps)", "value": str(data["beam_gaps"])},
        {"quantity": "tip sample rate", "value": f"{data['sample_rate_hz']:.2f} Hz"},
        {
            "quantity": "tip delivery beam to probe, p50 / p99",
            "value": "{:.3f} / {:.3f} ms".format(
                data["tip_delivery_p50_s"] * ms, data["tip_delivery_p99_s"] * ms
            ),
        },
    ]
    diagnostics = data.get("diagnostics", {})
    beam_diag = diagnostics.get(BEAM_NODE, {})
    if beam_diag:
        counts.append(
            {
                "quantity": "beam's own count of missed samples (whole run)",
                "value": beam_diag.get("missed_samples", "?"),
            }
        )
    controller_diag = diagnostics.get("acld_controller", {})
    if controller_diag:
        counts.append(
            {
                "quantity": "controller's own counts (whole run): handled / missed / out of order",
                "value": " / ".join(
                    controller_diag.get(key, "?")
                    for key in ("samples_handled", "missed_samples", "out_of_order_samples")
                ),
            }
        )
    cpu_rows = cpu_table(cpu, names, data["sample_rate_hz"])
    targets = []
    if base:
        p99_ratio = ratio(data.get("loop_p99_s", float("nan")), base.rtt_p99_s)
        targets.append(
            {
                "target": f"loop p99 within {TARGET_P99_RATIO} x the fastest ping-pong RTT p99",
                "met": p99_ratio <= TARGET_P99_RATIO,
                "detail": f"ratio {p99_ratio:.2f}",
            }
        )
    p999 = data.get("loop_p999_s", float("nan"))
    targets.append(
        {
            "target": f"loop p99.9 under {TARGET_P999_S * ms:g} ms",
            "met": p999 < TARGET_P999_S,
            "detail": f"{p999 * ms:.3f} ms",
        }
    )
    late = data.get("late_answers")
    targets.append(
        {
            "target": f"no sample answered later than its period ({PERIOD_S * ms:g} ms) in 10 minutes",
            "met": late == 0 and duration >= 600.0,
            "detail": f"{late} of {data['answered']} later" if late is not None else "not counted",
        }
    )
    worst = max(names, key=lambda name: cpu.get(name, float("inf")))
    targets.append(
        {
            "target": f"CPU at most {TARGET_CPU_PERCENT:g} % of a core per node at 200 Hz",
            "met": all(cpu.get(name, float("inf")) <= TARGET_CPU_PERCENT for name in names),
            "detail": f"highest: {worst} {cpu.get(worst, float('nan')):.1f} %",
        }
    )
    targets.append(
        {
            "target": "no missed sample in 10 minutes",
            "met": data["missed"] == 0 and duration >= 600.0,
            "detail": f"{data['missed']} missed in {duration:g} s"
            + ("" if duration >= 600.0 else " (run shorter than 10 min: use --duration 600)"),
        }
    )
    return {
        "rows": rows,
        "tables": [
            {"title": "Samples", "rows": counts},
            {"title": "CPU per node at 200 Hz (same run)", "rows": cpu_rows},
        ],
        "targets": targets,
        "notes": [
            f"Graph: {', '.join(names)}; realtime clock, 200 Hz; {duration:g} s measured after the "
            "first answer and a warm-up. Latency = arrival of the answering voltage at a probe on the "
            "beam's host minus the tip sample's stamp (wall clock). CPU: user + system time of each "
            "node's process tree over the same measuring window, as a percentage of one core and as "
            "CPU s per 1000 tip samples (the percentage over the sample rate: the figure that a loaded "
            "machine moves least)."
        ],
        "data": {**data, "cpu_percent": cpu, "nodes": names, "duration_s": duration},
    }
