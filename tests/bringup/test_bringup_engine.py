"""The experiment's engine (dask.distributed) and the ROS domain claims its tasks make."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from acld_bringup.engine import Engine
from acld_bringup.experiment_steps import StepContext
from acld_core.domains import claim_domain, claimed_domain


def square_on_a_claimed_domain(x: int) -> tuple[int, int, int]:
    with claimed_domain() as domain:
        return x * x, domain, os.getpid()


def fail(x: int) -> int:
    raise ValueError(f"task {x} failed on purpose")


def digest_a_bag(ctx: StepContext, name: str) -> dict[str, object]:
    """What a task sees under its results directory's ``bags/``, and the digest of one bag's
    file, written under ``identified/``."""
    bags = Path(ctx.results) / "bags"
    seen = sorted(p.relative_to(bags).as_posix() for p in bags.rglob("*") if p.is_file())
    out = Path(ctx.results) / "identified" / f"{name}.txt"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(hashlib.sha256((bags / name / "data.bin").read_bytes()).hexdigest())
    return {"seen": seen, "out": str(out)}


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


def test_returning_files_ships_each_call_its_own_inputs_and_brings_back_what_it_wrote(tmp_path):
    results = (tmp_path / "results").resolve()
    data = {"a": b"first bag", "b": b"second bag" * 10_000}
    for name, content in data.items():
        (results / "bags" / name).mkdir(parents=True)
        (results / "bags" / name / "data.bin").write_bytes(content)
    ctx = StepContext(results, 200.0)
    calls = [(ctx, "a"), (ctx, "b")]
    with Engine(jobs=2, return_files=True) as engine:
        out = engine.map(digest_a_bag, calls, lambda _: None, inputs=[("bags/a/**/*",), ("bags/b/**/*",)])
        # Each attempt's directory holds the files shipped to it, not the client's whole results.
        assert [o["seen"] for o in out] == [["a/data.bin"], ["b/data.bin"]]
        for name, o in zip(data, out, strict=True):
            assert o["out"] == str(results / "identified" / f"{name}.txt")  # the client's path
            assert Path(o["out"]).read_text() == hashlib.sha256(data[name]).hexdigest()
        assert sorted(p.name for p in (results / "bags").rglob("*")) == ["a", "b", "data.bin", "data.bin"]
        assert (results / "bags" / "b" / "data.bin").read_bytes() == data["b"]  # not written back over
        with pytest.raises(FileNotFoundError, match="data.bin"):  # not shipped: not there
            engine.map(digest_a_bag, [(ctx, "a")], lambda _: None)
        with pytest.raises(ValueError, match="2 input lists for 1 calls"):
            engine.map(digest_a_bag, [(ctx, "a")], lambda _: None, inputs=[(), ()])


def test_a_local_cluster_slow_to_close_on_a_loaded_machine_ends_the_run_with_one_line():
    lines: list[str] = []
    engine = Engine(jobs=1, log=lines.append)
    with engine:
        assert engine.map(square_on_a_claimed_domain, [(4,)], lambda _: None)[0][0] == 16
        cluster = engine._cluster
        real_close = cluster.close

        def close_then_time_out(*args, **kwargs):
            real_close(*args, **kwargs)
            raise TimeoutError  # what distributed raises when a worker takes too long to stop

        cluster.close = close_then_time_out
    assert lines == [
        "[engine] the local cluster did not close in time (its nannies kill the workers that do not "
        "stop); the results are complete"
    ]
    assert engine._cluster is None and engine._client is None
