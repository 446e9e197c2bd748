"""The benchmark harness: discovery, statistics, rendering, and a short real ping-pong run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support import wait_for

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))

import harness  # noqa: E402
import run as bench_run  # noqa: E402


def test_summarize_gives_order_statistics_of_the_samples():
    samples = np.arange(1, 1001) * 1e-6  # 1 us .. 1 ms, uniform
    stats = harness.summarize(samples, "rtt")
    assert stats["rtt_count"] == 1000
    assert stats["rtt_max_s"] == pytest.approx(1e-3)
    assert stats["rtt_mean_s"] == pytest.approx(500.5e-6)
    # Linear interpolation between order statistics: p50 of 1..1000 is 500.5, p99 is 990.01.
    assert stats["rtt_p50_s"] == pytest.approx(500.5e-6)
    assert stats["rtt_p99_s"] == pytest.approx(990.01e-6)
    assert stats["rtt_p50_s"] <= stats["rtt_p99_s"] <= stats["rtt_p999_s"] <= stats["rtt_max_s"]


def test_summarize_refuses_empty_and_non_finite_samples():
    with pytest.raises(harness.BenchError, match="no samples"):
        harness.summarize([], "x")
    with pytest.raises(harness.BenchError, match="non-finite"):
        harness.summarize([1.0, float("nan")], "x")


def test_ratio_is_nan_without_a_usable_reference():
    assert harness.ratio(3.0, 2.0) == 1.5
    assert np.isnan(harness.ratio(3.0, 0.0))
    assert np.isnan(harness.ratio(3.0, float("nan")))


def test_the_baseline_runs_first_and_every_benchmark_has_a_run_function():
    modules = bench_run.discover()
    names = list(modules)
    assert names[0] == "pingpong"
    assert all(callable(m.run) and isinstance(getattr(m, "TITLE", ""), str) for m in modules.values())


def test_a_cited_run_is_kept_and_hand_made_notes_follow_their_section(tmp_path):
    """A section that shows an earlier run's figures keeps that run's row in the table of runs,
    and a hand-made measurement in notes/NAME.md survives the section's regeneration."""
    entries = {
        "identification": {
            "name": "identification",
            "run": 16,
            "body": {"rows": [{"method": "mdof SRIM (run 11)"}]},
        },
        "beam": {"name": "beam", "title": "Beam", "status": "ok", "wall_s": 3.0, "run": 14, "body": {}},
    }
    assert bench_run.runs_referenced(entries) == {"16", "11", "14"}
    (tmp_path / "beam.md").write_text("### Alternating runs\n\n| a | b |\n")
    run = {"date": "2026-12-15 12:38 UTC", "command": "python bench/run.py --only beam"}
    lines = bench_run.render_entry(entries["beam"], run, notes_dir=tmp_path)
    assert lines[-3:] == ["### Alternating runs\n\n| a | b |", "", "Wall time of this benchmark: 3 s."]
    without = bench_run.render_entry(entries["beam"], run, notes_dir=tmp_path / "none")
    assert "### Alternating runs" not in "\n".join(without)


SPIN = "import time\nend = time.process_time() + 0.5\nwhile time.process_time() < end: pass\ntime.sleep(20)"


def test_process_tree_cpu_includes_the_grandchildren():
    # The parent only waits; its child burns 0.5 s of CPU, then sleeps. As with `ros2 run`
    # and the node it starts, the tree's CPU must include the child's.
    parent = subprocess.Popen(
        [sys.executable, "-c", f"import subprocess, sys; subprocess.run([sys.executable, '-c', {SPIN!r}])"]
    )
    try:
        cpu = wait_for(lambda: (harness.process_tree_cpu_s(parent.pid) or 0.0) >= 0.45, timeout_s=30.0)
        assert cpu, harness.process_tree_cpu_s(parent.pid)
    finally:
        for pid in harness_children(parent.pid):
            harness.os.kill(pid, 9)
        parent.kill()
        parent.wait(timeout=10)
    assert harness.process_tree_cpu_s(2**22 + 12345) is None


def harness_children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def bench(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            str(BENCH / "run.py"),
            "--only",
            "pingpong",
            "--duration",
            "2",
            "--out",
            str(out),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=150,
    )


@pytest.mark.ros
@pytest.mark.timeout(300)
def test_a_short_ping_pong_run_writes_consistent_results_and_keeps_other_sections(tmp_path):
    out = tmp_path / "results.md"
    result = bench(out)
    assert result.returncode == 0, result.stderr[-3000:]
    text = out.read_text()
    assert "## Bare rclpy ping-pong (baseline)" in text and "cpu: " in text
    results = json.loads(out.with_suffix(".json").read_text())
    data = results["entries"]["pingpong"]["body"]["data"]
    runs = data["executors"]
    assert "single_threaded" in runs  # the events executor too where rclpy has it
    for run in runs.values():
        assert run["lost"] == 0
        assert run["round_trips"] > 0
        assert run["rtt_p50_s"] <= run["rtt_p99_s"] <= run["rtt_p999_s"] <= run["rtt_max_s"]
        # One message in flight: round trips per second is the inverse of the mean round trip,
        # up to the loop's bookkeeping between round trips (a few per cent).
        assert run["round_trips_per_s"] * run["rtt_mean_s"] == pytest.approx(1.0, rel=0.25)
        # Two DDS hops cannot take less than two process wake-ups: at least microseconds.
        assert run["rtt_p50_s"] > 1e-6
    # Every ratio of the other benchmarks is against the fastest figure of either executor.
    for key in ("rtt_p50_s", "rtt_p99_s", "rtt_p999_s", "rtt_max_s"):
        assert data[key] == min(run[key] for run in runs.values())
        assert runs[data["fastest"][key]][key] == data[key]
    assert data["round_trips_per_s"] == max(run["round_trips_per_s"] for run in runs.values())

    # A section of an earlier run survives a run that does not redo it, under its own run.
    results["entries"]["elsewhere"] = {
        "name": "elsewhere",
        "title": "Measured elsewhere",
        "status": "skipped",
        "reason": "kept from run 1",
        "wall_s": 0.0,
        "run": 1,
    }
    out.with_suffix(".json").write_text(json.dumps(results))
    assert bench(out).returncode == 0
    merged = json.loads(out.with_suffix(".json").read_text())
    assert merged["entries"]["pingpong"]["run"] == 2 and merged["entries"]["elsewhere"]["run"] == 1
    assert "Skipped: kept from run 1" in out.read_text()
    assert bench(out, "--fresh").returncode == 0
    assert "elsewhere" not in json.loads(out.with_suffix(".json").read_text())["entries"]


def test_duration_precedence_option_then_global_then_quick_then_default(tmp_path):
    def ctx(override=None, quick=False, options=None):
        return harness.BenchContext(
            duration_override_s=override,
            quick=quick,
            seed=1,
            domain_id=1,
            env={},
            work_dir=tmp_path,
            options=options or {},
            name="soak",
        )

    assert ctx().duration(3600.0, quick_s=10.0) == 3600.0
    assert ctx(quick=True).duration(3600.0, quick_s=10.0) == 10.0
    assert ctx(override=60.0, quick=True).duration(3600.0) == 60.0
    assert ctx(override=60.0, options={"soak.duration_s": "600"}).duration(3600.0) == 600.0
    assert ctx(options={"latency.duration_s": "5"}).duration(3600.0) == 3600.0  # not ours
    with pytest.raises(harness.BenchError, match="soak.duration_s"):
        ctx(options={"soak.duration_s": "-1"}).duration(3600.0)
    with pytest.raises(harness.BenchError, match="number of seconds"):
        ctx(options={"soak.duration_s": "long"}).duration(3600.0)


def test_loop_latency_is_answer_arrival_minus_sample_stamp_with_missed_and_gaps_counted():
    import argparse

    import loop_probe

    dt = 5_000_000  # 200 Hz, ns
    t0 = 1_700_000_000 * 10**9
    # Samples k = 0..99 except 50 (the beam skipped it); every 10th sample unanswered; the
    # answer to sample k arrives (k % 4 + 1) ms after its stamp.
    stamps = [t0 + k * dt for k in range(100) if k != 50]
    tips = {s: s + 200_000 for s in stamps}
    answers = {s: s + ((s - t0) // dt % 4 + 1) * 1_000_000 for s in stamps if (s - t0) // dt % 10 != 3}
    args = argparse.Namespace(rate_hz=200.0)
    result = loop_probe._latency_result(tips, answers, 0, stamps[-1], stamps[0], 0.5, args)
    assert result["samples"] == 99
    assert result["missed"] == 10  # k = 3, 13, ..., 93
    assert result["answered"] == 89
    assert result["beam_gaps"] == 1
    assert result["loop_max_s"] == pytest.approx(4e-3)
    assert result["loop_p50_s"] in (pytest.approx(2e-3), pytest.approx(3e-3))
    assert result["tip_delivery_p99_s"] == pytest.approx(0.2e-3)


def test_lockstep_speed_counts_simulated_time_not_received_clock_messages():
    import loop_probe

    # 2 wall seconds, sim time advancing 10 s at 200 Hz, but the probe saw only every 10th /clock.
    clocks = [(k * 10_000_000, k * 50_000_000) for k in range(0, 201)]
    result = loop_probe._lockstep_result(clocks, 2.0, 200.0)
    assert result["realtime_factor"] == pytest.approx(5.0)
    assert result["steps_per_s"] == pytest.approx(1000.0)
    assert result["clock_messages"] == 201
    assert result["clock_backwards"] == 0


def test_bag_stamps_are_read_from_cdr_as_rclpy_writes_it():
    import bench_soak
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    message = Vector3Stamped()
    message.header.stamp.sec = 1_700_000_123
    message.header.stamp.nanosec = 456_789_012
    message.header.frame_id = "tip"
    message.vector.z = 1e-3
    assert bench_soak.header_stamp_ns(serialize_message(message)) == 1_700_000_123_456_789_012
    with pytest.raises(harness.BenchError, match="CDR"):
        bench_soak.header_stamp_ns(b"\x01\x02\x00\x00" + bytes(12))


def test_soak_comparison_covers_only_what_both_subscribers_could_see():
    import bench_soak

    probe = np.arange(10, 100, dtype=np.int64)  # matched later than the recorder
    bag = np.arange(0, 95, dtype=np.int64)  # stopped a little earlier
    c = bench_soak.compare(probe, bag)
    assert (c["probe"], c["bag"], c["missing"], c["extra"], c["duplicates"]) == (85, 85, 0, 0, 0)
    lossy = np.delete(bag, [40, 41])
    duplicated = np.concatenate([lossy, [60]])
    c = bench_soak.compare(probe, duplicated)
    assert (c["missing"], c["duplicates"]) == (2, 1)


def test_the_skeleton_recorder_reads_what_the_recorder_records_in_its_order():
    import skeleton

    from acld_core.contract import TIP_TOPIC
    from acld_identification.recorder_session import CONTRACT_TOPICS

    topics = skeleton.recorded_topics()
    assert sorted(topics) == sorted(CONTRACT_TOPICS) and topics[-1] == TIP_TOPIC


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_the_skeleton_graph_steps_in_lockstep_with_every_input_answered(launch):
    # The floor's graph (bench/skeleton.py): the beam's /clock advances one sample period per
    # step once the speaker and the controller have answered that step, and the probe sees it.
    for role in ("speaker", "controller", "recorder"):
        launch([sys.executable, str(BENCH / "skeleton.py"), role, "--clock", "lockstep"], name=role)
    beam = launch([sys.executable, str(BENCH / "skeleton.py"), "beam", "--clock", "lockstep"], name="beam")
    probe = launch(
        [sys.executable, str(BENCH / "loop_probe.py"), "lockstep", "--duration", "2", "--warmup", "1"],
        name="probe",
    )
    assert probe.wait(timeout_s=120) == 0, launch.logs()[-3000:]
    data = json.loads(probe.output().strip().splitlines()[-1])
    assert data["clock_backwards"] == 0 and data["sim_s"] > 0, data
    beam.stop()
    lines = beam.log_path.read_text().splitlines()
    counts = json.loads(next(line for line in reversed(lines) if line.startswith('{"steps"')))
    # Every step's inputs came (no 1 s timeout), and the probe saw part of those steps.
    assert counts["timeouts"] == 0, counts
    assert counts["steps"] >= round(data["sim_s"] * 200.0), (counts, data)
