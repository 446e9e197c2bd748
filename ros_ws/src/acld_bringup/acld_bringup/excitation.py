"""The excitation node (identification sessions, ``ros2 run acld_bringup graph excite``): a
seeded white-noise voltage on /acld/control_voltage (x axis), one sample per /clock tick in
lockstep or on a wall timer in realtime."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from acld_core.contract import (
    CLOCK_TOPIC,
    EXCITATION_NODE,
    SAMPLE_RATE_HZ,
    VOLTAGE_TOPIC,
)
from acld_core.lockstep import WAIT_SUBSCRIBERS, publisher_wait_spec, start_wait_line
from acld_core.parameters import DOUBLE, INTEGER, ParameterSpec

#: What the excitation does once the takers are seen (its parameter text and its log line).
EXCITATION_STARTS = "creates its publisher"
#: Parameters of the ``acld_excitation`` node (all read-only).
EXCITATION_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("amplitude_v", 1.0, DOUBLE, "RMS of the white voltage, V", 0.0, 1000.0),
    ParameterSpec("seed", 7, INTEGER, "noise seed", 0, 2**31 - 1),
    ParameterSpec("sample_rate_hz", SAMPLE_RATE_HZ, DOUBLE, "sample rate (realtime), Hz", 1.0, 10000.0),
    publisher_wait_spec(EXCITATION_STARTS),
)


def excitation_class():
    """The ``acld_excitation`` node class (rclpy is imported here, not with this module)."""
    import numpy as np
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from acld_ros.parameters import declare, guard_parameter_sets
    from acld_ros.spin import laser_start_ready, start_when
    from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, signal_publisher_qos, stamp_to_ns

    class Excitation(Node):
        """Seeded white-noise voltage, one sample per /clock tick (lockstep) or per timer tick."""

        def __init__(self, **node_options: Any) -> None:
            super().__init__(EXCITATION_NODE, **node_options)
            values = declare(self, EXCITATION_PARAMETERS)
            guard_parameter_sets(self)
            self.amplitude = float(values["amplitude_v"])
            self.rate = float(values["sample_rate_hz"])
            self.seed = int(values["seed"])
            self.lockstep = bool(self.get_parameter("use_sim_time").value)
            wait = int(values[WAIT_SUBSCRIBERS])
            self.wait_subscribers = wait if self.lockstep else 0
            self.publisher = None
            if not self.lockstep:
                self.publisher = self.create_publisher(
                    Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(False)
                )
                self.create_timer(1.0 / self.rate, self.on_timer)
                return
            # The /clock reader from the start (the beam waits for the publisher, not for it).
            self.create_subscription(Clock, CLOCK_TOPIC, self.on_clock, SIGNAL_QOS)
            if not self.wait_subscribers:
                self.start_publishing()
            else:
                self.get_logger().info(start_wait_line(self.wait_subscribers, EXCITATION_STARTS))
                start_when(self, laser_start_ready(self, self.wait_subscribers), self.start_publishing)

        def start_publishing(self) -> None:
            # Rule 2 of acld_core.lockstep: the writer, created once every reader is known.
            self.publisher = self.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(True))

        def value(self, stamp_ns: int) -> float:
            # A pure function of (seed, sample index): reproducible, independent of delivery.
            index = round(stamp_ns * 1e-9 * self.rate)
            rng = np.random.default_rng([self.seed, index])
            return self.amplitude * float(rng.standard_normal())

        def publish_at(self, stamp_ns: int) -> None:
            msg = Vector3Stamped()
            msg.header.stamp = ns_to_stamp(stamp_ns)
            msg.header.frame_id = "excitation"
            msg.vector.x = self.value(stamp_ns)
            self.publisher.publish(msg)

        def on_clock(self, msg) -> None:
            if self.publisher is not None:  # else no sample is asked for yet
                self.publish_at(stamp_to_ns(msg.clock))

        def on_timer(self) -> None:
            self.publish_at(self.get_clock().now().nanoseconds)

    return Excitation


def excitation_main(args: Sequence[str]) -> int:
    """Run the ``acld_excitation`` node (``graph excite --ros-args ...``)."""
    from acld_ros.spin import run_node

    return run_node(excitation_class(), list(args))
