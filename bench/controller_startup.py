"""Controller start-up: from ``ros2 run acld_controller hinf`` to its first answered sample.

Usage (in an activated workspace; each run uses its own ROS domain)::

    python bench/controller_startup.py                       # the default model: shipped files
    python bench/controller_startup.py --runs 3 -- -p design_temperature_c:=21.0   # designs

The probe publishes a tip sample every 5 ms and measures, per run, the wall time from the
process start to the first ``/acld/control_voltage`` it receives. Extra arguments after ``--``
go to the node's ``--ros-args``. A run with ``--cache-dir`` empty (the default: a fresh
temporary cache) designs every combination the package does not ship.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import rclpy
from geometry_msgs.msg import Vector3Stamped

from acld_core.contract import TIP_TOPIC, VOLTAGE_TOPIC
from acld_ros.topics import SIGNAL_QOS


def one_start(node_args: list[str], domain: int, cache_dir: str, timeout_s: float) -> float:
    """Seconds from the start of the controller process to its first voltage."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ACLD_CACHE_DIR": cache_dir}
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    rclpy.init()
    probe = rclpy.create_node("startup_probe")
    answered: list[float] = []
    probe.create_subscription(
        Vector3Stamped, VOLTAGE_TOPIC, lambda _m: answered.append(time.monotonic()), SIGNAL_QOS
    )
    tip = probe.create_publisher(Vector3Stamped, TIP_TOPIC, SIGNAL_QOS)
    msg = Vector3Stamped()
    started = time.monotonic()
    command = ["ros2", "run", "acld_controller", "hinf", "--ros-args", "--log-level", "warn", *node_args]
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        k = 0
        while not answered and time.monotonic() - started < timeout_s and process.poll() is None:
            k += 1
            stamp_ns = k * 5_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            msg.vector.x = 1e-6
            tip.publish(msg)
            rclpy.spin_once(probe, timeout_sec=0.005)
        if not answered:
            raise RuntimeError(
                f"no answer within {timeout_s} s: {process.stderr.read() if process.poll() else ''}"
            )
        return answered[0] - started
    finally:
        process.terminate()
        process.wait(timeout=20)
        probe.destroy_node()
        rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--domain", type=int, default=150 + os.getpid() % 80, help="ROS domain of the runs")
    parser.add_argument(
        "--cache-dir", help="design cache the node reads (default: a fresh empty one per run)"
    )
    parser.add_argument("--timeout", type=float, default=600.0)
    parser.add_argument("node_args", nargs="*", help="after --: the node's --ros-args")
    args = parser.parse_args(argv)
    times = []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as fresh:
            times.append(one_start(args.node_args, args.domain, args.cache_dir or fresh, args.timeout))
        print(f"first answered sample after {times[-1]:.2f} s", flush=True)
    print(f"min {min(times):.2f} s, median {statistics.median(times):.2f} s, max {max(times):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
