"""What every node's topics share: the contract's QoS, stamps, publisher labels, /diagnostics.

Shell code (rclpy). Units are SI at this boundary; stamps are integer nanoseconds only where
messages need them.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Mapping, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from acld_core.contract import DIAGNOSTICS_TOPIC
from acld_ros.parameter_service import refusal_counts
from acld_ros.spin import executor_name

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


#: QoS of a state said once and read by whoever joins later (a latched topic, as ROS calls
#: it): reliable, transient local, the last message kept.
LATCHED_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def signal_publisher_qos(lockstep: bool) -> QoSProfile:
    """QoS of a signal topic's publisher: the contract's, deeper in lockstep (see above)."""
    return LOCKSTEP_SIGNAL_QOS if lockstep else SIGNAL_QOS


#: Queue depth of a reader that takes every message of a session (the recorder, the
#: identifier): deep enough that a burst is never overwritten before it is taken.
DEEP_QUEUE_DEPTH = 10000
#: Reader QoS of such a node on the signal topics: the contract's (reliable, keep-last), with
#: the deep queue.
DEEP_READER_QOS = QoSProfile(
    depth=DEEP_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)


def matching_qos(infos: Sequence, depth: int) -> QoSProfile:
    """A reader QoS that matches every publisher of a topic (as ``ros2 topic echo`` and
    ``ros2 bag record`` choose it): reliable only if every publisher offers reliable, transient
    local only if every one offers it; best effort and volatile when there is none.

    Parameters
    ----------
    infos : sequence of rclpy.topic_endpoint_info.TopicEndpointInfo
        The topic's publishers, as returned by ``Node.get_publishers_info_by_topic``.
    depth : int
        Keep-last depth of the reader's queue, messages.

    Returns
    -------
    QoSProfile
        Keep-last ``depth``, with the reliability and durability every publisher is compatible with.
    """
    reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    durable = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else DurabilityPolicy.VOLATILE,
    )


_NS = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


# CDR readers for the messages a node takes on its sample path with ``raw=True``: rclpy would
# build a message object (and one per nested field) for each take, several microseconds per
# message, to hand over three numbers. Layout (XCDR1, as rmw_fastrtps writes it): a 4-byte
# encapsulation header (byte 1: 1 little endian, 0 big endian), then the fields, each aligned
# to its size counted from the end of that header.
_ENCAPSULATION = 4
_TIME = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}
_TIME_AND_LENGTH = {True: struct.Struct("<iII"), False: struct.Struct(">iII")}
_VECTOR3 = {True: struct.Struct("<ddd"), False: struct.Struct(">ddd")}


class CdrError(ValueError):
    """Bytes that are not the CDR of the message asked for (too short)."""


def cdr_time_ns(data: bytes) -> int:
    """Stamp of a serialized message whose first field is a ``builtin_interfaces/Time``
    (``rosgraph_msgs/Clock``), ns: what :func:`stamp_to_ns` gives for the deserialized one.

    Raises
    ------
    CdrError
        ``data`` is shorter than the header and a Time (12 bytes).
    """
    if len(data) < _ENCAPSULATION + 8:
        raise CdrError(f"CDR message of {len(data)} bytes is too short to hold a Time")
    sec, nanosec = _TIME[data[1] == 1].unpack_from(data, _ENCAPSULATION)
    return sec * _NS + nanosec


def cdr_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """``(stamp ns, x, y, z)`` of a serialized ``geometry_msgs/Vector3Stamped``.

    The same numbers, bit for bit, as :func:`stamp_to_ns` of its ``header.stamp`` and its
    ``vector`` after deserialization (any ``frame_id``).

    Raises
    ------
    CdrError
        ``data`` is too short for the frame_id length it declares and the vector.
    """
    if len(data) < _ENCAPSULATION + 12:
        raise CdrError(f"CDR message of {len(data)} bytes is too short to hold a Vector3Stamped")
    little = data[1] == 1
    sec, nanosec, frame_id_length = _TIME_AND_LENGTH[little].unpack_from(data, _ENCAPSULATION)
    offset = 12 + frame_id_length  # past the string, counted from the end of the header
    offset += -offset % 8  # the doubles are 8-aligned
    if len(data) < _ENCAPSULATION + offset + 24:
        raise CdrError(f"CDR message of {len(data)} bytes is too short for its Vector3Stamped")
    x, y, z = _VECTOR3[little].unpack_from(data, _ENCAPSULATION + offset)
    return sec * _NS + nanosec, x, y, z


def ns_to_stamp(nanoseconds: int) -> Time:
    """Integer nanoseconds to ``builtin_interfaces/Time``."""
    nanoseconds = int(nanoseconds)
    return Time(sec=nanoseconds // _NS, nanosec=nanoseconds % _NS)


def set_stamp(stamp: Time, nanoseconds: int) -> None:
    """Write integer nanoseconds into ``stamp`` in place (a message reused on the sample path
    allocates no new ``Time``)."""
    stamp.sec = nanoseconds // _NS
    stamp.nanosec = nanoseconds % _NS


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


def split_by_type(infos: Iterable, type_name: str) -> tuple[list, list]:
    """The endpoints of ``infos`` whose type is ``type_name`` (``pkg/msg/Type``), and the others.

    A publisher of another type on a signal topic cannot deliver a message to the signal's
    readers (DDS matches a reader only with writers of its type): it is no second source of
    the signal and must not count as one, only be reported.
    """
    same = [info for info in infos if info.topic_type == type_name]
    other = [info for info in infos if info.topic_type != type_name]
    return same, other


def publisher_labels(infos: Iterable) -> list[str]:
    """:func:`publisher_label` of each endpoint of ``infos``, sorted (the diagnostics' order)."""
    return sorted(publisher_label(info) for info in infos)


class DiagnosticsPublisher:
    """Publishes one DiagnosticStatus per node on /diagnostics at a fixed wall rate.

    Every status carries the key ``executor``: the executor that spins the node
    (:func:`executor_name`), after the node's own values, and, for a node whose parameter
    services are hardened, what they refused (:class:`acld_ros.parameter_service.RefusalCounts`).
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
        counts = refusal_counts(self._node)
        if counts is not None:
            values.update(counts.as_diagnostics())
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
