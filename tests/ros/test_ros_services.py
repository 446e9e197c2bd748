"""A service call that survives a lost answer (acld_ros.services.call_until_answered), and one
sent exactly once (acld_ros.services.call_once).

In-process, no DDS, on a simulated clock: a client whose first answers are lost, as Fast DDS
loses the answer to a fresh client whose reader its server has not matched yet
(acld_core.retry).
"""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from rclpy.task import Future

from acld_ros import services
from acld_ros.services import call_once, call_until_answered, first_answer, has_answered, sleep_until

STEP_S = 0.005


class LossyServer:
    """A client and its server on a simulated clock: request ``answered_from`` (0-based) and
    later ones are answered ``answer_after_s`` after they were sent, earlier ones are lost."""

    def __init__(self, answered_from: int, answer_after_s: float = 0.0) -> None:
        self.srv_name = "/node/service"
        self.answered_from = answered_from
        self.answer_after_s = answer_after_s
        self.now = 0.0
        self.sent: list[tuple[float, Future]] = []
        self.removed: list[Future] = []
        self.requests: list = []

    def monotonic(self) -> float:
        return self.now

    def call_async(self, request) -> Future:
        future = Future()
        self.sent.append((self.now, future))
        self.requests.append(request)
        return future

    def remove_pending_request(self, future: Future) -> None:
        self.removed.append(future)

    def wait_until(self, predicate, timeout_s: float) -> bool:
        """The caller's wait: time passes in steps and the server answers what it answers."""
        deadline = self.now + timeout_s
        while True:
            for index, (at, future) in enumerate(self.sent):
                if index >= self.answered_from and not future.done() and self.now >= at + self.answer_after_s:
                    future.set_result(f"answer {index}")
            if predicate() or self.now >= deadline:
                return predicate()
            self.now = round(self.now + STEP_S, 6)


@pytest.fixture
def server(monkeypatch):
    def make(answered_from: int, answer_after_s: float = 0.0) -> LossyServer:
        made = LossyServer(answered_from, answer_after_s)
        monkeypatch.setattr(services.time, "monotonic", made.monotonic)
        return made

    return make


def test_an_answer_lost_twice_costs_two_repeats_and_the_call_still_answers(server):
    lossy = server(answered_from=2)
    answer = call_until_answered(lossy, "request", lossy.wait_until, timeout_s=5.0, retry_s=1.0, growth=2.0)
    assert answer == "answer 2"
    assert [at for at, _ in lossy.sent] == [0.0, 1.0, 3.0]  # waits of 1 s, then 2 s
    assert lossy.removed == [lossy.sent[0][1], lossy.sent[1][1]]  # the lost ones are withdrawn


def test_a_slow_answer_is_taken_and_not_asked_for_again_and_again(server):
    lossy = server(answered_from=0, answer_after_s=2.5)  # a long identification
    answer = call_until_answered(lossy, "request", lossy.wait_until, timeout_s=30.0, retry_s=1.0, growth=2.0)
    assert answer == "answer 0"
    assert [at for at, _ in lossy.sent] == [0.0, 1.0]  # the next repeat was due at 3 s
    assert lossy.removed == [lossy.sent[1][1]]


def test_no_answer_in_time_is_none_with_every_request_withdrawn(server):
    lossy = server(answered_from=10**6)
    answer = call_until_answered(lossy, "request", lossy.wait_until, timeout_s=10.0, retry_s=1.0, growth=2.0)
    assert answer is None and lossy.now == 10.0
    assert [at for at, _ in lossy.sent] == [0.0, 1.0, 3.0, 7.0]
    assert lossy.removed == [future for _, future in lossy.sent]


def test_sleep_until_returns_as_soon_as_the_predicate_holds_and_false_at_the_timeout():
    calls = []
    assert sleep_until(lambda: calls.append(1) or len(calls) >= 3, timeout_s=60.0, poll_s=0.0)
    assert len(calls) == 3
    assert sleep_until(lambda: False, timeout_s=0.0) is False


def test_a_client_answered_once_is_not_repeated_so_a_slow_answer_is_served_once(server):
    lossy = server(answered_from=1, answer_after_s=0.5)  # the first answer lost, then slow ones
    assert call_until_answered(lossy, "first", lossy.wait_until, timeout_s=10.0) == "answer 1"
    assert len(lossy.sent) == 2  # lost once: repeated after 1 s
    lossy.answer_after_s = 2.5  # slower than the first repeat would wait
    assert call_until_answered(lossy, "second", lossy.wait_until, timeout_s=10.0) == "answer 2"
    assert len(lossy.sent) == 3  # sent once: the server counts one request


def test_a_counted_call_is_served_once_after_the_lost_answers_of_its_opening_call(server):
    lossy = server(answered_from=2, answer_after_s=2.5)  # two answers lost, then slow ones
    channel = (lossy, "set_parameters")
    answer = call_once(
        lambda: lossy.call_async("set"),
        lambda: lossy.call_async("empty set"),
        channel,
        lossy.wait_until,
        timeout_s=30.0,
        withdraw=lossy.remove_pending_request,
    )
    assert answer == "answer 3"
    # the opening call repeated at 1 s and 3 s and answered at 5.5 s; the set sent once after
    assert lossy.requests == ["empty set"] * 3 + ["set"]
    assert [at for at, _ in lossy.sent] == [0.0, 1.0, 3.0, 5.5]
    assert has_answered(channel) and not has_answered((lossy, "get_parameters"))
    answer = call_once(
        lambda: lossy.call_async("second set"),
        lambda: lossy.call_async("empty set"),
        channel,
        lossy.wait_until,
        timeout_s=30.0,
    )
    assert answer == "answer 4" and lossy.requests[-1] == "second set" and len(lossy.sent) == 5


def test_a_counted_call_is_not_sent_when_its_channel_never_opens(server):
    lossy = server(answered_from=10**6)
    answer = call_once(
        lambda: lossy.call_async("set"),
        lambda: lossy.call_async("empty set"),
        (lossy, "set_parameters"),
        lossy.wait_until,
        timeout_s=4.0,
    )
    assert answer is None and "set" not in lossy.requests


def test_first_answer_repeats_on_each_channel_until_that_channel_has_answered(server):
    lossy = server(answered_from=1, answer_after_s=1.5)
    get = (lossy, "get_parameters")
    assert first_answer(lambda: lossy.call_async("get"), lossy.wait_until, 10.0, channel=get) == "answer 1"
    assert len(lossy.sent) == 2
    # another service of the same sender has not been answered: its slow call is repeated
    other = first_answer(lambda: lossy.call_async("list"), lossy.wait_until, 10.0, channel=(lossy, "list"))
    assert other == "answer 2" and len(lossy.sent) == 4
    # the answered channel: sent once although slower than the first repeat would wait
    assert first_answer(lambda: lossy.call_async("get"), lossy.wait_until, 10.0, channel=get) == "answer 4"
    assert len(lossy.sent) == 5
