"""Observer/Kalman filter identification (OKID): system Markov parameters from input/output data.

The data are fitted by an ARX model, the observer (Kalman filter, for noisy data) form of the
system,

    y(k) = D u(k) + sum_{i=1..p} [Ybar1_i  Ybar2_i] [u(k-i); y(k-i)],

whose coefficients are the observer Markov parameters Ybar1_i = C Abar^(i-1) (B + M D) and
Ybar2_i = -C Abar^(i-1) M, Abar = A + M C. The system Markov parameters follow by

    Y_0 = D,   Y_k = Ybar1_k + Ybar2_k D + sum_{i=1..k-1} Ybar2_i Y_(k-i)     (Ybar_k = 0, k > p)

(the ``Ybar2_k D`` term is the one a known public implementation drops). The observer order p
is chosen from the data by the Bayesian information criterion over 1..p_max: all orders come out
of one QR factorization of the lagged regressor (nested least squares), accumulated over row
blocks (TSQR), so memory stays bounded for hour-long records.

Data convention: arrays of shape (channels, samples); several contiguous segments (a record
split at gaps) may be given as lists, rows never straddle a segment boundary. Units are those
of the data; Markov parameters are in output units per input unit.

References
----------
J.-N. Juang, M. Phan, L. G. Horta, R. W. Longman, "Identification of observer/Kalman filter
Markov parameters: theory and experiments", J. Guidance, Control, and Dynamics 16(2), 1993.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.linalg
from numpy.lib.stride_tricks import sliding_window_view

from acld_identification.errors import IdentificationError
from acld_identification.segments import pairs_u, pairs_y, segments, unit_rms_scales

#: Mean-square one-step residual (of unit-RMS scaled outputs) below which a fit is exact.
EXACT_FIT = 1e-20
#: Above this many regression rows the Gram matrix and its Cholesky factor replace TSQR.
GRAM_ROWS = 200_000
#: Rows per block of the TSQR accumulation (memory ~ rows x columns x 8 bytes).
BLOCK_ROWS = 32768


@dataclass(frozen=True)
class OkidResult:
    """System Markov parameters identified by OKID, with the observer fit's diagnostics.

    Attributes
    ----------
    markov : ndarray, shape (n_markov + 1, outputs, inputs)
        Y_0 = D, Y_1 = C B, Y_2 = C A B, ...
    observer_order : int
        Number of observer Markov parameters p actually used.
    observer_markov : ndarray, shape (p, outputs, inputs + outputs)
        [Ybar1_i, Ybar2_i] for i = 1..p.
    orders : ndarray of int, shape (k,)
        Observer orders that were compared.
    criterion : ndarray, shape (k,)
        Bayesian information criterion of each (lower is better).
    residual_rms : ndarray, shape (outputs,)
        RMS one-step prediction error of the observer at the chosen order (output units).
    rows : int
        Number of regression equations.
    exact : bool
        The observer reproduces the data to round-off (noise-free data).
    """

    markov: np.ndarray
    observer_order: int
    observer_markov: np.ndarray
    orders: np.ndarray
    criterion: np.ndarray
    residual_rms: np.ndarray
    rows: int
    exact: bool = False


def _regressor(u: np.ndarray, y: np.ndarray, p: int, start: int, stop: int) -> np.ndarray:
    """Rows k = start..stop-1 of [u(k), v(k-1), ..., v(k-p), y(k)] with v = [u; y]; shape (rows, c+q)."""
    m, q = u.shape[0], y.shape[0]
    v = np.vstack([u, y])
    rows = stop - start
    out = np.empty((rows, m + p * (m + q) + q))
    out[:, :m] = u[:, start:stop].T
    for i in range(1, p + 1):
        columns = slice(m + (i - 1) * (m + q), m + i * (m + q))
        out[:, columns] = v[:, start - i : stop - i].T
    out[:, -q:] = y[:, start:stop].T
    return out


def okid(
    u,
    y,
    n_markov: int,
    observer_order: int | None = None,
    max_observer_order: int = 40,
    progress=None,
) -> OkidResult:
    """Identify system Markov parameters from input/output data by OKID.

    Parameters
    ----------
    u : ndarray, shape (inputs, samples), or list of such segments
        Inputs (e.g. speaker force in N, control voltage in V), detrended.
    y : ndarray, shape (outputs, samples), or list of such segments
        Outputs (e.g. tip displacement in m), detrended, sampled with ``u``.
    n_markov : int
        Number of system Markov parameters after D to return (Y_1..Y_n_markov).
    observer_order : int, optional
        Observer order p. By default chosen by the Bayesian information criterion in
        1..``max_observer_order``.
    max_observer_order : int
        Largest p considered when choosing.
    progress : callable, optional
        Called with the number of rows processed after each block (for a progress bar).

    Returns
    -------
    OkidResult

    Raises
    ------
    IdentificationError
        Bad shapes, non-finite data, or fewer equations than unknowns.
    """
    pairs = segments(u, y)
    m, q = pairs[0][0].shape[0], pairs[0][1].shape[0]
    if not isinstance(n_markov, (int, np.integer)) or n_markov < 1:
        raise IdentificationError(f"n_markov must be a positive integer, got {n_markov!r}")
    if observer_order is not None and (
        not isinstance(observer_order, (int, np.integer)) or observer_order < 1
    ):
        raise IdentificationError(
            f"observer_order must be a positive integer or None, got {observer_order!r}"
        )
    if not isinstance(max_observer_order, (int, np.integer)) or max_observer_order < 1:
        raise IdentificationError(
            f"max_observer_order must be a positive integer, got {max_observer_order!r}"
        )
    p_max = int(observer_order if observer_order is not None else max_observer_order)
    columns = m + p_max * (m + q)
    rows = sum(max(0, seg_u.shape[1] - p_max) for seg_u, _ in pairs)
    if rows < 2 * columns:
        if observer_order is None and max_observer_order > 1:
            usable = max(seg_u.shape[1] for seg_u, _ in pairs)
            suggested = max(1, min(max_observer_order, (usable // 3) // (m + q)))
            if suggested < max_observer_order:
                return okid(pairs_u(pairs), pairs_y(pairs), n_markov, None, suggested, progress)
        raise IdentificationError(
            f"{rows} regression rows for {columns} unknowns (observer order {p_max}): at least "
            f"{2 * columns + p_max} samples are needed, {sum(seg_u.shape[1] for seg_u, _ in pairs)} "
            "given; record more samples or lower the observer order"
        )

    # Scale channels to unit RMS for conditioning; undone on the Markov parameters.
    u_scale, y_scale = unit_rms_scales(pairs)

    R = _triangular_factor(pairs, u_scale, y_scale, p_max, columns + q, rows, progress)

    # Nested least squares: residual of the first j regressors = trailing rows of R's y columns.
    Ryy_tail = R[:, columns:]
    orders = np.arange(1, p_max + 1) if observer_order is None else np.array([p_max])
    criterion = np.empty(orders.size)
    for index, p in enumerate(orders):
        j = m + p * (m + q)
        tail = Ryy_tail[j:]
        rss = tail.T @ tail / rows
        if np.max(np.diag(rss)) < EXACT_FIT:  # noise-free data: the smallest exact order wins
            criterion[index] = -np.inf
            continue
        sign, logdet = np.linalg.slogdet(rss)
        criterion[index] = rows * (logdet if sign > 0 else np.log(EXACT_FIT)) + q * j * np.log(rows)
    if observer_order is None:
        exact = np.flatnonzero(np.isneginf(criterion))
        p = int(orders[exact[0]]) if exact.size else int(orders[int(np.argmin(criterion))])
    else:
        p = p_max
    j = m + p * (m + q)
    R11 = R[:j, :j]
    # Minimum-norm least squares: for noise-free data and p above the minimal order the
    # regression is exact but not unique, and every exact solution yields the same Y_k.
    theta, *_ = np.linalg.lstsq(R11, R[:j, columns:], rcond=1e-12)  # (j, q)
    residual = R[j:, columns:]
    residual_rms = np.sqrt(np.sum(residual**2, axis=0) / rows) * y_scale

    # Observer Markov parameters in physical units.
    unscale_u = y_scale[:, None] / u_scale[None, :]  # (q, m)
    unscale_y = y_scale[:, None] / y_scale[None, :]  # (q, q)
    D = theta[:m].T * unscale_u
    observer = np.empty((p, q, m + q))
    for i in range(1, p + 1):
        block = theta[m + (i - 1) * (m + q) : m + i * (m + q)].T
        observer[i - 1, :, :m] = block[:, :m] * unscale_u
        observer[i - 1, :, m:] = block[:, m:] * unscale_y
    markov = system_markov(D, observer, n_markov)
    return OkidResult(
        markov=markov,
        observer_order=p,
        observer_markov=observer,
        orders=orders,
        criterion=criterion,
        residual_rms=residual_rms,
        rows=rows,
        exact=bool(np.max(residual_rms / y_scale) ** 2 < EXACT_FIT),
    )


def _triangular_factor(pairs, u_scale, y_scale, p_max, width, rows, progress) -> np.ndarray:
    """Upper-triangular R (width x width) with R^T R = X^T X for the augmented regressor X.

    Up to GRAM_ROWS rows: TSQR (Householder QR of [R; next block], LAPACK through scipy), which
    keeps noise-free fits at round-off. Beyond: the Gram matrix from lagged correlations
    (:func:`lagged_gram`, O(n p) instead of O(n p^2)) and its Cholesky factor; with that much
    data the noise is far above the squared condition number's round-off. A Gram matrix that
    is not positive definite falls back to TSQR.
    """
    use_gram = rows > GRAM_ROWS
    R = np.zeros((0, width))
    G = np.zeros((width, width)) if use_gram else None
    for seg_u, seg_y in pairs:
        us, ys = seg_u / u_scale[:, None], seg_y / y_scale[:, None]
        n = us.shape[1]
        if use_gram:
            if n > p_max:
                G += lagged_gram(us, ys, p_max)
                if progress is not None:
                    progress(n - p_max)
            continue
        for start in range(p_max, n, BLOCK_ROWS):
            stop = min(n, start + BLOCK_ROWS)
            block = _regressor(us, ys, p_max, start, stop)
            stacked = np.empty((R.shape[0] + block.shape[0], width), order="F")
            stacked[: R.shape[0]] = R
            stacked[R.shape[0] :] = block
            R = scipy.linalg.qr(stacked, mode="r", overwrite_a=True, check_finite=False)[0]
            R = R[: min(R.shape)]
            if progress is not None:
                progress(stop - start)
    if use_gram:
        try:
            return scipy.linalg.cholesky(G, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return _triangular_factor(pairs, u_scale, y_scale, p_max, width, 0, None)
    if R.shape[0] < width:
        R = np.vstack([R, np.zeros((width - R.shape[0], width))])
    return R


def lagged_gram(u: np.ndarray, y: np.ndarray, p: int) -> np.ndarray:
    """X^T X of the augmented regressor of :func:`_regressor` (rows k = p..n-1), in O(n p).

    Every entry is a lagged product sum sum_k v_a(k - L1) v_b(k - L2). Over every k (the
    signals zero outside the record) it is the full correlation of channels a and b at lag
    L2 - L1 (:func:`lag_products`); the rows k = 0..p-1 and n..n+p-1 that this adds are
    formed (2 p rows of the zero-padded regressor) and their products subtracted. Exact up to
    round-off; no regressor matrix of the record is formed.
    """
    m, q = u.shape[0], y.shape[0]
    v = np.vstack([u, y])
    # Column -> (channel, lag) in the order of _regressor.
    spec = [(a, 0) for a in range(m)]
    for i in range(1, p + 1):
        spec.extend((c, i) for c in range(m + q))
    spec.extend((m + b, 0) for b in range(q))
    channel = np.array([a for a, _ in spec])
    lag = np.array([i for _, i in spec])
    corr = lag_products(v, p)  # corr[d, a, b] = sum_t v_a(t) v_b(t - d)
    d = lag[None, :] - lag[:, None]
    ahead = d >= 0
    first = np.where(ahead, channel[:, None], channel[None, :])  # the channel of the later sample
    G = corr[np.abs(d), first, np.where(ahead, channel[None, :], channel[:, None])]
    zeros_u, zeros_y = np.zeros((m, p)), np.zeros((q, p))
    head = _regressor(np.hstack([zeros_u, u[:, :p]]), np.hstack([zeros_y, y[:, :p]]), p, p, 2 * p)
    tail = _regressor(np.hstack([u[:, -p:], zeros_u]), np.hstack([y[:, -p:], zeros_y]), p, p, 2 * p)
    G = G - head.T @ head - tail.T @ tail
    return np.triu(G) + np.triu(G, 1).T  # exactly symmetric, from the entries of lag L2 >= L1


#: Length of :func:`lag_products`' transforms (short: cheap; a few times the lags: little
#: of each transform spent on the overlap).
LAG_TRANSFORM = 4096


def lag_products(v: np.ndarray, p: int) -> np.ndarray:
    """corr[d, a, b] = sum_t v_a(t) v_b(t - d) over t = d..n-1, lags d = 0..p.

    Parameters
    ----------
    v : ndarray, shape (channels, n)
        Signals (any units; the result is in their products' units).
    p : int
        Largest lag (samples).

    Returns
    -------
    ndarray, shape (p + 1, channels, channels)

    Notes
    -----
    Up to 16 transforms' worth of samples: one matrix product per lag. Beyond, the record is
    cut into blocks of ``size - p`` samples (``size`` = ``LAG_TRANSFORM`` or more for long lags),
    each correlated by FFT with itself and the p samples before it (one batched transform per
    channel, the cross spectra summed over the blocks before one inverse per channel pair):
    the same sums to round-off (2.5e-15 of the channels' energy on an hour at 200 Hz) in a
    quarter of the time, since 3 x 3 products per lag are too small for the matrix product
    to run at speed.
    """
    c, n = v.shape
    size = max(LAG_TRANSFORM, scipy.fft.next_fast_len(4 * (p + 1), real=True))
    if n <= 16 * size:
        return np.array([v[:, d:] @ v[:, : n - d].T for d in range(p + 1)])
    block = size - p
    count = -(-n // block)
    x = np.zeros((c, count * block))
    x[:, :n] = v
    # past[b, k, j] = v_b(k block - p + j), j = 0..size-1 (zero before the record)
    padded = np.zeros((c, p + count * block))
    padded[:, p : p + n] = v
    past = sliding_window_view(padded, size, axis=1)[:, ::block]
    X = scipy.fft.rfft(x.reshape(c, count, block), size, axis=2)
    Y = scipy.fft.rfft(past, size, axis=2)
    spectra = np.einsum("akf,bkf->abf", np.conj(X), Y)
    # r[a, b, k] = sum_t v_a(t) v_b(t - p + k): lag d = p - k
    r = scipy.fft.irfft(spectra, size, axis=2)[:, :, : p + 1]
    return np.ascontiguousarray(r[:, :, ::-1].transpose(2, 0, 1))


def system_markov(D: np.ndarray, observer_markov: np.ndarray, n_markov: int) -> np.ndarray:
    """System Markov parameters from observer Markov parameters.

    Parameters
    ----------
    D : ndarray, shape (outputs, inputs)
    observer_markov : ndarray, shape (p, outputs, inputs + outputs)
        [Ybar1_i, Ybar2_i], i = 1..p (Ybar2_i multiplies y(k-i) in the regression).
    n_markov : int
        Number of parameters after D.

    Returns
    -------
    ndarray, shape (n_markov + 1, outputs, inputs)
        Y_0 = D, Y_1, ..., Y_n_markov.
    """
    D = np.atleast_2d(np.asarray(D, dtype=float))
    q, m = D.shape
    observer_markov = np.asarray(observer_markov, dtype=float)
    if observer_markov.ndim != 3 or observer_markov.shape[1:] != (q, m + q):
        raise IdentificationError(
            f"observer_markov must have shape (p, {q}, {m + q}), got {observer_markov.shape}"
        )
    p = observer_markov.shape[0]
    Y1, Y2 = observer_markov[:, :, :m], observer_markov[:, :, m:]
    markov = np.zeros((n_markov + 1, q, m))
    markov[0] = D
    for k in range(1, n_markov + 1):
        value = Y1[k - 1] + Y2[k - 1] @ D if k <= p else np.zeros((q, m))
        lags = min(k - 1, p)
        if lags:  # sum over i = 1..lags of Y2[i - 1] @ markov[k - i]
            value = value + np.einsum("iab,ibc->ac", Y2[:lags], markov[k - 1 : k - 1 - lags : -1])
        markov[k] = value
    return markov
