"""The fallback ``ros2`` command for environments without ros2cli (the PyPI ROS 2 wheels).

Wherever the real ros2cli is importable this module hands over to it untouched. Otherwise it
implements, on rclpy and the ament index, the same command lines for the verbs the testbed
needs: ``run``, ``pkg``, ``node``, ``topic``, ``service``, ``param``, ``interface`` and ``bag``
(the last one through ``acld_identification.bag_cli``). Options, defaults and output formats
follow ros2cli's (Jazzy) so scripts work with both; docs/ros2-cli.md lists them.
"""

from __future__ import annotations

import argparse
import array
import importlib
import importlib.util
import itertools
import math
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
    get_packages_with_prefixes,
    get_resource,
    get_resources,
)

from acld_bringup.parent_death import tie_to_parent

VERBS = {
    "run": "Run a package specific executable",
    "pkg": "Various package related sub-commands (list, executables, prefix)",
    "node": "Various node related sub-commands (list, info)",
    "topic": "Various topic related sub-commands (list, echo, hz, info, type, pub)",
    "service": "Various service related sub-commands (list, type, call)",
    "param": "Various param related sub-commands (list, get, set, dump, load, describe)",
    "interface": "Show information about ROS interfaces (list, show)",
    "bag": "Various rosbag related sub-commands (record, play, info, reindex)",
    "security": "Whether the middleware supports DDS-Security (check); sros2 verbs explain why not",
}


class CommandError(Exception):
    """A command-line error: printed on stderr, exit code 1."""


# ------------------------------------------------------------------------------------------
# packages and executables (ament index)


def package_prefix(package: str) -> str:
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
        command = shlex.split(args.prefix) + command
    parent = os.getpid()

    def own_group_tied_to_parent() -> None:
        # In the child, before exec (this process has no threads): its own process group, so
        # every signal reaches it exactly once, through this process; and death with this
        # process, so no node outlives a killed `ros2 run`.
        os.setpgid(0, 0)
        tie_to_parent(parent, signal.SIGKILL)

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

#: A participant that missed this process's first announcements is seen at its own next
#: periodic announcement, up to Fast DDS's announcement period (3 s) later: list-type verbs
#: watch the graph at least this long before they answer, s.
DISCOVERY_MIN_S = 3.5
#: ... and until nothing has changed for this long, s.
DISCOVERY_QUIET_S = 1.0
#: ... but never longer than this, s.
DISCOVERY_LIMIT_S = 10.0
#: ``topic pub`` with reliable QoS: longest wait for every matched subscriber's acknowledgement
#: before the command exits, s.
PUB_ACK_WAIT_S = 2.0
#: Verbs aimed at one node (node info, param ...): default longest wait for it to be seen, s.
#: A fresh participant on a loaded machine can need more than 5 s to discover a node.
NODE_WAIT_S = DISCOVERY_LIMIT_S
#: rclpy's hidden-name prefix (ros2cli leaves hidden nodes, topics and services out).
HIDDEN_PREFIX = "_"


def is_hidden(name: str) -> bool:
    return any(part.startswith(HIDDEN_PREFIX) for part in name.split("/"))


class GraphNode:
    """A short-lived, hidden rclpy node for one command."""

    def __init__(self):
        import rclpy

        from acld_ros.spin import close_executor, make_executor

        self._rclpy = rclpy
        self._close_executor = close_executor
        rclpy.init(args=[])
        self.node = rclpy.create_node(f"_ros2cli_fallback_{os.getpid()}", start_parameter_services=False)
        self.executor, _ = make_executor(self.node.context)
        self.executor.add_node(self.node)
        self._started = time.monotonic()

    def settle(self, snapshot, minimum_s: float = DISCOVERY_MIN_S, quiet_s: float = DISCOVERY_QUIET_S):
        """Spin until at least ``minimum_s`` since start and ``snapshot()`` unchanged for
        ``quiet_s`` (discovery is gradual), at most DISCOVERY_LIMIT_S; the last snapshot."""
        last, stable_since = snapshot(), time.monotonic()
        while True:
            now = time.monotonic()
            if now - self._started >= DISCOVERY_LIMIT_S:
                return last
            if now - self._started >= minimum_s and now - stable_since >= quiet_s:
                return last
            self.spin_for(0.05)
            current = snapshot()
            if current != last:
                last, stable_since = current, time.monotonic()

    def graph_snapshot(self):
        """Nodes with their publishers: participants are discovered before their endpoints,
        and every ROS node publishes /rosout, so a node without publishers is still coming."""
        entries = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            if name == self.node.get_name():
                continue
            try:
                publishers = len(self.node.get_publisher_names_and_types_by_node(name, namespace))
            except Exception:  # the node vanished between the two calls
                publishers = 0
            entries.append((namespace, name, publishers > 0))
        return tuple(sorted(entries))

    def settle_graph(self, minimum_s: float = DISCOVERY_MIN_S) -> None:
        self.settle(self.graph_snapshot, minimum_s)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, done, timeout: float | None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not done():
            if deadline is not None and time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        self._close_executor(self.executor, self.node)
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def __enter__(self) -> GraphNode:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def absolute_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def _full_name(namespace: str, name: str) -> str:
    return ("/" if namespace == "/" else namespace + "/") + name


def split_node_name(full_name: str) -> tuple[str, str]:
    """``/ns/name`` -> (``name``, ``/ns``)."""
    namespace, _, name = absolute_name(full_name).rpartition("/")
    return name, namespace or "/"


def node_names(graph: GraphNode, include_hidden: bool = False) -> list[str]:
    own = graph.node.get_name()
    return sorted(
        _full_name(namespace, name)
        for name, namespace in graph.node.get_node_names_and_namespaces()
        if name != own and name and (include_hidden or not name.startswith(HIDDEN_PREFIX))
    )


def wait_for_node(graph: GraphNode, full_name: str, timeout: float, include_hidden: bool = False) -> None:
    """Until the node is in the graph with its endpoints (a CommandError after ``timeout``)."""
    name, namespace = split_node_name(full_name)

    def known() -> bool:
        if full_name not in node_names(graph, include_hidden=True):
            return False
        try:
            return bool(graph.node.get_publisher_names_and_types_by_node(name, namespace))
        except Exception:
            return False

    if not graph.spin_until(known, timeout):
        raise CommandError("Node not found")


def list_verb(
    graph: GraphNode,
    args: argparse.Namespace,
    entries: Callable[[], Iterable[tuple[str, Sequence[str]]]],
    count: bool,
    show_types: bool = False,
    warn_duplicates: bool = False,
) -> int:
    """``node list``, ``topic list`` and ``service list``: watch the graph settle (at least
    ``--spin-time``, see :meth:`GraphNode.settle`), then print the sorted ``entries()``
    (name, types) one a line, with their types (``-t``), or only their number (``-c``)."""
    graph.settle_graph(DISCOVERY_MIN_S if args.spin_time is None else args.spin_time)
    listed = sorted(entries())
    if count:
        print(len(listed))
        return 0
    names = [name for name, _ in listed]
    if warn_duplicates and len(set(names)) < len(names):
        print(
            "WARNING: Be aware that there are nodes in the graph that share an exact "
            "name, which can have unintended side effects.",
            file=sys.stderr,
        )
    for name, types in listed:
        print(f"{name} [{', '.join(types)}]" if show_types else name)
    return 0


def wait_for_types(graph: GraphNode, listing: Callable[[], Iterable], name: str, wait: float) -> list[str]:
    """The types of ``name`` in ``listing()`` (the graph's (name, types) pairs of topics or
    services), waiting up to ``wait`` s for it to be discovered; [] if it is not."""
    deadline = time.monotonic() + wait
    while True:
        types = dict(listing()).get(name)
        if types:
            return list(types)
        if time.monotonic() > deadline:
            return []
        graph.spin_for(0.05)


def cmd_node(args: argparse.Namespace) -> int:
    with GraphNode() as graph:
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


# ------------------------------------------------------------------------------------------
# messages as ros2cli shows and fills them (rosidl_runtime_py's conventions)


def import_interface(type_name: str, kind: str = "msg"):
    """``pkg/msg/Type`` (or ``pkg/Type``) to the Python class; ``kind`` is msg or srv."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(parts):
        raise CommandError(f"The passed {'message' if kind == 'msg' else 'service'} type is invalid")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError, ValueError) as err:
        raise CommandError(f"The passed {'message' if kind == 'msg' else 'service'} type is invalid") from err


def import_message(type_name: str):
    return import_interface(type_name, "msg")


def _abbreviated(value, field_type) -> str:
    from rosidl_parser import definition

    item = field_type.value_type
    if isinstance(item, definition.BasicType):
        item_name = item.typename
    elif isinstance(item, definition.AbstractWString):
        item_name = "wstring"
    elif isinstance(item, definition.AbstractString):
        item_name = "string"
    elif isinstance(item, definition.NamespacedType):
        item_name = "/".join(item.namespaced_name())
    else:
        item_name = "unknown"
    if isinstance(field_type, definition.Array):
        return f"<array type: {item_name}[{field_type.size}]>"
    if isinstance(field_type, definition.BoundedSequence):
        return f"<sequence type: {item_name}[{field_type.maximum_size}], length: {len(value)}>"
    return f"<sequence type: {item_name}, length: {len(value)}>"


def message_to_ordered(
    message, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
):
    """A message as nested OrderedDicts of plain values (field order kept)."""
    out = OrderedDict()
    for (name, _), field_type in zip(
        message.get_fields_and_field_types().items(), message.SLOT_TYPES, strict=True
    ):
        out[name] = _plain(getattr(message, name), field_type, truncate_length, no_arr, no_str)
    return out


def _plain(value, field_type, truncate_length, no_arr, no_str):
    import numpy

    if isinstance(value, bytes):
        text = "".join(chr(c) for c in value[:truncate_length] if True)
        return text + "..." if truncate_length is not None and len(value) > truncate_length else text
    if isinstance(value, str):
        if no_str:
            return f"<string length: <{len(value)}>>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        if no_arr and field_type is not None:
            return _abbreviated(value, field_type)
        kind = tuple if isinstance(value, tuple) else list
        items = list(value)
        cut = truncate_length is not None and len(items) > truncate_length
        if cut:
            items = items[:truncate_length]
        items = [_plain(item, None, truncate_length, no_arr, no_str) for item in items]
        return kind([*items, "..."] if cut else items)
    if isinstance(value, numpy.number):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return message_to_ordered(value, truncate_length, no_arr, no_str)


def _yaml_dumper():
    import yaml

    class Dumper(yaml.Dumper):
        pass

    def ordered(dumper, data):
        return yaml.nodes.MappingNode(
            "tag:yaml.org,2002:map",
            [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()],
        )

    Dumper.add_representer(OrderedDict, ordered)
    return Dumper


def message_to_yaml(
    message, truncate_length: int | None = None, no_arr=False, no_str=False, flow_style=False
):
    """A message as YAML, as ``ros2 topic echo`` prints it (block style, field order)."""
    import yaml

    return yaml.dump(
        message_to_ordered(message, truncate_length, no_arr, no_str),
        Dumper=_yaml_dumper(),
        allow_unicode=True,
        width=sys.maxsize,
        default_flow_style=flow_style,
    )


def message_to_csv(message, truncate_length: int | None = None, no_arr=False, no_str=False) -> str:
    """A message as ``ros2 topic echo --csv`` prints it: the values, comma-separated."""
    import numpy

    def text(value, field_type=None) -> str:
        if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
            if no_arr and field_type is not None:
                return _abbreviated(value, field_type)
            parts = []
            for index, item in enumerate(value):
                if truncate_length is not None and index >= truncate_length:
                    parts.append("...")
                    break
                parts.append(text(item))
            return ",".join(parts)
        if isinstance(value, (bool, bytes, float, int, str, numpy.number)):
            if no_str and isinstance(value, str):
                value = f"<string length: <{len(value)}>>"
            elif (
                isinstance(value, (bytes, str))
                and truncate_length is not None
                and len(value) > truncate_length
            ):
                value = value[:truncate_length] + (b"..." if isinstance(value, bytes) else "...")
            return str(value)
        return message_to_csv(value, truncate_length, no_arr, no_str)

    return ",".join(
        text(getattr(message, name), field_type)
        for name, field_type in zip(message.get_fields_and_field_types(), message.SLOT_TYPES, strict=True)
    )


def set_message_fields(message, values, node=None) -> list:
    """Fill ``message`` from a mapping (as ``ros2 topic pub`` and ``ros2 service call`` do).

    Nested messages take mappings, sequences of messages take lists of mappings; a primitive
    is converted to the field's type. A ``builtin_interfaces/Time`` given as ``now`` and a
    ``std_msgs/Header`` given as ``auto`` are stamped at each publication: the returned list
    holds their setters (each takes a ``builtin_interfaces/msg/Time``).
    """
    from rosidl_parser import definition

    if values is None:
        return []
    if not isinstance(values, dict):
        raise CommandError(f"The passed value needs to be a dictionary in YAML format, got {values!r}")
    fields = dict(zip(message.get_fields_and_field_types(), message.SLOT_TYPES, strict=True))
    setters: list = []
    for name, value in values.items():
        if name not in fields:
            raise CommandError(
                f"Failed to populate field: {type(message).__name__} has no field {name!r} "
                f"(fields: {', '.join(fields)})"
            )
        field_type = fields[name]
        current = getattr(message, name)
        if isinstance(field_type, definition.NamespacedType):
            qualified = "/".join(field_type.namespaced_name())
            if qualified == "builtin_interfaces/msg/Time" and value == "now":
                setters.append(lambda stamp, m=message, n=name: setattr(m, n, stamp))
                continue
            if qualified == "std_msgs/msg/Header" and value == "auto":
                setters.append(lambda stamp, h=current: setattr(h, "stamp", stamp))
                continue
            setters += set_message_fields(current, value, node)
            continue
        if isinstance(field_type, definition.AbstractNestedType) and isinstance(
            field_type.value_type, definition.NamespacedType
        ):
            if not isinstance(value, list):
                raise CommandError(f"Failed to populate field: {name} takes a list, got {value!r}")
            module = importlib.import_module(".".join(field_type.value_type.namespaces))
            item_class = getattr(module, field_type.value_type.name)
            items = []
            for item_values in value:
                item = item_class()
                setters += set_message_fields(item, item_values, node)
                items.append(item)
            value = items
        elif isinstance(current, (bool, int, float, str)) and not isinstance(value, type(current)):
            try:
                value = type(current)(value)
            except (TypeError, ValueError) as err:
                raise CommandError(f"Failed to populate field: {name}: {err}") from err
        try:
            setattr(message, name, value)
        except (AssertionError, TypeError, ValueError) as err:
            raise CommandError(f"Failed to populate field: {name} = {value!r}: {err}") from err
    return setters


def load_values(text: str):
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise CommandError(f"The passed value is not valid YAML: {err}") from err


def topic_types(graph: GraphNode, topic: str, wait: float) -> list[str]:
    """The types of ``topic``, waiting up to ``wait`` s for it to be discovered."""
    return wait_for_types(graph, graph.node.get_topic_names_and_types, topic, wait)


def subscription_qos(graph: GraphNode, topic: str, depth: int = 10):
    """A QoS compatible with every publisher of ``topic`` (as ros2 topic echo chooses)."""
    from acld_ros.topics import matching_qos

    return matching_qos(graph.node.get_publishers_info_by_topic(topic), depth)


def cmd_topic(args: argparse.Namespace) -> int:
    with GraphNode() as graph:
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


def _topic_info(graph: GraphNode, args: argparse.Namespace) -> int:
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


def _echo(graph: GraphNode, args: argparse.Namespace, message_class) -> int:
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


def _hz(graph: GraphNode, args: argparse.Namespace, message_class) -> int:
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


def _pub(graph: GraphNode, args: argparse.Namespace) -> int:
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


# ------------------------------------------------------------------------------------------
# services


def cmd_service(args: argparse.Namespace) -> int:
    with GraphNode() as graph:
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


# ------------------------------------------------------------------------------------------
# parameters over the standard services (rclpy's AsyncParameterClient and parameter helpers)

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


def _parameter_client(graph: GraphNode, node_name: str, timeout: float):
    from rclpy.parameter_client import AsyncParameterClient

    wait_for_node(graph, node_name, timeout, include_hidden=True)
    client = AsyncParameterClient(graph.node, node_name)
    if not client.wait_for_services(timeout_sec=timeout):
        raise CommandError(f"Wait for service timed out waiting for parameter services for node {node_name}")
    return client


def _result(graph: GraphNode, send, what: str, timeout: float):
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


def _set_result(graph: GraphNode, client, send, what: str, timeout: float):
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
    with GraphNode() as graph:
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


# ------------------------------------------------------------------------------------------
# interfaces


def interface_path(type_name: str) -> str:
    """The installed ``.msg``/``.srv``/``.action`` file of ``pkg/kind/Type``."""
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise CommandError(f"Invalid name '{type_name}'. Expected three parts separated by '/'")
    package, kind, name = parts
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError as err:
        raise CommandError(f"Unknown package '{package}'") from err
    path = os.path.join(share, kind, f"{name}.{kind}")
    if not os.path.isfile(path):
        raise CommandError(f"Could not find the interface '{path}'")
    return path


def _show_interface(type_name: str, comments: bool, nested_comments: bool, indent: int) -> None:
    from rosidl_adapter.parser import (
        ACTION_REQUEST_RESPONSE_SEPARATOR,
        SERVICE_REQUEST_RESPONSE_SEPARATOR,
        parse_message_string,
    )

    package, _, name = type_name.split("/")
    with open(interface_path(type_name), encoding="utf-8") as handle:
        lines = [line.rstrip() for line in handle]
    for text in lines:
        nested = None
        if text not in (SERVICE_REQUEST_RESPONSE_SEPARATOR, ACTION_REQUEST_RESPONSE_SEPARATOR):
            spec = parse_message_string(pkg_name=package, msg_name=name, message_string=text)
            is_comment = bool(spec.annotations.get("comment")) and not spec.fields and not spec.constants
            entry = (spec.fields or spec.constants or [None])[0]
            trailing = entry.annotations.get("comment") if entry is not None else None
            if spec.fields and "/" in str(spec.fields[0].type):
                nested_type = str(spec.fields[0].type)
                nested_type = nested_type.split("[", 1)[0] if spec.fields[0].type.is_array else nested_type
                nested = nested_type.replace("/", "/msg/")
            if not comments:
                if not text or is_comment:
                    continue
                if trailing:
                    text = text[: text.find(trailing[0]) - 1].strip()
        print("\t" * indent + text if text else "")
        if nested:
            _show_interface(nested, nested_comments, nested_comments, indent + 1)


def cmd_interface(args: argparse.Namespace) -> int:
    if args.interface_verb == "show":
        type_name = args.type
        if type_name == "-":
            type_name = sys.stdin.readline().strip()
        _show_interface(type_name, not args.no_comments, args.all_comments, 0)
        return 0
    kinds = {"msg": "Messages", "srv": "Services", "action": "Actions"}
    found: dict[str, list[str]] = {kind: [] for kind in kinds}
    for package in sorted(get_resources("rosidl_interfaces")):
        content, _ = get_resource("rosidl_interfaces", package)
        for line in content.splitlines():
            kind, _, file_name = line.partition("/")
            stem, dot, extension = file_name.rpartition(".")
            if kind in kinds and dot and extension == kind:
                found[kind].append(f"{package}/{kind}/{stem}")
    wanted = [
        kind
        for kind, flag in (("msg", args.only_msgs), ("srv", args.only_srvs), ("action", args.only_actions))
        if flag
    ]
    for kind in wanted or list(kinds):
        print(f"{kinds[kind]}:")
        for name in sorted(found[kind]):
            print(f"    {name}")
    return 0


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


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from err
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from err
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def _spin_time_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--spin-time",
        type=float,
        default=None,
        help=f"Spin time in seconds to wait for discovery (default: at least {DISCOVERY_MIN_S} s, "
        f"until nothing changed for {DISCOVERY_QUIET_S} s)",
    )


def _timeout_argument(parser: argparse.ArgumentParser, default: float, text: str) -> None:
    parser.add_argument("--timeout", metavar="N", type=_positive_float, default=default, help=text)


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
    node_list.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    node_list.add_argument(
        "-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered"
    )
    _spin_time_argument(node_list)
    node_info = node.add_parser("info", help="Output information about a node")
    node_info.add_argument("node_name", help="Node name to request information")
    node_info.add_argument(
        "--include-hidden", action="store_true", help="Display hidden topics, services, and actions as well"
    )
    _timeout_argument(
        node_info, NODE_WAIT_S, "Wait for N seconds until the node is discovered (default %(default)s)"
    )

    topic = verbs.add_parser("topic", help=VERBS["topic"]).add_subparsers(dest="topic_verb", required=True)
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
    _spin_time_argument(topic_list)
    topic_type = topic.add_parser("type", help="Print a topic's type")
    topic_type.add_argument("topic_name", help="Name of the ROS topic to get type (e.g. '/chatter')")
    _timeout_argument(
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
    _spin_time_argument(topic_info)
    _timeout_argument(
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
        type=_non_negative_int,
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
        type=_positive_float,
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
        type=_positive_float,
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
        "-t", "--times", type=_non_negative_int, default=0, help="Publish this number of times and then exit"
    )
    pub.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=_non_negative_int,
        default=None,
        help="Wait until finding the specified number of matching subscriptions. Defaults to 1 when "
        'using "-1"/"--once"/"--times", otherwise defaults to 0.',
    )
    pub.add_argument(
        "--max-wait-time-secs",
        type=_positive_float,
        default=None,
        help="This sets the maximum wait time in seconds if --wait-matching-subscriptions is "
        "set. By default, this flag is not set meaning the subscriber will wait "
        "endlessly.",
    )
    pub.add_argument(
        "--keep-alive",
        metavar="N",
        type=_positive_float,
        default=0.1,
        help="Keep publishing node alive for N seconds after the last msg (default: 0.1)",
    )
    pub.add_argument(
        "--qos-depth",
        metavar="N",
        type=_non_negative_int,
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

    service = verbs.add_parser("service", help=VERBS["service"]).add_subparsers(
        dest="service_verb", required=True
    )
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
    _spin_time_argument(service_list)
    service_type = service.add_parser("type", help="Output a service's type")
    service_type.add_argument(
        "service_name", help="Name of the ROS service to get type (e.g. '/talker/list_parameters')"
    )
    _timeout_argument(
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

    param = verbs.add_parser("param", help=VERBS["param"]).add_subparsers(dest="param_verb", required=True)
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
        _timeout_argument(
            sub, NODE_WAIT_S, "Wait for N seconds until node becomes available (default %(default)s sec)"
        )

    interface = verbs.add_parser("interface", help=VERBS["interface"]).add_subparsers(
        dest="interface_verb", required=True
    )
    interface_list = interface.add_parser("list", help="List all interface types available")
    interface_list.add_argument(
        "-m", "--only-msgs", action="store_true", help="Print out only the message types"
    )
    interface_list.add_argument(
        "-s", "--only-srvs", action="store_true", help="Print out only the service types"
    )
    interface_list.add_argument(
        "-a", "--only-actions", action="store_true", help="Print out only the action types"
    )
    show = interface.add_parser("show", help="Output the interface definition")
    comments = show.add_mutually_exclusive_group()
    comments.add_argument(
        "--all-comments",
        action="store_true",
        help="Show all comments, including for nested interface definitions",
    )
    comments.add_argument("--no-comments", action="store_true", help="Show no comments or whitespace")
    show.add_argument(
        "type",
        help="Show an interface definition (e.g. 'example_interfaces/msg/String'). Passing '-' "
        "reads the argument from stdin.",
    )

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
    "service": cmd_service,
    "param": cmd_param,
    "interface": cmd_interface,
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
