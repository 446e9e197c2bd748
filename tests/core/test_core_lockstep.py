"""The lockstep start's rules (acld_core.lockstep): subscription order and the wait parameter."""

from __future__ import annotations

from acld_core.contract import CLOCK_TOPIC, SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
from acld_core.lockstep import MAX_WAIT_SUBSCRIBERS, WAIT_SUBSCRIBERS, laser_last, publisher_wait_spec


def test_the_laser_topic_is_subscribed_last_and_the_others_keep_their_order():
    assert laser_last([TIP_TOPIC, VOLTAGE_TOPIC, SPEAKER_TOPIC, CLOCK_TOPIC]) == [
        VOLTAGE_TOPIC,
        SPEAKER_TOPIC,
        CLOCK_TOPIC,
        TIP_TOPIC,
    ]
    pairs = [("tip", TIP_TOPIC), ("voltage", VOLTAGE_TOPIC)]
    assert laser_last(pairs, topic_of=lambda pair: pair[1]) == [
        ("voltage", VOLTAGE_TOPIC),
        ("tip", TIP_TOPIC),
    ]
    assert laser_last([VOLTAGE_TOPIC]) == [VOLTAGE_TOPIC]  # no laser topic: unchanged


def test_the_wait_parameter_starts_at_once_by_default_and_says_what_it_holds():
    spec = publisher_wait_spec("creates its publisher")
    assert spec.name == WAIT_SUBSCRIBERS and spec.default == 0 and not spec.runtime
    assert (spec.low, spec.high) == (0, MAX_WAIT_SUBSCRIBERS)
    assert "before it creates its publisher (0 to 64;" in spec.description
    assert TIP_TOPIC in spec.description
