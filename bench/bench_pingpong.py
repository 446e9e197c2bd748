"""Bare rclpy ping-pong between two processes: the baseline every node benchmark is compared to.

Run with each executor in turn (the events executor where the installed rclpy has it, and the
single-threaded one), in the same run. ``run.py`` always runs this one first (unless
``--no-baseline``) and hands the fastest figures of the two to the others as ``ctx.baseline``
(:class:`harness.Baseline`): every ratio is against the fastest ping-pong.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from harness import BENCH_DIR, Baseline, BenchContext, BenchError, Child, add_source_paths, load_json_line

TITLE = "Bare rclpy ping-pong (baseline)"
ORDER = 0
DEFAULT_DURATION_S = 20.0


def _measure(ctx: BenchContext, executor: str, duration: float) -> dict[str, Any]:
    script = str(BENCH_DIR / "pingpong.py")
    logs = ctx.work_dir / f"pingpong-{executor}"
    echo = Child([sys.executable, script, "echo", "--executor", executor], ctx.env, Path(f"{logs}-echo.log"))
    try:
        ping = Child(
            [sys.executable, script, "ping", "--executor", executor, "--duration", str(duration)],
            ctx.env,
            Path(f"{logs}-ping.log"),
        )
        data = load_json_line(ping.communicate(timeout_s=duration + 60.0))
    finally:
        echo.stop()
    if data.get("executor") != executor:
        raise BenchError(f"ping-pong asked for the {executor} executor ran on {data.get('executor')!r}")
    return data


def run(ctx: BenchContext) -> dict[str, Any]:
    add_source_paths()
    from acld_ros.spin import EVENTS_EXECUTOR, SINGLE_THREADED_EXECUTOR, events_executor_available

    duration = ctx.duration(DEFAULT_DURATION_S, quick_s=3.0)
    kinds = [SINGLE_THREADED_EXECUTOR] + ([EVENTS_EXECUTOR] if events_executor_available() else [])
    runs = {kind: _measure(ctx, kind, duration) for kind in kinds}
    best = Baseline.from_result({"executors": runs})
    ms = 1e3

    def cell(kind: str, key: str, scale: float, fmt: str) -> str:
        text = format(runs[kind][key] * scale, fmt)
        return f"**{text}**" if best.executor_of(key) == kind and len(runs) > 1 else text

    rows = []
    for label, key, scale, fmt, unit in (
        ("round trips per second", "round_trips_per_s", 1.0, ".0f", ""),
        ("RTT p50", "rtt_p50_s", ms, ".3f", " ms"),
        ("RTT p99", "rtt_p99_s", ms, ".3f", " ms"),
        ("RTT p99.9", "rtt_p999_s", ms, ".3f", " ms"),
        ("RTT max", "rtt_max_s", ms, ".3f", " ms"),
    ):
        rows.append(
            {"quantity": label + (f", {unit.strip()}" if unit else "")}
            | {kind: cell(kind, key, scale, fmt) for kind in kinds}
        )
    rows.append(
        {"quantity": "round trips measured / lost"}
        | {kind: f"{runs[kind]['round_trips']} / {runs[kind]['lost']}" for kind in kinds}
    )
    data = {
        "executors": runs,
        "rtt_p50_s": best.rtt_p50_s,
        "rtt_p99_s": best.rtt_p99_s,
        "rtt_p999_s": best.rtt_p999_s,
        "rtt_max_s": best.rtt_max_s,
        "round_trips_per_s": best.round_trips_per_s,
        "fastest": dict(best.executors),
    }
    return {
        "data": data,
        "rows": rows,
        "notes": [
            f"{duration:g} s of measurement after 1 s of warm-up per executor, one after the other "
            f"({', '.join(kinds)}); one message in flight; geometry_msgs/Vector3Stamped, reliable "
            "keep-last 10, Fast DDS, discovery on localhost. Bold: the fastest figure, the one every "
            "other benchmark's ratio uses."
        ],
    }
