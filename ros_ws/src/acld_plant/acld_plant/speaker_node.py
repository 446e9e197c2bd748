"""The ``speaker`` node (``acld_speaker``): the disturbance force on the beam.

A thin shell around :class:`acld_plant.signals.SignalGenerator`. It publishes
``/acld/speaker`` (``geometry_msgs/Vector3Stamped``, ``vector.z`` = force in N, stamp = the
sample instant) and ``/diagnostics``.

Timing: with ``use_sim_time:=true`` (the lockstep graph) it answers every ``/clock`` message
t_k with the force at t_k stamped t_k, as the lockstep protocol asks; otherwise a steady wall
timer at ``sample_rate_hz`` publishes the force of sample k (counted from the node's start),
stamped with its wall-clock instant t0 + k dt. Every setting can change while the node runs; the
signal stays a pure function of the sample time, the settings and the seed.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from acld_core.contract import CLOCK_TOPIC, SPEAKER_SIGNALS, SPEAKER_TOPIC
from acld_plant.errors import SpeakerSignalError
from acld_plant.ros_common import (
    SIGNAL_QOS,
    DiagnosticsPublisher,
    accept,
    float_descriptor,
    guard_parameter_sets,
    int_descriptor,
    ns_to_stamp,
    refuse,
    run_node,
    signal_publisher_qos,
    spin_waiting_on,
    stamp_to_ns,
    string_descriptor,
)
from acld_plant.signals import CHIRP_METHODS, SignalGenerator, SignalSpec

#: Node parameters that map one to one onto SignalSpec fields (``signal`` maps onto ``kind``).
SPEC_PARAMETERS = (
    "signal",
    "amplitude_n",
    "frequency_hz",
    "seed",
    "chirp_start_hz",
    "chirp_end_hz",
    "chirp_duration_s",
    "chirp_method",
    "impulse_period_s",
    "white_low_hz",
    "white_high_hz",
    "force_limit_n",
)


#: Under sim time: how often the /clock loop gives the executor a turn (parameters, timers), s.
_TURN_PERIOD_S = 0.1


def _descriptors() -> dict:
    return {
        "signal": (
            "off",
            string_descriptor("speaker signal: off, sine, white, chirp or impulse", SPEAKER_SIGNALS),
        ),
        "amplitude_n": (
            0.01,
            float_descriptor(
                "force amplitude in N: peak for sine, chirp and impulse, standard deviation for "
                "white; at most force_limit_n",
                0.0,
                10.0,
            ),
        ),
        "frequency_hz": (
            7.0,
            float_descriptor("sine frequency in Hz, below the Nyquist frequency", 0.0, 5000.0),
        ),
        "seed": (0, int_descriptor("seed of the white noise (0 to 2147483647)", 0, 2**31 - 1)),
        "chirp_start_hz": (1.0, float_descriptor("chirp start frequency in Hz", 0.0, 5000.0)),
        "chirp_end_hz": (80.0, float_descriptor("chirp end frequency in Hz", 0.0, 5000.0)),
        "chirp_duration_s": (10.0, float_descriptor("length of one chirp sweep in s", 0.0, 3600.0)),
        "chirp_method": ("linear", string_descriptor("chirp frequency law", CHIRP_METHODS)),
        "impulse_period_s": (2.0, float_descriptor("time between impulses in s", 0.0, 3600.0)),
        "white_low_hz": (2.0, float_descriptor("white noise band, lower -6 dB edge in Hz", 0.0, 5000.0)),
        "white_high_hz": (80.0, float_descriptor("white noise band, upper -6 dB edge in Hz", 0.0, 5000.0)),
        "force_limit_n": (
            0.5,
            float_descriptor("amplitude limit of the speaker: every value is clipped to it, N", 0.0, 10.0),
        ),
        "sample_rate_hz": (
            200.0,
            float_descriptor("sample rate of the force in Hz (1 to 10000)", 1.0, 10000.0, read_only=True),
        ),
    }


def spec_from(values: dict) -> SignalSpec:
    """A SignalSpec from node parameter values (raises SpeakerSignalError when they are inconsistent)."""
    fields = {("kind" if name == "signal" else name): values[name] for name in SPEC_PARAMETERS}
    for name in fields:
        if name not in ("kind", "chirp_method", "seed") and isinstance(fields[name], int):
            fields[name] = float(fields[name])
    return SignalSpec(sample_rate_hz=float(values["sample_rate_hz"]), **fields)


class SpeakerNode(Node):
    """Publishes the speaker force per sample, on /clock in lockstep or on a wall timer."""

    def __init__(self) -> None:
        super().__init__("acld_speaker")
        for name, (default, descriptor) in _descriptors().items():
            try:
                self.declare_parameter(name, default, descriptor)
            except InvalidParameterTypeException as err:
                raise ValueError(f"acld_speaker: {err} (write a double with a decimal point: 30.0)") from err
            except ParameterException as err:  # a start value out of its range
                raise ValueError(f"acld_speaker: {err}") from err
        self._values = {name: self.get_parameter(name).value for name in (*SPEC_PARAMETERS, "sample_rate_hz")}
        try:
            self._generator = SignalGenerator(spec_from(self._values))
        except SpeakerSignalError as err:
            raise ValueError(f"acld_speaker: {err}") from err
        self._rate = float(self._values["sample_rate_hz"])
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._pub = self.create_publisher(Vector3Stamped, SPEAKER_TOPIC, signal_publisher_qos(self._sim_time))
        self._msg = Vector3Stamped()
        self._published = 0
        self._clipped = 0
        self._missed = 0
        self._window = (time.monotonic(), 0)
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        DiagnosticsPublisher(self, self._collect_diagnostics)
        self._clock_sub = None
        if self._sim_time:
            self._clock_sub = self.create_subscription(ClockMsg, CLOCK_TOPIC, self._on_clock, SIGNAL_QOS)
        else:
            self._t0_wall_ns = self.get_clock().now().nanoseconds
            self._t0_mono_ns = time.monotonic_ns()
            self._index = 0
            self.create_timer(1.0 / self._rate, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"speaker ready: {self._generator.spec.kind}, "
            f"{'following /clock' if self._sim_time else f'{self._rate:g} Hz wall timer'}"
        )

    def spin_forever(self) -> None:
        """Spin; under sim time wait on /clock alone and give the executor a turn every 0.1 s."""
        spin_waiting_on(self, [self._clock_sub] if self._clock_sub is not None else None, _TURN_PERIOD_S)

    def _on_set(self, parameters: list[Parameter]):
        """Validate the new settings together (no side effects); refuse with the reason."""
        values = dict(self._values)
        for parameter in parameters:
            if parameter.name == "sample_rate_hz":
                return refuse("sample_rate_hz is read-only while the speaker runs")
            if parameter.name in values:
                values[parameter.name] = parameter.value
        try:
            spec_from(values)
        except SpeakerSignalError as err:
            return refuse(str(err))
        return accept()

    def _post_set(self, parameters: list[Parameter]) -> None:
        changed = False
        for parameter in parameters:
            if parameter.name in SPEC_PARAMETERS:
                self._values[parameter.name] = parameter.value
                changed = True
        if changed:
            self._generator = SignalGenerator(spec_from(self._values))
            self.get_logger().info(f"signal now {self._generator.spec}")

    def _publish(self, index: int, stamp_ns: int) -> None:
        if not self.context.ok():  # shutting down (Ctrl-C): nothing to publish to
            return
        value, clipped = self._generator.evaluate(index)
        self._clipped += clipped
        msg = self._msg
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.vector.z = value
        self._pub.publish(msg)
        self._published += 1

    def _on_clock(self, msg: ClockMsg) -> None:
        stamp_ns = stamp_to_ns(msg.clock)
        self._publish(round(stamp_ns * 1e-9 * self._rate), stamp_ns)

    def _on_tick(self) -> None:
        # One sample per tick; a lag of a whole period or more on the steady clock is skipped
        # (counted as missed) so that the signal keeps to the wall-clock sample grid.
        lag = (time.monotonic_ns() - self._t0_mono_ns) * 1e-9 * self._rate - (self._index + 1)
        skipped = max(0, math.floor(lag))
        self._missed += skipped
        self._index += 1 + skipped
        self._publish(self._index, self._t0_wall_ns + round(self._index * 1e9 / self._rate))

    def _collect_diagnostics(self):
        now = time.monotonic()
        start, count = self._window
        rate = (self._published - count) / (now - start) if now > start else 0.0
        self._window = (now, self._published)
        spec = self._generator.spec
        values = {
            "signal": spec.kind,
            "amplitude_n": spec.amplitude_n,
            "rate_hz": rate,
            "samples": self._published,
            "missed_samples": self._missed,
            "clipped_samples": self._clipped,
            "timing": "clock" if self._sim_time else "wall",
        }
        return DiagnosticStatus.OK, f"{spec.kind}", values


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_plant speaker``."""
    return run_node(SpeakerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
