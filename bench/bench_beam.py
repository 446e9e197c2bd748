"""The beam node: lockstep speed with a controller in the loop, realtime rate jitter, step cost.

Run by ``run.py`` (``--only beam``). The same file is the probe process it starts::

    python bench/bench_beam.py respond --duration S   # answers every tip sample (P law), JSON
    python bench/bench_beam.py listen --duration S    # records tip stamps and arrivals, JSON

Options: ``beam.elements=N`` (finite elements of the model, default 5).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

TITLE = "Beam node: lockstep speed, realtime jitter, plant step cost"
ORDER = 20
DEFAULT_DURATION_S = 15.0
SAMPLE_RATE_HZ = 200.0


def _probe(mode: str, duration_s: float, gain: float) -> dict[str, Any]:
    """The probe process: a P-law responder (lockstep) or a listener (realtime)."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init()
    node = rclpy.create_node(f"bench_beam_{mode}")
    publisher = node.create_publisher(Vector3Stamped, "/acld/control_voltage", qos)
    arrivals: list[float] = []
    stamps: list[int] = []
    answer = Vector3Stamped()

    wall: list[float] = []

    def on_tip(msg: Vector3Stamped) -> None:
        arrivals.append(time.monotonic())
        wall.append(time.time())
        stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        if mode == "respond":
            answer.header.stamp = msg.header.stamp
            answer.vector.x = -gain * msg.vector.z
            publisher.publish(answer)

    node.create_subscription(Vector3Stamped, "/acld/tip_displacement", on_tip, qos)
    print("READY", flush=True)
    deadline_first = time.monotonic() + 60.0
    while not arrivals and time.monotonic() < deadline_first:
        rclpy.spin_once(node, timeout_sec=0.05)
    print("MEASURING", flush=True)
    start = time.monotonic()
    first = len(arrivals)
    while time.monotonic() - start < duration_s:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    if not arrivals:
        return {"error": "no tip sample arrived"}
    t = np.array(arrivals[first:])
    s = np.array(stamps[first:], dtype=np.int64) * 1e-9
    result: dict[str, Any] = {"samples": int(t.size), "wall_s": float(t[-1] - t[0])}
    if t.size > 2:
        gaps = np.diff(t)
        result["samples_per_s"] = float((t.size - 1) / (t[-1] - t[0]))
        result["arrival_interval_p50_s"] = float(np.percentile(gaps, 50))
        result["arrival_interval_p99_s"] = float(np.percentile(gaps, 99))
        result["arrival_interval_max_s"] = float(gaps.max())
        ds = np.diff(s)
        period = 1.0 / SAMPLE_RATE_HZ
        result["arrival_interval_std_s"] = float(gaps.std())
        result["arrival_interval_p99_dev_s"] = float(np.percentile(np.abs(gaps - period), 99))
        result["stamp_rate_hz"] = float((s.size - 1) / (s[-1] - s[0])) if s[-1] > s[0] else 0.0
        result["skipped_slots"] = int(np.sum(np.round(ds / period)) - ds.size)
        result["slots"] = int(np.round((s[-1] - s[0]) / period))
        # Sample instant (stamp, wall clock) to arrival at the probe (wall clock).
        delay = np.array(wall[first:]) - s
        result["sample_to_arrival_p50_s"] = float(np.percentile(delay, 50))
        result["sample_to_arrival_p99_s"] = float(np.percentile(delay, 99))
        result["sample_to_arrival_max_s"] = float(delay.max())
    return result


def _step_cost(elements: int) -> dict[str, Any]:
    from harness import add_source_paths

    add_source_paths()
    from acld_plant.beam import beam_model
    from acld_plant.simulator import BeamSimulator

    model = beam_model("acld", 20.0, "paper", elements)
    sim = BeamSimulator(model)
    steps = 20000
    start = time.perf_counter()
    for k in range(steps):
        sim.measure()
        sim.command_voltage(0.0 if k % 2 else 1.0)
        sim.advance()
    elapsed = time.perf_counter() - start
    # The beam node's split: the sample path (end of the period, the reading) apart from what
    # is done after the publication (the free response, the next noise).
    path = after = 0.0
    for k in range(steps):
        sim.command_voltage(0.0 if k % 2 else 1.0)
        t0 = time.perf_counter()
        sim.end_period()
        sim.measure()
        t1 = time.perf_counter()
        sim.begin_period()
        after += time.perf_counter() - t1
        path += t1 - t0
    return {
        "n_states": model.n_states,
        "step_s": elapsed / steps,
        "sample_path_s": path / steps,
        "after_publication_s": after / steps,
    }


def _run_graph(ctx, name: str, beam_args: list[str], with_speaker: bool, mode: str, duration: float):
    """One graph (probe, optional speaker, beam): the probe's figures and the beam's CPU (%).

    The beam's CPU (user + system time of its process tree, as a percentage of one core) is
    taken over the probe's measuring window, from its ``MEASURING`` line to its result.
    """
    from harness import BenchError, Child, load_json_line, process_tree_cpu_s

    children = []
    try:
        probe = Child(
            [sys.executable, str(Path(__file__).resolve()), mode, "--duration", str(duration)],
            ctx.env,
            ctx.work_dir / f"{name}-probe.log",
        )
        children.append(probe)
        if probe.read_line(timeout_s=60.0) is None:
            raise BenchError(f"{name}: the probe did not start; log {probe.log_path}")
        if with_speaker:
            children.append(
                Child(
                    [
                        "ros2",
                        "run",
                        "acld_plant",
                        "speaker",
                        "--ros-args",
                        "-p",
                        "use_sim_time:=true",
                        "-p",
                        "signal:=white",
                        "-p",
                        "amplitude_n:=0.01",
                        "-p",
                        f"seed:={ctx.seed}",
                    ],
                    ctx.env,
                    ctx.work_dir / f"{name}-speaker.log",
                )
            )
        beam = Child(
            ["ros2", "run", "acld_plant", "beam", "--ros-args", *beam_args],
            ctx.env,
            ctx.work_dir / f"{name}-beam.log",
        )
        children.append(beam)
        marker = probe.read_line(timeout_s=90.0)
        if marker is None or not marker.startswith("MEASURING"):
            raise BenchError(f"{name}: the probe saw no tip sample; logs in {ctx.work_dir}")
        cpu0, wall0 = process_tree_cpu_s(beam.pid) or 0.0, time.monotonic()
        result = load_json_line(probe.communicate(timeout_s=duration + 120.0))
        cpu1, wall1 = process_tree_cpu_s(beam.pid) or 0.0, time.monotonic()
        if "error" in result:
            raise BenchError(f"{name}: {result['error']}; logs in {ctx.work_dir}")
        result["beam_cpu_percent"] = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
        return result
    finally:
        for child in reversed(children):
            child.stop()


def run(ctx) -> dict[str, Any]:
    from harness import ratio

    duration = ctx.duration(DEFAULT_DURATION_S, quick_s=3.0)
    elements = int(ctx.options.get("beam.elements", 5))
    cost = _step_cost(elements)
    ctx.log(f"plant step {cost['step_s'] * 1e6:.1f} us ({cost['n_states']} states)")
    lockstep = ["-p", "clock:=lockstep", "-p", f"n_elements:={elements}", "-p", f"seed:={ctx.seed}"]
    solo = _run_graph(
        ctx, "lockstep", [*lockstep, "-p", "lockstep_wait_for:=control_voltage"], False, "respond", duration
    )
    ctx.log(f"lockstep beam + responder: {solo['samples_per_s']:.0f} steps/s")
    full = _run_graph(
        ctx,
        "lockstep-speaker",
        [*lockstep, "-p", "lockstep_wait_for:=control_voltage,speaker"],
        True,
        "respond",
        duration,
    )
    ctx.log(f"lockstep beam + speaker + responder: {full['samples_per_s']:.0f} steps/s")
    realtime = _run_graph(ctx, "realtime", ["-p", f"n_elements:={elements}"], False, "listen", duration)
    ms = 1e3
    base = ctx.baseline.round_trips_per_s if ctx.baseline else float("nan")
    rtt50 = ctx.baseline.rtt_p50_s if ctx.baseline else float("nan")
    rows = [
        {
            "quantity": f"plant step (measure + advance), {cost['n_states']} states",
            "value": f"{cost['step_s'] * 1e6:.1f} us",
            "ratio to baseline": "",
        },
        {
            "quantity": "of which on the sample path (end of period + reading) / after the publication",
            "value": f"{cost['sample_path_s'] * 1e6:.1f} / {cost['after_publication_s'] * 1e6:.1f} us",
            "ratio to baseline": "",
        },
        {
            "quantity": "lockstep steps/s, beam + P-law responder",
            "value": f"{solo['samples_per_s']:.0f}",
            "ratio to baseline": f"{ratio(solo['samples_per_s'], base):.2f} of the ping-pong round trips/s",
        },
        {
            "quantity": "lockstep steps/s, beam + speaker + responder",
            "value": f"{full['samples_per_s']:.0f}",
            "ratio to baseline": f"{ratio(full['samples_per_s'], base):.2f} of the ping-pong round trips/s",
        },
        {
            "quantity": "lockstep speed-up over real time (beam + responder)",
            "value": f"{solo['samples_per_s'] / SAMPLE_RATE_HZ:.1f} x",
            "ratio to baseline": "",
        },
        {
            "quantity": "realtime samples published / sample slots (rest counted missed)",
            "value": f"{realtime['samples']} / {realtime['slots'] + 1}",
            "ratio to baseline": "",
        },
        {
            "quantity": "realtime arrival interval std / p99 deviation from 5 ms",
            "value": f"{realtime['arrival_interval_std_s'] * ms:.3f} / "
            f"{realtime['arrival_interval_p99_dev_s'] * ms:.3f} ms",
            "ratio to baseline": "",
        },
        {
            "quantity": "beam CPU, % of one core: lockstep (beam + responder) / realtime 200 Hz",
            "value": f"{solo['beam_cpu_percent']:.1f} / {realtime['beam_cpu_percent']:.1f}",
            "ratio to baseline": "",
        },
        {
            "quantity": "realtime sample instant to arrival p50 / p99 / max",
            "value": " / ".join(
                f"{realtime[f'sample_to_arrival_{q}_s'] * ms:.3f}" for q in ("p50", "p99", "max")
            )
            + " ms",
            "ratio to baseline": (
                f"p50 {ratio(realtime['sample_to_arrival_p50_s'], rtt50 / 2):.2f} x half the RTT p50"
            ),
        },
    ]
    return {
        "rows": rows,
        "data": {"step_cost": cost, "lockstep": solo, "lockstep_speaker": full, "realtime": realtime},
        "targets": [
            {
                "target": "lockstep several times real time with a controller in the loop (>= 3x)",
                "met": solo["samples_per_s"] >= 3 * SAMPLE_RATE_HZ,
                "detail": f"{solo['samples_per_s'] / SAMPLE_RATE_HZ:.1f} x",
            },
        ],
        "notes": [
            f"{duration:g} s per graph after the first sample; acld / paper stack, {elements} elements, "
            "default 1 kHz internal rate. The responder is a separate rclpy process answering each "
            "tip sample with -g y stamped like the sample (what a controller does); the speaker "
            "runs white noise under use_sim_time. Realtime: the beam's 200 Hz steady timer; samples "
            "are stamped on the wall-clock sample grid t0 + k dt, so the delay from the stamp to the "
            "arrival at the probe includes how late the beam published."
        ],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("respond", "listen"))
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S)
    parser.add_argument("--gain", type=float, default=2000.0, help="P-law gain, V/m")
    args = parser.parse_args(argv)
    print(json.dumps(_probe(args.mode, args.duration, args.gain)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
