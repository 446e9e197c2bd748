"""``ros2 param`` over the standard parameter services (rclpy's AsyncParameterClient and
parameter helpers): list, get, set, dump, load, describe."""

from __future__ import annotations

import argparse
import array
import re
import sys

from acld_ros2cli.command import CommandError, add_timeout_argument
from acld_ros2cli.introspection import NODE_WAIT_S, GraphProbe, absolute_name, wait_for_node

_TYPE_NAMES = {
    0: "not set",
    1: "boolean",
    2: "integer",
    3: "double",
    4: "string",
    5: "byte array",
    6: "boolean array",
    7: "integer array",
    8: "double array",
    9: "string array",
}
_VALUE_LABELS = {
    1: "Boolean value is:",
    2: "Integer value is:",
    3: "Double value is:",
    4: "String value is:",
    5: "Byte values are:",
    6: "Boolean values are:",
    7: "Integer values are:",
    8: "Double values are:",
    9: "String values are:",
}


def parameter_python_value(value):
    """A ParameterValue message as a plain Python value (rclpy's conversion; lists for arrays)."""
    from rclpy.parameter import parameter_value_to_python

    if value.type == 0:
        return None
    plain = parameter_value_to_python(value)
    if isinstance(plain, array.array) or type(plain).__name__ == "ndarray":
        return plain.tolist()
    if isinstance(plain, (list, tuple)):
        return [item.item() if hasattr(item, "item") else item for item in plain]
    return plain


def _parameter_client(graph: GraphProbe, node_name: str, timeout: float):
    from rclpy.parameter_client import AsyncParameterClient

    wait_for_node(graph, node_name, timeout, include_hidden=True)
    client = AsyncParameterClient(graph.node, node_name)
    if not client.wait_for_services(timeout_sec=timeout):
        raise CommandError(f"Wait for service timed out waiting for parameter services for node {node_name}")
    return client


def _result(graph: GraphProbe, send, what: str, timeout: float):
    """The answer to ``send()`` (a parameter client call), sent again while unanswered: the
    parameter services are idempotent, and Fast DDS can lose a fresh client's first answer
    (:mod:`acld_core.retry`)."""
    from acld_ros.services import first_answer

    try:
        answer = first_answer(send, graph.spin_until, timeout)
    except Exception as err:  # what the call's future raised
        raise CommandError(f"Exception while calling {what}: {err!r}") from err
    if answer is None:
        raise CommandError(f"{what} did not answer within {timeout} s")
    return answer


def _set_result(graph: GraphProbe, client, send, what: str, timeout: float):
    """The answer to ``send()``, a parameter set, sent exactly once: the node counts the sets
    it refuses (:func:`acld_ros.services.call_once` opens the channel with an empty set)."""
    from acld_ros.services import call_once

    try:
        answer = call_once(
            send, lambda: client.set_parameters([]), (client, "set_parameters"), graph.spin_until, timeout
        )
    except Exception as err:  # what the call's future raised
        raise CommandError(f"Exception while calling {what}: {err!r}") from err
    if answer is None:
        raise CommandError(f"{what} did not answer within {timeout} s")
    return answer


def cmd_param(args: argparse.Namespace) -> int:
    node_name = absolute_name(args.node_name)
    timeout = float(args.timeout)
    with GraphProbe() as graph:
        client = _parameter_client(graph, node_name, timeout)
        verb = args.param_verb
        if verb == "list":
            names = sorted(_result(graph, client.list_parameters, "list_parameters", timeout).result.names)
            if args.filter:
                pattern = re.compile(args.filter)
                names = [name for name in names if pattern.match(name)]
            types = {}
            if args.param_type and names:
                described = _result(
                    graph, lambda: client.describe_parameters(names), "describe_parameters", timeout
                )
                types = {d.name: _TYPE_NAMES.get(d.type, str(d.type)) for d in described.descriptors}
            for name in names:
                print(f"  {name} (type: {types[name]})" if args.param_type else f"  {name}")
            return 0
        if verb == "dump":
            import yaml

            names = sorted(_result(graph, client.list_parameters, "list_parameters", timeout).result.names)
            values = _result(graph, lambda: client.get_parameters(names), "get_parameters", timeout).values
            document = {node_name: {"ros__parameters": {}}}
            for name, value in zip(names, values, strict=True):
                _insert(document[node_name]["ros__parameters"], name, parameter_python_value(value))
            print(yaml.dump(document, default_flow_style=False))
            return 0
        if verb == "get":
            values = _result(
                graph, lambda: client.get_parameters([args.parameter_name]), "get_parameters", timeout
            ).values
            if not values:
                raise CommandError("Parameter not set")
            value = values[0]
            if value.type == 0:
                print("Parameter not set.")
                return 0
            plain = parameter_python_value(value)
            print(plain if args.hide_type else f"{_VALUE_LABELS[value.type]} {plain}")
            return 0
        if verb == "describe":
            names = args.parameter_names or sorted(
                _result(graph, client.list_parameters, "list_parameters", timeout).result.names
            )
            described = _result(
                graph, lambda: client.describe_parameters(names), "describe_parameters", timeout
            )
            for descriptor in described.descriptors:
                _print_descriptor(descriptor)
            return 0
        if verb == "set":
            from rcl_interfaces.msg import Parameter as ParameterMsg
            from rclpy.parameter import get_parameter_value

            parameter = ParameterMsg(name=args.parameter_name, value=get_parameter_value(args.value))
            result = _set_result(
                graph, client, lambda: client.set_parameters([parameter]), "set_parameters", timeout
            ).results[0]
            if result.successful:
                print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
                return 0
            print(
                "Setting parameter failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr
            )
            return 1
        # load
        from rclpy.parameter import parameter_dict_from_yaml_file

        use_wildcard = not args.no_use_wildcard
        try:
            parameters = list(parameter_dict_from_yaml_file(args.parameter_file, use_wildcard).values())
        except (OSError, RuntimeError, ValueError, TypeError) as err:
            raise CommandError(f"Cannot load parameter file {args.parameter_file}: {err}") from err
        results = _set_result(
            graph,
            client,
            lambda: client.load_parameter_file(args.parameter_file, use_wildcard),
            "set_parameters",
            timeout,
        ).results
        failed = 0
        for parameter, result in zip(parameters, results, strict=False):
            text = f"Set parameter {parameter.name} " + ("successful" if result.successful else "failed")
            if result.reason:
                text += f": {result.reason}"
            print(text, file=sys.stdout if result.successful else sys.stderr)
            failed += not result.successful
        return 1 if failed else 0


def _insert(tree: dict, dotted: str, value) -> None:
    """Dotted parameter names to nested mappings, as ros2 param dump writes them."""
    *parents, leaf = dotted.split(".")
    for parent in parents:
        tree = tree.setdefault(parent, {})
    tree[leaf] = value


def _print_descriptor(descriptor) -> None:
    print("Parameter name:", descriptor.name)
    print("  Type:", _TYPE_NAMES.get(descriptor.type, str(descriptor.type)))
    if descriptor.description:
        print("  Description:", descriptor.description)
    print("  Constraints:")
    if descriptor.read_only:
        print("    Read only: true")
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        print("    Min value:", ranges[0].from_value)
        print("    Max value:", ranges[0].to_value)
        if ranges[0].step:
            print("    Step:", ranges[0].step)
    if descriptor.additional_constraints:
        print("    Additional constraints:", descriptor.additional_constraints)


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 param``'s verbs."""
    param = verbs.add_parser("param", help=text).add_subparsers(dest="param_verb", required=True)
    param_list = param.add_parser("list", help="Output a list of available parameters")
    param_list.add_argument("node_name", help="Name of the ROS node")
    param_list.add_argument("--filter", help="Filter parameters with regular expression")
    param_list.add_argument(
        "--param-type", action="store_true", help="Print parameter types with parameter names"
    )
    param_get = param.add_parser("get", help="Get parameter")
    param_get.add_argument("node_name", help="Name of the ROS node")
    param_get.add_argument("parameter_name", help="Name of the parameter")
    param_get.add_argument("--hide-type", action="store_true", help="Hide the type information")
    param_set = param.add_parser("set", help="Set parameter")
    param_set.add_argument("node_name", help="Name of the ROS node")
    param_set.add_argument("parameter_name", help="Name of the parameter")
    param_set.add_argument("value", help="Value of the parameter")
    param_dump = param.add_parser("dump", help="Show all of the parameters of a node in a YAML file format")
    param_dump.add_argument("node_name", help="Name of the ROS node")
    param_load = param.add_parser("load", help="Load parameter file for a node")
    param_load.add_argument("node_name", help="Name of the ROS node")
    param_load.add_argument("parameter_file", help="Parameter file")
    param_load.add_argument(
        "--no-use-wildcard",
        action="store_true",
        help="Do not load parameters in the '/**' namespace into the node",
    )
    param_describe = param.add_parser(
        "describe", help="Show descriptive information about declared parameters"
    )
    param_describe.add_argument("node_name", help="Name of the ROS node")
    param_describe.add_argument("parameter_names", nargs="*", help="Names of the parameters")
    for sub in (param_list, param_get, param_set, param_dump, param_load, param_describe):
        add_timeout_argument(
            sub, NODE_WAIT_S, "Wait for N seconds until node becomes available (default %(default)s sec)"
        )
