"""One process or four: the composed graph against one process per node, in the same run.

The loop (beam, speaker, H-infinity controller and the recorder) once as four ``ros2 run``
processes (``graph --process-per-node``'s arrangement) and once composed in one container
(``ros2 run acld_bringup compose beam speaker hinf record``: one process, one events
executor), with the same parameters, measured by the same passive probe in another process
(``loop_probe.py``), in alternation: lockstep speed (simulated s per wall s) and the realtime
loop's latency from the tip sample's stamp to the voltage's arrival at the probe. The ratios
composed / process-per-node are what composing buys on this machine.

A third arrangement, the container without the recorder and the recorder in its own process,
says where the recorder belongs (its MCAP writing and compression hold the interpreter lock
of its process).

Options: ``compose.lockstep_s`` (default 15; quick 5), ``compose.realtime_s`` (default 30;
quick 5), ``compose.warmup_s`` (default 3), ``compose.rounds`` (default 1: each arrangement
once per clock; more alternate them again), ``compose.record=0|1`` (default 1).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from typing import Any

from graph_nodes import NodeSet, probe_window, require, start_container, start_loop, start_node
from harness import BENCH_DIR, BenchContext, Child, load_json_line, ratio

TITLE = "Composed: the loop in one process against one process per node (same run)"
ORDER = 23
SAMPLE_RATE_HZ = 200.0
PERIOD_S = 1.0 / SAMPLE_RATE_HZ
#: The composed graph's targets.
TARGET_REALTIME_FACTOR = 15.0
TARGET_P99_S = 1.0e-3
TARGET_P999_S = 2.0e-3
TARGET_CPU_PERCENT = 35.0
#: In the command line of the controller's check process (acld_controller.off_path), which the
#: CPU figures leave out.
CHECK_PROCESS_MARK = "from multiprocessing"
#: The arrangements: the loop as four processes, composed in one, composed with the recorder
#: in a process of its own (where the recorder belongs: its MCAP writing holds the interpreter
#: lock of whatever process it runs in).
ARRANGEMENTS = ("process_per_node", "composed", "recorder_apart")
LABELS = {
    "process_per_node": "process per node",
    "composed": "composed",
    "recorder_apart": "composed, recorder apart",
}


def window(
    ctx: BenchContext,
    arrangement: str,
    clock: str,
    duration_s: float,
    warmup_s: float,
    record: bool,
    tag: str,
):
    """One measuring window: the probe's figures and the CPU (% of one core) of all the loop's
    processes together."""
    mode = "lockstep" if clock == "lockstep" else "latency"
    probe_args = ["--rate-hz", str(SAMPLE_RATE_HZ)] if mode == "lockstep" else []
    ctx = dataclasses.replace(ctx, work_dir=ctx.work_dir / f"{arrangement}_{clock}_{tag}")
    ctx.work_dir.mkdir(parents=True, exist_ok=True)
    # Not counted: the controller's check process (multiprocessing's spawned interpreter),
    # idle after its start but importing at the lowest priority for seconds of CPU, which on a
    # loaded machine may fall in a window or not.
    with NodeSet(ctx, skip_cmdline=CHECK_PROCESS_MARK) as nodes:
        if arrangement == "composed":
            start_container(ctx, nodes, clock, record)
        elif arrangement == "recorder_apart":
            start_node(ctx, nodes, "recorder", clock)
            start_container(ctx, nodes, clock, record=False)
        else:
            start_loop(ctx, nodes, clock, record)
        data, cpu = probe_window(
            ctx, nodes, mode, duration_s, warmup_s, name=f"probe_{arrangement}", probe_args=probe_args
        )
        nodes.check_alive()
    return {
        "probe": data,
        "cpu_percent": sum(cpu.values()),
        "cpu_by_process": cpu,
        "load_average_1min": os.getloadavg()[0],
    }


def floor_window(ctx: BenchContext, steps: int) -> dict[str, Any]:
    """``compose_floor.py``: the composed lockstep loop's traffic with no node code, one process."""
    child = Child(
        [sys.executable, str(BENCH_DIR / "compose_floor.py"), "--steps", str(steps)],
        ctx.env,
        ctx.work_dir / "compose_floor.log",
    )
    try:
        data = load_json_line(child.communicate(timeout_s=600.0))
    finally:
        child.stop()
    data["load_average_1min"] = os.getloadavg()[0]
    return data


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[len(ordered) // 2] if ordered else float("nan")


def run(ctx: BenchContext) -> dict[str, Any]:
    record = ctx.options.get("compose.record", "1") not in ("0", "false", "no")
    require(["beam", "speaker", "controller", *(("recorder",) if record else ())], ctx.env)
    lockstep_s = 5.0 if ctx.quick else float(ctx.options.get("compose.lockstep_s", "15"))
    realtime_s = 5.0 if ctx.quick else float(ctx.options.get("compose.realtime_s", "30"))
    warmup = float(ctx.options.get("compose.warmup_s", "3"))
    rounds = max(1, int(ctx.options.get("compose.rounds", "1")))
    arrangements = [a for a in ARRANGEMENTS if record or a != "recorder_apart"]
    measured: dict[str, dict[str, list[dict[str, Any]]]] = {
        clock: {arrangement: [] for arrangement in arrangements} for clock in ("lockstep", "realtime")
    }
    floors: list[dict[str, Any]] = []
    for index in range(rounds):
        ctx.log(f"compose: round {index + 1}, lockstep floor (the traffic with no node code)")
        floors.append(floor_window(ctx, round(lockstep_s * SAMPLE_RATE_HZ)))
        for clock, duration in (("lockstep", lockstep_s), ("realtime", realtime_s)):
            for arrangement in arrangements:
                ctx.log(f"compose: round {index + 1}, {clock}, {arrangement} ({duration:g} s)")
                measured[clock][arrangement].append(
                    window(ctx, arrangement, clock, duration, warmup, record, tag=str(index))
                )

    def figure(clock: str, arrangement: str, key: str) -> float:
        return _median([w["probe"][key] for w in measured[clock][arrangement]])

    def cpu(clock: str, arrangement: str) -> float:
        return _median([w["cpu_percent"] for w in measured[clock][arrangement]])

    rows: list[dict[str, str]] = []

    def row(quantity: str, values: dict[str, float], fmt: str) -> None:
        entry = {"quantity": quantity}
        entry.update({LABELS[a]: fmt.format(values[a]) for a in arrangements})
        entry["composed / process per node"] = f"{ratio(values['composed'], values['process_per_node']):.2f}"
        if "recorder_apart" in values:
            entry["recorder apart / composed"] = f"{ratio(values['recorder_apart'], values['composed']):.2f}"
        rows.append(entry)

    row(
        "lockstep: simulated s per wall s",
        {a: figure("lockstep", a, "realtime_factor") for a in arrangements},
        "{:.2f}",
    )
    row(
        "lockstep: CPU s per 1000 steps, all processes",
        {a: 10.0 * cpu("lockstep", a) / figure("lockstep", a, "steps_per_s") for a in arrangements},
        "{:.3f}",
    )
    floor_factor = _median([f["realtime_factor"] for f in floors])
    floor_cpu = 1e3 * _median([f["cpu_s_per_step"] for f in floors])
    composed_step_cpu = 10.0 * cpu("lockstep", "composed") / figure("lockstep", "composed", "steps_per_s")
    entry = {"quantity": "lockstep floor: the same traffic, no node code, one process (compose_floor.py)"}
    entry.update({LABELS[a]: "" for a in arrangements})
    entry["composed"] = f"{floor_factor:.2f} x, {floor_cpu:.3f} CPU s per 1000 steps"
    entry["composed / process per node"] = ""
    if "recorder_apart" in arrangements:
        entry["recorder apart / composed"] = ""
    rows.append(entry)
    for key, label in (("p50", "p50"), ("p99", "p99"), ("p999", "p99.9"), ("max", "max")):
        row(
            f"realtime: sample to voltage, {label}, ms",
            {a: 1e3 * figure("realtime", a, f"loop_{key}_s") for a in arrangements},
            "{:.3f}",
        )
    for key, label in (("late_answers", "answered later than one period"), ("missed", "missed samples")):
        row(f"realtime: {label}", {a: figure("realtime", a, key) for a in arrangements}, "{:.0f}")
    row(
        "realtime: CPU, all processes, % of one core", {a: cpu("realtime", a) for a in arrangements}, "{:.1f}"
    )
    base = ctx.baseline
    composed_p99 = figure("realtime", "composed", "loop_p99_s")
    composed_p999 = figure("realtime", "composed", "loop_p999_s")
    factor = figure("lockstep", "composed", "realtime_factor")
    composed_cpu = cpu("realtime", "composed")
    if base:
        entry = {"quantity": "realtime p99 / two-process ping-pong RTT p99 (same run)"}
        for a in arrangements:
            entry[LABELS[a]] = f"{ratio(figure('realtime', a, 'loop_p99_s'), base.rtt_p99_s):.2f}"
        entry["composed / process per node"] = ""
        if "recorder_apart" in arrangements:
            entry["recorder apart / composed"] = ""
        rows.append(entry)
    late = figure("realtime", "composed", "late_answers")
    missed = figure("realtime", "composed", "missed")
    targets = [
        {
            "target": f"composed lockstep with the recorder at least {TARGET_REALTIME_FACTOR:g} x real time",
            "met": factor >= TARGET_REALTIME_FACTOR,
            "detail": f"{factor:.2f} x",
        },
        {
            "target": f"composed realtime p99 at most {TARGET_P99_S * 1e3:g} ms",
            "met": composed_p99 <= TARGET_P99_S,
            "detail": f"{composed_p99 * 1e3:.3f} ms",
        },
        {
            "target": f"composed realtime p99.9 at most {TARGET_P999_S * 1e3:g} ms",
            "met": composed_p999 <= TARGET_P999_S,
            "detail": f"{composed_p999 * 1e3:.3f} ms",
        },
        {
            "target": "composed realtime: every sample answered, none later than the period",
            "met": late == 0 and missed == 0,
            "detail": f"{late:.0f} late, {missed:.0f} missed",
        },
        {
            "target": f"composed process at 200 Hz at most {TARGET_CPU_PERCENT:g} % of one core",
            "met": composed_cpu <= TARGET_CPU_PERCENT,
            "detail": f"{composed_cpu:.1f} %",
        },
    ]
    loads = [w["load_average_1min"] for c in measured.values() for ws in c.values() for w in ws]
    loads += [f["load_average_1min"] for f in floors]
    return {
        "rows": rows,
        "targets": targets,
        "notes": [
            f"Loop: beam, speaker (white), H-infinity controller{', recorder' if record else ''}; "
            f"{lockstep_s:g} s of lockstep and {realtime_s:g} s of realtime measured per window after "
            f"a {warmup:g} s warm-up; {rounds} round(s), each arrangement once per clock and round, "
            "alternating; medians over the rounds. The probe (bench/loop_probe.py) runs in its own "
            "process; CPU is that of every process of the loop together over the probe's window "
            "(the controller's check process, idle once started, left out).",
            "Lockstep floor (bench/compose_floor.py): the composed loop's messages, readers and "
            "executor in one process with no model, law or bag; whatever the composed graph spends "
            f"per step beyond it is node code (median {composed_step_cpu / max(floor_cpu, 1e-9):.1f} x the "
            "floor's CPU per step in this run).",
            "The machine is shared: 1-minute load average at the end of each window "
            f"{min(loads):.1f} to {max(loads):.1f} (the machine line gives it at the start only); "
            "ratios are of windows of the same run, alternating.",
            "Process per node: four ros2 run processes (graph --process-per-node's arrangement). "
            "Composed: ros2 run acld_bringup compose beam speaker hinf record with the same "
            "parameters from one parameter file (graph's default). Composed, recorder apart: "
            "compose beam speaker hinf and ros2 run acld_identification record.",
        ],
        "data": {clock: {a: measured[clock][a] for a in arrangements} for clock in measured}
        | {"floor": floors},
    }
