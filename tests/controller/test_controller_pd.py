"""PD rule: the target damping is reached, and the spillover into mode 2 is shown and explained."""

from __future__ import annotations

import pytest
from controller_plants import modal_plant

from acld_controller.design import built_in_plant
from acld_controller.errors import DesignError
from acld_controller.pd import PdOptions, design_pd, options_from_mapping, spillover


def test_rule_places_the_first_mode_at_the_target_damping_without_moving_it():
    plant = modal_plant()
    design = design_pd(plant, PdOptions(damping_factor=3.0))
    shifts = spillover(plant, design.wplane, design.target_hz)
    first = shifts[0]
    assert design.damping_target == pytest.approx(3 * 0.02, rel=1e-9)
    assert first.closed_loop_damping == pytest.approx(design.damping_target, rel=1e-3)
    # Pure damping at first order: the frequency moves by well under the damping change.
    assert abs(first.closed_loop_frequency_hz - first.frequency_hz) < 0.01 * first.frequency_hz


def test_pd_spillover_shows_in_the_second_mode_and_the_first_order_formula_predicts_it():
    """The stiff stack puts mode 2 at 82 Hz, near Nyquist: the ZOH half-sample lag and the
    derivative filter turn the derivative's lead into lag there, so PD tuned for mode 1 takes
    damping out of mode 2 (the paper's Figure 12 observation)."""
    plant = built_in_plant("acld", 20.0, "stiff")
    design = design_pd(plant)
    shifts = spillover(plant, design.wplane, design.target_hz)
    first, second = shifts[0], shifts[1]
    assert first.closed_loop_damping > 2.5 * first.open_loop_damping
    assert second.loses_damping
    # The first-order modal formula dp = R K(p) gives the sign and the size of the loss.
    predicted = second.predicted_damping - second.open_loop_damping
    realized = second.closed_loop_damping - second.open_loop_damping
    assert predicted < 0
    assert predicted == pytest.approx(realized, rel=0.5)


def test_options_validation():
    with pytest.raises(DesignError, match="give both kp and kd"):
        PdOptions(kp=1.0)
    with pytest.raises(DesignError, match="unknown PD option keys"):
        options_from_mapping({"gain": 1})
    with pytest.raises(DesignError, match="damping_target must be in"):
        PdOptions(damping_target=1.5)


def _near_nyquist_plant():
    """Mode 1 at 12 Hz and a mode 2 at 80 Hz whose residue has mode 1's sign: the derivative,
    lagged by the hold, the filter and the 2 ms delay, takes mode 2's damping until it is
    unstable (the stiff stack's case, small)."""
    return modal_plant(((12.0, 0.01, 1e-3, 1e-5), (80.0, 0.02, 1e-5, 1e-6)))


def _stable(plant, K) -> bool:
    from acld_controller.loop import close_loop, sampled_design_plant

    return close_loop(sampled_design_plant(plant), K).stable


def test_the_search_along_the_rule_finds_a_reachable_target_and_refuses_one_beyond_its_reach():
    from acld_controller.design import loop_modes
    from acld_controller.pd import UnreachableDampingError, pd_reach

    plant = _near_nyquist_plant()
    reach = pd_reach(plant)
    # The highest damping is where mode 2 becomes unstable: the stability limit (no margin left).
    assert 0.04 < reach.damping < 0.05 and reach.gain_margin == pytest.approx(1.0, abs=1e-3)
    # Without secant steps the scan and bisection alone find a target just below the limit.
    goal = 0.97 * reach.damping
    found = design_pd(plant, PdOptions(damping_target=goal, secant_steps=0))
    assert _stable(plant, found.controller)
    assert loop_modes(plant, found.controller)[1][0].damping_ratio == pytest.approx(goal, rel=1e-3)
    # Where the secant steps land, the search gives the same PD (both meet the target to 1e-4).
    secant = design_pd(plant, PdOptions(damping_target=0.03))
    searched = design_pd(plant, PdOptions(damping_target=0.03, secant_steps=0))
    assert searched.kp == pytest.approx(secant.kp, rel=1e-3) and searched.kd == pytest.approx(
        secant.kd, rel=1e-3
    )
    # Beyond the reach: refused, with the maximum and the stable PD that reaches it.
    with pytest.raises(UnreachableDampingError, match="out of reach") as refusal:
        design_pd(plant, PdOptions(damping_target=0.06))
    err = refusal.value
    assert err.target == 0.06 and err.reach.damping == pytest.approx(reach.damping, rel=1e-3)
    assert f"{reach.damping:.4f}" in str(err) and "at the stability limit" in str(err)
    assert _stable(plant, err.best.controller)
    first, second = loop_modes(plant, err.best.controller)[1][:2]
    assert first.damping_ratio == pytest.approx(err.reach.damping, rel=1e-3)
    assert 0 < second.damping_ratio < 1e-3  # mode 2 is what limits: almost undamped there
    assert err.as_dict()["reachable_damping"] == err.reach.damping


def test_the_design_command_refuses_an_unreachable_target_in_one_line_with_the_maximum(tmp_path, capsys):
    import json

    from acld_controller.design_cli import main
    from acld_core.formats import write_plant

    plant_file = write_plant(tmp_path / "plant.yaml", _near_nyquist_plant())
    out = tmp_path / "pd.yaml"
    argv = ["--plant", str(plant_file), "--law", "pd", "--damping-target", "0.06", "--out", str(out)]
    assert main([*argv, "--json"]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("design: damping target 0.06 is out of reach")
    result = json.loads(captured.out)
    assert 0.04 < result["reachable_damping"] < 0.05 and result["damping_target"] == 0.06
    assert f"{result['reachable_damping']:.4f}" in lines[0]
    assert not out.exists()
    assert main([*argv[:3], "hinf", "--filter-ratio", "3", "--out", str(out)]) == 2
    assert "use it with --law pd" in capsys.readouterr().err


def test_on_the_stiff_stack_the_hinf_damping_is_beyond_the_rule_and_reached_with_a_lower_filter():
    """The stiff stack's 20 C H-infinity damping (the equal-damping target): with the rule's
    filter at 10 x f1 mode 2 (82 Hz) becomes unstable first, below the target; a filter at
    3 x f1 reaches it with a stable loop."""
    from acld_controller.design import cached_design, loop_modes
    from acld_controller.pd import UnreachableDampingError

    plant = built_in_plant("acld", 20.0, "stiff")
    hinf = cached_design(plant, "hinf", None)[0]
    target = hinf.meta["design"]["closed_loop_modes"][0]["damping_ratio"]
    assert target == pytest.approx(0.0773, abs=5e-4)
    with pytest.raises(UnreachableDampingError) as refusal:
        design_pd(plant, PdOptions(damping_target=target))
    reach = refusal.value.reach
    assert 0.070 < reach.damping < 0.073 and reach.gain_margin < 1.001
    modes = loop_modes(plant, refusal.value.best.controller)[1]
    assert _stable(plant, refusal.value.best.controller) and modes[1].damping_ratio < 1e-3
    lower = design_pd(plant, PdOptions(damping_target=target, filter_ratio=3.0))
    first, second = loop_modes(plant, lower.controller)[1][:2]
    assert _stable(plant, lower.controller) and first.damping_ratio == pytest.approx(target, rel=1e-3)
    assert 0.01 < second.damping_ratio < 0.0196  # mode 2 keeps some damping, less than open loop
