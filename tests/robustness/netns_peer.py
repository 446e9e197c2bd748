"""A tiny rclpy process for the network-namespace tests: a talker or a listener of Vector3Stamped.

    python netns_peer.py talker --rate 50 --count 100000   # publishes sequence numbers in vector.x
    python netns_peer.py listener                          # prints "recv <seq>" for each message
    python netns_peer.py watch                             # prints what the beam applied, and its watchdog

Both use the contract's signal QoS on ``/acld/netns_probe``. The listener prints ``ready`` once
it has created its subscription and ``matched`` when a talker is discovered, each on its own
line and flushed, so a test can follow it through its log file. The watcher prints
``applied <stamp ns> <volts>`` for every ``/acld/applied_voltage`` sample of the beam and
``watchdog <True|False>`` for every ``/diagnostics`` status of ``acld_beam``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "ros_ws" / "src" / "acld_plant"))

TOPIC = "/acld/netns_probe"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("role", choices=("talker", "listener", "watch"))
    parser.add_argument("--rate", type=float, default=50.0, help="talker rate, Hz")
    parser.add_argument("--count", type=int, default=100_000, help="talker: messages before exiting")
    parser.add_argument("--lifetime", type=float, default=120.0, help="exit after this many seconds")
    args = parser.parse_args(argv)

    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from acld_core.contract import APPLIED_VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS, stamp_to_ns

    rclpy.init()
    node = rclpy.create_node(f"acld_netns_{args.role}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + args.lifetime
    try:
        if args.role == "talker":
            publisher = node.create_publisher(Vector3Stamped, TOPIC, SIGNAL_QOS)
            message = Vector3Stamped()
            period = 1.0 / args.rate
            next_time = time.monotonic()
            for sequence in range(1, args.count + 1):
                if time.monotonic() > end:
                    break
                message.header.stamp = node.get_clock().now().to_msg()
                message.vector.x = float(sequence)
                publisher.publish(message)
                print(f"sent {sequence}", flush=True)
                next_time += period
                while time.monotonic() < next_time:
                    executor.spin_once(timeout_sec=max(0.0, next_time - time.monotonic()))
        elif args.role == "watch":
            from diagnostic_msgs.msg import DiagnosticArray

            def on_applied(message: Vector3Stamped) -> None:
                print(f"applied {stamp_to_ns(message.header.stamp)} {message.vector.x!r}", flush=True)

            def on_diagnostics(array: DiagnosticArray) -> None:
                for status in array.status:
                    if status.name == "acld_beam":
                        values = {kv.key: kv.value for kv in status.values}
                        print(f"watchdog {values.get('watchdog_active')}", flush=True)

            node.create_subscription(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, on_applied, SIGNAL_QOS)
            node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
            print("ready", flush=True)
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.1)
        else:
            matched = False

            def on_message(message: Vector3Stamped) -> None:
                print(f"recv {int(message.vector.x)}", flush=True)

            node.create_subscription(Vector3Stamped, TOPIC, on_message, SIGNAL_QOS)
            print("ready", flush=True)
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.1)
                if not matched and node.count_publishers(TOPIC) > 0:
                    matched = True
                    print("matched", flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
