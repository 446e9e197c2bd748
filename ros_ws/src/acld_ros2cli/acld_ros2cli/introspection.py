"""Graph introspection shared by the verbs that look at the ROS graph: a short-lived hidden
node (:class:`GraphProbe`), discovery waits, node names, and the list verbs' output."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence

from acld_ros2cli.command import CommandError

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


class GraphProbe:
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

    def __enter__(self) -> GraphProbe:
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


def node_names(graph: GraphProbe, include_hidden: bool = False) -> list[str]:
    own = graph.node.get_name()
    return sorted(
        _full_name(namespace, name)
        for name, namespace in graph.node.get_node_names_and_namespaces()
        if name != own and name and (include_hidden or not name.startswith(HIDDEN_PREFIX))
    )


def wait_for_node(graph: GraphProbe, full_name: str, timeout: float, include_hidden: bool = False) -> None:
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
    graph: GraphProbe,
    args: argparse.Namespace,
    entries: Callable[[], Iterable[tuple[str, Sequence[str]]]],
    count: bool,
    show_types: bool = False,
    warn_duplicates: bool = False,
) -> int:
    """``node list``, ``topic list`` and ``service list``: watch the graph settle (at least
    ``--spin-time``, see :meth:`GraphProbe.settle`), then print the sorted ``entries()``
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


def wait_for_types(graph: GraphProbe, listing: Callable[[], Iterable], name: str, wait: float) -> list[str]:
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


def add_spin_time_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--spin-time",
        type=float,
        default=None,
        help=f"Spin time in seconds to wait for discovery (default: at least {DISCOVERY_MIN_S} s, "
        f"until nothing changed for {DISCOVERY_QUIET_S} s)",
    )
