"""A passive probe of the running graph, on the beam's host: control-loop latency or lockstep speed.

    python bench/loop_probe.py latency --duration 120 --warmup 5
    python bench/loop_probe.py lockstep --duration 30 --warmup 3

It only subscribes (to ``/acld/tip_displacement``, ``/acld/control_voltage``, ``/clock`` and
``/diagnostics``), so it asks nothing of the nodes and changes nothing they do; the beam never
waits for it. It prints one JSON line when done.

``latency`` (realtime graph). The beam stamps each tip sample with the wall time of the
sample; the controller answers with a voltage carrying the same stamp. The probe takes the
wall time (``time.time_ns``, the clock the stamps come from) at which each answer reaches it
and reports ``arrival - stamp``: sensor sample to actuation command, across two DDS hops and the
controller, as the beam receives it (the probe sits where the beam's subscription sits, on the
same host, with the same QoS). A tip sample with no answer by the end of the run (1 s of grace)
is a missed sample. Gaps between consecutive tip stamps longer than 1.5 sample periods count
as samples the beam itself did not publish on time.

``lockstep`` (lockstep graph). The beam publishes ``/clock`` once per step; simulated seconds
per wall second is the advance of ``/clock`` over the measuring window divided by its wall
duration, and steps per second the number of clock messages over the same window.

Both modes keep the last ``/diagnostics`` status of every node (``acld_beam``'s holds its own
count of missed samples).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

from harness import add_source_paths, summarize


def _diagnostics_values(array, last: dict) -> None:
    for status in array.status:
        last[status.name] = {kv.key: kv.value for kv in status.values} | {"_message": status.message}


def run(args: argparse.Namespace, diagnostics: dict[str, dict]) -> dict:
    """Measure as ``args.mode`` says; fills ``diagnostics`` with the last status of each node."""
    add_source_paths()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from acld_core.contract import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS, stamp_to_ns

    rclpy.init()
    node = rclpy.create_node("acld_bench_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.create_subscription(
        DiagnosticArray, DIAGNOSTICS_TOPIC, lambda m: _diagnostics_values(m, diagnostics), 10
    )

    measuring = False
    tips: dict[int, int] = {}  # stamp -> arrival (ns), measuring window only
    answers: dict[int, int] = {}  # stamp -> arrival of the first voltage with that stamp (ns)
    duplicates = 0
    clocks: list[tuple[int, int]] = []  # (wall arrival ns, sim ns)
    seen = {"voltage": 0, "clock": 0}  # messages before the measuring window: the graph is up

    def on_tip(msg) -> None:
        arrival = time.time_ns()
        if measuring:
            tips.setdefault(stamp_to_ns(msg.header.stamp), arrival)

    def on_voltage(msg) -> None:
        nonlocal duplicates
        arrival = time.time_ns()
        seen["voltage"] += 1
        if measuring:
            stamp = stamp_to_ns(msg.header.stamp)
            if stamp in answers:
                duplicates += 1
            else:
                answers[stamp] = arrival

    def on_clock(msg) -> None:
        seen["clock"] += 1
        if measuring:
            clocks.append((time.monotonic_ns(), stamp_to_ns(msg.clock)))

    if args.mode == "latency":
        node.create_subscription(Vector3Stamped, TIP_TOPIC, on_tip, SIGNAL_QOS)
        node.create_subscription(Vector3Stamped, VOLTAGE_TOPIC, on_voltage, SIGNAL_QOS)
        wanted, first = (TIP_TOPIC, VOLTAGE_TOPIC), "voltage"
    else:
        node.create_subscription(Clock, CLOCK_TOPIC, on_clock, SIGNAL_QOS)
        wanted, first = (CLOCK_TOPIC,), "clock"

    try:
        deadline = time.monotonic() + args.start_timeout
        # Up means: every topic has a publisher and the first answer (or step) has arrived; a
        # controller still loading its laws publishes nothing before that.
        while any(node.count_publishers(t) < 1 for t in wanted) or not seen[first]:
            if time.monotonic() > deadline:
                missing = [t for t in wanted if node.count_publishers(t) < 1]
                return {
                    "error": f"graph not up in {args.start_timeout} s (no publisher on {missing}, "
                    f"{seen[first]} {first} messages)"
                }
            executor.spin_once(timeout_sec=0.1)
        end_warmup = time.monotonic() + args.warmup
        while time.monotonic() < end_warmup:
            executor.spin_once(timeout_sec=0.05)
        publishers = {t: node.count_publishers(t) for t in wanted}
        if any(n != 1 for n in publishers.values()):
            # Two beams (or controllers) on one domain would mix their samples.
            return {"error": f"expected one publisher per topic, found {publishers}"}
        measuring = True
        print("MEASURING", flush=True)  # the caller meters CPU over the same window
        start_wall_ns = time.time_ns()
        start_mono = time.monotonic()
        end = start_mono + args.duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        measured_s = time.monotonic() - start_mono
        if args.mode == "latency":
            # Answers to the last samples may still be in flight: one more second for them only.
            stop_tips_ns = time.time_ns()
            grace_end = time.monotonic() + 1.0
            while time.monotonic() < grace_end:
                executor.spin_once(timeout_sec=0.05)
            return _latency_result(tips, answers, duplicates, stop_tips_ns, start_wall_ns, measured_s, args)
        return _lockstep_result(clocks, measured_s, args.rate_hz)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _latency_result(tips, answers, duplicates, stop_ns, start_ns, measured_s, args) -> dict:
    stamps = sorted(s for s in tips if start_ns <= s <= stop_ns)
    if len(stamps) < 2:
        return {"error": f"only {len(stamps)} tip samples arrived in {measured_s:.1f} s"}
    latencies = [(answers[s] - s) / 1e9 for s in stamps if s in answers]
    missed = sum(1 for s in stamps if s not in answers)
    one_way = [(tips[s] - s) / 1e9 for s in stamps]
    period_ns = 1e9 / args.rate_hz
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    late = sum(max(0, round(g / period_ns) - 1) for g in gaps if g > 1.5 * period_ns)
    result = {
        "samples": len(stamps),
        "answered": len(latencies),
        "missed": missed,
        # Answered after the next sample was due: the voltage acted a period late or more.
        "late_answers": sum(1 for latency in latencies if latency > period_ns / 1e9),
        "duplicate_answers": duplicates,
        "beam_gaps": late,
        "measured_s": measured_s,
        "sample_rate_hz": len(stamps) / measured_s,
    }
    if latencies:
        result.update(summarize(latencies, "loop"))
    result.update(summarize(one_way, "tip_delivery"))
    return result


def _lockstep_result(clocks, measured_s, rate_hz) -> dict:
    if len(clocks) < 2:
        return {"error": f"only {len(clocks)} /clock messages in {measured_s:.1f} s"}
    (w0, s0), (w1, s1) = clocks[0], clocks[-1]
    wall_s = (w1 - w0) / 1e9
    return {
        # The probe may lose /clock messages when it lags (keep-last 10): count steps by sim time.
        "clock_messages": len(clocks),
        "wall_s": wall_s,
        "sim_s": (s1 - s0) / 1e9,
        "realtime_factor": (s1 - s0) / (w1 - w0),
        "steps_per_s": (s1 - s0) / 1e9 * rate_hz / wall_s,
        "clock_backwards": sum(1 for a, b in itertools.pairwise(clocks) if b[1] <= a[1]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("latency", "lockstep"))
    parser.add_argument("--duration", type=float, default=120.0, help="measuring time, s")
    parser.add_argument("--warmup", type=float, default=5.0, help="unrecorded start, s")
    parser.add_argument("--rate-hz", type=float, default=200.0, help="the beam's sample rate, Hz")
    parser.add_argument("--start-timeout", type=float, default=60.0, help="wait for the publishers, s")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and args.warmup >= 0 and args.rate_hz > 0 and args.start_timeout > 0):
        print("error: --duration, --rate-hz, --start-timeout must be > 0 and --warmup >= 0", file=sys.stderr)
        return 2
    diagnostics: dict[str, dict] = {}
    result = run(args, diagnostics)
    result["diagnostics"] = diagnostics
    print(json.dumps(result))
    return 1 if "error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
