"""One rule for a mode in the controller: a pole pair whose imaginary part is below the rule's
threshold (a real pole that rounding or a dissipation coordinate made complex) is no mode of the
PD rule, of its spillover list or of the loop modes a design reports."""

from __future__ import annotations

import math

import numpy as np
import pytest
from controller_plants import modal_plant
from scipy.linalg import block_diag

from acld_controller import design, pd
from acld_core import linsys
from acld_core.contract import SAMPLE_PERIOD_S
from acld_core.linsys import OSCILLATORY_IMAG_FRACTION, PlantModel

#: A near-real pair at the first mode's magnitude, its imaginary part this fraction of |s|.
NEAR_REAL = 0.1 * OSCILLATORY_IMAG_FRACTION


def plant_with_a_near_real_pair(speaker_gain: float = 50.0) -> PlantModel:
    """The modal test plant plus a pair ``-w +- j NEAR_REAL w`` at the first mode's w (7 Hz),
    driven by the speaker only (the voltage law cannot move it) and seen at the tip."""
    base = modal_plant()
    w = 2 * math.pi * 7.0
    block = np.array([[-w, -NEAR_REAL * w], [NEAR_REAL * w, -w]])
    A = block_diag(base.A, block)
    B = np.vstack([base.B, [[speaker_gain * w, 0.0], [0.0, 0.0]]])
    C = np.hstack([base.C, [[1.0, 0.0]]])
    return PlantModel(A, B, C, base.D, meta=base.meta)


def test_the_controller_sites_use_the_linsys_rule():
    assert pd.is_mode_pole is linsys.is_mode_pole
    assert design.is_mode_pole is linsys.is_mode_pole


def test_a_near_real_pair_is_no_mode_of_the_pd_rule_or_its_spillover():
    plant = plant_with_a_near_real_pair()
    assert [round(m.frequency_hz, 6) for m in plant.modes()] == [7.0, 47.0, 130.0]
    residues = pd.modal_residues(plant.A, plant.B[:, [1]], plant.C)
    assert (np.abs(residues.poles) / (2 * math.pi)).tolist() == pytest.approx([7.0, 47.0, 130.0], rel=1e-9)
    law = pd.design_pd(plant)
    shifts = pd.spillover(plant, law.wplane, law.target_hz)
    # The plant's modes below the 100 Hz Nyquist frequency, each once, and nothing else.
    assert [round(s.frequency_hz, 6) for s in shifts] == [7.0, 47.0]


def test_a_near_real_closed_loop_pair_is_not_reported_as_the_closed_loop_mode():
    plant = plant_with_a_near_real_pair()
    law = pd.design_pd(plant)
    open_modes, closed = design.loop_modes(plant, law.controller, SAMPLE_PERIOD_S)
    assert [round(m.frequency_hz, 6) for m in open_modes] == [7.0, 47.0, 130.0]
    # The pair's peak (speaker gain 50) is far above the first mode's: by imag > 0 alone it
    # would be reported, with a damping ratio of 1; by the rule the mode is.
    assert closed[0] is not None
    assert closed[0].damping_ratio < 0.5
    # The same law on the plant without the pair reports the same closed-loop first mode.
    _, closed_plain = design.loop_modes(modal_plant(), law.controller, SAMPLE_PERIOD_S)
    assert closed[0].frequency_hz == pytest.approx(closed_plain[0].frequency_hz, rel=1e-6)
    assert closed[0].damping_ratio == pytest.approx(closed_plain[0].damping_ratio, rel=1e-6)
