"""The twin-model computations of the protocol: the twin's loop modes, eq 18 and the
stability-constrained PD, against what the controller package computes for the same loops."""

from __future__ import annotations

import numpy as np
import pytest

from acld_bringup import protocol
from acld_controller.design import built_in_plant, design_controller, structural_modes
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
