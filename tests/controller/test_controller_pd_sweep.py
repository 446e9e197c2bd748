"""The PD gain sweep (acld_controller.pd_sweep): the paper's measure, the gain margin, the pick."""

from __future__ import annotations

import math

import pytest

from acld_controller.pd import PdOptions, pd_reach
from acld_controller.pd_sweep import (
    MIN_GAIN_MARGIN,
    gain_margin,
    pd_gain_sweep,
    sine_attenuation_db,
)
from acld_plant.beam import beam_model, vibration_modes


@pytest.fixture(scope="module")
def paper_acpcld():
    return beam_model("acpcld", 20.0, "paper")


def test_the_sweep_picks_the_pd_that_attenuates_the_first_mode_most(paper_acpcld):
    """On the paper stack's AC/PCLD beam at 20 C a PD of the rule adds first-mode damping and
    little else, so its sine attenuation at the first mode is the damping gained,
    20 log10(zeta1 / zeta1 open loop) within 1 dB (the derivative filter at 3 x f1 also
    shifts the mode a little); every PD here keeps more than the margin, and the most
    damping wins."""
    open_zeta = vibration_modes(paper_acpcld)[0].damping_ratio
    sweep = pd_gain_sweep(paper_acpcld, (6.0, 3.0), PdOptions(filter_ratio=3.0))
    rows = sweep.rows
    assert [r.factor for r in rows] == [3.0, 6.0]  # in increasing order, whatever given
    for row in rows:
        assert row.rated and row.gain_margin is not None and row.gain_margin >= MIN_GAIN_MARGIN
        assert row.zeta1 == pytest.approx(row.factor * open_zeta, rel=0.05)
        assert row.attenuation_db == pytest.approx(20 * math.log10(row.zeta1 / open_zeta), abs=1.0)
    margins = [r.gain_margin for r in rows]
    assert margins == sorted(margins, reverse=True)  # more gain, less margin
    assert sweep.best == 1 and sweep.design is not None and sweep.design.pd is not None
    assert sweep.design.pd.options.filter_ratio == 3.0
    assert sweep.as_dict()["best_factor"] == 6.0
    # The measure itself: the law that does nothing attenuates nothing.
    zero = ([[0.0]], [[0.0]], [[0.0]], [[0.0]])
    assert sine_attenuation_db(paper_acpcld, zero, 6.6) == pytest.approx(0.0, abs=1e-9)


def test_the_gain_margin_is_the_rules_own_stability_limit():
    """Two computations of one quantity: the rule's ray scan (pd_reach: the stability limit
    over the shift of the highest-damping PD) and the bisection on the law's gain agree."""
    beam = beam_model("acpcld", 20.0, "stiff")
    reach = pd_reach(beam, PdOptions(filter_ratio=10.0))
    assert 1.0 < reach.gain_margin < 1.01  # the stiff beam's best PD sits at its limit
    from acld_controller.pd import pd_wplane
    from acld_core.sampling import tustin

    target_hz = vibration_modes(beam)[0].frequency_hz
    tau = 1.0 / (10.0 * 2 * math.pi * target_hz)
    # Half the reach's gains: the loop may double them (and a bit) before it goes unstable.
    law = tustin(*pd_wplane(0.5 * reach.kp, 0.5 * reach.kd, tau), 0.005, target_hz)
    assert gain_margin(beam, law) == pytest.approx(2.0 * reach.gain_margin, rel=2e-3)


def test_a_pd_below_the_margin_is_not_rated_and_ends_the_sweep():
    """On the stiff stack's AC/PCLD beam with the rule's default filter (10 x f1), the 82 Hz
    mode limits the gains: x6 keeps less than the margin (or is refused), so it is not the
    best and the larger factors are not designed."""
    beam = beam_model("acpcld", 20.0, "stiff")
    sweep = pd_gain_sweep(beam, (2.0, 6.0, 8.0))
    two, six, eight = sweep.rows
    assert two.rated and two.gain_margin is not None and two.gain_margin >= MIN_GAIN_MARGIN
    assert not six.rated
    assert six.error is not None or (six.gain_margin is not None and six.gain_margin < MIN_GAIN_MARGIN)
    assert not eight.rated and eight.error is not None and eight.error.startswith("not designed:")
    assert sweep.best == 0
