"""``ros2 topic``: list, type, info, echo, hz, pub."""

from __future__ import annotations

import argparse
import itertools
import math
import time

from acld_ros2cli.command import CommandError, add_timeout_argument, non_negative_int, positive_float
from acld_ros2cli.introspection import (
    DISCOVERY_MIN_S,
    PUB_ACK_WAIT_S,
    GraphProbe,
    add_spin_time_argument,
    is_hidden,
    list_verb,
    wait_for_types,
)
from acld_ros2cli.messages import (
    import_message,
    load_values,
    message_to_csv,
    message_to_yaml,
    set_message_fields,
)


def topic_types(graph: GraphProbe, topic: str, wait: float) -> list[str]:
    """The types of ``topic``, waiting up to ``wait`` s for it to be discovered."""
    return wait_for_types(graph, graph.node.get_topic_names_and_types, topic, wait)


def subscription_qos(graph: GraphProbe, topic: str, depth: int = 10):
    """A QoS compatible with every publisher of ``topic`` (as ros2 topic echo chooses)."""
    from acld_ros.topics import matching_qos

    return matching_qos(graph.node.get_publishers_info_by_topic(topic), depth)


def cmd_topic(args: argparse.Namespace) -> int:
    with GraphProbe() as graph:
        verb = args.topic_verb
        if verb == "list":
            return list_verb(
                graph,
                args,
                lambda: [
                    (name, types)
                    for name, types in graph.node.get_topic_names_and_types()
                    if args.include_hidden_topics or not is_hidden(name)
                ],
                count=args.count_topics,
                show_types=args.show_types,
            )
        if verb == "type":
            types = topic_types(graph, args.topic_name, args.timeout)
            for type_name in types:
                print(type_name)
            return 0 if types else 1
        if verb == "info":
            return _topic_info(graph, args)
        if verb == "pub":
            return _pub(graph, args)
        type_name = args.message_type
        if type_name is None:
            types = topic_types(graph, args.topic_name, args.timeout)
            if not types:
                raise CommandError("Could not determine the type for the passed topic")
            type_name = types[0]
        message_class = import_message(type_name)
        if verb == "echo":
            return _echo(graph, args, message_class)
        return _hz(graph, args, message_class)


def _topic_info(graph: GraphProbe, args: argparse.Namespace) -> int:
    topic = args.topic_name
    if not topic_types(graph, topic, args.timeout):
        raise CommandError(f"Unknown topic '{topic}'")
    node = graph.node
    counts = graph.settle(
        lambda: (
            tuple(dict(node.get_topic_names_and_types()).get(topic, ())),
            node.count_publishers(topic),
            node.count_subscribers(topic),
        ),
        minimum_s=DISCOVERY_MIN_S if args.spin_time is None else args.spin_time,
    )
    types, publishers, subscribers = counts
    end = "\n\n" if args.verbose else "\n"
    print(f"Type: {types[0] if len(types) == 1 else list(types)}", end=end)
    print(f"Publisher count: {publishers}", end=end)
    if args.verbose:
        for info in node.get_publishers_info_by_topic(topic):
            print(info, end=end)
    print(f"Subscription count: {subscribers}", end=end)
    if args.verbose:
        for info in node.get_subscriptions_info_by_topic(topic):
            print(info, end=end)
    return 0


def _echo(graph: GraphProbe, args: argparse.Namespace, message_class) -> int:
    field = [part for part in (args.field or "").split(".") if part]
    if args.field is not None and not field:
        raise CommandError(f"Invalid field value '{args.field}'")
    truncate = None if args.full_length else args.truncate_length
    keep = _filter(args.filter_expr)
    done = []

    def on_message(message):
        part = message
        for name in field:
            try:
                part = getattr(part, name)
            except AttributeError as err:
                raise CommandError(f"Invalid field '{'.'.join(field)}': {err}") from err
        if keep is not None and not keep(part):
            return
        if not hasattr(part, "get_fields_and_field_types"):  # a --field that is not a message
            print(part, end="\n---\n", flush=True)
        elif args.csv:
            print(message_to_csv(part, truncate, args.no_arr, args.no_str), flush=True)
        else:
            print(
                message_to_yaml(part, truncate, args.no_arr, args.no_str, args.flow_style),
                end="---\n",
                flush=True,
            )
        done.append(True)

    graph.node.create_subscription(
        message_class, args.topic_name, on_message, subscription_qos(graph, args.topic_name)
    )
    deadline = None if args.timeout_s is None else time.monotonic() + args.timeout_s
    while not (args.once and done):
        if deadline is not None and time.monotonic() > deadline:
            break
        graph.executor.spin_once(timeout_sec=0.1)
    return 0


def _filter(expression: str | None):
    """ros2cli's --filter: a Python expression of the message ``m``; None when not given."""
    if not expression:
        return None
    try:
        code = compile(expression, "<filter>", "eval")
    except SyntaxError as err:
        raise CommandError(f"Invalid filter expression {expression!r}: {err}") from err
    return lambda m: eval(code, {}, {"m": m})


def _hz(graph: GraphProbe, args: argparse.Namespace, message_class) -> int:
    arrivals: list[float] = []
    keep = _filter(args.filter_expr)

    def on_message(message) -> None:
        if keep is None or keep(message):
            arrivals.append(time.monotonic())

    graph.node.create_subscription(
        message_class, args.topic_name, on_message, subscription_qos(graph, args.topic_name)
    )
    deadline = time.monotonic() + args.duration if args.duration else math.inf
    next_report = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        graph.executor.spin_once(timeout_sec=0.05)
        if time.monotonic() >= next_report:
            next_report += 1.0
            window = arrivals[-(args.window + 1) :]
            if len(window) < 2:
                print("no new messages", flush=True)
                continue
            gaps = [b - a for a, b in itertools.pairwise(window)]
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            print(
                f"average rate: {1.0 / mean:.3f}\n"
                f"\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s std dev: {std:.5f}s "
                f"window: {len(window)}",
                flush=True,
            )
    return 0


def _pub(graph: GraphProbe, args: argparse.Namespace) -> int:
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    message_class = import_message(args.message_type)
    values = load_values(args.values)
    if not isinstance(values, dict):
        raise CommandError("The passed value needs to be a dictionary in YAML format")
    qos = QoSProfile(
        depth=args.qos_depth,
        reliability=ReliabilityPolicy.BEST_EFFORT
        if args.qos_reliability == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if args.qos_durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )
    publisher = graph.node.create_publisher(message_class, args.topic_name, qos)
    times = 1 if args.once else args.times
    wanted = args.wait_matching_subscriptions
    if wanted is None:
        wanted = int(times != 0)
    if wanted:
        print(f"Waiting for at least {wanted} matching subscription(s)...", flush=True)
        if not graph.spin_until(
            lambda: publisher.get_subscription_count() >= wanted, args.max_wait_time_secs
        ):
            raise CommandError(
                f"Timed out waiting for subscribers: Expected {wanted} subcribers but only got "
                f"{publisher.get_subscription_count()} subscribers"
            )
    message = message_class()
    stampers = set_message_fields(message, values)
    print("publisher: beginning loop", flush=True)
    count = 0
    period = 1.0 / args.rate
    next_due = time.monotonic()
    while times == 0 or count < times:
        now = graph.node.get_clock().now().to_msg()
        for stamp in stampers:
            stamp(now)
        count += 1
        if args.print and count % args.print == 0:
            print(f"publishing #{count}: {message!r}\n", flush=True)
        publisher.publish(message)
        if times and count >= times:
            break
        next_due += period
        graph.spin_for(max(0.0, next_due - time.monotonic()))
    if qos.reliability == ReliabilityPolicy.RELIABLE:
        # A subscriber the writer has matched may not have matched the writer yet: its copy
        # comes with the next heartbeat. Exiting before that loses it (at most PUB_ACK_WAIT_S).
        publisher.wait_for_all_acked(Duration(seconds=max(args.keep_alive, PUB_ACK_WAIT_S)))
    graph.spin_for(args.keep_alive)
    return 0


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 topic``'s verbs."""
    topic = verbs.add_parser("topic", help=text).add_subparsers(dest="topic_verb", required=True)
    topic_list = topic.add_parser("list", help="Output a list of available topics")
    topic_list.add_argument(
        "-t", "--show-types", action="store_true", help="Additionally show the topic type"
    )
    topic_list.add_argument(
        "-c", "--count-topics", action="store_true", help="Only display the number of topics discovered"
    )
    topic_list.add_argument(
        "--include-hidden-topics", action="store_true", help="Consider hidden topics as well"
    )
    add_spin_time_argument(topic_list)
    topic_type = topic.add_parser("type", help="Print a topic's type")
    topic_type.add_argument("topic_name", help="Name of the ROS topic to get type (e.g. '/chatter')")
    add_timeout_argument(
        topic_type, 5.0, "Wait up to N seconds for the topic to be discovered (default %(default)s)"
    )
    topic_info = topic.add_parser("info", help="Print information about a topic")
    topic_info.add_argument("topic_name", help="Name of the ROS topic to get info (e.g. '/chatter')")
    topic_info.add_argument(
        "--verbose",
        "-v",
        action="store_true",
        help="Prints detailed information like the node name, node namespace, topic type, topic type "
        "hash, GUID, and QoS Profile of the publishers and subscribers to this topic",
    )
    add_spin_time_argument(topic_info)
    add_timeout_argument(
        topic_info, 5.0, "Wait up to N seconds for the topic to be discovered (default %(default)s)"
    )
    echo = topic.add_parser("echo", help="Output messages from a topic")
    echo.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    echo.add_argument("message_type", nargs="?", help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    echo.add_argument("--csv", action="store_true", help="Output all recursive fields separated by commas")
    echo.add_argument("--field", type=str, default=None, help="Echo a selected field of a message")
    echo.add_argument(
        "--full-length", "-f", action="store_true", help="Output all elements for arrays, bytes, and string"
    )
    echo.add_argument(
        "--truncate-length",
        "-l",
        type=non_negative_int,
        default=128,
        help="The length to truncate arrays, bytes, and string to (default: %(default)s)",
    )
    echo.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    echo.add_argument("--no-str", action="store_true", help="Don't print string fields of messages")
    echo.add_argument(
        "--flow-style",
        action="store_true",
        help="Print collections in the block style (not available with csv format)",
    )
    echo.add_argument(
        "--filter", dest="filter_expr", help="Python expression to filter messages that are printed"
    )
    echo.add_argument("--once", action="store_true", help="Print the first message received and then exit.")
    echo.add_argument(
        "--timeout",
        dest="timeout_s",
        metavar="N",
        type=positive_float,
        default=None,
        help="Set a timeout in seconds for waiting",
    )
    echo.set_defaults(timeout=5.0)
    hz = topic.add_parser("hz", help="Print the average publishing rate to screen")
    hz.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    hz.add_argument(
        "--filter",
        dest="filter_expr",
        default=None,
        metavar="EXPR",
        help="only measure messages matching the specified Python expression",
    )
    hz.add_argument(
        "-w", "--window", type=int, default=10000, help="window size, in # of messages, for calculating rate"
    )
    hz.add_argument("--duration", type=float, default=0.0, help="(testbed) stop after this many seconds")
    hz.set_defaults(timeout=5.0, message_type=None)
    pub = topic.add_parser("pub", help="Publish a message to a topic")
    pub.add_argument("topic_name", help="Name of the ROS topic to publish to (e.g. '/chatter')")
    pub.add_argument("message_type", help="Type of the ROS message (e.g. 'std_msgs/String')")
    pub.add_argument(
        "values",
        nargs="?",
        default="{}",
        help="Values to fill the message with in YAML format (e.g. 'data: Hello World'), "
        "otherwise the message will be published with default values",
    )
    pub.add_argument(
        "-r",
        "--rate",
        metavar="N",
        type=positive_float,
        default=1.0,
        help="Publishing rate in Hz (default: 1)",
    )
    pub.add_argument(
        "-p",
        "--print",
        metavar="N",
        type=int,
        default=1,
        help="Only print every N-th published message (default: 1)",
    )
    times = pub.add_mutually_exclusive_group()
    times.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    times.add_argument(
        "-t", "--times", type=non_negative_int, default=0, help="Publish this number of times and then exit"
    )
    pub.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=non_negative_int,
        default=None,
        help="Wait until finding the specified number of matching subscriptions. Defaults to 1 when "
        'using "-1"/"--once"/"--times", otherwise defaults to 0.',
    )
    pub.add_argument(
        "--max-wait-time-secs",
        type=positive_float,
        default=None,
        help="This sets the maximum wait time in seconds if --wait-matching-subscriptions is "
        "set. By default, this flag is not set meaning the subscriber will wait "
        "endlessly.",
    )
    pub.add_argument(
        "--keep-alive",
        metavar="N",
        type=positive_float,
        default=0.1,
        help="Keep publishing node alive for N seconds after the last msg (default: 0.1)",
    )
    pub.add_argument(
        "--qos-depth",
        metavar="N",
        type=non_negative_int,
        default=10,
        help="Queue size setting to publish with",
    )
    pub.add_argument(
        "--qos-reliability",
        choices=("reliable", "best_effort"),
        default="reliable",
        help="Quality of service reliability setting to publish with",
    )
    pub.add_argument(
        "--qos-durability",
        choices=("volatile", "transient_local"),
        default="volatile",
        help="Quality of service durability setting to publish with",
    )
