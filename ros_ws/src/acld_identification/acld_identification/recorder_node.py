"""``acld_recorder``: record the session's topics to a rosbag2-layout MCAP bag.

Subscribes with ``raw=True`` and writes the CDR bytes untouched (log time = receive time, or
the ROS time with ``use_sim_time``; publish time = the message's header stamp where it has
one). The contract topics are subscribed at once (reliable, deep queue); ``/parameter_events``,
``/diagnostics`` and the other selected topics as soon as a publisher is discovered, with a QoS
compatible with every publisher's. Chunks are closed at least every second, so a SIGKILL loses
at most the last second.

SIGINT and SIGTERM finalize the bag (:func:`run_recorder`): the signal only sets a flag that
the spin loop checks, so the finalization runs in the main thread with the ROS context still
up, and no exception lands in the middle of a write.

A write that fails (disk full, quota, I/O error) stops the recording: nothing more is written,
the bag is finalized as far as the disk allows (else it stays readable up to its last complete
chunk, as after a SIGKILL), and the recorder exits with code 1 and one line saying so.
"""

from __future__ import annotations

import re
import signal
import sys
import time
from dataclasses import dataclass

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from acld_core.contract import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
from acld_identification import bag
from acld_plant.ros_common import (
    close_executor,
    executor_kind,
    guard_parameter_sets,
    make_executor,
    string_descriptor,
)

CONTRACT_TOPICS = {
    TIP_TOPIC: "geometry_msgs/msg/Vector3Stamped",
    VOLTAGE_TOPIC: "geometry_msgs/msg/Vector3Stamped",
    SPEAKER_TOPIC: "geometry_msgs/msg/Vector3Stamped",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
}
DISCOVERED_TOPICS = ("/parameter_events", DIAGNOSTICS_TOPIC)
#: Beam parameters stored in the bag's custom_data (as ``acld_beam.<name>``), so that ``era``
#: knows which model the session ran: asked once when the beam appears, then followed on
#: /parameter_events.
BEAM_NODE = "acld_beam"
BEAM_PARAMETERS = (
    "treatment",
    "temperature_c",
    "stack",
    "n_elements",
    "tip_mass_kg",
    "sensor_noise_m",
    "clock",
)
#: Subscription queue depth: deep enough that a burst is never overwritten before it is taken.
QUEUE_DEPTH = 10000
#: Longest time the finalization spends writing what was queued at the stop, s.
DRAIN_LIMIT_S = 5.0
#: Longest turn of the executor, s: a stop signal is seen at most this late.
STOP_POLL_S = 0.2


@dataclass(frozen=True)
class RecordSelection:
    """Which topics a recorder records (rosbag2's record options).

    Attributes
    ----------
    topics : tuple of str
        Topics recorded by name.
    all_topics : bool
        Every topic (hidden ones only with ``include_hidden``).
    regex : str
        Topics whose name contains a match of this regular expression.
    exclude_regex : str
        Topics whose name contains a match are not recorded (on top of the others).
    exclude_topics : tuple of str
        Topics not recorded (on top of the others).
    include_hidden : bool
        Hidden topics (a name part starting with ``_``) too.
    contract : bool
        The testbed's contract topics, ``/parameter_events`` and ``/diagnostics`` always (the
        ``acld_recorder`` node's default); False for ``ros2 bag record``.
    """

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    regex: str = ""
    exclude_regex: str = ""
    exclude_topics: tuple[str, ...] = ()
    include_hidden: bool = False
    contract: bool = True

    def wants(self, topic: str) -> bool:
        """True when ``topic`` is to be recorded."""
        if not self.include_hidden and any(part.startswith("_") for part in topic.split("/")):
            return False
        if topic in self.exclude_topics or (self.exclude_regex and re.search(self.exclude_regex, topic)):
            return False
        if self.contract and (topic in CONTRACT_TOPICS or topic in DISCOVERED_TOPICS):
            return True
        return self.all_topics or topic in self.topics or bool(self.regex and re.search(self.regex, topic))


def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``."""
    import importlib

    package, _, name = bag.normalize_type_name(type_name).split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _duration_ns(duration) -> int:
    return int(duration.nanoseconds)


def offered_profiles(infos) -> list[dict]:
    """Publishers' QoS as rosbag2 (v9) dicts."""
    out = []
    for info in infos:
        qos = info.qos_profile
        out.append(
            bag.qos_profile(
                reliability="reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort",
                durability="transient_local"
                if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                else "volatile",
                history="keep_all" if qos.history == HistoryPolicy.KEEP_ALL else "keep_last",
                depth=int(qos.depth),
                deadline_ns=_duration_ns(qos.deadline),
                lifespan_ns=_duration_ns(qos.lifespan),
                liveliness_lease_duration_ns=_duration_ns(qos.liveliness_lease_duration),
            )
        )
    return out


def subscription_qos(infos) -> QoSProfile:
    """A QoS that matches every publisher: reliable only if all offer it, same for durability."""
    reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    durable = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        depth=QUEUE_DEPTH,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else DurabilityPolicy.VOLATILE,
    )


class RecorderNode(Node):
    """Records topics to the bag named by the ``output`` parameter (refuses to overwrite).

    Parameters
    ----------
    output : str
        Bag directory (default rosbag2's timestamped name).
    topics, all_topics : list of str, bool
        The node form's selection: the contract topics always, plus ``topics`` (``'*'``: every
        topic), or every topic with ``all_topics``. Ignored when ``selection`` is given.
    selection : RecordSelection
        The selection of ``ros2 bag record``.
    node_name : str
        Name of the node.
    max_bag_size : int
        Split the bag into a new file at this size, bytes (0: never).
    max_bag_duration_s : int
        Split the bag into a new file after this long, s (0: never).
    custom_data : dict of str to str
        Stored in metadata.yaml's ``custom_data``.
    polling_interval_s : float
        Period of topic discovery, s.
    """

    def __init__(
        self,
        output: str | None = None,
        topics: list[str] | None = None,
        all_topics: bool = False,
        *,
        selection: RecordSelection | None = None,
        node_name: str = "acld_recorder",
        max_bag_size: int = 0,
        max_bag_duration_s: int = 0,
        custom_data: dict[str, str] | None = None,
        polling_interval_s: float = 0.25,
    ):
        super().__init__(node_name)
        self.declare_parameter(
            "output",
            output or bag.default_bag_name(),
            string_descriptor("bag directory to create (rosbag2 layout; never overwritten)", read_only=True),
        )
        from rcl_interfaces.msg import ParameterDescriptor, ParameterType

        self.declare_parameter(
            "topics",
            list(topics or []) or [""],
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING_ARRAY,
                description="extra topics to record besides the contract ones; '*' records every topic",
                read_only=True,
            ),
        )
        guard_parameter_sets(self)
        path = self.get_parameter("output").value
        if selection is None:
            extra = [t for t in self.get_parameter("topics").value if t]
            selection = RecordSelection(
                topics=tuple(t for t in extra if t != "*"), all_topics=all_topics or "*" in extra
            )
        self._selection = selection
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._writer = bag.BagWriter(
            path,
            custom_data=custom_data,
            max_file_size_bytes=int(max_bag_size),
            max_file_duration_ns=int(max_bag_duration_s) * 1_000_000_000,
        )
        self._types: dict[str, str] = {}
        self._stamped: dict[str, bool] = {}
        self._subs = {}
        self._received = 0
        #: Why recording stopped early (a write failed), or None.
        self.failure: str | None = None
        for topic, type_name in CONTRACT_TOPICS.items():
            if not selection.wants(topic):
                continue
            qos = QoSProfile(
                depth=QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
            )
            self._subscribe(topic, type_name, qos)
        from rcl_interfaces.srv import GetParameters

        self._beam_client = self.create_client(GetParameters, f"/{BEAM_NODE}/get_parameters")
        self._beam_asked = False
        self._discover()
        self._timer = self.create_timer(float(polling_interval_s), self._tick)
        self.get_logger().info(f"recording to {self._writer.path}")

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        type_name = bag.normalize_type_name(type_name)
        self._types[topic] = type_name
        self._stamped[topic] = bag.stamp_first(type_name)
        self._subs[topic] = self.create_subscription(
            message_class(type_name), topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True
        )

    def _on_message(self, topic: str, data: bytes) -> None:
        received = self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()
        if self.failure is not None or self._writer.closed or received <= 0:
            return  # stopped, or sim time: nothing is written before /clock
        stamp = received
        if self._stamped[topic]:
            try:
                stamp = bag.leading_stamp_ns(data)
            except bag.BagError:
                stamp = received
        try:
            if topic not in self._writer.counts:
                infos = self.get_publishers_info_by_topic(topic)
                self._writer.add_topic(topic, self._types[topic], offered_profiles(infos))
            self._writer.write(topic, data, received, stamp)
        except OSError as err:
            self._fail(err)
            return
        self._received += 1
        if topic == "/parameter_events":
            self._note_parameter_event(data)

    def _note_parameter_event(self, data: bytes) -> None:
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.serialization import deserialize_message

        event = deserialize_message(data, ParameterEvent)
        if event.node.lstrip("/").split("/")[-1] != BEAM_NODE:
            return
        for parameter in [*event.new_parameters, *event.changed_parameters]:
            self._note_parameter(parameter.name, parameter.value)

    def _note_parameter(self, name: str, value) -> None:
        plain = {1: value.bool_value, 2: value.integer_value, 3: value.double_value, 4: value.string_value}
        if name in BEAM_PARAMETERS and value.type in plain:
            self._writer.custom_data[f"{BEAM_NODE}.{name}"] = str(plain[value.type])

    def _ask_beam(self) -> None:
        from rcl_interfaces.srv import GetParameters

        if self._beam_asked or not self._beam_client.service_is_ready():
            return
        self._beam_asked = True
        future = self._beam_client.call_async(GetParameters.Request(names=list(BEAM_PARAMETERS)))

        def done(result) -> None:
            if self._writer.closed or result.exception() is not None:
                return
            for name, value in zip(BEAM_PARAMETERS, result.result().values, strict=False):
                key = f"{BEAM_NODE}.{name}"
                if key not in self._writer.custom_data:  # events seen already are newer
                    self._note_parameter(name, value)

        future.add_done_callback(done)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not types:
                continue
            if not self._selection.wants(topic):
                continue
            if "/msg/" not in types[0]:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            try:
                self._subscribe(topic, types[0], subscription_qos(infos))
            except (ImportError, AttributeError, bag.BagError) as err:
                self.get_logger().warning(f"cannot record {topic} ({types[0]}): {err}")

    def _fail(self, err: OSError) -> None:
        """Stop recording after a failed write; the reason is kept in :attr:`failure`."""
        if self.failure is None:
            self.failure = (
                f"recording to {self._writer.path} stopped after {self._received} messages: "
                f"{err.strerror or err}"
            )

    def _tick(self) -> None:
        if self._writer.closed or self.failure is not None:
            return
        try:
            self._writer.flush_due()
        except OSError as err:
            self._fail(err)
            return
        self._discover()
        self._ask_beam()

    def _drain(self) -> None:
        """Write what is still queued in the subscriptions (received, not yet taken) when the
        node stops: a backlog at Ctrl-C is part of the session.

        Only messages received before the stop are taken (the graph may still be publishing:
        taking until the queue is empty might never end), and at most DRAIN_LIMIT_S is spent.
        """
        stop_ns = time.time_ns()
        deadline = time.monotonic() + DRAIN_LIMIT_S
        for topic, subscription in list(self._subs.items()):
            try:
                with subscription.handle:
                    while time.monotonic() < deadline:
                        taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                        if taken is None:
                            break
                        received = (taken[1] or {}).get("received_timestamp") or 0
                        if received > stop_ns:
                            break
                        self._on_message(topic, taken[0])
            except Exception as err:  # a subscription that cannot be taken from any more
                print(f"recorder: could not drain {topic}: {err}", file=sys.stderr)

    def close(self) -> None:
        """Finalize the bag (summary, statistics, metadata.yaml).

        A second Ctrl-C or SIGTERM is ignored while the bag is finalized, so it cannot leave a
        half-written summary.
        """
        if self._writer.closed:
            return
        previous = {}
        for signum in (signal.SIGINT, signal.SIGTERM):
            try:
                previous[signum] = signal.signal(signum, signal.SIG_IGN)
            except ValueError:  # not the main thread
                pass
        try:
            if self.failure is None:
                self._drain()
            try:
                info = self._writer.close()
            except Exception as err:  # the disk is still full: what is on disk stays readable
                self._report_unfinalized(err)
                return
        finally:
            for signum, handler in previous.items():
                if handler is not None:  # None: installed outside Python, leave it ignored
                    signal.signal(signum, handler)
        if self.failure is not None:
            print(f"error: {self.failure}; bag finalized ({bag.describe_prefix(info)})", file=sys.stderr)
            return
        print(
            f"recorded {info.message_count} messages to {info.path} ({bag.describe_prefix(info)})",
            file=sys.stderr,
        )

    def _report_unfinalized(self, err: Exception) -> None:
        """One line: why the bag could not be finalized and what of it is readable."""
        reason = err.strerror if isinstance(err, OSError) and err.strerror else f"{type(err).__name__}: {err}"
        detail = ""
        if self.failure is None:
            self.failure = f"finalizing {self._writer.path} failed: {reason}"
        else:
            detail = f"; finalizing failed too: {reason}"
        try:
            readable = bag.describe_prefix(bag.read_info(self._writer.path))
        except bag.BagError as read_err:
            readable = f"nothing readable: {read_err}"
        print(
            f"error: {self.failure}{detail}; the bag is not finalized, readable: {readable}", file=sys.stderr
        )


def run_recorder(factory, args: list[str] | None = None) -> int:
    """Run a recorder until SIGINT or SIGTERM, then finalize its bag; the exit code.

    rclpy's own signal handling is off: it shuts the context down from its signal thread
    while the main thread may still be writing or finalizing, which made the drain and
    ``destroy_node`` fail now and then (an RCLError traceback after the bag was finalized).
    Here the handlers only set a flag; the loop sees it when the executor's turn returns (at
    most STOP_POLL_S later: a Python signal handler runs between two turns), and the bag is
    drained, finalized and the node destroyed with the context still up. A second signal
    during the finalization is ignored (it would leave a half-written summary). The executor
    is :func:`acld_plant.ros_common.make_executor`'s.
    """
    import threading

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(_signum, _frame) -> None:
        stop.set()

    previous = {signum: signal.signal(signum, on_signal) for signum in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    try:
        try:
            executor_kind()
            node = factory()
        except (ValueError, OSError, RuntimeError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        executor, _ = make_executor(node.context)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok() and node.failure is None:
            executor.spin_once(timeout_sec=STOP_POLL_S)
    finally:
        for signum in previous:
            signal.signal(signum, signal.SIG_IGN)
        if node is not None:
            node.close()
            if executor is not None:
                close_executor(executor, node)
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 1 if node is not None and node.failure is not None else 0


def main(args: list[str] | None = None) -> int:
    return run_recorder(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
