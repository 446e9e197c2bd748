"""The experiment's engine (dask.distributed) and the ROS domain claims its tasks make."""

from __future__ import annotations

import os

import pytest

from acld_bringup.engine import Engine
from acld_core.domains import claim_domain, claimed_domain


def square_on_a_claimed_domain(x: int) -> tuple[int, int, int]:
    with claimed_domain() as domain:
        return x * x, domain, os.getpid()


def fail(x: int) -> int:
    raise ValueError(f"task {x} failed on purpose")


def test_a_local_cluster_runs_every_call_reports_each_and_keeps_the_call_order():
    seen: list[int] = []
    with Engine(jobs=2) as engine:
        assert engine.workers == 2
        results = engine.map(
            square_on_a_claimed_domain, [(x,) for x in range(12)], lambda r: seen.append(r[0])
        )
    assert [r[0] for r in results] == [x * x for x in range(12)]
    assert sorted(seen) == sorted(r[0] for r in results)
    assert os.getpid() not in {pid for *_, pid in results}  # run by the workers, not the client
    assert all(1 <= domain <= 232 for _, domain, _ in results)


def test_an_existing_cluster_is_used_through_its_scheduler_address():
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None, host="127.0.0.1") as cluster:
        with Engine(scheduler=cluster.scheduler_address) as engine:
            assert engine.workers == 1
            assert engine.map(square_on_a_claimed_domain, [(3,)], lambda _: None)[0][0] == 9


def test_a_failing_task_raises_on_the_client():
    with Engine(jobs=1) as engine, pytest.raises(ValueError, match="task 2 failed on purpose"):
        engine.map(fail, [(2,)], lambda _: None)


def test_claims_never_share_a_domain_and_a_held_one_is_refused():
    first = claim_domain()
    try:
        second = claim_domain()
        assert second.domain != first.domain
        second.release()
        with pytest.raises(RuntimeError, match="held by another graph"):
            claim_domain([first.domain])
    finally:
        first.release()
    claim_domain([first.domain]).release()  # released: free again
