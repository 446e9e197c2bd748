"""Count every message of the signal topics over a soak run, as an independent witness.

    python bench/soak_probe.py --duration 3600

Protocol with its caller (lines on stdout, flushed):

1. ``READY`` once a second subscriber (the recorder) is on ``/acld/tip_displacement``: the
   caller may now start the publishers, and no sample can be published before both listen.
2. ``MEASURING`` at the first tip sample; the window of ``--duration`` seconds starts.
3. ``WINDOW-END`` when it has passed: the caller stops the publishers.
4. After ``--quiet`` seconds without a message (at most 60 s more), one JSON line with the
   count of messages and of distinct stamps per topic; with ``--stamps-out FILE.npz`` every
   received stamp too (int64 ns, one array per topic, in arrival order).

The subscriptions are reliable with a deep queue (10,000), as the recorder's, so the probe
counts what was published once both were matched.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from harness import add_source_paths

DEPTH = 10_000
MAX_DRAIN_S = 60.0


def stamp_key(topic: str) -> str:
    """The .npz key of a topic's stamps: ``/acld/tip_displacement`` -> ``acld__tip_displacement``."""
    return topic.strip("/").replace("/", "__")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="window, s")
    parser.add_argument("--quiet", type=float, default=2.0, help="silence that ends the count, s")
    parser.add_argument("--start-timeout", type=float, default=180.0, help="wait for the graph, s")
    parser.add_argument("--stamps-out", help="write the received stamps to this .npz file")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and args.quiet > 0 and args.start_timeout > 0):
        print("error: --duration, --quiet and --start-timeout must be > 0", file=sys.stderr)
        return 2

    add_source_paths()
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from acld_core.contract import SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import stamp_to_ns

    qos = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init()
    node = rclpy.create_node("acld_bench_soak_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    topics = (TIP_TOPIC, VOLTAGE_TOPIC, SPEAKER_TOPIC)
    counts = dict.fromkeys(topics, 0)
    stamps: dict[str, list[int]] = {t: [] for t in topics}
    last_arrival = [time.monotonic()]

    def counter(topic: str):
        def on_message(msg) -> None:
            counts[topic] += 1
            stamps[topic].append(stamp_to_ns(msg.header.stamp))
            last_arrival[0] = time.monotonic()

        return on_message

    for topic in topics:
        node.create_subscription(Vector3Stamped, topic, counter(topic), qos)

    def spin_until(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.05)
        return True

    result: dict
    try:
        if not spin_until(lambda: node.count_subscribers(TIP_TOPIC) >= 2, args.start_timeout):
            result = {"error": f"no recorder subscribed to {TIP_TOPIC} within {args.start_timeout} s"}
        else:
            print("READY", flush=True)
            if not spin_until(lambda: counts[TIP_TOPIC] > 0, args.start_timeout):
                result = {"error": f"no tip sample within {args.start_timeout} s"}
            else:
                print("MEASURING", flush=True)
                end = time.monotonic() + args.duration
                spin_until(lambda: time.monotonic() > end, args.duration + 1.0)
                print("WINDOW-END", flush=True)
                drained = spin_until(lambda: time.monotonic() - last_arrival[0] > args.quiet, MAX_DRAIN_S)
                result = {
                    "counts": counts,
                    "distinct_stamps": {t: len(set(s)) for t, s in stamps.items()},
                    "drained": drained,
                }
                if args.stamps_out:
                    import numpy as np

                    arrays = {stamp_key(t): np.asarray(s, dtype=np.int64) for t, s in stamps.items()}
                    np.savez(args.stamps_out, **arrays)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result))
    return 1 if "error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
