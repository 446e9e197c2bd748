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
from scipy.linalg import logm
from scipy.signal import lfilter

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
    H = np.empty((rows * q, cols * m))
    for i in range(rows):
        for j in range(cols):
            H[i * q : (i + 1) * q, j * m : (j + 1) * m] = markov[i + j + 1 + shift]
    return H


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
        if abs(eigenvalue.imag) <= 1e-12 * max(1.0, abs(eigenvalue)):
            real_poles.append(eigenvalue.real)
            continue
        if eigenvalue.imag < 0:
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
    s_pole = np.log(complex(eigenvalue)) / dt
    wn = abs(s_pole)
    zeta = -s_pole.real / wn
    frequency = wn / (2 * math.pi)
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
        is_real = abs(eigenvalue.imag) <= 1e-12 * max(1.0, abs(eigenvalue))
        if is_real:
            if drop_negative_real and eigenvalue.real <= 0:
                continue
            if drop_unstable_real and eigenvalue.real >= 1:
                continue
            blocks_A.append(np.array([[eigenvalue.real]]))
            blocks_B.append(Bm[i : i + 1].real)
            blocks_C.append(Cm[:, i : i + 1].real)
            continue
        if eigenvalue.imag < 0:
            continue
        if any(abs(eigenvalue - b) < 1e-12 for b in bad):
            continue
        a, w = eigenvalue.real, eigenvalue.imag
        blocks_A.append(np.array([[a, -w], [w, a]]))
        blocks_B.append(np.vstack([Bm[i].real, Bm[i].imag]))
        blocks_C.append(np.hstack([2 * Cm[:, i : i + 1].real, -2 * Cm[:, i : i + 1].imag]))
    if not blocks_A:
        raise IdentificationError("every mode is spurious: nothing left after removal")
    from scipy.linalg import block_diag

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
    bad = poles[(np.abs(poles.imag) <= 1e-12) & (poles.real <= 0)]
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
    free = free_response(A, C, y.shape[1])  # (q, N, n)
    x0, *_ = np.linalg.lstsq(free.reshape(-1, free.shape[2]), error.ravel(), rcond=None)
    model = forced + np.einsum("qkj,j->qk", free, x0)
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


@dataclass(frozen=True)
class Identification:
    """The whole identification's outcome (OKID -> ERA, or subspace), validated.

    Attributes
    ----------
    okid : OkidResult or None
        Markov parameters and observer diagnostics (OKID-ERA only).
    realization : EraResult
        The realization at the chosen order, every mode graded (spurious ones included).
    model : EraResult
        The realization with spurious modes and negative real poles removed (discrete).
    plant : PlantModel
        ``model`` in continuous time (dt = 0), inputs/outputs named.
    fit_percent : ndarray, shape (outputs,)
        Simulation fit of ``model`` on the held-out data (percent).
    method : str
        ``okid-era`` or ``subspace`` (the one ``auto`` picked).
    order_selection : dict
        How the order was chosen: ``rule`` ("given" or "stabilization"), the orders of the
        diagram, the stable modes found, and for ``auto`` each method's validation fit.
    stable_orders : list of tuple of int
        Per mode of ``model``: the orders at which it is stable (empty when not assessed).
    intervals : ndarray, shape (modes, 2, 2)
        Per mode of ``model``: 95 % intervals [frequency (Hz), damping] x [low, high]
        (NaN when not computed); see :mod:`acld_identification.uncertainty`.
    diagram : list of (int, list of EraMode)
        The stabilization diagram (empty when the order was given).
    closed_loop : object
        The closed-loop test of the data (:class:`acld_identification.closed_loop.LoopTest`).
    """

    okid: object
    realization: EraResult
    model: EraResult
    plant: object
    fit_percent: np.ndarray
    method: str = "okid-era"
    order_selection: dict = field(default_factory=dict)
    stable_orders: list = field(default_factory=list)
    intervals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    diagram: list = field(default_factory=list)
    closed_loop: object = None


METHODS = ("okid-era", "subspace", "auto")


def _stabilized(realization: EraResult, diagram, order_given: bool, order: int | None = None):
    """Grade by the stabilization diagram (unless the order was given): modes, stable orders."""
    from acld_identification import stabilization as stab

    if order_given or not diagram:
        return realization, [() for _ in realization.modes], []
    chains = stab.stable_modes(diagram, realization.dt)
    modes, stable_orders = stab.classify(
        realization.modes, chains, realization.order if order is None else order
    )
    return replace(realization, modes=modes), stable_orders, chains


def _okid_era(fit_part, dt, order, options, progress):
    """OKID -> ERA at the given order or the stabilization diagram's; returns a candidate."""
    from acld_identification import stabilization as stab
    from acld_identification import uncertainty
    from acld_identification.okid import okid

    rows, cols = options["rows"], options["cols"]
    n_markov = rows + cols + 2 if options["n_markov"] is None else options["n_markov"]
    ok = okid(
        fit_part.u,
        fit_part.y,
        n_markov,
        observer_order=options["observer_order"],
        max_observer_order=options["max_observer_order"],
        progress=progress,
    )
    orders = list(range(2, options["max_order"] + 1, 2))
    diagram = []
    if order is None and not ok.exact:
        diagram = stabilization(ok.markov, dt, orders, rows, cols)
        chains = stab.stable_modes(diagram, dt)
        if chains:
            order = stab.select_order(diagram, chains)
        else:  # nothing stable: the singular values' rule, every mode graded by EMAC/MPC
            diagram = []
    realization = era(
        ok.markov, dt, order=order, rows=rows, cols=cols, max_order=options["max_order"], exact=ok.exact
    )
    realization, stable_orders, chains = _stabilized(realization, diagram, not diagram)

    def replicate(us, ys):
        again = okid(us, ys, n_markov, observer_order=ok.observer_order)
        return era(again.markov, dt, order=realization.order, rows=rows, cols=cols).modes

    return {
        "okid": ok,
        "order": int(realization.order),
        "realization": realization,
        "stable_orders": stable_orders,
        "diagram": diagram,
        "chains": chains,
        "replicates": lambda: [replicate(us, ys) for us, ys in uncertainty.blocks_of(fit_part)],
        "detail": {"observer_order": ok.observer_order, "hankel_block_rows": rows, "hankel_block_cols": cols},
    }


def _subspace(fit_part, dt, order, options):
    """PO-MOESP at the given order or the stabilization diagram's; returns a candidate."""
    from acld_identification import stabilization as stab
    from acld_identification import subspace as sub
    from acld_identification import uncertainty

    q = len(fit_part.outputs)
    pairs = list(zip(fit_part.u, fit_part.y, strict=True))
    top = options["max_order"] if order is None else max(options["max_order"], order)
    horizon = options.get("horizon") or sub.horizon_for(top, q, dt, options["low_hz"])
    m = len(fit_part.inputs)
    if not options.get("horizon"):  # short records: at least 3 Hankel columns per row
        samples = sum(seg.shape[1] for seg in fit_part.y)
        horizon = max(sub.horizon_for(top, q), min(horizon, samples // (6 * (m + q) + 2)))
    fac = sub.factor(fit_part.u, fit_part.y, horizon, blocks=uncertainty.BLOCKS)
    diagram = []
    U, sv = sub.observability(fac)
    if order is None:
        diagram = sub.stabilization(fac, pairs, dt, range(2, options["max_order"] + 1, 2))
        chains = stab.stable_modes(diagram, dt)
        if chains:
            order = stab.select_order(diagram, chains)
        else:  # nothing stable: the singular values' rule, every mode graded by EMAC/MPC
            diagram = []
            order = choose_order(sv, max_order=min(options["max_order"], U.shape[1] - q))
    model = sub.realize(fac, pairs, int(order), U, sv)
    scaled_C = model.C / fac.y_scale[:, None]
    scaled_B = model.B * fac.u_scale[None, :]
    modes = sub.grade(model.A, scaled_B, scaled_C, model.observability, dt)
    # Graded in the factor's scaled units (unit-RMS channels), as the diagram's modes are, so
    # that MPC and the shapes weigh every input alike; the realization itself is in data units.
    lam = np.linalg.eigvals(model.A)
    real_poles = np.sort(lam[np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam))].real)
    realization = EraResult(
        model.A, model.B, model.C, model.D, dt, int(model.order), sv, modes, real_poles, horizon, horizon
    )
    realization, stable_orders, chains = _stabilized(realization, diagram, not diagram, int(order))

    def replicate(k):
        Uk, svk = sub.observability(fac, fac.G - fac.blocks[k])
        A, C = sub.system_matrices(Uk, svk, int(order), q)
        return uncertainty.poles(A, dt)

    return {
        "okid": None,
        "order": int(order),
        "realization": realization,
        "stable_orders": stable_orders,
        "diagram": diagram,
        "chains": chains,
        "replicates": lambda: [replicate(k) for k in range(len(fac.blocks))],
        "detail": {"horizon": horizon},
    }


def _validate(model: EraResult, check_part, outputs: int) -> np.ndarray:
    fits, weights = [], []
    for seg_u, seg_y in zip(check_part.u, check_part.y, strict=True):
        if seg_y.shape[1] > 10 * model.order:
            fits.append(fit_percent(model.A, model.B, model.C, model.D, seg_u, seg_y))
            weights.append(seg_y.shape[1])
    if not fits:
        return np.full(outputs, np.nan)
    return np.average(np.array(fits), axis=0, weights=weights)


def identify(
    signals,
    order: int | None = None,
    validation_fraction: float = 0.2,
    observer_order: int | None = None,
    max_observer_order: int = 40,
    n_markov: int | None = None,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    keep_spurious: bool = False,
    continuous: bool = True,
    meta: dict | None = None,
    progress=None,
    method: str = "okid-era",
    intervals: bool = True,
    low_hz: float = 1.0,
    horizon: int | None = None,
) -> Identification:
    """Identify the plant from :class:`acld_identification.signals.Signals`, validated on held-out data.

    The first ``1 - validation_fraction`` of the samples identify the model, the rest measure
    its fit. Without ``order``, the order comes from the stabilization diagram (orders 2, 4,
    ..., ``max_order``; :mod:`acld_identification.stabilization`) and the modes that are not
    stable across orders are removed. The plant is continuous (dt = 0, exact inverse of the
    zero-order hold) unless ``continuous`` is False (then dt = the sample period).

    Parameters
    ----------
    signals : Signals
        Aligned, detrended data (inputs in N and V, output in m).
    order : int, optional
        Model order (states); by default from the stabilization diagram.
    validation_fraction : float
        Fraction of the samples held out for the fit, in [0, 0.9).
    observer_order, max_observer_order, n_markov, rows, cols :
        OKID / ERA options (see :func:`acld_identification.okid.okid` and :func:`era`).
    max_order : int
        Highest order of the stabilization diagram.
    keep_spurious : bool
        Keep the modes flagged spurious (and unstable poles) in the model.
    continuous : bool
        Continuous-time plant (else discrete, dt = sample period).
    meta : dict, optional
        Extra provenance for the plant file.
    progress : callable, optional
        OKID progress callback.
    method : {"okid-era", "subspace", "auto"}
        ``auto`` identifies with both and keeps the one with the better fit on the held-out
        data.
    intervals : bool
        Compute the 95 % intervals (delete-one-block jackknife, 10 more identifications).
    low_hz : float
        Lowest frequency of interest (Hz); sets the subspace horizon.
    horizon : int, optional
        Subspace past/future block rows (default from ``max_order`` and ``low_hz``).

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        Bad options, too little data for the order, closed-loop data for the subspace method,
        or a result that is no plant (unstable, or no mode left).
    """
    from acld_core.linsys import PlantModel
    from acld_identification import closed_loop as loop
    from acld_identification import uncertainty

    if not 0 <= validation_fraction < 0.9:
        raise IdentificationError(f"validation_fraction must be in [0, 0.9), got {validation_fraction!r}")
    if method not in METHODS:
        raise IdentificationError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if order is not None and (not isinstance(order, (int, np.integer)) or order < 1):
        raise IdentificationError(f"order must be a positive integer or None, got {order!r}")
    if validation_fraction > 0:
        fit_part, check_part = signals.split(validation_fraction)
    else:
        fit_part, check_part = signals, signals
    if rows is None:
        rows = 100 if cols is None else cols
    if cols is None:
        cols = rows
    loop_test = loop.detect(fit_part)
    if loop_test.closed and loop_test.explained > loop.NO_EXCITATION:
        raise IdentificationError(
            f"closed-loop data ({loop_test.describe()}): the voltage carries no excitation of its "
            "own, so the plant from the voltage cannot be told from the controller; record the "
            "session with the controller off, or add a test signal to the voltage"
        )
    if loop_test.closed and method == "subspace":
        raise IdentificationError(
            f"closed-loop data ({loop_test.describe()}): the subspace method is biased in closed "
            "loop; use --method okid-era, or record the session with the controller off"
        )
    options = {
        "rows": rows,
        "cols": cols,
        "n_markov": n_markov,
        "observer_order": observer_order,
        "max_observer_order": max_observer_order,
        "max_order": max_order,
        "low_hz": low_hz,
        "horizon": horizon,
    }
    wanted = ["okid-era", "subspace"] if method == "auto" else [method]
    if loop_test.closed and method == "auto":
        wanted = ["okid-era"]
    candidates = {}
    errors = {}
    for name in wanted:
        try:
            if name == "okid-era":
                candidate = _okid_era(fit_part, signals.dt, order, options, progress)
            else:
                candidate = _subspace(fit_part, signals.dt, order, options)
            candidate["model"] = remove_modes(candidate["realization"], drop_spurious=not keep_spurious)
            candidate["fit"] = _validate(candidate["model"], check_part, len(signals.outputs))
            candidates[name] = candidate
        except IdentificationError as err:
            if method != "auto":
                raise
            errors[name] = str(err)
    if not candidates:
        raise IdentificationError(
            "no method identified a model: " + "; ".join(f"{k}: {v}" for k, v in errors.items())
        )
    chosen = max(
        candidates, key=lambda name: float(np.nan_to_num(np.mean(candidates[name]["fit"]), nan=-1e9))
    )
    candidate = candidates[chosen]
    realization, model, fit = candidate["realization"], candidate["model"], candidate["fit"]
    # Stable orders of the kept modes, and their intervals.
    stable_of = {
        complex(mode.eigenvalue): orders
        for mode, orders in zip(realization.modes, candidate["stable_orders"], strict=True)
    }
    ci = np.full((len(model.modes), 2, 2), np.nan)
    if intervals and model.modes:
        try:
            replicates = candidate["replicates"]()
            full = np.array([[m.frequency_hz, m.damping_ratio] for m in model.modes])
            orders_of = [len(stable_of.get(complex(m.eigenvalue), ())) for m in model.modes]
            priority = sorted(range(len(model.modes)), key=lambda i: -orders_of[i])
            matched = np.array(
                [uncertainty.match(model.modes, rep, signals.dt, priority) for rep in replicates]
            )
            ci = uncertainty.jackknife_intervals(full, matched)
        except IdentificationError:
            pass  # too little data per replicate: intervals stay NaN
        if candidate["diagram"] and not keep_spurious:
            # A mode the data blocks do not reproduce is fitted noise, however stable across orders.
            keep = [
                uncertainty.reproduced(mode, bounds) for mode, bounds in zip(model.modes, ci, strict=True)
            ]
            if not all(keep):
                dropped = {complex(m.eigenvalue) for m, k in zip(model.modes, keep, strict=True) if not k}
                realization = replace(
                    realization,
                    modes=[
                        replace(m, flags=(*m.flags, uncertainty.NOT_REPRODUCED))
                        if complex(m.eigenvalue) in dropped
                        else m
                        for m in realization.modes
                    ],
                )
                model = remove_modes(realization)
                ci = ci[np.array(keep)]
                fit = _validate(model, check_part, len(signals.outputs))
    stable_orders = [stable_of.get(complex(mode.eigenvalue), ()) for mode in model.modes]
    poles = np.linalg.eigvals(model.A)
    if not keep_spurious:
        if not model.modes:
            raise IdentificationError(
                f"no mode survived ({chosen}, order {realization.order}): the data do not identify "
                "a plant (too little excitation, or closed-loop data)"
            )
        if np.any(np.abs(poles) >= 1.0):
            raise IdentificationError(
                f"the identified model is unstable (largest |pole| {np.max(np.abs(poles)):.4f}, {chosen}): "
                "refusing to write it"
            )
    selection = {
        "rule": "stabilization" if candidate["diagram"] else "given" if order is not None else "rank",
        "order": candidate["order"],
        "orders": [int(o) for o, _ in candidate["diagram"]],
        "stable_modes": [
            {"frequency_hz": c.frequency_hz, "damping_ratio": c.damping_ratio, "orders": list(c.orders)}
            for c in candidate["chains"]
        ],
        "methods": {
            name: {"fit_percent": [float(f) for f in c["fit"]], **c["detail"]}
            for name, c in candidates.items()
        },
        "method_errors": errors,
        "closed_loop": loop_test.as_dict(),
    }
    if continuous:
        A, B, C, D = to_continuous(model.A, model.B, model.C, model.D, signals.dt)
        dt = 0.0
    else:
        A, B, C, D, dt = model.A, model.B, model.C, model.D, signals.dt
    plant = PlantModel(
        A,
        B,
        C,
        D,
        dt=dt,
        inputs=tuple(signals.inputs),
        outputs=tuple(signals.outputs),
        meta={
            "source": "era" if chosen == "okid-era" else "subspace",
            "method": chosen,
            "sample_period_s": signals.dt,
            **candidate["detail"],
            "era_order": realization.order,
            "model_order": model.order,
            "fit_percent": [float(f) for f in fit],
            "removed_modes": [
                mode.as_dict() for mode in realization.modes if mode.spurious and not keep_spurious
            ],
            **(meta or {}),
        },
    )
    return Identification(
        candidate["okid"],
        realization,
        model,
        plant,
        fit,
        method=chosen,
        order_selection=selection,
        stable_orders=stable_orders,
        intervals=ci,
        diagram=candidate["diagram"],
        closed_loop=loop_test,
    )
