"""Calling a service so that a lost answer costs a repeat, not the call (see :mod:`acld_core.retry`).

Shell code (rclpy clients). Times are monotonic seconds.
"""

from __future__ import annotations

import threading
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

#: A channel is the object that sends a call and the service it calls: an rclpy ``Client`` and
#: its service name, or an ``AsyncParameterClient`` and one of its services ("set_parameters").
Channel = tuple[object, str]

#: The services each sender has had an answer from: their server has matched the sender's
#: reader, so no later answer on that channel is lost, and a call on it is sent once (a repeat
#: of a slow call would be served twice, and counted twice by a server that counts what it
#: refuses).
_ANSWERED: weakref.WeakKeyDictionary[object, set[str]] = weakref.WeakKeyDictionary()
_ANSWERED_LOCK = threading.Lock()


def has_answered(channel: Channel) -> bool:
    """Whether a call on ``channel`` has had an answer (its later calls are sent once)."""
    owner, service = channel
    with _ANSWERED_LOCK:
        return service in _ANSWERED.get(owner, ())


def _record_answer(channel: Channel) -> None:
    owner, service = channel
    with _ANSWERED_LOCK:
        _ANSWERED.setdefault(owner, set()).add(service)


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

    Only the calls of a client that has had no answer yet are repeated (see ``channel`` of
    :func:`first_answer`). The first call's service must be idempotent: a slow answer and a
    repeat can both be served (:func:`call_once` sends a call exactly once). The requests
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
    return first_answer(
        lambda: client.call_async(request),
        wait_until,
        timeout_s,
        retry_s,
        growth,
        withdraw=client.remove_pending_request,
        channel=(client, client.srv_name),
    )


def first_answer(
    send: Callable[[], Future],
    wait_until: WaitUntil,
    timeout_s: float,
    retry_s: float = REQUEST_RETRY_S,
    growth: float = CALL_RETRY_GROWTH,
    withdraw: Callable[[Future], Any] | None = None,
    channel: Channel | None = None,
) -> Any | None:
    """:func:`call_until_answered` for any call that returns a future (``send``), such as the
    calls of rclpy's ``AsyncParameterClient``.

    Parameters
    ----------
    send : callable
        Sends the call once and returns its future.
    wait_until : WaitUntil
        How to wait while the sender's node is spun.
    timeout_s : float
        Longest wait for an answer, s.
    retry_s, growth : float
        First wait before a repeat, s, and the factor from one wait to the next.
    withdraw : callable, optional
        Applied to each future still pending at the end (``Client.remove_pending_request``).
    channel : Channel, optional
        The sender and service of the call. The answer Fast DDS loses is the one to a reader
        its server has not matched yet, and a channel that has had an answer is matched: a
        call on it is sent once. Without a channel every call is repeated while unanswered.

    Returns
    -------
    result or None
        The first future's result; None when none came within ``timeout_s``.
    """
    if channel is not None and has_answered(channel):
        retry_s = max(float(timeout_s), retry_s)  # sent once: the wait ends before a repeat is due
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
                result = done.result()
                if channel is not None:
                    _record_answer(channel)
                return result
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


def call_once(
    send: Callable[[], Future],
    open_with: Callable[[], Future],
    channel: Channel,
    wait_until: WaitUntil,
    timeout_s: float,
    withdraw: Callable[[Future], Any] | None = None,
) -> Any | None:
    """Send ``send()`` exactly once on ``channel`` and return its answer (None after
    ``timeout_s`` s).

    A channel that has had no answer yet is opened first with ``open_with()``, a call without
    effect on the same service (an empty parameter set), repeated until answered
    (:func:`first_answer`): so a call the server counts (a refused set) is served once, even
    when its answer is slower than the first repeat would wait.

    Parameters
    ----------
    send, open_with : callable
        Send the call, and the call without effect, once; each returns its future.
    channel : Channel
        The sender and the service both calls go to.
    wait_until : WaitUntil
        How to wait while the sender's node is spun.
    timeout_s : float
        Longest wait, s, for the opening call and again for the call.
    withdraw : callable, optional
        Applied to each future still pending at the end.

    Returns
    -------
    result or None
        The answer to ``send()``; None when the channel did not open or the call was not
        answered in time.
    """
    if not has_answered(channel):
        if first_answer(open_with, wait_until, timeout_s, withdraw=withdraw, channel=channel) is None:
            return None
    return first_answer(send, wait_until, timeout_s, withdraw=withdraw, channel=channel)
