"""The distributed engine that runs the experiment's steps: dask.distributed.

Every step (a design, a graph session, an identification) is one task. By default a
``LocalCluster`` with one single-threaded worker process per job runs them on this machine;
with ``scheduler`` (``tcp://HOST:PORT``) they run on an existing Dask cluster whose workers
have the workspace installed and activated (``source ./activate`` before ``dask worker``) and
see the results directory at the same path (shared storage). Each task claims its ROS domain on
the worker that runs it (:mod:`acld_core.domains`), with discovery kept on that host.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, TypeVar

T = TypeVar("T")


class Engine:
    """A dask.distributed client on a local cluster (``jobs`` workers) or on ``scheduler``.

    Use as a context manager; :meth:`map` runs tasks and reports each as it ends.
    """

    def __init__(self, jobs: int = 2, scheduler: str | None = None) -> None:
        if scheduler is None and jobs < 1:
            raise ValueError(f"jobs must be at least 1, got {jobs}")
        self.jobs = jobs
        self.scheduler = scheduler
        self._cluster: Any = None
        self._client: Any = None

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
            self._client = Client(self.scheduler)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    @property
    def workers(self) -> int:
        """Number of workers the scheduler knows now."""
        if self._client is None:
            raise RuntimeError("the engine is not running: use it as a context manager")
        return len(self._client.scheduler_info()["workers"])

    def map(
        self, function: Callable[..., T], calls: Sequence[tuple[Any, ...]], on_done: Callable[[T], None]
    ) -> list[T]:
        """``function(*call)`` for every call as tasks; results in the order of ``calls``.

        ``on_done`` is called on this (the client's) side with each result as it arrives. A task
        that raises re-raises here.
        """
        from distributed import as_completed

        if self._client is None:
            raise RuntimeError("the engine is not running: use it as a context manager")
        # pure=False: two equal calls (a session rerun) are two runs, never one cached result.
        futures = [self._client.submit(function, *call, pure=False) for call in calls]
        for future in as_completed(futures):
            on_done(future.result())
        return [future.result() for future in futures]
