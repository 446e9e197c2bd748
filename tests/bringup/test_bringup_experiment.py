"""The experiment: its plan (pure) and a short version through the real graph, checked against the model."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess

import pytest
import yaml

from acld_bringup import experiment, experiment_plan, experiment_sessions, experiment_steps, protocol
from acld_controller.design_cli import build_parser as design_parser
from acld_core.contract import BEAM_NODE
from acld_plant.beam_parameters import BEAM_PARAMETERS


def test_full_plan_has_the_papers_matrix_on_both_stacks_and_the_special_sessions():
    plan = experiment_plan.Plan()
    closed = experiment_plan.closed_loop_sessions(plan, lambda stack, treatment, temperature: 6.8)
    # graph runs: stacks x treatments x temperatures x {off, pd_eq, hinf, the own-best PD (tuned
    # at 20 C, run at 20 and 50 C as the paper's)}
    assert len(closed) == 2 * 2 * 2 * 4
    assert {s.law for s in closed if s.temperature_c == 50.0} == {"off", "pd", "pd_eq", "hinf"}
    views = [view for run in closed for view in run.views()]
    assert len(views) == len(closed) * 2 and len({name for name, *_ in views}) == len(views)  # x signals
    names = {name for name, *_ in views}
    assert "stiff-acpcld-50C-pd_eq-sine" in names and "paper-acld-20C-off-white" in names
    run = next(s for s in closed if s.name == "paper-acld-50C-hinf")
    # White noise first (up to 0.45 x the sample rate), then the sine at the first mode.
    speaker = run.overrides["acld_speaker"]
    assert speaker["signal"] == "white" and speaker["white_high_hz"] == pytest.approx(0.45 * 200.0)
    assert speaker["frequency_hz"] == 6.8 and speaker["amplitude_n"] == plan.speaker_amplitude_n
    white = plan.durations.white_hot_s  # 50 C: the damping is judged at 20 C only
    assert run.changes == (
        (white, "acld_speaker", "amplitude_n", plan.sine_amplitude_n),
        (white, "acld_speaker", "signal", "sine"),
    )
    assert [(signal, start, stop) for _, signal, start, stop in run.views()] == [
        ("white", 0.0, white),
        ("sine", white, white + plan.durations.sine_s),
    ]
    cold = next(s for s in closed if s.name == "paper-acld-20C-hinf")
    assert cold.views()[0][3] == plan.durations.white_s
    # Every law is designed at 20 C, also for the 50 C sessions (the robustness test); the
    # equal-damping PD has a design of its own and runs as the node's PD law.
    assert run.design == "paper-acld-hinf"
    eq = next(s for s in closed if s.name == "paper-acld-50C-pd_eq")
    assert eq.design == "paper-acld-pd_eq" and experiment_plan.NODE_LAW[eq.law] == "pd"
    # The actuation delay goes to every beam.
    assert all(s.overrides["acld_beam"]["actuation_delay_s"] == plan.actuation_delay_s for s in closed)
    assert all(s.overrides["acld_speaker"]["seed"] == plan.seed for s in closed)  # same disturbance
    # The amplitudes chosen for a group go to every law of it (the same force for each loop).
    chosen = protocol.Amplitudes(0.0123, 0.00145, {}, 50.0, {}, [])
    scaled = experiment_plan.closed_loop_sessions(plan, lambda *_: 6.8, {("paper", "acpcld", 20.0): chosen})
    group = [s for s in scaled if (s.stack, s.treatment, s.temperature_c) == ("paper", "acpcld", 20.0)]
    assert len(group) == 4 and all(s.overrides["acld_speaker"]["amplitude_n"] == 0.0123 for s in group)
    assert all(s.changes[0][3] == 0.00145 for s in group)
    others = [s for s in scaled if s not in group]
    assert all(s.overrides["acld_speaker"]["amplitude_n"] == plan.speaker_amplitude_n for s in others)
    # A run again at lower amplitudes scales the white force and the sine alike.
    half = experiment_sessions.scaled_speaker(group[0], 0.5)
    assert half.overrides["acld_speaker"]["amplitude_n"] == 0.00615 and half.changes[0][3] == 0.000725
    assert group[0].overrides["acld_speaker"]["amplitude_n"] == 0.0123  # the original untouched
    ident = experiment_plan.identification_sessions(plan)
    assert [s.law for s in ident] == [None] * 4 and all(s.excitation_v > 0 for s in ident)
    effort = experiment_plan.effort_sessions(plan)
    # Both stacks, both treatments: the PD pair at equal damping; H-infinity at its own best as
    # in the paper's Figure 18 on the paper stack.
    assert {(s.stack, s.treatment, s.law) for s in effort} == {
        (stack, treatment, law)
        for stack in ("paper", "stiff")
        for treatment in ("acld", "acpcld")
        for law in ("hinf", "pd_effort")
        if law == "pd_effort" or stack == "paper"
    }
    assert {s.design for s in effort if s.law == "pd_effort"} == {
        "paper-acld-pd_eq", "paper-acpcld-pd_effort", "stiff-acld-pd_eq", "stiff-acpcld-pd_effort"
    }  # fmt: skip
    # The paper's test: the same impulse into each controller, inside the session, on a quiet
    # beam (no speaker signal, no laser noise).
    assert all(s.signal == "off" and s.overrides["acld_beam"]["sensor_noise_m"] == 0.0 for s in effort)
    impulses = {
        (c["input_impulse_m"], c["input_impulse_at_s"])
        for c in (s.overrides["acld_controller"] for s in effort)
    }
    assert len(impulses) == 1 and 0 < next(iter(impulses))[1] < effort[0].duration_s
    (swap,) = experiment_plan.swap_sessions(plan)
    assert swap.law == "off" and [law for _, law in swap.swaps] == ["pd", "hinf"]
    assert 0 < swap.swaps[0][0] < swap.swaps[1][0] < swap.duration_s
    redesign = experiment_plan.identified_sessions(plan)
    assert [(s.stack, s.treatment) for s in redesign] == [("paper", "acld"), ("stiff", "acld")]
    designs = experiment_plan.required_designs(closed + effort + [swap])
    # Own-best laws first (the targeted PDs need the H-infinity damping), then the targeted PDs.
    assert len(designs) == 2 * 2 * 3 + 2 and ("stiff", "acpcld", "pd_effort") in designs
    first_targeted = min(i for i, d in enumerate(designs) if d[2] in ("pd_eq", "pd_effort"))
    assert all(d[2] in ("hinf", "pd") for d in designs[:first_targeted])
    assert experiment_plan.damping_source("stiff", "acpcld", "pd_effort") == "stiff-acld-hinf"
    assert experiment_plan.damping_source("stiff", "acpcld", "pd_eq") == "stiff-acpcld-hinf"


def test_the_delay_reaches_every_design_and_every_beam_of_the_plan():
    context = experiment_steps.StepContext(results=None, voltage_limit_v=200.0, actuation_delay_s=0.002)
    options = context.delay_options()
    assert options == ["--actuation-delay-s", "0.002"]
    # The designer has the option the experiment passes, with the value it parses back.
    assert design_parser().parse_args([*options, "--out", "k.yaml"]).actuation_delay_s == 0.002
    plan = experiment_plan.Plan(actuation_delay_s=0.0015)
    beams = [
        session.overrides[BEAM_NODE]
        for session in experiment_plan.closed_loop_sessions(plan, lambda *_: 7.0)
        + experiment_plan.identification_sessions(plan)
        + experiment_plan.effort_sessions(plan)
        + experiment_plan.swap_sessions(plan)
        + experiment_plan.identified_sessions(plan)
    ]
    assert beams and all(beam["actuation_delay_s"] == 0.0015 for beam in beams)
    assert any(p.name == "actuation_delay_s" for p in BEAM_PARAMETERS)


def test_model_first_mode_is_the_speaker_response_peak_near_7_hz():
    f1 = experiment_plan.model_first_mode_hz("paper", "acld", 20.0)
    assert 6.0 < f1 < 7.5  # the treated beam's first mode (paper: 6.76 Hz)
    assert experiment_plan.model_first_mode_hz("stiff", "acld", 20.0) > f1  # the stiff core raises it


def test_last_json_reads_a_commands_json_after_other_output():
    assert experiment_steps.last_json('progress...\n{\n  "law": "hinf",\n  "full_order": 20\n}\n') == {
        "law": "hinf",
        "full_order": 20,
    }
    assert experiment_steps.last_json("no json here") == {}


#: The short experiment the two tests below share: three laws through the real graph, 8 s each.
SHORT = [
    "--treatments", "acld", "--temperatures", "20", "--stacks", "paper", "--signals", "white",
    "--laws", "off,pd,hinf", "--no-effort", "--no-swap", "--scale", "0.4", "--no-progress",
]  # fmt: skip
#: The closed-loop sessions of SHORT.
SHORT_SESSIONS = {"paper-acld-20C-off-white", "paper-acld-20C-pd-white", "paper-acld-20C-hinf-white"}


def _experiment(results, *extra: str, env=None) -> tuple[dict, dict]:
    """``ros2 run acld_bringup experiment`` of SHORT into ``results``: (manifest, {name: metrics})."""
    command = ["ros2", "run", "acld_bringup", "experiment", "--results", str(results), *SHORT, *extra]
    run = subprocess.run(command, capture_output=True, text=True, timeout=1700, check=False, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    manifest = yaml.safe_load((results / "manifest.yaml").read_text())
    return manifest, {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    """SHORT on one worker without the identification, run once for the two tests that read it."""
    results = tmp_path_factory.mktemp("serial") / "results"
    manifest, stored = _experiment(results, "--jobs", "1", "--no-identification")
    return results, manifest, stored


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(1800)  # the shared serial run: designs, three graph runs, the report
def test_short_experiment_through_the_graph_damps_the_first_mode_as_the_design_predicts(serial_run):
    results, manifest, stored = serial_run
    assert [s["status"] for s in manifest["sessions"]] == [0, 0, 0]
    assert len(manifest["runs"]) == 3
    assert all(run["message"] == "" and 1 <= run["attempts"] <= 3 for run in manifest["runs"]), manifest[
        "runs"
    ]
    predicted = {
        law: manifest["designs"][f"paper-acld-{law}"]["result"]["closed_loop_modes"][0]
        for law in ("pd", "hinf")
    }
    model_ol = manifest["designs"]["paper-acld-hinf"]["result"]["open_loop_modes"][0]
    ol = stored["paper-acld-20C-off-white"]
    assert stored.keys() == SHORT_SESSIONS
    for m in stored.values():
        # Every window was recorded whole, from the session's first step (8 s at 200 Hz).
        assert m["samples"] == pytest.approx(0.4 * 20 * 200, abs=2), m
        assert m["voltage_coverage"] > 0.99 and not m["segments"], m
    # Open loop: the identified first mode is the model's (frequency within 3 %, damping within
    # a factor 1.6: OKID/ERA on 8 s of white-noise response with the laser's 20 um noise).
    assert ol["first_mode_hz"]["value"] == pytest.approx(model_ol["frequency_hz"], rel=0.03)
    zeta_ol = ol["first_mode_damping"]["value"]
    assert model_ol["damping_ratio"] / 1.6 < zeta_ol < 1.6 * model_ol["damping_ratio"]
    for law in ("pd", "hinf"):
        m = stored[f"paper-acld-20C-{law}-white"]
        zeta = m["first_mode_damping"]["value"]
        # Each loop damps the first mode (more than doubles it, as the paper reports) and lands
        # where the design put it, within the same identification scatter.
        assert zeta > 2 * zeta_ol, m
        assert predicted[law]["damping_ratio"] / 1.6 < zeta < 1.6 * predicted[law]["damping_ratio"]
        assert m["attenuation_db"]["value"] > 1.0, law  # quieter than open loop at the first mode
        assert m["voltage_rms_v"] > 0 and m["saturation_count"] is not None
    assert ol["voltage_rms_v"] == 0.0  # open loop: the controller node is off
    assert (results / "report.md").exists() and (results / "figures" / "fig14-acld-20C-paper.png").exists()


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(1800)  # the serial run too when this test runs alone; designs, ERA, a redesign
def test_two_workers_returning_bags_give_the_metrics_of_a_serial_run_and_each_bag_as_written(
    serial_run, tmp_path
):
    """Lockstep is deterministic and each task claims its own ROS domain: the engine only
    changes where and when the sessions run, never what they record (the serial run is the
    shared one above). No shared storage either: every step runs in a worker's own directory
    (here one the test can watch), its files come back as bytes; the ERA step is shipped its
    identification bag (this run adds the identification, ERA and the redesign to SHORT)."""
    _, serial_manifest, serial = serial_run
    results = (tmp_path / "jobs2").resolve()
    attempts = (tmp_path / "worker-attempts").resolve()
    attempts.mkdir()
    env = {**os.environ, "ACLD_ENGINE_ATTEMPTS_DIR": str(attempts)}
    manifest, parallel = _experiment(results, "--jobs", "2", "--return-bags", env=env)
    assert serial_manifest["jobs"] == 1 and not serial_manifest["return_bags"]
    assert manifest["jobs"] == 2 and manifest["return_bags"] is True
    kinds = {s["run"]: s["kind"] for s in manifest["sessions"]}
    assert sorted(kinds.values()) == ["closed_loop"] * 3 + ["identification", "redesign"]
    assert len(manifest["runs"]) == 5
    # The engine changes nothing of what the closed-loop sessions record.
    assert serial.keys() == SHORT_SESSIONS and SHORT_SESSIONS <= parallel.keys()
    for name, metrics in serial.items():
        for key in ("samples", "first_mode_hz", "first_mode_damping", "voltage_rms_v", "tone_amplitude_m"):
            assert parallel[name].get(key) == metrics.get(key), (name, key)
        assert parallel[name]["voltage_coverage"] > 0.99, parallel[name]  # from the returned bags
    for run in manifest["runs"]:
        assert run["status"] == 0, run
        bag = results / run["bag"]
        # Byte for byte what the worker wrote: its digests, taken there, match the client's copy.
        assert run["bag_files"] and experiment_sessions.bag_digests(bag) == run["bag_files"], run["name"]
        assert any(name.endswith(".mcap") or name.endswith(".db3") for name in run["bag_files"])
        # The graph ran in the worker's own directory, not under --results.
        params = (results / "bags" / f"{run['name']}.params.yaml").read_text()
        assert str(attempts) in params and str(results) not in params
        assert (results / "logs" / f"graph-{run['name']}.log").exists()
    assert list(attempts.iterdir()) == []  # every attempt's directory is gone
    assert not (results / ".engine").exists()
    # ERA ran on a worker from the shipped identification bag; the redesign used its plant.
    (era,) = manifest["identified"].values()
    assert era["status"] == 0 and era["files"]["bag"].startswith(str(results))
    assert (results / "identified" / "paper-acld.yaml").exists()
    assert manifest["designs"]["identified-paper-acld-hinf"]["status"] == 0
    # The report is computed on the client from the returned bags.
    assert (results / "report.md").exists()


def test_bag_digests_are_the_size_and_sha256_of_every_file_of_the_bag(tmp_path):
    bag = tmp_path / "bag"
    (bag / "sub").mkdir(parents=True)
    (bag / "metadata.yaml").write_bytes(b"rosbag2_bagfile_information: {}\n")
    (bag / "sub" / "bag_0.mcap").write_bytes(bytes(range(256)) * 5000)  # more than one read chunk
    digests = experiment_sessions.bag_digests(bag)
    assert list(digests) == ["metadata.yaml", "sub/bag_0.mcap"]
    assert digests["sub/bag_0.mcap"] == {
        "bytes": 1_280_000,
        "sha256": hashlib.sha256(bytes(range(256)) * 5000).hexdigest(),
    }
    assert digests["metadata.yaml"]["bytes"] == len(b"rosbag2_bagfile_information: {}\n")


def test_the_era_step_is_given_its_bag_and_parameter_file_and_nothing_else(tmp_path):
    (session,) = experiment_plan.identification_sessions(
        experiment_plan.Plan(stacks=("stiff",), treatments=("acld",))
    )
    bags = tmp_path / "bags"
    for name in (session.name, "stiff-acld-20C-off"):
        (bags / name).mkdir(parents=True)
        (bags / name / "metadata.yaml").write_text("x")
        (bags / f"{name}.params.yaml").write_text("y")
    matched = sorted(
        path.relative_to(tmp_path).as_posix()
        for pattern in experiment_steps.era_inputs(session)
        for path in tmp_path.glob(pattern)
        if path.is_file()
    )
    assert matched == [f"bags/{session.name}.params.yaml", f"bags/{session.name}/metadata.yaml"]


def test_bad_engine_options_are_one_line_with_status_2(tmp_path, capsys):
    import socket

    from acld_bringup import engine

    small = ["--stacks", "paper", "--treatments", "acld", "--temperatures", "20", "--no-progress"]
    assert experiment.main(["--results", str(tmp_path / "r"), "--jobs", "0", *small]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --jobs must be at least 1, got 0" in err[0]
    assert not (tmp_path / "r").exists()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    earlier = tmp_path / "r" / "bags" / "earlier-session" / "metadata.yaml"
    earlier.parent.mkdir(parents=True)
    earlier.write_text("kept")
    with engine.options(connect_timeout_s=2.0):
        where = ["--scheduler", f"tcp://127.0.0.1:{port}", "--return-bags"]
        status = experiment.main(["--results", str(tmp_path / "r"), *where, *small])
    assert status == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err[0]
    assert earlier.read_text() == "kept"  # the previous results are not cleaned for a run that cannot start


def test_a_run_over_the_clipped_fraction_tolerance_runs_again_at_half_the_amplitudes(tmp_path, monkeypatch):
    """The session runs again with the speaker's amplitudes halved while more than the tolerance
    of its voltage samples sit at the limit, at most twice; the record keeps every level."""
    plan = experiment_plan.Plan(
        stacks=("paper",), treatments=("acld",), temperatures_c=(20.0,), laws=("pd_eq",)
    )
    (session,) = experiment_plan.closed_loop_sessions(plan, lambda *_: 6.6)
    ctx = experiment_steps.StepContext(tmp_path, 200.0)
    ran, counts = [], iter([(40, 2000), (9, 2000), (1, 2000)])

    def fake_run(_ctx, s):
        ran.append((s.overrides["acld_speaker"]["amplitude_n"], s.changes[0][3]))
        return experiment_steps.StepRecord(s.name, s.kind, 1.0, 0, {}, {"attempts": 1, "gaps": []})

    monkeypatch.setattr(experiment_sessions, "_session_run", fake_run)
    monkeypatch.setattr(experiment_sessions, "clipped_samples", lambda bag, limit: next(counts))
    record = experiment_sessions.session_step(ctx, session)
    white, sine = plan.speaker_amplitude_n, plan.sine_amplitude_n
    assert ran == [(white, sine), (white / 2, sine / 2), (white / 4, sine / 4)]
    assert record.result["amplitude_factor"] == 0.25 and record.message == ""
    assert [c["passed"] for c in record.result["clipping"]] == [False, False, True]
    # Still over the tolerance after the last level: the record says so.
    counts = iter([(40, 2000)] * 3)
    ran.clear()
    record = experiment_sessions.session_step(ctx, session)
    assert len(ran) == 3 and "40 of 2000 voltage samples at the limit" in record.message
