"""The ``beam`` node (``acld_beam``): the simulated ACLD / AC-PCLD beam on the ROS graph.

A thin shell: the parameter table and its checks are :mod:`acld_plant.beam_parameters`, what
the beam does when samples are due and inputs arrive is :class:`acld_plant.beam_stepper.BeamStepper`
over :class:`acld_plant.simulator.BeamSimulator`; this module declares the parameters, creates
the topics and runs the loop of the clock mode.

Topics: publishes ``/acld/tip_displacement`` (``vector.z``, m), ``/acld/applied_voltage``
(extension: ``vector.x`` the voltage acting at the end of the period that starts at the
stamp, V, after clamp and watchdog: the answer to that sample, from the stamp plus
``actuation_delay_s`` on; ``vector.z`` the speaker force, N), ``/clock`` (lockstep),
``/diagnostics`` (1 Hz wall); subscribes ``/acld/control_voltage`` (``vector.x``, V) and
``/acld/speaker`` (``vector.z``, N).

Clock modes:

The sample clock is the node's cooperative step (:meth:`BeamNode.step`, called by
:func:`acld_ros.spin.spin_nodes` between turns of the executor that spins the beam, alone or
beside other nodes of its process): it never blocks, and the inputs, parameter services and
timers are dispatched by the executor's turns between two steps. In lockstep the input that
answers a step takes the next one in its own callback, so that a whole step runs in one turn.

``realtime``
    A sample clock on the steady clock at ``sample_rate_hz`` (the executor waits for the
    inputs until the next sample instant). Each tick closes the sample period that ends there and
    publishes the laser sample stamped with its wall-clock instant ``t0 + k dt`` (a regular
    sample clock, like a DAQ's; how late the publication came is reported as
    ``publish_lateness_*`` in the diagnostics); the input-free part of the next period's
    integration comes after the publication. A voltage acts from its sample's instant plus
    ``actuation_delay_s``, or from the internal step after its arrival if it came later
    (``late_voltages``). When the node lags the steady clock by a whole period or more, it
    integrates the periods it missed (inputs held), publishes only the newest sample and
    counts the others as missed, so sim time keeps up with wall time.
``lockstep``
    Step after step: publish ``/clock`` = t_k and the sample stamped t_k; wait until
    every input topic that has a publisher delivered a message stamped t_k, or
    ``lockstep_timeout_s`` of wall time passed (a missed sample: the last good inputs stay
    held, the watchdog still runs in sample time); integrate to t_{k+1} (the voltage from
    t_k + ``actuation_delay_s``); repeat. Older stamps
    are counted as stale and ignored. ``lockstep_wait_for`` (comma-separated ``control_voltage``,
    ``speaker``) holds the first step until those inputs have a publisher and their trigger
    topic a subscriber, so a run started before its controller is still deterministic;
    ``lockstep_wait_subscribers`` also holds it until the laser topic has that many matched
    subscriptions (controller, recorder, identifier), so that a recorder matched late does not
    miss the first samples. With ``lockstep_duration_s`` D > 0 the beam takes exactly
    ``round(D * sample_rate_hz)`` steps, publishes the inputs applied over the last one, and
    then publishes nothing more (it still serves its parameters and diagnostics): a session of
    D s holds D / dt samples of each signal, whenever it is stopped after that.

Voltage sources (:class:`acld_plant.voltage_gate.VoltageGate`): a voltage is applied only if its
stamp is one of the beam's own recent samples (lockstep: the step awaited; realtime: the
samples published within the watchdog window); others are refused and counted
(``forged_inputs``, ``expired_inputs``, ``duplicate_inputs``, all of them in
``stale_inputs``). The publishers of ``/acld/control_voltage`` are counted ten times a second;
more than one is an ERROR in ``/diagnostics`` (``voltage_publishers``, ``voltage_sources``),
and with ``voltage_source_policy`` ``refuse-multiple`` (the default) the beam refuses every
voltage and holds 0 V until one remains (``refused_multiple_sources``); ``first`` applies the
first answer to each sample, ``any`` the last. Clamped voltages and speaker forces make the
level WARN for the diagnostics period in which they happened.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    BEAM_NODE,
    CLOCK_TOPIC,
    LOCKSTEP_DONE_TOPIC,
    SIGNAL_TYPE,
    SPEAKER_TOPIC,
    TIP_TOPIC,
    VOLTAGE_TOPIC,
)
from acld_core.formats import read_plant
from acld_core.linsys import PlantModel
from acld_plant.beam import beam_model
from acld_plant.beam_parameters import BEAM_PARAMETERS, RUNTIME_PARAMETERS, BeamParameters
from acld_plant.beam_stepper import BeamStepper
from acld_plant.simulator import BeamSimulator
from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N, load_stack
from acld_plant.voltage_gate import VoltageGate
from acld_ros.parameters import accept, declare, guard_parameter_sets, refuse
from acld_ros.spin import GRAPH_POLL_S, SPIN_TURN_S, laser_subscriptions, run_node
from acld_ros.topics import (
    LATCHED_QOS,
    SIGNAL_QOS,
    CdrError,
    DiagnosticsPublisher,
    cdr_vector3_stamped,
    publisher_label,
    publisher_labels,
    set_stamp,
    signal_publisher_qos,
    split_by_type,
)

_VOLTAGE, _SPEAKER = 0, 1
#: How often the publishers of the voltage topic are counted, s.
_SOURCE_CHECK_PERIOD_S = 0.1
#: Lockstep: after the start wait, time given to the peers to match this node's own readers, s.
_SETTLE_S = 0.3
#: Lockstep phases of the sample clock: the start wait, the settling, the steps, the end.
_WAITING, _SETTLING, _STEPPING, _DONE = "waiting", "settling", "stepping", "done"


def build_beam_model(
    treatment: str, stack: str, temperature_c: float, n_elements: int, tip_mass_kg: float
) -> PlantModel:
    """The finite-element beam model of the physics core (negative tip mass = calibrated)."""
    return beam_model(
        treatment=treatment,
        temperature_c=temperature_c,
        stack=stack,
        n_elements=n_elements,
        tip_mass_kg=None if tip_mass_kg < 0 else tip_mass_kg,
    )


class BeamNode(Node):
    """The simulated beam: parameters, topics and the loop of its clock mode around BeamStepper."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__(BEAM_NODE, **node_options)
        values = declare(self, BEAM_PARAMETERS)
        try:
            self._p = BeamParameters(values)
        except ValueError as err:
            raise ValueError(f"{BEAM_NODE}: {err}") from err
        p = self._p
        self._models: dict[float, PlantModel] = {}
        self._builder = ThreadPoolExecutor(max_workers=1, thread_name_prefix="beam-model")
        self._pending: Future | None = None
        self._pending_temperature: float | None = None
        self._build_error = ""
        self._temperature_c = float(p["temperature_c"])
        model = self._model_at(self._temperature_c)
        if p["plant_file"]:
            self._temperature_c = float(model.meta.get("temperature_c", math.nan))

        rate = float(p["sample_rate_hz"])
        self._lockstep = p.lockstep
        self.sim = BeamSimulator(
            model,
            sample_rate_hz=rate,
            internal_rate_hz=float(p["internal_rate_hz"]),
            sensor_noise_m=float(p["sensor_noise_m"]),
            voltage_limit_v=float(p["voltage_limit_v"]),
            watchdog_timeout_s=float(p["watchdog_timeout_s"]),
            seed=int(p["seed"]),
            start_time_s=1.0 / rate if self._lockstep else 0.0,
            speaker_force_limit_n=self._speaker_force_limit(),
            actuation_delay_s=float(p["actuation_delay_s"]),
        )
        # Realtime samples are stamped t0 + k dt on the wall clock (origin set when t0 is
        # known); lockstep samples k dt. Realtime answers count within the watchdog window.
        self._gate = VoltageGate(
            round(1e9 / rate),
            0,
            1 if self._lockstep else self.sim.watchdog_samples,
            str(p["voltage_source_policy"]),
        )
        self._voltage_sources: list[str] = []
        # Publishers of another type on the voltage topic: reported, never counted as sources.
        self._foreign_voltage_sources: list[str] = []
        self._clamped_at_last_diag = (0, 0)
        self._forged_at_last_diag = 0
        self._missed_at_last_diag = 0
        self._window = (time.monotonic(), 0)
        self._rate_hz = 0.0

        writer_qos = signal_publisher_qos(self._lockstep)
        self._tip_pub = self.create_publisher(Vector3Stamped, TIP_TOPIC, writer_qos)
        self._applied_pub = self.create_publisher(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, writer_qos)
        self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, writer_qos) if self._lockstep else None
        self._done_pub = (
            self.create_publisher(ClockMsg, LOCKSTEP_DONE_TOPIC, LATCHED_QOS) if self._lockstep else None
        )
        # Raw: the two inputs are read from their CDR bytes (acld_ros.topics), not built into a
        # message object per take, on the sample path.
        inputs = [
            self.create_subscription(Vector3Stamped, VOLTAGE_TOPIC, self._on_voltage, SIGNAL_QOS, raw=True),
            self.create_subscription(Vector3Stamped, SPEAKER_TOPIC, self._on_speaker, SIGNAL_QOS, raw=True),
        ]
        self._input_subscriptions = inputs
        self._tip_msg = Vector3Stamped()
        self._applied_msg = Vector3Stamped()
        self._clock_msg = ClockMsg()
        self.stepper = BeamStepper(
            self.sim,
            self._gate,
            self._lockstep,
            self._publish_tip,
            self._publish_applied,
            self._publish_clock if self._lockstep else None,
        )
        self._graph_checked = -math.inf
        self._wait_for = p.wait_for
        self._wait_subscribers = int(p["lockstep_wait_subscribers"])
        # Waiting for the controller's voltage implies a laser subscriber (the controller).
        self._tip_takers = max(self._wait_subscribers, int("control_voltage" in self._wait_for))
        self._waited = list(self._wait_for)
        if self._wait_subscribers:
            self._waited.append(f"{self._wait_subscribers} subscriptions of {TIP_TOPIC}")
        # Lockstep: the phase of the sample clock, the current step's deadline (steady s) and
        # the number of steps to take (0: until stopped).
        self._phase = _WAITING if self._waited else _SETTLING  # no wait: sample 1 at the first step
        self._settle_until = 0.0
        self._deadline = 0.0
        self._steps = round(float(p["lockstep_duration_s"]) * rate) if self._lockstep else 0

        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        DiagnosticsPublisher(self, self._collect_diagnostics)
        self._check_sources(labels=True)
        self.create_timer(_SOURCE_CHECK_PERIOD_S, self._check_sources)
        if not self._lockstep:
            # Sample k is stamped t0 + k dt on the wall clock, the instant the simulated beam is
            # in that state (a DAQ's sample clock); lateness of its publication is measured apart.
            self.stepper.start_realtime(self.get_clock().now().nanoseconds, time.monotonic_ns())
        self.get_logger().info(
            f"beam ready: {self._describe_model(model)}, {p['clock']} at {rate:g} Hz, {model.n_states} states"
        )
        if self._lockstep and self._waited:
            self.get_logger().info(f"lockstep: waiting for {', '.join(self._waited)} before the first step")

    # ------------------------------------------------------------------ parameters
    def _on_set(self, parameters: list[Parameter]):
        """Validate a change with no side effects; refuse it with a reason."""
        reason = self._p.check_change({parameter.name: parameter.value for parameter in parameters})
        return refuse(reason) if reason else accept()

    def _post_set(self, parameters: list[Parameter]) -> None:
        """Act on accepted changes."""
        changes = {p.name: p.value for p in parameters if p.name in RUNTIME_PARAMETERS}
        self._p.apply(changes)
        for name in changes:
            value = self._p[name]
            if name == "sensor_noise_m":
                self.sim.set_sensor_noise(value)
            elif name == "voltage_limit_v":
                self.sim.set_voltage_limit(value)
            elif name == "watchdog_timeout_s":
                self.sim.set_watchdog_timeout(value)
                if not self._lockstep:
                    self._gate.set_window(self.sim.watchdog_samples)
            elif name == "temperature_c":
                self._request_temperature(value)

    # ------------------------------------------------------------------ models
    def _describe_model(self, model: PlantModel) -> str:
        if self._p["plant_file"]:
            return f"plant file {self._p['plant_file']}"
        return f"{self._p['treatment']} / {self._p['stack']} at {self._temperature_c:g} C"

    def _speaker_force_limit(self) -> float:
        """The rig's speaker force limit, N: from the stack (a plant file names none)."""
        if self._p["plant_file"]:
            return DEFAULT_SPEAKER_FORCE_LIMIT_N
        return load_stack(self._p["stack"]).rig.speaker_force_limit_n

    def _model_at(self, temperature_c: float) -> PlantModel:
        if temperature_c in self._models:
            return self._models[temperature_c]
        p = self._p
        if p["plant_file"]:
            model = read_plant(p["plant_file"])
        else:
            model = build_beam_model(
                p["treatment"], p["stack"], temperature_c, int(p["n_elements"]), float(p["tip_mass_kg"])
            )
        self._models[temperature_c] = model
        return model

    def _request_temperature(self, temperature_c: float) -> None:
        if temperature_c == self._temperature_c and self._pending is None:
            return
        self._pending_temperature = temperature_c
        self._pending = self._builder.submit(self._model_at, temperature_c)

    def _apply_pending_model(self, block: bool) -> None:
        """Install a model built in the background; in lockstep wait for it (sim time is free)."""
        pending = self._pending
        if pending is None or (not block and not pending.done()):
            return
        self._pending = None
        try:
            model = pending.result()
            self.sim.set_plant(model)
        except (ValueError, OSError, RuntimeError) as err:
            self._build_error = f"model at {self._pending_temperature} C failed: {err}"
            self.get_logger().error(self._build_error)
            return
        self._temperature_c = float(self._pending_temperature)
        self._build_error = ""
        self.get_logger().info(f"temperature now {self._temperature_c:g} C at t = {self.sim.time_s:.3f} s")

    # ------------------------------------------------------------------ publishing and inputs
    def _publish_tip(self, stamp_ns: int, tip_m: float) -> None:
        msg = self._tip_msg
        set_stamp(msg.header.stamp, stamp_ns)
        msg.vector.z = tip_m
        self._tip_pub.publish(msg)

    def _publish_applied(self, stamp_ns: int, voltage_v: float, force_n: float) -> None:
        if self._applied_pub.get_subscription_count() == 0:
            return  # nobody listens: spare the serialization
        msg = self._applied_msg
        set_stamp(msg.header.stamp, stamp_ns)
        msg.vector.x = voltage_v
        msg.vector.z = force_n
        self._applied_pub.publish(msg)

    def _publish_clock(self, stamp_ns: int) -> None:
        if self._clock_pub.get_subscription_count() > 0:  # else nobody follows /clock yet
            set_stamp(self._clock_msg.clock, stamp_ns)
            self._clock_pub.publish(self._clock_msg)

    def _on_voltage(self, data: bytes) -> None:
        """A serialized voltage (``Vector3Stamped``, ``vector.x`` in V) arrived."""
        try:
            stamp_ns, voltage_v, _, _ = cdr_vector3_stamped(data)
        except CdrError:
            return  # not a Vector3Stamped: DDS hands over no such message from a conforming writer
        self.stepper.on_voltage(stamp_ns, voltage_v, time.monotonic_ns())
        self._go_on_if_answered()

    def _on_speaker(self, data: bytes) -> None:
        """A serialized speaker force (``Vector3Stamped``, ``vector.z`` in N) arrived."""
        try:
            stamp_ns, _, _, force_n = cdr_vector3_stamped(data)
        except CdrError:
            return
        self.stepper.on_speaker(stamp_ns, force_n, time.monotonic_ns())
        self._go_on_if_answered()

    def _go_on_if_answered(self) -> None:
        """Lockstep: the input that answered the current step takes the next one, in its
        callback: the step's inputs, the next sample and its readers' callbacks then follow each
        other in one executor turn (:func:`acld_ros.spin.spin_nodes`) instead of one turn each."""
        if self._phase != _STEPPING or not self.stepper.answered:
            return
        try:
            self._advance()
        except _rclpy.RCLError:
            if self.context.ok():
                raise

    # ------------------------------------------------------------------ the sample clock
    def step(self) -> float:
        """The beam's cooperative step (:data:`acld_ros.spin.Step`): what is due now.

        Realtime: the sample due on the steady clock, if any; the wait until the next one.
        Lockstep: the start wait, then the current step closed once answered (or timed out)
        and the next one begun; the wait until its timeout. Called between two turns of the
        executor that spins this node and its peers (in one process or not), so the inputs,
        the parameter services and the timers are dispatched in those turns.
        """
        try:
            return self._realtime_step() if not self._lockstep else self._lockstep_step()
        except _rclpy.RCLError:
            if self.context.ok():
                raise
            return SPIN_TURN_S  # shut down between a context check and a publish: the runner ends

    def _realtime_step(self) -> float:
        """Realtime: tick when the next sample instant of the steady clock has come."""
        stepper = self.stepper
        now_ns = time.monotonic_ns()
        if now_ns >= stepper.next_due_mono_ns():
            stepper.tick(now_ns)
            self._apply_pending_model(block=False)  # a new model integrates from the next period
            now_ns = time.monotonic_ns()
        return max(0, stepper.next_due_mono_ns() - now_ns) * 1e-9

    def _lockstep_step(self) -> float:
        """Lockstep: start wait, settle, then step after step until ``lockstep_duration_s``."""
        phase = self._phase
        if phase == _STEPPING:
            return self._advance()
        now = time.monotonic()
        if phase == _WAITING:
            if not self._start_ready():
                return GRAPH_POLL_S
            # That covers the readers of the session's signals. This node's own two readers
            # are matched by writers created before it started (the graph starts the beam
            # last), from the announcements it sent at its start: give the peers time to handle
            # them (a late input shows as a timed-out step, counted in missed_samples).
            self._phase, self._settle_until = _SETTLING, now + _SETTLE_S
            return _SETTLE_S
        if phase == _SETTLING:
            if now < self._settle_until:
                return self._settle_until - now
            if self._waited:
                self.get_logger().info("lockstep: inputs matched, first step")
            self._phase = _STEPPING
            return self._begin()
        return SPIN_TURN_S  # done: the duration is stepped, the node only serves

    def _start_ready(self) -> bool:
        """Rule 3 of :mod:`acld_core.lockstep`: every reader of the session is matched."""
        if not self._waited:
            return True
        # Every taker matched: as many reliable readers seen, and the matched count covers
        # them besides any best-effort reader (a live view's) that may be matched too.
        reliable, seen = laser_subscriptions(self)
        ok = reliable >= self._tip_takers
        ok &= self._tip_pub.get_subscription_count() >= self._tip_takers + (seen - reliable)
        if "control_voltage" in self._wait_for:
            ok &= self._has_signal_publisher(VOLTAGE_TOPIC)
        if "speaker" in self._wait_for:
            ok &= self._has_signal_publisher(SPEAKER_TOPIC)
            ok &= self._clock_pub.get_subscription_count() > 0
        return ok

    def _begin(self) -> float:
        """Publish the next step's /clock and sample; the wait for its inputs, s."""
        self.stepper.begin_step()
        self._refresh_graph()
        self._deadline = time.monotonic() + float(self._p["lockstep_timeout_s"])
        return 0.0 if self.stepper.answered else float(self._p["lockstep_timeout_s"])

    def _advance(self) -> float:
        """Close the current step once answered or timed out, then begin the next one."""
        stepper = self.stepper
        if not stepper.answered:
            remaining = self._deadline - time.monotonic()
            if remaining > 0:
                return remaining
            self._refresh_graph(force=True)
        self._apply_pending_model(block=True)
        stepper.end_step()
        if self._steps and stepper.published >= self._steps:
            stepper.finish()
            self._phase = _DONE
            sim_s = stepper.published / float(self._p["sample_rate_hz"])
            # Latched: a supervisor that matched after the last step still learns of it.
            done = ClockMsg()
            set_stamp(done.clock, round(sim_s * 1e9))
            self._done_pub.publish(done)
            self.get_logger().info(
                f"lockstep: {stepper.published} steps done ({sim_s:g} s); no further sample"
            )
            return SPIN_TURN_S
        return self._begin()

    def _check_sources(self, labels: bool = False) -> None:
        """Count the publishers of the voltage topic; hold 0 V when the policy says so.

        A count is cheap; the endpoints' labels (a list of endpoint records built in Python)
        are read only when the count changed or ``labels`` asks (each diagnostics period).
        """
        try:
            total = self.count_publishers(VOLTAGE_TOPIC)
            if labels or total != len(self._voltage_sources) + len(self._foreign_voltage_sources):
                same, other = split_by_type(self.get_publishers_info_by_topic(VOLTAGE_TOPIC), SIGNAL_TYPE)
                self._voltage_sources = publisher_labels(same)
                self._foreign_voltage_sources = sorted(
                    f"{publisher_label(i)} ({i.topic_type})" for i in other
                )
            count = len(self._voltage_sources)
        except _rclpy.RCLError:
            return  # shutting down
        was_holding = self._gate.holding
        self._gate.set_publishers(count)
        if self._gate.holding and not was_holding:
            self.sim.hold_zero_voltage()
            self.get_logger().error(
                f"{count} publishers on {VOLTAGE_TOPIC} ({', '.join(self._voltage_sources)}): "
                "refusing every voltage and holding 0 V until one remains"
            )
        elif was_holding and not self._gate.holding:
            self.get_logger().info(f"one publisher on {VOLTAGE_TOPIC} again: voltages applied again")

    def _has_signal_publisher(self, topic: str) -> bool:
        """A publisher of the signal's type on ``topic`` (one of another type delivers nothing)."""
        if self.count_publishers(topic) == 0:
            return False
        return bool(split_by_type(self.get_publishers_info_by_topic(topic), SIGNAL_TYPE)[0])

    def _refresh_graph(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._graph_checked > 0.2:
            self.stepper.set_awaited(
                self._has_signal_publisher(VOLTAGE_TOPIC), self._has_signal_publisher(SPEAKER_TOPIC)
            )
            self._graph_checked = now

    # ------------------------------------------------------------------ diagnostics
    def _collect_diagnostics(self):
        self._check_sources(labels=True)
        now = time.monotonic()
        start, count = self._window
        stepper = self.stepper
        if now > start:
            self._rate_hz = (stepper.published - count) / (now - start)
        self._window = (now, stepper.published)
        stats = self.sim.stats()
        missed_now = stepper.missed - self._missed_at_last_diag
        self._missed_at_last_diag = stepper.missed
        gate = self._gate.stats()
        values = {
            "clock": self._p["clock"],
            "rate_hz": self._rate_hz,
            "samples": stepper.published,
            "missed_samples": stepper.missed,
            "stale_inputs": stepper.stale,
            "actuation_delay_s": self.sim.actuation_delay_s,
            "late_voltages": stepper.late_voltages,
            "accepted_inputs": gate.accepted,
            "forged_inputs": gate.forged,
            "expired_inputs": gate.expired,
            "duplicate_inputs": gate.duplicate,
            "refused_multiple_sources": gate.multiple_sources,
            "voltage_source_policy": self._gate.policy,
            "voltage_publishers": gate.publishers,
            "voltage_sources": ", ".join(self._voltage_sources),
            "foreign_voltage_publishers": ", ".join(self._foreign_voltage_sources),
            "speaker_force_limit_n": self.sim.speaker_force_limit_n,
            "refused_inputs": stats.refused_voltage,
            "refused_speaker": stats.refused_speaker,
            "clamped_inputs": stats.clamped_voltage,
            "clamped_speaker": stats.clamped_speaker,
            "watchdog_trips": stats.watchdog_trips,
            "watchdog_active": stats.watchdog_active,
            "applied_voltage_v": stats.applied_voltage_v,
            "speaker_force_n": stats.speaker_force_n,
            "temperature_c": self._temperature_c,
            "plant_changes": stats.plant_changes,
            # Sim time from which the newest model integrates (lockstep: a sample stamp), s.
            "plant_changed_at_s": (
                self.sim.start_time_s + stats.plant_changed_at * self.sim.sample_period_s
                if stats.plant_changed_at >= 0
                else -1.0
            ),
            "sim_time_s": stats.time_s,
            "n_states": self.sim.model.n_states,
        }
        latency = stepper.voltage_latency.summary()
        if latency.count:
            values["voltage_latency_p50_ms"] = latency.p50_ms
            values["voltage_latency_max_ms"] = latency.max_ms
        lateness = stepper.publish_lateness.summary()
        if lateness.count:
            values["publish_lateness_p50_ms"] = lateness.p50_ms
            values["publish_lateness_p99_ms"] = lateness.p99_ms
            values["publish_lateness_max_ms"] = lateness.max_ms
        clamped = (stats.clamped_voltage, stats.clamped_speaker)
        clamped_now = [now - then for now, then in zip(clamped, self._clamped_at_last_diag, strict=True)]
        self._clamped_at_last_diag = clamped
        forged_now = gate.forged - self._forged_at_last_diag
        self._forged_at_last_diag = gate.forged
        if self._build_error:
            return DiagnosticStatus.ERROR, self._build_error, values
        if self._gate.multiple_sources:
            action = {
                "refuse-multiple": "every voltage refused, actuator held at 0 V",
                "first": "the first answer to each sample applied",
                "any": "every answer applied",
            }[self._gate.policy]
            return (
                DiagnosticStatus.ERROR,
                f"{gate.publishers} publishers on {VOLTAGE_TOPIC} "
                f"({', '.join(self._voltage_sources)}): {action}",
                values,
            )
        warnings = []
        if self._foreign_voltage_sources:
            foreign = ", ".join(self._foreign_voltage_sources)
            warnings.append(f"ignored: publishers of another type on {VOLTAGE_TOPIC}: {foreign}")
        if stats.watchdog_active:
            warnings.append("watchdog: no valid voltage command, actuator at 0 V")
        if missed_now:
            warnings.append(f"{missed_now} missed samples in the last period")
        if any(clamped_now):
            warnings.append(
                f"saturation in the last period: {clamped_now[0]} voltages clamped to "
                f"+-{self.sim.voltage_limit_v:g} V, {clamped_now[1]} speaker forces clamped to "
                f"+-{self.sim.speaker_force_limit_n:g} N"
            )
        if forged_now:
            warnings.append(
                f"{forged_now} voltages refused in the last period: stamps that are none of this "
                "beam's samples"
            )
        if warnings:
            return DiagnosticStatus.WARN, "; ".join(warnings), values
        return DiagnosticStatus.OK, "running", values

    def close(self) -> None:
        """Stop the model builder thread."""
        self._builder.shutdown(wait=False, cancel_futures=True)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_plant beam``."""
    return run_node(BeamNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
