"""``ros2 node list`` and ``ros2 node info``."""

from __future__ import annotations

import argparse

from acld_ros2cli.command import CommandError, add_timeout_argument
from acld_ros2cli.introspection import (
    NODE_WAIT_S,
    GraphProbe,
    absolute_name,
    add_spin_time_argument,
    is_hidden,
    list_verb,
    node_names,
    split_node_name,
    wait_for_node,
)


def cmd_node(args: argparse.Namespace) -> int:
    with GraphProbe() as graph:
        if args.node_verb == "list":
            return list_verb(
                graph,
                args,
                lambda: [(name, ()) for name in node_names(graph, include_hidden=args.all)],
                count=args.count_nodes,
                warn_duplicates=True,
            )
        full_name = absolute_name(args.node_name)
        try:
            wait_for_node(graph, full_name, args.timeout, include_hidden=True)
        except CommandError as err:
            raise CommandError(f"Unable to find node '{args.node_name}'") from err
        name, namespace = split_node_name(full_name)
        node = graph.node

        def lists():
            return tuple(
                tuple(sorted((n, tuple(t)) for n, t in getter(name, namespace)))
                for getter in (
                    node.get_subscriber_names_and_types_by_node,
                    node.get_publisher_names_and_types_by_node,
                    node.get_service_names_and_types_by_node,
                    node.get_client_names_and_types_by_node,
                )
            )

        subscribers, publishers, servers, clients = graph.settle(lists, minimum_s=0.0)
        print(full_name)
        import rclpy.action

        actions = (
            rclpy.action.get_action_server_names_and_types_by_node(node, name, namespace),
            rclpy.action.get_action_client_names_and_types_by_node(node, name, namespace),
        )
        sections = (
            ("Subscribers", subscribers),
            ("Publishers", publishers),
            ("Service Servers", servers),
            ("Service Clients", clients),
            ("Action Servers", actions[0]),
            ("Action Clients", actions[1]),
        )
        for title, entries in sections:
            print(f"  {title}:")
            for entry_name, types in entries:
                if args.include_hidden or not is_hidden(entry_name):
                    print(f"    {entry_name}: {', '.join(types)}")
        return 0


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 node``'s verbs."""
    node = verbs.add_parser("node", help=text).add_subparsers(dest="node_verb", required=True)
    node_list = node.add_parser("list", help="Output a list of available nodes")
    node_list.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    node_list.add_argument(
        "-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered"
    )
    add_spin_time_argument(node_list)
    node_info = node.add_parser("info", help="Output information about a node")
    node_info.add_argument("node_name", help="Node name to request information")
    node_info.add_argument(
        "--include-hidden", action="store_true", help="Display hidden topics, services, and actions as well"
    )
    add_timeout_argument(
        node_info, NODE_WAIT_S, "Wait for N seconds until the node is discovered (default %(default)s)"
    )
