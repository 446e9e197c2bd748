"""The ``beam`` node (``acld_beam``): the simulated ACLD / AC-PCLD beam on the ROS graph.

A thin shell around :class:`acld_plant.simulator.BeamSimulator`: it wires parameters, topics,
loops and the lockstep protocol to the core.

Topics: publishes ``/acld/tip_displacement`` (``vector.z``, m), ``/acld/applied_voltage``
(extension: ``vector.x`` the voltage actually applied from the stamp to the next sample, V,
after clamp and watchdog; ``vector.z`` the speaker force applied, N), ``/clock`` (lockstep),
``/diagnostics`` (1 Hz wall); subscribes ``/acld/control_voltage`` (``vector.x``, V) and
``/acld/speaker`` (``vector.z``, N).

Clock modes:

``realtime``
    A loop on the steady clock at ``sample_rate_hz`` (it sleeps on the two input subscriptions
    until the next sample instant). Each tick integrates the plant over the last
    sample period with the latest voltage and speaker force held, then publishes the laser
    sample stamped with its wall-clock instant ``t0 + k dt`` (a regular sample clock, like a
    DAQ's; how late the publication came is reported as ``publish_lateness_*`` in the
    diagnostics). When the node lags the steady clock by a whole period
    or more, it integrates the periods it missed (inputs held), publishes only the newest
    sample and counts the others as missed, so sim time keeps up with wall time.
``lockstep``
    The node runs its own loop: publish ``/clock`` = t_k and the sample stamped t_k; wait until
    every input topic that has a publisher delivered a message stamped t_k, or
    ``lockstep_timeout_s`` of wall time passed (a missed sample: the last good inputs stay
    held, the watchdog still runs in sample time); integrate to t_{k+1}; repeat. Older stamps
    are counted as stale and ignored. ``lockstep_wait_for`` (comma-separated ``control_voltage``,
    ``speaker``) holds the first step until those inputs have a publisher and their trigger
    topic a subscriber, so a run started before its controller is still deterministic;
    ``lockstep_wait_subscribers`` also holds it until the laser topic has that many matched
    subscriptions (controller, recorder, identifier), so that a recorder matched late does not
    miss the first samples.

Voltage sources (:class:`acld_plant.simulator.VoltageGate`): a voltage is applied only if its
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

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    CLOCK_MODES,
    CLOCK_TOPIC,
    SPEAKER_TOPIC,
    TIP_TOPIC,
    TREATMENTS,
    VOLTAGE_TOPIC,
)
from acld_core.formats import read_plant
from acld_core.linsys import PlantModel
from acld_plant.ros_common import (
    SIGNAL_QOS,
    DiagnosticsPublisher,
    SubscriptionWaiter,
    accept,
    finite_in_range,
    float_descriptor,
    guard_parameter_sets,
    int_descriptor,
    ns_to_stamp,
    refuse,
    run_node,
    signal_publisher_qos,
    stamp_to_ns,
    string_descriptor,
)
from acld_plant.simulator import (
    ACCEPTED,
    DEFAULT_SENSOR_NOISE_M,
    MULTIPLE_SOURCES,
    VOLTAGE_SOURCE_POLICIES,
    BeamSimulator,
    VoltageGate,
)
from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N, load_stack

#: Extension topic: the inputs the plant actually received (x: V, z: N), stamped t_k.

WAITABLE_INPUTS = ("control_voltage", "speaker")
try:  # the core's validity range of the viscoelastic fit
    from acld_plant.viscoelastic import VALID_TEMPERATURE_C
except ImportError:  # pragma: no cover - the physics core ships it
    VALID_TEMPERATURE_C = (10.0, 60.0)

#: Parameters that may change while the node runs; all others are read-only.
RUNTIME_PARAMETERS = (
    "temperature_c",
    "sensor_noise_m",
    "voltage_limit_v",
    "watchdog_timeout_s",
    "lockstep_timeout_s",
)

_VOLTAGE, _SPEAKER = 0, 1
#: How often the publishers of the voltage topic are counted, s.
_SOURCE_CHECK_PERIOD_S = 0.1


#: Lockstep: how often the loop hands one turn to the executor (parameter requests, the
#: diagnostics timer), s; a turn costs far more than waiting on the two inputs alone.
_SERVICE_PERIOD_S = 0.02


def _names(text: str) -> list[str]:
    """Names of a comma-separated list, blanks removed."""
    return [name for name in str(text).replace(" ", "").split(",") if name]


def build_beam_model(
    treatment: str, stack: str, temperature_c: float, n_elements: int, tip_mass_kg: float
) -> PlantModel:
    """The finite-element beam model of the physics core (negative tip mass = calibrated)."""
    from acld_plant.beam import beam_model

    return beam_model(
        treatment=treatment,
        temperature_c=temperature_c,
        stack=stack,
        n_elements=n_elements,
        tip_mass_kg=None if tip_mass_kg < 0 else tip_mass_kg,
    )


class BeamNode(Node):
    """The simulated beam: parameters, topics and the two clock modes around BeamSimulator."""

    def __init__(self) -> None:
        super().__init__("acld_beam")
        self._declare_parameters()
        values = {name: self.get_parameter(name).value for name in self._parameter_table}
        reason = self._validate(values, startup=True)
        if reason:
            raise ValueError(f"acld_beam: {reason}")
        self._p = values
        self._models: dict[float, PlantModel] = {}
        self._builder = ThreadPoolExecutor(max_workers=1, thread_name_prefix="beam-model")
        self._pending: Future | None = None
        self._pending_temperature: float | None = None
        self._build_error = ""
        self._temperature_c = float(values["temperature_c"])
        model = self._model_at(self._temperature_c)
        if values["plant_file"]:
            self._temperature_c = float(model.meta.get("temperature_c", math.nan))

        rate = float(values["sample_rate_hz"])
        self._dt_ns = round(1e9 / rate)
        self._lockstep = values["clock"] == "lockstep"
        self.sim = BeamSimulator(
            model,
            sample_rate_hz=rate,
            internal_rate_hz=float(values["internal_rate_hz"]),
            sensor_noise_m=float(values["sensor_noise_m"]),
            voltage_limit_v=float(values["voltage_limit_v"]),
            watchdog_timeout_s=float(values["watchdog_timeout_s"]),
            seed=int(values["seed"]),
            start_time_s=1.0 / rate if self._lockstep else 0.0,
            speaker_force_limit_n=self._speaker_force_limit(),
        )
        # Realtime samples are stamped t0 + k dt on the wall clock (origin set below when t0 is
        # known); lockstep samples k dt. Realtime answers count within the watchdog window.
        self._gate = VoltageGate(
            self._dt_ns,
            0,
            1 if self._lockstep else self.sim.watchdog_samples,
            str(values["voltage_source_policy"]),
        )
        self._voltage_sources: list[str] = []
        self._clamped_at_last_diag = (0, 0)
        self._forged_at_last_diag = 0

        writer_qos = signal_publisher_qos(self._lockstep)
        self._tip_pub = self.create_publisher(Vector3Stamped, TIP_TOPIC, writer_qos)
        self._applied_pub = self.create_publisher(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, writer_qos)
        self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, writer_qos) if self._lockstep else None
        inputs = [
            self.create_subscription(Vector3Stamped, VOLTAGE_TOPIC, self._on_voltage, SIGNAL_QOS),
            self.create_subscription(Vector3Stamped, SPEAKER_TOPIC, self._on_speaker, SIGNAL_QOS),
        ]
        self._inputs = SubscriptionWaiter(self, inputs)
        self._next_service = 0.0
        self._tip_msg = Vector3Stamped()
        self._applied_msg = Vector3Stamped()
        self._clock_msg = ClockMsg()

        # Counters of the shell (the simulator keeps its own).
        self._published = 0
        self._missed = 0
        self._stale = 0
        self._latencies_ms: list[float] = []
        self._lateness_ms: list[float] = []
        self._last_stamp_ns = 0
        self._window = (time.monotonic(), 0)
        self._rate_hz = 0.0
        self._missed_at_last_diag = 0

        # Lockstep wait state.
        self._await_ns = -1
        self._got = [False, False]
        self._awaited = [False, False]
        self._graph_checked = -math.inf
        self._wait_for = _names(values["lockstep_wait_for"])
        self._wait_subscribers = int(values["lockstep_wait_subscribers"])

        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        DiagnosticsPublisher(self, self._collect_diagnostics)
        self._check_sources()
        self.create_timer(_SOURCE_CHECK_PERIOD_S, self._check_sources)
        if not self._lockstep:
            # Sample k is stamped t0 + k dt on the wall clock, the instant the simulated beam is
            # in that state (a DAQ's sample clock); lateness of its publication is measured apart.
            self._t0_wall_ns = self.get_clock().now().nanoseconds
            self._t0_mono_ns = time.monotonic_ns()
            self._gate.origin_ns = self._t0_wall_ns
            self._measure_and_publish(self._t0_wall_ns)
        self.get_logger().info(
            f"beam ready: {self._describe_model(model)}, {values['clock']} at {rate:g} Hz, "
            f"{model.n_states} states"
        )

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> None:
        low_c, high_c = VALID_TEMPERATURE_C
        self._parameter_table = {
            "treatment": (
                "acld",
                string_descriptor(
                    "beam treatment: acld (voltage on the constraining layer), acpcld (passive "
                    "PCLD plus a bottom piezo actuator), pcld (passive only), bare",
                    TREATMENTS,
                    read_only=True,
                ),
            ),
            "stack": (
                "paper",
                string_descriptor("layer stack: paper, stiff, or the path of a stack file", read_only=True),
            ),
            "plant_file": (
                "",
                string_descriptor(
                    "optional continuous plant file (acld-statespace/1) simulated instead of the "
                    "finite-element model; temperature_c is then fixed",
                    read_only=True,
                ),
            ),
            "temperature_c": (
                20.0,
                float_descriptor(
                    f"core temperature in degrees C ({low_c:g} to {high_c:g}, the validity range of "
                    "the viscoelastic model); settable at run time",
                    low_c,
                    high_c,
                ),
            ),
            "n_elements": (5, int_descriptor("number of finite elements (1 to 100)", 1, 100, read_only=True)),
            "tip_mass_kg": (
                -1.0,
                float_descriptor(
                    "tip attachment mass in kg (0 to 1); negative = the model's calibrated value",
                    -1.0,
                    1.0,
                    read_only=True,
                ),
            ),
            "sensor_noise_m": (
                DEFAULT_SENSOR_NOISE_M,
                float_descriptor(
                    "laser noise standard deviation per sample in m (0 to 1e-3; default 20e-6, "
                    "the paper's sensor accuracy)",
                    0.0,
                    1e-3,
                ),
            ),
            "voltage_limit_v": (
                200.0,
                float_descriptor("clamp of the applied control voltage in V (0 excluded, to 2000)", 0, 2000),
            ),
            "watchdog_timeout_s": (
                0.1,
                float_descriptor(
                    "time in s without a valid voltage command after which 0 V is applied "
                    "(0.001 to 60, counted in sample time)",
                    0.001,
                    60.0,
                ),
            ),
            "clock": (
                "realtime",
                string_descriptor(
                    "realtime (wall clock) or lockstep (the beam publishes /clock and waits for inputs)",
                    CLOCK_MODES,
                    read_only=True,
                ),
            ),
            "sample_rate_hz": (
                200.0,
                float_descriptor("laser sample rate in Hz (1 to 10000)", 1.0, 10000.0, read_only=True),
            ),
            "internal_rate_hz": (
                1000.0,
                float_descriptor(
                    "ZOH discretization rate in Hz, an integer multiple of sample_rate_hz (1 to 1e6)",
                    1.0,
                    1e6,
                    read_only=True,
                ),
            ),
            "seed": (
                0,
                int_descriptor("seed of the laser noise (0 to 2147483647)", 0, 2**31 - 1, read_only=True),
            ),
            "lockstep_timeout_s": (
                0.5,
                float_descriptor(
                    "wall time in s the lockstep beam waits for the inputs of one sample (0.001 to 60)",
                    0.001,
                    60.0,
                ),
            ),
            "lockstep_wait_for": (
                "",
                string_descriptor(
                    "lockstep: comma-separated inputs (control_voltage, speaker) whose publisher "
                    "must be present before the first step",
                    read_only=True,
                ),
            ),
            "voltage_source_policy": (
                "refuse-multiple",
                string_descriptor(
                    "what to do with more than one publisher on /acld/control_voltage: "
                    "refuse-multiple (hold 0 V until one remains), first (apply the first answer "
                    "to each sample), any (apply every answer); always reported at ERROR",
                    VOLTAGE_SOURCE_POLICIES,
                    read_only=True,
                ),
            ),
            "lockstep_wait_subscribers": (
                0,
                int_descriptor(
                    "lockstep: matched subscriptions the laser topic must have before the first step "
                    "(0 to 64; the graph counts its controller, recorder and identifier)",
                    0,
                    64,
                    read_only=True,
                ),
            ),
        }
        for name, (default, descriptor) in self._parameter_table.items():
            try:
                self.declare_parameter(name, default, descriptor)
            except InvalidParameterTypeException as err:
                raise ValueError(f"acld_beam: {err} (write a double with a decimal point: 30.0)") from err
            except ParameterException as err:  # a start value out of its range
                raise ValueError(f"acld_beam: {err}") from err

    def _validate(self, values: dict, startup: bool = False) -> str | None:
        """Reason to refuse ``values`` (a full or partial parameter mapping), or None."""
        low_c, high_c = VALID_TEMPERATURE_C
        ranges = {
            "temperature_c": (low_c, high_c),
            "sensor_noise_m": (0.0, 1e-3),
            "voltage_limit_v": (0.0, 2000.0),
            "watchdog_timeout_s": (0.001, 60.0),
            "lockstep_timeout_s": (0.001, 60.0),
            "sample_rate_hz": (1.0, 10000.0),
            "internal_rate_hz": (1.0, 1e6),
            "tip_mass_kg": (-1.0, 1.0),
        }
        for name, (low, high) in ranges.items():
            if name in values:
                reason = finite_in_range(name, values[name], low, high)
                if reason:
                    if name == "temperature_c":
                        reason += " C, the validity range of the viscoelastic core model"
                    return reason
        if "voltage_limit_v" in values and values["voltage_limit_v"] <= 0:
            return f"voltage_limit_v must be positive, got {values['voltage_limit_v']}"
        if "temperature_c" in values and not startup and self._p["plant_file"]:
            return "temperature_c cannot change: the plant comes from plant_file, not the beam model"
        if startup:
            if values["treatment"] not in TREATMENTS:
                return f"treatment must be one of {', '.join(TREATMENTS)}, got {values['treatment']!r}"
            if values["clock"] not in CLOCK_MODES:
                return f"clock must be one of {', '.join(CLOCK_MODES)}, got {values['clock']!r}"
            if values["voltage_source_policy"] not in VOLTAGE_SOURCE_POLICIES:
                return (
                    f"voltage_source_policy must be one of {', '.join(VOLTAGE_SOURCE_POLICIES)}, "
                    f"got {values['voltage_source_policy']!r}"
                )
            ratio = values["internal_rate_hz"] / values["sample_rate_hz"]
            if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
                return (
                    f"internal_rate_hz ({values['internal_rate_hz']}) must be an integer multiple of "
                    f"sample_rate_hz ({values['sample_rate_hz']})"
                )
            unknown = [n for n in _names(values["lockstep_wait_for"]) if n not in WAITABLE_INPUTS]
            if unknown:
                return f"lockstep_wait_for lists {unknown}; allowed: {', '.join(WAITABLE_INPUTS)}"
        return None

    def _on_set(self, parameters: list[Parameter]):
        """Validate a change with no side effects; refuse it with a reason."""
        changes = {}
        for parameter in parameters:
            if parameter.name not in RUNTIME_PARAMETERS:
                return refuse(f"{parameter.name} is read-only while the beam runs")
            value = parameter.value
            if parameter.type_ == Parameter.Type.INTEGER:
                value = float(value)
            changes[parameter.name] = value
        reason = self._validate(changes)
        return refuse(reason) if reason else accept()

    def _post_set(self, parameters: list[Parameter]) -> None:
        """Act on accepted changes."""
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name not in RUNTIME_PARAMETERS:
                continue
            self._p[name] = value
            if name == "sensor_noise_m":
                self.sim.set_sensor_noise(value)
            elif name == "voltage_limit_v":
                self.sim.set_voltage_limit(value)
            elif name == "watchdog_timeout_s":
                self.sim.set_watchdog_timeout(value)
                if not self._lockstep:
                    self._gate.set_window(self.sim.watchdog_samples)
            elif name == "temperature_c":
                self._request_temperature(float(value))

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

    # ------------------------------------------------------------------ inputs
    def _on_voltage(self, msg: Vector3Stamped) -> None:
        self._on_input(msg, _VOLTAGE, msg.vector.x)

    def _on_speaker(self, msg: Vector3Stamped) -> None:
        self._on_input(msg, _SPEAKER, msg.vector.z)

    def _on_input(self, msg: Vector3Stamped, which: int, value: float) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if which == _VOLTAGE:
            verdict = self._gate.judge(stamp_ns)
            if self._lockstep and stamp_ns == self._await_ns and verdict in (ACCEPTED, MULTIPLE_SOURCES):
                self._got[_VOLTAGE] = True  # the step is answered, applied or not
            if verdict != ACCEPTED:
                if verdict != MULTIPLE_SOURCES:
                    self._stale += 1
                return
        elif self._lockstep:
            if stamp_ns != self._await_ns or self._got[which]:
                self._stale += 1
                return
            self._got[which] = True
        if not self._lockstep and which == _VOLTAGE and stamp_ns > 0:
            latency = (self.get_clock().now().nanoseconds - stamp_ns) * 1e-6
            if len(self._latencies_ms) < 2000:
                self._latencies_ms.append(latency)
        if which == _VOLTAGE:
            self.sim.command_voltage(value)
        else:
            self.sim.apply_speaker_force(value)

    # ------------------------------------------------------------------ stepping
    def _measure_and_publish(self, stamp_ns: int) -> None:
        stamp = ns_to_stamp(stamp_ns)
        msg = self._tip_msg
        msg.header.stamp = stamp
        msg.vector.z = self.sim.measure()
        self._tip_pub.publish(msg)
        self._gate.published(stamp_ns)
        self._last_stamp_ns = stamp_ns
        self._published += 1

    def _advance_and_report(self) -> None:
        """Integrate one sample period and publish the inputs applied over it."""
        applied = self.sim.advance()
        if self._applied_pub.get_subscription_count() == 0:
            return  # nobody listens: spare the serialization
        msg = self._applied_msg
        msg.header.stamp = ns_to_stamp(self._last_stamp_ns)
        msg.vector.x = applied
        msg.vector.z = self.sim.speaker_force_n
        self._applied_pub.publish(msg)

    def _on_tick(self) -> None:
        """Realtime: integrate the periods elapsed on the steady clock, publish the newest sample."""
        # One period per tick; a whole period or more of lag on the steady clock (the loop woke
        # up late) is integrated too and counted as missed.
        lag = (time.monotonic_ns() - self._t0_mono_ns) / self._dt_ns - (self.sim.sample_index + 1)
        steps = 1 + max(0, math.floor(lag))
        self._apply_pending_model(block=False)
        for _ in range(steps):
            self._advance_and_report()
        self._missed += steps - 1
        k = self.sim.sample_index
        self._measure_and_publish(self._t0_wall_ns + k * self._dt_ns)
        lateness_ms = ((time.monotonic_ns() - self._t0_mono_ns) - k * self._dt_ns) * 1e-6
        if len(self._lateness_ms) < 2000:
            self._lateness_ms.append(lateness_ms)

    def spin_forever(self) -> None:
        """Run the node: a plain spin in realtime, the lockstep loop otherwise."""
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            if not self._lockstep:
                self._realtime_loop(executor)
                return
            self._wait_for_start(executor)
            while self.context.ok():
                self._lockstep_step(executor)
        except _rclpy.RCLError:
            if self.context.ok():
                raise
            # Shut down between a context check and a publish (Ctrl-C, SIGTERM): a normal exit.
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0)
            self._inputs.close()

    def _realtime_loop(self, executor: SingleThreadedExecutor) -> None:
        """Realtime: sleep on the inputs until the next sample instant of the steady clock.

        Waiting on the two input subscriptions with a timeout that ends at the next sample
        instant costs far less than an executor turn per tick, and wakes up on time; the
        executor gets one turn after a tick at most every 20 ms (parameters, diagnostics).
        """
        next_turn = 0.0
        while self.context.ok():
            due_ns = self._t0_mono_ns + (self.sim.sample_index + 1) * self._dt_ns
            now_ns = time.monotonic_ns()
            if now_ns < due_ns:
                self._inputs.wait((due_ns - now_ns) * 1e-9)
                continue
            self._on_tick()
            now = time.monotonic()
            if now >= next_turn:
                next_turn = now + _SERVICE_PERIOD_S
                executor.spin_once(timeout_sec=0.0)

    def _check_sources(self) -> None:
        """Count the publishers of the voltage topic; hold 0 V when the policy says so."""
        try:
            infos = self.get_publishers_info_by_topic(VOLTAGE_TOPIC)
        except _rclpy.RCLError:
            return  # shutting down
        was_holding = self._gate.holding
        self._gate.set_publishers(len(infos))
        self._voltage_sources = sorted(
            f"{info.node_namespace.rstrip('/')}/{info.node_name} "
            f"({''.join(f'{b:02x}' for b in info.endpoint_gid[-8:])})"
            for info in infos
        )
        if self._gate.holding and not was_holding:
            self.sim.hold_zero_voltage()
            self.get_logger().error(
                f"{len(infos)} publishers on {VOLTAGE_TOPIC} ({', '.join(self._voltage_sources)}): "
                "refusing every voltage and holding 0 V until one remains"
            )
        elif was_holding and not self._gate.holding:
            self.get_logger().info(f"one publisher on {VOLTAGE_TOPIC} again: voltages applied again")

    def _refresh_graph(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._graph_checked > 0.2:
            self._awaited[_VOLTAGE] = self.count_publishers(VOLTAGE_TOPIC) > 0
            self._awaited[_SPEAKER] = self.count_publishers(SPEAKER_TOPIC) > 0
            self._graph_checked = now

    def _wait_for_start(self, executor: SingleThreadedExecutor) -> None:
        if not self._wait_for and self._wait_subscribers == 0:
            return
        waited = list(self._wait_for)
        if self._wait_subscribers:
            waited.append(f"{self._wait_subscribers} subscriptions of {TIP_TOPIC}")
        self.get_logger().info(f"lockstep: waiting for {', '.join(waited)} before the first step")

        # Waiting for the controller's voltage implies a laser subscriber (the controller).
        tip_subscribers = max(self._wait_subscribers, int("control_voltage" in self._wait_for))

        def ready() -> bool:
            ok = self._tip_pub.get_subscription_count() >= tip_subscribers
            if "control_voltage" in self._wait_for:
                ok &= self.count_publishers(VOLTAGE_TOPIC) > 0
            if "speaker" in self._wait_for:
                ok &= self.count_publishers(SPEAKER_TOPIC) > 0
                ok &= self._clock_pub.get_subscription_count() > 0
            return ok

        while self.context.ok() and not ready():
            executor.spin_once(timeout_sec=0.05)
        # Discovery is not symmetric: give the peers' writers time to match our readers too.
        settle = time.monotonic() + 0.3
        while self.context.ok() and time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        self.get_logger().info("lockstep: inputs matched, first step")

    def _lockstep_step(self, executor: SingleThreadedExecutor) -> None:
        stamp_ns = (self.sim.sample_index + 1) * self._dt_ns
        self._await_ns = stamp_ns
        self._got[_VOLTAGE] = self._got[_SPEAKER] = False
        if self._clock_pub.get_subscription_count() > 0:  # else nobody follows /clock yet
            self._clock_msg.clock = ns_to_stamp(stamp_ns)
            self._clock_pub.publish(self._clock_msg)
        self._measure_and_publish(stamp_ns)
        self._refresh_graph()
        now = time.monotonic()
        deadline = now + float(self._p["lockstep_timeout_s"])
        got, awaited = self._got, self._awaited
        while (awaited[0] and not got[0]) or (awaited[1] and not got[1]):
            remaining = deadline - now
            if remaining <= 0:
                self._refresh_graph(force=True)
                if (awaited[0] and not got[0]) or (awaited[1] and not got[1]):
                    self._missed += 1
                break
            self._inputs.wait(min(remaining, _SERVICE_PERIOD_S))
            if not self.context.ok():
                return
            now = time.monotonic()
            if now >= self._next_service:
                self._service(executor, now)
        now = time.monotonic()
        if now >= self._next_service:  # parameters, diagnostics, graph, also in a free run
            self._service(executor, now)
        self._await_ns = -1
        self._apply_pending_model(block=True)
        self._advance_and_report()

    def _service(self, executor: SingleThreadedExecutor, now: float) -> None:
        """Run what is ready besides the inputs (parameter services, diagnostics timer)."""
        self._next_service = now + _SERVICE_PERIOD_S
        executor.spin_once(timeout_sec=0.0)

    # ------------------------------------------------------------------ diagnostics
    def _collect_diagnostics(self):
        now = time.monotonic()
        start, count = self._window
        if now > start:
            self._rate_hz = (self._published - count) / (now - start)
        self._window = (now, self._published)
        stats = self.sim.stats()
        missed_now = self._missed - self._missed_at_last_diag
        self._missed_at_last_diag = self._missed
        gate = self._gate.stats()
        values = {
            "clock": self._p["clock"],
            "rate_hz": self._rate_hz,
            "samples": self._published,
            "missed_samples": self._missed,
            "stale_inputs": self._stale,
            "accepted_inputs": gate.accepted,
            "forged_inputs": gate.forged,
            "expired_inputs": gate.expired,
            "duplicate_inputs": gate.duplicate,
            "refused_multiple_sources": gate.multiple_sources,
            "voltage_source_policy": self._gate.policy,
            "voltage_publishers": gate.publishers,
            "voltage_sources": ", ".join(self._voltage_sources),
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
        if self._latencies_ms:
            ordered = sorted(self._latencies_ms)
            values["voltage_latency_p50_ms"] = ordered[len(ordered) // 2]
            values["voltage_latency_max_ms"] = ordered[-1]
            self._latencies_ms.clear()
        if self._lateness_ms:
            ordered = sorted(self._lateness_ms)
            values["publish_lateness_p50_ms"] = ordered[len(ordered) // 2]
            values["publish_lateness_p99_ms"] = ordered[min(len(ordered) - 1, (99 * len(ordered)) // 100)]
            values["publish_lateness_max_ms"] = ordered[-1]
            self._lateness_ms.clear()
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
