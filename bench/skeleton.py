"""The graph's message pattern with nothing else: the floor the node graph is measured against.

Four roles, each its own process, on the contract's topics, message types, QoS and publisher
depths, with the nodes' executor (``acld_ros.spin.make_executor``) and, in lockstep, the same
``use_sim_time`` readers of ``/clock``::

    python bench/skeleton.py beam --clock lockstep --takers 2
    python bench/skeleton.py speaker --clock lockstep
    python bench/skeleton.py controller --clock lockstep
    python bench/skeleton.py recorder --clock lockstep

What each does is the least its node must do on the wire, and no more:

- ``beam``: realtime, as the beam's loop, it waits on the executor until the next 200 Hz instant
  of the steady clock and publishes the tip sample stamped with that instant's wall time
  (t0 + k dt) and the applied voltage; lockstep, each step publishes ``/clock``,
  the tip sample and the applied voltage stamped t_k, then spins until the speaker's and the
  controller's messages of that step have arrived (raw subscriptions, as the beam's). No model,
  no integration, no diagnostics. At its exit it prints ``{"steps": N, "timeouts": M}``: the
  steps it ran and those whose inputs did not all come within 1 s.
- ``speaker``: realtime, a 200 Hz steady timer publishes a force; lockstep, each ``/clock``
  (raw) is answered with a force stamped t_k.
- ``controller``: each tip sample (deserialized, as the controller's) is answered with a
  voltage carrying its stamp; no law.
- ``recorder``: raw subscriptions to the topics the recorder records (its own table, in its
  order), each message's bytes kept until the next one (nothing written).

So a benchmark of the skeleton measures what rclpy and the DDS stack cost for the graph's
traffic on this machine: a target the skeleton itself misses cannot be met by any node code
on the same stack and topics. ``bench_floor.py`` runs it beside the real graph.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from harness import add_source_paths

SAMPLE_RATE_HZ = 200.0
#: Wall time a lockstep step waits for its inputs before it goes on without them, s.
STEP_TIMEOUT_S = 1.0
#: Wall time the lockstep beam waits for its takers and inputs before it starts anyway, s.
START_TIMEOUT_S = 60.0
#: After the takers and inputs are seen, time for the beam's own readers to be matched, s
#: (the real beam's settle).
SETTLE_S = 0.3


def _setup(name: str, lockstep: bool):
    add_source_paths()
    import rclpy
    from rclpy.parameter import Parameter

    from acld_ros.spin import make_executor

    rclpy.init()
    overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, True)] if lockstep else []
    node = rclpy.create_node(f"acld_skeleton_{name}", parameter_overrides=overrides)
    executor, _ = make_executor(node.context, None)
    executor.add_node(node)
    return rclpy, node, executor


def _stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


def beam_main(args: argparse.Namespace) -> int:
    lockstep = args.clock == "lockstep"
    rclpy, node, executor = _setup("beam", lockstep)
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rosgraph_msgs.msg import Clock as ClockMsg

    from acld_core.contract import (
        APPLIED_VOLTAGE_TOPIC,
        CLOCK_TOPIC,
        SPEAKER_TOPIC,
        TIP_TOPIC,
        VOLTAGE_TOPIC,
    )
    from acld_ros.topics import SIGNAL_QOS, signal_publisher_qos

    writer_qos = signal_publisher_qos(lockstep)
    tip_pub = node.create_publisher(Vector3Stamped, TIP_TOPIC, writer_qos)
    applied_pub = node.create_publisher(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, writer_qos)
    received = {VOLTAGE_TOPIC: 0, SPEAKER_TOPIC: 0}

    def counter(topic: str):
        def on_message(_data: bytes) -> None:
            received[topic] += 1

        return on_message

    for topic in received:
        node.create_subscription(Vector3Stamped, topic, counter(topic), SIGNAL_QOS, raw=True)
    tip, applied = Vector3Stamped(), Vector3Stamped()
    k = timeouts = 0
    period_ns = round(1e9 / SAMPLE_RATE_HZ)
    try:
        if not lockstep:
            # As the beam: wait on the executor until the next instant of the steady clock, then
            # publish the sample stamped with its wall-clock instant t0 + k dt (a regular sample
            # clock), so the latency includes how late the wake-up came; when a whole period
            # late, publish only the newest sample.
            t0_mono, t0_wall = time.monotonic_ns(), time.time_ns()
            while rclpy.ok():
                due = t0_mono + (k + 1) * period_ns
                now = time.monotonic_ns()
                if now < due:
                    executor.spin_once(timeout_sec=(due - now) * 1e-9)
                    continue
                k += 1 + (now - due) // period_ns
                stamp = t0_wall + k * period_ns
                _stamp(tip, stamp)
                tip.vector.z = 1e-6
                tip_pub.publish(tip)
                _stamp(applied, stamp)
                applied_pub.publish(applied)
            return 0
        clock_pub = node.create_publisher(ClockMsg, CLOCK_TOPIC, writer_qos)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and not (
            tip_pub.get_subscription_count() >= args.takers
            and all(node.count_publishers(topic) > 0 for topic in received)
        ):
            executor.spin_once(timeout_sec=0.01)
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
        clock = ClockMsg()
        while rclpy.ok():
            k += 1
            now = k * period_ns
            clock.clock.sec, clock.clock.nanosec = divmod(now, 1_000_000_000)
            clock_pub.publish(clock)
            _stamp(tip, now)
            tip.vector.z = 1e-6
            tip_pub.publish(tip)
            _stamp(applied, now)
            applied_pub.publish(applied)
            # Each input answers once per step: wait until both have answered step k.
            step_deadline = time.monotonic() + STEP_TIMEOUT_S
            while min(received.values()) < k and time.monotonic() < step_deadline:
                executor.spin_once(timeout_sec=STEP_TIMEOUT_S)
            if min(received.values()) < k:
                timeouts += 1
                for topic in received:
                    received[topic] = max(received[topic], k)
    except KeyboardInterrupt:
        pass
    except _rclpy.RCLError:
        # Ctrl-C shuts the context down, and a publication in flight then fails.
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if lockstep:
            print(json.dumps({"steps": k, "timeouts": timeouts}), flush=True)
    return 0


def speaker_main(args: argparse.Namespace) -> int:
    lockstep = args.clock == "lockstep"
    rclpy, node, executor = _setup("speaker", lockstep)
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.clock import Clock, ClockType
    from rosgraph_msgs.msg import Clock as ClockMsg

    from acld_core.contract import CLOCK_TOPIC, SPEAKER_TOPIC
    from acld_ros.topics import SIGNAL_QOS, cdr_time_ns, signal_publisher_qos

    publisher = node.create_publisher(Vector3Stamped, SPEAKER_TOPIC, signal_publisher_qos(lockstep))
    force = Vector3Stamped()
    force.vector.z = 1e-3
    if lockstep:

        def on_clock(data: bytes) -> None:
            _stamp(force, cdr_time_ns(data))
            publisher.publish(force)

        node.create_subscription(ClockMsg, CLOCK_TOPIC, on_clock, SIGNAL_QOS, raw=True)
    else:

        def on_tick() -> None:
            _stamp(force, time.time_ns())
            publisher.publish(force)

        node.create_timer(1.0 / SAMPLE_RATE_HZ, on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return _spin(rclpy, node, executor)


def controller_main(args: argparse.Namespace) -> int:
    lockstep = args.clock == "lockstep"
    rclpy, node, executor = _setup("controller", lockstep)
    from geometry_msgs.msg import Vector3Stamped

    from acld_core.contract import TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS, signal_publisher_qos

    publisher = node.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(lockstep))
    voltage = Vector3Stamped()

    def on_sample(msg: Vector3Stamped) -> None:
        voltage.header.stamp = msg.header.stamp
        voltage.vector.x = -1e3 * msg.vector.z
        publisher.publish(voltage)

    node.create_subscription(Vector3Stamped, TIP_TOPIC, on_sample, SIGNAL_QOS)
    return _spin(rclpy, node, executor)


def recorded_topics() -> list[str]:
    """The topics the recorder subscribes to at its start, in its order: the laser topic last
    (the lockstep start rule)."""
    add_source_paths()
    from acld_core.lockstep import laser_last
    from acld_identification.recorder_session import CONTRACT_TOPICS

    return laser_last(CONTRACT_TOPICS)


def recorder_main(args: argparse.Namespace) -> int:
    lockstep = args.clock == "lockstep"
    rclpy, node, executor = _setup("recorder", lockstep)
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock as ClockMsg

    from acld_core.contract import CLOCK_TOPIC
    from acld_ros.topics import DEEP_READER_QOS  # the recorder's reader QoS

    last: dict[str, bytes] = {}

    def keeper(topic: str):
        def on_message(data: bytes) -> None:
            last[topic] = data

        return on_message

    for topic in recorded_topics():
        kind = ClockMsg if topic == CLOCK_TOPIC else Vector3Stamped
        node.create_subscription(kind, topic, keeper(topic), DEEP_READER_QOS, raw=True)
    return _spin(rclpy, node, executor)


def _spin(rclpy, node, executor) -> int:
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


ROLES = {
    "beam": beam_main,
    "speaker": speaker_main,
    "controller": controller_main,
    "recorder": recorder_main,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("role", choices=list(ROLES))
    parser.add_argument("--clock", choices=["realtime", "lockstep"], default="realtime")
    parser.add_argument(
        "--takers",
        type=int,
        default=2,
        help="beam, lockstep: laser subscriptions to wait for before the first step",
    )
    args = parser.parse_args(argv)
    return ROLES[args.role](args)


if __name__ == "__main__":
    sys.exit(main())
