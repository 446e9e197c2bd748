"""The shared reader QoS of acld_ros.topics: the deep reader of a whole session, and the reader
that matches every publisher of a topic (the recorder's discovered topics, ``ros2 topic echo``).
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

pytestmark = pytest.mark.ros

pytest.importorskip("rclpy")

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from acld_ros.topics import DEEP_QUEUE_DEPTH, DEEP_READER_QOS, SIGNAL_QOS, matching_qos  # noqa: E402

RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
LATCHED, VOLATILE = DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE


def _publisher(reliability, durability):
    """A publisher's endpoint info as far as the choice reads it."""
    return SimpleNamespace(qos_profile=QoSProfile(depth=10, reliability=reliability, durability=durability))


def test_the_deep_reader_is_the_contracts_qos_with_a_deep_queue():
    assert DEEP_QUEUE_DEPTH == 10000
    assert DEEP_READER_QOS.depth == DEEP_QUEUE_DEPTH
    assert DEEP_READER_QOS.history == HistoryPolicy.KEEP_LAST
    # What matching looks at is the contract's: a deep reader matches every signal writer.
    assert (DEEP_READER_QOS.reliability, DEEP_READER_QOS.durability) == (
        SIGNAL_QOS.reliability,
        SIGNAL_QOS.durability,
    )


@pytest.mark.parametrize(
    ("publishers", "expected"),
    [
        ([], (BEST_EFFORT, VOLATILE)),
        ([(RELIABLE, VOLATILE)], (RELIABLE, VOLATILE)),
        ([(RELIABLE, LATCHED)], (RELIABLE, LATCHED)),
        ([(RELIABLE, LATCHED), (RELIABLE, VOLATILE)], (RELIABLE, VOLATILE)),
        ([(RELIABLE, LATCHED), (BEST_EFFORT, LATCHED)], (BEST_EFFORT, LATCHED)),
        ([(BEST_EFFORT, VOLATILE), (RELIABLE, LATCHED)], (BEST_EFFORT, VOLATILE)),
    ],
)
def test_the_matching_reader_asks_only_what_every_publisher_offers(publishers, expected):
    qos = matching_qos([_publisher(*offered) for offered in publishers], depth=25)
    assert (qos.reliability, qos.durability) == expected
    assert (qos.depth, qos.history) == (25, HistoryPolicy.KEEP_LAST)
