"""The executor every node of the testbed runs on, and how nodes are spun and stopped.

The events executor where the installed rclpy has it (:data:`EXECUTOR_ENV` picks one for a
comparison), the single-threaded executor otherwise.

Every node is composable: it is constructed into a context someone else initialized and added
to an executor it does not own; none calls ``rclpy.init``, ``spin`` or ``shutdown``.
:func:`run_nodes` is the one runner: it initializes the context, constructs the nodes, spins
them together on one executor (:func:`spin_nodes`) and stops them in order
(:func:`close_nodes`). :func:`run_node` (one node) is every node's ``main``; a container
(``ros2 run acld_bringup compose``) runs several. A node whose work is a loop rather than
callbacks (the beam's sample clock, the player) offers a cooperative :data:`step <Step>`
instead of a loop of its own, so that several such nodes and any number of callback nodes
share one thread.

Shell code (rclpy); the numerical cores never import it.
"""

from __future__ import annotations

import gc
import os
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerGuardCondition, SignalHandlerOptions

from acld_core.contract import TIP_TOPIC
from acld_core.stop_signals import StopSignals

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


#: How long a node that has nothing due asks the runner to spin before its next step, s (the
#: runner's own turns are shorter: :data:`STOP_POLL_S`).
SPIN_TURN_S = 0.5
#: Poll period of conditions on the ROS graph (publishers, subscriptions), which change in the
#: DDS threads without an event for the executor, s: how late a graph change is seen at most.
GRAPH_POLL_S = 0.02


def spin_until_shutdown(executor: Executor, context: Context, turn_s: float = SPIN_TURN_S) -> None:
    """Spin ``executor`` until ``context`` shuts down (for a process of one node that needs no
    :func:`run_nodes`: the benchmarks' ping-pong).

    Turns of at most ``turn_s`` (s) rather than ``executor.spin()`` (see :func:`spin_nodes`).
    Raises ``ExternalShutdownException`` when the context shuts down during a turn (as
    ``rclpy.spin`` does).
    """
    while context.ok():
        executor.spin_once(timeout_sec=turn_s)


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

    For a callback that must keep answering one subscription while it waits for something
    else (the controller answers samples while a parameter change is checked off the sample
    path): it waits on those subscriptions alone, the way ``rclpy.wait_for_message`` does,
    without re-entering the executor. A message may be taken by either, and runs the
    subscription's own callback in both cases: the events executor queues one event per
    message and, when it finds the message taken already, takes nothing and calls nothing.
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


def start_when(
    node: Node, ready: Callable[[], bool], start: Callable[[], object], poll_s: float = GRAPH_POLL_S
) -> None:
    """Call ``start()`` once, from the executor, at the first poll at which ``ready()`` holds.

    The deferred start of :mod:`acld_core.lockstep` (rule 2: a writer created once every reader
    is seen) as a timer on the steady clock every ``poll_s`` (s), so that it runs on whatever
    executor spins ``node``, beside the other nodes of its process. Steady, not the node's
    clock: under sim time no ``/clock`` ticks before the start.
    """
    timer = None

    def poll() -> None:
        if timer is None or timer.is_canceled() or not ready():
            return
        timer.cancel()
        start()

    timer = node.create_timer(poll_s, poll, clock=Clock(clock_type=ClockType.STEADY_TIME))


#: A node's cooperative step (its ``step`` method, called by :func:`spin_nodes` between two
#: executor turns): it does what is due now without blocking and returns the longest time (s)
#: the executor may then spin before the next call (0: at once), or None when the node has
#: finished its work (the player after its bag, a recorder whose disk failed).
Step = Callable[[], "float | None"]

#: Longest executor turn of :func:`spin_nodes`, s: how late a stop request is seen at most.
STOP_POLL_S = 0.1


def spin_nodes(executor: Executor, nodes: Sequence[Node], stop: StopSignals | None = None) -> None:
    """Spin ``nodes`` (added to ``executor`` already) until a stop, a shutdown or a node's end.

    Between two executor turns each node's ``step()`` (:data:`Step`), if it has one, is called;
    the turn then lasts the shortest wait they returned (at most :data:`STOP_POLL_S`). Returns
    when ``stop`` is requested, the context shuts down, or a step returned None.

    A turn is one ``spin_once``: it ends after a callback, so a step sees each message's effect
    at once. A node whose work follows its messages does it in their callbacks (the lockstep
    beam takes its next step in the callback of the input that answered the last one). Turns
    of the events executor that run every callback within the wait
    (``spin_until_future_complete``) were tried and dropped: under lockstep's unbroken stream
    of callbacks such a turn never reaches its deadline (asio's ``run_for`` looks at it only
    when it has to wait), so a stop waited for good.

    Turns of a bounded length rather than ``executor.spin()``: the events executor's ``spin()``
    of rclpy 7.1.6 takes no timeout and does not return when the context shuts down.
    """
    steps = [step for step in (getattr(node, "step", None) for node in nodes) if callable(step)]
    context = nodes[0].context if nodes else None
    next_check = 0.0
    try:
        while stop is None or not stop.requested:
            timeout = STOP_POLL_S
            for step in steps:
                wait = step()
                if wait is None:
                    return
                if wait < timeout:
                    timeout = wait
            now = time.monotonic()
            if now >= next_check:  # asking the context takes its lock: not on every turn
                if context is not None and not context.ok():
                    return
                next_check = now + STOP_POLL_S
            executor.spin_once(timeout_sec=max(timeout, 0.0))
    except (ExternalShutdownException, _rclpy.RCLError):
        if context is not None and context.ok():
            raise
        # Shut down between a context check and a turn or a publication: a normal end.


def share_sim_clock(nodes: Sequence[Node]) -> int:
    """Let the nodes on sim time follow ``/clock`` through one reader, the first one's.

    Each rclpy node on ``use_sim_time`` reads ``/clock`` itself: in one process that is one
    delivery, one executor event and one message built per node and per tick, for the same
    time. The others' readers are destroyed and their clocks attached to the first node's time
    source, which sets every attached clock from each ``/clock`` it takes: each node's clock
    reads what its own reader would have given it (the ticks come one at a time and every
    reader of the process gets them in the order they were published). ``use_sim_time`` is
    fixed at a node's start (:func:`acld_ros.parameters.guard_parameter_sets` refuses a change).

    Returns
    -------
    int
        The readers of ``/clock`` destroyed.
    """
    on_sim_time = [
        node
        for node in nodes
        if node.get_clock().ros_time_is_active and getattr(node, "_time_source", None) is not None
    ]
    if len(on_sim_time) < 2:
        return 0
    source = on_sim_time[0]._time_source
    for node in on_sim_time[1:]:
        node._time_source.detach_node()
        source.attach_clock(node.get_clock())
    return len(on_sim_time) - 1


def _close(node: Node) -> None:
    """``node.close()`` if it has one; a failure is printed and the others are closed still
    (the recorder, last, finalizes its bag whatever a node before it did)."""
    close = getattr(node, "close", None)
    if not callable(close):
        return
    try:
        close()
    except Exception as err:  # one node's failure must not keep the bag open
        print(f"error: closing {node.get_name()}: {type(err).__name__}: {err}", file=sys.stderr)


def close_nodes(
    executor: Executor,
    nodes: Sequence[Node],
    order: Sequence[str] = (),
    drain_after: str | None = None,
    drain_s: float = 0.0,
) -> None:
    """Stop ``nodes``: each node's ``close()`` in order, then the executor, then the nodes.

    Parameters
    ----------
    executor : rclpy.executors.Executor
        The executor spinning them; it is shut down here.
    nodes : sequence of Node
        In creation order.
    order : sequence of str
        Node names closed first, in this order; the others follow in reverse creation order.
    drain_after : str, optional
        The node after whose close the executor spins the others for ``drain_s`` (s) more:
        the lockstep container stops its clock (the beam) first, so that the samples still on
        their way reach the recorder while their writers live.
    """
    by_name = {node.get_name(): node for node in nodes}
    ordered = [by_name[name] for name in order if name in by_name]
    ordered += [node for node in reversed(nodes) if node not in ordered]
    for node in ordered:
        _close(node)
        if node in executor.get_nodes():
            executor.remove_node(node)
        if drain_s > 0 and node.get_name() == drain_after and node is not ordered[-1]:
            deadline = time.monotonic() + drain_s
            while node.context.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))
    executor.shutdown(timeout_sec=1.0)
    for node in ordered:
        node.destroy_node()


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    order: Sequence[str] = (),
    drain_after: str | None = None,
    drain_s: float = 0.0,
) -> int:
    """Run nodes in one process on one executor until SIGINT, SIGTERM or a node's end.

    The context is initialized with ``args`` (``--ros-args``: a ``--params-file`` gives each
    node the section of its name, as launch does) and rclpy's own signal handling off:
    :class:`~acld_core.stop_signals.StopSignals` turns SIGINT and SIGTERM into a request the
    loop sees within :data:`STOP_POLL_S`, so the nodes are closed with the context still up
    (a recorder finalizes its bag), in the order of :func:`close_nodes`.

    A node that cannot start (bad parameters, unreadable files, an unknown
    :data:`EXECUTOR_ENV`) raises during its factory; its message is printed, the nodes made
    so far are destroyed and the exit code is 2. Otherwise the exit code is the largest of the
    nodes' ``exit_code`` attributes (a recorder whose write failed: 1), 0 by default.
    """
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executor = None
    with StopSignals() as stop:
        try:
            try:
                kind = executor_kind()  # an unknown ACLD_EXECUTOR is refused before any node starts
                for factory in factories:
                    nodes.append(factory())
            except (ValueError, OSError, RuntimeError) as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
            # What the start built (modules, models, designs) lives as long as the process: out
            # of the collector's sight, a full collection during the session scans only what
            # the session itself made (milliseconds less on the sample path each time).
            gc.collect()
            gc.freeze()
            share_sim_clock(nodes)
            executor, _ = make_executor(nodes[0].context if nodes else None, kind)
            for node in nodes:
                executor.add_node(node)
            spin_nodes(executor, nodes, stop)
        finally:
            with stop.held():
                if executor is not None:
                    close_nodes(executor, nodes, order, drain_after, drain_s)
                else:
                    for node in reversed(nodes):
                        _close(node)
                        node.destroy_node()
                rclpy.try_shutdown()
    return max([0, *(int(getattr(node, "exit_code", 0) or 0) for node in nodes)])


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Every node's ``main``: :func:`run_nodes` with this one node."""
    return run_nodes([factory], args)
