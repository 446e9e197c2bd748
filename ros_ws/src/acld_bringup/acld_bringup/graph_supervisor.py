"""The supervisor of a session's child processes (no ROS): start in order, watch, stop in the
safe order (SIGINT, then SIGTERM, then SIGKILL), and what happened (:class:`Outcome`). A
composed session has one child, the container; one process per node has one child each."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from acld_bringup.graph_plan import CONTAINER, EXIT_CHILD_DIED, start_sequence, stop_sequence
from acld_bringup.parent_death import tied_command


class Child:
    """One supervised child process in its own process group, output to a log file."""

    def __init__(self, role: str, command: Sequence[str], log_path: Path, env: Mapping[str, str] | None):
        self.role = role
        self.command = list(command)
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("wb")
        # Own session: a Ctrl-C on the terminal reaches the supervisor only, which then stops
        # the children in the safe order. Tied to the supervisor: if it is killed before it
        # could stop them, each child gets SIGTERM (a recorder still finalizes its bag) rather
        # than living on in a domain the next graph may claim.
        self.popen = subprocess.Popen(
            tied_command(self.command),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=dict(env) if env is not None else None,
            start_new_session=True,
        )

    def poll(self) -> int | None:
        return self.popen.poll()

    def signal(self, signum: int) -> None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signum)
            except (ProcessLookupError, PermissionError):
                pass

    def stop(self, grace_s: float) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL; the exit code."""
        for signum, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self.signal(signum)
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        try:  # anything left in the group (a node whose ros2 run wrapper already exited)
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._log.close()
        return self.popen.returncode

    def tail(self, lines: int = 15) -> str:
        try:
            self._log.flush()
        except ValueError:
            pass
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])


@dataclass
class Outcome:
    """How a session ended.

    Attributes
    ----------
    reason : str
        ``finished`` (duration reached), ``interrupted`` (Ctrl-C / SIGTERM) or ``child_died``.
    failed : str or None
        Role of the child that died on its own.
    failed_code : int or None
        Its exit code (negative: killed by that signal).
    exit_codes : dict
        Exit code of every child after the stop, by role.
    stop_sequence : list of str
        Roles in the order they were stopped.
    """

    reason: str
    failed: str | None = None
    failed_code: int | None = None
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    stop_sequence: list[str] = field(default_factory=list)

    @property
    def exit_status(self) -> int:
        return EXIT_CHILD_DIED if self.reason == "child_died" else 0


class Supervisor:
    """Starts children in order, watches them, stops them in the safe order.

    Parameters
    ----------
    commands : dict
        ``{role: command line}``.
    log_dir : Path
        One log file per child, ``ROLE.log``.
    env : dict, optional
        Environment of the children (default: this process's).
    grace_s : float
        Time each child is given to exit after SIGINT, s.
    before_stop : callable, optional
        Called once before the stop sequence (the shell switches the controller off there).
    on_event : callable, optional
        ``on_event(text)`` for progress lines (default: print to stderr).
    lockstep_drain_s : float, optional
        Lockstep graphs: stop the beam first, then wait this long (s) before stopping the
        others, so that the recorder receives every sample still in flight, including
        reliable repairs of samples its transport dropped while it was descheduled.
    """

    def __init__(
        self,
        commands: Mapping[str, Sequence[str]],
        log_dir: str | os.PathLike,
        env: Mapping[str, str] | None = None,
        grace_s: float = 5.0,
        before_stop: Callable[[], None] | None = None,
        on_event: Callable[[str], None] | None = None,
        lockstep_drain_s: float | None = None,
    ):
        self.commands = {role: list(command) for role, command in commands.items()}
        self.lockstep_drain_s = lockstep_drain_s
        self.order = start_sequence(list(self.commands))
        self.log_dir = Path(log_dir)
        self.env = dict(env) if env is not None else dict(os.environ)
        self.grace_s = float(grace_s)
        self.before_stop = before_stop
        self._t0 = time.monotonic()
        self.on_event = on_event or (
            lambda text: print(
                f"[graph +{time.monotonic() - self._t0:.2f} s] {text}", file=sys.stderr, flush=True
            )
        )
        self.children: dict[str, Child] = {}
        self._interrupted = threading.Event()
        self._stopped = False

    def interrupt(self) -> None:
        """Ask the supervisor to stop the graph (safe from a signal handler)."""
        self._interrupted.set()

    @property
    def interrupted(self) -> bool:
        return self._interrupted.is_set()

    def start(self, ready: Callable[[str], bool] | None = None, ready_timeout_s: float = 30.0) -> str | None:
        """Start the children: all but the last at once, then, once they are ready, the last.

        The last in start order is the beam, whose first sample must find everything that
        answers or records it; ``ready(role)`` tells when a child is up (its node is in the
        graph). Returns None when all started, else the role of a child that died while
        starting.
        """
        if not self.order:
            return None
        *first, last = self.order
        for role in first:
            self.children[role] = Child(role, self.commands[role], self.log_dir / f"{role}.log", self.env)
        deadline = time.monotonic() + ready_timeout_s
        waiting = list(first) if ready is not None else []
        while waiting:
            for role in list(waiting):
                if self.children[role].poll() is not None:
                    return role
                if ready(role):
                    waiting.remove(role)
            if not waiting or self.interrupted:
                break
            if time.monotonic() > deadline:
                self.on_event(f"not seen in the graph after {ready_timeout_s:g} s: {', '.join(waiting)}")
                break
            time.sleep(0.05)
        if self.interrupted:
            return None
        self.on_event(f"started {', '.join(first)}; starting {last}" if first else f"starting {last}")
        self.children[last] = Child(last, self.commands[last], self.log_dir / f"{last}.log", self.env)
        return None

    def dead_child(self) -> tuple[str, int] | None:
        """The first child (in start order) that has exited, with its exit code."""
        for role in self.order:
            child = self.children.get(role)
            if child is not None:
                code = child.poll()
                if code is not None:
                    return role, code
        return None

    def watch(self, done: Callable[[], bool], poll_s: float = 0.05) -> Outcome:
        """Wait until ``done()``, an interrupt or a child's death; then stop everything."""
        while True:
            dead = self.dead_child()
            if dead is not None:
                role, code = dead
                self.on_event(f"{role} exited on its own with code {code}; stopping the graph")
                tail = self.children[role].tail()
                if tail:
                    self.on_event(f"last lines of {role}:\n{tail}")
                outcome = Outcome("child_died", failed=role, failed_code=code)
                break
            if self.interrupted:
                outcome = Outcome("interrupted")
                break
            if done():
                outcome = Outcome("finished")
                break
            time.sleep(poll_s)
        self.stop(outcome)
        return outcome

    def stop(self, outcome: Outcome | None = None) -> Outcome:
        """Stop every child in the safe order (idempotent)."""
        outcome = outcome or Outcome("interrupted")
        if self._stopped:
            return outcome
        self._stopped = True
        if self.before_stop is not None and ({"controller", CONTAINER} & set(self.children)):
            try:
                self.before_stop()
            except Exception as err:  # the stop must go on whatever the parameter call did
                self.on_event(f"could not switch the controller off before stopping: {err}")
        lockstep = self.lockstep_drain_s is not None
        for role in stop_sequence(list(self.children), lockstep=lockstep):
            code = self.children[role].stop(self.grace_s)
            outcome.stop_sequence.append(role)
            outcome.exit_codes[role] = code
            self.on_event(f"stopped {role} (exit code {code})")
            if lockstep and role == "beam" and "recorder" in self.children:
                time.sleep(self.lockstep_drain_s)
        return outcome
