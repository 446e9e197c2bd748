"""``acld_recorder``: record the session's topics to a rosbag2-layout MCAP bag.

Subscribes with ``raw=True`` and hands the CDR bytes to a
:class:`~acld_identification.recorder_session.RecorderSession`, which decides what is recorded
and how (stamps, splits, finalization, a full disk); this node only wires it to rclpy. The
contract topics are subscribed at once (reliable, deep queue:
:data:`acld_ros.topics.DEEP_READER_QOS`); ``/parameter_events``, ``/diagnostics`` and the other
selected topics as soon as a publisher is discovered, with a QoS compatible with every
publisher's (:func:`acld_ros.topics.matching_qos`). Chunks are closed at least every second, so
a SIGKILL loses at most the last second.

SIGINT and SIGTERM finalize the bag (:func:`acld_ros.spin.run_nodes`, alone or in a
container): the signal only sets a flag that the spin loop checks
(:class:`~acld_core.stop_signals.StopSignals`), so the finalization (:meth:`RecorderNode.close`)
runs in the main thread with the ROS context still up, and no exception lands in the middle
of a write.

A write that fails (disk full, quota, I/O error) stops the recording: nothing more is written,
the bag is finalized as far as the disk allows (else it stays readable up to its last complete
chunk, as after a SIGKILL), and the recorder exits with code 1 and one line saying so.
"""

from __future__ import annotations

import importlib
import sys
import time
from dataclasses import replace
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

import acld_bag as bag
from acld_core.contract import BEAM_NODE, PARAMETER_EVENTS_TOPIC, RECORDER_NODE
from acld_core.parameters import STRING, STRING_ARRAY, ParameterSpec
from acld_core.retry import RetriedRequest
from acld_identification.recorder_session import (
    BEAM_PARAMETERS,
    CONTRACT_TOPICS,
    DISCOVERED_TOPICS,
    RecorderSession,
    RecordSelection,
)
from acld_ros.parameters import declare, guard_parameter_sets
from acld_ros.spin import run_node
from acld_ros.topics import DEEP_QUEUE_DEPTH, DEEP_READER_QOS, DiagnosticsPublisher, matching_qos

__all__ = [
    "BEAM_NODE",
    "BEAM_PARAMETERS",
    "CONTRACT_TOPICS",
    "DISCOVERED_TOPICS",
    "RecordSelection",
    "RecorderNode",
    "message_class",
]

#: The node's parameters (read-only). ``output``'s default is rosbag2's timestamped name, made
#: when the node starts; ``topics`` holds one empty name for none (ROS has no typed empty list).
RECORDER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("output", "", STRING, "bag directory to create (rosbag2 layout; never overwritten)"),
    ParameterSpec(
        "topics",
        ("",),
        STRING_ARRAY,
        "extra topics to record besides the contract ones; '*' records every topic",
    ),
)
#: Subscription queue depth of every recorded topic (the shared deep reader's).
QUEUE_DEPTH = DEEP_QUEUE_DEPTH
#: Longest time the finalization spends writing what was queued at the stop, s.
DRAIN_LIMIT_S = 5.0


def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``."""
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
    **node_options
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(
        self,
        output: str | None = None,
        topics: list[str] | None = None,
        all_topics: bool = False,
        *,
        selection: RecordSelection | None = None,
        node_name: str = RECORDER_NODE,
        max_bag_size: int = 0,
        max_bag_duration_s: int = 0,
        custom_data: dict[str, str] | None = None,
        polling_interval_s: float = 0.25,
        **node_options: Any,
    ):
        super().__init__(node_name, **node_options)
        output_spec, topics_spec = RECORDER_PARAMETERS
        declare(
            self,
            (
                replace(output_spec, default=output or bag.default_bag_name()),
                replace(topics_spec, default=tuple(topics or ()) or topics_spec.default),
            ),
        )
        guard_parameter_sets(self)
        if selection is None:
            extra = [t for t in self.get_parameter("topics").value if t]
            selection = RecordSelection(
                topics=tuple(t for t in extra if t != "*"), all_topics=all_topics or "*" in extra
            )
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._clock = self.get_clock()
        self.session = RecorderSession(
            self.get_parameter("output").value,
            selection,
            custom_data=custom_data,
            max_bag_size=max_bag_size,
            max_bag_duration_s=max_bag_duration_s,
            tick_period_s=float(polling_interval_s),
            sim_time=self._sim_time,
        )
        self._gaps_reported = 0
        self._subs = {}
        for topic, type_name in self.session.contract_topics():
            self._subscribe(topic, type_name, DEEP_READER_QOS)
        self._beam_client = self.create_client(GetParameters, f"/{BEAM_NODE}/get_parameters")
        self._beam_request = RetriedRequest()
        self._beam_future = None
        self._discover()
        self._timer = self.create_timer(float(polling_interval_s), self._tick)
        DiagnosticsPublisher(self, self._diagnostics)
        self.get_logger().info(f"recording to {self.session.path}")

    @property
    def failure(self) -> str | None:
        """Why recording stopped early (a write failed), or None."""
        return self.session.failure

    @property
    def exit_code(self) -> int:
        """The process's exit code as far as this node goes: 1 once a write failed."""
        return 1 if self.session.failure is not None else 0

    def step(self) -> float | None:
        """The cooperative step (:data:`acld_ros.spin.Step`): None once a write failed, which
        ends the process (the graph sees its recorder die); the bag is finalized by :meth:`close`."""
        return None if not self.session.recording else 1.0

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        # One callback per topic, made here: the message path builds no closure per message.
        offered = partial(self._offered_profiles, topic)
        self._subs[topic] = self.create_subscription(
            message_class(type_name),
            topic,
            lambda data, t=topic, o=offered: self._on_message(t, data, o),
            qos,
            raw=True,
        )
        self.session.track(topic, type_name)

    def _offered_profiles(self, topic: str) -> list[dict]:
        return offered_profiles(self.get_publishers_info_by_topic(topic))

    def _on_message(self, topic: str, data: bytes, offered=None) -> None:
        received = self._clock.now().nanoseconds if self._sim_time else time.time_ns()
        written = self.session.record(
            topic, data, received, offered if offered is not None else partial(self._offered_profiles, topic)
        )
        if written and topic == PARAMETER_EVENTS_TOPIC:
            event = deserialize_message(data, ParameterEvent)
            changed = [*event.new_parameters, *event.changed_parameters]
            self.session.note_parameters(event.node, {p.name: plain_value(p.value) for p in changed})

    def _ask_beam(self) -> None:
        """Ask the beam for its parameters, again each :data:`acld_core.retry.REQUEST_RETRY_S`
        until it answers (an answer can be lost while discovery is incomplete:
        :class:`acld_core.retry.RetriedRequest`)."""
        now = time.monotonic()
        if not self._beam_request.due(now) or not self._beam_client.service_is_ready():
            return
        if self._beam_future is not None and not self._beam_future.done():
            self._beam_client.remove_pending_request(self._beam_future)  # its answer was lost
        self._beam_request.sent(now)
        future = self._beam_client.call_async(GetParameters.Request(names=list(BEAM_PARAMETERS)))
        self._beam_future = future

        def done(result) -> None:
            if result.cancelled() or result.exception() is not None:
                self._beam_request.failed()
                return
            values = dict(zip(BEAM_PARAMETERS, map(plain_value, result.result().values), strict=False))
            self.session.note_parameters(BEAM_NODE, values, newer=False)  # events seen are newer
            self._beam_request.answer()

        future.add_done_callback(done)

    def _discover(self) -> None:
        graph = [
            (topic, types, self.count_publishers(topic))
            for topic, types in self.get_topic_names_and_types()
            if topic not in self._subs
        ]
        for topic, type_name in self.session.to_subscribe(graph):
            infos = self.get_publishers_info_by_topic(topic)
            try:
                self._subscribe(topic, type_name, matching_qos(infos, QUEUE_DEPTH))
            except (ImportError, AttributeError, bag.BagError) as err:
                self.get_logger().warning(f"cannot record {topic} ({type_name}): {err}")

    def _tick(self) -> None:
        if self.session.tick():
            self._discover()
            self._ask_beam()
        gaps = self.session.gaps
        for gap in gaps.gaps[self._gaps_reported :]:
            self.get_logger().warning(f"recording gap: {gap.describe()}")
        self._gaps_reported = len(gaps.gaps)

    def _diagnostics(self):
        """WARN while the bag misses samples or the recorder stalled, ERROR after a failed write."""
        gaps, stalls = self.session.gaps, self.session.stalls
        values = {
            "messages": self.session.received,
            "missing_samples": gaps.missing_samples,
            "gaps": gaps.gap_count,
            "stalls": stalls.stalls,
            "longest_stall_s": stalls.longest_s,
            "checked_topics": ",".join(gaps.checked()) or "none yet",
        }
        if self.session.failure is not None:
            return DiagnosticStatus.ERROR, self.session.failure, values
        losses = self.session.losses()
        if losses:
            return DiagnosticStatus.WARN, losses.removeprefix("; warning: "), values
        return DiagnosticStatus.OK, f"recording to {self.session.path}", values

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
        """Drain the subscriptions and finalize the bag (summary, statistics, metadata.yaml);
        print the session's one line."""
        if self.session.writer.closed:
            return
        if self.session.recording:
            self._drain()
        print(self.session.finish(), file=sys.stderr)


def plain_value(value) -> object:
    """An ``rcl_interfaces/ParameterValue``'s bool, int, float or str (None for other types)."""
    return {1: value.bool_value, 2: value.integer_value, 3: value.double_value, 4: value.string_value}.get(
        value.type
    )


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_identification record``."""
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
