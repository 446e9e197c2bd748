"""The model order: converged across the stabilization diagram, chosen by the held-out fit of the
refined model, the spread over the converged orders folded into each mode's interval."""

from __future__ import annotations

import numpy as np
import pytest

from acld_identification import era, stabilization
from acld_identification.identify import identify
from acld_identification.preprocessing import Signals

DT = 0.005


def _mode(f, z):
    return era.grade_mode(np.exp((-z + 1j * np.sqrt(1 - z * z)) * 2 * np.pi * f * DT), DT, 1.0, 1.0, [[1.0]])


def test_the_order_is_the_lowest_at_which_every_mode_has_converged():
    # Mode 2 appears at order 4 with its damping 9 % high (the states spent on it and the
    # dynamics near it together), then sits at 0.0195 from order 6 on.
    diagram = [(2, [_mode(12.05, 0.0108)])]
    diagram.append((4, [_mode(12.05, 0.0108), _mode(81.63, 0.0213)]))
    for order in range(6, 26, 2):
        diagram.append((order, [_mode(12.05, 0.0108), _mode(81.89 + 0.01 * (order % 4), 0.0195)]))
    chains = stabilization.stable_modes(diagram, DT)
    assert [round(c.frequency_hz) for c in chains] == [12, 82]
    assert chains[1].orders[0] == 4  # the unconverged pole still belongs to the chain
    assert stabilization.select_order(diagram, chains) == 6
    assert stabilization.converged_orders(diagram, chains) == list(range(6, 26, 2))
    spread = stabilization.order_spread(chains, 81.7, range(6, 26, 2))
    assert spread[0] == pytest.approx([81.89, 81.91])
    assert spread[1] == pytest.approx([0.0195, 0.0195])
    assert stabilization.order_spread(chains, 40.0, range(6, 26, 2)) is None


def _twin_session(stack: str, seed: int, seconds: float):
    """An identification session of the twin (ACLD, 20 C) as the experiment runs it: the
    speaker's band-limited white force (0.008 N) and a white voltage (40 V) with the 2 ms
    actuation delay, laser noise 20 um; and the twin's modes 1 and 2."""
    from acld_controller.design import structural_modes
    from acld_controller.loop import sampled_design_plant
    from acld_plant.beam import beam_model
    from acld_plant.waveforms import SpeakerSignal, white_noise_taps

    beam = beam_model("acld", 20.0, stack)
    plant = sampled_design_plant(beam, DT, 0.002)
    rng = np.random.default_rng(seed)
    n, warm = round(seconds / DT), 2000
    taps = white_noise_taps(SpeakerSignal(kind="white", white_low_hz=2.0, white_high_hz=90.0))
    force = 0.008 * np.convolve(rng.normal(size=n + warm + taps.size), taps)[taps.size : taps.size + n + warm]
    u = np.vstack([force, 40.0 * rng.normal(size=n + warm)])
    idx = [plant.inputs.index("speaker_force"), plant.inputs.index("control_voltage")]
    y = era.simulate(plant.A, plant.B[:, idx], plant.C[[0]], plant.D[[0]][:, idx], u)[:, warm:]
    y = y + 20e-6 * rng.normal(size=y.shape)
    u = u[:, warm:]
    signals = Signals(
        DT,
        ("speaker_force", "control_voltage"),
        ("tip_displacement",),
        [u - u.mean(axis=1, keepdims=True)],
        [y - y.mean()],
        0,
        [0],
        [],
    )
    return signals, [(m.frequency_hz, m.damping_ratio) for m in structural_modes(beam)[:2]]


@pytest.mark.parametrize(
    ("stack", "seeds", "seconds"),
    [("stiff", range(6), 12.0), ("paper", range(2), 24.0)],
)
def test_twin_sessions_of_both_stacks_give_modes_1_and_2_within_5_percent_inside_their_intervals(
    stack, seeds, seconds
):
    """At the stiff stack's lowest converged order (6) the refined 82 Hz damping came out 8 to
    10 % high with the truth outside its interval; the order the refined held-out fit picks
    among the converged ones, and the order spread in the interval, put it within 5 % with
    the truth inside."""
    covered: dict[tuple[int, str], int] = {}
    for seed in seeds:
        signals, truth = _twin_session(stack, 500 + seed, seconds)
        result = identify(signals, validation_fraction=0.2, max_order=24, method="auto")
        for k, (f, z) in enumerate(truth):
            i = int(np.argmin([abs(m.frequency_hz - f) for m in result.model.modes]))
            mode, ci = result.model.modes[i], result.intervals[i]
            assert mode.frequency_hz == pytest.approx(f, rel=0.05), (stack, seed)
            assert mode.damping_ratio == pytest.approx(z, rel=0.05), (stack, seed, mode.damping_ratio, z)
            covered[(k, "f")] = covered.get((k, "f"), 0) + int(ci[0][0] <= f <= ci[0][1])
            covered[(k, "zeta")] = covered.get((k, "zeta"), 0) + int(ci[1][0] <= z <= ci[1][1])
    # The paper stack's nominal 95 % intervals hold the truth in both sessions. The stiff
    # stack's still under-cover (4 to 6 of 6 here: a bias of 0.03-0.1 % against intervals of
    # +-0.05 %); before the order choice its 82 Hz damping interval held the truth in none.
    least = len(seeds) if stack == "paper" else len(seeds) - 2
    assert all(count >= least for count in covered.values()), covered


@pytest.mark.ros
@pytest.mark.slow
def test_a_biased_refinement_of_a_graph_session_is_refused_and_the_first_estimate_stands(tmp_path):
    """The experiment's identification session of the stiff ACLD beam with the experiment's
    seeds, through the graph and the era command as a user runs them. Refined by output error
    on the model of its two structural modes, the 82 Hz damping came out 7.4 % high (0.02101,
    the truth 0.019568 outside its interval), while every converged order's subspace estimate
    was within 1 %: the refinement left the first estimate's interval over the converged
    orders, so it is refused, and the first estimate is within 1 % with the truth inside."""
    import json
    import subprocess

    import yaml

    from acld_plant.beam import beam_model, vibration_modes

    params = {
        "acld_beam": {"ros__parameters": {"seed": 1, "sensor_noise_m": 2.0e-5, "actuation_delay_s": 0.002}},
        "acld_speaker": {
            "ros__parameters": {"amplitude_n": 0.008, "seed": 11, "white_high_hz": 90.0, "signal": "white"}
        },
        "acld_excitation": {"ros__parameters": {"seed": 21}},
    }
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(params))
    bag = tmp_path / "ident"
    graph = [
        "ros2", "run", "acld_bringup", "graph", "--treatment", "acld", "--temperature", "20",
        "--stack", "stiff", "--signal", "white", "--duration", "24", "--clock", "lockstep",
        "--bag", str(bag), "--controller", "none", "--excitation", "40", "--params-file", str(params_file),
    ]  # fmt: skip
    run = subprocess.run(graph, capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    era_run = subprocess.run(
        ["ros2", "run", "acld_identification", "era", str(bag), "--json"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert era_run.returncode == 0, era_run.stderr[-2000:]
    result = json.loads(era_run.stdout)
    refinement = result["order_selection"]["refinement"]
    assert not refinement["applied"] and "outside the first estimate's interval" in refinement["refused"]
    truth = vibration_modes(beam_model("acld", 20.0, "stiff"))[:2]
    for mode in truth:
        found = min(result["modes"], key=lambda m: abs(m["frequency_hz"] - mode.frequency_hz))
        assert found["frequency_hz"] == pytest.approx(mode.frequency_hz, rel=0.005)
        assert found["damping_ratio"] == pytest.approx(mode.damping_ratio, rel=0.01)
        low, high = found["damping_ratio_ci"]
        assert low <= mode.damping_ratio <= high, (found, mode)
