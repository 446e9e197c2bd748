"""Progress lines of a running session (``graph`` and the experiment): one every
:data:`PROGRESS_EVERY_S` of session time."""

from __future__ import annotations

import math
from typing import Any

#: A progress line every this many seconds of session time (or of wall time, realtime).
PROGRESS_EVERY_S = 10.0


class ProgressLines:
    """``graph``'s progress while a session runs: one line each :data:`PROGRESS_EVERY_S` of
    session time, ``[graph] session time 20 of 60 s (realtime)``, in a log as on a terminal.

    Parameters
    ----------
    duration_s : float
        The session's length, s.
    clock : str
        ``realtime`` or ``lockstep`` (said in the line).
    stream : text stream
        Where the lines go.
    every_s : float
        Session time between two lines, s.
    """

    def __init__(self, duration_s: float, clock: str, stream: Any, every_s: float = PROGRESS_EVERY_S) -> None:
        self.duration_s, self.clock, self.stream, self.every_s = (
            float(duration_s),
            clock,
            stream,
            float(every_s),
        )
        self._next_s = self.every_s

    def __call__(self, elapsed_s: float) -> None:
        if elapsed_s < self._next_s or elapsed_s >= self.duration_s:
            return
        reached = self.every_s * math.floor(elapsed_s / self.every_s)
        print(
            f"[graph] session time {reached:g} of {self.duration_s:g} s ({self.clock})",
            file=self.stream,
            flush=True,
        )
        self._next_s = reached + self.every_s
