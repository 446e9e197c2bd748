"""Bare rclpy ping-pong between two processes over Fast DDS: the yardstick of every node benchmark.

Two roles, each its own process::

    python bench/pingpong.py echo --executor events                  # answers every /bench/ping
    python bench/pingpong.py ping --executor events --duration 10    # prints one JSON line

Both use the contract's signal QoS (reliable, keep-last 10) and ``geometry_msgs/Vector3Stamped``,
the message every signal of the graph uses, and the executor the nodes use
(``acld_ros.spin.make_executor``): ``--executor events`` (rclpy's C++ events executor)
or ``single_threaded`` (the stock ``SingleThreadedExecutor``); both processes use the same one.
The pinger keeps one ping in flight: it publishes, spins until the answer with the same
sequence number (carried in ``vector.x``) arrives, records the round-trip time from
``time.perf_counter_ns`` and sends the next one. So round trips per second is the inverse of the
mean round-trip time, and the round trip is what a sample to actuation hop costs with nothing in
between: two DDS deliveries and two Python callbacks.

``python bench/run.py --only pingpong`` runs both and reports the result.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from harness import add_source_paths, summarize

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"


def _qos():
    add_source_paths()
    from acld_ros.topics import SIGNAL_QOS

    return SIGNAL_QOS


def echo_main(args: argparse.Namespace) -> int:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import ExternalShutdownException

    qos = _qos()
    from acld_ros.spin import close_executor, make_executor, spin_until_shutdown

    rclpy.init()
    node = rclpy.create_node("bench_pingpong_echo")
    executor, _ = make_executor(node.context, args.executor)
    executor.add_node(node)
    publisher = node.create_publisher(Vector3Stamped, PONG_TOPIC, qos)
    node.create_subscription(Vector3Stamped, PING_TOPIC, publisher.publish, qos)
    try:
        spin_until_shutdown(executor, node.context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        close_executor(executor, node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def ping_main(args: argparse.Namespace) -> int:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    qos = _qos()
    from acld_ros.spin import close_executor, make_executor

    rclpy.init()
    node = rclpy.create_node("bench_pingpong_ping")
    executor, kind = make_executor(node.context, args.executor)
    executor.add_node(node)
    answers: list[float] = []
    node.create_subscription(Vector3Stamped, PONG_TOPIC, lambda m: answers.append(m.vector.x), qos)
    publisher = node.create_publisher(Vector3Stamped, PING_TOPIC, qos)

    # Both directions matched before the first ping.
    deadline = time.monotonic() + args.match_timeout
    while publisher.get_subscription_count() < 1 or node.count_publishers(PONG_TOPIC) < 1:
        if time.monotonic() > deadline:
            print(json.dumps({"error": f"no echo matched within {args.match_timeout} s"}))
            return 1
        executor.spin_once(timeout_sec=0.05)

    message = Vector3Stamped()
    rtts_ns: list[int] = []
    lost = 0
    sequence = 0
    timeout_ns = int(args.answer_timeout * 1e9)
    measure_start = None
    end = time.monotonic() + args.warmup_s + args.duration
    while time.monotonic() < end and sequence < args.max_round_trips:
        sequence += 1
        message.vector.x = float(sequence)
        message.header.stamp = node.get_clock().now().to_msg()
        answers.clear()
        t0 = time.perf_counter_ns()
        publisher.publish(message)
        answered = False
        while True:
            executor.spin_once(timeout_sec=args.answer_timeout)
            if answers and answers[-1] == float(sequence):
                answered = True
                break
            if time.perf_counter_ns() - t0 > timeout_ns:
                break
        t1 = time.perf_counter_ns()
        if measure_start is None:
            if time.monotonic() < end - args.duration:
                continue  # warm-up round trip, not recorded
            measure_start = t0
        if answered:
            rtts_ns.append(t1 - t0)
        else:
            lost += 1
    measured_s = (time.perf_counter_ns() - measure_start) / 1e9 if measure_start is not None else 0.0
    close_executor(executor, node)
    node.destroy_node()
    rclpy.try_shutdown()
    if not rtts_ns:
        print(json.dumps({"error": "no round trip completed", "lost": lost}))
        return 1
    result = summarize([r / 1e9 for r in rtts_ns], "rtt")
    result.update(
        {
            "round_trips": len(rtts_ns),
            "lost": lost,
            "measured_s": measured_s,
            "round_trips_per_s": len(rtts_ns) / measured_s if measured_s > 0 else float("nan"),
            "executor": kind,
        }
    )
    print(json.dumps(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    roles = parser.add_subparsers(dest="role", required=True)
    echo = roles.add_parser("echo", help="answer every ping")
    ping = roles.add_parser("ping", help="send pings, print one JSON line of statistics")
    for role in (echo, ping):
        role.add_argument(
            "--executor",
            choices=("events", "single_threaded"),
            default=None,
            help="executor of this process (default: the nodes', events where rclpy has it)",
        )
    ping.add_argument("--duration", type=float, default=10.0, help="measuring time, s (default 10)")
    ping.add_argument("--warmup-s", type=float, default=1.0, help="unrecorded warm-up, s (default 1)")
    ping.add_argument("--max-round-trips", type=int, default=10_000_000, help="upper bound on pings")
    ping.add_argument("--answer-timeout", type=float, default=1.0, help="a ping is lost after this, s")
    ping.add_argument("--match-timeout", type=float, default=20.0, help="wait for the echo, s")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.role == "echo":
        return echo_main(args)
    if args.duration <= 0 or args.warmup_s < 0 or args.answer_timeout <= 0:
        print("error: --duration and --answer-timeout must be > 0, --warmup-s >= 0", file=sys.stderr)
        return 2
    return ping_main(args)


if __name__ == "__main__":
    sys.exit(main())
