"""Linear regression on a model's poles: the responses every input/output model shares once its
poles are fixed.

With the discrete poles lambda_e fixed, every output of a linear model is linear in its
residues, its feedthrough and its initial state:

    y(k) = sum_e sum_b Re(c_eb z_eb(k)) + D u(k) + sum_e Re(d_e lambda_e^k),
    z_eb(k) = sum_(j<k) lambda_e^(k-1-j) u_b(j)      (z_eb(0) = 0),

so a record is the product of a regressor matrix W (samples x columns) and coefficients. The
columns of W, per segment of data (:func:`layout`):

- for each input b, for each pole e: Re z_eb, and Im z_eb when lambda_e is complex;
- each input u_b (the feedthrough D);
- for each pole e: Re lambda_e^k, and Im lambda_e^k when complex (the initial state).

Poles are given once per conjugate pair (Im >= 0). :func:`gram` accumulates W^T W, W^T y and
y^T y in blocks of samples (the filters carry their state from block to block), so a long
record costs O(N c^2) flops and O(block c) memory, never a (samples x columns) matrix. The
subspace method fits B and D through it (:func:`acld_identification.subspace.input_matrices`),
and the output-error refinement (:mod:`acld_identification.refine`) moves the poles with W as
its variable-projection basis.

Data convention: u (inputs, samples), y (outputs, samples), data units.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from acld_core.linsys import SAMPLED_REAL_FLOOR, SAMPLED_REAL_FRACTION, is_mode_pole, is_real_pole

#: Samples per block of :func:`gram` (memory O(BLOCK x columns)).
BLOCK = 20000


def is_real(lam) -> bool | np.ndarray:
    """Whether discrete poles are real (to round-off): :func:`acld_core.linsys.is_real_pole`
    with the z-plane scale (``SAMPLED_REAL_FRACTION`` of ``max(SAMPLED_REAL_FLOOR, |z|)``).

    Parameters
    ----------
    lam : complex or array_like
        Discrete poles.

    Returns
    -------
    bool or ndarray of bool
    """
    return is_real_pole(lam, SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR)


def is_mode(lam) -> bool | np.ndarray:
    """Whether discrete poles are the upper member of a complex pair (each pair counted once):
    :func:`acld_core.linsys.is_mode_pole` with the z-plane scale of :func:`is_real`."""
    return is_mode_pole(lam, SAMPLED_REAL_FRACTION, SAMPLED_REAL_FLOOR)


def unique_poles(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eigen-decomposition of A with one pole per conjugate pair.

    Returns
    -------
    lam : ndarray, shape (e,), complex
        The real poles and the upper-half-plane member of each pair.
    index : ndarray of int, shape (e,)
        Their positions in the eigenvalues of A.
    V, Vinv : ndarray, shape (n, n), complex
        Eigenvectors of A and their inverse.
    """
    eig, V = np.linalg.eig(np.atleast_2d(A))
    keep = [i for i, value in enumerate(eig) if is_real(value) or is_mode(value)]
    index = np.array(keep, dtype=int)
    lam = eig[index].astype(complex)
    lam[[is_real(v) for v in lam]] = lam[[is_real(v) for v in lam]].real
    return lam, index, V, np.linalg.inv(V)


def widths(lam: np.ndarray) -> np.ndarray:
    """Real columns per pole: 1 for a real pole, 2 for a pair."""
    return np.array([1 if is_real(v) else 2 for v in lam], dtype=int)


def layout(lam: np.ndarray, inputs: int, transients: bool = True) -> dict:
    """Column offsets of W: ``z`` (inputs, poles) first column of each (input, pole) response,
    ``u`` first feedthrough column, ``x0`` (poles,) first initial-state column, ``columns``."""
    w = widths(lam)
    n = int(w.sum())
    starts = np.concatenate([[0], np.cumsum(w)[:-1]])
    z = np.array([[b * n + starts[e] for e in range(lam.size)] for b in range(inputs)], dtype=int)
    u0 = n * inputs
    x0 = u0 + inputs + starts
    columns = u0 + inputs + (n if transients else 0)
    return {"z": z, "u": u0, "x0": x0 if transients else None, "columns": columns, "states": n}


def _chunk(lam, u, k0, zi, spec, transients, derivative=None):
    """Columns of W for samples k0..k0+len-1 of one segment; updates the filter states ``zi``."""
    m, N = u.shape
    W = np.empty((N, spec["columns"]))
    for e, value in enumerate(lam):
        z, zi[e] = lfilter([0.0, 1.0], [1.0, -value], u, axis=1, zi=zi[e])
        for b in range(m):
            c = spec["z"][b, e]
            W[:, c] = z[b].real
            if not is_real(value):
                W[:, c + 1] = z[b].imag
    W[:, spec["u"] : spec["u"] + m] = u.T
    if transients:
        W[:, spec["x0"][0] :] = powers(lam, N, k0)
    return W


def powers(lam: np.ndarray, samples: int, k0: int = 0) -> np.ndarray:
    """Re lambda_e^k (and Im for a pair), k = k0..k0+samples-1: shape (samples, states).

    A power below e^-46 (1e-20) of its start is set to zero: a free response that small is
    below the round-off of any record's regression, and a lightly damped pole need not be
    raised to every power of a long record.
    """
    out = np.zeros((samples, int(widths(lam).sum())))
    c = 0
    for value in lam:
        pair = not is_real(value)
        size = abs(value)
        k_end = samples + k0 if size >= 1 else min(samples + k0, int(-46.0 / np.log(max(size, 1e-300))) + 1)
        if k_end > k0:
            p = np.exp(np.arange(k0, k_end) * np.log(complex(value)))
            out[: k_end - k0, c] = p.real
            if pair:
                out[: k_end - k0, c + 1] = p.imag
        c += 2 if pair else 1
    return out


def state_maps(
    C: np.ndarray, lam: np.ndarray, index: np.ndarray, V: np.ndarray, Vinv: np.ndarray
) -> np.ndarray:
    """Per output, the map from a pole's real columns to the state coordinates.

    For a state direction a, C A^k e_a = sum_e Re(w_e co_ea lambda_e^k) with co_ea = (C V)_qe
    (V^-1)_ea and w_e = 2 for a pair (its conjugate adds the same), 1 for a real pole. So a signal
    s_a(k) = Re(sum_e co_ea r_e(k)) (r_e a pole's complex response, Re/Im in two columns) is
    ``maps[q] @ [Re r; Im r]`` per column pair. Returns shape (outputs, states, n) with row
    2 e (Re) and 2 e + 1 (Im) of pair e, one row of a real pole.
    """
    CV = np.atleast_2d(C) @ V
    q, n = CV.shape[0], V.shape[0]
    out = np.zeros((q, int(widths(lam).sum()), n))
    for qq in range(q):
        r = 0
        for e, i in enumerate(index):
            co = CV[qq, i] * Vinv[i]
            if is_real(lam[e]):
                out[qq, r] = co.real
                r += 1
            else:
                out[qq, r] = 2.0 * co.real
                out[qq, r + 1] = -2.0 * co.imag
                r += 2
    return out


def regressors(lam: np.ndarray, u: np.ndarray, transients: bool = True) -> np.ndarray:
    """W of one segment, shape (samples, columns) (see the module docstring)."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    spec = layout(lam, u.shape[0], transients)
    zi = [np.zeros((u.shape[0], 1), dtype=complex) for _ in lam]
    return _chunk(lam, u, 0, zi, spec, transients)


def gram(lam: np.ndarray, u: np.ndarray, y: np.ndarray, transients: bool = True, block: int = BLOCK):
    """W^T W, W^T y^T and y y^T of one segment, accumulated over blocks of ``block`` samples.

    Parameters
    ----------
    lam : ndarray, shape (e,), complex
        Poles, one per conjugate pair (:func:`unique_poles`).
    u : ndarray, shape (inputs, samples)
    y : ndarray, shape (outputs, samples)
    transients : bool
        Include the initial-state columns.
    block : int
        Samples per block.

    Returns
    -------
    G : ndarray, shape (columns, columns)
    h : ndarray, shape (columns, outputs)
    yy : ndarray, shape (outputs, outputs)
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    y = np.atleast_2d(np.asarray(y, dtype=float))
    m, N = u.shape
    spec = layout(lam, m, transients)
    c = spec["columns"]
    G, h = np.zeros((c, c)), np.zeros((c, y.shape[0]))
    zi = [np.zeros((m, 1), dtype=complex) for _ in lam]
    for k0 in range(0, N, block):
        k1 = min(N, k0 + block)
        W = _chunk(lam, u[:, k0:k1], k0, zi, spec, transients)
        G += W.T @ W
        h += W.T @ y[:, k0:k1].T
    return G, h, y @ y.T
