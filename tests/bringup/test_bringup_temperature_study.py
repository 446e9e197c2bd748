"""The temperature-robustness map (``experiment --study temperature``): its plan, the numbers of
a point, its bad input, and a small study on a 2-worker cluster that returns its bags."""

from __future__ import annotations

import json
import math
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest

from acld_bringup import temperature_study as ts
from acld_bringup.evidence import Interval
from acld_bringup.experiment_plan import closed_loop_sessions
from acld_bringup.metrics import SessionMetrics


def test_the_map_is_every_law_at_every_temperature_from_10_to_60_c_on_both_stacks():
    plan = ts.study_plan()
    assert plan.temperatures_c == tuple(float(t) for t in range(10, 61, 5))
    sessions = closed_loop_sessions(plan, lambda *_: 7.0)
    assert len(sessions) == 2 * 2 * 11 * 4
    points = {(s.stack, s.treatment, s.temperature_c, s.law) for s in sessions}
    assert len(points) == len(sessions)
    for s in sessions:  # white only, the 20 C white length at every temperature
        assert s.signal == "white" and [w[1] for w in s.windows] == ["white"]
        assert s.duration_s == pytest.approx(20.0)
    small = ts.study_plan((20.0, 40.0), ("paper",), ("acld",), 0.25, ("off", "pd"))
    assert [s.duration_s for s in closed_loop_sessions(small, lambda *_: 7.0)] == [5.0] * 4
    assert not (small.identification or small.effort or small.swap)


def test_growth_ratio_tells_a_growing_record_from_a_stationary_one():
    rng = np.random.default_rng(5)
    stationary = rng.normal(0.0, 1e-4, 4000)
    assert ts.growth_ratio(stationary) == pytest.approx(1.0, abs=0.1)
    t = np.arange(4000) / 200.0
    growing = 1e-6 * np.exp(0.2 * t) * np.sin(2 * np.pi * 7.0 * t)  # sigma = +0.2 1/s
    # Last quarter over first quarter: about exp(0.2 * 15 s) = 20.
    assert ts.growth_ratio(growing) == pytest.approx(math.exp(0.2 * 15.0), rel=0.1)
    assert math.isnan(ts.growth_ratio(np.zeros(6)))


def test_stability_from_the_record_needs_the_evidence():
    zeta = Interval(0.02, 0.018, 0.022)
    assert ts.bag_stability(0, 4000, 1.0, zeta) == "stable"
    assert ts.bag_stability(12, 4000, 1.0, zeta) == "stable"  # a few clipped samples
    assert ts.bag_stability(3000, 4000, 1.0, zeta).startswith("unstable: 3000 of 4000 samples")
    assert ts.bag_stability(0, 4000, 20.0, zeta).startswith("unstable: tip RMS grows 20.0x")
    assert ts.bag_stability(0, 4000, 1.0, None, "no mode near 7 Hz") == "inconclusive: no mode near 7 Hz"
    assert ts.bag_stability(0, 4000, float("nan"), zeta) == "inconclusive: record too short"


def test_the_twin_beam_alone_is_judged_by_its_own_poles(monkeypatch):
    # The built-in beams are passively damped at both ends of the map's grid ...
    assert all(ts.open_loop_stable("stiff", "acpcld", t) for t in (10.0, 60.0))
    # ... and the verdict comes from the poles: one moved into the right half-plane fails it.
    beam = ts.built_in_plant("acld", 20.0, "paper")
    grown = beam.A + 1.01 * np.max(np.linalg.eigvals(beam.A).real) * -np.eye(beam.A.shape[0])
    monkeypatch.setattr(ts, "built_in_plant", lambda *_: SimpleNamespace(A=grown))
    assert ts.open_loop_stable("paper", "acld", 20.0) is False


def _metrics(law: str, temperature: float = 30.0) -> SessionMetrics:
    m = SessionMetrics(
        name=f"stiff-acpcld-{temperature:.0f}C-{law}-white",
        kind="closed_loop",
        treatment="acpcld",
        temperature_c=temperature,
        stack="stiff",
        law=law,
        signal="white",
        duration_s=5.0,
        samples=1000,
    )
    m.first_mode_hz = Interval(9.1, 9.0, 9.2)
    m.first_mode_damping = Interval(0.05, 0.045, 0.055)
    m.twin_first_mode_hz, m.twin_first_mode_damping = 9.12, 0.051
    m.notes["second_mode"] = "no identified mode within 15 % of the twin's 82.00 Hz"
    m.voltage_rms_v, m.saturation_count = 31.5, 0
    return m


def test_a_point_row_carries_bags_twin_and_margin_and_renders_in_its_table():
    tip = np.random.default_rng(2).normal(0.0, 1e-4, 1000)
    row = ts.point_row(_metrics("pd"), tip, (30.0, 2.5, True))
    assert row["zeta1"] == {"value": 0.05, "low": 0.045, "high": 0.055}
    assert row["twin_zeta1"] == 0.051 and row["zeta2"] is None
    assert row["stable_bags"] == "stable" and row["stable_twin"] is True and row["eq18_margin"] == 2.5
    off = ts.point_row(_metrics("off"), tip, None, True)
    assert off["eq18_margin"] is None and off["stable_twin"] is True
    assert ts.point_row(_metrics("off"), tip, None, False)["stable_twin"] is False
    assert ts.point_row(_metrics("off"), tip, None)["stable_twin"] is None  # not assessed
    text = ts.table([row, off], "stiff", "acpcld").splitlines()
    assert len(text) == 4
    assert (
        "| 30 | PD (own best) | 9.100 [9.000, 9.200] | 9.120 | 0.0500 [0.0450, 0.0550] | 0.0510 |" in text[2]
    )
    assert "| stable | yes | 2.5 | 31.5 | 0 |" in text[2]
    assert ts.table([row], "paper", "acpcld").count("\n") == 1  # no rows of another stack


def test_cpu_per_simulated_second_counts_the_session_tasks():
    manifest = {
        "runs": [
            {"name": "paper-acld-20C-off", "duration_s": 5.0, "status": 0},
            {"name": "paper-acld-20C-pd", "duration_s": 5.0, "status": 0},
        ]
    }
    tasks = [
        {"label": "any session paper-acld-20C-off", "cpu_s": 8.0},
        {"label": "any session paper-acld-20C-pd", "cpu_s": 9.0},
        {"label": "design paper acld hinf", "cpu_s": 30.0},
    ]
    cost = ts.cost(tasks, manifest)
    assert cost["simulated_s"] == 10.0 and cost["session_cpu_s"] == 17.0
    assert cost["cpu_s_per_simulated_s"] == pytest.approx(1.7)
    assert cost["all_cpu_s_per_simulated_s"] == pytest.approx(4.7)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--temperatures", "20,warm"], "--temperatures must be numbers in C"),
        (["--stacks", "paper,granite"], "--stacks must name some of paper, stiff"),
        (["--laws", "lqr"], "--laws must name some of"),
        (["--scale", "0"], "--scale must be positive"),
        (["--study", "pressure"], "--study must be 'temperature'"),
    ],
)
def test_bad_options_are_one_line_and_nothing_runs(tmp_path, capsys, argv, message):
    assert ts.main(["--results", str(tmp_path / "r"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "r").exists()


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    from acld_bringup import engine

    with engine.options(connect_timeout_s=2.0):
        status = ts.main(
            ["--results", str(tmp_path / "r"), "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress"]
        )
    assert status == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err[0]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(1800)  # the study (designs, four graph sessions, the report) on a busy machine
def test_a_small_study_on_two_workers_returning_bags_reports_every_point_from_the_bags(tmp_path):
    """The study as the user types it, on two workers that send their bags back. That two
    workers returning bags record what one worker records is asserted, for the same
    ``Experiment.run`` on the same engine, by test_bringup_experiment.py's two-worker run."""
    results = tmp_path / "jobs2"
    command = [
        "ros2", "run", "acld_bringup", "experiment", "--study", "temperature",
        "--results", str(results), "--stacks", "paper", "--treatments", "acld",
        "--temperatures", "20,40", "--laws", "off,pd", "--scale", "0.3", "--jobs", "2",
        "--no-progress", "--return-bags",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=1700)
    assert done.returncode == 0, done.stderr[-3000:]
    study = json.loads((results / ts.DATA).read_text())
    assert (results / ts.REPORT).exists() and (results / "figures" / "temperature-paper.png").exists()
    assert study["run"]["workers"] == 2 and study["run"]["return_bags"]
    points = {p["session"]: p for p in study["points"]}
    assert set(points) == {
        "paper-acld-20C-off-white", "paper-acld-20C-pd-white",
        "paper-acld-40C-off-white", "paper-acld-40C-pd-white",
    }  # fmt: skip
    pd = points["paper-acld-20C-pd-white"]
    assert pd["voltage_rms_v"] > 0 and pd["eq18_margin"] > 1.0 and pd["stable_twin"] is True
    assert points["paper-acld-20C-off-white"]["voltage_rms_v"] == 0.0
    # The PD damps the first mode: identified above open loop, as the twin says.
    assert pd["zeta1"]["low"] > points["paper-acld-20C-off-white"]["zeta1"]["high"]
    assert pd["twin_zeta1"] > points["paper-acld-20C-off-white"]["twin_zeta1"]
    assert study["run"]["cpu_s_per_simulated_s"] > 0


def test_eq18_looks_only_for_the_designs_of_the_laws_the_plan_ran(tmp_path):
    """`--laws off,hinf` ended with 'eq 18 paper/acld/pd_eq: no design file' for a law it was
    not asked to run."""
    (tmp_path / "designs").mkdir()
    rows, problems = ts.margins(tmp_path, ["paper"], ["acld"], [20.0], laws_run=["off"])
    assert rows == {} and problems == []
    rows, problems = ts.margins(tmp_path, ["paper"], ["acld"], [20.0], laws_run=["off", "hinf"])
    assert rows == {} and problems == ["eq 18 paper/acld/hinf: no design file paper-acld-hinf.yaml"]
