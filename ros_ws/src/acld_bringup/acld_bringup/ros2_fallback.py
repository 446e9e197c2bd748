"""The fallback ``ros2`` command for environments without ros2cli (the PyPI ROS 2 wheels).

Wherever the real ros2cli is importable this module hands over to it untouched. Otherwise it
implements, on rclpy and the ament index, the same command lines for the verbs the testbed
needs: ``run``, ``pkg``, ``node``, ``topic``, ``param`` and ``bag`` (the last one through
``acld_identification.bag_cli``). Output formats follow ros2cli's so scripts work with both.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import itertools
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence

VERBS = {
    "run": "Run a package specific executable",
    "pkg": "Various package related sub-commands (list, executables, prefix)",
    "node": "Various node related sub-commands (list)",
    "topic": "Various topic related sub-commands (list, echo, hz)",
    "param": "Various param related sub-commands (list, get, set, dump)",
    "bag": "Various rosbag related sub-commands (record, play, info)",
    "security": "Whether the middleware supports DDS-Security (check); sros2 verbs explain why not",
}


class CommandError(Exception):
    """A command-line error: printed on stderr, exit code 1."""


# ------------------------------------------------------------------------------------------
# packages and executables (ament index)


def package_prefix(package: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return get_package_prefix(package)
    except PackageNotFoundError as err:
        raise CommandError(f"Package '{package}' not found") from err
    except OSError as err:  # AMENT_PREFIX_PATH unset
        raise CommandError(f"{err}; did you 'source ./activate'?") from err


def executable_paths(package: str) -> list[str]:
    """Every executable file below ``<prefix>/lib/<package>``, as ros2pkg finds them."""
    base = os.path.join(package_prefix(package), "lib", package)
    paths = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for filename in filenames:
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return sorted(paths)


def resolve_executable(package: str, executable: str) -> str:
    """The one executable named ``executable`` of ``package`` (ros2run's rules and messages)."""
    matches = [path for path in executable_paths(package) if os.path.basename(path) == executable]
    if not matches:
        raise CommandError("No executable found")
    if len(matches) > 1:
        raise CommandError("Multiple executables found:\n" + "\n".join(f"- {path}" for path in matches))
    return matches[0]


def cmd_run(args: argparse.Namespace) -> int:
    path = resolve_executable(args.package_name, args.executable_name)
    command = [path, *args.argv]
    if args.prefix:
        import shlex

        command = shlex.split(args.prefix) + command
    parent = os.getpid()

    def own_group_tied_to_parent() -> None:
        # In the child, before exec: its own process group, so every signal reaches it exactly
        # once, through this process; and death with this process, so no node outlives a
        # killed `ros2 run` (Linux prctl PR_SET_PDEATHSIG).
        os.setpgid(0, 0)
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent:
            os._exit(1)

    child = subprocess.Popen(command, preexec_fn=own_group_tied_to_parent)
    terminal = _hand_terminal_to(child.pid)

    # SIGINT, SIGTERM and SIGHUP sent to this process (kill PID, or killpg of its group by a
    # supervisor) go on to the child's group once. On a terminal, Ctrl-C goes straight to the
    # child's group, which holds the foreground while it runs, as in a shell's job control.
    def forward(signum, _frame):
        if child.poll() is None:
            try:
                os.killpg(child.pid, signum)
            except ProcessLookupError:
                pass

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, forward)
    try:
        while True:
            try:
                code = child.wait()
                break
            except KeyboardInterrupt:
                continue
    finally:
        if terminal is not None:
            _take_terminal_back(terminal)
    return 128 - code if code < 0 else code


def _hand_terminal_to(pgid: int) -> int | None:
    """Make ``pgid`` the foreground group of our terminal; the terminal fd, or None."""
    try:
        fd = sys.stdin.fileno()
        if not os.isatty(fd) or os.tcgetpgrp(fd) != os.getpgrp():
            return None
        previous = signal.signal(signal.SIGTTOU, signal.SIG_IGN)
        try:
            os.tcsetpgrp(fd, pgid)
        finally:
            signal.signal(signal.SIGTTOU, previous)
        return fd
    except (OSError, ValueError):
        return None


def _take_terminal_back(fd: int) -> None:
    previous = signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    try:
        os.tcsetpgrp(fd, os.getpgrp())
    except OSError:
        pass
    finally:
        signal.signal(signal.SIGTTOU, previous)


def cmd_pkg(args: argparse.Namespace) -> int:
    from ament_index_python.packages import get_packages_with_prefixes

    if args.pkg_verb == "list":
        try:
            packages = get_packages_with_prefixes()
        except OSError as err:
            raise CommandError(f"{err}; did you 'source ./activate'?") from err
        for name in sorted(packages):
            print(name)
    elif args.pkg_verb == "prefix":
        print(package_prefix(args.package_name))
    elif args.pkg_verb == "executables":
        packages = [args.package_name] if args.package_name else sorted(get_packages_with_prefixes())
        for package in packages:
            for path in executable_paths(package):
                print(path if args.full_path else f"{package} {os.path.basename(path)}")
    return 0


# ------------------------------------------------------------------------------------------
# graph verbs


class GraphNode:
    """A short-lived rclpy node for one command; discovery is given ``spin_time`` seconds."""

    def __init__(self, spin_time: float = 1.0):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        rclpy.init(args=[])
        self.node = rclpy.create_node(f"_ros2cli_fallback_{os.getpid()}", start_parameter_services=False)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spin_for(spin_time)

    def settle(self, snapshot, quiet_s: float = 0.5, limit_s: float = 5.0):
        """Spin until ``snapshot()`` has not changed for ``quiet_s`` (discovery is gradual)."""
        deadline = time.monotonic() + limit_s
        last, stable_since = snapshot(), time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - stable_since < quiet_s:
            self.spin_for(0.1)
            current = snapshot()
            if current != last:
                last, stable_since = current, time.monotonic()
        return last

    def endpoints_known(self) -> tuple[bool, int]:
        """(every discovered node's publishers are known, number of nodes).

        Participants are discovered before their endpoints; every ROS node publishes
        /rosout, so a node listed without publishers is still being discovered.
        """
        own = self.node.get_name()
        nodes = [(n, ns) for n, ns in self.node.get_node_names_and_namespaces() if n != own]
        for name, namespace in nodes:
            try:
                if not self.node.get_publisher_names_and_types_by_node(name, namespace):
                    return False, len(nodes)
            except Exception:  # the node vanished between the two calls
                return False, len(nodes)
        return True, len(nodes)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, done, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def __enter__(self) -> GraphNode:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _full_name(namespace: str, name: str) -> str:
    return ("/" if namespace == "/" else namespace + "/") + name


def node_names(graph: GraphNode) -> list[str]:
    own = graph.node.get_name()
    return sorted(
        _full_name(namespace, name)
        for name, namespace in graph.node.get_node_names_and_namespaces()
        if name != own
    )


def cmd_node(args: argparse.Namespace) -> int:
    with GraphNode(args.spin_time) as graph:
        names = graph.settle(lambda: node_names(graph))
    if args.count_nodes:
        print(len(names))
    else:
        for name in names:
            print(name)
    return 0


def import_message(type_name: str):
    """``pkg/msg/Type`` (or ``pkg/Type``) to the Python message class."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise CommandError(f"The passed message type '{type_name}' is invalid")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as err:
        raise CommandError(f"The message type '{type_name}' is invalid") from err


def message_to_yaml(message, indent: int = 0) -> str:
    """Render a message as ros2 topic echo does (nested YAML, one field per line)."""
    lines = []
    pad = "  " * indent
    for field in message.get_fields_and_field_types():
        value = getattr(message, field)
        if hasattr(value, "get_fields_and_field_types"):
            lines.append(f"{pad}{field}:")
            lines.append(message_to_yaml(value, indent + 1))
        elif isinstance(value, (list, tuple)) or type(value).__name__ in ("array", "ndarray"):
            items = list(value)
            if items and hasattr(items[0], "get_fields_and_field_types"):
                lines.append(f"{pad}{field}:")
                for item in items:
                    body = message_to_yaml(item, indent + 2).lstrip()
                    lines.append(f"{pad}- {body}")
            else:
                lines.append(f"{pad}{field}: {[_scalar(item) for item in items]!r}".replace("'", ""))
        else:
            lines.append(f"{pad}{field}: {_scalar(value)}")
    return "\n".join(lines)


def _scalar(value) -> str:
    if isinstance(value, bytes):
        return "\\x" + value.hex() if len(value) == 1 else repr(value)
    if isinstance(value, float):
        return (
            repr(value)
            if math.isfinite(value)
            else (".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf"))
        )
    if isinstance(value, str):
        return f"'{value}'" if value == "" or value.strip() != value else value
    return str(value)


def topic_type(graph: GraphNode, topic: str, wait: float = 5.0) -> str:
    deadline = time.monotonic() + wait
    while True:
        types = dict(graph.node.get_topic_names_and_types())
        if topic in types:
            return types[topic][0]
        if time.monotonic() > deadline:
            raise CommandError(f"Could not determine the type for the passed topic '{topic}'")
        graph.spin_for(0.1)


def subscription_qos(graph: GraphNode, topic: str):
    """A QoS compatible with every publisher of ``topic`` (as ros2 topic echo chooses)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = graph.node.get_publishers_info_by_topic(topic)
    reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    transient = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
    )
    return QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def cmd_topic(args: argparse.Namespace) -> int:
    with GraphNode(args.spin_time if args.topic_verb == "list" else 0.3) as graph:
        if args.topic_verb == "list":
            graph.spin_until(lambda: graph.endpoints_known()[0], 5.0)
            topics = graph.settle(lambda: sorted(graph.node.get_topic_names_and_types()))
            if args.count_topics:
                print(len(topics))
            for name, types in topics if not args.count_topics else []:
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
            return 0
        type_name = args.message_type or topic_type(graph, args.topic_name)
        message_class = import_message(type_name)
        if args.topic_verb == "echo":
            return _echo(graph, args, message_class)
        return _hz(graph, args, message_class)


def _echo(graph: GraphNode, args: argparse.Namespace, message_class) -> int:
    received = []

    def on_message(message):
        received.append(message)
        print(message_to_yaml(message))
        print("---", flush=True)

    graph.node.create_subscription(
        message_class, args.topic_name, on_message, subscription_qos(graph, args.topic_name)
    )
    try:
        while not (args.once and received):
            graph.executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    return 0


def _hz(graph: GraphNode, args: argparse.Namespace, message_class) -> int:
    arrivals: list[float] = []
    graph.node.create_subscription(
        message_class,
        args.topic_name,
        lambda _m: arrivals.append(time.monotonic()),
        subscription_qos(graph, args.topic_name),
    )
    deadline = time.monotonic() + args.duration if args.duration else math.inf
    next_report = time.monotonic() + 1.0
    try:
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
    except KeyboardInterrupt:
        pass
    return 0


# ------------------------------------------------------------------------------------------
# parameters over the standard services


def parse_parameter_value(text: str):
    """ros2 param set's rule: the string is read as YAML (bool, int, double, list), else kept."""
    import yaml
    from rcl_interfaces.msg import ParameterType, ParameterValue

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    result = ParameterValue()
    if isinstance(value, bool):
        result.type, result.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        result.type, result.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        result.type, result.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, list) and value and all(isinstance(v, bool) for v in value):
        result.type, result.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, value
    elif (
        isinstance(value, list)
        and value
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        result.type, result.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, value
    elif (
        isinstance(value, list)
        and value
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        result.type, result.double_array_value = (
            ParameterType.PARAMETER_DOUBLE_ARRAY,
            [float(v) for v in value],
        )
    elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        result.type, result.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, value
    else:
        result.type, result.string_value = ParameterType.PARAMETER_STRING, text
    return result


def parameter_python_value(value):
    """A ParameterValue message as a plain Python value (None when not set)."""
    from rcl_interfaces.msg import ParameterType as T

    field = {
        T.PARAMETER_BOOL: "bool_value",
        T.PARAMETER_INTEGER: "integer_value",
        T.PARAMETER_DOUBLE: "double_value",
        T.PARAMETER_STRING: "string_value",
        T.PARAMETER_BYTE_ARRAY: "byte_array_value",
        T.PARAMETER_BOOL_ARRAY: "bool_array_value",
        T.PARAMETER_INTEGER_ARRAY: "integer_array_value",
        T.PARAMETER_DOUBLE_ARRAY: "double_array_value",
        T.PARAMETER_STRING_ARRAY: "string_array_value",
    }.get(value.type)
    if field is None:
        return None
    item = getattr(value, field)
    return list(item) if field.endswith("array_value") else item


_VALUE_LABELS = {
    1: "Boolean value is",
    2: "Integer value is",
    3: "Double value is",
    4: "String value is",
    5: "Byte values are",
    6: "Boolean values are",
    7: "Integer values are",
    8: "Double values are",
    9: "String values are",
}


def _service(graph: GraphNode, node_name: str, suffix: str, service_type, timeout: float):
    client = graph.node.create_client(service_type, f"{node_name}/{suffix}")
    if not client.wait_for_service(timeout_sec=timeout):
        raise CommandError("Node not found")
    return client


def _call(graph: GraphNode, client, request, timeout: float):
    future = client.call_async(request)
    if not graph.spin_until(future.done, timeout):
        raise CommandError(f"Service {client.srv_name} did not answer within {timeout} s")
    return future.result()


def cmd_param(args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

    node_name = args.node_name if args.node_name.startswith("/") else "/" + args.node_name
    with GraphNode(0.0) as graph:
        timeout = args.timeout
        if args.param_verb in ("list", "dump"):
            client = _service(graph, node_name, "list_parameters", ListParameters, timeout)
            names = sorted(_call(graph, client, ListParameters.Request(), timeout).result.names)
            if args.param_verb == "list":
                for name in names:
                    print(f"  {name}")
                return 0
            getter = _service(graph, node_name, "get_parameters", GetParameters, timeout)
            values = _call(graph, getter, GetParameters.Request(names=names), timeout).values
            import yaml

            document = {
                node_name: {
                    "ros__parameters": _nest(
                        {n: parameter_python_value(v) for n, v in zip(names, values, strict=True)}
                    )
                }
            }
            print(yaml.safe_dump(document, sort_keys=True, default_flow_style=False), end="")
            return 0
        if args.param_verb == "get":
            client = _service(graph, node_name, "get_parameters", GetParameters, timeout)
            values = _call(graph, client, GetParameters.Request(names=[args.parameter_name]), timeout).values
            if not values or values[0].type == 0:
                print("Parameter not set.")
                return 1
            print(f"{_VALUE_LABELS[values[0].type]}: {parameter_python_value(values[0])}")
            return 0
        client = _service(graph, node_name, "set_parameters", SetParameters, timeout)
        request = SetParameters.Request(
            parameters=[Parameter(name=args.parameter_name, value=parse_parameter_value(args.value))]
        )
        result = _call(graph, client, request, timeout).results[0]
        if result.successful:
            print("Set parameter successful")
            return 0
        message = "Setting parameter failed"
        if result.reason:
            message += f": {result.reason}"
        print(message, file=sys.stderr)
        return 1


def _nest(flat: dict) -> dict:
    """Dotted parameter names to nested mappings, as ros2 param dump writes them."""
    nested: dict = {}
    for name, value in flat.items():
        here = nested
        *parents, leaf = name.split(".")
        for parent in parents:
            here = here.setdefault(parent, {})
        here[leaf] = value
    return nested


# ------------------------------------------------------------------------------------------
# bag verbs (implemented by acld_identification)


def _bag_cli():
    """acld_identification's bag verbs, or None where that package is not installed."""
    try:
        return importlib.import_module("acld_identification.bag_cli")
    except ImportError:
        return None


def cmd_bag(args: argparse.Namespace) -> int:
    bag_cli = _bag_cli()
    if bag_cli is None:
        raise CommandError("the bag verbs need the acld_identification package (make build)")
    return int(bag_cli.VERBS[args.bag_verb][2](args))


def cmd_security(args: argparse.Namespace) -> int:
    from acld_bringup.security import security_main

    return int(security_main(list(args.security_args)))


# ------------------------------------------------------------------------------------------
# command line


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2",
        description=(
            "ros2 is an extensible command-line tool for ROS 2. This is the ACLD testbed's "
            "fallback for installations without ros2cli; it provides the verbs listed below "
            "with the same command lines as the real tool."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Commands:\n"
        + "\n".join(f"  {verb:<9}{text}" for verb, text in VERBS.items())
        + "\n\n  Call `ros2 <command> -h` for more detailed usage.",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="Call `ros2 <command> -h` for more detailed usage.")

    run = verbs.add_parser("run", help=VERBS["run"])
    run.add_argument("--prefix", help="Prefix command, which should go before the executable")
    run.add_argument("package_name", help="Name of the ROS package")
    run.add_argument("executable_name", help="Name of the executable")
    run.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments to the executable")

    pkg = verbs.add_parser("pkg", help=VERBS["pkg"]).add_subparsers(dest="pkg_verb", required=True)
    pkg.add_parser("list", help="Output a list of available packages")
    prefix = pkg.add_parser("prefix", help="Output the prefix path of a package")
    prefix.add_argument("package_name")
    exe = pkg.add_parser("executables", help="Output a list of package specific executables")
    exe.add_argument("package_name", nargs="?")
    exe.add_argument("--full-path", action="store_true", help="Output the full path of each executable")

    node = verbs.add_parser("node", help=VERBS["node"]).add_subparsers(dest="node_verb", required=True)
    node_list = node.add_parser("list", help="Output a list of available nodes")
    node_list.add_argument(
        "-c", "--count-nodes", action="store_true", help="Only display the number of nodes"
    )
    node_list.add_argument("--spin-time", type=float, default=1.0, help="Discovery time in s (default 1.0)")

    topic = verbs.add_parser("topic", help=VERBS["topic"]).add_subparsers(dest="topic_verb", required=True)
    topic_list = topic.add_parser("list", help="Output a list of available topics")
    topic_list.add_argument(
        "-t", "--show-types", action="store_true", help="Additionally show the topic type"
    )
    topic_list.add_argument(
        "-c", "--count-topics", action="store_true", help="Only display the number of topics"
    )
    topic_list.add_argument("--spin-time", type=float, default=1.0, help="Discovery time in s (default 1.0)")
    echo = topic.add_parser("echo", help="Output messages from a topic")
    echo.add_argument("topic_name")
    echo.add_argument(
        "message_type", nargs="?", help="Type of the ROS message (e.g. geometry_msgs/msg/Vector3Stamped)"
    )
    echo.add_argument("--once", action="store_true", help="Print the first message received and then exit")
    hz = topic.add_parser("hz", help="Print the average publishing rate to screen")
    hz.add_argument("topic_name")
    hz.add_argument("message_type", nargs="?", help=argparse.SUPPRESS)
    hz.add_argument("-w", "--window", type=int, default=10000, help="Window size, in # of messages")
    hz.add_argument("--duration", type=float, default=0.0, help="Stop after this many seconds (extension)")

    param = verbs.add_parser("param", help=VERBS["param"]).add_subparsers(dest="param_verb", required=True)
    for name, text in (
        ("list", "Output a list of available parameters"),
        ("dump", "Show all of the parameters of a node in a YAML file format"),
    ):
        sub = param.add_parser(name, help=text)
        sub.add_argument("node_name")
        sub.add_argument("--timeout", type=float, default=5.0, help="Wait for the node in s (default 5)")
    get = param.add_parser("get", help="Get parameter")
    get.add_argument("node_name")
    get.add_argument("parameter_name")
    get.add_argument("--timeout", type=float, default=5.0)
    set_ = param.add_parser("set", help="Set parameter")
    set_.add_argument("node_name")
    set_.add_argument("parameter_name")
    set_.add_argument("value", help="Value of the parameter (read as YAML, as ros2 param set does)")
    set_.add_argument("--timeout", type=float, default=5.0)

    bag = verbs.add_parser("bag", help=VERBS["bag"]).add_subparsers(dest="bag_verb", required=True)
    bag_cli = _bag_cli()
    if bag_cli is not None:
        for name, (text, add_arguments, _run) in bag_cli.VERBS.items():
            add_arguments(bag.add_parser(name, help=text, description=text))
    security = verbs.add_parser("security", help=VERBS["security"], add_help=False)
    security.add_argument("security_args", nargs=argparse.REMAINDER)
    return parser


HANDLERS = {
    "security": cmd_security,
    "run": cmd_run,
    "pkg": cmd_pkg,
    "node": cmd_node,
    "topic": cmd_topic,
    "param": cmd_param,
    "bag": cmd_bag,
}


def real_ros2cli_available() -> bool:
    return importlib.util.find_spec("ros2cli") is not None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if real_ros2cli_available() and os.environ.get("ACLD_FORCE_FALLBACK_ROS2") != "1":
        from ros2cli.cli import main as real_main

        sys.argv = ["ros2", *argv]
        return int(real_main() or 0)
    if argv[:1] != ["run"] and hasattr(signal, "SIGPIPE"):
        # `ros2 pkg list | head` should end quietly, as the real tool does.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    parser = build_parser()
    if argv[:1] == ["run"]:
        # Everything after PKG EXE belongs to the executable, --ros-args included.
        args = _parse_run(parser, argv)
    else:
        args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    try:
        return HANDLERS[args.verb](args)
    except CommandError as err:
        print(str(err), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _parse_run(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    options, rest = [], argv[1:]
    while rest and rest[0].startswith("-") and rest[0] not in ("--",):
        option = rest.pop(0)
        if option in ("-h", "--help"):
            parser.parse_args(["run", "-h"])
        options.append(option)
        if option == "--prefix" and rest:
            options.append(rest.pop(0))
    if len(rest) < 2:
        parser.parse_args(["run", *options, *rest])  # prints the usage error and exits 2
    namespace = parser.parse_args(["run", *options, rest[0], rest[1]])
    namespace.argv = rest[2:]
    return namespace


if __name__ == "__main__":
    sys.exit(main())
