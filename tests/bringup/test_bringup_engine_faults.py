"""The engine against bad input: a scheduler nobody runs, a worker without the workspace, a
worker killed mid-task; and its files: per-attempt directories, bags returned to the client.

The cluster tests start a real ``dask scheduler`` and ``dask worker`` processes (each in a
session of its own, stopped by the fixture even when the test fails); every wait is bounded.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from acld_bringup import engine as eng
from acld_bringup.engine import Engine, EngineError

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DASK = str(Path(sys.executable).with_name("dask"))
#: Bound of every wait on a process or a cluster, s.
BOUND_S = 90.0


@dataclasses.dataclass(frozen=True)
class Context:
    """A step context as the experiment's: the results directory its files go under."""

    results: Path


def square(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def write_square(ctx: Context, x: int, flags: str) -> dict[str, object]:
    """Writes RESULTS/bags/x/data.txt; task 0 on its first attempt writes half of it, says it
    started (its pid in FLAGS/0.pid) and waits to be killed."""
    bag = ctx.results / "bags" / str(x)
    bag.mkdir(parents=True)
    first = not (Path(flags) / f"{x}.pid").exists()
    (Path(flags) / f"{x}.pid").write_text(str(os.getpid()))
    if x == 0 and first:
        (bag / "data.txt").write_text("half of")
        deadline = time.monotonic() + BOUND_S
        while time.monotonic() < deadline:  # killed long before (the test waits on the pid file)
            time.sleep(0.05)
        raise RuntimeError("task 0 was not killed")
    (bag / "data.txt").write_text(f"{x * x}\n")
    return {"x": x, "bag": str(bag), "pid": os.getpid()}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(condition, what: str, bound_s: float = BOUND_S):
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {bound_s} s waiting for {what}")


def _workspace_env() -> dict[str, str]:
    """The test's environment with the workspace sources and this directory on the path."""
    paths = [str(HERE), *(str(p.parent) for p in sorted((ROOT / "ros_ws" / "src").glob("*/package.xml")))]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def _bare_env() -> dict[str, str]:
    """An environment without the workspace: no PYTHONPATH (the ROS and colcon paths gone)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    return env


class Cluster:
    """A scheduler and workers as processes of their own."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.processes: list[subprocess.Popen] = []
        self.address = ""

    def _start(self, command: list[str], env: dict[str, str], log: str) -> subprocess.Popen:
        stream = (self.tmp / log).open("w")
        process = subprocess.Popen(
            command, env=env, stdout=stream, stderr=subprocess.STDOUT, start_new_session=True, cwd=self.tmp
        )
        self.processes.append(process)
        return process

    def scheduler(self) -> str:
        port = _free_port()
        self._start(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            _workspace_env(),
            "scheduler.log",
        )
        self.address = f"tcp://127.0.0.1:{port}"

        def up() -> bool:
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0

        _wait(up, "the scheduler's port")
        return self.address

    def worker(self, name: str, env: dict[str, str]) -> subprocess.Popen:
        return self._start(
            [DASK, "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", name],
            env,
            f"worker-{name}.log",
        )

    def stop(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=15)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted(self.tmp.glob("*.log")))


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    processes = Cluster(tmp_path)
    try:
        yield processes
    finally:
        processes.stop()


def _workers_seen(address: str, count: int) -> dict[str, str]:
    """``{worker name: address}`` once the scheduler knows ``count`` workers."""
    from distributed import Client

    with Client(address, timeout="20s") as client:
        _wait(lambda: len(client.scheduler_info()["workers"]) >= count, f"{count} workers")
        return {str(w["name"]): a for a, w in client.scheduler_info()["workers"].items()}


# --------------------------------------------------------------------------------------------
# In-process pieces


def test_paths_are_rebased_through_dataclasses_mappings_and_sequences(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Step:
        results: Path
        files: dict
        name: str = "x"

    old, new = str(tmp_path / "results"), str(tmp_path / "attempt")
    step = Step(Path(old), {"bag": f"{old}/bags/a", "list": [Path(old) / "designs", 3]})
    moved = eng.rebase((step, f"see {old}/logs/a.log"), old, new)
    assert moved[0].results == Path(new)
    assert moved[0].files == {"bag": f"{new}/bags/a", "list": [Path(new) / "designs", 3]}
    assert moved[1] == f"see {new}/logs/a.log" and moved[0].name == "x"
    assert eng.rebase(step, "/elsewhere", new) is step  # nothing to change: the same object
    # Whole paths only: a sibling whose name starts the same, or the path inside a longer one,
    # is another directory.
    sibling, deeper = f"{old}-stacks/a.yaml", f"/mnt{old}/b"
    assert eng.rebase([sibling, deeper, Path(sibling)], old, new) == [sibling, deeper, Path(sibling)]
    assert eng.rebase(f"--out={old} '{old}/c'", old, new) == f"--out={new} '{new}/c'"


def test_discovery_is_kept_on_the_host():
    for given, kept in (
        ({}, "LOCALHOST"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "10.0.0.2"}, "LOCALHOST"),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", "FASTRTPS_DEFAULT_PROFILES_FILE": "p.xml"},
            None,
        ),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "LOCALHOST"),
    ):
        env = dict(given)
        eng.keep_discovery_local(env)
        assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == (kept or "SYSTEM_DEFAULT")
        assert "ROS_STATIC_PEERS" not in env


def test_an_attempt_on_shared_storage_publishes_only_what_it_wrote(tmp_path):
    import cloudpickle

    results = tmp_path / "results"
    (results / "bags" / "old").mkdir(parents=True)
    (results / "bags" / "old" / "data.txt").write_text("kept")
    flags = tmp_path / "flags"
    flags.mkdir()
    payload = cloudpickle.dumps((write_square, (Context(results.resolve()), 3, str(flags))))
    answer = eng.run_attempt("k", payload, str(results.resolve()), False, {}, "w", "h")
    assert answer["status"] == "ok" and answer["files"] == {}
    assert answer["result"]["bag"] == str(results.resolve() / "bags" / "3")  # the client's path
    assert (results / "bags" / "3" / "data.txt").read_text() == "9\n"
    assert (results / "bags" / "old" / "data.txt").read_text() == "kept"
    assert not (results / "bags" / "old").is_symlink()
    assert list((results / eng.STAGING).iterdir()) == []  # the attempt's directory is gone
    assert answer["cpu_s"] >= 0 and answer["wall_s"] >= 0


def test_attempts_staged_at_the_same_time_merge_their_shared_directories(tmp_path):
    results = tmp_path / "results"
    (results / "logs").mkdir(parents=True)
    (results / "logs" / "design.log").write_text("kept")
    stagings = []
    for name in ("a", "b"):  # both linked before either published: each makes logs/params
        staging = tmp_path / f"attempt-{name}"
        staging.mkdir()
        eng._link_existing(results, staging)
        (staging / "logs" / "params").mkdir()
        (staging / "logs" / "params" / f"{name}.yaml").write_text(name)
        (staging / "bags" / name).mkdir(parents=True)
        (staging / "bags" / name / "data").write_text(name)
        stagings.append(staging)
    for staging in stagings:
        eng._publish(staging, results)
    assert sorted(p.name for p in (results / "logs" / "params").iterdir()) == ["a.yaml", "b.yaml"]
    assert (results / "logs" / "design.log").read_text() == "kept"
    assert not (results / "logs" / "design.log").is_symlink()
    assert [(results / "bags" / n / "data").read_text() for n in ("a", "b")] == ["a", "b"]


def test_an_attempt_returning_files_writes_nothing_under_results(tmp_path):
    import cloudpickle

    results = tmp_path / "results"
    results.mkdir()
    flags = tmp_path / "flags"
    flags.mkdir()
    payload = cloudpickle.dumps((write_square, (Context(results.resolve()), 4, str(flags))))
    shipped = {"designs/a.yaml": b"design: 1\n"}
    answer = eng.run_attempt("k", payload, str(results.resolve()), True, shipped, "w", "h")
    assert answer["status"] == "ok"
    assert answer["files"] == {"bags/4/data.txt": b"16\n"}  # the shipped input is not sent back
    assert list(results.iterdir()) == []
    eng._write_returned(results, answer["files"])
    assert (results / "bags" / "4" / "data.txt").read_bytes() == b"16\n"
    with pytest.raises(EngineError, match="leads outside"):
        eng._write_returned(results, {"../escape.txt": b"x"})
    assert not (tmp_path / "escape.txt").exists()


def test_a_task_is_named_by_its_function_and_arguments():
    assert eng.describe(write_square, (Context(Path("r")), 3, "f")) == "write_square 3 f"

    @dataclasses.dataclass
    class Session:
        name: str

    def session_step(ctx, session):
        return None

    assert eng.describe(session_step, (Context(Path("r")), Session("paper-acld-20C-off"))) == (
        "session paper-acld-20C-off"
    )


# --------------------------------------------------------------------------------------------
# Real clusters


def test_a_scheduler_that_cannot_be_reached_is_one_clear_error():
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    with pytest.raises(EngineError, match=f"cannot reach the Dask scheduler at {address} within 2 s"):
        with Engine(scheduler=address, connect_timeout_s=2):
            pass
    assert time.monotonic() - start < 60


@pytest.mark.slow
def test_a_worker_without_the_workspace_is_named_and_its_tasks_run_elsewhere(cluster):
    address = cluster.scheduler()
    cluster.worker("good", _workspace_env())
    cluster.worker("bare", _bare_env())
    names = _workers_seen(address, 2)
    lines: list[str] = []
    try:
        with Engine(scheduler=address, log=lines.append) as engine:
            assert set(engine.excluded) == {names["bare"]}
            assert "No module named 'acld_bringup'" in engine.excluded[names["bare"]]
            results = engine.map(square, [(x,) for x in range(6)], lambda _: None)
    except Exception:
        print(cluster.logs())
        raise
    assert [r[0] for r in results] == [x * x for x in range(6)]
    assert {t.worker for t in engine.tasks} == {names["good"]}
    assert any(names["bare"] in line and "no workspace" in line for line in lines), lines


@pytest.mark.slow
def test_a_worker_without_the_workspace_joining_later_gives_its_task_back(cluster):
    address = cluster.scheduler()
    cluster.worker("good", _workspace_env())
    _workers_seen(address, 1)
    lines: list[str] = []
    flags = cluster.tmp / "flags"
    flags.mkdir()
    with Engine(scheduler=address, log=lines.append) as engine:
        assert engine.excluded == {}
        cluster.worker("bare", _bare_env())
        names = _workers_seen(address, 2)
        calls = [(Context(cluster.tmp / "results"), x, str(flags)) for x in range(1, 9)]
        (cluster.tmp / "results").mkdir()
        results = engine.map(
            write_square, calls, lambda _: None, labels=[f"session s{x}" for x in range(1, 9)]
        )
    assert [r["x"] for r in results] == list(range(1, 9))
    assert {t.worker for t in engine.tasks} == {names["good"]}
    assert names["bare"] in engine.excluded
    refused = [line for line in lines if "could not start on worker" in line]
    assert refused and all(names["bare"] in line and "session s" in line for line in refused), lines
    for x in range(1, 9):  # every session's files, once
        assert (cluster.tmp / "results" / "bags" / str(x) / "data.txt").read_text() == f"{x * x}\n"


@pytest.mark.slow
def test_a_worker_killed_mid_task_is_named_and_the_task_runs_again_elsewhere(cluster):
    address = cluster.scheduler()
    cluster.worker("a", _workspace_env())
    cluster.worker("b", _workspace_env())
    names = _workers_seen(address, 2)
    results_dir = cluster.tmp / "results"
    results_dir.mkdir()
    flags = cluster.tmp / "flags"
    flags.mkdir()
    killed: list[int] = []

    def kill_task_zero() -> None:
        pid = _wait(lambda: (flags / "0.pid").exists() and (flags / "0.pid").read_text(), "task 0 to start")
        os.kill(int(pid), signal.SIGKILL)
        killed.append(int(pid))

    killer = threading.Thread(target=kill_task_zero, daemon=True)
    killer.start()
    lines: list[str] = []
    done: list[int] = []
    calls = [(Context(results_dir), x, str(flags)) for x in range(5)]
    with Engine(scheduler=address, log=lines.append) as engine:
        results = engine.map(
            write_square, calls, lambda r: done.append(r["x"]), labels=[f"session s{x}" for x in range(5)]
        )
    killer.join(timeout=BOUND_S)
    assert killed, "task 0 never started"
    assert [r["x"] for r in results] == list(range(5)) and sorted(done) == list(range(5))
    zero = next(t for t in engine.tasks if t.label == "session s0")
    dead = next(a for a in names.values() if a != zero.worker)
    assert zero.attempts == 2 and results[0]["pid"] != killed[0]
    assert any(dead in line and "session s0" in line and "left the cluster" in line for line in lines), lines
    for x in range(5):  # the lost attempt's half file never reached the results
        assert (results_dir / "bags" / str(x) / "data.txt").read_text() == f"{x * x}\n"
    assert not (results_dir / eng.STAGING).exists()  # removed when the engine closed


@pytest.mark.ros
@pytest.mark.slow
def test_a_session_returns_its_bag_to_the_client_from_workers_with_their_own_temporary_directories(
    tmp_path,
):
    from distributed import LocalCluster

    from acld_bringup.experiment_plan import Session
    from acld_bringup.experiment_sessions import recording_gap, session_step
    from acld_bringup.experiment_steps import StepContext
    from acld_bringup.metrics import load_session

    worker_tmp = tmp_path / "worker-tmp"
    worker_tmp.mkdir()
    results = (tmp_path / "results").resolve()
    results.mkdir()
    session = Session(
        name="paper-acld-20C-none-white",
        kind="closed_loop",
        stack="paper",
        treatment="acld",
        temperature_c=20.0,
        law=None,
        signal="white",
        duration_s=2.0,
        overrides={"acld_speaker": {"seed": 3, "signal": "white"}, "acld_beam": {"seed": 1}},
    )
    ctx = StepContext(results, 200.0)
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        dashboard_address=None,
        host="127.0.0.1",
        env={eng.ATTEMPTS_VARIABLE: str(worker_tmp)},
    ) as local:
        with Engine(scheduler=local.scheduler_address, return_files=True) as engine:
            (record,) = engine.map(session_step, [(ctx, session)], lambda _: None)
    assert record.status == 0, record.message
    bag = results / "bags" / session.name
    assert record.files["bag"] == str(bag)
    assert recording_gap(bag, session.duration_s) is None  # every step of the session, written here
    assert load_session(bag).time_s.size >= 400
    # The graph wrote the bag on the worker, in the worker's own directory, not under results.
    params = (results / "bags" / f"{session.name}.params.yaml").read_text()
    assert str(worker_tmp) in params and str(results) not in params
    assert (results / "logs" / f"graph-{session.name}.log").exists()
    assert not (results / eng.STAGING).exists()
    assert list(worker_tmp.glob("acld-attempt-*")) == []  # the worker's own copy is gone
