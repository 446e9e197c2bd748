"""The controller node's check process (acld_controller.off_path): a spawned interpreter that
runs one check after another, reports a check that raises or a process that dies, and ends
with the process that started it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from support import wait_for

from acld_controller.bank import CheckedLaw, check_controller_file
from acld_controller.controller_file import ControllerFile, write_controller
from acld_controller.design import built_in_plant
from acld_controller.loop import sampled_design_plant
from acld_controller.off_path import CONTEXT, CheckWorker

ROOT = Path(__file__).resolve().parents[2]
#: Generous wall-time bound for a fresh interpreter's imports on a loaded machine, s.
START_S = 120.0


def run_check(worker: CheckWorker, function, *args):
    """``function(*args)`` through ``worker``, as the node runs it (without the time limit)."""
    assert wait_for(worker.ready, START_S, 0.005)
    worker.submit(function, *args)
    assert wait_for(worker.done, START_S, 0.005)
    return worker.result("the check")


@pytest.fixture
def worker():
    """A check process of the test's own (the tests that kill or stop it)."""
    checks = CheckWorker()
    checks.start()
    yield checks
    checks.stop()


@pytest.fixture(scope="module")
def shared_worker():
    """One check process for the tests that only submit checks to it (each start is a fresh
    interpreter's imports)."""
    checks = CheckWorker()
    checks.start()
    yield checks
    checks.stop()


def test_the_check_process_is_spawned_not_forked():
    # A fork of the node would copy its DDS threads' held locks; a spawned interpreter does not.
    assert CONTEXT.get_start_method() == "spawn"


def test_checks_run_one_after_another_in_one_other_process(shared_worker):
    first = run_check(shared_worker, os.getpid)
    assert first != os.getpid()
    assert run_check(shared_worker, str, "second") == "second"
    assert run_check(shared_worker, os.getpid) == first


def test_a_controller_file_is_checked_in_the_process_as_in_this_one(shared_worker, tmp_path):
    """The node's file check gives the same answers in the check process as in-process: a
    stable law accepted, a law of another period and an unstable law refused with the reason."""
    sampled = sampled_design_plant(built_in_plant(), 0.005, 0.002)
    # A static gain of zero: a stable law that leaves the (stable) beam stable.
    zero = ControllerFile(law="pd", A=[[0.0]], B=[[0.0]], C=[[0.0]], D=[[0.0]], dt=0.005)
    unstable = ControllerFile(law="pd", A=[[1.2]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.005)
    good = str(write_controller(tmp_path / "zero.yaml", zero))
    bad = str(write_controller(tmp_path / "unstable.yaml", unstable))
    loaded = run_check(shared_worker, check_controller_file, good, 0.005, sampled)
    assert isinstance(loaded, CheckedLaw) and loaded.law == "pd" and loaded.warning is None
    assert loaded.controller.dt == 0.005 and loaded.path == good
    assert float(loaded.controller.A[0][0]) == 0.0 and float(loaded.controller.D[0][0]) == 0.0
    for path, dt, reason in [
        (
            good,
            0.01,
            f"controller_file refused: controller file {good}: dt = 0.005 s, the node runs at 0.01 s",
        ),
        (bad, 0.005, f"controller_file refused: controller_file {bad} is itself unstable"),
        (str(tmp_path / "none.yaml"), 0.005, "controller_file refused: "),
    ]:
        there = run_check(shared_worker, check_controller_file, path, dt, sampled)
        assert there == check_controller_file(path, dt, sampled)
        assert there.startswith(reason), there


def test_a_check_that_raises_is_reported_and_the_process_goes_on(shared_worker):
    before = run_check(shared_worker, os.getpid)
    assert run_check(shared_worker, int, "x") == "the check failed (ValueError)"
    assert run_check(shared_worker, str, 3) == "3"
    assert run_check(shared_worker, os.getpid) == before  # the same process went on


def test_a_process_that_dies_is_reported_and_replaced(worker):
    first = run_check(worker, os.getpid)
    assert run_check(worker, os._exit, 3) == "the check failed (EOFError)"
    second = run_check(worker, os.getpid)
    assert second != first
    assert not os.path.exists(f"/proc/{first}")  # the dead one was reaped


def test_stop_kills_and_reaps_a_hanging_check(worker):
    pid = run_check(worker, os.getpid)
    assert wait_for(worker.ready, START_S, 0.005)
    worker.submit(signal.pause)
    worker.stop()
    assert not os.path.exists(f"/proc/{pid}")  # reaped: no zombie left behind


def test_the_process_ends_when_its_parent_is_killed(tmp_path):
    """SIGKILL leaves no exit handler to run: the check process sees its pipe close and ends."""
    script = textwrap.dedent(
        f"""
        import os, sys, time
        sys.path[:0] = {[str(p) for p in sorted((ROOT / "ros_ws" / "src").glob("acld_*"))]!r}
        from acld_controller.off_path import CheckWorker

        if __name__ == "__main__":
            worker = CheckWorker()
            worker.start()
            while not worker.ready():
                time.sleep(0.01)
            worker.submit(os.getpid)
            while not worker.done():
                time.sleep(0.01)
            print(worker.result("x"), flush=True)
            time.sleep(600)
        """
    )
    path = tmp_path / "parent.py"
    path.write_text(script)
    parent = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert os.path.exists(f"/proc/{child}")
    finally:
        parent.kill()
        parent.wait()

    def gone() -> bool:
        try:
            state = Path(f"/proc/{child}/stat").read_text().split()[2]
        except FileNotFoundError:
            return True
        return state == "Z"

    assert wait_for(gone, 30.0, 0.01)
