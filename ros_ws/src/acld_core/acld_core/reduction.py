"""Model reduction and system norms: modal and balanced truncation, sampled and exact H-inf norms.

Continuous-time models as (A, B, C, D) arrays, frequencies in Hz. SLICOT (AB13DD, AB09*) is
reached through :mod:`acld_core.slicot`; the model type and responses are in
:mod:`acld_core.linsys`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from acld_core import slicot
from acld_core.errors import LinearSystemError
from acld_core.linsys import Matrices, fast_response, normalize_abcd


def modal_truncation(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, max_frequency_hz: float
) -> Matrices:
    """Keep the poles with ``|p| < 2 pi max_frequency_hz`` (continuous time), DC-matched.

    The real Schur form is ordered slow-first, the slow and fast blocks are decoupled with a
    Sylvester equation, and the fast block is residualized (its static gain ``-C_f A_f^-1 B_f``
    is added to D), so the steady-state response is exact and the kept poles are the plant's
    own. Cheap (one Schur decomposition) and well conditioned, this is how a finite-element
    model with poles up to MHz is brought to the band that matters at 200 Hz sampling before
    the sampled design plant is formed.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
        Continuous time.
    max_frequency_hz : float
        Poles faster than this (Hz) are residualized.

    Returns
    -------
    A, B, C, D : ndarray
        The kept model: shapes (k, k), (k, m), (p, k), (p, m), k the poles kept.

    Raises
    ------
    LinearSystemError
        A bad frequency, or unstable poles above it (they cannot be residualized).
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    if not (math.isfinite(max_frequency_hz) and max_frequency_hz > 0):
        raise LinearSystemError(
            f"max_frequency_hz must be a positive frequency in Hz, got {max_frequency_hz!r}"
        )
    # Diagonal similarity scaling first: finite-element models mix entries of 1 and 1e12.
    balanced, (scale, perm) = scipy.linalg.matrix_balance(A, separate=True)
    similarity = np.eye(A.shape[0])[:, perm] * scale
    B = np.linalg.solve(similarity, B)
    C = np.asarray(C @ similarity)
    limit = 2 * math.pi * max_frequency_hz
    T, Z, k = scipy.linalg.schur(balanced, output="real", sort=lambda re, im: math.hypot(re, im) < limit)
    n = A.shape[0]
    if k == n:
        return np.asarray(balanced), B, C, D
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    # [I X; 0 I] block-diagonalizes T when T11 X - X T22 = -T12.
    X = scipy.linalg.solve_sylvester(T11, -T22, -T12)
    Bz = Z.T @ B
    Cz = C @ Z
    B1 = Bz[:k] - X @ Bz[k:]
    B2 = Bz[k:]
    C1 = Cz[:, :k]
    C2 = Cz[:, k:] + Cz[:, :k] @ X
    if np.any(np.linalg.eigvals(T22).real >= 0):
        raise LinearSystemError(
            f"the plant has unstable poles above {max_frequency_hz} Hz: cannot residualize them"
        )
    D_new = D - C2 @ np.linalg.solve(T22, B2)
    return T11, B1, C1, D_new


def sweep_norm(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, points: int = 300) -> float:
    """Largest singular value over a frequency grid (continuous time); inf when unstable.

    The grid is log-spaced from 1e-3 to 1e5 rad/s with the frequencies of the lightly damped
    poles added, where peaks sit. It bounds the H-infinity norm from below; the search uses it
    as a cheap screen and the final design is checked with AB13DD (:func:`hinf_norm`).

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    points : int
        Log-spaced grid points.

    Returns
    -------
    float
        The largest singular value on the grid (outputs per input), or inf.
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    poles = np.linalg.eigvals(A)
    if poles.size and np.max(poles.real) >= 0:
        return math.inf
    omega = np.concatenate([np.logspace(-3, 5, points), np.abs(poles.imag[poles.imag > 0])])
    response = fast_response(A, B, C, D, omega / (2 * math.pi))
    return float(np.max(np.linalg.svd(np.moveaxis(response, 2, 0), compute_uv=False)))


def hinf_norm(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, dt: float = 0.0, tol: float = 1e-8
) -> float:
    """H-infinity norm (SLICOT AB13DD, relative accuracy ``tol``); inf when unstable.

    Parameters
    ----------
    A, B, C, D : array_like
        Shapes (n, n), (n, m), (p, n), (p, m).
    dt : float
        0 for continuous time, else the sample period in s.
    tol : float
        Relative accuracy of the norm.

    Returns
    -------
    float
        The norm (outputs per input), or inf for an unstable A.
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    poles = np.linalg.eigvals(A)
    if (dt > 0 and np.any(np.abs(poles) >= 1)) or (dt == 0 and np.any(poles.real >= 0)):
        return math.inf
    return slicot.peak_gain(A, B, C, D, discrete=dt > 0, tol=tol).gain


def balanced_truncation(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    order: int | None,
    rel_tol: float = 1e-7,
    balanced: bool = False,
) -> tuple[Matrices, np.ndarray]:
    """Square-root balanced truncation (SLICOT AB09AD/AB09MD).

    ``balanced=False`` uses the balancing-free variant (JOB='N', the Schur method of Safonov
    and Chiang in Varga's square-root form), numerically the safest for reducing controllers;
    ``balanced=True`` (JOB='B') returns balanced coordinates, the best scaled realization to
    hand to the synthesis. Both give the same transfer function. Unstable poles are kept
    (AB09MD separates them first). ``order`` None keeps the states whose Hankel singular
    value exceeds ``rel_tol`` times the largest.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
        Continuous time.
    order : int or None
        States to keep; None chooses by ``rel_tol``.
    rel_tol : float
        Relative Hankel singular value below which states are dropped (``order`` None).
    balanced : bool
        Return balanced coordinates (JOB='B') instead of the balancing-free form.

    Returns
    -------
    (A, B, C, D), hsv
        The reduced matrices and the Hankel singular values of the stable part, descending.
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    n = A.shape[0]
    unstable = int(np.sum(np.linalg.eigvals(A).real >= 0))
    if order is not None and order >= n and not balanced:
        return (A, B, C, D), np.array([])
    if unstable and order is not None and order < unstable:
        raise LinearSystemError(f"cannot reduce to order {order}: the system has {unstable} unstable poles")

    def run(nr: int) -> slicot.BalancedReduction:
        return slicot.balanced_reduction(A, B, C, nr, balanced=balanced, unstable=unstable, tol=0.0)

    if order is None and balanced and not unstable:
        # Balanced coordinates are ordered by Hankel singular value: truncate by slicing.
        full = run(n)
        hsv = full.hankel_singular_values
        nr = min(full.order, max(1, int(np.sum(hsv > rel_tol * hsv[0]))))
        reduced = (full.A[:nr, :nr], full.B[:nr, :], full.C[:, :nr], D)
    else:
        if order is None:
            hsv = run(n).hankel_singular_values
            order = unstable + max(1, int(np.sum(hsv > rel_tol * hsv[0]))) if hsv.size else n
        result = run(order)
        hsv = result.hankel_singular_values
        reduced = (result.A, result.B, result.C, D)
    return normalize_abcd(*reduced), np.asarray(hsv)
