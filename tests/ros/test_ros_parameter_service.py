"""A node's parameter services answer every request (acld_ros.parameter_service).

In-process: one rclpy node with the testbed's guard, its services' callbacks called with the
requests a hostile neighbour sends (a type code outside ParameterType, seeded random ones,
undeclared names, oversized requests), and one real call through DDS and the testbed's
executor, so the wrapped callback is the one the executor runs.
"""

from __future__ import annotations

import random

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import (  # noqa: E402
    DescribeParameters,
    GetParameters,
    SetParameters,
    SetParametersAtomically,
)

from acld_ros.parameter_service import (  # noqa: E402
    MAX_PARAMETERS_PER_REQUEST,
    VALID_TYPE_CODES,
    malformed_reason,
    refusal_counts,
)
from acld_ros.parameters import guard_parameter_sets  # noqa: E402
from acld_ros.spin import make_executor  # noqa: E402


@pytest.fixture
def node():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    made = rclpy.node.Node("hardened_probe", context=context)
    made.declare_parameter("controller", "hinf")
    made.declare_parameter("gain", 1.0)
    guard_parameter_sets(made)
    try:
        yield made
    finally:
        made.destroy_node()
        rclpy.shutdown(context=context)


def service(node, name):
    (found,) = [s for s in node.services if s.srv_name.endswith("/" + name)]
    return found


def param(name, code, **fields):
    return ParameterMsg(name=name, value=ParameterValue(type=code, **fields))


def set_one(node, *parameters):
    request = SetParameters.Request(parameters=list(parameters))
    return service(node, "set_parameters").callback(request, SetParameters.Response()).results


def test_the_type_code_of_the_report_is_refused_with_its_reason_and_nothing_changes(node):
    (result,) = set_one(node, param("controller", 200))
    assert not result.successful
    assert "type code 200 is not a ParameterType" in result.reason and "'controller'" in result.reason
    assert node.get_parameter("controller").value == "hinf"
    counts = refusal_counts(node)
    assert (counts.malformed, counts.refused, counts.failed_requests) == (1, 1, 0)
    assert counts.as_diagnostics() == {
        "parameter_sets_refused": 1,
        "parameter_sets_malformed": 1,
        "parameter_requests_failed": 0,
    }


def test_good_parameters_beside_a_bad_one_in_one_request_are_each_answered(node):
    results = set_one(
        node,
        param("gain", ParameterType.PARAMETER_DOUBLE, double_value=2.5),
        param("gain", 77),
        param("controller", ParameterType.PARAMETER_STRING, string_value="pd"),
    )
    assert [r.successful for r in results] == [True, False, True]
    assert node.get_parameter("gain").value == 2.5 and node.get_parameter("controller").value == "pd"


def test_an_atomic_set_with_one_malformed_parameter_changes_nothing(node):
    request = SetParametersAtomically.Request(
        parameters=[param("gain", ParameterType.PARAMETER_DOUBLE, double_value=9.0), param("gain", 255)]
    )
    atomic = service(node, "set_parameters_atomically")
    response = atomic.callback(request, SetParametersAtomically.Response())
    assert not response.result.successful and "type code 255" in response.result.reason
    assert node.get_parameter("gain").value == 1.0
    assert refusal_counts(node).refused == 2


def test_an_undeclared_name_is_named_in_the_reason(node):
    (result,) = set_one(node, param("controler", ParameterType.PARAMETER_STRING, string_value="pd"))
    assert not result.successful
    assert result.reason == "parameter 'controler' is not declared by hardened_probe"


def test_an_oversized_request_is_answered_past_its_limit(node):
    one = param("gain", ParameterType.PARAMETER_DOUBLE, double_value=1.0)
    many = [one] * (MAX_PARAMETERS_PER_REQUEST + 3)
    results = set_one(node, *many)
    assert len(results) == len(many)
    assert all(r.successful for r in results[:MAX_PARAMETERS_PER_REQUEST])
    assert [r.successful for r in results[MAX_PARAMETERS_PER_REQUEST:]] == [False] * 3


def test_a_callback_of_the_node_that_raises_is_answered_not_raised(node):
    def broken(_parameters):
        raise ZeroDivisionError("a bug in a node's own check")

    node.add_on_set_parameters_callback(broken)
    (result,) = set_one(node, param("gain", ParameterType.PARAMETER_DOUBLE, double_value=3.0))
    assert not result.successful and "ZeroDivisionError" in result.reason
    assert node.get_parameter("gain").value == 1.0
    assert refusal_counts(node).failed_requests == 1


def test_seeded_random_type_codes_and_fields_never_raise_and_only_valid_codes_pass(node):
    rng = random.Random(20261225)
    declared = sorted(node.list_parameters([], 0).names)
    names = ["controller", "gain", "", "nope", "a.b"]
    for _ in range(400):
        code = rng.randrange(256)
        fields = {
            "bool_value": rng.random() < 0.5,
            "integer_value": rng.randrange(-(2**63), 2**63),
            "double_value": rng.choice([float("nan"), float("inf"), -1e308, 0.0, rng.uniform(-10, 10)]),
            "string_value": rng.choice(["", "pd", "hinf", "\t", "x" * 300]),
            "double_array_value": [rng.random() for _ in range(rng.randrange(4))],
        }
        parameter = param(rng.choice(names), code, **fields)
        (result,) = set_one(node, parameter)
        assert (malformed_reason(parameter) is None) == (code in VALID_TYPE_CODES)
        if code not in VALID_TYPE_CODES:
            assert not result.successful and f"type code {code}" in result.reason
        assert result.successful or result.reason
    assert node.get_parameter("controller").type_ == rclpy.Parameter.Type.STRING
    assert sorted(node.list_parameters([], 0).names) == declared  # none appeared, none vanished


def test_queries_answer_even_when_the_node_cannot(node, monkeypatch):
    def boom(*_args, **_kwargs):
        raise RuntimeError("broken lookup")

    monkeypatch.setattr(node, "describe_parameter", boom)
    response = service(node, "describe_parameters").callback(
        DescribeParameters.Request(names=["gain"]), DescribeParameters.Response()
    )
    assert list(response.descriptors) == []
    assert refusal_counts(node).failed_requests == 1


def test_a_real_call_through_the_executor_reaches_the_guard_and_the_node_lives(node):
    client_node = rclpy.node.Node("hardened_caller", context=node.context)
    executor, _ = make_executor(node.context)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        client = client_node.create_client(SetParameters, "/hardened_probe/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        answers = []
        for request in (
            SetParameters.Request(parameters=[param("controller", 200)]),
            SetParameters.Request(
                parameters=[param("gain", ParameterType.PARAMETER_DOUBLE, double_value=4.0)]
            ),
        ):
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            assert future.done()
            answers.append(future.result().results[0])
        assert not answers[0].successful and "type code 200" in answers[0].reason
        assert answers[1].successful and node.get_parameter("gain").value == 4.0
        get = client_node.create_client(GetParameters, "/hardened_probe/get_parameters")
        future = get.call_async(GetParameters.Request(names=["controller"]))
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().values[0].string_value == "hinf"
    finally:
        executor.shutdown()
        client_node.destroy_node()


def test_a_misspelled_start_parameter_is_named_with_the_nearest_declared_one():
    from acld_ros.parameters import unknown_start_parameters

    context = rclpy.context.Context()
    rclpy.init(context=context, args=["x", "--ros-args", "-p", "controler:=pd", "-p", "gain:=2.0"])
    try:
        made = rclpy.node.Node("spelled", context=context)
        made.declare_parameter("controller", "hinf")
        made.declare_parameter("gain", 1.0)
        assert unknown_start_parameters(made) == [
            "parameter 'controler' given at start is not declared by spelled: ignored "
            "(did you mean 'controller'?)"
        ]
        assert made.get_parameter("gain").value == 2.0 and made.get_parameter("controller").value == "hinf"
        made.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_a_parameter_set_of_an_undeclared_name_says_the_name_through_ros2_param_set(launch):
    """What the new user typed: `ros2 param set` of a name the node does not have."""
    import shutil
    import subprocess

    from support import wait_for

    ros2 = shutil.which("ros2") or "ros2"
    node = launch(
        ["ros2", "run", "acld_plant", "speaker", "--ros-args", "-p", "amplitde_n:=0.1"], name="speaker"
    )
    assert wait_for(lambda: "given at start is not declared" in node.output() or not node.alive(), 60.0)
    assert "parameter 'amplitde_n' given at start is not declared by acld_speaker: ignored (did you mean" in (
        node.output()
    )
    done = subprocess.run(
        [ros2, "param", "set", "/acld_speaker", "amplitde_n", "0.2"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1
    assert "parameter 'amplitde_n' is not declared by acld_speaker" in done.stderr + done.stdout
