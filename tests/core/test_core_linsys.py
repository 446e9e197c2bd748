"""The foundation's linear-systems module: the one rule for a mode, norms and reductions
through the SLICOT wrapper, against closed-form results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_core import slicot
from acld_core.errors import LinearSystemError
from acld_core.linsys import (
    OSCILLATORY_IMAG_FRACTION,
    SAMPLED_REAL_FLOOR,
    SAMPLED_REAL_FRACTION,
    PlantModel,
    is_mode_pole,
    is_real_pole,
    modal_properties,
    modes_from_poles,
)
from acld_core.reduction import balanced_truncation, hinf_norm
from acld_core.sampling import zoh, zoh_delayed, zoh_matrices


def oscillator(frequency_hz: float, damping: float) -> tuple[np.ndarray, ...]:
    """x'' + 2 zeta w x' + w^2 x = w^2 u: unit static gain."""
    w = 2 * math.pi * frequency_hz
    A = np.array([[0.0, 1.0], [-(w**2), -2 * damping * w]])
    return A, np.array([[0.0], [w**2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))


def test_a_mode_is_an_upper_half_plane_pole_pair_listed_once_in_ascending_frequency():
    w1, w2 = 2 * math.pi * 7.0, 2 * math.pi * 47.0
    poles = [
        complex(-0.02 * w2, w2 * math.sqrt(1 - 0.02**2)),
        complex(-0.02 * w2, -w2 * math.sqrt(1 - 0.02**2)),
        complex(-0.01 * w1, w1 * math.sqrt(1 - 0.01**2)),
        complex(-0.01 * w1, -w1 * math.sqrt(1 - 0.01**2)),
        -300.0,  # a real (dissipation) pole
        complex(-50.0, 50.0 * 1e-10),  # a repeated real pole split by rounding
        complex(-1e-5, 1e-4),  # slower than 1 mHz
        complex(np.nan, 1.0),
    ]
    modes = modes_from_poles(np.array(poles))
    assert [round(mode.frequency_hz, 9) for mode in modes] == [7.0, 47.0]
    assert modes[0].damping_ratio == pytest.approx(0.01, rel=1e-12)
    assert modes[1].damping_ratio == pytest.approx(0.02, rel=1e-12)


def test_the_mode_rule_puts_a_pair_just_below_its_threshold_among_the_real_poles():
    # s-plane scale: relative to |s|, no floor.
    magnitude = 2 * math.pi * 30.0
    below = magnitude * complex(-1.0, 0.5 * OSCILLATORY_IMAG_FRACTION)
    above = magnitude * complex(-1.0, 2.0 * OSCILLATORY_IMAG_FRACTION)
    poles = np.array([below, below.conjugate(), above, above.conjugate(), -magnitude, 0.0])
    assert is_real_pole(poles).tolist() == [True, True, False, False, True, True]
    assert is_mode_pole(poles).tolist() == [False, False, True, False, False, False]
    # The rule is the one modes_from_poles counts by: only the pair above it is a mode.
    (mode,) = modes_from_poles(poles)
    assert mode.frequency_hz == pytest.approx(30.0, rel=1e-12)
    # A scalar is judged as the same element of an array, and answers a plain bool.
    for pole in poles:
        assert is_real_pole(pole) is bool(is_real_pole(np.array([pole]))[0])
        assert is_mode_pole(complex(pole)) is bool(is_mode_pole(np.array([pole]))[0])


def test_the_z_plane_scale_of_the_mode_rule_is_relative_to_at_least_one():
    fraction, floor = SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR
    # Inside the unit circle the threshold is the fraction itself (the floor of 1) ...
    inside = [complex(0.01, 0.5e-12), complex(0.01, 2e-12), complex(0.9, -0.5e-12)]
    assert is_real_pole(inside, fraction, floor).tolist() == [True, False, True]
    assert is_mode_pole(inside, fraction, floor).tolist() == [False, True, False]
    # ... outside it, relative to |z|.
    outside = [complex(-4.0, 3e-12), complex(-4.0, 5e-12)]
    assert is_real_pole(outside, fraction, floor).tolist() == [True, False]
    # A fraction of 0 leaves only an exactly zero imaginary part real.
    assert is_real_pole([0.5, complex(0.5, 1e-300)], 0.0).tolist() == [True, False]


def test_one_matrix_exponential_makes_every_zero_order_hold():
    A, B, C, D = oscillator(12.0, 0.03)
    plant = PlantModel(A, B, C, D, inputs=("u",), outputs=("y",))
    Ad, Bd = zoh_matrices(A, B, 0.005)
    sampled = zoh(plant, 0.005)
    assert np.array_equal(sampled.A, Ad) and np.array_equal(sampled.B, Bd)
    # Against the closed form of the held oscillator: expm(A dt) and A^-1 (expm(A dt) - I) B.
    eigenvalues, vectors = np.linalg.eig(A)
    phi = (vectors * np.exp(eigenvalues * 0.005)) @ np.linalg.inv(vectors)
    np.testing.assert_allclose(Ad, phi.real, rtol=1e-12, atol=1e-12 * np.abs(phi).max())
    np.testing.assert_allclose(Bd, np.linalg.solve(A, (phi.real - np.eye(2)) @ B), rtol=1e-10)
    # A delay of one whole period is one sample of delay, from the same exponential.
    delayed = zoh_delayed(plant, 0.005, 0.005)
    np.testing.assert_array_equal(delayed.A[:2, :2], Ad)
    np.testing.assert_array_equal(delayed.A[:2, 2:], Bd)
    # A zero step holds nothing; a negative one is refused with its value.
    Ad0, Bd0 = zoh_matrices(A, B, 0.0)
    assert np.array_equal(Ad0, np.eye(2)) and not Bd0.any()
    with pytest.raises(LinearSystemError, match="-0.001"):
        zoh_matrices(A, B, -0.001)


def test_sampled_modes_are_the_continuous_ones_below_nyquist():
    A, B, C, D = oscillator(12.0, 0.03)
    sampled = zoh(PlantModel(A, B, C, D, inputs=("u",), outputs=("y",)), 0.005)
    (mode,) = modal_properties(sampled.A, sampled.dt)
    assert mode.frequency_hz == pytest.approx(12.0, rel=1e-9)
    assert mode.damping_ratio == pytest.approx(0.03, rel=1e-9)


@pytest.mark.parametrize("damping", [0.01, 0.1, 0.3])
def test_the_hinf_norm_of_an_oscillator_is_its_resonant_peak(damping):
    peak = 1.0 / (2 * damping * math.sqrt(1 - damping**2))
    assert hinf_norm(*oscillator(7.0, damping), tol=1e-10) == pytest.approx(peak, rel=1e-8)


def test_the_hinf_norm_of_an_unstable_system_is_infinite():
    A, B, C, D = oscillator(7.0, -0.01)
    assert hinf_norm(A, B, C, D) == math.inf


def test_the_peak_gain_record_names_where_the_peak_is():
    damping, frequency_hz = 0.05, 7.0
    A, B, C, D = oscillator(frequency_hz, damping)
    result = slicot.peak_gain(A, B, C, D, discrete=False, tol=1e-10)
    expected_rad = 2 * math.pi * frequency_hz * math.sqrt(1 - 2 * damping**2)
    assert result.frequency_rad == pytest.approx(expected_rad, rel=1e-6)


def test_balanced_truncation_keeps_the_dominant_mode_and_reports_hankel_values():
    A1, B1, C1, _ = oscillator(7.0, 0.01)
    A2, B2, C2, _ = oscillator(90.0, 0.2)
    A = np.block([[A1, np.zeros((2, 2))], [np.zeros((2, 2)), A2]])
    B = np.vstack([B1, 1e-3 * B2])
    C = np.hstack([C1, C2])
    (Ar, _Br, _Cr, _Dr), hsv = balanced_truncation(A, B, C, np.zeros((1, 1)), order=2)
    assert Ar.shape == (2, 2)
    assert np.all(np.diff(hsv) <= 0) and hsv.size == 4
    (mode,) = modal_properties(Ar)
    assert mode.frequency_hz == pytest.approx(7.0, rel=1e-3)


def test_a_bad_tolerance_is_refused_with_its_value():
    with pytest.raises(LinearSystemError, match="tol"):
        slicot.peak_gain(*oscillator(7.0, 0.01), discrete=False, tol=0.0)
