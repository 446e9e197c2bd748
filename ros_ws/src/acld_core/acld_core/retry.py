"""When to send a service request again: Fast DDS can lose its answer.

A Fast DDS server writes its answer only once its answer writer has matched the client's
reader; it waits 100 ms for that, then drops the answer (rmw_fastrtps issue 842, open for
Jazzy). ``wait_for_service`` only says that the *client* has discovered the server, so the first
request of a fresh client can go unanswered for good on a loaded machine, where discovery is
slow. Every caller of a service in the testbed therefore sends an unanswered request again
(:class:`RetriedRequest` says when); the services it calls this way must be idempotent
(parameter get, list, describe and set of one value, ``~/identify``).

Times are the caller's monotonic seconds. No rclpy: ``acld_ros.services`` wires this to clients.
"""

from __future__ import annotations

from typing import Final

#: How long an unanswered request waits before it is sent again the first time, s.
REQUEST_RETRY_S: Final = 1.0


class RetriedRequest:
    """When to send a request whose answer may be lost: at once, then again ``retry_s`` later,
    each later wait ``growth`` times the one before, until an answer comes.

    Parameters
    ----------
    retry_s : float
        Wait before the first repeat, s (> 0).
    growth : float
        Factor from one wait to the next (>= 1; 1 repeats at a fixed interval). A growing wait
        keeps a slow answer (a long identification) from being asked for again and again.

    Attributes
    ----------
    answered : bool
        An answer came.
    requests : int
        Requests sent so far.
    """

    def __init__(self, retry_s: float = REQUEST_RETRY_S, growth: float = 1.0) -> None:
        if not retry_s > 0 or not growth >= 1:
            raise ValueError(f"retry_s must be > 0 and growth >= 1, got {retry_s} and {growth}")
        self.retry_s = float(retry_s)
        self.growth = float(growth)
        self.answered = False
        self.requests = 0
        self._sent_at: float | None = None

    def wait_s(self) -> float:
        """The wait after the request sent last, s: ``retry_s * growth ** (requests - 1)``."""
        return self.retry_s * self.growth ** max(self.requests - 1, 0)

    def due(self, now_s: float) -> bool:
        """Whether to send (again) at ``now_s``: no answer yet, and the last request's wait is over."""
        return not self.answered and (self._sent_at is None or now_s - self._sent_at >= self.wait_s())

    def next_at(self) -> float | None:
        """When the next request is due, s (None: due now, or answered)."""
        if self.answered or self._sent_at is None:
            return None
        return self._sent_at + self.wait_s()

    def sent(self, now_s: float) -> None:
        """A request went out at ``now_s``."""
        self._sent_at = now_s
        self.requests += 1

    def answer(self) -> None:
        """An answer came: no more requests."""
        self.answered = True

    def failed(self) -> None:
        """The request failed (the call raised): the next chance sends again."""
        self._sent_at = None
