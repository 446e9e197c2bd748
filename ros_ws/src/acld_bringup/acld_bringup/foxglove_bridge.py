"""``ros2 run acld_bringup foxglove``: a live view of the running loop in Foxglove.

The ``acld_foxglove`` node serves the live view on ``ws://127.0.0.1:PORT`` (parameter
``port``, 8765 by default; 0 takes any free port, and the node prints the one it got), through
:mod:`acld_bringup.foxglove_gate`: browser pages are refused unless their Origin is in
``allowed_origins``, a ``token`` can be required, and both Foxglove subprotocols are spoken.
It binds to the loopback address only; a remote viewer reaches it through an SSH tunnel.

What it streams, each as a Foxglove channel with the ``ros2msg`` schema of its type (the same
definition text as the recorder's MCAP schemas) and the raw CDR bytes of every message, as
they arrived (``cdr`` message encoding, nothing decoded or re-encoded on the way):

* the signal topics ``/acld/tip_displacement`` (z, m), ``/acld/control_voltage`` (x, V),
  ``/acld/speaker`` (z, N) and ``/acld/applied_voltage`` (x, V), ``Vector3Stamped``;
* ``/diagnostics`` (``DiagnosticArray``) of every node, this one included;
* ``/acld/tip_spectrum`` (JSON): the amplitude spectrum of the last :data:`SPECTRUM_SAMPLES`
  tip samples, once a second, computed only while a client subscribes to it.

With ``allow_parameter_writes`` (off by default), a client may set (Foxglove's Parameters
panel), named ``/NODE.PARAMETER`` as ROS
bridges name them: the controller's ``controller``, ``kp`` and ``kd``, the beam's
``temperature_c`` and the speaker's ``signal``, ``amplitude_n`` and ``frequency_hz``
(:data:`SETTABLE`). Anything else is refused by the bridge. An allowed set goes to the node
through its parameter service, and the node decides: when it refuses, its reason comes back to
the clients as an error status (``/acld_controller.controller = 'lqr' refused: ...``) and the
parameter keeps its value. Changes made elsewhere (``ros2 param set``, ``graph --swap``) reach
the clients through ``/parameter_events``.

Off the sample path: the bridge only subscribes, and only to the topics a client is watching
(none while no client is connected). Its signal subscriptions are best effort, so the beam's
and controller's reliable writers never wait for, or resend to, the bridge; a client that
falls behind loses live-view samples, never loop samples. The bridge runs at a lower scheduling
priority (niceness +10), so that on a busy machine the loop's nodes go first.

:class:`LiveView` holds what does not depend on ROS or on the WebSocket protocol (the topics,
the allow-list and its checks, the translation of a node's answer, the spectrum); the node is
the thin shell around it.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acld_bag import message_definition
from acld_bringup.certificates import self_signed
from acld_bringup.foxglove_gate import Admission, Gate, trusting
from acld_core.aligned_signals import decode_vector3_stamped
from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    BEAM_NODE,
    CONTROLLER_NODE,
    CONTROLLERS,
    DIAGNOSTICS_TOPIC,
    FOXGLOVE_HOST,
    FOXGLOVE_NODE,
    FOXGLOVE_PORT,
    PARAMETER_EVENTS_TOPIC,
    SIGNAL_TYPE,
    SPEAKER_NODE,
    SPEAKER_SIGNALS,
    SPEAKER_TOPIC,
    TIP_TOPIC,
    VOLTAGE_TOPIC,
)
from acld_core.parameters import BOOL, INTEGER, STRING, STRING_ARRAY, ParameterSpec

#: The bridge's parameters (declared by :func:`acld_ros.parameters.declare`, listed in the
#: package README): the port is fixed at start.
BRIDGE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "port", FOXGLOVE_PORT, INTEGER, f"WebSocket port on {FOXGLOVE_HOST} (0: any free port)", 0, 65535
    ),
    ParameterSpec(
        "allowed_origins",
        ("",),
        STRING_ARRAY,
        "browser Origins admitted (e.g. https://app.foxglove.dev); clients without an Origin header "
        "are always admitted, every other Origin is refused",
    ),
    ParameterSpec("token", "", STRING, "when set, clients must connect to ws://HOST:PORT/?token=TOKEN"),
    ParameterSpec(
        "allow_parameter_writes",
        False,
        BOOL,
        "let clients set the allow-listed parameters (controller, kp, kd, temperature, speaker)",
    ),
)
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
#: The spectrum channel (JSON, computed by the bridge from the tip samples).
SPECTRUM_TOPIC = "/acld/tip_spectrum"
#: Tip samples in one spectrum (5.12 s at 200 Hz: 0.2 Hz resolution).
SPECTRUM_SAMPLES = 1024
#: Fewest samples a spectrum is computed from.
SPECTRUM_MIN_SAMPLES = 64
#: Added to the bridge's niceness at start (the loop's nodes keep the default priority).
NICENESS = 10
#: How often the bridge follows its clients' subscriptions, s.
FOLLOW_PERIOD_S = 0.2
#: How long a set or get waits for the node's parameter service to answer, s.
PARAMETER_TIMEOUT_S = 3.0


@dataclass(frozen=True)
class StreamedTopic:
    """A ROS topic forwarded to Foxglove as raw CDR with its ``ros2msg`` schema."""

    topic: str
    type_name: str
    #: Best effort for the 200 Hz signals (the loop's writers never wait for the bridge);
    #: reliable for the diagnostics, once a second per node.
    best_effort: bool


STREAMED: tuple[StreamedTopic, ...] = (
    StreamedTopic(TIP_TOPIC, SIGNAL_TYPE, True),
    StreamedTopic(VOLTAGE_TOPIC, SIGNAL_TYPE, True),
    StreamedTopic(SPEAKER_TOPIC, SIGNAL_TYPE, True),
    StreamedTopic(APPLIED_VOLTAGE_TOPIC, SIGNAL_TYPE, True),
    StreamedTopic(DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, False),
)


@dataclass(frozen=True)
class Settable:
    """A node parameter a Foxglove client may set.

    ``kind`` is ``double`` or ``string``; ``choices`` are the values the node takes, shown to
    the user (the node itself checks them and gives the reason when it refuses).
    """

    node: str
    parameter: str
    kind: str
    unit: str = ""
    choices: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The name a Foxglove client sees: ``/node.parameter``."""
        return f"/{self.node}.{self.parameter}"


SETTABLE: tuple[Settable, ...] = (
    Settable(CONTROLLER_NODE, "controller", "string", choices=CONTROLLERS),
    Settable(CONTROLLER_NODE, "kp", "double", "V/m"),
    Settable(CONTROLLER_NODE, "kd", "double", "V s/m"),
    Settable(BEAM_NODE, "temperature_c", "double", "C"),
    Settable(SPEAKER_NODE, "signal", "string", choices=SPEAKER_SIGNALS),
    Settable(SPEAKER_NODE, "amplitude_n", "double", "N"),
    Settable(SPEAKER_NODE, "frequency_hz", "double", "Hz"),
)


@dataclass(frozen=True)
class SetOutcome:
    """What the bridge tells the clients after a set: the parameter's value now (None when it
    is not known) and, for a refusal, the error line."""

    name: str
    value: Any
    refusal: str | None = None


class LiveView:
    """The bridge without ROS and without the WebSocket protocol (tested in-process).

    Parameters
    ----------
    settable : sequence of Settable
        The allow-list (default :data:`SETTABLE`).
    spectrum_samples : int
        Tip samples per spectrum.
    writes_allowed : bool
        False: every set is refused, saying how to allow them (the bridge's
        ``allow_parameter_writes``, off by default).
    """

    def __init__(
        self,
        settable: Sequence[Settable] = SETTABLE,
        spectrum_samples: int = SPECTRUM_SAMPLES,
        writes_allowed: bool = True,
    ):
        self.settable = {entry.name: entry for entry in settable}
        self.writes_allowed = bool(writes_allowed)
        self._tip: deque[tuple[int, float]] = deque(maxlen=int(spectrum_samples))
        self._lock = threading.Lock()

    # -- parameters ----------------------------------------------------------------------------

    def nodes(self) -> list[str]:
        """The nodes whose parameters may be set, each once, in allow-list order."""
        return list(dict.fromkeys(entry.node for entry in self.settable.values()))

    def names_for(self, requested: Iterable[str]) -> list[str]:
        """The allowed names among ``requested`` (all of them when ``requested`` is empty), in
        allow-list order."""
        requested = set(requested)
        return [name for name in self.settable if not requested or name in requested]

    def check(self, name: str, value: Any) -> tuple[Settable, Any] | str:
        """``(entry, value as the node takes it)`` for an allowed set, else the reason to refuse.

        A double accepts any finite number (an integer becomes a float: Foxglove sends 20.0 as
        20); a string accepts a string. Ranges and choices are the node's to check.
        """
        entry = self.settable.get(name)
        if entry is None:
            allowed = ", ".join(self.settable)
            return f"{name} cannot be set from Foxglove (allowed: {allowed})"
        if not self.writes_allowed:
            return (
                "parameter writes from Foxglove are off: start the bridge with "
                "-p allow_parameter_writes:=true to allow them"
            )
        if entry.kind == "double":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{name} takes a number in {entry.unit}, got {_describe(value)}"
            if not math.isfinite(value):
                return f"{name} must be finite, got {value}"
            return entry, float(value)
        if not isinstance(value, str):
            choices = f" (one of {', '.join(entry.choices)})" if entry.choices else ""
            return f"{name} takes a string{choices}, got {_describe(value)}"
        return entry, value

    @staticmethod
    def refusal(name: str, value: Any, reason: str) -> str:
        """The one line a client sees when a set is refused."""
        return f"{name} = {value!r} refused: {reason or 'no reason given'}"

    def outcome(
        self, name: str, requested: Any, successful: bool, reason: str, current: Any = None
    ) -> SetOutcome:
        """Translate a node's ``SetParametersResult`` (``successful``, ``reason``) for
        ``requested``; ``current`` is the value the node still has after a refusal (None when
        it could not be read)."""
        if successful:
            return SetOutcome(name, requested)
        return SetOutcome(name, current, self.refusal(name, requested, reason))

    # -- spectrum ------------------------------------------------------------------------------

    def add_tip(self, stamp_ns: int, value_m: float) -> None:
        """Keep one tip sample (stamp in ns, displacement in m) for the spectrum."""
        with self._lock:
            self._tip.append((int(stamp_ns), float(value_m)))

    def spectrum(self) -> dict[str, Any] | None:
        """The amplitude spectrum of the kept tip samples, or None with too few of them.

        Hann window, one-sided amplitude (a sine of amplitude A shows a peak of about A m at
        its frequency); the sample rate is the median spacing of the stamps, so it follows the
        beam's own rate. The mean is removed first.
        """
        with self._lock:
            samples = list(self._tip)
        if len(samples) < SPECTRUM_MIN_SAMPLES:
            return None
        stamps = np.array([s for s, _ in samples], dtype=np.int64)
        values = np.array([v for _, v in samples])
        spacing = np.diff(stamps)
        spacing = spacing[spacing > 0]
        if spacing.size == 0 or not np.all(np.isfinite(values)):
            return None
        rate = 1e9 / float(np.median(spacing))
        window = np.hanning(len(values))
        amplitude = 2.0 * np.abs(np.fft.rfft((values - values.mean()) * window)) / window.sum()
        frequency = np.fft.rfftfreq(len(values), d=1.0 / rate)
        return {
            "frequency_hz": [round(float(f), 6) for f in frequency],
            "amplitude_m": [float(a) for a in amplitude],
            "sample_rate_hz": rate,
            "samples": len(values),
            "last_stamp_ns": int(stamps[-1]),
        }


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


#: JSON schema of the spectrum channel.
SPECTRUM_SCHEMA: dict[str, Any] = {
    "title": "acld.TipSpectrum",
    "type": "object",
    "properties": {
        "frequency_hz": {"type": "array", "items": {"type": "number"}, "description": "frequency, Hz"},
        "amplitude_m": {
            "type": "array",
            "items": {"type": "number"},
            "description": "one-sided amplitude of the tip displacement, m (Hann window)",
        },
        "sample_rate_hz": {"type": "number", "description": "sample rate from the stamps, Hz"},
        "samples": {"type": "integer", "description": "tip samples in the spectrum"},
        "last_stamp_ns": {"type": "integer", "description": "stamp of the newest sample, ns"},
    },
}


def layout() -> Any:
    """The shipped Foxglove layout (``config/foxglove-layout.json``), built with foxglove-sdk's
    layout model: tip and voltage plots, the tip spectrum, diagnostics, a parameter panel."""
    import foxglove.layouts as fl

    def plot(title: str, series: list[tuple[str, str]], y_label: str) -> Any:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[
                    fl.PlotSeries(value=value, label=label, timestamp_method="headerStamp")
                    for value, label in series
                ],
                y_axis_label=y_label,
                show_legend=True,
                time_window_mode="sliding",
                following_view_width=10.0,
            ),
        )

    tip = plot("Tip displacement", [(f"{TIP_TOPIC}.vector.z", "tip z")], "m")
    voltage = plot(
        "Control voltage",
        [
            (f"{VOLTAGE_TOPIC}.vector.x", "commanded"),
            (f"{APPLIED_VOLTAGE_TOPIC}.vector.x", "applied"),
        ],
        "V",
    )
    spectrum = fl.PlotPanel(
        title="Tip spectrum",
        config=fl.PlotConfig(
            x_axis_val="currentCustom",
            x_axis_path=fl.PlotXAxisPath(value=f"{SPECTRUM_TOPIC}.frequency_hz[:]"),
            paths=[fl.PlotSeries(value=f"{SPECTRUM_TOPIC}.amplitude_m[:]", label="amplitude")],
            x_axis_label="Hz",
            y_axis_label="m",
            min_x_value=0.0,
            max_x_value=50.0,
        ),
    )
    diagnostics = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=fl.DiagnosticsSummaryPanel(
                    config=fl.DiagnosticsSummaryConfig(topic_to_render=DIAGNOSTICS_TOPIC, sort_by_level=True)
                )
            ),
            fl.SplitItem(
                content=fl.DiagnosticsDetailPanel(
                    config=fl.DiagnosticsDetailConfig(
                        topic_to_render=DIAGNOSTICS_TOPIC,
                        selected_hardware_id="acld-testbed",
                        selected_name=BEAM_NODE,
                    )
                )
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(content=tip),
                            fl.SplitItem(content=voltage),
                            fl.SplitItem(content=spectrum),
                        ],
                    ),
                ),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(content=fl.ParametersPanel(title="Parameters")),
                            fl.SplitItem(content=diagnostics),
                        ],
                    ),
                ),
            ],
        )
    )


def layout_json() -> str:
    """The layout file's text (indented JSON, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


# --------------------------------------------------------------------------------------------
# ROS shell


def _make_node_class():
    import foxglove
    from foxglove import Channel, Schema
    from foxglove.websocket import Capability, Parameter, StatusLevel
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.node import Node
    from rclpy.parameter import Parameter as RosParameter
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_parameter_events

    from acld_ros.parameters import declare, guard_parameter_sets
    from acld_ros.services import call_once, sleep_until
    from acld_ros.topics import SIGNAL_QOS, DiagnosticsPublisher

    # Best effort: a reliable writer of the loop never waits for, nor resends to, the bridge.
    live_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)

    def wait(future, timeout_s: float) -> bool:
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        return done.wait(timeout_s) or future.done()

    class FoxgloveBridge(Node):
        """The Foxglove WebSocket server on the loop's topics and the allow-listed parameters."""

        def __init__(self, **node_options: Any) -> None:
            super().__init__(FOXGLOVE_NODE, **node_options)
            values = declare(self, BRIDGE_PARAMETERS)
            guard_parameter_sets(self)
            port = int(values["port"])
            self.view = LiveView(writes_allowed=bool(values["allow_parameter_writes"]))
            admission = Admission.of(values["allowed_origins"], str(values["token"]))
            self.counts = {"forwarded": 0, "sets": 0, "refused": 0, "subscriptions": 0}
            self.fox_context = foxglove.Context()
            self.channels = {}
            for streamed in STREAMED:
                schema = Schema(
                    name=streamed.type_name,
                    encoding="ros2msg",
                    data=message_definition(streamed.type_name).encode("utf-8"),
                )
                self.channels[streamed.topic] = Channel(
                    streamed.topic, schema=schema, message_encoding="cdr", context=self.fox_context
                )
            self.spectrum_channel = Channel(SPECTRUM_TOPIC, schema=SPECTRUM_SCHEMA, context=self.fox_context)
            self.param_clients = {node: AsyncParameterClient(self, node) for node in self.view.nodes()}
            # The SDK server on a port of its own, over TLS with a certificate only the gate
            # trusts; clients connect to the gate (foxglove_gate), which checks who they are.
            cert, key = self_signed(FOXGLOVE_HOST)
            self.server = foxglove.start_server(
                name="ACLD testbed",
                host=FOXGLOVE_HOST,
                port=0,
                capabilities=[Capability.Parameters],
                server_listener=_Listener(self),
                supported_encodings=["cdr", "json"],
                context=self.fox_context,
                tls_cert=cert,
                tls_key=key,
            )
            self.gate = Gate(FOXGLOVE_HOST, port, self.server.port, trusting(cert), admission)
            try:
                self.gate.start()
            except OSError as err:
                self.server.stop()
                raise RuntimeError(
                    f"cannot start the Foxglove server on {FOXGLOVE_HOST}:{port}: {err.strerror or err}"
                ) from err
            self._status = StatusLevel
            self.ros_subscriptions: dict[str, Any] = {}
            self.qos = {s.topic: live_qos if s.best_effort else SIGNAL_QOS for s in STREAMED}
            self.create_timer(FOLLOW_PERIOD_S, self._follow_clients)
            self.create_subscription(
                ParameterEvent, PARAMETER_EVENTS_TOPIC, self._on_parameter_event, qos_profile_parameter_events
            )
            self.create_timer(1.0, self._publish_spectrum)
            DiagnosticsPublisher(self, self._diagnostics)
            self.get_logger().info(f"Foxglove live view on ws://{FOXGLOVE_HOST}:{self.gate.port}")

        # -- streaming -------------------------------------------------------------------------

        def _follow_clients(self) -> None:
            """Subscribe to a ROS topic while a client subscribes to its channel (the tip also
            while one subscribes to the spectrum), and leave it when none does: with no viewer
            the bridge is not a reader of the loop's topics at all. Runs on the executor's
            thread, as every creation of an rclpy entity here."""
            for streamed in STREAMED:
                topic = streamed.topic
                wanted = self.channels[topic].has_sinks() or (
                    topic == TIP_TOPIC and self.spectrum_channel.has_sinks()
                )
                subscription = self.ros_subscriptions.get(topic)
                if wanted and subscription is None:
                    channel, tip = self.channels[topic], topic == TIP_TOPIC
                    self.ros_subscriptions[topic] = self.create_subscription(
                        _message_class(streamed.type_name),
                        topic,
                        (lambda data, ch=channel, tip=tip: self._forward(ch, data, tip)),
                        self.qos[topic],
                        raw=True,
                    )
                elif not wanted and subscription is not None:
                    self.destroy_subscription(self.ros_subscriptions.pop(topic))

        def _forward(self, channel, data: bytes, tip: bool) -> None:
            channel.log(data)
            self.counts["forwarded"] += 1
            if tip and self.spectrum_channel.has_sinks():
                try:
                    stamp_ns, _, _, z = decode_vector3_stamped(data)
                except ValueError:
                    return
                self.view.add_tip(stamp_ns, z)

        def _publish_spectrum(self) -> None:
            if not self.spectrum_channel.has_sinks():
                return
            spectrum = self.view.spectrum()
            if spectrum is not None:
                self.spectrum_channel.log(spectrum)

        def _diagnostics(self):
            gate = self.gate.counts
            values = {
                "port": self.gate.port,
                **{f"{k}": v for k, v in self.counts.items()},
                "clients_admitted": gate.admitted,
                "clients_refused": gate.refused,
                "last_refusal": gate.last_refusal,
                "parameter_writes": "allowed" if self.view.writes_allowed else "off",
            }
            return 0, f"serving ws://{FOXGLOVE_HOST}:{self.gate.port}", values

        # -- parameters ------------------------------------------------------------------------

        def _on_parameter_event(self, event) -> None:
            node = event.node.lstrip("/")
            changed = []
            for parameter in (*event.new_parameters, *event.changed_parameters):
                name = f"/{node}.{parameter.name}"
                if name in self.view.settable:
                    changed.append(Parameter(name, value=parameter_value_to_python(parameter.value)))
            if changed:
                self.server.publish_parameter_values(changed)

        def _ready(self, node: str) -> bool:
            client = self.param_clients[node]
            return client.services_are_ready() or client.wait_for_services(timeout_sec=1.0)

        def get_values(self, names: Sequence[str]) -> dict[str, Any]:
            """Current values of allowed ``names`` from their nodes (nodes that do not answer
            within the timeout are left out)."""
            by_node: dict[str, list[Settable]] = {}
            for name in names:
                entry = self.view.settable[name]
                by_node.setdefault(entry.node, []).append(entry)
            futures = {}
            for node, entries in by_node.items():
                if self.param_clients[node].services_are_ready():
                    futures[node] = self.param_clients[node].get_parameters([e.parameter for e in entries])
            values: dict[str, Any] = {}
            for node, future in futures.items():
                if not wait(future, PARAMETER_TIMEOUT_S) or future.result() is None:
                    continue
                for entry, value in zip(by_node[node], future.result().values, strict=False):
                    python_value = parameter_value_to_python(value)
                    if python_value is not None:
                        values[entry.name] = python_value
            return values

        def set_value(self, name: str, value: Any) -> SetOutcome:
            """Check ``name = value`` against the allow-list and set it on its node."""
            self.counts["sets"] += 1
            checked = self.view.check(name, value)
            if isinstance(checked, str):
                outcome = SetOutcome(name, None, self.view.refusal(name, value, checked))
            else:
                entry, value = checked
                outcome = self._set_on_node(entry, value)
            if outcome.refusal:
                self.counts["refused"] += 1
                self.get_logger().warning(outcome.refusal)
                self.server.publish_status(outcome.refusal, self._status.Error, id=f"set {name}")
            else:
                self.server.remove_status([f"set {name}"])
            return outcome

        def _set_on_node(self, entry: Settable, value: Any) -> SetOutcome:
            if not self._ready(entry.node):
                reason = f"{entry.node} is not running (no parameter service)"
                return self.view.outcome(entry.name, value, False, reason)
            request = [RosParameter(entry.parameter, value=value)]
            # Sent once, after an empty set has opened the channel (Fast DDS can lose a fresh
            # client's first answer, and a node counts the sets it refuses): call_once.
            client = self.param_clients[entry.node]
            answer = call_once(
                lambda: client.set_parameters(request),
                lambda: client.set_parameters([]),
                (client, "set_parameters"),
                sleep_until,
                PARAMETER_TIMEOUT_S,
            )
            if answer is None:
                reason = f"no answer from {entry.node} in {PARAMETER_TIMEOUT_S:g} s"
                return self.view.outcome(entry.name, value, False, reason)
            result = answer.results[0]
            current = None if result.successful else self.get_values([entry.name]).get(entry.name)
            return self.view.outcome(entry.name, value, result.successful, result.reason, current)

        def close(self) -> None:
            self.gate.stop()
            self.server.stop()

    class _Listener:
        """foxglove-sdk's server callbacks (called on the server's threads)."""

        def __init__(self, bridge: FoxgloveBridge) -> None:
            self.bridge = bridge

        def on_subscribe(self, client, channel) -> None:
            self.bridge.counts["subscriptions"] += 1

        def on_unsubscribe(self, client, channel) -> None:
            self.bridge.counts["subscriptions"] -= 1

        def on_get_parameters(self, client, param_names, request_id=None):
            values = self.bridge.get_values(self.bridge.view.names_for(param_names))
            return [Parameter(name, value=value) for name, value in values.items()]

        def on_set_parameters(self, client, parameters, request_id=None):
            answers = []
            for parameter in parameters:
                outcome = self.bridge.set_value(parameter.name, parameter.get_value())
                if outcome.value is not None:
                    answers.append(Parameter(outcome.name, value=outcome.value))
            return answers

        def on_parameters_subscribe(self, param_names) -> None:
            return None

        def on_parameters_unsubscribe(self, param_names) -> None:
            return None

    return FoxgloveBridge


def _message_class(type_name: str):
    """The message class of one of the streamed types."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped

    return {SIGNAL_TYPE: Vector3Stamped, DIAGNOSTICS_TYPE: DiagnosticArray}[type_name]


def main(args: Sequence[str] | None = None) -> int:
    from acld_ros.spin import run_node

    # The loop's nodes go first on a busy machine: the live view's own process runs at a lower
    # priority (in a container it shares the loop's).
    os.nice(NICENESS)
    return run_node(_make_node_class(), list(args) if args is not None else None)


if __name__ == "__main__":
    sys.exit(main())
