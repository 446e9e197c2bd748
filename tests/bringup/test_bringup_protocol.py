"""The twin-model computations of the protocol: the twin's loop modes, eq 18 and the
stability-constrained PD, against what the controller package computes for the same loops."""

from __future__ import annotations

import numpy as np
import pytest

from acld_bringup import protocol
from acld_controller.design import built_in_plant, cached_design, design_controller, structural_modes
from acld_controller.loop import close_loop


@pytest.fixture(scope="module")
def pd_design():
    return design_controller(built_in_plant("acld", 20.0, "paper"), "pd")


def test_twin_loop_modes_are_the_design_summary_of_the_same_loop(pd_design):
    open_loop = protocol.twin_loop_modes("paper", "acld", 20.0, None)
    modes = structural_modes(built_in_plant("acld", 20.0, "paper"))
    assert open_loop == [
        (modes[0].frequency_hz, modes[0].damping_ratio),
        (modes[1].frequency_hz, modes[1].damping_ratio),
    ]
    closed = protocol.twin_loop_modes("paper", "acld", 20.0, pd_design.controller.matrices)
    predicted = pd_design.summary["closed_loop_modes"]
    for (f, zeta), expected in zip(closed, predicted[:2], strict=True):
        assert f == pytest.approx(expected["frequency_hz"]) and zeta == pytest.approx(
            expected["damping_ratio"]
        )


def test_scaled_law_scales_every_gain():
    A, B, C, D = np.eye(2) * 0.5, np.ones((2, 1)), np.ones((1, 2)), np.ones((1, 1))
    scaled = protocol.scaled_law((A, B, C, D), 0.25)
    assert np.array_equal(scaled[0], A) and np.array_equal(scaled[1], B)
    assert np.allclose(scaled[2], 0.25 * C) and np.allclose(scaled[3], 0.25 * D)


def test_a_pd_that_is_unstable_somewhere_is_scaled_until_stable_everywhere(pd_design):
    temperatures = (20.0, 60.0)  # the design point and the hottest
    # The PD rule's law with its gains raised 400-fold destabilizes the beam.
    K = protocol.scaled_law(pd_design.controller.matrices, 400.0)
    found = protocol.stability_constrained_pd("paper", "acld", K, 0.1, temperatures)
    assert found["bounded"] and found["unstable_at"] and 0 < found["scale"] < 1
    for temperature in temperatures:
        plant = protocol._sampled("acld", temperature, "paper")  # the plant the law meets
        assert close_loop(plant, protocol.scaled_law(K, found["scale"])).stable
    # The PD rule itself is stable at both temperatures: the constraint does not bind.
    free = protocol.stability_constrained_pd(
        "paper", "acld", pd_design.controller.matrices, 0.1, temperatures
    )
    assert not free["bounded"] and free["scale"] == 1.0
    assert free["damping_20c"] == pytest.approx(pd_design.summary["closed_loop_modes"][0]["damping_ratio"])


def test_eq18_margins_follow_the_controller_packages_assessment(pd_design):
    from acld_controller.robustness import assess

    rows = protocol.robustness_rows("paper", "acld", {"pd": pd_design.controller.matrices}, (50.0,))
    ((temperature, margin, stable),) = rows["pd"]
    reference = assess(
        built_in_plant("acld", 20.0, "paper"),
        built_in_plant("acld", 50.0, "paper"),
        pd_design.controller.matrices,
    )
    assert temperature == 50.0 and stable == reference["stable"]
    # The protocol's coarser grid can only miss a narrow minimum: never a lower margin.
    assert reference["margin"] <= margin * 1.0001 and margin == pytest.approx(reference["margin"], rel=0.15)


def test_without_an_equal_damping_pd_the_constraint_starts_from_the_highest_reachable_pd():
    """Stiff stack, ACLD: no stable PD of the rule reaches the H-infinity damping (0.0773), so
    the stability-constrained PD is scaled from the highest-damping stable one at 20 C."""
    assert protocol.reachable_pd("paper", "acld", 0.05) is None  # reachable: pd_eq exists
    best = protocol.reachable_pd("stiff", "acld", 0.0773)
    assert best is not None and 0.070 < best["reach"]["damping"] < 0.0773
    plant = protocol._sampled("acld", 20.0, "stiff")
    assert close_loop(plant, best["controller"]).stable
    found = protocol.stability_constrained_pd("stiff", "acld", best["controller"], 0.0773, (20.0, 60.0))
    assert found["damping_20c"] <= best["reach"]["damping"] * 1.001
    for temperature in (20.0, 60.0):
        beam = protocol._sampled("acld", temperature, "stiff")
        assert close_loop(beam, protocol.scaled_law(best["controller"], found["scale"])).stable


# --------------------------------------------------------------------------------------------
# The disturbance amplitudes: no loop saturates by design


def _simulate(stack, treatment, K, force, noise, limit_v):
    """The sampled beam (ZOH with the actuation delay) with the law K, ``v = clip(K (y + n))``:
    the voltage, shape (samples,)."""
    from acld_controller import loop
    from acld_core.contract import CONTROL_VOLTAGE, SPEAKER_FORCE

    plant = loop.sampled_design_plant(built_in_plant(treatment, 20.0, stack))
    i_d, i_v = plant.inputs.index(SPEAKER_FORCE.name), plant.inputs.index(CONTROL_VOLTAGE.name)
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    Ak, Bk, Ck, Dk = (np.asarray(m, dtype=float) for m in K)
    assert abs(D[0, i_v]) < 1e-15  # no feedthrough of the voltage: the loop is explicit
    x, xk = np.zeros(A.shape[0]), np.zeros(Ak.shape[0])
    out = np.empty(force.size)
    for k in range(force.size):
        y = float(C[0] @ x + D[0, i_d] * force[k]) + noise[k]
        v = float(np.clip(Ck[0] @ xk + Dk[0, 0] * y, -limit_v, limit_v))
        xk = Ak @ xk + Bk[:, 0] * y
        x = A @ x + B[:, i_d] * force[k] + B[:, i_v] * v
        out[k] = v
    return out


@pytest.fixture(scope="module")
def acpcld_hinf(tmp_path_factory):
    """The node's default design (shipped with the package: no synthesis here)."""
    plant = built_in_plant("acpcld", 20.0, "paper")
    return cached_design(plant, "hinf", cache_dir=tmp_path_factory.mktemp("designs"))[0].matrices


def test_the_loops_poles_near_each_mode_carry_their_shares_of_the_response(acpcld_hinf):
    """Open loop: one pole per mode, the structural mode, all of the response. The AC/PCLD
    H-infinity loop splits mode 1 into two poles that share the response (neither alone is
    "the" closed-loop mode)."""
    open_loop = protocol.loop_pole_shares("paper", "acpcld", 20.0, None)
    modes = structural_modes(built_in_plant("acpcld", 20.0, "paper"))
    for poles, mode in zip(open_loop, modes[:2], strict=True):
        assert poles[0]["share"] == pytest.approx(1.0, abs=0.01)
        assert poles[0]["frequency_hz"] == pytest.approx(mode.frequency_hz, rel=1e-3)
        assert poles[0]["damping_ratio"] == pytest.approx(mode.damping_ratio, rel=1e-2)
    split = protocol.loop_pole_shares("paper", "acpcld", 20.0, acpcld_hinf)
    first = split[0]
    assert sum(p["share"] for p in first) == pytest.approx(1.0, abs=0.02)
    assert len(first) >= 2 and all(p["share"] > 0.3 for p in first[:2])
    assert {round(p["frequency_hz"]) for p in first[:2]} == {6, 7}


def test_the_chosen_amplitudes_keep_every_loop_under_the_voltage_budget_without_clipping(acpcld_hinf):
    """The saturation tolerance: the amplitudes chosen from the model keep the simulated loop's
    voltage RMS at the budget's fraction of the 200 V limit and its clipped fraction under the
    tolerance, where the nominal 8 mN white force and 20 um laser noise through a PD with the
    derivative filter at 10 x f1 go well over the budget."""
    from acld_controller.pd import PdOptions
    from acld_plant.waveforms import SignalGenerator, SpeakerSignal

    plant = built_in_plant("acpcld", 20.0, "paper")
    hinf = acpcld_hinf
    pd10 = design_controller(plant, "pd", pd_options=PdOptions(damping_factor=4.0)).controller.matrices
    pd3 = design_controller(
        plant, "pd", pd_options=PdOptions(damping_factor=4.0, filter_ratio=protocol.PD_FILTER_RATIO)
    ).controller.matrices
    band = (2.0, 90.0)
    gains = {
        law: protocol.voltage_gains("paper", "acpcld", 20.0, K, 6.9, band)
        for law, K in (("hinf", hinf), ("pd", pd3))
    }
    wide = protocol.voltage_gains("paper", "acpcld", 20.0, pd10, 6.9, band)
    noise_m, limit = 2e-5, 200.0
    # the filter rule: the laser noise alone puts out far less through the 3 x f1 filter
    assert gains["pd"].noise_v_per_m < 0.6 * wide.noise_v_per_m
    assert protocol.predicted_rms_v(wide, 0.008, 0.004, noise_m)["white"] > 0.25 * limit
    chosen = protocol.choose_amplitudes(gains, noise_m, limit, 0.008, 0.004)
    assert chosen.binding["white"] in gains and chosen.white_n < 0.008
    samples = 6000
    taps_spec = SpeakerSignal(kind="white", amplitude_n=chosen.white_n, white_low_hz=2.0, white_high_hz=90.0)
    force = SignalGenerator(taps_spec).samples(0, samples)
    noise = np.random.default_rng(3).normal(0.0, noise_m, samples)
    for law, K in (("hinf", hinf), ("pd", pd3)):
        v = _simulate("paper", "acpcld", K, force, noise, limit)[1000:]
        rms = float(np.sqrt(np.mean(v**2)))
        predicted = chosen.predicted_v[law]["white"]
        assert rms == pytest.approx(predicted, rel=0.15), law
        assert rms <= 1.15 * protocol.VOLTAGE_BUDGET_FRACTION * limit
        clipped = int(np.count_nonzero(np.abs(v) >= 0.999 * limit))
        assert protocol.clipped_fraction_ok(clipped, v.size), (law, clipped)
    # the same loops at 4 x the chosen force clip beyond the tolerance: the check can fail
    v = _simulate("paper", "acpcld", pd3, 4 * force, noise, limit)[1000:]
    assert not protocol.clipped_fraction_ok(int(np.count_nonzero(np.abs(v) >= 0.999 * limit)), v.size)


def test_amplitudes_are_set_by_the_loudest_loop_capped_and_a_noise_bound_loop_is_named():
    gains = {
        "a": protocol.VoltageGains(white_v_per_n=1000.0, sine_v_per_n=5000.0, noise_v_per_m=0.0),
        "b": protocol.VoltageGains(white_v_per_n=2000.0, sine_v_per_n=1000.0, noise_v_per_m=1e6),
        "noisy": protocol.VoltageGains(white_v_per_n=10.0, sine_v_per_n=10.0, noise_v_per_m=1e7),
    }
    chosen = protocol.choose_amplitudes(gains, 2e-5, 200.0, 0.008, 0.004, fraction=0.25)
    assert chosen.noise_limited == ["noisy"]
    # b: sqrt(50^2 - 20^2) / 2000 for the white force; a: 50 / 5000 for the sine
    assert chosen.white_n == pytest.approx(np.sqrt(50.0**2 - 20.0**2) / 2000.0)
    assert chosen.sine_n == pytest.approx(0.01) and chosen.binding == {"white": "b", "sine": "a"}
    assert chosen.predicted_v["b"]["white"] == pytest.approx(50.0)
    quiet = {"a": protocol.VoltageGains(1.0, 1.0, 1.0)}
    capped = protocol.choose_amplitudes(quiet, 2e-5, 200.0, 0.008, 0.004)
    assert capped.white_n == pytest.approx(protocol.MAX_AMPLITUDE_FACTOR * 0.008)
    assert capped.binding == {"white": "", "sine": ""}
    assert protocol.clipped_fraction_ok(0, 100) and not protocol.clipped_fraction_ok(1, 100)
    assert not protocol.clipped_fraction_ok(0, 0)


def test_the_spillover_window_is_the_shortest_whose_predicted_half_width_clears_the_gate():
    # A synthetic prediction with a known change and a half-width that falls as 1 / sqrt(length).
    def predictor(changes):
        return lambda law, seconds: {
            "change_db": changes[law],
            "half_width_db": 0.6 * (20.0 / seconds) ** 0.5,
        }

    # +2 dB: distance 1 dB from the gate, half of it 0.5 dB: 0.6 sqrt(20 / L) <= 0.5 from L = 28.8 s.
    chosen = protocol.spillover_white_length(
        predictor({"pd_eq": 2.0, "hinf": -1.0}), ("pd_eq", "hinf"), 20.0, 1.0
    )
    assert chosen["white_s"] == 30.0 and chosen["factor"] == 1.5 and not chosen["capped"]
    assert chosen["binding"] == "pd_eq"
    assert chosen["predictions"]["hinf"]["seconds"] == 20.0  # decided at the plan's length
    # +1.05 dB: 0.025 dB of room needs 11 520 s; the longest window (4 x) is reported as capped.
    capped = protocol.spillover_white_length(predictor({"pd_eq": 1.05}), ("pd_eq",), 20.0, 1.0)
    assert capped["capped"] and capped["white_s"] == 80.0
    # Far from the gate: the plan's length.
    assert protocol.spillover_white_length(predictor({"pd_eq": 6.0}), ("pd_eq",), 20.0, 1.0)["factor"] == 1.0
    with pytest.raises(ValueError):
        protocol.spillover_white_length(predictor({"pd_eq": 2.0}), ("pd_eq",), 20.0, 1.0, fraction=0.0)


def test_the_predicted_mode2_change_of_a_zero_law_is_zero_and_of_a_pd_is_positive(pd_design):
    """A law of zero gain is the open loop: no change, no scatter (the same force, the same
    noise); the paper stack's PD, whose derivative lifts mode 2, is predicted louder there,
    with the scatter of the report's 8 paired segments."""
    zero = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))
    none = protocol.mode2_change_prediction(
        "paper", "acld", 20.0, zero, (2.0, 90.0), 0.008, 20e-6, 10.0, seeds=1
    )
    assert none["change_db"] == pytest.approx(0.0, abs=1e-9)
    assert none["half_width_db"] < 1e-6
    pd = protocol.mode2_change_prediction(
        "paper", "acld", 20.0, pd_design.controller.matrices, (2.0, 90.0), 0.008, 20e-6, 10.0, seeds=2
    )
    assert pd["change_db"] > 0 and 0 < pd["half_width_db"] < 3.0
