"""The Foxglove live view: the bridge's allow-list, CDR decoding, spectrum and layout in-process;
then the real bridge through a WebSocket client (subscribe, decode samples, set a parameter,
get a refusal with its reason)."""

from __future__ import annotations

import itertools
import json
import math
import re
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from support import wait_for

from acld_bringup import foxglove_bridge as fb
from acld_bringup import graph, graph_plan
from acld_core.aligned_signals import decode_vector3_stamped
from acld_core.contract import DIAGNOSTICS_TOPIC, FOXGLOVE_NODE, SIGNAL_TYPE, TIP_TOPIC

LAYOUT = Path(fb.__file__).resolve().parents[1] / "config" / "foxglove-layout.json"


# --------------------------------------------------------------------------------------------
# The plain part


def test_the_allow_list_takes_the_named_parameters_with_their_types_and_refuses_the_rest():
    view = fb.LiveView()
    entry, value = view.check("/acld_beam.temperature_c", 30)
    assert entry.node == "acld_beam" and entry.parameter == "temperature_c"
    assert value == 30.0 and isinstance(value, float)  # Foxglove sends 30.0 as 30
    assert view.check("/acld_controller.controller", "lqr")[1] == "lqr"  # choices are the node's
    assert "cannot be set from Foxglove" in view.check("/acld_beam.clock", "lockstep")
    assert "cannot be set from Foxglove" in view.check("/acld_controller.use_sim_time", True)
    assert "takes a number in V/m, got bool True" in view.check("/acld_controller.kp", True)
    assert "takes a number in N" in view.check("/acld_speaker.amplitude_n", "0.1")
    assert "must be finite" in view.check("/acld_speaker.frequency_hz", math.nan)
    assert "takes a string (one of hinf, pd, off), got int 3" in view.check("/acld_controller.controller", 3)
    assert view.names_for([]) == [entry.name for entry in fb.SETTABLE]
    assert view.names_for(["/acld_speaker.signal", "/nope.x"]) == ["/acld_speaker.signal"]
    assert view.nodes() == ["acld_controller", "acld_beam", "acld_speaker"]


def test_parameter_writes_are_refused_with_the_way_to_allow_them_when_off():
    view = fb.LiveView(writes_allowed=False)
    refusal = view.check("/acld_controller.controller", "off")
    assert refusal == (
        "parameter writes from Foxglove are off: start the bridge with -p allow_parameter_writes:=true "
        "to allow them"
    )
    assert "cannot be set from Foxglove" in view.check("/acld_beam.clock", "lockstep")  # listed first
    spec = {p.name: p for p in fb.BRIDGE_PARAMETERS}
    assert spec["allow_parameter_writes"].default is False and spec["token"].default == ""
    assert spec["allowed_origins"].default == ("",)


def test_a_nodes_answer_becomes_the_value_shown_and_one_refusal_line():
    view = fb.LiveView()
    done = view.outcome("/acld_controller.controller", "pd", True, "")
    assert done == fb.SetOutcome("/acld_controller.controller", "pd", None)
    refused = view.outcome(
        "/acld_controller.controller", "lqr", False, "controller must be one of ...", "hinf"
    )
    assert refused.value == "hinf"  # the panel goes back to what the node has
    assert refused.refusal == "/acld_controller.controller = 'lqr' refused: controller must be one of ..."
    assert "\n" not in refused.refusal


@pytest.mark.parametrize("frame_id", ["", "a", "beam", "laser_0", "x" * 13])
def test_the_cdr_decoder_reads_what_rclpy_serializes(frame_id):
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_797_000_000, 123_456_789
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = 1.5, -2.25, 3.0e-5
    data = serialize_message(msg)
    assert decode_vector3_stamped(data) == (1_797_000_000_123_456_789, 1.5, -2.25, 3.0e-5)
    with pytest.raises(ValueError, match="truncated"):
        decode_vector3_stamped(data[:-4])
    with pytest.raises(ValueError, match="encapsulation"):
        decode_vector3_stamped(b"\x00\x0a\x00\x00" + data[4:])


def test_the_spectrum_shows_a_sine_at_its_frequency_and_amplitude():
    view = fb.LiveView()
    assert view.spectrum() is None
    rate, amplitude, frequency = 200.0, 1.0e-3, 7.0
    for k in range(fb.SPECTRUM_SAMPLES + 100):
        stamp = int(k * 1e9 / rate)
        view.add_tip(stamp, 2.0e-4 + amplitude * math.sin(2 * math.pi * frequency * k / rate))
    spectrum = view.spectrum()
    assert spectrum["samples"] == fb.SPECTRUM_SAMPLES
    assert spectrum["sample_rate_hz"] == pytest.approx(rate)
    peak = int(np.argmax(spectrum["amplitude_m"]))
    assert spectrum["frequency_hz"][peak] == pytest.approx(frequency, abs=rate / fb.SPECTRUM_SAMPLES)
    assert spectrum["amplitude_m"][peak] == pytest.approx(amplitude, rel=0.1)
    assert spectrum["frequency_hz"][-1] == pytest.approx(rate / 2)
    assert spectrum["amplitude_m"][0] < 0.1 * 2.0e-4  # the 0.2 mm offset is removed
    json.dumps(spectrum, allow_nan=False)  # what the channel sends


def test_the_shipped_layout_is_the_one_the_bridge_describes_and_shows_its_topics():
    text = LAYOUT.read_text(encoding="utf-8")
    assert text == fb.layout_json(), (
        "regenerate config/foxglove-layout.json from foxglove_bridge.layout_json()"
    )
    panels = []

    def walk(node):
        if node.get("type") == "panel":
            panels.append(node)
        for item in node.get("items", []):
            walk(item["content"])

    walk(json.loads(text)["content"])
    kinds = [panel["panelType"] for panel in panels]
    assert kinds.count("Plot") == 3 and "Parameters" in kinds
    assert "DiagnosticsSummary" in kinds and "DiagnosticsDetail" in kinds
    paths = re.findall(r'"(/[a-z_/]+)\.', text)
    known = {topic.topic for topic in fb.STREAMED} | {fb.SPECTRUM_TOPIC}
    assert paths and set(paths) <= known
    assert {TIP_TOPIC, fb.SPECTRUM_TOPIC} <= set(paths)
    assert all(
        panel["config"]["topicToRender"] == DIAGNOSTICS_TOPIC
        for panel in panels
        if "Diag" in panel["panelType"]
    )


def test_graph_foxglove_adds_the_bridge_as_a_child_with_its_port(tmp_path):
    options = graph_plan.SessionOptions(bag=tmp_path / "s", foxglove_port=9000)
    assert options.roles[-2:] == ("foxglove", "beam")
    document = graph_plan.session_parameters(options)
    assert document["acld_foxglove"]["ros__parameters"] == {"port": 9000}  # wall timers, no sim time
    assert graph_plan.child_command("foxglove", tmp_path / "p.yaml")[:4] == [
        "ros2",
        "run",
        "acld_bringup",
        "foxglove",
    ]
    assert graph_plan.stop_sequence(list(options.roles))[0] == "foxglove"
    assert "foxglove" not in graph_plan.SessionOptions(bag=tmp_path / "t").roles
    args = graph.build_parser().parse_args(["--foxglove"])
    assert args.foxglove == 8765
    assert graph.build_parser().parse_args(["--foxglove", "9001"]).foxglove == 9001
    with pytest.raises(graph.GraphError, match="TCP port"):
        graph_plan.SessionOptions(bag=tmp_path / "u", foxglove_port=70000)


# --------------------------------------------------------------------------------------------
# The real bridge, through a WebSocket client

PORT_LINE = re.compile(r"ws://127\.0\.0\.1:(\d+)")


def _start_bridge(launch, *ros_args: str):
    process = launch(
        ["ros2", "run", "acld_bringup", "foxglove", "--ros-args", "-p", "port:=0", *ros_args], name="foxglove"
    )
    found = wait_for(lambda: PORT_LINE.search(process.output()) or not process.alive(), 60)
    assert found and process.alive(), process.output()
    return process, int(PORT_LINE.search(process.output()).group(1))


class Client:
    """A Foxglove WebSocket client: JSON control messages and binary message data."""

    def __init__(self, port: int):
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10)
        self.channels: dict[str, dict] = {}
        self.messages: list[dict] = []  # every JSON message, in order

    def receive_until(self, predicate, timeout_s: float):
        """Receive until ``predicate(message)`` holds (JSON as dict, binary as bytes) and return
        that message; None when ``timeout_s`` passes first."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                raw = self.ws.recv(timeout=remaining)
            except TimeoutError:
                return None
            message = raw if isinstance(raw, bytes) else json.loads(raw)
            if isinstance(message, dict):
                self.messages.append(message)
                if message.get("op") == "advertise":
                    self.channels.update({channel["topic"]: channel for channel in message["channels"]})
            if predicate(message):
                return message
        return None

    def send(self, **message) -> None:
        self.ws.send(json.dumps(message))

    def close(self) -> None:
        self.ws.close()


def _op(name, **fields):
    return (
        lambda m: isinstance(m, dict)
        and m.get("op") == name
        and all(m.get(k) == v for k, v in fields.items())
    )


def _parameter(message, name):
    return next((p["value"] for p in message["parameters"] if p["name"] == name), None)


@pytest.mark.ros
def test_a_websocket_client_receives_decoded_samples_sets_the_controller_and_gets_a_refusal(launch, ros):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from acld_bag import message_definition

    launch(["ros2", "run", "acld_plant", "beam", "--ros-args", "-p", "clock:=realtime"], name="beam")
    launch(["ros2", "run", "acld_controller", "hinf"], name="controller")
    bridge, port = _start_bridge(launch, "-p", "allow_parameter_writes:=true")
    client = Client(port)
    try:
        # Every streamed topic is advertised with the recorder's ros2msg schema, as raw CDR.
        expected = {topic.topic for topic in fb.STREAMED} | {fb.SPECTRUM_TOPIC}
        assert client.receive_until(lambda _: expected <= set(client.channels), 10), client.channels
        for streamed in fb.STREAMED:
            channel = client.channels[streamed.topic]
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
            assert channel["schemaName"] == streamed.type_name
            assert channel["schema"] == message_definition(streamed.type_name)
        tip = client.channels[TIP_TOPIC]
        assert tip["schemaName"] == SIGNAL_TYPE
        decode = DecoderFactory().decoder_for(
            "cdr", Schema(id=1, name=tip["schemaName"], encoding="ros2msg", data=tip["schema"].encode())
        )

        def tip_readers():
            return {info.node_name for info in ros.node.get_subscriptions_info_by_topic(TIP_TOPIC)}

        # No viewer on the tip channel: the bridge is no reader of the tip topic.
        assert wait_for(lambda: "acld_controller" in tip_readers(), 60), tip_readers()
        assert FOXGLOVE_NODE not in tip_readers()
        client.send(op="subscribe", subscriptions=[{"id": 1, "channelId": tip["id"]}])
        samples = []

        def tip_sample(message):
            if (
                isinstance(message, bytes)
                and message[0] == 1
                and struct.unpack_from("<I", message, 1)[0] == 1
            ):
                samples.append(decode(message[13:]))
            return len(samples) >= 50

        assert client.receive_until(tip_sample, 60), f"{len(samples)} tip samples\n{bridge.output()}"
        stamps = [s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in samples]
        assert stamps[0] > 0 and all(b > a for a, b in itertools.pairwise(stamps))
        assert all(math.isfinite(s.vector.z) and abs(s.vector.z) < 0.01 for s in samples)  # m

        # The controller's parameters as the Parameters panel reads them (the design may take a
        # while at start: the node answers once it is up).
        name = "/acld_controller.controller"
        client.send(op="subscribeParameterUpdates", parameterNames=[name])

        def read_controller():
            client.send(op="getParameters", parameterNames=[name], id="get")
            reply = client.receive_until(_op("parameterValues", id="get"), 10)
            return reply and _parameter(reply, name)

        assert wait_for(read_controller, 90, interval_s=0.5) == "hinf", bridge.output()

        # A set the node takes: the reply carries the new value and the node has it.
        client.send(op="setParameters", parameters=[{"name": name, "value": "pd"}], id="set-pd")
        reply = client.receive_until(_op("parameterValues", id="set-pd"), 15)
        assert reply and _parameter(reply, name) == "pd", client.messages
        assert read_controller() == "pd"

        # A value the node refuses: its reason comes back as an error status, the value stays.
        client.send(op="setParameters", parameters=[{"name": name, "value": "lqr"}], id="set-lqr")
        status = client.receive_until(_op("status", level=2), 15)
        assert status, client.messages
        assert status["message"].startswith(f"{name} = 'lqr' refused: ")
        assert "controller must be one of hinf, pd, off" in status["message"]  # the node's reason
        reply = client.receive_until(_op("parameterValues", id="set-lqr"), 15)
        assert reply and _parameter(reply, name) == "pd"

        # A parameter outside the allow-list never reaches a node.
        client.send(
            op="setParameters", parameters=[{"name": "/acld_beam.clock", "value": "lockstep"}], id="x"
        )
        status = client.receive_until(_op("status", level=2), 15)
        assert status and "/acld_beam.clock cannot be set from Foxglove" in status["message"]
        assert bridge.alive()
    finally:
        client.close()


@pytest.mark.ros
def test_a_browser_page_is_refused_and_an_older_viewer_watches_but_cannot_set(launch, ros):
    """What a page open in the lab's browser did (Origin: http://evil.example.com), and a viewer
    that speaks only foxglove.websocket.v1, against the bridge as it starts by default."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    launch(["ros2", "run", "acld_controller", "pd"], name="controller")
    bridge, port = _start_bridge(launch)
    with pytest.raises(InvalidStatus) as refused:
        connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=["foxglove.sdk.v1"],
            origin="http://evil.example.com",
            open_timeout=10,
        )
    assert refused.value.response.status_code == 403
    assert b"origin 'http://evil.example.com' is not allowed" in refused.value.response.body

    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"], open_timeout=10)
    try:
        assert ws.subprotocol == "foxglove.websocket.v1"
        info = json.loads(ws.recv(timeout=10))
        assert info["op"] == "serverInfo" and info["name"] == "ACLD testbed"
        name = "/acld_controller.controller"
        ws.send(
            json.dumps({"op": "setParameters", "parameters": [{"name": name, "value": "off"}], "id": "s"})
        )
        deadline = time.monotonic() + 20
        status = None
        while status is None and time.monotonic() < deadline:
            message = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(message, str) and json.loads(message).get("op") == "status":
                status = json.loads(message)
        assert status and "parameter writes from Foxglove are off" in status["message"], status
    finally:
        ws.close()
    from rcl_interfaces.srv import GetParameters

    get = ros.node.create_client(GetParameters, "/acld_controller/get_parameters")
    answer = ros.call(get, GetParameters.Request(names=["controller"]), timeout_s=30.0)
    assert answer is not None and answer.values[0].string_value == "pd"  # unchanged
    assert bridge.alive()


@pytest.mark.ros
def test_a_busy_port_is_refused_in_one_line(launch):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        process = launch(
            ["ros2", "run", "acld_bringup", "foxglove", "--ros-args", "-p", f"port:={port}"], name="foxglove"
        )
        assert process.wait(60) == 2, process.output()
    lines = [line for line in process.output().splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and f"cannot start the Foxglove server on 127.0.0.1:{port}" in lines[0]
    assert "Traceback" not in process.output()


@pytest.mark.ros
def test_a_port_outside_its_range_is_refused_in_one_line(launch):
    """The port is declared from the bridge's ParameterSpec table: a start value outside 0 to
    65535 stops the node with one line, like every node's out-of-range start value."""
    from acld_bringup.foxglove_bridge import BRIDGE_PARAMETERS

    port = BRIDGE_PARAMETERS[0]
    assert (port.name, port.default, port.range_text, port.runtime) == ("port", 8765, "0 to 65535", False)
    process = launch(
        ["ros2", "run", "acld_bringup", "foxglove", "--ros-args", "-p", "port:=70000"], name="foxglove"
    )
    assert process.wait(60) == 2, process.output()
    lines = [line for line in process.output().splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and lines[0].startswith("error: acld_foxglove: ") and "port" in lines[0], lines
    assert "Traceback" not in process.output()


@pytest.mark.ros
@pytest.mark.parametrize("arrangement", ["--process-per-node", "composed"])
def test_graph_foxglove_runs_the_live_view_as_a_child_and_stops_it_first(launch, tmp_path, arrangement):
    """The live view of a session: its own child stopped first (one process per node), or a
    node of the session's container."""
    import signal

    composed = arrangement == "composed"
    command = [
        "ros2", "run", "acld_bringup", "graph", "--clock", "realtime", "--controller", "pd",
        "--signal", "white", "--duration", "600", "--bag", str(tmp_path / "session"), "--foxglove", "0",
        *(() if composed else (arrangement,)),
    ]  # fmt: skip
    session = launch(command, name="graph")
    log = tmp_path / "session.logs" / ("compose.log" if composed else "foxglove.log")

    def port():
        found = PORT_LINE.search(log.read_text(errors="replace")) if log.exists() else None
        return found and int(found.group(1))

    assert wait_for(lambda: port() or not session.alive(), 90) and session.alive(), session.output()
    client = Client(port())
    try:
        assert client.receive_until(lambda _: TIP_TOPIC in client.channels, 10), client.messages
        channel = client.channels[TIP_TOPIC]["id"]
        client.send(op="subscribe", subscriptions=[{"id": 5, "channelId": channel}])
        sample = client.receive_until(lambda m: isinstance(m, bytes) and m[0] == 1, 60)
        assert sample and struct.unpack_from("<I", sample, 1) == (5,)
        assert math.isfinite(decode_vector3_stamped(sample[13:])[3])
    finally:
        client.close()
    session.signal(signal.SIGINT)
    assert session.wait(60) == 0, session.output()
    out = session.output()
    if composed:
        assert "stopped compose (exit code 0)" in out
        return
    assert "stopped foxglove (exit code 0)" in out
    assert out.index("stopped foxglove") < out.index("stopped controller") < out.index("stopped recorder")
