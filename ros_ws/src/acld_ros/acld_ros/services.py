"""Calling a service so that a lost answer costs a repeat, not the call (see :mod:`acld_core.retry`).

Shell code (rclpy clients). Times are monotonic seconds.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable
from typing import Any

from rclpy.client import Client
from rclpy.task import Future

from acld_core.retry import REQUEST_RETRY_S, RetriedRequest

#: Growth of the wait between repeats of a call (1, 2, 4, ... s): a slow answer is not asked for
#: again and again, a lost one is asked for again within a second.
CALL_RETRY_GROWTH = 2.0

#: Clients that have had an answer: their server has matched their reader, so no later answer
#: to them is lost, and a call on them is sent once (a repeat of a slow call would be served
#: twice, and counted twice by a server that counts what it refuses).
_ANSWERED_CLIENTS: weakref.WeakSet[Client] = weakref.WeakSet()

#: ``wait_until(predicate, timeout_s)``: return once ``predicate()`` is true or ``timeout_s`` s have
#: passed, while something spins the client's node (the caller's own spin loop, or a sleep while
#: an executor thread spins).
WaitUntil = Callable[[Callable[[], bool], float], Any]


def sleep_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.002) -> bool:
    """A :data:`WaitUntil` for a node spun by another thread: poll ``predicate`` every ``poll_s`` s."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def call_until_answered(
    client: Client,
    request: Any,
    wait_until: WaitUntil,
    timeout_s: float,
    retry_s: float = REQUEST_RETRY_S,
    growth: float = CALL_RETRY_GROWTH,
) -> Any | None:
    """Send ``request`` and again while unanswered (:class:`acld_core.retry.RetriedRequest`);
    return the first answer, or None if none came within ``timeout_s``.

    Only the calls of a client that has had no answer yet are repeated: the answer Fast DDS
    loses is the one to a reader its server has not matched, and a client that has been answered
    once is matched. The first call's service must be idempotent: a slow answer and a repeat can
    both be served. The requests
    still pending when the call returns are withdrawn from the client (a late answer to them is
    dropped). Call it after ``client.wait_for_service``.

    Parameters
    ----------
    client : rclpy.client.Client
        The service client.
    request
        The request message.
    wait_until : WaitUntil
        How to wait while the client's node is spun (see :data:`WaitUntil`).
    timeout_s : float
        Longest wait for an answer, s.
    retry_s, growth : float
        First wait before a repeat, s, and the factor from one wait to the next.

    Returns
    -------
    response or None
        The service's answer; None when none came in time.

    Raises
    ------
    Exception
        What the call's future raised (the client was destroyed, the context shut down).
    """
    if client in _ANSWERED_CLIENTS:
        retry_s = max(float(timeout_s), retry_s)  # sent once: the wait ends before a repeat is due
    answer = first_answer(
        lambda: client.call_async(request),
        wait_until,
        timeout_s,
        retry_s,
        growth,
        withdraw=client.remove_pending_request,
    )
    if answer is not None:
        _ANSWERED_CLIENTS.add(client)
    return answer


def first_answer(
    send: Callable[[], Future],
    wait_until: WaitUntil,
    timeout_s: float,
    retry_s: float = REQUEST_RETRY_S,
    growth: float = CALL_RETRY_GROWTH,
    withdraw: Callable[[Future], Any] | None = None,
) -> Any | None:
    """:func:`call_until_answered` for any call that returns a future (``send``), such as the
    calls of rclpy's ``AsyncParameterClient``; ``withdraw`` (if given) is applied to each future
    still pending at the end. Returns the first future's result, or None after ``timeout_s`` s.
    """
    schedule = RetriedRequest(retry_s, growth)
    deadline = time.monotonic() + timeout_s
    pending: list[Future] = []

    def answered() -> Future | None:
        return next((future for future in pending if future.done()), None)

    try:
        while True:
            now = time.monotonic()
            done = answered()
            if done is not None:
                return done.result()
            if now >= deadline:
                return None
            if schedule.due(now):
                pending.append(send())
                schedule.sent(now)
            next_at = schedule.next_at() or now
            wait_until(lambda: answered() is not None, max(0.0, min(next_at, deadline) - now))
    finally:
        if withdraw is not None:
            for future in pending:
                if not future.done():
                    withdraw(future)
