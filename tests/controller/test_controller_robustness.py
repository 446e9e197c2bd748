"""Robustness to the core's temperature (eq 18 and the real loop), and the control effort ratio.

The designs are made at 20 C with the default weights and cached for the session; the beam at
10 to 60 C is the built-in model at that temperature.
"""

from __future__ import annotations

import numpy as np
import pytest
from controller_plants import modal_plant

from acld_controller.design import built_in_plant, cached_design, loop_modes
from acld_controller.loop import close_loop
from acld_controller.robustness import TEMPERATURES_C, assess, eq18_bound, matched_effort, voltage_response
from acld_core.sampling import zoh

DT = 0.005


def test_eq18_additive_and_multiplicative_forms_are_the_same_test():
    plant = modal_plant()
    f = np.linspace(1.0, 90.0, 500)
    G = voltage_response(plant, f)
    K = -3e3 * np.ones_like(G) + 1j * 1e2 * f
    bounds = eq18_bound(G, K)
    # |Delta_a| < 1/|F S|  <=>  |Delta_m| |G| < 1/|F S|: the bounds differ by |G| exactly.
    assert np.allclose(bounds["additive"], bounds["multiplicative"] * np.abs(G), rtol=1e-12)


def test_small_gain_guarantee_is_sufficient_not_necessary():
    """Where eq 18 guarantees stability, the loop is stable; the converse need not hold."""
    plant = modal_plant()
    K = (np.array([[0.6]]), np.array([[1.0]]), np.array([[-2.0e3]]), np.array([[3.0e3]]))
    for scale in (0.9, 1.1, 1.5, 3.0):
        beam = type(plant)(plant.A, plant.B * np.array([1.0, scale]), plant.C, plant.D)
        result = assess(plant, beam, K)
        # For a pure gain change Delta_m = scale - 1 at every frequency.
        assert np.allclose(result["uncertainty"], abs(scale - 1), rtol=1e-9)
        if result["guaranteed"]:
            assert result["stable"]


@pytest.fixture(scope="module")
def designs(design_cache):
    out = {}
    for stack in ("paper", "stiff"):
        for treatment in ("acld", "acpcld"):
            plant = built_in_plant(treatment, 20.0, stack)
            for law in ("hinf", "pd"):
                out[stack, treatment, law] = cached_design(plant, law, None, DT, design_cache)[0].matrices
    return out


@pytest.mark.slow
@pytest.mark.parametrize("stack", ["paper", "stiff"])
@pytest.mark.parametrize("treatment", ["acld", "acpcld"])
def test_hinf_designed_at_20c_is_stable_from_10_to_60c(designs, treatment, stack):
    K = designs[stack, treatment, "hinf"]
    for temperature in TEMPERATURES_C:
        beam = built_in_plant(treatment, temperature, stack)
        assert close_loop(zoh(beam, DT), K).stable, f"{treatment}/{stack} unstable at {temperature} C"


@pytest.mark.slow
def test_at_50c_on_acpcld_hinf_keeps_at_least_the_open_loop_damping(designs):
    """The paper's Figure 17 (H-infinity half). The PD half (worse than open loop) is reported
    in docs/control.md with what the model shows; it is not asserted."""
    beam = built_in_plant("acpcld", 50.0, "paper")
    open_modes, closed = loop_modes(beam, designs["paper", "acpcld", "hinf"])
    assert closed[0].damping_ratio >= open_modes[0].damping_ratio


@pytest.mark.slow
def test_acld_needs_less_control_effort_than_acpcld_for_the_same_damping():
    # Without the actuation delay: with the default 2 ms the AC/PCLD design does not reach the
    # ACLD's first-mode damping within the search's 8 designs (0.093 against 0.112,
    # docs/control.md), so there is no equal-damping pair to compare.
    comparison = matched_effort("paper", 20.0, actuation_delay_s=0.0)
    assert comparison.damping_acpcld == pytest.approx(comparison.damping_acld, rel=0.05)
    assert comparison.peak_ratio < 1.0
