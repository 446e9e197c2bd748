"""The subspace method's fast path against the textbook computation: Gram matrices of the
stacked Hankel data by FFT and along the diagonals, and the delete-one-block replicates from
the blocks' Gram matrices, equal the explicit Hankel matrices and their LQ factorization."""

from __future__ import annotations

import numpy as np

from acld_identification import preprocessing, subspace, synthetic, uncertainty
from acld_identification.identify import identify

#: Three modes, two white inputs (force and voltage), 40 s at 200 Hz.
CASE = synthetic.Case(
    "replicates",
    seed=17,
    modes=(
        synthetic.TruthMode(6.0, 0.02, 8.0),
        synthetic.TruthMode(17.0, 0.01, 6.0),
        synthetic.TruthMode(41.0, 0.03, 4.0),
    ),
    seconds=40.0,
)


def _stacked(w: np.ndarray, s: int, m: int, columns) -> np.ndarray:
    """The stacked Hankel matrix Z = [U_f; U_p; Y_p; Y_f] at the given column instants."""
    t = np.asarray(columns)
    return np.array([w[c, t + lag] for c, lag in subspace._layout(s, m, w.shape[0] - m)])


def _reference_observability(Z: np.ndarray, s: int, m: int, q: int):
    """U and singular values of L32 from the Householder QR of Z^T (Z = L Q^T, L = R^T)."""
    L = np.linalg.qr(Z.T, mode="r").T
    a = s * m
    b = a + s * (m + q)
    U, sv, _ = np.linalg.svd(L[b:, a:b], full_matrices=False)
    return U, sv


def _poles(A):
    lam = np.linalg.eigvals(A)
    return np.sort_complex(lam[lam.imag > 0])


def test_hankel_gram_by_fft_equals_the_product_of_the_stacked_hankel_matrix():
    # 6000 columns and horizon 40: the correlations go through the FFT.
    rng = np.random.default_rng(3)
    w = rng.normal(size=(3, 6100)) * np.array([[2.0], [0.5], [1e-3]])
    s, m = 40, 2
    t0, t1 = s + 17, 6100 - s + 1 - 9
    assert t1 - t0 > 4096 and 2 * s > 6 * np.log2(t1 - t0)
    Z = _stacked(w, s, m, range(t0, t1))
    G = subspace.hankel_gram(w, s, m, t0, t1)
    reference = Z @ Z.T
    scale = np.sqrt(np.outer(np.diag(reference), np.diag(reference)))
    assert np.max(np.abs(G - reference) / scale) < 1e-12


def test_replicates_from_block_grams_equal_the_explicit_hankel_lq_without_each_block():
    u, y = synthetic.simulate_case(CASE)
    # Two segments (a gap): no Hankel column straddles it, and one block spans it.
    pairs = [(u[:, :3500], y[:, :3500]), (u[:, 3600:], y[:, 3600:])]
    s, order, blocks = 30, 6, 10
    m, q = u.shape[0], y.shape[0]
    fac = subspace.factor([p[0] for p in pairs], [p[1] for p in pairs], s, blocks=blocks)
    # Every Hankel column of every segment, numbered over the segments, scaled as the factor is.
    columns = []
    for seg_u, seg_y in pairs:
        w = np.vstack([seg_u / fac.u_scale[:, None], seg_y / fac.y_scale[:, None]])
        columns.append(_stacked(w, s, m, range(s, w.shape[1] - s + 1)))
    Z = np.hstack(columns)
    assert Z.shape[1] == fac.columns
    edges = [round(k * fac.columns / blocks) for k in range(blocks + 1)]

    # The whole record.
    U_ref, sv_ref = _reference_observability(Z, s, m, q)
    U, sv = subspace.observability(fac)
    assert np.allclose(sv, sv_ref, rtol=1e-9, atol=1e-12 * sv_ref[0])
    A_ref, _ = subspace.system_matrices(U_ref, sv_ref, order, q)
    A, _ = subspace.system_matrices(U, sv, order, q)
    assert np.allclose(_poles(A), _poles(A_ref), rtol=0, atol=1e-10)

    # Each replicate: the data without block k.
    fast = subspace.replicates(fac, order)
    assert len(fast) == blocks
    dt = CASE.dt
    full = np.array([[m.frequency_hz, m.damping_ratio] for m in CASE.modes])
    matched_fast, matched_ref = [], []
    for k, (A_k, _) in enumerate(fast):
        keep = np.r_[0 : edges[k], edges[k + 1] : fac.columns]
        U_k, sv_k = _reference_observability(Z[:, keep], s, m, q)
        A_ref_k, _ = subspace.system_matrices(U_k, sv_k, order, q)
        assert np.allclose(_poles(A_k), _poles(A_ref_k), rtol=0, atol=1e-10)
        modes = [_Mode(*row) for row in full]
        matched_fast.append(uncertainty.match(modes, uncertainty.poles(A_k, dt), dt))
        matched_ref.append(uncertainty.match(modes, uncertainty.poles(A_ref_k, dt), dt))
    matched_fast, matched_ref = np.array(matched_fast), np.array(matched_ref)
    # Every mode is found in every replicate, near the truth.
    assert np.all(np.isfinite(matched_fast))
    assert np.all(np.abs(matched_fast[:, :, 0] / full[None, :, 0] - 1) < 0.01)
    ci_fast = uncertainty.jackknife_intervals(full, matched_fast)
    ci_ref = uncertainty.jackknife_intervals(full, matched_ref)
    assert np.all(np.isfinite(ci_fast))
    assert np.allclose(ci_fast, ci_ref, rtol=1e-9, atol=0)


class _Mode:
    """A mode as :func:`uncertainty.match` reads it."""

    def __init__(self, frequency_hz: float, damping_ratio: float):
        self.frequency_hz, self.damping_ratio = float(frequency_hz), float(damping_ratio)


def test_identify_jackknife_intervals_equal_those_of_the_explicit_replicates():
    # Without the output-error refinement the intervals are the subspace jackknife's, widened
    # to the model-order spread.
    u, y = synthetic.simulate_case(CASE)
    stamps = np.arange(1, y.shape[1] + 1, dtype=np.int64) * round(CASE.dt * 1e9)
    series = {"tip_displacement": (stamps, y[0])}
    series.update({name: (stamps, u[i]) for i, name in enumerate(CASE.inputs)})
    data = preprocessing.align(series, inputs=CASE.inputs)
    result = identify(data, method="subspace", refine_modes=False, low_hz=5.0)
    # No mode was dropped after the matching (which saw these same modes).
    assert not any(uncertainty.NOT_REPRODUCED in m.flags for m in result.realization.modes)
    assert len(result.model.modes) == 3
    for truth, mode in zip(CASE.modes, result.model.modes, strict=True):
        assert abs(mode.frequency_hz / truth.frequency_hz - 1) < 0.005
    # The reference: the identification part's stacked Hankel matrix without each block, its LQ.
    fit_part, _ = data.split(0.2)
    s = result.order_selection["methods"]["subspace"]["horizon"]
    order = result.order_selection["order"]
    fac = subspace.factor(fit_part.u, fit_part.y, s, blocks=uncertainty.BLOCKS)
    m, q = len(CASE.inputs), 1
    w = np.vstack([fit_part.u[0] / fac.u_scale[:, None], fit_part.y[0] / fac.y_scale[:, None]])
    Z = _stacked(w, s, m, range(s, w.shape[1] - s + 1))
    edges = [round(k * fac.columns / uncertainty.BLOCKS) for k in range(uncertainty.BLOCKS + 1)]
    orders_of = [len(orders) for orders in result.stable_orders]
    priority = sorted(range(len(result.model.modes)), key=lambda i: -orders_of[i])
    matched = []
    for k in range(uncertainty.BLOCKS):
        keep = np.r_[0 : edges[k], edges[k + 1] : fac.columns]
        U_k, sv_k = _reference_observability(Z[:, keep], s, m, q)
        A_k, _ = subspace.system_matrices(U_k, sv_k, order, q)
        matched.append(
            uncertainty.match(result.model.modes, uncertainty.poles(A_k, CASE.dt), CASE.dt, priority)
        )
    full = np.array([[m.frequency_hz, m.damping_ratio] for m in result.model.modes])
    reference = uncertainty.jackknife_intervals(full, np.array(matched))
    # Widened to each mode's spread over the converged orders (the order is uncertain too).
    for i, spread in enumerate(result.order_selection["order_spread"]):
        if spread is not None:
            reference[i, :, 0] = np.minimum(reference[i, :, 0], np.asarray(spread)[:, 0])
            reference[i, :, 1] = np.maximum(reference[i, :, 1], np.asarray(spread)[:, 1])
    assert np.all(np.isfinite(result.intervals))
    assert np.allclose(result.intervals, reference, rtol=1e-9, atol=0)
    # And they are intervals about the estimate that hold the truth here.
    for truth, bounds in zip(CASE.modes, result.intervals, strict=True):
        assert bounds[0, 0] < truth.frequency_hz < bounds[0, 1]
