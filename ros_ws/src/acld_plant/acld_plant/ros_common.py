"""Pieces every node of the testbed shares: QoS, stamps, descriptors, diagnostics, the executor.

This is shell code (it imports rclpy); the numerical cores never import it. Units are SI at
this boundary; stamps are integer nanoseconds only where messages need them.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerGuardCondition

from acld_core.contract import DIAGNOSTICS_TOPIC

#: The contract's QoS for every signal topic: reliable, keep-last 10.
SIGNAL_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
#: Writer QoS of the signal topics in lockstep. A keep-last writer drops its oldest sample for a
#: reader that has not acknowledged it yet, and a lockstep beam runs as fast as its controller
#: answers, so 10 samples are a few milliseconds of slack for a recorder the OS descheduled.
#: The depth is the writer's own (matching is on reliability and durability, which are the
#: contract's), so every contract subscriber matches as before.
LOCKSTEP_SIGNAL_QOS = QoSProfile(
    depth=2000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)


#: Environment variable that picks the executor of every node of the testbed (for comparisons);
#: unset: the events executor where the installed rclpy has it.
EXECUTOR_ENV = "ACLD_EXECUTOR"
#: The executors a node can run on, as named in /diagnostics (``executor``).
EVENTS_EXECUTOR = "events"
SINGLE_THREADED_EXECUTOR = "single_threaded"
EXECUTOR_KINDS = (EVENTS_EXECUTOR, SINGLE_THREADED_EXECUTOR)

try:  # rclpy >= 7.1.6 (Jazzy) carries the C++ events executor
    from rclpy.experimental import EventsExecutor as _EventsExecutor
except ImportError:  # pragma: no cover - an older rclpy
    _EventsExecutor = None


def events_executor_available() -> bool:
    """True when the installed rclpy has ``rclpy.experimental.events_executor``."""
    return _EventsExecutor is not None


def executor_kind(requested: str | None = None) -> str:
    """The executor the nodes run on: ``"events"`` or ``"single_threaded"``.

    Parameters
    ----------
    requested : str, optional
        ``"events"``, ``"single_threaded"`` or ``""`` (the default: the events executor where
        the installed rclpy has it). None reads :data:`EXECUTOR_ENV`.

    Returns
    -------
    str
        The events executor when asked for (or by default) and installed, else the
        single-threaded one.

    Raises
    ------
    ValueError
        ``requested`` names no executor.
    """
    if requested is None:
        requested = os.environ.get(EXECUTOR_ENV, "")
    if requested not in ("", *EXECUTOR_KINDS):
        raise ValueError(f"{EXECUTOR_ENV}={requested!r} is not one of: {', '.join(EXECUTOR_KINDS)}")
    if requested == SINGLE_THREADED_EXECUTOR or not events_executor_available():
        return SINGLE_THREADED_EXECUTOR
    return EVENTS_EXECUTOR


def make_executor(context: Context | None = None, kind: str | None = None) -> tuple[Executor, str]:
    """The executor for the nodes of ``context`` and its name (see :func:`executor_kind`).

    The events executor (C++) dispatches each subscription, service, client and timer from
    the event that made it ready; it builds no wait set. It supports no guard conditions:
    a node that runs on it creates none. Timeouts of ``spin_once`` are wall time under both
    executors; timers follow the node's clock (sim time included).

    Parameters
    ----------
    context : rclpy.context.Context, optional
        The context of the nodes to be added; rclpy's default context when None.
    kind : str, optional
        As :func:`executor_kind` (None: :data:`EXECUTOR_ENV` or the default).

    Returns
    -------
    executor : rclpy.executors.Executor
        Not started; add the nodes and spin it. Keep a reference: a node holds its executor
        by a weak reference only.
    name : str
        ``"events"`` or ``"single_threaded"``.
    """
    name = executor_kind(kind)
    if name == EVENTS_EXECUTOR:
        return _EventsExecutor(context=context), name
    return SingleThreadedExecutor(context=context), name


def executor_name(executor: object | None) -> str:
    """The name of ``executor`` as in /diagnostics: ``"events"``, ``"single_threaded"``, the
    class name of another executor, or ``"none"``."""
    if executor is None:
        return "none"
    if _EventsExecutor is not None and type(executor).__name__ == "EventsExecutor":
        return EVENTS_EXECUTOR
    if isinstance(executor, SingleThreadedExecutor):
        return SINGLE_THREADED_EXECUTOR
    return type(executor).__name__


#: Longest single turn of :func:`spin_until_shutdown`, s (a turn ends earlier after a callback).
SPIN_TURN_S = 0.5


def spin_until_shutdown(executor: Executor, context: Context, turn_s: float = SPIN_TURN_S) -> None:
    """Spin ``executor`` until ``context`` shuts down (Ctrl-C, ``rclpy.shutdown``).

    Turns of at most ``turn_s`` (s) rather than ``executor.spin()``: the events executor's
    ``spin()`` of rclpy 7.1.6 runs no timer and does not return when the context shuts down,
    while its ``spin_once`` does both. Raises ``ExternalShutdownException`` when the context
    shuts down during a turn (as ``rclpy.spin`` does).
    """
    while context.ok():
        executor.spin_once(timeout_sec=turn_s)


def close_executor(executor: Executor, node: Node | None = None) -> None:
    """Take ``node`` off ``executor`` and shut the executor down (before the node is destroyed).

    Moving a node to another executor is not supported: the events executor unregisters a
    removed node's timers and callbacks only on its next turn.
    """
    if node is not None and node in executor.get_nodes():
        executor.remove_node(node)
    executor.shutdown(timeout_sec=1.0)


def signal_publisher_qos(lockstep: bool) -> QoSProfile:
    """QoS of a signal topic's publisher: the contract's, deeper in lockstep (see above)."""
    return LOCKSTEP_SIGNAL_QOS if lockstep else SIGNAL_QOS


def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(nanoseconds: int) -> Time:
    """Integer nanoseconds to ``builtin_interfaces/Time``."""
    nanoseconds = int(nanoseconds)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def float_descriptor(
    description: str, low: float | None = None, high: float | None = None, read_only: bool = False
) -> ParameterDescriptor:
    """A double parameter descriptor; ``description`` should state the unit."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only
    )
    if low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
    return descriptor


def int_descriptor(
    description: str, low: int | None = None, high: int | None = None, read_only: bool = False
) -> ParameterDescriptor:
    """An integer parameter descriptor with an optional inclusive range."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only
    )
    if low is not None and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return descriptor


def string_descriptor(
    description: str,
    choices: Iterable[str] | None = None,
    read_only: bool = False,
    subset_of: Iterable[str] | None = None,
) -> ParameterDescriptor:
    """A string parameter descriptor; the allowed values are listed in ``additional_constraints``:
    ``choices`` for one of them, ``subset_of`` for a comma-separated list of some of them."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, description=description, read_only=read_only
    )
    if choices is not None:
        descriptor.additional_constraints = "one of: " + ", ".join(choices)
    elif subset_of is not None:
        descriptor.additional_constraints = "comma-separated subset of: " + ", ".join(subset_of)
    return descriptor


def refuse(reason: str) -> SetParametersResult:
    """The on-set callback's answer that refuses a change and says why."""
    return SetParametersResult(successful=False, reason=reason)


def accept() -> SetParametersResult:
    return SetParametersResult(successful=True)


def guard_parameter_sets(node: Node) -> None:
    """Refuse what no node of the testbed may take: a parameter ``node`` never declared (the
    empty name included) and a change of ``use_sim_time`` while it runs.

    rclpy 7.1 checks for undeclared names with ``any(names)``, so a parameter named "" slips
    through and would be created. ``use_sim_time`` is the node's timing mode (realtime, or
    lockstep on the beam's /clock), fixed at start: switched on a running realtime node it
    would stop every ROS timer (diagnostics included) until a /clock arrives. Call this after
    the node has declared all its parameters: the callback also runs for declarations.
    """
    started_with = bool(node.get_parameter("use_sim_time").value)

    def check(parameters) -> SetParametersResult:
        for parameter in parameters:
            if not parameter.name or not node.has_parameter(parameter.name):
                return refuse(f"parameter {parameter.name!r} is not declared by {node.get_name()}")
            if parameter.name == "use_sim_time" and parameter.value != started_with:
                return refuse(
                    f"use_sim_time is fixed at start ({str(started_with).lower()}): it is the node's "
                    "timing mode; restart the node with --ros-args -p use_sim_time:=... to change it"
                )
        return accept()

    node.add_on_set_parameters_callback(check)


def finite_in_range(name: str, value: float, low: float, high: float) -> str | None:
    """None when ``low <= value <= high`` and finite, else the reason to refuse it."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return f"{name} must be a number, got {type(value).__name__}"
    if not math.isfinite(value):
        return f"{name} must be finite, got {value}"
    if not low <= value <= high:
        return f"{name} = {value} is outside [{low}, {high}]"
    return None


def publisher_label(info) -> str:
    """One publisher endpoint as ``namespace/node (gid tail)``: its node's full name and the
    last 8 bytes of its endpoint GID in hex (two publishers of one node differ by the tail).

    Parameters
    ----------
    info : rclpy.topic_endpoint_info.TopicEndpointInfo
        As returned by ``Node.get_publishers_info_by_topic``.
    """
    gid_tail = "".join(f"{b:02x}" for b in info.endpoint_gid[-8:])
    return f"{info.node_namespace.rstrip('/')}/{info.node_name} ({gid_tail})"


def publisher_labels(infos: Iterable) -> list[str]:
    """:func:`publisher_label` of each endpoint of ``infos``, sorted (the diagnostics' order)."""
    return sorted(publisher_label(info) for info in infos)


class DiagnosticsPublisher:
    """Publishes one DiagnosticStatus per node on /diagnostics at a fixed wall rate.

    Every status carries the key ``executor``: the executor that spins the node
    (:func:`executor_name`), after the node's own values.
    """

    def __init__(
        self, node: Node, collect: Callable[[], tuple[int, str, Mapping[str, object]]], period_s=1.0
    ):
        """``collect()`` returns (level, message, values) where level is a DiagnosticStatus level."""
        self._node = node
        self._collect = collect
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = node.create_timer(period_s, self.publish)

    def publish(self) -> None:
        level, message, values = self._collect()
        values = {**values, "executor": executor_name(self._node.executor)}
        status = DiagnosticStatus(
            level=bytes([level]) if isinstance(level, int) else level,
            name=f"{self._node.get_name()}",
            message=message,
            hardware_id="acld-testbed",
            values=[KeyValue(key=str(k), value=_format_value(v)) for k, v in values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)


def _format_value(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class SubscriptionWaiter:
    """Waits on a few subscriptions only and hands their messages to their callbacks.

    For lockstep loops: an executor's wait set holds every entity of the node (six parameter
    services, timers, guard conditions) and is rebuilt on each ``spin_once``, which costs
    several times more than waiting on the one or two subscriptions a step needs. This waits
    on those alone, the way ``rclpy.wait_for_message`` does; the loop then gives the executor
    a turn (``spin_once(timeout_sec=0)``) now and then for parameters and timers. A message may
    be taken by either, and runs the subscription's own callback in both cases.

    Under the single-threaded executor this saves the wait-set rebuild. It works under the
    events executor too (used by loops that must see one subscription's message before they
    go on): that executor queues one event per message and, when it finds the message taken
    already, takes nothing and calls nothing. A node spun by :func:`spin_waiting_on` on the
    events executor needs no waiter: there is no wait set to rebuild.
    """

    def __init__(self, node: Node, subscriptions: list) -> None:
        self._subscriptions = subscriptions
        self._wait_set = _rclpy.WaitSet(len(subscriptions), 1, 0, 0, 0, 0, node.context.handle)
        self._sigint = SignalHandlerGuardCondition(context=node.context)

    def wait(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` (s) and dispatch every message that is ready."""
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription in self._subscriptions:
            wait_set.add_subscription(subscription.handle)
        wait_set.add_guard_condition(self._sigint.handle)
        wait_set.wait(max(0, int(timeout_s * 1e9)))
        ready = wait_set.get_ready_entities("subscription")
        if not ready:
            return
        for subscription in self._subscriptions:
            if subscription.handle.pointer in ready:
                while True:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                    if taken is None:
                        break
                    subscription.callback(taken[0])

    def close(self) -> None:
        self._sigint.destroy()


def spin_waiting_on(node: Node, subscriptions: list | None, turn_period_s: float) -> None:
    """Spin ``node`` until shutdown on the executor of :func:`make_executor`.

    On the events executor, a plain spin (each message is dispatched from its own event, no
    wait set). On the single-threaded executor with ``subscriptions``, wait on those alone
    (see :class:`SubscriptionWaiter`) and give the executor one turn at most every
    ``turn_period_s`` (s) for parameter services and timers; without, a plain spin.
    """
    executor, kind = make_executor(node.context)
    executor.add_node(node)
    waiter = SubscriptionWaiter(node, subscriptions) if subscriptions and kind != EVENTS_EXECUTOR else None
    try:
        if waiter is None:
            spin_until_shutdown(executor, node.context)
            return
        next_turn = 0.0
        while node.context.ok():
            waiter.wait(turn_period_s)
            now = time.monotonic()
            if now >= next_turn:
                next_turn = now + turn_period_s
                executor.spin_once(timeout_sec=0.0)
    finally:
        close_executor(executor, node)
        if waiter is not None:
            waiter.close()


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Run one node until Ctrl-C or external shutdown, both treated as normal exits.

    A node that cannot start (bad parameters, unreadable files, an unknown
    :data:`EXECUTOR_ENV`) raises during ``factory``; its message is printed and the exit code
    is 2. The node is spun on the executor of :func:`make_executor`. A node that drives its own
    loop (the beam, the player) provides a ``spin_forever()`` method, which is called instead
    and makes its executor itself (:func:`make_executor`, :func:`spin_waiting_on`): a node
    must be added to one executor only, as the events executor keeps the timers and callbacks
    of a node removed from it until it spins again.
    """
    # rclpy 7.1 (Jazzy wheels) has no context-manager init; shut down explicitly instead.
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    executor = None
    try:
        try:
            executor_kind()  # an unknown ACLD_EXECUTOR is refused before the node starts
            node = factory()
        except (ValueError, OSError, RuntimeError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        spin_forever = getattr(node, "spin_forever", None)
        if callable(spin_forever):
            spin_forever()
        else:
            executor, _ = make_executor(node.context)
            executor.add_node(node)
            spin_until_shutdown(executor, node.context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            if executor is not None:
                close_executor(executor, node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
