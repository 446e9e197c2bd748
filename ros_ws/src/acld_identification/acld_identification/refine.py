"""Output-error refinement of the modal parameters, and their 95 % intervals.

The subspace (or OKID-ERA) model gives each mode's discrete pole. With the poles fixed, the
simulated output is linear in the residues, the feedthrough and the initial state (the modal
basis W of :mod:`acld_identification.modal`); so the output error

    V(theta) = || y - W(theta) beta(theta) ||^2,   beta(theta) = W(theta)^+ y,

is a function of the modal parameters theta alone (variable projection, Golub and Pereyra),
theta = (f_e, log zeta_e) per oscillatory mode (Hz, dimensionless; real poles stay fixed).
Starting from the first estimate, Gauss-Newton (``scipy.optimize.least_squares``, the
Kaufman form of the Jacobian: J_j = -(I - P_W) (dW/dtheta_j) beta, with dz/dlambda one more
pass of the same first-order filter) minimizes it. For white measurement noise and measured
inputs in open loop this is the maximum-likelihood estimate of the poles: the subspace
estimate is consistent but not efficient, and its damping of close or weakly excited modes
scatters more.

Intervals: the sandwich covariance of theta with the scores summed over ``BLOCKS`` contiguous
blocks of samples (a cluster-robust estimate: residuals correlated within a block, as those of
modes left out of the model are, do not make it too narrow),

    cov = K / (K - 1) H^-1 (sum_k g_k g_k^T) H^-1,   H = J^T J,   g_k = J_k^T r_k,

and theta_hat -/+ t(0.975, K - 1) sqrt(diag(cov)): frequency on a linear scale, damping on a
log scale (the parameter is log zeta; the interval is multiplicative).

The refinement is refused (the first estimate stands) when it does not converge, when a mode
leaves the admissible range (0 < zeta < 0.5, below 0.9 x Nyquist) or moves by more than 5 % in
frequency (it would have become another mode), and in closed loop (the output error is biased
when the input depends on the noise; the caller does not ask for it there).

Long records: the cost is O(iterations x N x columns^2), so beyond ``MAX_SAMPLES`` samples
(10 min at 200 Hz) the refinement is not run (None): the subspace estimate from the whole of a
longer record is already more accurate than the output error on a part of it.

References
----------
G. H. Golub, V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least squares
problems whose variables separate", SIAM J. Numer. Anal. 10(2), 1973.
L. Ljung, System Identification: Theory for the User, 2nd ed., Prentice Hall, 1999, ch. 9.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import least_squares
from scipy.signal import lfilter
from scipy.stats import t as student_t

from acld_core.contract import INTERVAL_LEVEL
from acld_core.linsys import sampled_poles_to_s
from acld_identification import modal
from acld_identification.errors import IdentificationError
from acld_identification.segments import unit_rms_scales

#: Contiguous blocks of samples for the sandwich covariance.
BLOCKS = 20
#: Longest identification data (samples) refined (10 min at 200 Hz).
MAX_SAMPLES = 120_000
#: A refined mode may move this far (relative frequency) from its first estimate.
MAX_SHIFT = 0.05
#: A mode is significant in the output error when samples x outputs x snr^2 (the drop of the
#: scaled output error it accounts for, in units of the residual variance) exceeds this: a
#: pole that fits only noise accounts for about its number of parameters (chi-square, a few
#: degrees of freedom; 50 is beyond p = 1e-6 for 10 of them).
SIGNIFICANT = 50.0
NOT_SIGNIFICANT = "insignificant in the output error"


@dataclass(frozen=True)
class Refined:
    """The output-error estimate.

    Attributes
    ----------
    A, B, C, D : ndarray
        Discrete realization in data units (real block-diagonal: one 2 x 2 block per mode,
        then the real poles), shapes (n, n), (n, m), (q, n), (q, m).
    start_poles : ndarray, shape (modes,), complex
        The first estimate's oscillatory poles (upper half plane).
    poles : ndarray, shape (modes,), complex
        Refined discrete poles, in the order of ``start_poles``.
    frequency_hz, damping_ratio : ndarray, shape (modes,)
    intervals : ndarray, shape (modes, 2, 2)
        95 % intervals [frequency (Hz), damping] x [low, high].
    cost_start, cost : float
        Output-error sum of squares (scaled data) at the first estimate and at the optimum.
    snr : ndarray, shape (modes,)
        Per mode: RMS of its forced response over the RMS of the output error (largest over
        the outputs), on the data used.
    samples : int
        Samples used (all of the data given).
    iterations : int
        Function evaluations of the optimizer.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    start_poles: np.ndarray
    poles: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    intervals: np.ndarray
    cost_start: float
    cost: float
    snr: np.ndarray
    samples: int
    iterations: int

    def significant(self, index: int) -> bool:
        """Whether mode ``index`` accounts for more of the output than noise would (SIGNIFICANT)."""
        return bool(self.samples * self.snr[index] ** 2 > SIGNIFICANT)


def _pole(f: float, log_zeta: float, dt: float) -> tuple[complex, complex, complex]:
    """Discrete pole of (f Hz, log zeta) and its derivatives d lambda / d f, d lambda / d log zeta."""
    zeta = math.exp(log_zeta)
    w = 2 * math.pi * f
    root = math.sqrt(max(1.0 - zeta * zeta, 1e-12))
    s = w * complex(-zeta, root)
    lam = complex(np.exp(s * dt))
    ds_df = s / f
    ds_dlz = zeta * w * complex(-1.0, -zeta / root)
    return lam, lam * dt * ds_df, lam * dt * ds_dlz


class _Problem:
    """Residuals and Kaufman Jacobian of the variable-projection output error."""

    def __init__(self, pairs, dt: float, fixed: np.ndarray):
        self.pairs = pairs
        self.dt = dt
        self.fixed = np.asarray(fixed, dtype=complex)  # real poles, not optimized
        self.m = pairs[0][0].shape[0]
        self.q = pairs[0][1].shape[0]
        self.lengths = [u.shape[1] for u, _ in pairs]
        self.Y = np.vstack([y.T for _, y in pairs])  # (N, q)
        self._key = None

    def _lam(self, theta):
        modes = theta.size // 2
        out = [_pole(theta[2 * e], theta[2 * e + 1], self.dt) for e in range(modes)]
        lam = np.array([o[0] for o in out] + list(self.fixed), dtype=complex)
        return lam, out

    def evaluate(self, theta):
        key = theta.tobytes()
        if key == self._key:
            return self._cache
        lam, derivs = self._lam(theta)
        spec = modal.layout(lam, self.m, transients=True)
        shared = spec["u"] + self.m
        per_seg = spec["columns"] - shared
        S = len(self.pairs)
        W = np.zeros((sum(self.lengths), shared + per_seg * S))
        responses = []  # per segment: complex z (poles, m, N)
        row = 0
        for seg, (u, _) in enumerate(self.pairs):
            N = u.shape[1]
            Ws = modal.regressors(lam, u, transients=True)
            W[row : row + N, :shared] = Ws[:, :shared]
            W[row : row + N, shared + seg * per_seg : shared + (seg + 1) * per_seg] = Ws[:, shared:]
            responses.append(row)
            row += N
        Q, R = np.linalg.qr(W)
        beta = scipy.linalg.solve_triangular(R, Q.T @ self.Y, check_finite=False) if R.size else None
        if not np.all(np.isfinite(beta)):
            beta = np.linalg.lstsq(W, self.Y, rcond=None)[0]
        resid = self.Y - W @ beta
        self._key, self._cache = key, (lam, derivs, spec, shared, per_seg, Q, beta, resid)
        self._W = W
        return self._cache

    def snr(self, theta) -> np.ndarray:
        """Per oscillatory mode: RMS of its forced response / RMS of the residual (max over outputs)."""
        lam, _, spec, _, _, _, beta, resid = self.evaluate(theta)
        noise = np.sqrt(np.mean(resid**2, axis=0))
        out = []
        for e in range(theta.size // 2):
            cols = np.concatenate([[spec["z"][b, e], spec["z"][b, e] + 1] for b in range(self.m)])
            part = self._W[:, cols] @ beta[cols]
            out.append(float(np.max(np.sqrt(np.mean(part**2, axis=0)) / np.maximum(noise, 1e-300))))
        return np.array(out)

    def residuals(self, theta):
        return self.evaluate(theta)[-1].ravel()

    def jacobian(self, theta):
        lam, derivs, spec, shared, per_seg, Q, beta, _ = self.evaluate(theta)
        modes = theta.size // 2
        J = np.zeros((self.Y.shape[0], self.q, 2 * modes))
        for e in range(modes):
            value = lam[e]
            # d(model)/d lambda_e, (N, q) complex, then times d lambda / d theta.
            dmodel = np.zeros((self.Y.shape[0], self.q), dtype=complex)
            row = 0
            for seg, (u, _) in enumerate(self.pairs):
                N = u.shape[1]
                z = lfilter([0.0, 1.0], [1.0, -value], u, axis=1)  # (m, N)
                dz = lfilter([0.0, 1.0], [1.0, -value], z, axis=1)
                for b in range(self.m):
                    c = spec["z"][b, e]
                    coef = beta[c] - 1j * beta[c + 1]  # (q,)
                    dmodel[row : row + N] += dz[b][:, None] * coef[None, :]
                k = np.arange(N)
                dp = np.zeros(N, dtype=complex)
                dp[1:] = k[1:] * np.exp((k[1:] - 1) * np.log(value))
                c = shared + seg * per_seg + (spec["x0"][e] - spec["x0"][0])
                coef = beta[c] - 1j * beta[c + 1]
                dmodel[row : row + N] += dp[:, None] * coef[None, :]
                row += N
            for j, dlam in enumerate((derivs[e][1], derivs[e][2])):
                v = (dmodel * dlam).real  # (N, q): d(model)/d theta_j
                v = v - Q @ (Q.T @ v)
                J[:, :, 2 * e + j] = -v
        return J.reshape(-1, 2 * modes)


def refine(
    A: np.ndarray, pairs, dt: float, max_samples: int = MAX_SAMPLES, blocks: int = BLOCKS
) -> Refined | None:
    """Refine the oscillatory poles of a discrete model by output-error least squares.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        First estimate (discrete); its oscillatory poles are refined, its real poles kept.
    pairs : list of (u, y)
        Identification data per segment, u (inputs, samples), y (outputs, samples), data units.
    dt : float
        Sample period (s).
    max_samples : int
        Longer data are not refined (None).
    blocks : int
        Contiguous blocks of samples for the sandwich covariance.

    Returns
    -------
    Refined or None
        None when there is no oscillatory mode, too little data, or the refinement is refused
        (see the module docstring).
    """
    lam0, _, _, _ = modal.unique_poles(A)
    complex_poles = np.array([v for v in lam0 if not modal.is_real(v)], dtype=complex)
    fixed = np.array([v.real for v in lam0 if modal.is_real(v) and 0 < v.real < 1], dtype=complex)
    if complex_poles.size == 0:
        return None
    data = pairs
    samples = sum(u.shape[1] for u, _ in data)
    if samples > max_samples:
        return None
    m, q = data[0][0].shape[0], data[0][1].shape[0]
    columns = (m + 1) * int(modal.widths(np.r_[complex_poles, fixed]).sum()) + m
    if samples < max(20 * columns, 2 * blocks * 10):
        return None
    try:
        u_scale, y_scale = unit_rms_scales(data)
    except IdentificationError:
        return None
    scaled = [(u / u_scale[:, None], y / y_scale[:, None]) for u, y in data]
    s0 = sampled_poles_to_s(complex_poles, dt)
    f0 = np.abs(s0) / (2 * math.pi)
    z0 = -s0.real / np.abs(s0)
    if np.any(z0 <= 0) or np.any(z0 >= 0.5):
        return None
    theta0 = np.ravel(np.column_stack([f0, np.log(z0)]))
    problem = _Problem(scaled, dt, fixed)
    cost_start = float(np.sum(problem.residuals(theta0) ** 2))
    nyquist = 0.5 / dt
    lower = np.ravel(np.column_stack([f0 * (1 - MAX_SHIFT), np.full(f0.size, math.log(1e-5))]))
    f_top = np.minimum(f0 * (1 + MAX_SHIFT), 0.9 * nyquist)
    upper = np.ravel(np.column_stack([f_top, np.full(f0.size, math.log(0.5))]))
    theta0 = np.clip(theta0, lower + 1e-12 * np.abs(lower), upper - 1e-12 * np.abs(upper))
    try:
        result = least_squares(
            problem.residuals,
            theta0,
            jac=problem.jacobian,
            bounds=(lower, upper),
            method="trf",
            x_scale="jac",
            xtol=1e-10,
            ftol=1e-12,
            max_nfev=60,
        )
    except (np.linalg.LinAlgError, ValueError):
        return None
    theta = result.x
    cost = float(np.sum(problem.residuals(theta) ** 2))
    if not (result.status > 0 and np.isfinite(cost) and cost <= cost_start):
        return None
    f, zeta = theta[0::2], np.exp(theta[1::2])
    if np.any(np.abs(f - f0) / f0 >= MAX_SHIFT) or np.any(zeta >= 0.5) or np.any(f >= 0.9 * nyquist):
        return None
    intervals = _intervals(problem, theta, blocks)
    lam, _, spec, shared, _, _, beta, _ = problem.evaluate(theta)
    A_new, B_new, C_new, D_new = _realization(lam, beta, spec, m, q)
    B_new = B_new / u_scale[None, :]
    C_new = y_scale[:, None] * C_new
    D_new = y_scale[:, None] * D_new / u_scale[None, :]
    return Refined(
        A_new,
        B_new,
        C_new,
        D_new,
        complex_poles,
        lam[: f.size],
        f,
        zeta,
        intervals,
        cost_start,
        cost,
        problem.snr(theta),
        samples,
        int(result.nfev),
    )


def _intervals(problem: _Problem, theta: np.ndarray, blocks: int) -> np.ndarray:
    """Cluster-robust sandwich intervals (see the module docstring); shape (modes, 2, 2)."""
    J = problem.jacobian(theta)
    r = problem.residuals(theta)
    q = problem.q
    N = problem.Y.shape[0]
    H = J.T @ J
    modes = theta.size // 2
    out = np.full((modes, 2, 2), np.nan)
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return out
    edges = np.linspace(0, N, blocks + 1).round().astype(int) * q
    scores = np.array([J[a:b].T @ r[a:b] for a, b in itertools.pairwise(edges) if b > a])
    K = scores.shape[0]
    meat = scores.T @ scores
    cov = K / (K - 1) * Hinv @ meat @ Hinv
    half = student_t.ppf(0.5 + INTERVAL_LEVEL / 2, K - 1) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    for e in range(modes):
        f, lz = theta[2 * e], theta[2 * e + 1]
        out[e, 0] = f - half[2 * e], f + half[2 * e]
        # A log-damping half-width beyond what a float can exponentiate is no interval at all:
        # left NaN (not computed), as for a singular fit.
        if lz + half[2 * e + 1] < math.log(np.finfo(float).max):
            out[e, 1] = math.exp(lz - half[2 * e + 1]), math.exp(lz + half[2 * e + 1])
    return out


def _realization(lam, beta, spec, m: int, q: int):
    """Real block-diagonal (A, B, C, D) of the modal model with coefficients ``beta`` (scaled units).

    A pole's residue from input b to output i is R = (beta_re - i beta_im) / 2 for a pair (its
    conjugate carries the conjugate), beta for a real pole; with several outputs its rank-1 part
    (largest singular value) is realized.
    """
    blocks_A, blocks_B, blocks_C = [], [], []
    for e, value in enumerate(lam):
        c = spec["z"][:, e]  # per input
        if modal.is_real(value):
            R = beta[c, :].T  # (q, m)
        else:
            R = 0.5 * (beta[c, :] - 1j * beta[c + 1, :]).T
        Uq, sv, Vh = np.linalg.svd(np.atleast_2d(R))
        cvec, bvec = Uq[:, 0] * sv[0], Vh[0]
        if modal.is_real(value):
            blocks_A.append(np.array([[value.real]]))
            blocks_B.append(bvec.real[None, :])
            blocks_C.append(cvec.real[:, None])
            continue
        a, w = value.real, value.imag
        blocks_A.append(np.array([[a, -w], [w, a]]))
        blocks_B.append(np.vstack([bvec.real, bvec.imag]))
        blocks_C.append(np.column_stack([2 * cvec.real, -2 * cvec.imag]))
    A = scipy.linalg.block_diag(*blocks_A)
    B = np.vstack(blocks_B)
    C = np.hstack(blocks_C)
    D = beta[spec["u"] : spec["u"] + m, :].T
    return A, B, C, D
