"""DYAD-606 complex modulus (facts of the design contract) and its GHM / ADF realizations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_core.linsys import frequency_response
from acld_plant import viscoelastic as ve
from acld_plant.beam import build_structure, realize
from acld_plant.errors import ViscoelasticError
from acld_plant.stack import load_stack

BAND = np.logspace(0.0, math.log10(200.0), 120)


def peak_of_loss_factor(temperature_c):
    freq = np.logspace(-1, 4, 4000)
    eta = ve.loss_factor(freq, temperature_c, check_range=False)
    k = int(np.argmax(eta))
    return freq[k], eta[k]


@pytest.mark.parametrize(("temperature_c", "frequency_hz"), [(21.0, 10.0), (38.0, 100.0), (54.0, 1000.0)])
def test_loss_peak_is_one_where_the_maker_curves_put_it(temperature_c, frequency_hz):
    f_peak, eta_peak = peak_of_loss_factor(temperature_c)
    assert eta_peak == pytest.approx(1.0, abs=0.01)
    # The three points, read from the maker's curves, are not exactly on one Arrhenius line
    # (the reference is pinned at 21 C): allow 0.1 decade, i.e. 1.7 C at 16.7 C per decade.
    assert abs(math.log10(f_peak / frequency_hz)) < 0.1


def test_shift_law_is_arrhenius_with_the_stated_activation_energy():
    material = ve.DYAD_606
    assert 105e3 <= material.activation_energy_j_mol <= 117e3
    # The loss peak moves from 21 C at 10 Hz to 54 C at 1000 Hz: about 16.5 C per decade.
    t_of = {}
    for f in (10.0, 1000.0):
        temps = np.linspace(0, 80, 8001)
        shifted = [math.log10(f * ve.shift_factor(t, material)) for t in temps]
        t_of[f] = temps[np.argmin(np.abs(np.array(shifted) - math.log10(10.0)))]
    assert t_of[1000.0] - t_of[10.0] == pytest.approx(33.0, abs=1.5)
    # Time-temperature superposition: G(f, T) = G(f a_T(T) / a_T(T2), T2).
    a20, a50 = ve.shift_factor(20.0, material), ve.shift_factor(50.0, material)
    np.testing.assert_allclose(
        ve.complex_shear_modulus(BAND, 20.0), ve.complex_shear_modulus(BAND * a20 / a50, 50.0), rtol=1e-12
    )


def test_modulus_matches_table_2_and_the_rubbery_and_glassy_limits():
    assert abs(complex(ve.complex_shear_modulus(10.0, 20.0))) == pytest.approx(20e6, rel=1e-6)
    g_r = 0.83e6 / 3
    assert abs(complex(ve.complex_shear_modulus(1e-9, 60.0))) == pytest.approx(g_r, rel=0.01)
    assert abs(complex(ve.complex_shear_modulus(1e12, 10.0))) == pytest.approx(
        ve.DYAD_606.glassy_shear_modulus_pa, rel=0.02
    )


def test_core_softens_and_loses_less_at_50_c_near_the_first_mode():
    g20, g50 = ve.complex_shear_modulus(7.0, 20.0), ve.complex_shear_modulus(7.0, 50.0)
    assert abs(g50) < abs(g20) / 5
    assert ve.loss_factor(7.0, 50.0) < ve.loss_factor(7.0, 20.0) - 0.1
    # Storage modulus rises with frequency and falls with temperature everywhere in the range.
    for temperature in (10.0, 30.0, 60.0):
        assert np.all(np.diff(ve.complex_shear_modulus(BAND, temperature).real) > 0)
    grid = np.array([ve.complex_shear_modulus(BAND, t).real for t in (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)])
    assert np.all(np.diff(grid, axis=0) < 0)


@pytest.mark.parametrize("temperature_c", [20.0, 50.0])
@pytest.mark.parametrize(
    ("kind", "fitter", "rel_tol", "eta_tol"),
    [("ghm", ve.fit_ghm, 0.02, 0.03), ("adf", ve.fit_adf, 0.01, 0.015)],
)
def test_series_fit_reproduces_the_complex_modulus_over_1_to_200_hz(
    temperature_c, kind, fitter, rel_tol, eta_tol
):
    fit = fitter(temperature_c)
    assert fit.kind == kind
    assert fit.static_modulus_pa == ve.DYAD_606.rubbery_shear_modulus_pa
    assert min(fit.alphas) >= 0
    target = ve.complex_shear_modulus(BAND, temperature_c)
    fitted = fit.modulus_at(BAND)
    assert np.max(np.abs(fitted - target) / np.abs(target)) < rel_tol
    assert np.max(np.abs(fitted.imag / fitted.real - target.imag / target.real)) < eta_tol
    assert fit.max_relative_error < rel_tol


@pytest.mark.parametrize("temperature_c", [20.0, 50.0])
@pytest.mark.parametrize("kind", ["ghm", "adf"])
def test_time_domain_realization_reproduces_the_fitted_modulus(temperature_c, kind):
    """The internal-variable state space equals the FE model with G(s) of the fit, exactly,
    and the FE model with the material's own G*(f) within the fit error."""
    stack = load_stack("paper")
    structure = build_structure(stack, "acld", 5)
    fit = ve.fit_ghm(temperature_c) if kind == "ghm" else ve.fit_adf(temperature_c)
    A, B, C, _ = realize(structure, fit)
    realized = frequency_response(A, B, C, np.zeros((1, 2)), BAND)[0]  # (inputs, F)
    fe = structure.fe
    loads = np.column_stack([structure.speaker, fe.actuator])
    for name, modulus in (
        ("fit", fit.modulus_at(BAND)),
        ("material", ve.complex_shear_modulus(BAND, temperature_c)),
    ):
        direct = np.empty((2, BAND.size), dtype=complex)
        for k, f in enumerate(BAND):
            w = 2 * math.pi * f
            dynamic = (
                -(w**2) * fe.mass + 1j * w * structure.damping + fe.stiffness + modulus[k] * fe.core_unit
            )
            direct[:, k] = fe.tip_output() @ np.linalg.solve(dynamic, loads)
        error = np.max(np.abs(realized - direct) / np.abs(direct), axis=1)
        if name == "fit":
            assert np.all(error < 1e-7), error
        else:
            # A modulus error of ~1 % moves a 2 %-damped resonance by a few percent in the FRF.
            assert np.all(error < 0.05), error


def test_bad_requests_are_refused_with_the_value_in_the_message():
    with pytest.raises(ViscoelasticError, match="75"):
        ve.complex_shear_modulus(10.0, 75.0)
    with pytest.raises(ViscoelasticError, match="frequency_hz"):
        ve.complex_shear_modulus(-1.0, 20.0)
    with pytest.raises(ViscoelasticError, match="band_hz"):
        ve.fit_adf(20.0, band_hz=(200.0, 1.0))
    with pytest.raises(ViscoelasticError, match="damping_ratio"):
        ve.fit_ghm(20.0, damping_ratio=0.0)
    with pytest.raises(ValueError, match="fractional_order"):
        ve.FractionalZener("x", 1e5, 1e8, 1.5, 1e-3, 20.0, 1e5)
