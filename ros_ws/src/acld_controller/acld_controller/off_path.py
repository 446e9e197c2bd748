"""The controller node's check process: controller files read and checked off the sample path.

A controller file is read and checked in a process of its own, so that a hostile file (slow
to parse, huge) costs the node neither its interpreter lock nor its memory, and a check that
hangs can be killed. The process is not forked from the node: the node runs DDS and executor
threads, and a fork copies a process whose other threads may hold locks (the allocator's,
the logger's, DDS's) that nothing in the child will ever release. It is started with
``spawn`` (a fresh interpreter, started by fork and exec like :mod:`subprocess`, which is
safe in a threaded process) when the node is created; it lowers its CPU priority to the
lowest (its imports take a second of CPU while the session starts), imports the checks'
modules (:data:`PRELOAD`) once, then runs one check after another. It ignores SIGINT: Ctrl-C
and the graph's stop signal the whole process group, and the process ends with its node
anyway (below). ``spawn`` also starts multiprocessing's resource tracker, one more small
interpreter that exits with the node. A check that is killed at its time
limit takes the process with it; a new one is started at once for the next check.

The process ends with the node: :meth:`CheckWorker.stop` at the node's close, the
multiprocessing exit handler for a daemon child at interpreter exit, and, when the node is
killed, the end of file on its pipe.

No rclpy here: the node polls a :class:`CheckWorker` between samples.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

#: The modules the check process imports before it says it is ready (the checks' own).
PRELOAD = ("acld_controller.bank",)
CONTEXT = multiprocessing.get_context("spawn")
#: What the check process sends once it has imported :data:`PRELOAD`.
READY = "ready"


@dataclass(frozen=True)
class Failure:
    """A check that raised instead of returning (the checks return their refusals, so only a
    crash such as MemoryError): the exception's type name."""

    error: str


def serve(connection: Any, preload: Sequence[str]) -> None:
    """The check process: import ``preload``, say :data:`READY`, then for each
    ``(function, args)`` received send back ``function(*args)`` (or a :class:`Failure`).

    Returns at the end of file, when the node has closed its end or is gone.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node stops it; see the module docstring
    os.nice(19)
    for name in preload:
        importlib.import_module(name)
    connection.send(READY)
    while True:
        try:
            function, args = connection.recv()
        except EOFError:
            return
        except Exception as err:  # a request that does not unpickle here
            connection.send(Failure(type(err).__name__))
            continue
        try:
            value = function(*args)
        except Exception as err:
            value = Failure(type(err).__name__)
        try:
            connection.send(value)
        except Exception as err:  # a value that does not pickle: nothing was written
            connection.send(Failure(type(err).__name__))


class CheckWorker:
    """The node's check process, one check at a time.

    Use: :meth:`start` at node creation; per check, wait until :meth:`ready`, :meth:`submit`,
    poll :meth:`done`, then :meth:`result`, or :meth:`restart` when it takes too long.
    """

    def __init__(self) -> None:
        self._process: Any = None
        self._connection: Any = None
        self._ready = False

    def start(self) -> None:
        """Start the process if none runs (it imports :data:`PRELOAD` meanwhile)."""
        if self._process is not None:
            return
        ours, theirs = CONTEXT.Pipe()
        self._process = CONTEXT.Process(
            target=serve, args=(theirs, PRELOAD), name="acld_controller_checks", daemon=True
        )
        try:
            self._process.start()
        finally:
            theirs.close()  # the child has its own copy: its exit is our end of file
        self._connection = ours
        self._ready = False

    def ready(self) -> bool:
        """True once the process has imported :data:`PRELOAD` (or has died: :meth:`result`
        then says so); does not wait."""
        self.start()
        if not self._ready and self._connection.poll(0):
            try:
                self._ready = self._connection.recv() == READY
            except (EOFError, OSError):
                self._ready = True  # dead at start-up: the next result reports it
        return self._ready

    def submit(self, function: Callable[..., Any], *args: Any) -> None:
        """Send ``function(*args)`` to the process; ``function`` is pickled by name (a
        module-level function), ``args`` by value. Call when :meth:`ready`."""
        try:
            self._connection.send((function, args))
        except OSError:
            pass  # a dead process: done() is true at once and result() says why

    def done(self) -> bool:
        """True when the result (or the process's end) can be read without waiting."""
        return bool(self._connection.poll(0))

    def result(self, what: str) -> Any:
        """The check's value, or ``"{what} failed (REASON)"`` when it raised or the process
        ended without one (a new process is then started). Call when :meth:`done`."""
        try:
            value = self._connection.recv()
        except (EOFError, OSError) as err:
            self.restart()
            return f"{what} failed ({type(err).__name__})"
        if isinstance(value, Failure):
            return f"{what} failed ({value.error})"
        return value

    def restart(self) -> None:
        """Kill the process (a check that hangs) and start a new one."""
        self.stop()
        self.start()

    def stop(self) -> None:
        """Kill the process if it runs, reap it and close the pipe."""
        process, self._process = self._process, None
        if process is None:
            return
        self._connection.close()
        if process.is_alive():
            process.kill()
        process.join()
        process.close()
