"""One rule for a discrete mode: every identification site counts real poles and pairs by
:func:`acld_core.linsys.is_real_pole` with the z-plane scale (``modal.is_real``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import block_diag

from acld_core.linsys import SAMPLED_REAL_FLOOR, SAMPLED_REAL_FRACTION, is_mode_pole, is_real_pole
from acld_identification import era, modal, subspace, uncertainty
from acld_identification.errors import IdentificationError

DT = 0.005
ROWS = 12


def rotation(radius: float, angle_or_imag: float, *, imag: bool = False) -> np.ndarray:
    """Real 2 x 2 block with eigenvalues ``a +- j b`` (``b`` given, or from radius and angle)."""
    if imag:
        a, b = radius, angle_or_imag
    else:
        a, b = radius * np.cos(angle_or_imag), radius * np.sin(angle_or_imag)
    return np.array([[a, -b], [b, a]])


def threshold_plant():
    """A discrete model with a lightly damped mode, a pair just above the real rule's threshold
    (a mode), a pair just below it (two real poles), a positive and a negative real pole."""
    tol = SAMPLED_REAL_FRACTION * SAMPLED_REAL_FLOOR  # |z| < 1: the floor sets the scale
    A = block_diag(
        rotation(0.995, 2 * np.pi * 20.0 * DT),
        rotation(0.8, 2.0 * tol, imag=True),
        rotation(0.7, 0.5 * tol, imag=True),
        [[0.5]],
        [[-0.3]],
    )
    rng = np.random.default_rng(7)
    B = rng.normal(size=(A.shape[0], 2))
    C = rng.normal(size=(1, A.shape[0]))
    return A, B, C


def test_modal_is_real_is_the_linsys_rule_at_the_z_plane_scale():
    A, _, _ = threshold_plant()
    lam = np.linalg.eigvals(A)
    expected = is_real_pole(lam, SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR)
    assert modal.is_real(lam).tolist() == expected.tolist()
    assert [modal.is_real(v) for v in lam] == expected.tolist()
    upper = is_mode_pole(lam, SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR)
    assert modal.is_mode(lam).tolist() == upper.tolist()
    # Two modes, four real poles (the pair below the threshold counts as two).
    assert int(np.sum(modal.is_mode(lam))) == 2
    assert int(np.sum(modal.is_real(lam))) == 4
    unique, _, _, _ = modal.unique_poles(A)
    assert sorted(modal.widths(unique).tolist()) == [1, 1, 1, 1, 2, 2]


def test_every_grading_site_finds_the_same_two_modes():
    A, B, C = threshold_plant()
    observability = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(ROWS)])
    controllability = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(ROWS)])
    lam = np.linalg.eigvals(A)
    upper = np.sort(lam[is_mode_pole(lam, SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR)].imag)

    modes, real_poles = era._grade(A, B, C, observability, controllability, DT, ROWS, ROWS)
    assert np.sort([m.eigenvalue.imag for m in modes]).tolist() == pytest.approx(upper.tolist(), rel=1e-9)
    assert real_poles.tolist() == pytest.approx([-0.3, 0.5, 0.7, 0.7], abs=1e-12)

    graded = subspace.grade(A, B, C, observability, DT)
    assert [m.eigenvalue for m in graded] == [m.eigenvalue for m in modes]

    assert len(uncertainty.poles(A, DT)) == 2
    frequencies = sorted(p.frequency_hz for p in uncertainty.poles(A, DT))
    assert frequencies == pytest.approx(sorted(m.frequency_hz for m in modes), rel=1e-12)

    # Modal truncation keeps both modes and the positive real poles, drops the negative one.
    D = np.zeros((1, 2))
    result = era.EraResult(A, B, C, D, DT, A.shape[0], np.ones(1), modes, real_poles, ROWS, ROWS)
    kept = era.remove_modes(result, drop_spurious=False)
    kept_lam = np.linalg.eigvals(kept.A)
    assert kept.order == 7
    assert int(np.sum(modal.is_mode(kept_lam))) == 2
    kept_real = np.sort(kept_lam[modal.is_real(kept_lam)].real)
    assert kept_real.tolist() == pytest.approx([0.5, 0.7, 0.7], abs=1e-12)
    # The negative real pole is the one the continuous map refuses, by the same rule.
    with pytest.raises(IdentificationError, match="-0.3"):
        era.to_continuous(A, B, C, D, DT)
    era.to_continuous(kept.A, kept.B, kept.C, kept.D, DT)


def test_synthetic_truth_is_sampled_by_the_foundation_zero_order_hold():
    from scipy.signal import cont2discrete

    from acld_core.contract import PLANT_INPUTS, SAMPLE_PERIOD_S
    from acld_identification import synthetic

    mode = synthetic.TruthMode(frequency_hz=31.0, damping_ratio=0.015, snr=5.0)
    Ad, Bd, Cd = synthetic._mode_blocks(mode, SAMPLE_PERIOD_S)
    w = 2 * np.pi * mode.frequency_hz
    A = np.array([[0.0, 1.0], [-w * w, -2 * mode.damping_ratio * w]])
    B, C = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    Ad_ref, Bd_ref, Cd_ref, _, _ = cont2discrete((A, B, C, np.zeros((1, 1))), SAMPLE_PERIOD_S)
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(Cd, Cd_ref)
    # Its discrete poles are exp(s dt) of the true mode, and a case defaults to the contract.
    s = complex(-mode.damping_ratio * w, w * np.sqrt(1 - mode.damping_ratio**2))
    assert np.sort_complex(np.linalg.eigvals(Ad))[1] == pytest.approx(np.exp(s * SAMPLE_PERIOD_S), abs=1e-14)
    case = synthetic.Case("defaults", 1, (mode,))
    assert case.dt == SAMPLE_PERIOD_S and case.inputs == PLANT_INPUTS
