"""OKID and ERA on systems whose answer is known: exact recovery, and accuracy under noise."""

from __future__ import annotations

import math
import time

import control
import numpy as np
import pytest
from scipy.linalg import block_diag

from acld_identification import era as era_module
from acld_identification import okid as okid_module
from acld_identification import preprocessing
from acld_identification.errors import IdentificationError
from acld_identification.identify import identify

DT = 0.005


def _markov_truth(A, B, C, D, count):
    out = [D]
    power = np.eye(A.shape[0])
    for _ in range(count):
        out.append(C @ power @ B)
        power = power @ A
    return np.array(out)


def _random_mimo(seed, n=6, m=2, q=2):
    rng = np.random.default_rng(seed)
    poles = rng.uniform(0.3, 0.9, n // 2) * np.exp(1j * rng.uniform(0.2, 2.5, n // 2))
    A = block_diag(*[np.array([[p.real, -p.imag], [p.imag, p.real]]) for p in poles])
    T = rng.normal(size=(n, n))
    A = T @ A @ np.linalg.inv(T)
    return A, rng.normal(size=(n, m)), rng.normal(size=(q, n)), rng.normal(size=(q, m))


def _simulate(A, B, C, D, u):
    x = np.zeros(A.shape[0])
    y = np.empty((C.shape[0], u.shape[1]))
    for k in range(u.shape[1]):
        y[:, k] = C @ x + D @ u[:, k]
        x = A @ x + B @ u[:, k]
    return y


def test_okid_recovers_markov_parameters_of_random_mimo_to_machine_precision():
    A, B, C, D = _random_mimo(3)
    u = np.random.default_rng(4).normal(size=(2, 2000))
    y = _simulate(A, B, C, D, u)
    result = okid_module.okid(u, y, n_markov=40)
    truth = _markov_truth(A, B, C, D, 40)
    assert result.exact
    # The minimal observer order for n = 6 states and 2 outputs is 3.
    assert result.observer_order == 3
    assert np.max(np.abs(result.markov - truth)) < 1e-11 * np.max(np.abs(truth))


def test_system_markov_recursion_keeps_the_direct_feedthrough_term():
    A, B, C, D = _random_mimo(5, n=4, m=2, q=1)
    # An observer gain that makes A + M C deadbeat-free but stable enough: any M works.
    M = np.random.default_rng(6).normal(size=(4, 1)) * 0.1
    Abar = A + M @ C
    observer = []
    power = np.eye(4)
    for _ in range(60):
        observer.append(np.hstack([C @ power @ (B + M @ D), -C @ power @ M]))
        power = power @ Abar
    recovered = okid_module.system_markov(D, np.array(observer), 30)
    truth = _markov_truth(A, B, C, D, 30)
    assert np.max(np.abs(recovered[:30] - truth[:30])) < 1e-9 * np.max(np.abs(truth))
    # Dropping the Ybar2_k D term (the known public slip) gives wrong parameters when D != 0.
    observer = np.array(observer)
    slip = [D]
    for k in range(1, 31):
        value = observer[k - 1, :, :2] + sum(observer[i - 1, :, 2:] @ slip[k - i] for i in range(1, k))
        slip.append(value)
    assert np.max(np.abs(np.array(slip)[1:] - truth[1:])) > 1e-3 * np.max(np.abs(truth))


def test_era_recovers_the_modes_of_the_random_system():
    A, B, C, D = _random_mimo(7)
    u = np.random.default_rng(8).normal(size=(2, 2000))
    y = _simulate(A, B, C, D, u)
    result = okid_module.okid(u, y, n_markov=60)
    realization = era_module.era(result.markov, 1.0, exact=result.exact)
    assert realization.order == 6
    truth = np.sort_complex(np.linalg.eigvals(A))
    found = np.sort_complex(np.linalg.eigvals(realization.A))
    assert np.max(np.abs(found - truth)) < 1e-8
    # Exact data: every mode is consistent over the whole Hankel window.
    assert all(mode.emac > 0.999 for mode in realization.modes)
    assert np.allclose(realization.D, D, atol=1e-10)


def _modal_system(modes, gains):
    blocks_A, blocks_B, blocks_C = [], [], []
    for (frequency, zeta), (g1, g2) in zip(modes, gains, strict=True):
        w = 2 * math.pi * frequency
        blocks_A.append(np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]))
        blocks_B.append(np.array([[0.0, 0.0], [g1, g2]]))
        blocks_C.append(np.array([[1.0, 0.0]]))
    return control.ss(block_diag(*blocks_A), np.vstack(blocks_B), np.hstack(blocks_C), np.zeros((1, 2)))


TRUTH = [(7.0, 0.02), (47.0, 0.10)]
#: Modal gains (m/s^2 per N, per V): the second mode carries about a fifth of the tip RMS.
GAINS = [(0.05, 0.02), (0.3, -0.2)]


def _beam_like_data(seed, seconds=60.0, noise_fraction=0.01):
    """Two modes near the treated beam's (7 Hz / 2 %, 47 Hz / 10 %), both inputs white."""
    system = control.c2d(_modal_system(TRUTH, GAINS), DT)
    rng = np.random.default_rng(seed)
    n = round(seconds / DT)
    u = np.vstack([rng.normal(size=n) * 0.5, rng.normal(size=n) * 10.0])
    y = control.forced_response(system, U=u).outputs.reshape(1, -1)
    y = y + noise_fraction * y.std() * rng.normal(size=y.shape)
    stamps = np.arange(1, n + 1, dtype=np.int64) * 5_000_000
    series = {
        "tip_displacement": (stamps, y[0]),
        "speaker_force": (stamps, u[0]),
        "control_voltage": (stamps, u[1]),
    }
    return preprocessing.align(series), u, y


def _errors(modes):
    found = sorted(modes, key=lambda m: m.frequency_hz)
    out = []
    for frequency, zeta in TRUTH:
        best = min(found, key=lambda m: abs(m.frequency_hz - frequency))
        out.append((abs(best.frequency_hz - frequency) / frequency, abs(best.damping_ratio - zeta) / zeta))
    return out


def test_noisy_two_mode_data_meet_the_targets_and_beat_python_control():
    data, u, y = _beam_like_data(11)
    start = time.perf_counter()
    result = identify(data)
    ours_s = time.perf_counter() - start
    ours = _errors(result.model.modes)
    for frequency_error, damping_error in ours:
        assert frequency_error < 0.01
        assert damping_error < 0.10
    assert result.fit_percent[0] > 90.0
    # The pipeline a user would otherwise reach for: python-control's markov + ERA, order 4.
    start = time.perf_counter()
    markov = control.markov(y, u, 250)
    peer, _ = control.eigensys_realization(markov, 4, dt=DT)
    peer_s = time.perf_counter() - start
    wn, zeta, _ = control.damp(peer, doprint=False)
    from acld_core.linsys import Mode

    theirs = _errors([Mode(w / (2 * math.pi), z) for w, z in zip(wn, zeta, strict=True)])
    assert sum(f + d for f, d in ours) < sum(f + d for f, d in theirs)
    assert ours_s > 0 and peer_s > 0  # both measured; figures are in bench/results.md


def test_spurious_modes_are_flagged_and_removable():
    data, _, _ = _beam_like_data(12)
    over = identify(data, order=16, keep_spurious=True)
    assert len(over.realization.modes) > 2
    flagged = [mode for mode in over.realization.modes if mode.spurious]
    assert flagged, "an order-16 model of a two-mode system must show spurious modes"
    cleaned = era_module.remove_modes(over.realization)
    assert all(not mode.spurious for mode in cleaned.modes)
    assert cleaned.order < over.realization.order
    kept = {round(m.frequency_hz) for m in cleaned.modes}
    assert 7 in kept and any(abs(f - 47) <= 1 for f in kept)


def test_continuous_conversion_inverts_the_zero_order_hold():
    system = _modal_system(TRUTH, GAINS)
    discrete = control.c2d(system, DT)
    A, B, C, D = era_module.to_continuous(discrete.A, discrete.B, discrete.C, discrete.D, DT)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.linalg.eigvals(system.A)))
    assert np.allclose(control.dcgain(control.ss(A, B, C, D)), control.dcgain(system), rtol=1e-9)
    with pytest.raises(IdentificationError, match="negative real axis"):
        era_module.to_continuous(
            np.array([[-0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)), DT
        )


def test_fit_percent_is_100_for_the_true_model_and_less_with_noise():
    system = control.c2d(_modal_system(TRUTH, GAINS), DT)
    u = np.random.default_rng(2).normal(size=(2, 4000))
    y = control.forced_response(system, U=u, X0=np.array([1e-3, 0, 0, 0])).outputs.reshape(1, -1)
    A, B, C, D = system.A, system.B, system.C, system.D
    assert era_module.fit_percent(A, B, C, D, u, y)[0] == pytest.approx(100.0, abs=1e-6)
    noisy = y + 0.1 * y.std() * np.random.default_rng(3).normal(size=y.shape)
    assert 85.0 < era_module.fit_percent(A, B, C, D, u, noisy)[0] < 99.9


def test_okid_refuses_inconsistent_or_short_data():
    with pytest.raises(IdentificationError, match="samples"):
        okid_module.okid(np.zeros((2, 100)), np.zeros((1, 90)), 10)
    with pytest.raises(IdentificationError, match="regression rows"):
        okid_module.okid(np.ones((2, 20)), np.ones((1, 20)), 10, observer_order=10)
    with pytest.raises(IdentificationError, match="identically zero"):
        okid_module.okid(np.vstack([np.zeros(500), np.ones(500)]), np.ones((1, 500)), 10, observer_order=4)


def test_gram_path_for_long_records_agrees_with_tsqr(monkeypatch):
    data, _, _ = _beam_like_data(21, seconds=30.0)
    exact = okid_module.okid(data.u, data.y, 60, observer_order=20)
    monkeypatch.setattr(okid_module, "GRAM_ROWS", 100)
    gram = okid_module.okid(data.u, data.y, 60, observer_order=20)
    scale = np.max(np.abs(exact.markov))
    assert np.max(np.abs(gram.markov - exact.markov)) < 1e-7 * scale


def test_lagged_gram_equals_the_regressor_product():
    rng = np.random.default_rng(9)
    u, y = rng.normal(size=(2, 500)), rng.normal(size=(1, 500))
    for p in (1, 7, 30):
        X = okid_module._regressor(u, y, p, p, 500)
        assert np.allclose(okid_module.lagged_gram(u, y, p), X.T @ X, rtol=1e-12, atol=1e-9)
