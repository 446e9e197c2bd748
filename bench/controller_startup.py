"""Controller start-up: from ``ros2 run acld_controller hinf`` to its first answered sample.

Usage (in an activated workspace; each run uses its own ROS domain)::

    python bench/controller_startup.py --runs 5              # the default model: shipped files
    python bench/controller_startup.py --runs 3 --cache-dir DIR -- -p design_temperature_c:=25.0
    python bench/controller_startup.py --breakdown --runs 3  # where the time goes, in-process

The probe publishes a tip sample every 5 ms and measures, per run, the wall time from the
process start to the first ``/acld/control_voltage`` it receives; a node that exits first
(a combination with no stored design is refused at start) is reported with the time it took
to exit and its last line. Extra arguments after ``--`` go to the node's ``--ros-args``.
``--cache-dir`` is the design cache the node reads (default: a fresh empty one per run;
``ros2 run acld_controller design --node-cache ...`` with ``ACLD_CACHE_DIR=DIR`` fills one).

``--breakdown`` runs the node's start in a fresh interpreter of its own, without ``ros2 run``,
and times its phases: the imports (rclpy, the node's modules and theirs), ``rclpy.init``, the
node's construction (its parameters; its controller bank: the beam model of the default model
built, both shipped designs loaded, reported by the bank itself; its publishers; its check
process started) and its first answer to a probe in the same process; then the two design
files read again alone. Beside them: a bare interpreter's start (``python -c pass``) and
``ros2 run``'s own share (the command up to its refusal of an executable that does not
exist).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

#: The phases of :func:`in_process_phases`, in order: (key, label).
PHASES = (
    ("imports_s", "imports (rclpy, the node's modules and theirs)"),
    ("rclpy_init_s", "rclpy.init"),
    ("node_s", "node construction (parameters, bank, publishers, check process started)"),
    ("bank_s", "of which: the bank (beam model built, both shipped designs loaded)"),
    ("design_files_s", "of which: reading both design files"),
    ("first_answer_s", "node constructed to first answered sample"),
)

#: Measured beside the phases by :func:`breakdown`: (key, label).
BESIDE = (
    ("interpreter_s", "beside them: a bare interpreter's start (python -c pass)"),
    ("ros2_run_s", "beside them: ros2 run's own share (to its refusal of an unknown executable)"),
)


@dataclass(frozen=True)
class Start:
    """One start: seconds from the process start to its first voltage (``answered``) or to its
    exit (not ``answered``; ``line`` is then its last line of output)."""

    seconds: float
    answered: bool
    line: str = ""


def one_start(node_args: list[str], domain: int, cache_dir: str, timeout_s: float) -> Start:
    """Start ``ros2 run acld_controller hinf`` and time it to its first voltage or its exit."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    from acld_core.contract import TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS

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
        if answered:
            return Start(answered[0] - started, True)
        if process.poll() is not None:
            lines = [line for line in (process.stderr.read() if process.stderr else "").splitlines() if line]
            return Start(time.monotonic() - started, False, lines[-1] if lines else "")
        raise RuntimeError(f"no answer within {timeout_s} s")
    finally:
        process.terminate()
        process.wait(timeout=20)
        probe.destroy_node()
        rclpy.shutdown()


def starts(
    runs: int, node_args: list[str], domain: int, cache_dir: str | None = None, timeout_s: float = 600.0
) -> list[Start]:
    """``runs`` starts, each with ``cache_dir`` or a fresh empty cache of its own."""
    result = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as fresh:
            result.append(one_start(node_args, domain, cache_dir or fresh, timeout_s))
    return result


def in_process_phases(domain: int) -> dict[str, float]:
    """The phases of one start (:data:`PHASES`), s; call it in a fresh interpreter."""
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    t0 = time.perf_counter()
    import rclpy
    import rclpy.executors
    from geometry_msgs.msg import Vector3Stamped

    from acld_controller.controller_node import ControllerNode
    from acld_controller.design import cached_design
    from acld_core.contract import LAWS, SAMPLE_PERIOD_S, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS

    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as empty:
        os.environ["ACLD_CACHE_DIR"] = empty  # the default model: the shipped files
        rclpy.init()
        t2 = time.perf_counter()
        node = ControllerNode("hinf")
        t3 = time.perf_counter()
        probe = rclpy.create_node("startup_probe")
        answered: list[float] = []
        probe.create_subscription(
            Vector3Stamped, VOLTAGE_TOPIC, lambda _m: answered.append(time.perf_counter()), SIGNAL_QOS
        )
        tip = probe.create_publisher(Vector3Stamped, TIP_TOPIC, SIGNAL_QOS)
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(probe)
        msg = Vector3Stamped()
        k = 0
        try:
            while not answered and time.perf_counter() - t3 < 120.0:
                k += 1
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 5_000_000, 1_000_000_000)
                tip.publish(msg)
                executor.spin_once(timeout_sec=0.005)
            # The two shipped files read again, alone (cached_design: in older trees too).
            t4 = time.perf_counter()
            for law in LAWS:
                cached_design(node.bank.plant, law, None, SAMPLE_PERIOD_S, empty)
            files_s = time.perf_counter() - t4
        finally:
            executor.shutdown()
            node.close()
            node.destroy_node()
            probe.destroy_node()
            rclpy.shutdown()
    if not answered:
        raise RuntimeError("the in-process node did not answer within 120 s")
    return {
        "imports_s": t1 - t0,
        "rclpy_init_s": t2 - t1,
        "node_s": t3 - t2,
        "bank_s": node.bank.startup_s,
        "design_files_s": files_s,
        "first_answer_s": answered[0] - t3,
    }


def command_seconds(command: list[str]) -> float:
    """Wall time of ``command`` to its exit, s (its exit code is not looked at)."""
    start = time.perf_counter()
    subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - start


def breakdown(runs: int, domain: int) -> list[dict[str, float]]:
    """``runs`` breakdowns, each in a fresh interpreter (:func:`in_process_phases`), with the
    bare interpreter's start (``interpreter_s``) and ``ros2 run``'s own share (``ros2_run_s``)."""
    rows = []
    for _ in range(runs):
        child = subprocess.run(
            [sys.executable, __file__, "--in-process-child", "--domain", str(domain)],
            capture_output=True,
            text=True,
            check=True,
        )
        row = json.loads(child.stdout.splitlines()[-1])
        row["interpreter_s"] = command_seconds([sys.executable, "-c", "pass"])
        row["ros2_run_s"] = command_seconds(["ros2", "run", "acld_controller", "no_such_executable"])
        rows.append(row)
    return rows


def summary(values: list[float]) -> str:
    """``min X s, median Y s, max Z s``."""
    return f"min {min(values):.2f} s, median {statistics.median(values):.2f} s, max {max(values):.2f} s"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--domain", type=int, default=150 + os.getpid() % 80, help="ROS domain of the runs")
    parser.add_argument(
        "--cache-dir", help="design cache the node reads (default: a fresh empty one per run)"
    )
    parser.add_argument("--timeout", type=float, default=600.0)
    parser.add_argument("--breakdown", action="store_true", help="time the phases of a start, in-process")
    parser.add_argument("--in-process-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("node_args", nargs="*", help="after --: the node's --ros-args")
    args = parser.parse_args(argv)
    if args.in_process_child:
        print(json.dumps(in_process_phases(args.domain)))
        return 0
    if args.breakdown:
        rows = breakdown(args.runs, args.domain)
        for key, label in (*PHASES, *BESIDE):
            print(f"{label}: {summary([row[key] for row in rows])}")
        return 0
    results = []
    for start in starts(args.runs, args.node_args, args.domain, args.cache_dir, args.timeout):
        results.append(start)
        what = "first answered sample" if start.answered else f"exit ({start.line})"
        print(f"{what} after {start.seconds:.2f} s", flush=True)
    print(summary([start.seconds for start in results]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
