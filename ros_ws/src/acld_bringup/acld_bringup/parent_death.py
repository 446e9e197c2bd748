"""Processes that do not outlive the process that started them (Linux ``PR_SET_PDEATHSIG``).

A supervisor that is killed (SIGKILL, an OOM kill, a test's last resort) runs no exit handler,
and children in sessions of their own would live on: a recorder would go on recording into a
domain that the next graph may claim. :func:`tie_to_parent` asks the kernel to send a signal
when the parent goes; :func:`tied_command` wraps a command so that it does so in a fresh,
single-threaded process before it execs the command (``preexec_fn`` is not safe in a parent
with threads, such as the graph supervisor with its rclpy spin thread). The signal follows the
thread that started the child, so a supervisor starts its children from its main thread.

Usage of the wrapper (what :func:`tied_command` builds; the file runs with the standard
library only)::

    python .../acld_bringup/parent_death.py PARENT_PID SIGNAL COMMAND [ARG ...]

Elsewhere than on Linux the command runs untied.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Sequence

#: prctl option: the signal this process gets when its parent thread ends.
PR_SET_PDEATHSIG = 1


def tie_to_parent(parent_pid: int, signum: int) -> None:
    """Have this process receive ``signum`` when its parent ends; exit 1 if it already has.

    Parameters
    ----------
    parent_pid : int
        The pid of the process that started this one (checked after the tie: a parent that
        ended before it would never send the signal).
    signum : int
        The signal to receive (SIGTERM lets a node shut down cleanly; SIGKILL does not wait).
    """
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signum))
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:
        os._exit(1)


def tied_command(command: Sequence[str], signum: int = signal.SIGTERM) -> list[str]:
    """``command`` wrapped so that it gets ``signum`` when the calling process ends.

    Parameters
    ----------
    command : sequence of str
        The program and its arguments.
    signum : int
        The signal the command gets when this process (the thread that starts it) ends.

    Returns
    -------
    list of str
        The command line to start instead (same pid, same program after the exec).
    """
    # The file itself, not ``-m``: it needs the standard library only, whatever the path is.
    return [sys.executable, os.path.abspath(__file__), str(os.getpid()), str(int(signum)), *command]


def main(argv: Sequence[str] | None = None) -> int:
    """Tie this process to its parent, then exec the command (see the module docstring)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 3 or not args[0].isdigit() or not args[1].isdigit():
        print("usage: parent_death.py PARENT_PID SIGNAL COMMAND [ARG ...]", file=sys.stderr)
        return 2
    tie_to_parent(int(args[0]), int(args[1]))
    try:
        os.execvp(args[2], args[2:])
    except OSError as err:
        print(f"parent_death: cannot run {args[2]}: {err}", file=sys.stderr)
        return 127
    return 0  # not reached: execvp replaces this process


if __name__ == "__main__":
    sys.exit(main())
