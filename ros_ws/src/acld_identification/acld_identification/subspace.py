"""Subspace identification (PO-MOESP): a discrete state-space model straight from input/output data.

The data are stacked in block Hankel matrices of ``horizon`` block rows: past inputs U_p and
outputs Y_p (the instruments), future inputs U_f and outputs Y_f. The LQ factorization

    [U_f; U_p; Y_p; Y_f] = L Q^T,   L lower block triangular, blocks (L11; L21 L22; L31 L32 L33),

removes the future inputs (projection onto their orthogonal complement) and keeps, in L32, the
part of the future outputs explained by the past: its column space is the extended
observability matrix Gamma = [C; C A; ...; C A^(horizon-1)] whatever the (white) output and
process noise, which the past instruments are uncorrelated with in open loop. From the SVD
L32 = U S V^T truncated to ``order``: Gamma = U_n S_n^1/2, C = Gamma[:outputs], A from the shift
invariance Gamma[outputs:] = Gamma[:-outputs] A (least squares). Then B, D and one initial state
per segment are the linear least-squares fit of the simulated output to the data (the model is
linear in them once A and C are fixed).

One factorization serves every order n <= horizon x outputs (the stabilization diagram), and,
accumulated per data segment, the delete-one-segment replicates of the uncertainty estimate.

In closed loop (input correlated with past noise through a controller) the past-output
instruments are no longer uncorrelated with the future noise: the estimate is biased, and the
callers refuse such data for this method (see :mod:`acld_identification.closed_loop`).

Data convention: arrays of shape (channels, samples), or lists of such segments (split at gaps);
no Hankel column straddles a segment boundary. Units are those of the data.

References
----------
M. Verhaegen, "Identification of the deterministic part of MIMO state space models given in
innovations form from input-output data", Automatica 30(1), 1994.
P. Van Overschee, B. De Moor, Subspace Identification for Linear Systems, Kluwer, 1996.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.linalg
from scipy.signal import correlate

from acld_identification import era, modal
from acld_identification.errors import IdentificationError
from acld_identification.segments import pairs_u, pairs_y, segments, unit_rms_scales


@dataclass(frozen=True)
class SubspaceFactor:
    """Gram matrix of the stacked Hankel data: what every order and every replicate reuses.

    Attributes
    ----------
    G : ndarray, shape (w, w)
        Z Z^T for the stacked (scaled) Hankel data Z = [U_f; U_p; Y_p; Y_f],
        w = 2 horizon (inputs + outputs).
    blocks : list of ndarray, shape (w, w)
        The same sum split into contiguous blocks of Hankel columns (time), for the
        delete-one-block replicates; sum(blocks) == G.
    horizon : int
        Block rows of the past and of the future.
    inputs, outputs : int
    columns : int
        Hankel columns (time instants) in G.
    u_scale, y_scale : ndarray
        RMS of each input and output channel used to scale the data (data units).
    """

    G: np.ndarray
    blocks: list
    horizon: int
    inputs: int
    outputs: int
    columns: int
    u_scale: np.ndarray
    y_scale: np.ndarray


def _layout(s: int, m: int, q: int) -> list[tuple[int, int]]:
    """(channel, lag) of every row of Z; channels 0..m-1 inputs, m..m+q-1 outputs."""
    spec = [(b, lag) for lag in range(s) for b in range(m)]  # future inputs
    spec += [(b, lag) for lag in range(-s, 0) for b in range(m)]  # past inputs
    spec += [(m + c, lag) for lag in range(-s, 0) for c in range(q)]  # past outputs
    spec += [(m + c, lag) for lag in range(s) for c in range(q)]  # future outputs
    return spec


def _gram_index(s: int, m: int, q: int) -> np.ndarray:
    """Rows of the lag-major product matrix (row lag x channels + channel, lags -s..s-1) that
    make up Z, in the order of :func:`_layout`."""
    c = m + q
    return np.array([(lag + s) * c + ch for ch, lag in _layout(s, m, q)], dtype=np.intp)


def hankel_gram(w: np.ndarray, s: int, m: int, t0: int, t1: int) -> np.ndarray:
    """Z Z^T of the Hankel columns t = t0..t1-1 of the signals ``w`` (channels, samples).

    Entry ((a, l1), (b, l2)) is sum_t w_a(t + l1) w_b(t + l2), lags -s..s-1. Per channel pair
    the first lag row is one cross-correlation (for long records by FFT: one transform per
    channel and window, one inverse per pair; the first column is the first row of the swapped
    pair); every other entry follows along its diagonal by adding the product entering at t1
    and removing the one leaving at t0. O(N log N) per channel instead of O(N s^2) per pair; no
    Hankel matrix is formed. :func:`hankel_grams` does the same for several windows at once.
    """
    return hankel_grams(w, s, m, [(t0, t1)])[0]


#: Windows whose diagonals :func:`hankel_grams` runs together (memory: this many
#: (2 s (inputs + outputs))^2 products, 18 MB each at horizon 250 with three channels).
GRAM_BATCH = 10


def hankel_grams(w: np.ndarray, s: int, m: int, windows) -> list[np.ndarray]:
    """:func:`hankel_gram` of each window ``(t0, t1)`` of Hankel columns of ``w``.

    The diagonal recursion runs for up to ``GRAM_BATCH`` windows at once (the same operations
    per window as one at a time, so the same numbers): one pass of 2 s - 1 steps over arrays
    of every window instead of one pass per window of arrays too small to run at speed.

    Parameters
    ----------
    w : ndarray, shape (inputs + outputs, samples)
        Scaled signals, inputs first.
    s : int
        Horizon (block rows of the past and of the future).
    m : int
        Inputs.
    windows : sequence of (int, int)
        Hankel column ranges [t0, t1), s <= t0 < t1 <= samples - s + 1.

    Returns
    -------
    list of ndarray, shape (2 s (inputs + outputs), 2 s (inputs + outputs))
    """
    windows = [(int(t0), int(t1)) for t0, t1 in windows]
    if len(windows) > GRAM_BATCH:
        return [
            g
            for k in range(0, len(windows), GRAM_BATCH)
            for g in hankel_grams(w, s, m, windows[k : k + GRAM_BATCH])
        ]
    c = w.shape[0]
    lags = 2 * s
    q = c - m
    count = len(windows)
    # core[k, i, a, j, b]: window k, channels a, b at lags i - s and j - s (lag-major: reshapes
    # to the (lags c) x (lags c) product matrix without a copy). Only the blocks j >= i are
    # formed: the rest is their mirror image (core[k, j, b, i, a]), which the gather reads.
    core = np.empty((count, lags, c, lags, c))
    for k, (t0, t1) in enumerate(windows):
        core[k, 0] = _first_lag_row(w, s, t0, t1).transpose(0, 2, 1)
    seg_in = np.stack([w[:, t1 - s : t1 + s - 1].T for _, t1 in windows])  # (count, 2s-1, c): entering
    seg_out = np.stack([w[:, t0 - s : t0 + s - 1].T for t0, _ in windows])  # leaving
    for i in range(1, lags):  # along the diagonals, every window and channel pair at once
        step = seg_in[:, i - 1, :, None, None] * seg_in[:, None, i - 1 : lags - 1, :]
        step -= seg_out[:, i - 1, :, None, None] * seg_out[:, None, i - 1 : lags - 1, :]
        np.add(core[:, i - 1, :, i - 1 : -1, :], step, out=core[:, i, :, i:, :])
    width = len(_gram_index(s, m, q))
    gather = _upper_gather(s, m, q)
    return [core[k].reshape(-1).take(gather).reshape(width, width) for k in range(count)]


def _first_lag_row(w: np.ndarray, s: int, t0: int, t1: int) -> np.ndarray:
    """rows[a, b, j] = sum_t w_a(t - s) w_b(t - s + j), t = t0..t1-1, j = 0..2s-1."""
    c = w.shape[0]
    lags = 2 * s
    n = t1 - t0
    # Direct sums cost (t1 - t0) 2 s per pair, the FFT about 3 (t1 - t0) log2(t1 - t0).
    if n > 4096 and 2 * s > 6 * math.log2(n):
        # Circular correlation of x_a = w_a[t0-s : t1-s] with y_b = w_b[t0-s : t1+s-1] equals
        # the linear one at lags 0..2s-1 for a transform length >= len(y_b).
        size = scipy.fft.next_fast_len(n + lags - 1, real=True)
        X = scipy.fft.rfft(w[:, t0 - s : t1 - s], size, axis=1)
        Y = scipy.fft.rfft(w[:, t0 - s : t1 + s - 1], size, axis=1)
        return scipy.fft.irfft(np.conj(X)[:, None, :] * Y[None, :, :], size, axis=2)[:, :, :lags]
    rows = np.empty((c, c, lags))
    for a in range(c):
        for b in range(c):
            rows[a, b] = correlate(
                w[b, t0 - s : t1 + s - 1], w[a, t0 - s : t1 - s], mode="valid", method="direct"
            )
    return rows


@functools.lru_cache(maxsize=4)
def _upper_gather(s: int, m: int, q: int) -> np.ndarray:
    """Flat positions in the lag-major product matrix of every entry of Z Z^T (row-major),
    each read from the block at or above the diagonal (row lag <= column lag)."""
    c = m + q
    index = _gram_index(s, m, q)
    lag = index // c
    above = lag[:, None] <= lag[None, :]
    size = 2 * s * c
    flat = np.where(above, index[:, None] * size + index[None, :], index[None, :] * size + index[:, None])
    return flat.ravel()


def horizon_for(max_order: int, outputs: int, dt: float | None = None, low_hz: float | None = None) -> int:
    """Block rows: horizon x outputs >= max_order + 2, and (given dt and the lowest frequency of
    interest) at least 1.25 periods of that frequency, at most 250.

    A horizon much shorter than the period leaves a slow mode's poles indistinguishable in the
    shift invariance: on 40 s of a 1 Hz / 2.7 Hz system sampled at 200 Hz a horizon of 30 loses
    both, 120 finds both within 0.1 % in frequency; on the benchmark's slow close pair (1.70 and
    1.82 Hz) the first mode's damping error went from 8.2 % at 120 to 5.6 % at 250.
    """
    need = max(4, math.ceil((max_order + 2) / outputs))
    if dt is not None and low_hz is not None and low_hz > 0:
        need = max(need, min(250, math.ceil(1.25 / (low_hz * dt))))
    return need


def factor(u, y, horizon: int, blocks: int = 1) -> SubspaceFactor:
    """Scale the data and form the Gram matrix of its stacked Hankel matrices.

    Parameters
    ----------
    u : ndarray, shape (inputs, samples), or list of segments
        Inputs, detrended (data units).
    y : ndarray, shape (outputs, samples), or list of segments
        Outputs, detrended (data units).
    horizon : int
        Past and future block rows.
    blocks : int
        Number of contiguous blocks of Hankel columns kept apart (for replicates).

    Returns
    -------
    SubspaceFactor

    Raises
    ------
    IdentificationError
        Bad shapes or values, a zero channel, or fewer Hankel columns than twice its rows.
    """
    pairs = segments(u, y)
    if not isinstance(horizon, (int, np.integer)) or horizon < 2:
        raise IdentificationError(f"horizon must be an integer >= 2, got {horizon!r}")
    if not isinstance(blocks, (int, np.integer)) or blocks < 1:
        raise IdentificationError(f"blocks must be a positive integer, got {blocks!r}")
    s = int(horizon)
    m, q = pairs[0][0].shape[0], pairs[0][1].shape[0]
    width = 2 * s * (m + q)
    columns = sum(max(0, seg_u.shape[1] - 2 * s + 1) for seg_u, _ in pairs)
    if columns < 2 * width:
        raise IdentificationError(
            f"{columns} Hankel columns for {width} rows (horizon {s}, {m} inputs, {q} outputs): "
            f"at least {2 * width + 2 * s - 1} samples are needed, "
            f"{sum(seg_u.shape[1] for seg_u, _ in pairs)} given"
        )
    u_scale, y_scale = unit_rms_scales(pairs)
    # Hankel columns numbered over all segments; block k holds columns k*per .. (k+1)*per - 1.
    per = columns / blocks
    grams: list = [None] * blocks  # a block's first share is kept as computed, later ones added
    offset = 0
    for seg_u, seg_y in pairs:
        w = np.vstack([seg_u / u_scale[:, None], seg_y / y_scale[:, None]])
        first, last = s, w.shape[1] - s + 1
        if last <= first:
            continue
        spans = [
            (k, max(first, first + round(k * per) - offset), min(last, first + round((k + 1) * per) - offset))
            for k in range(blocks)
        ]
        spans = [(k, lo, hi) for k, lo, hi in spans if hi > lo]
        for (k, _, _), share in zip(
            spans, hankel_grams(w, s, m, [(lo, hi) for _, lo, hi in spans]), strict=True
        ):
            grams[k] = share if grams[k] is None else grams[k] + share
        offset += last - first
    grams = [np.zeros((width, width)) if gram is None else gram for gram in grams]
    G = grams[0].copy()
    for gram in grams[1:]:  # in place: np.sum over the list would stack a copy of every block
        G += gram
    return SubspaceFactor(G, grams, s, m, q, columns, u_scale, y_scale)


def observability(
    fac: SubspaceFactor, G: np.ndarray | None = None, overwrite: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Left singular vectors and singular values of L32 (the past-explained future outputs).

    L is the lower Cholesky factor of the Gram matrix (Z = L Q^T), with a ridge of 1e-13 times
    its mean diagonal. Returns (U, s): U shape (horizon x outputs, k), s shape (k,), descending.
    With ``overwrite`` the given ``G`` is used as the work space of the factorization (its
    content is lost; no copy of the (w, w) matrix is made).
    """
    G = fac.G if G is None else G
    s, m, q = fac.horizon, fac.inputs, fac.outputs
    ridge = 1e-13 * np.trace(G) / G.shape[0]
    work = G if overwrite else G.copy()
    work.flat[:: work.shape[0] + 1] += ridge
    try:
        # The Gram matrix is symmetric: its C-ordered storage is the Fortran-ordered storage
        # of the same matrix, which LAPACK factors in place as R^T R (R = L^T).
        R = scipy.linalg.cholesky(work.T, lower=False, overwrite_a=True, check_finite=False)
    except np.linalg.LinAlgError as err:
        raise IdentificationError(
            "the stacked data are rank deficient (an input that is not persistently exciting?)"
        ) from err
    a = s * m
    b = a + s * (m + q)
    # L32 = R[a:b, b:]^T, (horizon x outputs) x (horizon x (inputs + outputs)). Its left singular
    # vectors and singular values are those of T^T for the QR R[a:b, b:] = Q T (L32 = T^T Q^T):
    # the SVD of a square block instead of the wide one, with no right singular vectors of
    # the long side (a QR and a 250 x 250 SVD take half the time of the 250 x 750 SVD).
    T = scipy.linalg.qr(R[a:b, b:], mode="r", overwrite_a=False, check_finite=False)[0]
    U, sv, _ = np.linalg.svd(T[: T.shape[1]].T)
    return U, sv


def replicates(fac: SubspaceFactor, order: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A and C of ``order`` states from the data without each block in turn (delete-one-block).

    Replicate k factors G - blocks[k]: the Gram matrix of every other block's Hankel columns,
    the same as forming the stacked Hankel matrix of the data without block k and factoring
    it, without touching the samples again. One (w, w) work space serves every replicate.

    Returns
    -------
    list of (A, C), one per block, A shape (order, order), C shape (outputs, order) (scaled
    outputs, as :func:`system_matrices`).
    """
    out = []
    work = np.empty_like(fac.G)
    for block in fac.blocks:
        np.subtract(fac.G, block, out=work)
        U, sv = observability(fac, work, overwrite=True)
        out.append(system_matrices(U, sv, int(order), fac.outputs))
    return out


def system_matrices(U: np.ndarray, sv: np.ndarray, order: int, outputs: int) -> tuple[np.ndarray, np.ndarray]:
    """A and C (scaled outputs) of ``order`` states from the observability subspace."""
    if not 1 <= order <= U.shape[1] - outputs:
        raise IdentificationError(
            f"order {order} needs horizon x outputs > {order + outputs}; the factor has {U.shape[0]} rows"
        )
    gamma = U[:, :order] * np.sqrt(sv[:order])
    C = gamma[:outputs]
    A = np.linalg.lstsq(gamma[:-outputs], gamma[outputs:], rcond=None)[0]
    return A, C


def input_matrices(
    A: np.ndarray, C: np.ndarray, pairs, estimate_x0: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """B and D by least squares of the simulated output on the data (A, C fixed).

    y(k) = C A^k x0 + sum_{j<k} C A^(k-1-j) B u(j) + D u(k) is linear in B, D and x0 (one x0 per
    segment). In the eigenbasis of A every regressor is a fixed combination of the columns of
    the modal basis W (:mod:`acld_identification.modal`: each input filtered by each pole, the
    inputs, the poles' powers), so the normal equations are M^T (W^T W) M summed over outputs
    and segments, with W^T W accumulated in blocks of samples: O(N c^2) flops for c = n m + m + n
    columns, and memory independent of the record's length.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    C : ndarray, shape (q, n)
    pairs : list of (u, y)
        Segments, u (m, N), y (q, N), in the units of the model.
    estimate_x0 : bool
        Fit an initial state per segment (else x0 = 0).

    Returns
    -------
    B : ndarray, shape (n, m)
    D : ndarray, shape (q, m)
    """
    n, q = A.shape[0], C.shape[0]
    m = pairs[0][0].shape[0]
    lam, index, V, Vinv = modal.unique_poles(A)
    spec = modal.layout(lam, m, estimate_x0)
    shared = n * m + q * m
    extra = n if estimate_x0 else 0
    # maps[qq]: W columns -> (B, D, x0) coefficients of output qq.
    per_state = modal.state_maps(C, lam, index, V, Vinv)  # (q, n, n): pole columns -> state a
    maps = np.zeros((q, spec["columns"], shared + extra))
    for qq in range(q):
        for b in range(m):
            z0 = spec["z"][b, 0]
            maps[qq, z0 : z0 + n, b : n * m : m] = per_state[qq]
            maps[qq, spec["u"] + b, n * m + qq * m + b] = 1.0
        if extra:
            x0 = spec["x0"][0]
            maps[qq, x0 : x0 + n, shared:] = per_state[qq]
    size = shared + extra * len(pairs)
    G = np.zeros((size, size))
    h = np.zeros(size)
    for segment, (u, y) in enumerate(pairs):
        Gw, hw, _ = modal.gram(lam, u, y, transients=bool(extra))
        idx = np.r_[np.arange(shared), shared + extra * segment + np.arange(extra)].astype(int)
        for qq in range(q):
            G[np.ix_(idx, idx)] += maps[qq].T @ Gw @ maps[qq]
            h[idx] += maps[qq].T @ hw[:, qq]
    theta = np.linalg.lstsq(G, h, rcond=None)[0]
    B = theta[: n * m].reshape(n, m)
    D = theta[n * m : shared].reshape(q, m)
    return B, D


@dataclass(frozen=True)
class SubspaceModel:
    """A discrete model identified by PO-MOESP.

    Attributes
    ----------
    A, B, C, D : ndarray
        Discrete realization in data units, shapes (n, n), (n, m), (q, n), (q, m).
    order : int
    singular_values : ndarray
        Singular values of L32 (scaled data), descending: the subspace's analogue of ERA's
        Hankel singular values.
    horizon : int
    observability : ndarray, shape (horizon x q, n)
        Extended observability matrix of the realization (scaled outputs).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    order: int
    singular_values: np.ndarray
    horizon: int
    observability: np.ndarray


#: Samples B and D are fitted on at most (10 min at 200 Hz): they enter the model linearly, and
#: from that many samples their error is far below that of the poles.
BD_SAMPLES = 120_000


def realize(
    fac: SubspaceFactor, pairs, order: int, U=None, sv=None, bd_samples: int = BD_SAMPLES
) -> SubspaceModel:
    """The model of ``order`` states from a factor and the data (for B and D, at most
    ``bd_samples`` samples: the first ones)."""
    if U is None or sv is None:
        U, sv = observability(fac)
    A, C = system_matrices(U, sv, order, fac.outputs)
    A, C, gamma = stable_part(A, C, U[:, :order] * np.sqrt(sv[:order]))
    scaled, budget = [], bd_samples
    for u, y in pairs:
        if budget <= 0:
            break
        k = min(u.shape[1], budget)
        scaled.append((u[:, :k] / fac.u_scale[:, None], y[:, :k] / fac.y_scale[:, None]))
        budget -= k
    B, D = input_matrices(A, C, scaled)
    # Undo the scaling: u = Su us, y = Sy ys.
    B = B / fac.u_scale[None, :]
    C = fac.y_scale[:, None] * C
    D = fac.y_scale[:, None] * D / fac.u_scale[None, :]
    return SubspaceModel(A, B, C, D, A.shape[0], sv, fac.horizon, gamma)


def stable_part(A: np.ndarray, C: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The invariant subspace of the poles inside the unit circle (ordered real Schur form).

    A pole at or outside the unit circle is no structural mode, and left in it would dominate
    the least-squares fit of B and D (its regressor grows as |lambda|^k over the record). The
    kept part is A_11 of the Schur form sorted inside-first, C Z_1 and gamma Z_1.
    """
    T, Z, inside = scipy.linalg.schur(A, output="real", sort="iuc")
    if inside == A.shape[0]:
        return A, C, gamma
    if inside == 0:
        raise IdentificationError("every pole of the subspace model is on or outside the unit circle")
    Z1 = Z[:, :inside]
    return T[:inside, :inside], C @ Z1, gamma @ Z1


def subspace(u, y, order: int, horizon: int | None = None) -> SubspaceModel:
    """Identify a discrete model of ``order`` states by PO-MOESP.

    Parameters
    ----------
    u : ndarray, shape (inputs, samples), or list of segments
        Inputs, detrended (e.g. N, V).
    y : ndarray, shape (outputs, samples), or list of segments
        Outputs, detrended (e.g. m).
    order : int
        Number of states.
    horizon : int, optional
        Past and future block rows; by default :func:`horizon_for` (order).

    Returns
    -------
    SubspaceModel

    Raises
    ------
    IdentificationError
        Bad data, too few samples for the horizon, or an order the horizon cannot hold.
    """
    pairs = segments(u, y)
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise IdentificationError(f"order must be a positive integer, got {order!r}")
    q = pairs[0][1].shape[0]
    horizon = horizon_for(int(order), q) if horizon is None else horizon
    fac = factor(pairs_u(pairs), pairs_y(pairs), horizon)
    return realize(fac, pairs, int(order))


def grade(A: np.ndarray, B: np.ndarray, C: np.ndarray, gamma: np.ndarray, dt: float):
    """Modes of a subspace model as :class:`acld_identification.era.EraMode`.

    EMAC here is the output side only (block row k of the data's observability subspace
    against the first one propagated by lambda^k, k where |lambda|^k = 0.1 or the last block);
    there is no controllability matrix, so ``emac_input`` is 1. MPC and shape come from the
    residues C_i B_i.
    """
    q = C.shape[0]
    rows = gamma.shape[0] // q
    lam, V = np.linalg.eig(A)
    Vinv = np.linalg.inv(V)
    Bm, Cm = Vinv @ B, C @ V
    gamma_m = gamma @ V
    with np.errstate(divide="ignore"):
        decay = np.log(era.EMAC_DECAY) / np.log(np.minimum(np.abs(lam), 1 - 1e-12))
    k_out = np.clip(np.round(decay), 1, rows - 1).astype(int)
    data = np.array([gamma_m[k * q : (k + 1) * q, i] for i, k in enumerate(k_out)]).T
    predicted = gamma_m[:q] * lam[None, :] ** k_out[None, :]
    emac = era._coherence(predicted, data)
    modes = []
    for i, eigenvalue in enumerate(lam):
        if not modal.is_mode(eigenvalue):  # real, or the lower member of a pair
            continue
        modes.append(era.grade_mode(eigenvalue, dt, float(emac[i]), 1.0, np.outer(Cm[:, i], Bm[i, :])))
    modes.sort(key=lambda mode: mode.frequency_hz)
    return modes


def stabilization(fac: SubspaceFactor, pairs, dt: float, orders, shape_samples: int = 5000, U=None, sv=None):
    """Modes for each model order from one factorization (for a stabilization diagram).

    B (for the shapes) is fitted on at most ``shape_samples`` samples per order. ``U`` and
    ``sv`` are :func:`observability` of ``fac`` when the caller has it already.

    Returns a list of (order, modes) with ``modes`` a list of EraMode.
    """
    if U is None or sv is None:
        U, sv = observability(fac)
    budget, short = shape_samples, []
    for u, y in pairs:
        if budget <= 0:
            break
        short.append((u[:, :budget] / fac.u_scale[:, None], y[:, :budget] / fac.y_scale[:, None]))
        budget -= short[-1][0].shape[1]
    out = []
    for order in orders:
        if order < 1 or order > U.shape[1] - fac.outputs or sv[order - 1] <= sv[0] * 1e-12:
            continue
        A, C = system_matrices(U, sv, int(order), fac.outputs)
        try:
            A, C, gamma = stable_part(A, C, U[:, :order] * np.sqrt(sv[:order]))
        except IdentificationError:
            continue
        B, _ = input_matrices(A, C, short)
        out.append((int(order), grade(A, B, C, gamma, dt)))
    return out
