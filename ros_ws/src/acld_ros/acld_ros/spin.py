"""The executor every node of the testbed runs on, and how a node is spun and stopped.

The events executor where the installed rclpy has it (:data:`EXECUTOR_ENV` picks one for a
comparison), the single-threaded executor otherwise; :func:`run_node` is every node's ``main``.
Shell code (rclpy); the numerical cores never import it.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerGuardCondition

from acld_core.contract import TIP_TOPIC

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


#: Poll period of :func:`spin_until`, s: how late a graph change is seen at most.
GRAPH_POLL_S = 0.02


def spin_until(
    executor: Executor, context: Context, ready: Callable[[], bool], poll_s: float = GRAPH_POLL_S
) -> bool:
    """Spin ``executor`` (services, timers) until ``ready()`` holds; False if shut down first.

    For conditions on the ROS graph (publishers, subscriptions), which change in the DDS
    threads without an event for the executor: ``ready`` is asked after every turn of at most
    ``poll_s`` (s).
    """
    while context.ok():
        if ready():
            return True
        executor.spin_once(timeout_sec=poll_s)
    return False


def laser_subscriptions(node: Node) -> tuple[int, int]:
    """(reliable, all) subscriptions of the laser topic in ``node``'s view of the graph.

    The takers of the lockstep start (:mod:`acld_core.lockstep`) are the reliable ones: the
    live view reads the laser topic best effort, and only while someone watches, so it must not
    stand in for a taker that is not matched yet.
    """
    infos = node.get_subscriptions_info_by_topic(TIP_TOPIC)
    return sum(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE for info in infos), len(infos)


def laser_start_ready(node: Node, count: int) -> Callable[[], bool]:
    """The condition of rule 2 of :mod:`acld_core.lockstep`: ``node`` sees ``count`` reliable
    subscriptions of the laser topic (its own, created later, not among them)."""
    return lambda: laser_subscriptions(node)[0] >= count


def close_executor(executor: Executor, node: Node | None = None) -> None:
    """Take ``node`` off ``executor`` and shut the executor down (before the node is destroyed).

    Moving a node to another executor is not supported: the events executor unregisters a
    removed node's timers and callbacks only on its next turn.
    """
    if node is not None and node in executor.get_nodes():
        executor.remove_node(node)
    executor.shutdown(timeout_sec=1.0)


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
        self._context = node.context
        self._subscriptions = list(subscriptions)
        self._wait_set = _rclpy.WaitSet(len(subscriptions), 1, 0, 0, 0, 0, node.context.handle)
        self._sigint = SignalHandlerGuardCondition(context=node.context)

    def add(self, subscription) -> None:
        """Wait on ``subscription`` too from the next :meth:`wait` (a subscription created late)."""
        self._subscriptions.append(subscription)
        self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 1, 0, 0, 0, 0, self._context.handle)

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


def spin_waiting_on(
    node: Node,
    subscriptions: list | Callable[[], list | None] | None,
    turn_period_s: float,
    ready: Callable[[], bool] | None = None,
) -> None:
    """Spin ``node`` until shutdown on the executor of :func:`make_executor`.

    On the events executor, a plain spin (each message is dispatched from its own event, no
    wait set). On the single-threaded executor with ``subscriptions``, wait on those alone
    (see :class:`SubscriptionWaiter`) and give the executor one turn at most every
    ``turn_period_s`` (s) for parameter services and timers; without, a plain spin.

    With ``ready``, the executor first spins until ``ready()`` holds (:func:`spin_until`); a
    callable ``subscriptions`` is called then, and creates and returns the subscriptions (the
    deferred start of :mod:`acld_core.lockstep`).
    """
    executor, kind = make_executor(node.context)
    executor.add_node(node)
    waiter = None
    try:
        if ready is not None and not spin_until(executor, node.context, ready):
            return
        if callable(subscriptions):
            subscriptions = subscriptions()
        if subscriptions and kind != EVENTS_EXECUTOR:
            waiter = SubscriptionWaiter(node, subscriptions)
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
