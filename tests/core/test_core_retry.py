"""When a service request is sent again (acld_core.retry): Fast DDS can lose an answer."""

from __future__ import annotations

import pytest

from acld_core.retry import REQUEST_RETRY_S, RetriedRequest


def test_a_request_whose_answer_is_lost_is_sent_again_until_one_answer_comes():
    # The recorder's request for the beam's parameters: a fixed interval.
    request = RetriedRequest(retry_s=1.0)
    assert request.due(10.0) and request.next_at() is None
    request.sent(10.0)
    assert not request.due(10.5)  # an answer may still come
    assert request.next_at() == 11.0 and request.due(11.0)  # none within retry_s: send again
    request.sent(11.0)
    request.failed()  # the call raised: the next chance sends again
    assert request.due(11.1)
    request.sent(11.1)
    request.answer()
    assert not request.due(100.0) and request.next_at() is None and request.requests == 3


def test_a_growing_wait_doubles_from_one_repeat_to_the_next():
    request = RetriedRequest(retry_s=REQUEST_RETRY_S, growth=2.0)
    sent = []
    now = 0.0
    while now <= 20.0:
        if request.due(now):
            request.sent(now)
            sent.append(now)
        now = round(now + 0.25, 2)
    assert sent == [0.0, 1.0, 3.0, 7.0, 15.0]  # waits of 1, 2, 4, 8 s


@pytest.mark.parametrize(("retry_s", "growth"), [(0.0, 1.0), (-1.0, 2.0), (1.0, 0.5), (float("nan"), 1.0)])
def test_a_schedule_that_would_not_wait_or_would_shrink_is_refused(retry_s, growth):
    with pytest.raises(ValueError, match="retry_s must be > 0 and growth >= 1"):
        RetriedRequest(retry_s, growth)
