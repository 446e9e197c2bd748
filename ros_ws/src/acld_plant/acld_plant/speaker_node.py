"""The ``speaker`` node (``acld_speaker``): the disturbance force on the beam.

A thin shell around :class:`acld_plant.speaker_core.SpeakerCore` (parameters, checks, the
sample clock) and :class:`acld_plant.waveforms.SignalGenerator`. It publishes
``/acld/speaker`` (``geometry_msgs/Vector3Stamped``, ``vector.z`` = force in N, stamp = the
sample instant) and ``/diagnostics``.

Timing: with ``use_sim_time:=true`` (the lockstep graph) it answers every ``/clock`` message
t_k with the force at t_k stamped t_k, as the lockstep protocol asks; otherwise a steady wall
timer at ``sample_rate_hz`` publishes the force of sample k (counted from the node's start),
stamped with its wall-clock instant t0 + k dt. Every setting can change while the node runs; the
signal stays a pure function of the sample time, the settings and the seed.
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from acld_core.contract import CLOCK_TOPIC, SPEAKER_NODE, SPEAKER_TOPIC
from acld_core.lockstep import WAIT_SUBSCRIBERS, publisher_wait_spec, start_wait_line
from acld_plant.errors import SpeakerSignalError
from acld_plant.speaker_core import SPEAKER_PARAMETERS, SpeakerCore
from acld_ros.parameters import accept, declare, guard_parameter_sets, refuse
from acld_ros.spin import laser_start_ready, run_node, start_when
from acld_ros.topics import (
    SIGNAL_QOS,
    CdrError,
    DiagnosticsPublisher,
    cdr_time_ns,
    set_stamp,
    signal_publisher_qos,
)

#: Lockstep start wait (:mod:`acld_core.lockstep`, rule 2).
#: What the node does once the takers are seen (its parameter text and its log line).
START_WAIT_STARTS = "creates its publisher"
START_WAIT = publisher_wait_spec(START_WAIT_STARTS)


class SpeakerNode(Node):
    """Publishes the speaker force per sample, on /clock in lockstep or on a wall timer."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__(SPEAKER_NODE, **node_options)
        values = declare(self, SPEAKER_PARAMETERS)
        try:
            self.core = SpeakerCore(values)
        except SpeakerSignalError as err:
            raise ValueError(f"{SPEAKER_NODE}: {err}") from err
        rate = self.core.rate_hz
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        wait = int(declare(self, (START_WAIT,))[WAIT_SUBSCRIBERS])
        self._wait_subscribers = wait if self._sim_time else 0  # a wall-clock speaker starts at once
        self._pub = None
        self._msg = Vector3Stamped()
        self._window = (time.monotonic(), 0)
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        DiagnosticsPublisher(self, self._collect_diagnostics)
        self._clock_sub = None
        if self._sim_time:
            # The /clock reader from the start: the beam's first step waits for this node's
            # publisher, not for this reader, which must be matched before the first tick.
            self._clock_sub = self.create_subscription(
                ClockMsg, CLOCK_TOPIC, self._on_clock, SIGNAL_QOS, raw=True
            )
            if self._wait_subscribers:
                self.get_logger().info(start_wait_line(self._wait_subscribers, START_WAIT_STARTS))
                start_when(self, laser_start_ready(self, self._wait_subscribers), self._start_publishing)
            else:
                self._start_publishing()
        else:
            self._pub = self.create_publisher(Vector3Stamped, SPEAKER_TOPIC, signal_publisher_qos(False))
            self.core.start_wall(self.get_clock().now().nanoseconds, time.monotonic_ns())
            self.create_timer(1.0 / rate, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"speaker ready: {self.core.generator.spec.kind}, "
            f"{'following /clock' if self._sim_time else f'{rate:g} Hz wall timer'}"
        )

    def _start_publishing(self) -> None:
        """Lockstep: the publisher (rule 2 of :mod:`acld_core.lockstep`: created once every
        reader of the session is known, the writer is matched to all of them from its first
        sample)."""
        self._pub = self.create_publisher(Vector3Stamped, SPEAKER_TOPIC, signal_publisher_qos(True))

    def _on_set(self, parameters: list[Parameter]):
        """Validate the new settings together (no side effects); refuse with the reason."""
        reason = self.core.check_change({parameter.name: parameter.value for parameter in parameters})
        return refuse(reason) if reason else accept()

    def _post_set(self, parameters: list[Parameter]) -> None:
        if self.core.apply({parameter.name: parameter.value for parameter in parameters}):
            self.get_logger().info(f"signal now {self.core.generator.spec}")

    def _publish(self, stamp_ns: int, value: float) -> None:
        if self._pub is None:
            return  # lockstep, before the start wait ended: no sample is asked for yet
        msg = self._msg
        set_stamp(msg.header.stamp, stamp_ns)
        msg.vector.z = value
        try:
            self._pub.publish(msg)
        except _rclpy.RCLError:
            if self.context.ok():
                raise
            # shutting down (Ctrl-C) between a dispatch and the publication: nothing to publish to

    def _on_clock(self, data: bytes) -> None:
        """A serialized ``/clock`` (``rosgraph_msgs/Clock``) arrived: answer its stamp."""
        try:
            stamp_ns = cdr_time_ns(data)
        except CdrError:
            return  # not a Clock: DDS hands over no such message from a conforming writer
        self._publish(stamp_ns, self.core.at_clock(stamp_ns))

    def _on_tick(self) -> None:
        self._publish(*self.core.tick(time.monotonic_ns()))

    def _collect_diagnostics(self):
        now = time.monotonic()
        start, count = self._window
        core = self.core
        rate = (core.published - count) / (now - start) if now > start else 0.0
        self._window = (now, core.published)
        spec = core.generator.spec
        values = {
            "signal": spec.kind,
            "amplitude_n": spec.amplitude_n,
            "rate_hz": rate,
            "samples": core.published,
            "missed_samples": core.missed,
            "clipped_samples": core.clipped,
            "timing": "clock" if self._sim_time else "wall",
            "started": self._pub is not None,
        }
        return DiagnosticStatus.OK, f"{spec.kind}", values


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_plant speaker``."""
    return run_node(SpeakerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
