"""``ros2 service``: list, type, call."""

from __future__ import annotations

import argparse
import time

from acld_ros2cli.command import CommandError, add_timeout_argument
from acld_ros2cli.introspection import (
    GraphProbe,
    add_spin_time_argument,
    is_hidden,
    list_verb,
    wait_for_types,
)
from acld_ros2cli.messages import import_interface, load_values, set_message_fields


def cmd_service(args: argparse.Namespace) -> int:
    with GraphProbe() as graph:
        node = graph.node
        if args.service_verb == "list":
            return list_verb(
                graph,
                args,
                lambda: [
                    (name, types)
                    for name, types in node.get_service_names_and_types()
                    if (args.include_hidden_services or not is_hidden(name))
                    and not name.startswith(f"/{node.get_name()}/")
                ],
                count=args.count_services,
                show_types=args.show_types,
            )
        if args.service_verb == "type":
            types = wait_for_types(graph, node.get_service_names_and_types, args.service_name, args.timeout)
            for type_name in types:
                print(type_name)
            return 0 if types else 1
        service_class = import_interface(args.service_type, "srv")
        if not (hasattr(service_class, "Request") and hasattr(service_class, "Response")):
            raise CommandError("The passed type is not a service")
        request = service_class.Request()
        set_message_fields(request, load_values(args.values))
        if args.rate is not None and not args.rate > 0:
            raise CommandError("rate must be greater than zero")
        client = node.create_client(service_class, args.service_name)
        if not client.service_is_ready():
            print("waiting for service to become available...", flush=True)
            while not client.wait_for_service(timeout_sec=1.0):
                pass
        while True:
            print(f"requester: making request: {request!r}\n", flush=True)
            started = time.monotonic()
            future = client.call_async(request)
            graph.spin_until(future.done, None)
            if future.result() is None:
                raise CommandError(f"Exception while calling service: {future.exception()!r}")
            print(f"response:\n{future.result()!r}\n", flush=True)
            if args.rate is None:
                return 0
            graph.spin_for(max(0.0, started + 1.0 / args.rate - time.monotonic()))


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 service``'s verbs."""
    service = verbs.add_parser("service", help=text).add_subparsers(dest="service_verb", required=True)
    service_list = service.add_parser("list", help="Output a list of available services")
    service_list.add_argument(
        "-t", "--show-types", action="store_true", help="Additionally show the service type"
    )
    service_list.add_argument(
        "-c", "--count-services", action="store_true", help="Only display the number of services discovered"
    )
    service_list.add_argument(
        "--include-hidden-services", action="store_true", help="Consider hidden services as well"
    )
    add_spin_time_argument(service_list)
    service_type = service.add_parser("type", help="Output a service's type")
    service_type.add_argument(
        "service_name", help="Name of the ROS service to get type (e.g. '/talker/list_parameters')"
    )
    add_timeout_argument(
        service_type, 5.0, "Wait up to N seconds for the service to be discovered (default %(default)s)"
    )
    call = service.add_parser("call", help="Call a service")
    call.add_argument("service_name", help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    call.add_argument("service_type", help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    call.add_argument(
        "values",
        nargs="?",
        default="{}",
        help="Values to fill the service request with in YAML format (e.g. '{a: 1, b: 2}'), "
        "otherwise the service request will be published with default values",
    )
    call.add_argument(
        "-r", "--rate", metavar="N", type=float, help="Repeat the call at a specific rate in Hz"
    )
