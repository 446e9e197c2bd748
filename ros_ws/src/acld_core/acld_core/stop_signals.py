"""SIGINT and SIGTERM as a stop request a loop polls (no ROS).

Every process of the testbed that must finish its work before it exits (a recorder finalizing
its bag, a container stopping its nodes in order) installs :class:`StopSignals`: a signal then
only sets a flag, and the loop stops at its next turn with everything still up.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class StopSignals:
    """SIGINT and SIGTERM as a stop request the recorder polls; a context manager.

    While installed, either signal only sets :attr:`requested` (no exception lands in the
    middle of a write). :meth:`held` ignores both while the bag is finalized, so a second
    Ctrl-C cannot leave a half-written summary. The previous handlers come back on exit.
    Install from the main thread (Python delivers signals there only).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self._event = threading.Event()
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        return self._event.is_set()

    def request(self) -> None:
        self._event.set()

    def __enter__(self) -> StopSignals:
        for signum in self.SIGNALS:
            self._previous[signum] = signal.signal(signum, lambda _s, _f: self._event.set())
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, handler in self._previous.items():
            # None: a handler installed outside Python; leave the signal ignored then.
            signal.signal(signum, handler if handler is not None else signal.SIG_IGN)
        self._previous.clear()

    @contextmanager
    def held(self) -> Iterator[None]:
        """Ignore both signals inside the block (the finalization), then listen again."""
        saved = {}
        for signum in self.SIGNALS:
            try:
                saved[signum] = signal.signal(signum, signal.SIG_IGN)
            except ValueError:  # not the main thread: nothing to hold
                pass
        try:
            yield
        finally:
            for signum, handler in saved.items():
                signal.signal(signum, handler if handler is not None else signal.SIG_IGN)
