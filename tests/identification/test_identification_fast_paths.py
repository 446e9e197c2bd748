"""The identification's fast paths for long records against their direct computation: lag
products by blocked FFT, the OKID Gram matrix from them, the nested residuals of the
closed-loop test, the Markov-parameter Hankel matrix, the linear detrend; and the one BLAS
thread that identify() runs on."""

from __future__ import annotations

import numpy as np
from scipy.signal import detrend
from threadpoolctl import threadpool_info

from acld_identification import closed_loop, era, okid, preprocessing, synthetic
from acld_identification import identify as identify_module


def _direct_lag_products(v: np.ndarray, p: int) -> np.ndarray:
    n = v.shape[1]
    return np.array(
        [
            [[v[a, d:] @ v[b, : n - d] for b in range(v.shape[0])] for a in range(v.shape[0])]
            for d in range(p + 1)
        ]
    )


def test_lag_products_by_blocked_fft_equal_the_direct_sums():
    rng = np.random.default_rng(5)
    # Past 16 transforms (the FFT path), a length that is no multiple of the block, unequal scales.
    n = 16 * okid.LAG_TRANSFORM + 1234
    v = rng.normal(size=(3, n)) * np.array([[1e-3], [40.0], [2e-5]])
    for p in (1, 40, 300):
        direct = _direct_lag_products(v, p)
        scale = np.sqrt(np.diag(direct[0]))
        error = np.abs(okid.lag_products(v, p) - direct) / np.outer(scale, scale)
        assert error.max() < 1e-13


def test_lagged_gram_of_a_long_record_equals_the_regressor_product():
    rng = np.random.default_rng(6)
    n, p = 16 * okid.LAG_TRANSFORM + 777, 12
    u, y = rng.normal(size=(2, n)), rng.normal(size=(1, n))
    X = okid._regressor(u, y, p, p, n)
    G = okid.lagged_gram(u, y, p)
    assert np.array_equal(G, G.T)
    assert np.abs(G - X.T @ X).max() < 1e-12 * np.abs(X.T @ X).max()


def test_nested_residuals_equal_two_least_squares_fits():
    rng = np.random.default_rng(7)
    X = rng.normal(size=(5000, 12))
    target = X[:, :3] @ np.array([1.0, -2.0, 0.5]) + 0.1 * X[:, 10] + rng.normal(size=5000)
    for columns in (X, np.column_stack([X, X[:, 0] + X[:, 1]])):  # full rank, then rank deficient
        rss0, rss1 = closed_loop._nested_rss(columns, 7, target)
        expected = [
            np.sum((target - part @ np.linalg.lstsq(part, target, rcond=None)[0]) ** 2)
            for part in (columns[:, :7], columns)
        ]
        assert np.allclose([rss0, rss1], expected, rtol=1e-10)
        assert rss0 - rss1 > 0.01 * 5000  # the 11th column explains part of the target


def test_markov_hankel_matrix_is_the_block_definition():
    rng = np.random.default_rng(8)
    markov = rng.normal(size=(40, 2, 3))
    for rows, cols, shift in ((5, 7, 0), (10, 10, 1), (1, 1, 0)):
        H = era.hankel(markov, rows, cols, shift)
        for i in range(rows):
            for j in range(cols):
                assert np.array_equal(H[2 * i : 2 * i + 2, 3 * j : 3 * j + 3], markov[i + j + 1 + shift])


def test_linear_detrend_is_the_least_squares_line_of_each_channel():
    rng = np.random.default_rng(9)
    x = rng.normal(size=(3, 50_001)) + np.array([[5.0], [-2.0], [1e3]]) + np.arange(50_001) * 1e-2
    assert np.allclose(
        preprocessing._remove_line(x), detrend(x, axis=1), rtol=0, atol=1e-12 * np.abs(x).max()
    )
    assert np.allclose(preprocessing._remove_line(x[:, :2]), 0.0, atol=1e-12)


def test_identify_runs_on_one_blas_thread_and_restores_the_setting(monkeypatch):
    case = synthetic.Case("one mode", 4, (synthetic.TruthMode(9.0, 0.02, 10.0),), seconds=20.0)
    u, y = synthetic.simulate_case(case)
    stamps = np.arange(1, y.shape[1] + 1, dtype=np.int64) * round(case.dt * 1e9)
    series = {"tip_displacement": (stamps, y[0])}
    series.update({name: (stamps, u[i]) for i, name in enumerate(case.inputs)})
    data = preprocessing.align(series, inputs=case.inputs)
    seen = []
    detect = closed_loop.detect

    def recording(*args, **kwargs):
        seen.extend(lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas")
        return detect(*args, **kwargs)

    monkeypatch.setattr(identify_module.loop, "detect", recording)
    before = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    result = identify_module.identify(data, method="auto")
    assert min(abs(mode.frequency_hz - 9.0) for mode in result.model.modes) < 0.005 * 9.0
    assert seen and set(seen) == {1}
    assert [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"] == before
