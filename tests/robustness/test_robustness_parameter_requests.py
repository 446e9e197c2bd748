"""Malformed requests on the parameter services of running nodes: each node lives and answers.

What a hostile neighbour typed: ``ros2 service call /NODE/set_parameters
rcl_interfaces/srv/SetParameters "{parameters: [{name: NAME, value: {type: 200}}]}"``, which
ended every node with rclpy 7.1's ``ValueError: 200 is not a valid Parameter.Type``, then a
seeded flood of invalid type codes from the probe. After it the beam, the controller, the
recorder and the Foxglove bridge still run: the controller still answers every tip sample,
the parameters are unchanged, /diagnostics counts what each node refused, and the recorder's
bag holds every tip sample of the attack and after it.
"""

from __future__ import annotations

import random
import shutil
import subprocess
import time

import pytest
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from robustness_graph import TIP, VOLTAGE, Timed, diagnostics_collector, start, wait_status

from acld_ros.topics import stamp_to_ns

pytestmark = pytest.mark.ros

ROS2 = shutil.which("ros2") or "ros2"
#: The request of the report, for a parameter each node declares.
TARGETS = {"acld_beam": "temperature_c", "acld_controller": "controller", "acld_foxglove": "port"}
FLOOD = 200


def call_with_type_200(node: str, name: str) -> subprocess.CompletedProcess:
    request = f"{{parameters: [{{name: {name}, value: {{type: 200}}}}]}}"
    return subprocess.run(
        [ROS2, "service", "call", f"/{node}/set_parameters", "rcl_interfaces/srv/SetParameters", request],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
        check=False,
    )


def test_a_type_code_outside_parameter_type_is_refused_and_every_node_lives(launch, ros, tmp_path):
    import acld_bag as bag

    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    tips = Timed(ros, Vector3Stamped, TIP)
    diagnostics = diagnostics_collector(ros)
    output = tmp_path / "kept"
    nodes = {
        "acld_beam": start(launch, "beam", watchdog_timeout_s=1.0),
        "acld_controller": start(launch, "pd"),
        "acld_recorder": start(launch, "record", output=str(output)),
    }
    nodes["acld_foxglove"] = launch(
        ["ros2", "run", "acld_bringup", "foxglove", "--ros-args", "-p", "port:=0"], name="foxglove"
    )
    assert ros.spin_until(lambda: len(volts) >= 20, 60.0), launch.logs()
    wanted = {f"/{node}/set_parameters" for node in (*TARGETS, "acld_recorder")}

    def services() -> set[str]:
        return {name for name, _ in ros.node.get_service_names_and_types()}

    assert ros.spin_until(lambda: wanted <= services(), 30.0), (wanted - services(), launch.logs())

    # The command of the report, as typed, on each node.
    attacked_at = time.monotonic()
    for node, name in {**TARGETS, "acld_recorder": "output"}.items():
        answered = call_with_type_200(node, name)
        assert answered.returncode == 0, answered.stderr
        assert "successful=False" in answered.stdout, answered.stdout
        assert f"'{name}': type code 200 is not a ParameterType" in answered.stdout, answered.stdout

    # A seeded flood of invalid type codes on the controller, from the probe.
    rng = random.Random(27)
    client = ros.node.create_client(SetParameters, "/acld_controller/set_parameters")
    for _ in range(FLOOD):
        code = rng.randrange(10, 256)
        bad = Parameter(name="controller", value=ParameterValue(type=code))
        request = SetParameters.Request(parameters=[bad])
        client.call_async(request)
    before = len(volts)
    get = ros.node.create_client(GetParameters, "/acld_controller/get_parameters")
    answer = ros.call(get, GetParameters.Request(names=["controller"]), timeout_s=30.0)
    assert answer is not None and answer.values[0].string_value == "pd"
    assert ros.spin_until(lambda: len(volts) >= before + 100, 30.0), "the controller stopped answering"

    for node, process in nodes.items():
        assert process.alive(), f"{node} ended:\n{process.output()}"
    counted = {
        node: wait_status(
            ros, diagnostics, node, lambda s: int(s[2].get("parameter_sets_malformed", 0)) >= 1, 15.0
        )
        for node in TARGETS
    }
    for node, status in counted.items():
        assert status is not None, (node, launch.logs())
        assert int(status[2]["parameter_sets_refused"]) >= int(status[2]["parameter_sets_malformed"])
    assert wait_status(
        ros,
        diagnostics,
        "acld_controller",
        lambda s: int(s[2]["parameter_sets_malformed"]) == 1 + FLOOD,
        15.0,
    ), diagnostics[-1:]

    # The recorder kept every tip sample of the attack and after it (the beam stops first).
    nodes["acld_beam"].stop()
    ros.spin_for(1.0)
    assert nodes["acld_recorder"].stop() == 0, launch.logs()
    messages, info = bag.read_messages(output, [TIP])
    assert info.finalized, bag.format_info(info)
    recorded = {m.publish_time_ns for m in messages}
    seen = {stamp_to_ns(m.header.stamp) for when, m in tips.items if when >= attacked_at}
    assert len(seen) > 100 and seen <= recorded, sorted(seen - recorded)[:5]
