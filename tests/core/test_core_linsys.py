"""The foundation's linear-systems module: the one rule for a mode, norms and reductions
through the SLICOT wrapper, against closed-form results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_core import slicot
from acld_core.errors import LinearSystemError
from acld_core.linsys import (
    PlantModel,
    balanced_truncation,
    hinf_norm,
    modal_properties,
    modes_from_poles,
    zoh,
)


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
