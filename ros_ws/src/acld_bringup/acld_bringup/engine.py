"""The distributed engine that runs the experiment's steps: dask.distributed.

Every step (a design, a graph session, an identification) is one task. By default a
``LocalCluster`` with one single-threaded worker process per job runs them on this machine;
with ``scheduler`` (``tcp://HOST:PORT``) they run on an existing Dask cluster whose workers
have the workspace installed and activated (``source ./activate`` before ``dask worker``).

Files. A step writes under its context's results directory (the first argument of the call
with a ``results`` field, e.g. the experiment's ``StepContext``). Each attempt of a task writes
into a directory of its own instead and its files are published only when it succeeds, so an
attempt that dies (its worker killed, its graph's processes left behind) never leaves a half
bag where the next attempt or a finished session is:

* shared storage (default): the attempt's directory is ``RESULTS/.engine/ATTEMPT`` on the
  storage every worker sees at the client's path, with the existing results linked in (what
  the step reads: designs, identified plants, bags); on success its new files are renamed into
  ``RESULTS``;
* ``return_files``: the attempt's directory is in the worker's own temporary directory, the
  client's ``inputs`` (the design and identified-plant files) are shipped to it, and on success
  its new files (bags, logs, designs) travel back as bytes and the client writes them under
  ``RESULTS``. A step that reads more than the engine's inputs (the experiment's ERA step reads
  an identification bag) is given its own extra globs (``inputs`` of :meth:`Engine.map`).

Paths in a step's arguments and result are rewritten between the client's results directory
and the attempt's.

ROS. Each task's sessions claim their ROS domain on the worker that runs them
(:mod:`acld_core.domains`); the engine keeps the worker's DDS discovery on its own host
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the activated environment's localhost
profile is in place).

Bad input. A scheduler that cannot be reached raises :class:`EngineError` naming it. A worker
that cannot import the workspace is named once, never given another task, and its task runs on
another worker. A worker that leaves while running a task (killed, crashed) is named with the
task; the scheduler runs the task again elsewhere (up to ``distributed.scheduler.allowed-failures``
times). Tasks already done are never run again and their files are already in ``RESULTS``.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import os
import pickle
import re
import resource
import shutil
import sys
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from acld_bringup.errors import ExperimentError
from acld_core.safe_files import path_inside, replace_file

T = TypeVar("T")

#: Topic of the workers' "task started" events (scheduler event log).
EVENT_TOPIC = "acld-engine"
#: Directory of the attempts' own results directories on shared storage (under RESULTS).
STAGING = ".engine"
#: Files the client ships to every task in ``return_files`` mode (globs under RESULTS).
DEFAULT_INPUTS = ("designs/*.yaml", "identified/*.yaml")
#: A worker's directory for the attempts' own results directories in ``return_files`` mode
#: (default: its temporary directory).
ATTEMPTS_VARIABLE = "ACLD_ENGINE_ATTEMPTS_DIR"
#: Seconds between the client's looks at the cluster while tasks run.
POLL_S = 0.5


class EngineError(ExperimentError):
    """The engine cannot run the tasks: no scheduler, no usable worker, a task that keeps
    killing workers."""


@dataclass(frozen=True)
class EngineOptions:
    """Options an :class:`Engine` takes when its constructor is not given them.

    Attributes
    ----------
    return_files : bool
        Send each task's files back to the client instead of using shared storage.
    connect_timeout_s : float
        How long to try to reach ``scheduler``, s.
    worker_wait_s : float
        How long to wait for a worker that can run a task (none in the cluster, or all without
        the workspace), s.
    inputs : tuple of str
        Globs under the results directory shipped to every task in ``return_files`` mode.
    on_task : callable, optional
        Called on the client with the :class:`TaskReport` of every finished task.
    """

    return_files: bool = False
    connect_timeout_s: float = 10.0
    worker_wait_s: float = 60.0
    inputs: tuple[str, ...] = DEFAULT_INPUTS
    on_task: Callable[[TaskReport], None] | None = None


_OPTIONS: contextvars.ContextVar[EngineOptions] = contextvars.ContextVar("acld_engine_options")


@contextlib.contextmanager
def options(**changes: Any) -> Iterator[EngineOptions]:
    """``with options(return_files=True): ...``: the options of every :class:`Engine` made in
    the block (for code that makes its engine itself, e.g. ``Experiment.run``)."""
    token = _OPTIONS.set(dataclasses.replace(_OPTIONS.get(EngineOptions()), **changes))
    try:
        yield _OPTIONS.get()
    finally:
        _OPTIONS.reset(token)


@dataclass
class TaskReport:
    """Where and how one task ran.

    Attributes
    ----------
    label : str
        What the task is (``session paper-acld-20C-hinf``).
    worker, host : str
        The worker that finished it and its host name.
    attempts : int
        Attempts started (a worker that left, or had no workspace, makes more than one).
    wall_s, cpu_s : float
        Wall time and CPU time of the finishing attempt on its worker, s: the task thread's own
        CPU plus that of the subprocesses it waited for (``getrusage``; exact when the worker
        runs one task at a time, as the local cluster's do).
    events : list of str
        What went wrong before it finished, one line each.
    """

    label: str
    worker: str = ""
    host: str = ""
    attempts: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    events: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# Worker side


def _workspace_probe() -> Callable[..., str | None]:
    """A probe the workers run before any task: None, or why the workspace cannot be imported.

    Defined inside a function so that it travels by value (a worker without the workspace can
    still run it).
    """

    def probe() -> str | None:
        import socket
        import sys

        try:
            import acld_bringup.engine  # noqa: F401
        except Exception as err:
            return f"{type(err).__name__}: {err} (host {socket.gethostname()}, python {sys.executable})"
        return None

    return probe


def _task_runner() -> Callable[..., dict[str, Any]]:
    """The function every task runs (by value, see :func:`_workspace_probe`): it imports the
    workspace, then runs the attempt (:func:`run_attempt`)."""

    def run(
        key: str, payload: bytes, client_results: str | None, return_files: bool, inputs: dict
    ) -> dict[str, Any]:
        import socket
        import sys

        try:
            from distributed import get_worker

            worker = get_worker().address
        except Exception:
            worker = "(not a dask worker)"
        host = socket.gethostname()
        try:
            from acld_bringup.engine import run_attempt
        except Exception as err:
            return {
                "status": "no-workspace",
                "worker": worker,
                "host": host,
                "message": f"{type(err).__name__}: {err}; python {sys.executable}",
            }
        return run_attempt(key, payload, client_results, return_files, inputs, worker, host)

    return run


def keep_discovery_local(environ: dict[str, str] | Any = os.environ) -> None:
    """Keep DDS discovery of the graphs this process starts on its host: the activated
    environment's localhost profile (``SYSTEM_DEFAULT`` with a Fast DDS profile file) or
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; anything else is replaced by the latter."""
    chosen = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if chosen == "LOCALHOST":
        return
    if chosen == "SYSTEM_DEFAULT" and environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return
    environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    environ.pop("ROS_STATIC_PEERS", None)


def _rebase_text(text: str, old: str, new: str) -> str:
    """``text`` with each whole path ``old`` in it, or a path below it, starting at ``new``: not
    inside a longer name (``/r/results`` does not touch ``/r/results-b`` or ``/q/r/results``)."""
    if old not in text:
        return text
    pattern = r"(?<![\w./-])" + re.escape(old.rstrip("/")) + r"(?=$|/|[\s'\",;:=)\]])"
    rebased = re.sub(pattern, lambda _: new.rstrip("/"), text)
    return rebased if rebased != text else text


def rebase(value: Any, old: str, new: str) -> Any:
    """``value`` with every path or string that names ``old`` (a directory) naming ``new``
    instead: through dataclasses, mappings, lists and tuples."""
    if isinstance(value, str):
        return _rebase_text(value, old, new)
    if isinstance(value, Path):
        text = str(value)
        rebased = _rebase_text(text, old, new)
        return Path(rebased) if rebased is not text else value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {}
        for item in dataclasses.fields(value):
            if not item.init:
                continue
            before = getattr(value, item.name)
            after = rebase(before, old, new)
            if after is not before:
                changes[item.name] = after
        return dataclasses.replace(value, **changes) if changes else value
    if isinstance(value, Mapping):
        items = {k: rebase(v, old, new) for k, v in value.items()}
        if all(items[k] is v for k, v in value.items()):
            return value
        return type(value)(items) if isinstance(value, dict) else items
    if isinstance(value, (list, tuple)) and not hasattr(value, "_fields"):
        items_ = [rebase(v, old, new) for v in value]
        if all(a is b for a, b in zip(items_, value, strict=True)):
            return value
        return type(value)(items_)
    return value


def _link_existing(results: Path, staging: Path) -> None:
    """Give the attempt's directory what the results directory holds now: each top-level
    directory as a real one whose entries are links, each top-level file as a link."""
    for entry in results.iterdir():
        if entry.name == STAGING:
            continue
        target = staging / entry.name
        if entry.is_dir():
            target.mkdir(exist_ok=True)
            for child in entry.iterdir():
                link = target / child.name
                if not link.exists():
                    link.symlink_to(child, target_is_directory=child.is_dir())
        else:
            target.symlink_to(entry)


def _publish(staging: Path, results: Path) -> None:
    """Move what the attempt made (everything but the links) into the results directory: a new
    directory whole (one rename: a bag appears complete or not at all), into an existing one
    entry by entry (``logs/``, ``logs/params/``: other tasks' files stay)."""
    for entry in staging.iterdir():
        _merge(entry, results / entry.name)


def _merge(source: Path, target: Path) -> None:
    if source.is_symlink():
        return
    if source.is_dir():
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.replace(source, target)
                return
            except OSError:  # another task made it meanwhile: merge into it
                pass
        if target.is_dir() and not target.is_symlink():
            for child in source.iterdir():
                _merge(child, target / child.name)
            return
        target.unlink()
        os.replace(source, target)
        return
    if target.is_dir() and not target.is_symlink():
        shutil.rmtree(target)
    os.replace(source, target)


def _collect(staging: Path, shipped: set[str]) -> dict[str, bytes]:
    """``{relative path: bytes}`` of every file the attempt wrote."""
    out = {}
    for path in sorted(staging.rglob("*")):
        if path.is_file() and not path.is_symlink():
            relative = path.relative_to(staging).as_posix()
            if relative not in shipped:
                out[relative] = path.read_bytes()
    return out


def _cpu_s() -> float:
    """CPU seconds of this thread plus those of the waited-for children of this process."""
    own = resource.getrusage(resource.RUSAGE_THREAD)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_attempt(
    key: str,
    payload: bytes,
    client_results: str | None,
    return_files: bool,
    inputs: Mapping[str, bytes],
    worker: str,
    host: str,
) -> dict[str, Any]:
    """One attempt of a task on this worker (see the module's docstring): the task's
    ``(function, args)`` from ``payload``, run with the results directory ``client_results``
    replaced by the attempt's own; a plain dict for the client."""
    start, cpu = time.monotonic(), _cpu_s()
    try:
        from distributed import get_worker

        get_worker().log_event(EVENT_TOPIC, {"event": "start", "key": key, "worker": worker, "host": host})
    except Exception:  # not on a dask worker (called directly): nothing to tell
        pass
    keep_discovery_local()
    # Unpickling runs code: the payload is trusted as far as the cluster is (a tls:// cluster
    # admits only holders of its CA's certificates; see unencrypted_warning).
    function, args = pickle.loads(payload)
    staging: Path | None = None
    try:
        if client_results is not None:
            if return_files:
                own = os.environ.get(ATTEMPTS_VARIABLE) or None
                staging = Path(tempfile.mkdtemp(prefix="acld-attempt-", dir=own))
                for relative, data in inputs.items():
                    path = staging / relative
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_bytes(data)
            else:
                root = Path(client_results)
                if not root.is_dir():
                    raise EngineError(
                        f"the results directory {root} is not on this worker's storage ({worker}, host "
                        f"{host}); use shared storage or return the files to the client"
                    )
                staging = root / STAGING / f"{key}-{uuid.uuid4().hex[:8]}"
                staging.mkdir(parents=True)
                _link_existing(root, staging)
            args = rebase(args, client_results, str(staging))
        try:
            result = function(*args)
        except Exception as err:
            try:
                error: bytes | None = pickle.dumps(err)
            except Exception:
                error = None
            return {
                "status": "raised",
                "error": error,
                "text": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(),
                "worker": worker,
                "host": host,
            }
        files: dict[str, bytes] = {}
        if staging is not None and client_results is not None:
            result = rebase(result, str(staging), client_results)
            if return_files:
                files = _collect(staging, set(inputs))
            else:
                _publish(staging, Path(client_results))
        return {
            "status": "ok",
            "result": result,
            "files": files,
            "worker": worker,
            "host": host,
            "wall_s": time.monotonic() - start,
            "cpu_s": _cpu_s() - cpu,
        }
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# Client side


def describe(function: Callable[..., Any], call: Sequence[Any]) -> str:
    """A task's label from its function and arguments: ``session_step paper-acld-20C-off``."""
    name = getattr(function, "__name__", "task").removesuffix("_step")
    parts = []
    for arg in call:
        if isinstance(arg, str | int | float) and not isinstance(arg, bool):
            parts.append(str(arg))
        elif isinstance(getattr(arg, "name", None), str):
            parts.append(arg.name)
    return " ".join([name, *parts[:4]])


def _results_of(call: Sequence[Any]) -> str | None:
    """The results directory of a call: the ``results`` field of its first dataclass argument
    that has one (as an absolute path), else None."""
    for arg in call:
        if dataclasses.is_dataclass(arg) and not isinstance(arg, type) and hasattr(arg, "results"):
            return str(Path(arg.results).resolve())
    return None


def _read_inputs(results: Path, patterns: Sequence[str]) -> dict[str, bytes]:
    """``{path relative to results: bytes}`` of the files the globs ``patterns`` match there."""
    return {
        path.relative_to(results).as_posix(): path.read_bytes()
        for pattern in patterns
        for path in sorted(results.glob(pattern))
        if path.is_file()
    }


def _write_returned(results: Path, files: Mapping[str, bytes]) -> None:
    """Write the files a task returned under ``results`` (each path must stay inside it)."""
    for relative, data in files.items():
        target = path_inside(relative, results, "a returned file", error=EngineError)
        replace_file(target, data)


def unencrypted_warning(scheduler: str) -> str:
    """The line the engine prints before it uses a scheduler that is not ``tls://``."""
    return (
        f"[engine] warning: tasks and their results go to and from {scheduler} pickled and "
        "unauthenticated: whoever can reach that port can run code on every worker and on this "
        "machine. Use a tls:// scheduler with distributed's TLS settings (docs/experiment.md, "
        "'Running the sessions on Dask')."
    )


class Engine:
    """A dask.distributed client on a local cluster (``jobs`` workers) or on ``scheduler``.

    Use as a context manager; :meth:`map` runs tasks and reports each as it ends. Options not
    given take the values of the enclosing :func:`options` block (or :class:`EngineOptions`).

    Attributes
    ----------
    tasks : list of TaskReport
        Every task :meth:`map` finished, in the order they finished.
    excluded : dict
        ``{worker address: why}`` of the workers given no more tasks (no workspace).
    """

    def __init__(
        self,
        jobs: int = 2,
        scheduler: str | None = None,
        *,
        return_files: bool | None = None,
        connect_timeout_s: float | None = None,
        worker_wait_s: float | None = None,
        inputs: Sequence[str] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if scheduler is None and jobs < 1:
            raise ValueError(f"jobs must be at least 1, got {jobs}")
        defaults = _OPTIONS.get(EngineOptions())
        self.jobs = jobs
        self.scheduler = scheduler
        self.return_files = defaults.return_files if return_files is None else bool(return_files)
        self.connect_timeout_s = (
            defaults.connect_timeout_s if connect_timeout_s is None else connect_timeout_s
        )
        self.worker_wait_s = defaults.worker_wait_s if worker_wait_s is None else worker_wait_s
        self.inputs = tuple(defaults.inputs if inputs is None else inputs)
        self.log = log or _write_line
        self.on_task = defaults.on_task
        self.tasks: list[TaskReport] = []
        self.excluded: dict[str, str] = {}
        self._cluster: Any = None
        self._client: Any = None
        self._events_seen = 0
        self._staging_roots: set[Path] = set()

    def __enter__(self) -> Engine:
        from distributed import Client, LocalCluster

        if self.scheduler is None:
            # Processes, one thread each: a task runs one graph (its own subprocesses) at a time.
            self._cluster = LocalCluster(
                n_workers=self.jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                host="127.0.0.1",
            )
            self._client = Client(self._cluster)
        else:
            if not self.scheduler.startswith("tls://"):
                self.log(unencrypted_warning(self.scheduler))
            try:
                self._client = Client(self.scheduler, timeout=f"{self.connect_timeout_s}s")
            except Exception as err:
                raise EngineError(
                    f"cannot reach the Dask scheduler at {self.scheduler} within "
                    f"{self.connect_timeout_s:g} s "
                    f"({type(err).__name__}: {err}); is `dask scheduler` running there and the address "
                    "tcp://HOST:PORT right?"
                ) from None
        try:
            self._wait_for_workers()
            self._probe()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            try:
                self._cluster.close()
            except TimeoutError:
                # A loaded machine: a worker that does not stop within the nanny's few seconds
                # is killed by it, and the close gives up waiting. Every task's result and files
                # are already on the client; failing here would only lose the run's manifest.
                self.log(
                    "[engine] the local cluster did not close in time (its nannies kill the workers "
                    "that do not stop); the results are complete"
                )
        self._client = self._cluster = None
        for root in self._staging_roots:
            # Attempts that died leave their directory (their graph may have outlived them).
            shutil.rmtree(root, ignore_errors=True)
        self._staging_roots.clear()

    # ----------------------------------------------------------------------------------------

    def _running(self) -> Any:
        if self._client is None:
            raise RuntimeError("the engine is not running: use it as a context manager")
        return self._client

    @property
    def workers(self) -> int:
        """Number of workers the scheduler knows now."""
        return len(self._running().scheduler_info()["workers"])

    def _alive(self) -> dict[str, dict[str, Any]]:
        return dict(self._running().scheduler_info()["workers"])

    def _eligible(self) -> list[str]:
        return [w for w in self._alive() if w not in self.excluded]

    def _wait_for_workers(self) -> None:
        deadline = time.monotonic() + self.worker_wait_s
        while not self._alive():
            if time.monotonic() > deadline:
                raise EngineError(
                    f"the Dask scheduler at {self.scheduler} has no workers "
                    f"(waited {self.worker_wait_s:g} s); "
                    "start some with `dask worker` in an activated workspace"
                )
            time.sleep(POLL_S)

    def _probe(self) -> None:
        """Find the workers that cannot import the workspace before giving them any task."""
        answers = self._running().run(_workspace_probe())
        for worker, problem in answers.items():
            if problem is not None:
                self._exclude(worker, problem)
        if not self._eligible():
            raise EngineError(
                "no worker of the cluster can import the workspace: "
                + "; ".join(f"{w}: {why}" for w, why in self.excluded.items())
            )

    def _exclude(self, worker: str, why: str) -> None:
        if worker not in self.excluded:
            self.excluded[worker] = why
            self.log(
                f"[engine] worker {worker} cannot run the testbed's tasks (no workspace: {why}); "
                "it is given no more tasks"
            )

    def _new_events(self) -> list[dict[str, Any]]:
        events = self._running().get_events(EVENT_TOPIC)
        fresh = events[self._events_seen :]
        self._events_seen = len(events)
        return [message for _, message in fresh if isinstance(message, dict)]

    def _submit(self, runner: Callable[..., Any], key: str, args: tuple[Any, ...]) -> Any:
        client = self._running()
        restrict: dict[str, Any] = {}
        if self.excluded:
            eligible = self._eligible()
            deadline = time.monotonic() + self.worker_wait_s
            while not eligible:
                if time.monotonic() > deadline:
                    raise EngineError(
                        f"no worker left that can run {key.rsplit('-', 1)[0]}: "
                        + "; ".join(f"{w}: {why}" for w, why in self.excluded.items())
                    )
                time.sleep(POLL_S)
                eligible = self._eligible()
            restrict = {"workers": eligible, "allow_other_workers": False}
        return client.submit(runner, *args, key=key, pure=False, **restrict)

    def map(
        self,
        function: Callable[..., T],
        calls: Sequence[tuple[Any, ...]],
        on_done: Callable[[T], None],
        labels: Sequence[str] | None = None,
        inputs: Sequence[Sequence[str]] | None = None,
    ) -> list[T]:
        """``function(*call)`` for every call as tasks; results in the order of ``calls``.

        ``on_done`` is called on this (the client's) side with each result as it arrives (its
        files already under the results directory). ``labels`` name the tasks in messages
        (default: :func:`describe`). ``inputs``, one sequence of globs per call (under the
        call's results directory), are the files that call reads besides the engine's own
        inputs; in ``return_files`` mode they are shipped to its attempts (with shared storage
        the attempt sees them anyway). A task that raises re-raises here (with a note naming
        the task and its worker) after the tasks still running are cancelled.
        """
        import cloudpickle
        from distributed import KilledWorker, wait

        client = self._running()
        runner = _task_runner()
        labels = list(labels) if labels is not None else [describe(function, call) for call in calls]
        if len(labels) != len(calls):
            raise ValueError(f"{len(labels)} labels for {len(calls)} calls")
        extra: list[tuple[str, ...]] = [tuple(g) for g in inputs] if inputs is not None else [()] * len(calls)
        if len(extra) != len(calls):
            raise ValueError(f"{len(extra)} input lists for {len(calls)} calls")
        shipped: dict[str, dict[str, bytes]] = {}
        pending: dict[Any, int] = {}
        arguments: list[tuple[Any, ...]] = []
        reports = [TaskReport(label) for label in labels]
        for index, call in enumerate(calls):
            results = _results_of(call)
            given: dict[str, bytes] = {}
            if results is not None and self.return_files:
                if results not in shipped:
                    shipped[results] = _read_inputs(Path(results), self.inputs)
                given = shipped[results]
                if extra[index]:
                    given = {**given, **_read_inputs(Path(results), extra[index])}
            elif results is not None:
                self._staging_roots.add(Path(results) / STAGING)
            payload = cloudpickle.dumps((function, tuple(call)))
            arguments.append((payload, results, self.return_files, given))
            key = f"{re.sub(r'[^A-Za-z0-9_.]+', '-', labels[index])}-{uuid.uuid4().hex[:8]}"
            pending[self._submit(runner, key, (key, *arguments[index]))] = index
        out: list[Any] = [None] * len(calls)
        started: dict[str, tuple[str, str]] = {}
        reported: set[tuple[str, str]] = set()
        try:
            while pending:
                try:
                    done, _ = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                by_key = {future.key: index for future, index in pending.items()}

                def lost(key: str, where: tuple[str, str], by_key: dict[str, int] = by_key) -> None:
                    if (key, where[0]) in reported or key not in by_key:
                        return
                    reported.add((key, where[0]))
                    line = (
                        f"[engine] worker {where[0]} (host {where[1]}) left the cluster while running "
                        f"{labels[by_key[key]]}; the scheduler runs it again on another worker (nothing "
                        "of the lost attempt is kept)"
                    )
                    reports[by_key[key]].events.append(line)
                    self.log(line)

                for message in self._new_events():
                    key = message.get("key")
                    if message.get("event") != "start" or key not in by_key:
                        continue
                    where = (str(message.get("worker")), str(message.get("host")))
                    if key in started and started[key] != where:
                        lost(key, started[key])  # started again: the earlier attempt was lost
                    started[key] = where
                    reports[by_key[key]].attempts += 1
                alive = self._alive() if started else {}
                for key, where in started.items():
                    if where[0] not in alive:
                        lost(key, where)
                for future in list(done):
                    index = pending.pop(future)
                    report = reports[index]
                    if future.status != "finished":
                        error = future.exception() if future.status == "error" else None
                        if isinstance(error, KilledWorker):
                            raise EngineError(
                                f"{labels[index]}: every attempt lost its worker ({error}); given up "
                                "(tasks already done are kept)"
                            ) from None
                        raise EngineError(
                            f"{labels[index]}: the task {future.status}"
                            + (f" ({type(error).__name__}: {error})" if error is not None else "")
                        ) from error
                    answer = future.result()
                    status = answer["status"]
                    if status == "no-workspace":
                        self._exclude(answer["worker"], answer["message"])
                        line = (
                            f"[engine] {labels[index]} could not start on worker {answer['worker']} "
                            f"(host {answer['host']}): no workspace; it runs on another worker"
                        )
                        report.events.append(line)
                        self.log(line)
                        key = future.key.rsplit("-", 1)[0] + f"-{uuid.uuid4().hex[:8]}"
                        pending[self._submit(runner, key, (key, *arguments[index]))] = index
                        continue
                    if status == "raised":
                        note = (
                            f"raised by {labels[index]} on worker {answer['worker']} (host {answer['host']})"
                        )
                        error = pickle.loads(answer["error"]) if answer.get("error") else None
                        if isinstance(error, BaseException):
                            error.add_note(note)
                            raise error
                        raise EngineError(
                            f"{labels[index]}: {answer['text']} ({note})\n{answer['traceback']}"
                        )
                    results = arguments[index][1]
                    if answer["files"] and results is not None:
                        _write_returned(Path(results), answer["files"])
                    report.worker, report.host = answer["worker"], answer["host"]
                    report.wall_s, report.cpu_s = float(answer["wall_s"]), float(answer["cpu_s"])
                    report.attempts = max(report.attempts, 1)
                    self.tasks.append(report)
                    if self.on_task is not None:
                        self.on_task(report)
                    out[index] = answer["result"]
                    on_done(answer["result"])
        finally:
            if pending:
                client.cancel(list(pending))
        return out


def _write_line(line: str) -> None:
    """A message line beside a progress bar (tqdm's write when tqdm is there)."""
    try:
        from tqdm import tqdm

        tqdm.write(line, file=sys.stderr)
    except ImportError:
        print(line, file=sys.stderr, flush=True)
