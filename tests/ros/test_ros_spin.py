"""The executor every node runs on (acld_ros.spin.make_executor), with each executor.

In-process, one rclpy context per test: a parameter set through the parameter service, a wall
timer, a sim-time timer driven by /clock and the diagnostics' ``executor`` key, under the events
executor and the single-threaded one. The nodes' own diagnostics are checked in the graph's
process tests (tests/bringup/test_bringup_graph_ros.py).
"""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from acld_ros import spin, topics  # noqa: E402
from acld_ros.parameters import accept, float_descriptor, refuse  # noqa: E402
from acld_ros.spin import (  # noqa: E402
    EVENTS_EXECUTOR,
    EXECUTOR_KINDS,
    SINGLE_THREADED_EXECUTOR,
    executor_kind,
    executor_name,
    make_executor,
)
from acld_ros.topics import DiagnosticsPublisher  # noqa: E402

KINDS = [
    pytest.param(
        EVENTS_EXECUTOR,
        marks=pytest.mark.skipif(
            not spin.events_executor_available(), reason="this rclpy has no events executor"
        ),
    ),
    SINGLE_THREADED_EXECUTOR,
]


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def spin_until(executor, predicate, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def test_default_is_the_events_executor_where_installed(monkeypatch):
    monkeypatch.delenv(spin.EXECUTOR_ENV, raising=False)
    expected = EVENTS_EXECUTOR if spin.events_executor_available() else SINGLE_THREADED_EXECUTOR
    assert executor_kind() == expected
    monkeypatch.setenv(spin.EXECUTOR_ENV, SINGLE_THREADED_EXECUTOR)
    assert executor_kind() == SINGLE_THREADED_EXECUTOR
    monkeypatch.setenv(spin.EXECUTOR_ENV, "multi")
    with pytest.raises(ValueError, match="ACLD_EXECUTOR='multi' is not one of: events, single_threaded"):
        executor_kind()


def test_events_requested_without_it_falls_back(monkeypatch):
    monkeypatch.setattr(spin, "_EventsExecutor", None)
    assert executor_kind(EVENTS_EXECUTOR) == SINGLE_THREADED_EXECUTOR
    assert executor_name(None) == "none"


@pytest.mark.parametrize("kind", KINDS)
def test_parameter_set_timer_and_diagnostics(context, kind):
    """A parameter set through the service is validated and applied, a 20 ms wall timer fires,
    and the diagnostics name the executor that spins the node."""
    executor, name = make_executor(context, kind)
    assert name == kind and executor_name(executor) == kind and name in EXECUTOR_KINDS
    node = rclpy.create_node("acld_executor_probe", context=context)
    caller = rclpy.create_node("acld_executor_caller", context=context)
    node.declare_parameter("gain", 1.0, float_descriptor("a gain, 1", 0.0, 10.0))
    node.add_on_set_parameters_callback(
        lambda ps: next((refuse("no") for p in ps if p.name == "gain" and p.value == 3.0), accept())
    )
    ticks: list[int] = []
    node.create_timer(0.02, lambda: ticks.append(time.monotonic_ns()))
    DiagnosticsPublisher(node, lambda: (0, "ok", {"samples": 3}), period_s=0.05)
    statuses: list = []
    caller.create_subscription(DiagnosticArray, "/diagnostics", lambda m: statuses.extend(m.status), 10)
    executor.add_node(node)
    executor.add_node(caller)
    try:
        client = AsyncParameterClient(caller, "acld_executor_probe")
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter("gain", value=2.5)])
        assert spin_until(executor, future.done)
        assert future.result().results[0].successful
        assert node.get_parameter("gain").value == 2.5
        refused = client.set_parameters([Parameter("gain", value=3.0)])
        assert spin_until(executor, refused.done)
        assert not refused.result().results[0].successful
        assert refused.result().results[0].reason == "no"
        assert node.get_parameter("gain").value == 2.5
        assert spin_until(executor, lambda: len(ticks) >= 5)
        assert spin_until(executor, lambda: any(s.name == "acld_executor_probe" for s in statuses))
        values = {v.key: v.value for v in next(s for s in statuses if s.name == "acld_executor_probe").values}
        assert values == {"samples": "3", "executor": kind}
    finally:
        spin.close_executor(executor, node)
        node.destroy_node()
        caller.destroy_node()


@pytest.mark.parametrize("kind", KINDS)
def test_sim_time_timer_follows_clock(context, kind):
    """Under use_sim_time a 0.1 s timer fires at each 0.1 s of /clock time, and only then."""
    executor, _ = make_executor(context, kind)
    node = rclpy.create_node(
        "acld_executor_sim", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    clock_node = rclpy.create_node("acld_executor_clock", context=context)
    publisher = clock_node.create_publisher(Clock, "/clock", 10)
    fired: list[int] = []
    node.create_timer(0.1, lambda: fired.append(node.get_clock().now().nanoseconds))
    executor.add_node(node)
    try:
        received: list = []
        clock_node.create_subscription(Clock, "/clock", received.append, 10)
        executor.add_node(clock_node)
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 2)
        for step in range(1, 11):  # 50 ms of sim time per message, 0.5 s in all
            publisher.publish(Clock(clock=Time(sec=0, nanosec=step * 50_000_000)))
            spin_until(executor, lambda n=step: len(received) >= n, 5.0)
            spin_until(executor, lambda n=step: len(fired) >= n // 2, 1.0)
        assert fired == [k * 100_000_000 for k in range(1, 6)]
    finally:
        executor.remove_node(clock_node)
        spin.close_executor(executor, node)
        node.destroy_node()
        clock_node.destroy_node()


@pytest.mark.parametrize("kind", KINDS)
def test_nodes_on_sim_time_share_one_clock_reader_and_keep_their_timers(context, kind):
    """In one process the nodes on sim time follow /clock through the first one's reader: one
    reader of /clock is left, every node's clock reads each tick and a sim-time timer of a node
    whose reader went still fires at each 0.1 s of /clock time."""
    executor, _ = make_executor(context, kind)
    sim = [Parameter("use_sim_time", value=True)]
    nodes = [
        rclpy.create_node(f"acld_shared_clock_{k}", context=context, parameter_overrides=sim)
        for k in range(3)
    ]
    wall = rclpy.create_node("acld_shared_clock_wall", context=context)
    assert spin.share_sim_clock([*nodes, wall]) == 2
    assert spin.share_sim_clock([wall]) == 0
    publisher = wall.create_publisher(Clock, "/clock", 10)
    fired: list[int] = []
    nodes[2].create_timer(0.1, lambda: fired.append(nodes[2].get_clock().now().nanoseconds))
    for node in (*nodes, wall):
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        assert wall.count_subscribers("/clock") == 1
        for step in range(1, 11):  # 50 ms of sim time per message, 0.5 s in all
            publisher.publish(Clock(clock=Time(sec=0, nanosec=step * 50_000_000)))
            stamp = step * 50_000_000
            assert spin_until(
                executor, lambda t=stamp: all(n.get_clock().now().nanoseconds == t for n in nodes), 5.0
            )
            spin_until(executor, lambda n=step: len(fired) >= n // 2, 1.0)
        assert fired == [k * 100_000_000 for k in range(1, 6)]
        assert wall.get_clock().now().nanoseconds > 10**18  # the wall-time node stays on wall time
    finally:
        for node in (*nodes, wall):
            executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
        for node in (*nodes, wall):
            node.destroy_node()


def test_publisher_labels_name_the_node_and_the_gid_tail():
    from types import SimpleNamespace

    infos = [
        SimpleNamespace(node_namespace="/", node_name="acld_pd", endpoint_gid=list(range(16))),
        SimpleNamespace(node_namespace="/lab/", node_name="acld_hinf", endpoint_gid=[0xAB] * 16),
    ]
    assert topics.publisher_labels(infos) == [
        "/acld_pd (08090a0b0c0d0e0f)",
        "/lab/acld_hinf (abababababababab)",
    ]


@pytest.mark.parametrize("kind", KINDS)
def test_a_subscription_waiter_and_the_executor_share_a_subscription(context, kind):
    """Messages taken by the waiter run the callback once; the executor's turn after it takes
    nothing twice (the events executor queued an event per message and finds them taken)."""
    from geometry_msgs.msg import Vector3Stamped

    from acld_ros.spin import SubscriptionWaiter

    executor, _ = make_executor(context, kind)
    node = rclpy.create_node("acld_waiter_probe", context=context)
    talker = rclpy.create_node("acld_waiter_talker", context=context)
    seen: list[float] = []
    subscription = node.create_subscription(
        Vector3Stamped, "/acld/waiter", lambda m: seen.append(m.vector.z), 10
    )
    publisher = talker.create_publisher(Vector3Stamped, "/acld/waiter", 10)
    executor.add_node(node)
    waiter = SubscriptionWaiter(node, [subscription])
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1)
        for k in range(1, 6):
            message = Vector3Stamped()
            message.vector.z = float(k)
            publisher.publish(message)
            deadline = time.monotonic() + 5.0
            while len(seen) < k and time.monotonic() < deadline:
                waiter.wait(0.05)
            executor.spin_once(timeout_sec=0.0)
        for _ in range(5):
            executor.spin_once(timeout_sec=0.02)
        assert seen == [1.0, 2.0, 3.0, 4.0, 5.0]
    finally:
        waiter.close()
        spin.close_executor(executor, node)
        node.destroy_node()
        talker.destroy_node()


@pytest.mark.parametrize("kind", KINDS)
def test_the_lockstep_start_counts_reliable_laser_subscriptions_and_starts_once(context, kind):
    """Rule 2 of acld_core.lockstep: a best-effort reader (the live view's) is no taker; the
    deferred start (start_when, a steady timer on whatever executor spins the node) runs once,
    when the reliable taker is seen."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from acld_core.contract import TIP_TOPIC
    from acld_ros.spin import laser_start_ready, laser_subscriptions

    executor, _ = make_executor(context, kind)
    node = rclpy.create_node("acld_start_probe", context=context)
    takers = rclpy.create_node("acld_start_takers", context=context)
    executor.add_node(node)
    started: list[int] = []
    try:
        ready = laser_start_ready(node, 1)
        spin.start_when(node, ready, lambda: started.append(len(started)))
        assert laser_subscriptions(node) == (0, 0) and not ready()
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        takers.create_subscription(Vector3Stamped, TIP_TOPIC, lambda m: None, best_effort)
        assert spin_until(executor, lambda: laser_subscriptions(node) == (0, 1))
        spin_until(executor, lambda: False, timeout_s=0.2)  # ten polls of the start
        assert not ready() and started == []  # a live view only
        takers.create_subscription(Vector3Stamped, TIP_TOPIC, lambda m: None, topics.SIGNAL_QOS)
        assert spin_until(executor, lambda: started)
        assert laser_subscriptions(node) == (1, 2)
        spin_until(executor, lambda: False, timeout_s=0.2)
        assert started == [0]  # once
    finally:
        spin.close_executor(executor, node)


def test_run_nodes_ends_with_a_node_that_ends_closes_in_order_and_takes_its_exit_code(capfd):
    """The runner: each node's step between two turns, the process's end when one returns
    None, close() in the given order then reverse creation order (one that fails is reported
    and the others are closed still), the largest exit_code; a factory that raises ends it
    with 2 and one line, the nodes made before it closed."""
    from rclpy.node import Node

    closed: list[str] = []

    class Plain(Node):
        def __init__(self, name: str) -> None:
            super().__init__(name)

        def close(self) -> None:
            closed.append(self.get_name())

    class Finite(Plain):
        exit_code = 1

        def __init__(self) -> None:
            super().__init__("acld_finite")
            self.calls = 0

        def step(self) -> float | None:
            self.calls += 1
            return None if self.calls >= 3 else 0.0

    class Failing(Plain):
        def close(self) -> None:
            super().close()
            raise OSError("disk gone")

    made: list[Node] = []

    def make(factory):
        return lambda: made.append(factory()) or made[-1]

    factories = [make(lambda: Plain("acld_first")), make(Finite), make(lambda: Failing("acld_last"))]
    assert spin.run_nodes(factories, ["runner"], order=("acld_finite",)) == 1
    assert made[1].calls == 3
    assert closed == ["acld_finite", "acld_last", "acld_first"]  # a close that fails stops no other

    def refused() -> Node:
        raise ValueError("acld_refused: bad value")

    closed.clear()
    assert spin.run_nodes([make(lambda: Plain("acld_kept")), refused], ["runner"]) == 2
    assert closed == ["acld_kept"]
    err = capfd.readouterr().err
    assert "error: closing acld_last: OSError: disk gone" in err
    assert "error: acld_refused: bad value" in err
