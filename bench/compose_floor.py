"""The composed lockstep loop's traffic with no node code: what one step costs rclpy and DDS.

    python bench/compose_floor.py --steps 4000

One process, one context, one events executor (as ``ros2 run acld_bringup compose beam
speaker hinf record``), four nodes with the composed graph's topics, types, QoS and readers:

- ``beam``: each step publishes ``/clock``, the tip sample and the applied voltage stamped
  t_k, and takes the next step in the callback of the last of its two inputs (raw readers);
- ``speaker``: answers each ``/clock`` (raw) with a force stamped t_k;
- ``controller``: answers each tip sample (deserialized, as the controller) with a voltage;
- ``recorder``: raw deep readers of the five topics (bytes dropped), and the container's one
  ``/clock`` reader of sim time (``use_sim_time``, the time source rclpy gives it).

No model, no law, no bag. It prints one JSON line: steps, wall and CPU time of the process
per step, and the real-time factor at 200 Hz. Whatever the composed graph spends beyond this
per step is node code.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from harness import add_source_paths

SAMPLE_PERIOD_NS = 5_000_000


def run(steps: int, settle_s: float) -> dict:
    add_source_paths()
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.parameter import Parameter
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock

    from acld_core.contract import APPLIED_VOLTAGE_TOPIC, CLOCK_TOPIC, SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.spin import make_executor
    from acld_ros.topics import DEEP_READER_QOS, SIGNAL_QOS, cdr_time_ns, signal_publisher_qos

    rclpy.init()
    qos = signal_publisher_qos(True)
    sim = [Parameter("use_sim_time", Parameter.Type.BOOL, True)]
    recorder = rclpy.create_node("acld_floor_recorder", parameter_overrides=sim)
    controller = rclpy.create_node("acld_floor_controller")
    speaker = rclpy.create_node("acld_floor_speaker")
    beam = rclpy.create_node("acld_floor_beam")
    executor, _ = make_executor(beam.context, "events")
    for node in (recorder, controller, speaker, beam):
        executor.add_node(node)
    for topic, kind in (
        (CLOCK_TOPIC, Clock),
        (APPLIED_VOLTAGE_TOPIC, Vector3Stamped),
        (SPEAKER_TOPIC, Vector3Stamped),
        (VOLTAGE_TOPIC, Vector3Stamped),
        (TIP_TOPIC, Vector3Stamped),
    ):
        recorder.create_subscription(kind, topic, lambda _data: None, DEEP_READER_QOS, raw=True)

    force_pub = speaker.create_publisher(Vector3Stamped, SPEAKER_TOPIC, qos)
    force = Vector3Stamped()

    def on_clock(data: bytes) -> None:
        stamp = cdr_time_ns(data)
        force.header.stamp.sec, force.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        force.vector.z = 0.1
        force_pub.publish(force)

    speaker.create_subscription(Clock, CLOCK_TOPIC, on_clock, SIGNAL_QOS, raw=True)
    voltage_pub = controller.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, qos)
    voltage = Vector3Stamped()

    def on_tip(msg: Vector3Stamped) -> None:
        voltage.header.stamp = msg.header.stamp
        voltage.vector.x = 0.5
        voltage_pub.publish(voltage)

    controller.create_subscription(Vector3Stamped, TIP_TOPIC, on_tip, SIGNAL_QOS)

    clock_pub = beam.create_publisher(Clock, CLOCK_TOPIC, qos)
    tip_pub = beam.create_publisher(Vector3Stamped, TIP_TOPIC, qos)
    applied_pub = beam.create_publisher(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, qos)
    tick, tip, applied = Clock(), Vector3Stamped(), Vector3Stamped()
    state = {"k": 0, "got": 0, "done": Future()}

    def begin() -> None:
        state["k"] += 1
        state["got"] = 0
        sec, nanosec = divmod(state["k"] * SAMPLE_PERIOD_NS, 1_000_000_000)
        tick.clock.sec, tick.clock.nanosec = sec, nanosec
        clock_pub.publish(tick)
        tip.header.stamp.sec, tip.header.stamp.nanosec = sec, nanosec
        tip.vector.z = 1e-6
        tip_pub.publish(tip)
        applied.header.stamp.sec, applied.header.stamp.nanosec = sec, nanosec
        applied_pub.publish(applied)

    def on_input(_data: bytes) -> None:
        state["got"] += 1
        if state["got"] == 2:
            if state["k"] >= steps:
                state["done"].set_result(True)
            else:
                begin()

    beam.create_subscription(Vector3Stamped, VOLTAGE_TOPIC, on_input, SIGNAL_QOS, raw=True)
    beam.create_subscription(Vector3Stamped, SPEAKER_TOPIC, on_input, SIGNAL_QOS, raw=True)
    deadline = time.monotonic() + settle_s  # every reader matched (one process: quick)
    while time.monotonic() < deadline:
        executor.spin_until_future_complete(Future(), timeout_sec=0.05)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    begin()
    while not state["done"].done():
        executor.spin_until_future_complete(state["done"], timeout_sec=0.1)
        if time.perf_counter() - wall0 > 600:
            break
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    done = state["k"]
    executor.shutdown()
    rclpy.try_shutdown()
    return {
        "steps": done,
        "wall_s_per_step": wall / done,
        "cpu_s_per_step": cpu / done,
        "realtime_factor": done * SAMPLE_PERIOD_NS * 1e-9 / wall,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--settle", type=float, default=1.0, help="wait for matching first, s")
    args = parser.parse_args(argv)
    print(json.dumps(run(args.steps, args.settle)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
