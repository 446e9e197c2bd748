"""The modal basis (B/D least squares in blocks) and the output-error refinement of the modes:
exact derivatives, exact recovery from noise-free data, refusal where it does not apply."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from acld_identification import era, modal, refine, subspace, synthetic

CASE = synthetic.Case(
    "three",
    seed=11,
    modes=(
        synthetic.TruthMode(4.0, 0.02, 6.0),
        synthetic.TruthMode(4.3, 0.01, 4.0),
        synthetic.TruthMode(31.0, 0.005, 8.0),
    ),
    seconds=30.0,
)


def _noise_free(case):
    u, _ = synthetic.simulate_case(case)
    A, B, C, D, _ = synthetic.modal_system(case)
    return A, B, C, D, u, era.simulate(A, B, C, D, u)


def test_gram_in_blocks_equals_the_explicit_regressors():
    A, _, _, _, u, y = _noise_free(CASE)
    lam, _, _, _ = modal.unique_poles(A)
    W = modal.regressors(lam, u[:, :3000])
    G, h, yy = modal.gram(lam, u[:, :3000], y[:, :3000], block=700)
    assert np.allclose(G, W.T @ W, rtol=1e-10, atol=1e-10 * np.abs(G).max())
    assert np.allclose(h, W.T @ y[:, :3000].T, rtol=1e-10, atol=1e-10 * np.abs(h).max())
    assert np.allclose(yy, y[:, :3000] @ y[:, :3000].T)


def test_input_matrices_recover_b_and_d_of_noise_free_data_in_two_segments():
    A, B, C, D, u, y = _noise_free(CASE)
    D = np.array([[0.3, -0.2]])
    y = y + D @ u
    # Two segments, the second starting in a non-zero state (its initial state is fitted).
    pairs = [(u[:, :2000], y[:, :2000]), (u[:, 2000:], y[:, 2000:])]
    B_hat, D_hat = subspace.input_matrices(A, C, pairs)
    assert np.allclose(D_hat, D, rtol=0, atol=1e-6)
    # The fitted model reproduces the data (B itself has directions the output barely sees).
    fit = era.fit_percent(A, B_hat, C, D_hat, u, y)
    assert fit[0] > 99.9999


def test_kaufman_jacobian_matches_finite_differences_at_the_optimum():
    A, _, _, _, u, y = _noise_free(CASE)
    pairs = [(u[:, :2500], y[:, :2500]), (u[:, 2500:], y[:, 2500:])]
    theta = np.ravel([[m.frequency_hz, math.log(m.damping_ratio)] for m in CASE.modes])
    problem = refine._Problem(pairs, CASE.dt, np.zeros(0, dtype=complex))
    assert np.linalg.norm(problem.residuals(theta)) < 1e-10 * np.linalg.norm(y)
    J = problem.jacobian(theta)
    for j in range(theta.size):
        step = 1e-6 * max(1.0, abs(theta[j]))
        up, down = theta.copy(), theta.copy()
        up[j] += step
        down[j] -= step
        numeric = (problem.residuals(up) - problem.residuals(down)) / (2 * step)
        assert np.linalg.norm(numeric - J[:, j]) < 1e-5 * np.linalg.norm(numeric)


def test_refinement_moves_perturbed_poles_back_to_the_truth():
    A, _, _, _, u, y = _noise_free(CASE)
    # A first estimate 1 % off in frequency and 20 % off in damping for every mode.
    s_true = np.log(np.linalg.eigvals(A)) / CASE.dt
    start = []
    for s_pole in s_true:
        wn, zeta = abs(s_pole) * 1.01, -s_pole.real / abs(s_pole) * 1.2
        start.append(complex(-zeta * wn, math.copysign(wn * math.sqrt(1 - zeta**2), s_pole.imag)))
    lam = np.exp(np.array(start) * CASE.dt)
    from scipy.linalg import block_diag

    A0 = block_diag(*[np.array([[v.real, -v.imag], [v.imag, v.real]]) for v in lam if v.imag > 0])
    result = refine.refine(A0, [(u, y)], CASE.dt)
    assert result is not None
    for truth in CASE.modes:
        i = int(np.argmin(np.abs(result.frequency_hz - truth.frequency_hz)))
        assert result.frequency_hz[i] == pytest.approx(truth.frequency_hz, rel=1e-7)
        assert result.damping_ratio[i] == pytest.approx(truth.damping_ratio, rel=1e-5)
        assert result.significant(i)
    # The refined realization reproduces the data.
    fit = era.fit_percent(result.A, result.B, result.C, result.D, u, y)
    assert fit[0] > 99.999


def test_refinement_intervals_scale_with_the_noise_and_cover_the_truth():
    rng = np.random.default_rng(5)
    A, _, _, _, u, clean = _noise_free(CASE)
    widths = []
    for noise in (0.5 * CASE.noise_rms, 2.0 * CASE.noise_rms):
        y = clean + noise * rng.normal(size=clean.shape)
        result = refine.refine(A, [(u, y)], CASE.dt)
        assert result is not None
        for truth in CASE.modes:
            i = int(np.argmin(np.abs(result.frequency_hz - truth.frequency_hz)))
            (f_lo, f_hi), (z_lo, z_hi) = result.intervals[i]
            assert f_lo < result.frequency_hz[i] < f_hi and z_lo < result.damping_ratio[i] < z_hi
            # Within three half-widths of the truth (the interval is a 95 % one).
            assert abs(result.frequency_hz[i] - truth.frequency_hz) < 1.5 * (f_hi - f_lo)
        widths.append(np.array([b[1, 1] / b[1, 0] for b in result.intervals]))
    # Four times the noise: the log-damping intervals about four times as wide (sampling error
    # of 20 block scores: within a factor 2 of that).
    ratio = np.log(widths[1]) / np.log(widths[0])
    assert np.all((ratio > 2.0) & (ratio < 8.0)), ratio


def test_an_interval_too_wide_for_a_float_is_left_uncomputed(monkeypatch):
    """A log-damping half-width that exp() cannot take (a mode the data hardly constrain) gives
    a NaN interval, as a singular fit does, instead of an OverflowError that stopped `era`."""
    A, _, _, _, u, clean = _noise_free(CASE)
    y = clean + CASE.noise_rms * np.random.default_rng(6).normal(size=clean.shape)
    monkeypatch.setattr(refine.student_t, "ppf", lambda *_: 1e6)  # half-widths of ~1e6 nepers
    result = refine.refine(A, [(u, y)], CASE.dt)
    assert result is not None
    assert np.all(np.isnan(np.asarray(result.intervals)[:, 1]))
    assert np.all(np.isfinite(result.damping_ratio))


def test_refinement_is_not_run_on_long_records_or_without_oscillatory_poles():
    A, _, _, _, u, y = _noise_free(CASE)
    assert refine.refine(A, [(u, y)], CASE.dt, max_samples=u.shape[1] - 1) is None
    assert refine.refine(np.diag([0.5, 0.9]), [(u, y)], CASE.dt) is None


def test_a_pole_that_fits_only_noise_is_insignificant():
    case = dataclasses.replace(CASE, modes=CASE.modes[:1], seconds=60.0)
    A, _, _, _, u, clean = _noise_free(case)
    y = clean + 0.5 * case.noise_rms * np.random.default_rng(3).normal(size=clean.shape)
    # The true mode and an extra pole at 20 Hz that the data do not contain.
    extra = np.exp(complex(-0.02 * 2 * math.pi * 20, 2 * math.pi * 20 * math.sqrt(1 - 0.02**2)) * case.dt)
    from scipy.linalg import block_diag

    A1 = block_diag(A, np.array([[extra.real, -extra.imag], [extra.imag, extra.real]]))
    result = refine.refine(A1, [(u, y)], case.dt)
    assert result is not None
    true_index = int(np.argmin(np.abs(result.frequency_hz - 4.0)))
    assert result.significant(true_index)
    assert not result.significant(1 - true_index)
