"""The fallback ``ros2`` graph verbs as a user types them: node, topic, service, param and
interface, with ros2cli's options and output forms."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
import yaml
from support import wait_for

ROS2 = shutil.which("ros2")
pytestmark = pytest.mark.skipif(ROS2 is None, reason="run through `make test` (source ./activate first)")


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ROS2, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL, check=False
    )


# A node with what the verbs look at: a diagnostics publisher (a list of messages, a byte
# field, strings that YAML must quote), a subscriber, a Trigger service and parameters.
GRAPH_NODE = """
import sys
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from std_srvs.srv import Trigger

rclpy.init()
node = rclpy.create_node(sys.argv[1], namespace=sys.argv[2])
node.declare_parameter(
    "gain",
    1.0,
    ParameterDescriptor(
        description="loop gain, V/m",
        floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)],
    ),
)
node.declare_parameter("label", "a", ParameterDescriptor(dynamic_typing=True))
node.declare_parameter("weights", [1.0, 2.0])
def check(params):
    for p in params:
        if p.name == "gain" and not 0.0 <= p.value <= 10.0:
            return SetParametersResult(successful=False, reason=f"gain = {p.value} is outside [0, 10]")
    return SetParametersResult(successful=True)
node.add_on_set_parameters_callback(check)
diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
def publish():
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="acld: beam", message="", hardware_id="yes")
    status.values = [KeyValue(key="rate_hz", value="199.9"), KeyValue(key="mode", value="on: off")]
    message = DiagnosticArray(status=[status])
    message.header.stamp = node.get_clock().now().to_msg()
    diagnostics.publish(message)
node.create_timer(0.1, publish)
received = []
def on_speaker(message):
    received.append(message)
    print(f"speaker z={message.vector.z} frame={message.header.frame_id}", flush=True)
node.create_subscription(Vector3Stamped, "/acld/speaker", on_speaker, 10)
def identify(request, response):
    return Trigger.Response(success=True, message="done: 3 modes")
node.create_service(Trigger, "identify", identify)
print("up", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


@pytest.fixture
def graph_nodes(launch, tmp_path):
    """Two nodes of the script above: /acld_probe_a and /lab/acld_probe_b."""
    script = tmp_path / "graph_node.py"
    script.write_text(GRAPH_NODE)
    nodes = [
        launch([sys.executable, str(script), "acld_probe_a", "/"], name="a"),
        launch([sys.executable, str(script), "acld_probe_b", "/lab"], name="b"),
    ]
    for node in nodes:
        assert wait_for(lambda n=node: "up" in n.output(), 30.0), node.output()
    return nodes


@pytest.mark.ros
def test_node_list_sees_every_node_and_node_info_its_endpoints(graph_nodes):
    # Each `ros2 node list` is a fresh participant that must find both nodes on its own.
    assert ros2("node", "list").stdout.split() == ["/acld_probe_a", "/lab/acld_probe_b"]
    assert ros2("node", "list", "-c").stdout.strip() == "2"
    info = ros2("node", "info", "/lab/acld_probe_b")
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert lines[0] == "/lab/acld_probe_b"
    assert lines[1] == "  Subscribers:" and "    /acld/speaker: geometry_msgs/msg/Vector3Stamped" in lines
    assert "    /diagnostics: diagnostic_msgs/msg/DiagnosticArray" in lines
    assert "    /lab/identify: std_srvs/srv/Trigger" in lines
    assert [line for line in lines if not line.startswith("    ")] == [
        "/lab/acld_probe_b",
        "  Subscribers:",
        "  Publishers:",
        "  Service Servers:",
        "  Service Clients:",
        "  Action Servers:",
        "  Action Clients:",
    ]
    missing = ros2("node", "info", "/no_such_node", "--timeout", "1")
    assert missing.returncode == 1 and missing.stderr.strip() == "Unable to find node '/no_such_node'"


@pytest.mark.ros
def test_topic_echo_once_prints_yaml_that_parses(graph_nodes):
    echoed = ros2("topic", "echo", "/diagnostics", "--once")
    assert echoed.returncode == 0, echoed.stderr
    assert echoed.stdout.endswith("---\n")
    documents = [d for d in yaml.safe_load_all(echoed.stdout) if d is not None]
    assert len(documents) == 1
    status = documents[0]["status"][0]
    assert status["level"] == "\x01" and status["name"] == "acld: beam" and status["message"] == ""
    assert status["values"] == [{"key": "rate_hz", "value": "199.9"}, {"key": "mode", "value": "on: off"}]
    assert list(documents[0]) == ["header", "status"]  # field order, not sorted
    csv = ros2("topic", "echo", "/diagnostics", "--once", "--csv").stdout.splitlines()
    assert csv[0].endswith(",,b'\\x01',acld: beam,,yes,rate_hz,199.9,mode,on: off"), csv
    header = ros2("topic", "echo", "/diagnostics", "--once", "--field", "header").stdout
    assert list(next(yaml.safe_load_all(header))) == ["stamp", "frame_id"]
    name = ros2("topic", "echo", "/diagnostics", "--once", "--field", "header.frame_id").stdout
    assert name == "\n---\n"  # a field that is not a message is printed as it is


@pytest.mark.ros
def test_topic_type_info_and_pub(graph_nodes):
    assert ros2("topic", "type", "/diagnostics").stdout == "diagnostic_msgs/msg/DiagnosticArray\n"
    info = ros2("topic", "info", "/acld/speaker").stdout.splitlines()
    assert info == ["Type: geometry_msgs/msg/Vector3Stamped", "Publisher count: 0", "Subscription count: 2"]
    published = ros2(
        "topic", "pub", "--once", "/acld/speaker", "geometry_msgs/msg/Vector3Stamped",
        "{header: {frame_id: tip}, vector: {z: 2}}", "-w", "2",
    )  # fmt: skip
    assert published.returncode == 0, published.stderr
    assert "publisher: beginning loop" in published.stdout
    for node in graph_nodes:
        assert wait_for(lambda n=node: "speaker z=2.0 frame=tip" in n.output(), 20.0), node.output()
    bad = ros2(
        "topic", "pub", "--once", "/acld/speaker", "geometry_msgs/msg/Vector3Stamped", "{vector: {w: 1}}"
    )
    assert bad.returncode == 1 and "has no field 'w'" in bad.stderr


@pytest.mark.ros
def test_service_list_type_and_call(graph_nodes):
    services = ros2("service", "list").stdout.split()
    assert "/identify" in services and "/lab/identify" in services
    assert "/acld_probe_a/get_parameters" in services
    assert ros2("service", "type", "/lab/identify").stdout == "std_srvs/srv/Trigger\n"
    called = ros2("service", "call", "/lab/identify", "std_srvs/srv/Trigger")
    assert called.returncode == 0, called.stderr
    assert "response:\nstd_srvs.srv.Trigger_Response(success=True, message='done: 3 modes')" in called.stdout


@pytest.mark.ros
def test_param_verbs_follow_rclpy(graph_nodes, tmp_path):
    node = "/acld_probe_a"
    refused = ros2("param", "set", node, "gain", "25.0")
    assert refused.returncode == 1
    # rclpy checks the descriptor's range before the node's callback; its reason is printed.
    assert refused.stderr.startswith("Setting parameter failed: ") and "25.0" in refused.stderr
    assert ros2("param", "set", node, "gain", "2.5").stdout.strip() == "Set parameter successful"
    assert ros2("param", "get", node, "gain").stdout.strip() == "Double value is: 2.5"
    # Values are read by rclpy's own rules: '[1, 2.5]' is a string (mixed list), '[]' a bool array.
    from rclpy.parameter import get_parameter_value

    assert get_parameter_value("[1, 2.5]").type == 4
    assert ros2("param", "set", node, "label", "[1, 2.5]").returncode == 0
    assert ros2("param", "get", node, "label").stdout.strip() == "String value is: [1, 2.5]"
    assert ros2("param", "set", node, "weights", "[3.0, 4.5]").returncode == 0
    assert ros2("param", "get", node, "weights").stdout.strip() == "Double values are: [3.0, 4.5]"
    listed = ros2("param", "list", node, "--param-type").stdout.splitlines()
    assert "  gain (type: double)" in listed and "  weights (type: double array)" in listed
    described = ros2("param", "describe", node, "gain").stdout.splitlines()
    assert described == [
        "Parameter name: gain",
        "  Type: double",
        "  Description: loop gain, V/m",
        "  Constraints:",
        "    Min value: 0.0",
        "    Max value: 10.0",
    ]
    dumped = yaml.safe_load(ros2("param", "dump", node).stdout)
    assert dumped[node]["ros__parameters"]["gain"] == 2.5
    assert dumped[node]["ros__parameters"]["weights"] == [3.0, 4.5]
    presets = tmp_path / "presets.yaml"
    presets.write_text(
        yaml.safe_dump({node: {"ros__parameters": {"gain": 7.0}}, "/**": {"ros__parameters": {"label": "b"}}})
    )
    loaded = ros2("param", "load", node, str(presets))
    assert loaded.returncode == 0, loaded.stderr
    assert set(loaded.stdout.splitlines()) == {
        "Set parameter gain successful",
        "Set parameter label successful",
    }
    assert ros2("param", "get", node, "gain", "--hide-type").stdout.strip() == "7.0"
    assert (
        ros2("param", "get", "/acld_no_such_node", "gain", "--timeout", "1").stderr.strip()
        == "Node not found"
    )


def test_interface_show_expands_nested_types_as_ros2cli():
    shown = ros2("interface", "show", "std_srvs/srv/Trigger").stdout
    assert shown == (
        "---\n"
        "bool success   # indicate successful run of triggered service\n"
        "string message # informational, e.g. for error messages\n"
    )
    nested = ros2("interface", "show", "geometry_msgs/msg/Vector3Stamped", "--no-comments").stdout
    assert nested.splitlines() == [
        "std_msgs/Header header",
        "\tbuiltin_interfaces/Time stamp",
        "\t\tint32 sec",
        "\t\tuint32 nanosec",
        "\tstring frame_id",
        "Vector3 vector",
        "\tfloat64 x",
        "\tfloat64 y",
        "\tfloat64 z",
    ]
    assert "    std_srvs/srv/Trigger" in ros2("interface", "list", "-s").stdout.splitlines()
    missing = ros2("interface", "show", "std_srvs/srv/Nope")
    assert missing.returncode == 1 and "Could not find the interface" in missing.stderr


def test_unknown_options_are_refused_by_argparse():
    result = ros2("topic", "echo", "/diagnostics", "--bogus")
    assert result.returncode == 2
    assert result.stderr.splitlines()[-1] == "ros2: error: unrecognized arguments: --bogus"
    assert os.path.basename(ROS2) == "ros2"
