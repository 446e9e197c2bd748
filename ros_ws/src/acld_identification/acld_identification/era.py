"""Eigensystem Realization Algorithm (ERA) with modal accuracy indicators.

From system Markov parameters Y_k (shape (outputs, inputs), k = 0, 1, ...) the block Hankel
matrices H(0) = [Y_(i+j+1)] and H(1) = [Y_(i+j+2)] (``rows`` block rows, ``cols`` block
columns) give, through the SVD H(0) = U S V^T truncated to ``order`` singular values,

    A = S^-1/2 U^T H(1) V S^-1/2,   B = (S^1/2 V^T)[:, :inputs],   C = (U S^1/2)[:outputs],   D = Y_0.

Each mode (eigenvalue lambda of A, discrete time, sample period dt in s) is judged by

============  =======================================================================  =========
indicator     meaning                                                                  flagged
============  =======================================================================  =========
EMAC          extended modal amplitude coherence: block row (column) k of the           < 0.3
              observability (controllability) matrix from the data against the first
              one propagated by lambda^k, k = the last block or where |lambda|^k = 0.1
              if earlier; product of the output and input coherences, amplitude and
              phase (within 45 degrees)
MPC           modal phase collinearity of the mode's residues C_i B_i over every        < 0.5
              input/output pair (1 for a classical normal mode)
damping       damping ratio not in (0, 0.5): unstable or not a structural mode          yes
Nyquist       frequency above 0.9 of the Nyquist frequency (aliasing)                   yes
============  =======================================================================  =========

Modes with a flag are spurious (noise or computational modes) and :func:`remove_modes` drops
them by modal truncation. Real discrete poles are listed separately (they are not modes).

References
----------
J.-N. Juang, R. S. Pappa, "An eigensystem realization algorithm for modal parameter
identification and model reduction", J. Guidance, Control, and Dynamics 8(5), 1985.
J.-N. Juang, Applied System Identification, Prentice Hall, 1994.
R. S. Pappa, K. B. Elliott, A. Schenk, "A consistent-mode indicator for the eigensystem
realization algorithm", NASA TM-107607, 1992.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import block_diag, logm
from scipy.signal import lfilter

from acld_core.linsys import pole_mode, sampled_poles_to_s
from acld_identification import modal
from acld_identification.errors import IdentificationError

EMAC_MIN = 0.3
MPC_MIN = 0.5
DAMPING_MAX = 0.5
NYQUIST_FRACTION = 0.9
#: EMAC compares the data with the model up to where a mode's envelope has decayed to this.
EMAC_DECAY = 0.1


@dataclass(frozen=True)
class EraMode:
    """One identified mode (a complex pole pair) and its accuracy indicators.

    Attributes
    ----------
    frequency_hz : float
        Undamped natural frequency (Hz).
    damping_ratio : float
        Damping ratio (dimensionless).
    emac, emac_output, emac_input : float
        Extended modal amplitude coherence, 0..1 (1 = consistent over the whole Hankel window).
    mpc : float
        Modal phase collinearity, 0..1.
    eigenvalue : complex
        Discrete pole (upper half plane).
    flags : tuple of str
        Why the mode is considered spurious (empty for a good mode).
    shape : tuple of complex
        The mode's residue C_i B_i (outputs x inputs, row-major): its shape over every
        input/output pair, compared across model orders by the stabilization diagram.
    """

    frequency_hz: float
    damping_ratio: float
    emac: float
    mpc: float
    emac_output: float
    emac_input: float
    eigenvalue: complex
    flags: tuple[str, ...] = ()
    shape: tuple[complex, ...] = ()

    @property
    def spurious(self) -> bool:
        return bool(self.flags)

    def as_dict(self) -> dict:
        return {
            "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio,
            "emac": self.emac,
            "mpc": self.mpc,
            "spurious": self.spurious,
            "flags": list(self.flags),
        }


@dataclass(frozen=True)
class EraResult:
    """A discrete realization from ERA, its singular values and modes.

    Attributes
    ----------
    A, B, C, D : ndarray
        Discrete-time realization, shapes (n, n), (n, m), (q, n), (q, m).
    dt : float
        Sample period (s).
    order : int
        Number of states n.
    singular_values : ndarray, shape (min(rows*q, cols*m),)
        All singular values of H(0).
    modes : list of EraMode
        Oscillatory modes, ascending in frequency.
    real_poles : ndarray
        Real discrete poles (not modes).
    rows, cols : int
        Block rows and columns of the Hankel matrices.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    order: int
    singular_values: np.ndarray
    modes: list[EraMode] = field(default_factory=list)
    real_poles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rows: int = 0
    cols: int = 0


def hankel(markov: np.ndarray, rows: int, cols: int, shift: int = 0) -> np.ndarray:
    """Block Hankel matrix [Y_(i+j+1+shift)], shape (rows*q, cols*m)."""
    K, q, m = markov.shape
    if rows + cols + shift > K:
        raise IdentificationError(
            f"Hankel {rows}x{cols} (shift {shift}) needs {rows + cols + shift} Markov parameters "
            f"after D, got {K - 1}"
        )
    lags = np.arange(rows)[:, None] + np.arange(cols)[None, :] + 1 + shift  # (rows, cols)
    return markov[lags].transpose(0, 2, 1, 3).reshape(rows * q, cols * m)


def choose_order(
    singular_values: np.ndarray, max_order: int | None = None, floor_factor: float = 10.0, exact: bool = False
) -> int:
    """Model order from the Hankel singular values s_1 >= s_2 >= ...

    Let r be the numerical rank (s_r > 1e-10 s_1). For exact (noise-free) data the order is r.
    Otherwise the noise floor is the median of s_(r/2)..s_r, and the order is the number of
    singular values above ``floor_factor`` times the floor. (The drop at r itself says nothing:
    OKID Markov parameters are the impulse response of the observer model, of rank
    observer_order x outputs, whatever the noise.) The result is rounded up to even (modes come
    in pole pairs), at least 2, at most ``max_order``.
    """
    s = np.asarray(singular_values, dtype=float)
    if s.ndim != 1 or s.size < 2 or not np.all(np.isfinite(s)) or s[0] <= 0:
        raise IdentificationError(
            f"singular_values must be a finite positive 1-D array of >= 2 values, got shape {s.shape}"
        )
    if not floor_factor > 1:
        raise IdentificationError(f"floor_factor must be > 1, got {floor_factor!r}")
    rank = int(np.sum(s > 1e-10 * s[0]))
    if exact or rank < 4:
        order = rank
    else:
        floor = float(np.median(s[rank // 2 : rank]))
        order = int(np.sum(s[:rank] > floor_factor * floor))
    if max_order is not None:
        order = min(order, int(max_order))
    order = max(2, order + (order % 2))
    return min(order, rank if rank >= 2 else s.size)


def _coherence(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Amplitude-and-phase coherence per column (mode), weighted by |predicted|^2."""
    a, b = predicted, measured
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.minimum(np.abs(a) / np.abs(b), np.abs(b) / np.abs(a))
        phase = np.abs(np.angle(a / b))
    ratio = np.nan_to_num(ratio)
    weight = np.clip(1 - phase / (math.pi / 4), 0, 1)
    power = np.abs(a) ** 2
    total = power.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = (power * ratio * np.nan_to_num(weight)).sum(axis=0) / total
    return np.nan_to_num(value)


def mpc(vector: np.ndarray) -> float:
    """Modal phase collinearity of a complex vector (1 = all entries share one phase line)."""
    vector = np.asarray(vector, dtype=complex).ravel()
    re, im = vector.real, vector.imag
    sxx, syy, sxy = re @ re, im @ im, re @ im
    total = sxx + syy
    if not total > 0:
        return 0.0
    return float(((sxx - syy) ** 2 + 4 * sxy**2) / total**2)


def era(
    markov: np.ndarray,
    dt: float,
    order: int | None = None,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    exact: bool = False,
) -> EraResult:
    """Realize a discrete model from Markov parameters by ERA and grade its modes.

    Parameters
    ----------
    markov : ndarray, shape (K, outputs, inputs)
        Y_0 = D, Y_1, ..., Y_(K-1) (e.g. ``OkidResult.markov``).
    dt : float
        Sample period (s).
    order : int, optional
        Model order; by default :func:`choose_order` on the singular values.
    rows, cols : int, optional
        Hankel block rows and columns; by default as many as the Markov parameters allow,
        split evenly, up to 100 each.
    max_order : int
        Upper bound for the automatic order.
    exact : bool
        The Markov parameters are exact (noise-free): the automatic order is the numerical rank.

    Returns
    -------
    EraResult
    """
    markov = np.asarray(markov, dtype=float)
    if markov.ndim == 1:
        markov = markov[:, None, None]
    if markov.ndim != 3 or not np.all(np.isfinite(markov)):
        raise IdentificationError(
            f"markov must be a finite array (K, outputs, inputs), got shape {markov.shape}"
        )
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise IdentificationError(f"dt must be a positive sample period in s, got {dt!r}")
    K, q, m = markov.shape
    if rows is None and cols is None:
        rows = cols = min(100, (K - 2) // 2)
    elif rows is None:
        rows = K - 2 - cols
    elif cols is None:
        cols = K - 2 - rows
    if rows < 1 or cols < 1:
        raise IdentificationError(f"too few Markov parameters ({K}) for a Hankel matrix")
    H0 = hankel(markov, rows, cols)
    H1 = hankel(markov, rows, cols, shift=1)
    U, s, Vt = np.linalg.svd(H0, full_matrices=False)
    if order is None:
        order = choose_order(s, max_order=max_order, exact=exact)
    if not isinstance(order, (int, np.integer)) or not 1 <= order <= s.size:
        raise IdentificationError(f"order must be an integer in 1..{s.size}, got {order!r}")
    if s[order - 1] <= s[0] * 1e-14:
        raise IdentificationError(
            f"order {order} exceeds the numerical rank of the Hankel matrix "
            f"(singular value {order} is {s[order - 1]:.3g}, the first {s[0]:.3g})"
        )
    return _realize(markov, dt, int(order), U, s, Vt, H1, rows, cols)


def _realize(markov, dt, order, U, s, Vt, H1, rows, cols) -> EraResult:
    K, q, m = markov.shape
    root = np.sqrt(s[:order])
    Un, Vn = U[:, :order], Vt[:order].T
    A = (Un.T @ H1 @ Vn) / root[:, None] / root[None, :]
    observability = Un * root  # (rows*q, n)
    controllability = root[:, None] * Vn.T  # (n, cols*m)
    B = controllability[:, :m]
    C = observability[:q]
    D = markov[0].copy()
    modes, real_poles = _grade(A, B, C, observability, controllability, dt, rows, cols)
    return EraResult(A, B, C, D, dt, order, s, modes, real_poles, rows, cols)


def _grade(A, B, C, observability, controllability, dt, rows, cols):
    q, m = C.shape[0], B.shape[1]
    lam, V = np.linalg.eig(A)
    Vinv = np.linalg.inv(V)
    Bm = Vinv @ B  # (n, m)
    Cm = C @ V  # (q, n)
    # EMAC window per mode: up to the block where the mode's envelope |lambda|^k has decayed to
    # EMAC_DECAY (or the end of the Hankel window), so heavily damped modes are judged where
    # they are still above the noise.
    with np.errstate(divide="ignore"):
        decay = np.log(EMAC_DECAY) / np.log(np.minimum(np.abs(lam), 1 - 1e-12))
    k_out = np.clip(np.round(decay), 1, rows - 1).astype(int)
    k_in = np.clip(np.round(decay), 1, cols - 1).astype(int)
    n = lam.size
    data_out = np.empty((q, n), dtype=complex)
    data_in = np.empty((m, n), dtype=complex)
    for i in range(n):
        data_out[:, i] = observability[k_out[i] * q : (k_out[i] + 1) * q] @ V[:, i]
        data_in[:, i] = Vinv[i] @ controllability[:, k_in[i] * m : (k_in[i] + 1) * m]
    emac_out = _coherence(Cm * lam[None, :] ** k_out[None, :], data_out)
    emac_in = _coherence((Bm * lam[:, None] ** k_in[:, None]).T, data_in)
    modes = []
    real_poles = []
    for i, eigenvalue in enumerate(lam):
        if modal.is_real(eigenvalue):
            real_poles.append(eigenvalue.real)
            continue
        if not modal.is_mode(eigenvalue):  # the lower member of a pair
            continue
        residues = np.outer(Cm[:, i], Bm[i, :])
        modes.append(grade_mode(eigenvalue, dt, float(emac_out[i]), float(emac_in[i]), residues))
    modes.sort(key=lambda mode: mode.frequency_hz)
    return modes, np.sort(np.array(real_poles, dtype=float))


def grade_mode(eigenvalue: complex, dt: float, emac_output: float, emac_input: float, residues) -> EraMode:
    """One discrete pole (upper half plane) as an :class:`EraMode`, flagged by the table above.

    Parameters
    ----------
    eigenvalue : complex
        Discrete pole.
    dt : float
        Sample period (s).
    emac_output, emac_input : float
        Output and input EMAC, 0..1 (their product is the EMAC).
    residues : ndarray, shape (outputs, inputs)
        C_i B_i of the mode (complex), for the MPC and the shape.
    """
    s_mode = pole_mode(sampled_poles_to_s(complex(eigenvalue), dt))
    frequency, zeta = s_mode.frequency_hz, s_mode.damping_ratio
    residues = np.atleast_2d(np.asarray(residues, dtype=complex))
    indicator = float(emac_output * emac_input)
    collinearity = mpc(residues)
    flags = []
    if indicator < EMAC_MIN:
        flags.append(f"EMAC {indicator:.2f} < {EMAC_MIN}")
    if collinearity < MPC_MIN:
        flags.append(f"MPC {collinearity:.2f} < {MPC_MIN}")
    if zeta <= 0:
        flags.append("unstable")
    elif zeta >= DAMPING_MAX:
        flags.append(f"damping {zeta:.2f} >= {DAMPING_MAX}")
    if frequency > NYQUIST_FRACTION * 0.5 / dt:
        flags.append("near Nyquist")
    return EraMode(
        frequency_hz=float(frequency),
        damping_ratio=float(zeta),
        emac=indicator,
        mpc=collinearity,
        emac_output=float(emac_output),
        emac_input=float(emac_input),
        eigenvalue=complex(eigenvalue),
        flags=tuple(flags),
        shape=tuple(complex(v) for v in residues.ravel()),
    )


def remove_modes(
    result: EraResult,
    drop_spurious: bool = True,
    drop_negative_real: bool = True,
    drop_unstable_real: bool = True,
) -> EraResult:
    """Modal truncation: drop the spurious modes, negative real poles (no continuous-time
    counterpart) and real poles at or outside the unit circle (a passive structure has none);
    the kept part is returned in real block-diagonal form."""
    lam, V = np.linalg.eig(result.A)
    Vinv = np.linalg.inv(V)
    Bm, Cm = Vinv @ result.B, result.C @ V
    bad = {mode.eigenvalue for mode in result.modes if drop_spurious and mode.spurious}
    blocks_A, blocks_B, blocks_C = [], [], []
    for i, eigenvalue in enumerate(lam):
        if modal.is_real(eigenvalue):
            if drop_negative_real and eigenvalue.real <= 0:
                continue
            if drop_unstable_real and eigenvalue.real >= 1:
                continue
            blocks_A.append(np.array([[eigenvalue.real]]))
            blocks_B.append(Bm[i : i + 1].real)
            blocks_C.append(Cm[:, i : i + 1].real)
            continue
        if not modal.is_mode(eigenvalue):
            continue
        if any(abs(eigenvalue - b) < 1e-12 for b in bad):
            continue
        a, w = eigenvalue.real, eigenvalue.imag
        blocks_A.append(np.array([[a, -w], [w, a]]))
        blocks_B.append(np.vstack([Bm[i].real, Bm[i].imag]))
        blocks_C.append(np.hstack([2 * Cm[:, i : i + 1].real, -2 * Cm[:, i : i + 1].imag]))
    if not blocks_A:
        raise IdentificationError("every mode is spurious: nothing left after removal")

    A = block_diag(*blocks_A)
    B = np.vstack(blocks_B)
    C = np.hstack(blocks_C)
    kept = [mode for mode in result.modes if not (drop_spurious and mode.spurious)]
    real_poles = result.real_poles[result.real_poles > 0] if drop_negative_real else result.real_poles
    if drop_unstable_real:
        real_poles = real_poles[real_poles < 1]
    return replace(result, A=A, B=B, C=C, order=A.shape[0], modes=kept, real_poles=real_poles)


def to_continuous(A, B, C, D, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact inverse of the zero-order-hold discretization: matrix logarithm of [[A, B], [0, I]].

    Raises IdentificationError when A has a pole on the negative real axis or at 0 (no real
    continuous counterpart; remove such poles first with :func:`remove_modes`).
    """
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    n, m = B.shape
    poles = np.linalg.eigvals(A)
    # The poles remove_modes drops as negative real, by the same rule.
    bad = poles[modal.is_real(poles) & (poles.real <= 0)]
    if bad.size:
        raise IdentificationError(
            f"discrete poles {bad.real.tolist()} on the negative real axis have no continuous-time "
            "counterpart; remove them first"
        )
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:], block[n:, n:] = A, B, np.eye(m)
    log = logm(block) / dt
    if np.max(np.abs(np.imag(log))) > 1e-8 * max(1.0, np.max(np.abs(log))):
        raise IdentificationError("the matrix logarithm is complex: the model has no real continuous form")
    log = np.real(log)
    return log[:n, :n], log[:n, n:], np.atleast_2d(C).copy(), np.atleast_2d(D).copy()


def simulate(A, B, C, D, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Response of a discrete model to ``u`` (inputs, samples); shape (outputs, samples).

    Runs mode by mode through scipy.signal.lfilter (diagonalized A), so long records are fast.
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    lam, V = np.linalg.eig(np.atleast_2d(A))
    Vinv = np.linalg.inv(V)
    Bm, Cm = Vinv @ B, C @ V
    drive = Bm @ u  # (n, N) complex
    z = np.empty_like(drive)
    for i, eigenvalue in enumerate(lam):
        z[i] = lfilter([0.0, 1.0], [1.0, -eigenvalue], drive[i])
    y = np.real(Cm @ z) + D @ u
    if x0 is not None:
        y = y + free_response(A, C, u.shape[1]) @ x0
    return y.reshape(C.shape[0], -1)


def free_response(A, C, samples: int) -> np.ndarray:
    """C A^k stacked for k = 0..samples-1 as a matrix of shape (outputs, samples, n)."""
    lam, V = np.linalg.eig(np.atleast_2d(A))
    Vinv = np.linalg.inv(V)
    Cm = C @ V
    powers = lam[None, :] ** np.arange(samples)[:, None]  # (N, n)
    return np.real(np.einsum("qi,ki,ij->qkj", Cm, powers, Vinv))


def fit_percent(A, B, C, D, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Simulation fit per output, 100 (1 - ||y - y_model|| / ||y - mean y||), in percent.

    The initial state is estimated by least squares over the record (as on held-out data the
    state at its start is unknown); u (inputs, samples) and y (outputs, samples).
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    y = np.atleast_2d(np.asarray(y, dtype=float))
    if u.shape[1] != y.shape[1]:
        raise IdentificationError(f"u has {u.shape[1]} samples and y {y.shape[1]}; expected equal")
    forced = simulate(A, B, C, D, u)
    error = y - forced
    # Free response C A^k x0 = P(k) maps[q] x0 (P: the poles' powers), by normal equations
    # accumulated in blocks of samples (no (samples x states) matrix for a long record).
    lam, index, V, Vinv = modal.unique_poles(A)
    maps = modal.state_maps(C, lam, index, V, Vinv)  # (q, n, n)
    n, N = maps.shape[2], y.shape[1]
    G, h = np.zeros((n, n)), np.zeros(n)
    # The powers only decay (a pole on or outside the unit circle never reaches zero): once a
    # block's powers are all zero (modal.powers' cut-off), so are every later block's.
    for k0 in range(0, N, modal.BLOCK):
        P = modal.powers(lam, min(N, k0 + modal.BLOCK) - k0, k0)
        if not P.any():
            break
        PtP = P.T @ P
        for qq in range(maps.shape[0]):
            G += maps[qq].T @ PtP @ maps[qq]
            h += maps[qq].T @ (P.T @ error[qq, k0 : k0 + P.shape[0]])
    x0 = np.linalg.lstsq(G, h, rcond=None)[0]
    model = forced.copy()
    for k0 in range(0, N, modal.BLOCK):
        P = modal.powers(lam, min(N, k0 + modal.BLOCK) - k0, k0)
        if not P.any():
            break
        model[:, k0 : k0 + P.shape[0]] += np.einsum("kr,qrj,j->qk", P, maps, x0)
    scale = np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=1)
    return 100.0 * (1.0 - np.linalg.norm(y - model, axis=1) / scale)


def stabilization(markov: np.ndarray, dt: float, orders, rows: int | None = None, cols: int | None = None):
    """Modes for each model order from one SVD (for a stabilization diagram).

    Returns a list of (order, modes) with ``modes`` a list of EraMode.
    """
    markov = np.asarray(markov, dtype=float)
    K = markov.shape[0]
    if rows is None:
        rows = cols = min(100, (K - 2) // 2)
    H0 = hankel(markov, rows, cols)
    H1 = hankel(markov, rows, cols, shift=1)
    U, s, Vt = np.linalg.svd(H0, full_matrices=False)
    out = []
    for order in orders:
        if order < 1 or order > s.size or s[order - 1] <= s[0] * 1e-14:
            continue
        out.append((int(order), _realize(markov, dt, int(order), U, s, Vt, H1, rows, cols).modes))
    return out
