"""The experiment: its plan (pure) and a short version through the real graph, checked against the model."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml

from acld_bringup import experiment


def test_full_plan_has_the_papers_matrix_on_both_stacks_and_the_special_sessions():
    plan = experiment.Plan()
    closed = experiment.closed_loop_sessions(plan, lambda stack, treatment, temperature: 6.8)
    assert len(closed) == 2 * 2 * 2 * 3  # graph runs: stacks x treatments x temperatures x laws
    views = [view for run in closed for view in run.views()]
    assert len(views) == len(closed) * 2 and len({name for name, *_ in views}) == len(views)  # x signals
    names = {name for name, *_ in views}
    assert "stiff-acpcld-50C-pd-sine" in names and "paper-acld-20C-off-white" in names
    run = next(s for s in closed if s.name == "paper-acld-50C-hinf")
    # White noise first, then the speaker is switched to the sine at the first mode.
    assert run.overrides["acld_speaker"]["signal"] == "white"
    assert run.overrides["acld_speaker"]["frequency_hz"] == 6.8
    assert run.changes == ((plan.durations.white_s, "acld_speaker", "signal", "sine"),)
    assert [(signal, start, stop) for _, signal, start, stop in run.views()] == [
        ("white", 0.0, plan.durations.white_s),
        ("sine", plan.durations.white_s, plan.durations.white_s + plan.durations.sine_s),
    ]
    assert run.duration_s == plan.durations.white_s + plan.durations.sine_s
    # Every law is designed at 20 C, also for the 50 C sessions (the robustness test).
    assert run.design == "paper-acld-hinf"
    assert all(s.overrides["acld_speaker"]["seed"] == plan.seed for s in closed)  # same disturbance
    ident = experiment.identification_sessions(plan)
    assert [s.law for s in ident] == [None] * 4 and all(s.excitation_v > 0 for s in ident)
    effort = experiment.effort_sessions(plan)
    assert {s.treatment for s in effort} == {"acld", "acpcld"} and all(s.law == "hinf" for s in effort)
    # The paper's test: the same impulse into each H-infinity controller, inside the session, on a
    # quiet beam (no speaker signal, no laser noise).
    assert all(s.signal == "off" and s.overrides["acld_beam"]["sensor_noise_m"] == 0.0 for s in effort)
    impulses = {
        (c["input_impulse_m"], c["input_impulse_at_s"])
        for c in (s.overrides["acld_controller"] for s in effort)
    }
    assert len(impulses) == 1 and 0 < next(iter(impulses))[1] < effort[0].duration_s
    (swap,) = experiment.swap_sessions(plan)
    assert swap.law == "off" and [law for _, law in swap.swaps] == ["pd", "hinf"]
    assert 0 < swap.swaps[0][0] < swap.swaps[1][0] < swap.duration_s
    designs = experiment.required_designs(closed + effort + [swap])
    assert len(designs) == 2 * 2 * 2 and ("stiff", "acpcld", "pd") in designs


def test_model_first_mode_is_the_speaker_response_peak_near_7_hz():
    f1 = experiment.model_first_mode_hz("paper", "acld", 20.0)
    assert 6.0 < f1 < 7.5  # the treated beam's first mode (paper: 6.76 Hz)
    assert experiment.model_first_mode_hz("stiff", "acld", 20.0) > f1  # the stiff core raises it


def test_last_json_reads_a_commands_json_after_other_output():
    assert experiment.last_json('progress...\n{\n  "law": "hinf",\n  "full_order": 20\n}\n') == {
        "law": "hinf",
        "full_order": 20,
    }
    assert experiment.last_json("no json here") == {}


@pytest.mark.ros
@pytest.mark.slow
def test_short_experiment_through_the_graph_damps_the_first_mode_as_the_design_predicts(tmp_path):
    results = tmp_path / "results"
    command = [
        "ros2", "run", "acld_bringup", "experiment", "--results", str(results), "--treatments", "acld",
        "--temperatures", "20", "--stacks", "paper", "--signals", "white", "--no-identification",
        "--no-effort", "--no-swap", "--scale", "0.8", "--no-progress",
    ]  # fmt: skip
    run = subprocess.run(command, capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr[-3000:]
    manifest = yaml.safe_load((results / "manifest.yaml").read_text())
    assert [s["status"] for s in manifest["sessions"]] == [0, 0, 0]
    assert len(manifest["runs"]) == 3
    assert all(run["message"] == "" and 1 <= run["attempts"] <= 3 for run in manifest["runs"]), manifest[
        "runs"
    ]
    stored = {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}
    predicted = {
        law: manifest["designs"][f"paper-acld-{law}"]["result"]["closed_loop_modes"][0]
        for law in ("pd", "hinf")
    }
    model_ol = manifest["designs"]["paper-acld-hinf"]["result"]["open_loop_modes"][0]
    ol = stored["paper-acld-20C-off-white"]
    for m in stored.values():
        # Every window was recorded whole, from the session's first step (8 s at 200 Hz).
        assert m["samples"] == pytest.approx(0.8 * 10 * 200, abs=2), m
        assert m["voltage_coverage"] > 0.99 and not m["segments"], m
    # Open loop: the identified first mode is the model's (frequency within 3 %, damping within
    # a factor 1.6: OKID/ERA on 8 s of white-noise response with the laser's 20 um noise).
    assert ol["first_mode_hz"] == pytest.approx(model_ol["frequency_hz"], rel=0.03)
    assert model_ol["damping_ratio"] / 1.6 < ol["first_mode_damping"] < 1.6 * model_ol["damping_ratio"]
    for law in ("pd", "hinf"):
        m = stored[f"paper-acld-20C-{law}-white"]
        # Each loop damps the first mode (more than doubles it, as the paper reports) and lands
        # where the design put it, within the same identification scatter.
        assert m["first_mode_damping"] > 2 * ol["first_mode_damping"], m
        assert (
            predicted[law]["damping_ratio"] / 1.6
            < m["first_mode_damping"]
            < 1.6 * predicted[law]["damping_ratio"]
        )
        assert m["attenuation_db"] > 1.0, law  # quieter than open loop at the first mode
        assert m["voltage_rms_v"] > 0 and m["saturation_count"] is not None
    assert ol["voltage_rms_v"] == 0.0  # open loop: the controller node is off
    assert (results / "report.md").exists() and (results / "figures" / "fig14-acld-20C-paper.png").exists()


@pytest.mark.ros
@pytest.mark.slow
def test_sessions_on_a_two_worker_dask_cluster_give_the_metrics_of_a_serial_run(tmp_path):
    """Lockstep is deterministic and each task claims its own ROS domain: the engine only
    changes where and when the sessions run, never what they record."""

    def run(jobs: int) -> dict:
        results = tmp_path / f"jobs{jobs}"
        command = [
            "ros2", "run", "acld_bringup", "experiment", "--results", str(results), "--treatments", "acld",
            "--temperatures", "20", "--stacks", "paper", "--signals", "white", "--laws", "off,pd",
            "--no-identification", "--no-effort", "--no-swap", "--scale", "0.3", "--no-progress",
            "--jobs", str(jobs),
        ]  # fmt: skip
        done = subprocess.run(command, capture_output=True, text=True, timeout=900, check=False)
        assert done.returncode == 0, done.stderr[-3000:]
        manifest = yaml.safe_load((results / "manifest.yaml").read_text())
        assert manifest["jobs"] == jobs and len(manifest["runs"]) == 2
        return {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}

    serial, parallel = run(1), run(2)
    assert serial.keys() == parallel.keys() == {"paper-acld-20C-off-white", "paper-acld-20C-pd-white"}
    assert (
        serial["paper-acld-20C-pd-white"]["voltage_rms_v"] > 0
        and serial["paper-acld-20C-pd-white"]["samples"] > 500
    )
    for name, metrics in serial.items():
        for key in ("samples", "first_mode_hz", "first_mode_damping", "voltage_rms_v", "tone_amplitude_m"):
            assert parallel[name].get(key) == metrics.get(key), (name, key)
