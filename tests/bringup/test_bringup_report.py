"""The report generator on bags this test writes itself, whose truth is known: every figure, tables
holding the bags' numbers, and verdicts that follow the truth (a spillover that is there is
reported, one that is not is not, too little data is inconclusive)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message
from scipy.signal import cont2discrete, lfilter

import acld_bag as bag
from acld_bringup import experiment_plan, experiment_sessions, graph_plan, report, report_twin
from acld_bringup import metrics as mx
from acld_core.contract import MANIFEST_FORMAT
from acld_core.formats import write_manifest

#: Each report identifies every white session with its jackknife intervals: on a shared, busy
#: 2-core machine the module's fixture alone can take longer than the default per-test timeout.
pytestmark = pytest.mark.timeout(1800)

DT = 0.005
#: The synthetic beam's modes are the twin's (paper stack, ACLD, 20 C): the bands are centred there.
F1, F2 = report_twin.twin_mode_frequencies("paper", "acld", 20.0)
#: First- and second-mode damping of the synthetic loops: every law damps mode 1 (PD at the
#: H-infinity damping as much as H-infinity), the PD takes damping away from mode 2 (spillover).
SPILLOVER = {"off": (0.02, 0.05), "pd_eq": (0.08, 0.012), "hinf": (0.08, 0.05), "pd": (0.06, 0.02)}
#: The same loops without spillover: the PD leaves mode 2 as it is.
NO_SPILLOVER = {**SPILLOVER, "pd_eq": (0.08, 0.05)}
#: Laser noise of the synthetic bags, m per sample (the laser's 20 um).
NOISE_M = 2e-5
VECTOR = "geometry_msgs/msg/Vector3Stamped"


def mode_filter(frequency_hz: float, damping: float, gain: float):
    """Discrete (ZOH) numerator/denominator of gain * w^2 / (s^2 + 2 zeta w s + w^2)."""
    w = 2 * math.pi * frequency_hz
    num, den, _ = cont2discrete(([gain * w * w], [1.0, 2 * damping * w, w * w]), DT)
    return np.ravel(num), np.ravel(den)


def synthetic_response(force: np.ndarray, law: str, rng, damping=SPILLOVER) -> tuple[np.ndarray, np.ndarray]:
    """Tip (m) of a two-mode beam with the law's damping, and a voltage (V) proportional to its rate."""
    z1, z2 = damping["hinf" if law == "pd_effort" else law]
    tip = lfilter(*mode_filter(F1, z1, 0.3), force) + lfilter(*mode_filter(F2, z2, 0.02), force)
    tip = tip + NOISE_M * rng.standard_normal(tip.size)
    voltage = (
        np.zeros_like(tip) if law == "off" else (5e3 if "pd" in law else 8e3) * np.gradient(tip, DT) * 0.01
    )
    return tip, voltage


def _vector(stamp_ns: int, x: float = 0.0, z: float = 0.0) -> bytes:
    msg = Vector3Stamped()
    msg.header.stamp.sec = stamp_ns // 1_000_000_000
    msg.header.stamp.nanosec = stamp_ns % 1_000_000_000
    msg.vector.x = float(x)
    msg.vector.z = float(z)
    return serialize_message(msg)


def write_session(
    results, name, kind, treatment, law, signal, duration_s, seed=1, swaps=(), damping=SPILLOVER
):
    """A bag and a parameter file as the graph leaves them; returns the arrays written."""
    n = round(duration_s / DT)
    rng = np.random.default_rng(seed)
    t = np.arange(1, n + 1) * DT
    if signal == "white":
        force = 0.01 * rng.standard_normal(n)
    elif signal == "sine":
        force = 0.01 * np.sin(2 * math.pi * F1 * t)
    else:  # impulse
        force = np.zeros(n)
        force[0] = 0.1
    if swaps:
        tip = np.zeros(n)
        voltage = np.zeros(n)
        edges = [(0.0, law), *swaps]
        for i, (start, segment_law) in enumerate(edges):
            stop = edges[i + 1][0] if i + 1 < len(edges) else math.inf
            seg_tip, seg_v = synthetic_response(force, segment_law, rng, damping)
            inside = (t > start) & (t <= stop)
            tip[inside], voltage[inside] = seg_tip[inside], seg_v[inside]
    else:
        tip, voltage = synthetic_response(force, law, rng, damping)
    if treatment == "acpcld":
        voltage = 2.0 * voltage
    path = results / "bags" / name
    with bag.BagWriter(path) as writer:
        for topic in ("/acld/tip_displacement", "/acld/control_voltage", "/acld/speaker"):
            writer.add_topic(topic, VECTOR, [bag.qos_profile(depth=10)])
        for k in range(n):
            stamp = (k + 1) * 5_000_000
            writer.write("/acld/tip_displacement", _vector(stamp, z=tip[k]), 10 * stamp, stamp)
            writer.write("/acld/speaker", _vector(stamp, z=force[k]), 10 * stamp + 1, stamp)
            writer.write("/acld/control_voltage", _vector(stamp, x=voltage[k]), 10 * stamp + 2, stamp)
    options = graph_plan.SessionOptions(
        bag=path,
        treatment=treatment,
        temperature_c=20.0,
        law=experiment_plan.NODE_LAW[law],
        signal=signal,
        duration_s=duration_s,
        overrides={
            "acld_speaker": {"frequency_hz": F1},
            "acld_beam": {"voltage_limit_v": 200.0, "sensor_noise_m": NOISE_M},
        },
    )
    graph_plan.write_params_file(graph_plan.params_path_for(path), graph_plan.session_parameters(options))
    entry = {
        "name": name, "kind": kind, "stack": "paper", "treatment": treatment, "temperature_c": 20.0,
        "law": law, "signal": signal, "duration_s": duration_s, "swaps": [list(s) for s in swaps],
        "bag": f"bags/{name}", "status": 0, "wall_s": 1.0,
    }  # fmt: skip
    return entry, {"tip": tip, "voltage": voltage}


def write_results(results, damping=SPILLOVER, white_s=40.0, sine_s=8.0, special=True):
    """Bags and a manifest of the closed-loop matrix at 20 C (ACLD, and AC/PCLD's sine), the
    effort sessions and a swap; the report written from them; (path, arrays)."""
    sessions, arrays = [], {}
    for treatment in ("acld", "acpcld"):
        for signal, duration in (("sine", sine_s), ("white", white_s)):
            for law in ("off", "pd_eq", "hinf", "pd"):
                if treatment == "acpcld" and signal == "white":
                    continue
                name = mx.session_name_for("paper", treatment, 20.0, law, signal)
                entry, data = write_session(
                    results, name, "closed_loop", treatment, law, signal, duration, damping=damping
                )
                sessions.append(entry)
                arrays[name] = data
    if special:
        for treatment in ("acld", "acpcld"):
            for law in ("hinf", "pd_effort"):
                name = mx.session_name_for("paper", treatment, 20.0, law, "impulse", "effort")
                entry, data = write_session(results, name, "effort", treatment, law, "impulse", 4.0)
                sessions.append(entry)
                arrays[name] = data
        name = mx.session_name_for("paper", "acld", 20.0, "swap", "white", "swap")
        entry, data = write_session(
            results, name, "swap", "acld", "off", "white", 24.0, swaps=((8.0, "pd"), (16.0, "hinf"))
        )
        sessions.append(entry)
        arrays[name] = data
    manifest = {
        "format": MANIFEST_FORMAT,
        "wall_s": 12.5,
        "jobs": 2,
        "plan": {
            "treatments": ["acld", "acpcld"], "temperatures_c": [20.0], "stacks": ["paper"],
            "laws": ["off", "pd_eq", "hinf", "pd"], "signals": ["sine", "white"], "durations_s": {},
        },
        "designs": {},
        "identified": {},
        "sessions": sessions,
    }  # fmt: skip
    write_manifest(results, manifest)
    return report.write_report(results, jobs=1), arrays


def verdicts(path) -> dict[str, str]:
    """{claim: verdict} of the paper stack from a report."""
    rows = [line for line in path.read_text().splitlines() if line.startswith("| ") and "| paper |" in line]
    return {line.split("|")[1].strip(): line.split("|")[-2].strip() for line in rows}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    results = tmp_path_factory.mktemp("results")
    path, arrays = write_results(results)
    return results, path, arrays


def test_every_figure_the_sessions_allow_is_written(written):
    results, path, _ = written
    figures = {p.name for p in (results / "figures").glob("*.png")}
    for expected in (
        "fig06-core-modulus.png",
        "fig07-model-tf-paper.png",
        "fig14-acld-20C-paper.png",
        "fig18-control-effort.png",
        "swap-session.png",
    ):
        assert expected in figures, sorted(figures)
        assert (results / "figures" / expected).stat().st_size > 10_000
    text = path.read_text()
    for name in figures:
        assert f"figures/{name}" in text
    assert (results / "report.html").read_text().count("<img") == len(figures)


def test_results_table_holds_the_numbers_of_the_bags(written):
    results, path, arrays = written
    text = path.read_text()
    rows = {
        line.split("|")[1].strip(): line
        for line in text.splitlines()
        if line.startswith("| paper-") or line.startswith("| effort-") or line.startswith("| swap-")
    }
    for name, data in arrays.items():
        tip_rms_mm = 1e3 * np.sqrt(np.mean(data["tip"] ** 2))
        v_peak = np.max(np.abs(data["voltage"]))
        assert f"| {tip_rms_mm:.3f} |" in rows[name], (name, rows[name])
        assert f"| {v_peak:.3g} |" in rows[name]
    stored = {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}
    assert set(stored) == set(arrays)


def test_identified_damping_and_attenuation_follow_the_loops_in_the_bags(written):
    results, _, _ = written
    stored = {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}
    for law, (zeta1, zeta2) in SPILLOVER.items():
        m = stored[mx.session_name_for("paper", "acld", 20.0, law, "white")]
        assert m["first_mode_hz"]["value"] == pytest.approx(F1, rel=0.03)
        # Both modes identified, each interval holding the truth the bag was built with (to 1 %:
        # the identification's own bias on the sampled mode).
        for key, truth in (("first_mode_damping", zeta1), ("second_mode_damping", zeta2)):
            assert 0.99 * m[key]["low"] < truth < 1.01 * m[key]["high"], (law, key, m[key])
        assert m["spectrum_averages"] >= 16
    for signal in ("sine", "white"):
        for law in ("pd_eq", "hinf"):
            m = stored[mx.session_name_for("paper", "acld", 20.0, law, signal)]
            # Steady-state amplitude at resonance scales as 1/zeta: 20 log10(zeta_cl / zeta_ol);
            # the band power of a white-driven mode as 1/zeta: 10 log10.
            expected = (20 if signal == "sine" else 10) * math.log10(SPILLOVER[law][0] / SPILLOVER["off"][0])
            tolerance = 2.0 if signal == "sine" else 3.0
            assert m["attenuation_db"]["value"] == pytest.approx(expected, abs=tolerance), (signal, law)
    pd = stored[mx.session_name_for("paper", "acld", 20.0, "pd_eq", "white")]
    assert pd["mode2_change_db"]["low"] > 3.0  # mode 2 damping 0.05 -> 0.012: louder, decided


def test_claims_table_states_the_verdicts_of_these_bags(written):
    _, path, _ = written
    by_claim = verdicts(path)
    assert (
        by_claim["Damping of the first mode more than doubled at 20 C by both controllers (ACLD)"] == "agrees"
    )
    assert by_claim["PD amplifies the second mode (spillover), H-infinity does not"] == "agrees"
    # The synthetic AC/PCLD loops need twice the voltage: ratio 0.5 (noise-free, exact).
    assert by_claim[
        "ACLD needs about half the control effort of AC/PCLD (same impulse into the controller)"
    ] == ("agrees")
    # Figure 15: the synthetic H-infinity and PD loops damp mode 1 alike: H-infinity does not beat it.
    assert by_claim["Figure 15: AC/PCLD at 20 C, H-infinity attenuates the first mode more than PD"] == (
        "does not agree"
    )
    # This run's plan holds 20 C only: the 50 C claim is listed apart, with the option that runs it.
    hot = "AC/PCLD at 50 C: PD (tuned at 20 C) worse than open loop while H-infinity keeps attenuating"
    assert hot not in by_claim
    apart = path.read_text().split("## Claims outside this run's plan")[1].split("\n## ")[0]
    assert f"| {hot} | `--temperatures 20,50` |" in apart
    # Every row prints its gate; no bare "n/a" or "not measured".
    text = path.read_text()
    assert "n/a" not in text and "not measured" not in text
    for line in text.splitlines():
        if line.startswith("| ") and "| paper |" in line:
            assert len(line.split("|")[4].strip()) > 10, line  # the gate column


def test_a_spillover_that_is_not_there_is_not_reported(tmp_path):
    path, _ = write_results(tmp_path, NO_SPILLOVER, special=False)
    assert verdicts(path)["PD amplifies the second mode (spillover), H-infinity does not"] == "does not agree"


def test_too_little_data_is_inconclusive(tmp_path):
    path, _ = write_results(tmp_path, SPILLOVER, white_s=4.0, sine_s=4.0, special=False)
    by_claim = verdicts(path)
    damping = by_claim["Damping of the first mode more than doubled at 20 C by both controllers (ACLD)"]
    assert damping.startswith("inconclusive: ") and "fewer than the 1000" in damping
    assert by_claim["PD amplifies the second mode (spillover), H-infinity does not"].startswith(
        "inconclusive: "
    )


def test_swap_segments_show_each_law(written):
    results, _, _ = written
    stored = {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}
    swap = stored[mx.session_name_for("paper", "acld", 20.0, "swap", "white", "swap")]
    segments = [s for s in swap["segments"] if "law" in s]
    assert [s["law"] for s in segments] == ["off", "pd", "hinf"]
    assert (
        segments[0]["tip_rms_m"] > segments[1]["tip_rms_m"]
        and segments[0]["tip_rms_m"] > segments[2]["tip_rms_m"]
    )
    assert segments[0]["voltage_rms_v"] == 0.0 and segments[2]["voltage_rms_v"] > 0.0


def _bag_from(path, first_tip: int, first_voltage: int, first_speaker: int, n: int = 40, hole: int = 0):
    """A lockstep bag of ``n`` steps whose recorder caught the tip, voltage and speaker topics
    from the given sample numbers on (1 is the session's first step) and lost tip sample
    ``hole``."""
    with bag.BagWriter(path) as writer:
        for topic in ("/acld/tip_displacement", "/acld/control_voltage", "/acld/speaker"):
            writer.add_topic(topic, VECTOR, [bag.qos_profile(depth=10)])
        for k in range(1, n + 1):
            stamp = k * 5_000_000
            if k >= first_tip and k != hole:
                writer.write("/acld/tip_displacement", _vector(stamp, z=1e-6 * k), 10 * stamp, stamp)
            if k >= first_speaker:
                writer.write("/acld/speaker", _vector(stamp, z=0.01), 10 * stamp + 1, stamp)
            if k >= first_voltage:
                writer.write("/acld/control_voltage", _vector(stamp, x=1.0), 10 * stamp + 2, stamp)
    return path


def test_a_run_is_kept_only_when_the_recorder_has_every_step_of_the_session(tmp_path):
    duration_s = 0.15  # 30 steps; the bags go on to 40 (the graph stopping)
    gap = experiment_sessions.recording_gap
    assert gap(_bag_from(tmp_path / "whole", 1, 1, 1), duration_s) is None
    assert (
        gap(_bag_from(tmp_path / "tip_late", 3, 3, 3), duration_s)
        == "2 of 30 laser samples missing (first: step 1)"
    )
    assert gap(_bag_from(tmp_path / "hole", 1, 1, 1, hole=17), duration_s) == (
        "1 of 30 laser samples missing (first: step 17)"
    )
    assert gap(_bag_from(tmp_path / "hole_after", 1, 1, 1, hole=35), duration_s) is None
    # The beam's samples whole, but the controller's (or the speaker's) matched late:
    assert gap(_bag_from(tmp_path / "voltage_late", 1, 12, 1), duration_s) == (
        "11 voltage samples missing (first: step 1)"
    )
    assert gap(_bag_from(tmp_path / "speaker_late", 1, 1, 12), duration_s) == (
        "11 speaker samples missing (first: step 1)"
    )
    # An input the session does not have at all (open loop without a controller) is no reason.
    assert gap(_bag_from(tmp_path / "no_voltage", 1, 10**6, 1), duration_s) is None
    assert gap(_bag_from(tmp_path / "short", 1, 1, 1, n=20), duration_s) == (
        "10 of 30 laser samples missing (first: step 21)"
    )
    assert gap(tmp_path / "missing", duration_s).startswith("unreadable")
