"""H-infinity design core: augmented plant, synthesis, automatic W1 selection, reduction."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from controller_plants import modal_plant

from acld_controller.errors import DesignError
from acld_controller.hinf import (
    HinfWeights,
    augment,
    design_hinf,
    lft,
    normalized_plant,
    synthesize,
    w2_inverse_tf,
    weights_from_mapping,
    wplane_plant,
)
from acld_controller.loop import close_loop
from acld_core.linsys import frequency_response
from acld_core.reduction import hinf_norm
from acld_core.sampling import zoh

DT = 0.005


@pytest.fixture(scope="module")
def plant():
    return modal_plant()


@pytest.fixture(scope="module")
def design(plant):
    return design_hinf(plant, HinfWeights())


def _design_problem(plant, weights, target_hz=7.0):
    # The synthesis mechanics on the modal plant without the actuation delay (whose extra state
    # moves SB10AD's gamma iteration to about 4 % above the estimated optimum at w1 = 0.02,
    # beyond the 2 % asked for; the delayed designs are checked in test_controller_design.py).
    Gw = wplane_plant(plant, DT, target_hz, actuation_delay_s=0.0)
    w = HinfWeights(**{**weights.as_dict(), "disturbance_n": weights.disturbance_n or 0.005})
    return normalized_plant(Gw, plant, w), w


def test_closed_loop_norm_is_below_gamma_by_an_independent_sweep(plant):
    """||T_zw||_inf <= gamma (1 + 1e-3), T_zw from frequency responses of P and K alone."""
    G, weights = _design_problem(plant, HinfWeights(w1_gain=0.02))
    syn = synthesize(G, weights, 7.0, 0.02)
    P = augment(G, weights, 7.0, 0.02)
    # Dense log grid over the whole w-plane axis plus fine grids around every closed-loop pole.
    poles = np.linalg.eigvals(
        np.block(
            [
                [P.A, np.zeros((P.A.shape[0], syn.F[0].shape[0]))],
                [np.zeros((syn.F[0].shape[0], P.A.shape[0])), syn.F[0]],
            ]
        )
    )
    omega = [np.logspace(-2, 6, 20000)]
    for pole in poles:
        if pole.imag > 0:
            omega.append(abs(pole.imag) * (1 + np.linspace(-0.2, 0.2, 801)))
    f = np.concatenate(omega) / (2 * math.pi)
    Pf = frequency_response(P.A, P.B, P.C, P.D, f)
    Kf = frequency_response(*syn.F, f)
    nz = P.n_z
    P11, P12, P21, P22 = Pf[:nz, :2], Pf[:nz, 2:], Pf[nz:, :2], Pf[nz:, 2:]
    K = Kf[0, 0]
    gain = K / (1.0 - P22[0, 0] * K)
    T = P11 + np.einsum("ik,jk->ijk", P12[:, 0] * gain, P21[0])
    worst = float(np.max(np.linalg.svd(np.moveaxis(T, 2, 0), compute_uv=False)))
    assert worst <= syn.gamma * (1 + 1e-3)
    # And the level is near the optimum: the requested suboptimality of 2 %, or the ladder's next
    # step (2 % again) where SB10AD finds no controller at the first (it does on some machines'
    # LAPACK: the level is 2 % above an optimum estimated to 0.1 %).
    steps = math.log(syn.gamma / syn.gamma_optimal) / math.log(1.02)
    assert syn.gamma_optimal < syn.gamma and abs(steps - round(steps)) < 1e-9 and round(steps) in (1, 2)
    assert worst >= 0.5 * syn.gamma  # the sweep saw the peak region, not only the flat parts


def test_our_level_is_met_and_no_worse_than_what_python_control_hinfsyn_achieves(plant):
    """python-control's hinfsyn (SB10AD with its own gamma iteration) is the reference; its
    reported gamma is compared with the norm its controller actually reaches (AB13DD)."""
    G, weights = _design_problem(plant, HinfWeights(w1_gain=0.02))
    P = augment(G, weights, 7.0, 0.02)
    K, _, gamma_pc, _ = control.hinfsyn(control.ss(P.A, P.B, P.C, P.D), 1, 1)
    achieved_pc = hinf_norm(*lft(P, (K.A, K.B, K.C, K.D)))
    syn = synthesize(G, weights, 7.0, 0.02)
    assert syn.norm <= syn.gamma * (1 + 1e-3)
    assert syn.norm <= achieved_pc * 1.02
    # Where python-control's level is honest, the two optima agree.
    if achieved_pc <= gamma_pc * (1 + 1e-3):
        assert syn.gamma_optimal == pytest.approx(gamma_pc, rel=0.03)


def test_automatic_w1_selection_reaches_gamma_target(plant, design):
    weights = design.weights
    assert design.gamma <= weights.gamma_target * (1 + 1e-9)
    feasible = [g for g, ok in design.history if ok]
    infeasible = [g for g, ok in design.history if not ok]
    assert feasible and infeasible
    assert weights.w1_gain == max(feasible)
    above = min(g for g in infeasible if g > weights.w1_gain)
    assert above / weights.w1_gain <= 1 + weights.gamma_tolerance + 1e-12


def test_w2_inverse_is_the_documented_band_pass():
    w = HinfWeights(w2_voltage_v=150.0, w2_dc_floor=0.02, w2_hf_floor=0.005)
    num, den = w2_inverse_tf(w, 7.0)

    def mag(f):
        s = 2j * math.pi * f
        return abs(np.polyval(num, s) / np.polyval(den, s))

    assert len(den) - 1 == 3
    assert mag(1e-4) == pytest.approx(150.0 * 0.02, rel=1e-3)
    assert mag(1e6) == pytest.approx(150.0 * 0.005, rel=1e-3)
    assert mag(7.0) == pytest.approx(150.0, rel=0.25)
    assert mag(7.0) > 10 * mag(0.1) and mag(7.0) > 10 * mag(200.0)


def test_reduced_discrete_controller_stabilizes_the_full_order_sampled_plant(plant, design):
    assert design.reduced_order == 2 and design.full_order > design.reduced_order
    loop = close_loop(zoh(plant, DT), design.controller)
    assert loop.stable
    assert design.reduced_stabilizes and math.isfinite(design.gamma_reduced)


def test_weights_file_mapping_rejects_unknown_keys_and_bad_values():
    assert weights_from_mapping({"w1_gain": 0.5}).w1_gain == 0.5
    with pytest.raises(DesignError, match="unknown H-infinity weight keys"):
        weights_from_mapping({"w1gain": 0.5})
    with pytest.raises(DesignError, match="w2_voltage_v must be > 0"):
        HinfWeights(w2_voltage_v=-1.0)
    with pytest.raises(DesignError, match="w2_low_ratio < 1 < w2_high_ratio"):
        HinfWeights(w2_low_ratio=2.0)


def test_discrete_plant_from_identification_designs_like_the_continuous_one(plant, design):
    """A dt = 0.005 plant (an ERA fit) goes through the same w-plane path: same controller as
    the continuous plant's with the same sampling (no added delay: a discrete plant's data
    hold the beam's delay already, so none is added to it by default)."""
    sampled = zoh(plant, DT)
    from_discrete = design_hinf(
        sampled, HinfWeights(disturbance_n=design.weights.disturbance_n, w1_gain=design.weights.w1_gain)
    )
    f = np.array([1.0, 7.0, 20.0])
    a = frequency_response(*from_discrete.controller, f, DT)
    b = frequency_response(*design_hinf(plant, design.weights, actuation_delay_s=0.0).controller, f, DT)
    assert np.allclose(a, b, rtol=1e-3)
