"""The one state-space model type of the testbed and every linear-systems helper it uses.

SI units throughout: seconds, metres, newtons, volts; frequencies in Hz at the public
boundary, rad/s inside. A model carries ``dt``: 0 for continuous time, otherwise the sample
period in seconds. Matrices are checked and shaped once, by :func:`normalize_abcd`; whether a
pole is real or one of a pair is decided once, by :func:`is_real_pole` and :func:`is_mode_pole`
(s-plane and z-plane scales as arguments), and a *mode* by :func:`modes_from_poles`; every
zero-order hold is :func:`zoh_matrices`.

Contents: the model (:class:`PlantModel`, :class:`Mode`), poles and modes, frequency
responses, sampling (zero-order hold, prewarped Tustin and its inverse, alias-aware pole
mapping), model reduction (modal truncation, balanced truncation) and system norms. SLICOT
is reached through :mod:`acld_core.slicot` only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from acld_core import slicot
from acld_core.contract import PLANT_INPUTS, PLANT_OUTPUTS, SAMPLE_PERIOD_S
from acld_core.errors import LinearSystemError

Matrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: A pole is oscillatory (one of a mode's pair) when its imaginary part exceeds this fraction of
#: its magnitude: repeated real poles that rounding splits into pairs stay real. The s-plane
#: scale of :func:`is_real_pole` (with no floor).
OSCILLATORY_IMAG_FRACTION = 1e-8
#: The z-plane scale of :func:`is_real_pole`: a discrete pole is real when its imaginary part is
#: within this fraction of ``max(SAMPLED_REAL_FLOOR, |z|)``. Identified poles sit near the unit
#: circle, where the eigenvalue round-off of a well-conditioned realization is about 1e-15; the
#: floor keeps poles near z = 0 from demanding a relative accuracy they cannot have.
SAMPLED_REAL_FRACTION = 1e-12
SAMPLED_REAL_FLOOR = 1.0
#: Poles slower than this (Hz) are not modes (rigid-body or integrator-like).
MIN_MODE_FREQUENCY_HZ = 1e-3


@dataclass(frozen=True)
class Mode:
    """One vibration mode: natural frequency in Hz and damping ratio (dimensionless)."""

    frequency_hz: float
    damping_ratio: float


@dataclass(frozen=True)
class PlantModel:
    """A linear time-invariant model x' = A x + B u, y = C x + D u.

    Attributes
    ----------
    A, B, C, D : ndarray
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    dt : float
        0 for continuous time, else the sample period in seconds.
    inputs, outputs : tuple of str
        Signal names; for the beam ``PLANT_INPUTS`` (N, V) and ``PLANT_OUTPUTS`` (m).
    meta : dict
        Free-form provenance (source, treatment, temperature_c, stack, ...).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float = 0.0
    inputs: tuple[str, ...] = PLANT_INPUTS
    outputs: tuple[str, ...] = PLANT_OUTPUTS
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        A, B, C, D = normalize_abcd(self.A, self.B, self.C, self.D)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        if not (math.isfinite(self.dt) and self.dt >= 0.0):
            raise LinearSystemError(f"dt must be 0 (continuous) or a positive period in s, got {self.dt!r}")
        if len(self.inputs) != B.shape[1]:
            raise LinearSystemError(f"{len(self.inputs)} input names for B with {B.shape[1]} columns")
        if len(self.outputs) != C.shape[0]:
            raise LinearSystemError(f"{len(self.outputs)} output names for C with {C.shape[0]} rows")

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def is_continuous(self) -> bool:
        """True for a continuous-time model (dt == 0)."""
        return self.dt == 0.0

    def to_control(self) -> Any:
        """The model as python-control's state space (imported lazily).

        Returns
        -------
        control.StateSpace
            Same matrices; continuous for ``dt == 0``, else discrete with period ``dt`` (s).
        """
        import control

        return control.ss(self.A, self.B, self.C, self.D, self.dt if self.dt > 0 else 0)

    def modes(self) -> list[Mode]:
        """Modal frequencies (Hz) and damping ratios of the oscillatory poles, ascending.

        Returns
        -------
        list of Mode
            As :func:`modal_properties` of ``A`` and ``dt``.
        """
        return modal_properties(self.A, self.dt)

    def frequency_response(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response of the model at ``frequency_hz``.

        Parameters
        ----------
        frequency_hz : array_like
            Frequencies, Hz, shape (f,).

        Returns
        -------
        ndarray of complex
            Shape (outputs, inputs, f), in the units of outputs per input.
        """
        return frequency_response(self.A, self.B, self.C, self.D, frequency_hz, self.dt)


def normalize_abcd(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check and shape state-space matrices as float arrays: the one normalizer.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).

    Returns
    -------
    tuple of ndarray
        ``(A, B, C, D)`` as 2-D float arrays.

    Raises
    ------
    LinearSystemError
        A shape does not match (the message gives the actual and the expected shape), or an
        entry is NaN or infinite.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    n = A.shape[0]
    if A.shape != (n, n):
        raise LinearSystemError(f"A must be square, got shape {A.shape}")
    if B.shape[0] != n:
        raise LinearSystemError(f"B must have {n} rows to match A {A.shape}, got shape {B.shape}")
    if C.shape[1] != n:
        raise LinearSystemError(f"C must have {n} columns to match A {A.shape}, got shape {C.shape}")
    if D.shape != (C.shape[0], B.shape[1]):
        raise LinearSystemError(f"D must have shape {(C.shape[0], B.shape[1])}, got {D.shape}")
    for name, matrix in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(matrix)):
            raise LinearSystemError(f"{name} holds NaN or infinite entries")
    return A, B, C, D


def continuous_poles(A: np.ndarray, dt: float = 0.0) -> np.ndarray:
    """Poles of A in the s-plane (rad/s).

    Parameters
    ----------
    A : ndarray
        State matrix, shape (n, n).
    dt : float
        0 for continuous time; else the sample period in s, and the poles are mapped by
        s = ln(z) / dt (principal branch).

    Returns
    -------
    ndarray
        Complex poles, shape (n,), rad/s.
    """
    poles = np.linalg.eigvals(np.asarray(A, dtype=float))
    return sampled_poles_to_s(poles, dt) if dt > 0 else poles


def pole_mode(pole_s: complex) -> Mode:
    """Natural frequency (Hz) and damping ratio of one s-plane pole (rad/s): |s| / 2 pi, -Re s / |s|."""
    pole = complex(pole_s)
    wn = abs(pole)
    return Mode(frequency_hz=float(wn / (2 * math.pi)), damping_ratio=float(-pole.real / wn))


def modal_properties(
    A: np.ndarray, dt: float = 0.0, min_frequency_hz: float = MIN_MODE_FREQUENCY_HZ
) -> list[Mode]:
    """Natural frequencies (Hz) and damping ratios of the modes of A, ascending.

    Parameters
    ----------
    A : array_like
        State matrix, shape (n, n).
    dt : float
        0 for continuous time, else the sample period in s (poles mapped by s = ln(z) / dt).
    min_frequency_hz : float
        Slower poles are not modes.

    Returns
    -------
    list of Mode
        One per mode (:func:`modes_from_poles`), ascending in frequency.
    """
    return modes_from_poles(continuous_poles(A, dt), min_frequency_hz)


def frequency_response(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, frequency_hz: ArrayLike, dt: float = 0.0
) -> np.ndarray:
    """Complex response ``C (zI - A)^-1 B + D`` at ``frequency_hz``.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    frequency_hz : array_like
        Frequencies, Hz, shape (f,).
    dt : float
        0 for continuous time (z = j w), else the sample period in s (z = exp(j w dt)).

    Returns
    -------
    ndarray of complex
        Shape (p, m, f).
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    omega = 2 * math.pi * f
    points = np.exp(1j * omega * dt) if dt > 0 else 1j * omega
    # Diagonal balancing (a similarity: the response is unchanged) keeps stiff, badly scaled
    # models such as the beam's accurate; then one Hessenberg reduction, cheap solves per frequency.
    balanced, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    H, Q = scipy.linalg.hessenberg(balanced, calc_q=True)
    Bq = Q.T @ (B / scale[:, None])
    Cq = (C * scale[None, :]) @ Q
    eye = np.eye(A.shape[0])
    response = np.empty((C.shape[0], B.shape[1], f.size), dtype=complex)
    for k, point in enumerate(points):
        response[:, :, k] = Cq @ np.linalg.solve(point * eye - H, Bq) + D
    return response


def fast_response(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, frequency_hz: ArrayLike, dt: float = 0.0
) -> np.ndarray:
    """Frequency response like :func:`frequency_response`, by eigenvalues.

    One eigendecomposition, then O(n) work per frequency (the Hessenberg path costs a dense
    solve per frequency). Falls back to the Hessenberg path when the eigenvectors are
    ill-conditioned (cond > 1e10, a nearly defective A).

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    frequency_hz : array_like
        Frequencies, Hz, shape (F,).
    dt : float
        0 for continuous time, else the sample period in s.

    Returns
    -------
    ndarray
        Complex response, shape (p, m, F).
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    eigenvalues, vectors = np.linalg.eig(A)
    if A.shape[0] == 0:
        return np.repeat(D[:, :, None].astype(complex), f.size, axis=2)
    if np.linalg.cond(vectors) > 1e10:
        return frequency_response(A, B, C, D, f, dt)
    Bm = np.linalg.solve(vectors, B)
    Cm = C @ vectors
    points = np.exp(2j * math.pi * f * dt) if dt > 0 else 2j * math.pi * f
    weights = 1.0 / (points[None, :] - eigenvalues[:, None])  # (n, F)
    response = np.einsum("pn,nm,nf->pmf", Cm, Bm, weights) + D[:, :, None]
    return response


def prewarp_constant(dt: float, prewarp_hz: float) -> float:
    """Tustin constant ``c = w / tan(w dt / 2)`` (1/s) that makes the map exact at ``prewarp_hz``.

    Parameters
    ----------
    dt : float
        Sample period in s, > 0.
    prewarp_hz : float
        Frequency in Hz where the map is exact, in (0, 1 / (2 dt)).

    Returns
    -------
    float
        c, 1/s.

    Raises
    ------
    LinearSystemError
        A period or a frequency out of range.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise LinearSystemError(f"dt must be a positive sample period in s, got {dt!r}")
    nyquist = 0.5 / dt
    if not (math.isfinite(prewarp_hz) and 0 < prewarp_hz < nyquist):
        raise LinearSystemError(
            f"prewarp_hz must be in (0, {nyquist}) Hz for dt = {dt} s, got {prewarp_hz!r}"
        )
    omega = 2 * math.pi * prewarp_hz
    return omega / math.tan(omega * dt / 2)


def tustin(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, dt: float, prewarp_hz: float) -> Matrices:
    """Continuous ``(A, B, C, D)`` to discrete by Tustin with prewarping at ``prewarp_hz``.

    Uses the balanced form ``Ad = (I - A/c)^-1 (I + A/c)``, ``Bd = sqrt(2/c) (I - A/c)^-1 B``,
    ``Cd = sqrt(2/c) C (I - A/c)^-1``, ``Dd = D + C (I - A/c)^-1 B / c``; shapes are kept.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
        Continuous time.
    dt : float
        Sample period, s.
    prewarp_hz : float
        Frequency where the map is exact, Hz, in (0, 1 / (2 dt)).

    Returns
    -------
    Ad, Bd, Cd, Dd : ndarray
        The discrete matrices, the shapes of A, B, C, D.

    Raises
    ------
    LinearSystemError
        A bad period or prewarp frequency, or a pole of A at s = c where the map is singular.
    """
    A, B, C, D = normalize_abcd(A, B, C, D)
    alpha = 1.0 / prewarp_constant(dt, prewarp_hz)
    n = A.shape[0]
    M = np.eye(n) - alpha * A
    if n and np.min(np.abs(np.linalg.eigvals(A) - 1 / alpha)) < 1e-9 / alpha:
        raise LinearSystemError(f"A has a pole at s = {1 / alpha:.6g} 1/s: the Tustin map is singular there")
    Minv = np.linalg.inv(M) if n else M
    Ad = Minv @ (np.eye(n) + alpha * A)
    Bd = math.sqrt(2 * alpha) * Minv @ B
    Cd = math.sqrt(2 * alpha) * C @ Minv
    Dd = D + alpha * C @ Minv @ B
    return Ad, Bd, Cd, Dd


def inverse_tustin(
    Ad: ArrayLike, Bd: ArrayLike, Cd: ArrayLike, Dd: ArrayLike, dt: float, prewarp_hz: float
) -> Matrices:
    """Discrete ``(Ad, Bd, Cd, Dd)`` to the w-plane, the exact inverse of :func:`tustin`.

    Parameters
    ----------
    Ad, Bd, Cd, Dd : array_like
        Discrete state-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    dt : float
        Sample period, s.
    prewarp_hz : float
        Frequency where the map is exact, Hz.

    Returns
    -------
    A, B, C, D : ndarray
        The w-plane (continuous) matrices, the shapes of Ad, Bd, Cd, Dd.

    Raises
    ------
    LinearSystemError
        Ad has an eigenvalue at z = -1 (the Nyquist frequency), which has no w-plane image.
    """
    Ad, Bd, Cd, Dd = normalize_abcd(Ad, Bd, Cd, Dd)
    c = prewarp_constant(dt, prewarp_hz)
    n = Ad.shape[0]
    M = np.eye(n) + Ad
    if n and np.min(np.abs(np.linalg.eigvals(Ad) + 1.0)) < 1e-9:
        raise LinearSystemError("Ad has an eigenvalue at z = -1 (the Nyquist frequency): no w-plane image")
    Minv = np.linalg.inv(M) if n else M
    A = c * (Ad - np.eye(n)) @ Minv
    B = math.sqrt(2 * c) * Minv @ Bd
    C = math.sqrt(2 * c) * Cd @ Minv
    D = Dd - Cd @ Minv @ Bd
    return A, B, C, D


def zoh(plant: PlantModel, dt: float = SAMPLE_PERIOD_S) -> PlantModel:
    """Exact zero-order-hold discretization of a continuous plant (matrix exponential).

    A discrete plant is returned unchanged when its ``dt`` equals ``dt``; another period is an
    error (resampling an identified model is not this package's business).

    Parameters
    ----------
    plant : PlantModel
        Continuous, or discrete with period ``dt``.
    dt : float
        Sample period, s.

    Returns
    -------
    PlantModel
        Discrete, period ``dt``, ``meta["discretization"] = "zoh"``.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise LinearSystemError(f"dt must be a positive sample period in s, got {dt!r}")
    if not plant.is_continuous:
        if abs(plant.dt - dt) > 1e-9 * dt:
            raise LinearSystemError(f"plant is discrete with dt = {plant.dt} s, expected {dt} s")
        return plant
    # The same plant is sampled by the design, its checks and its report: remember a few.
    for cached_plant, cached_dt, sampled in _ZOH_MEMO:
        if cached_plant is plant and cached_dt == dt:
            return sampled
    sampled = _zoh(plant, dt)
    _ZOH_MEMO.insert(0, (plant, dt, sampled))
    del _ZOH_MEMO[8:]
    return sampled


_ZOH_MEMO: list[tuple[PlantModel, float, PlantModel]] = []


def zoh_matrices(A: ArrayLike, B: ArrayLike, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold map of ``x' = A x + B u`` over ``step_s``: the one matrix exponential.

    ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] step_s)``, exact for an input held constant
    over the step. :func:`zoh`, :func:`zoh_delayed`, the plant simulator and the synthetic
    identification data all sample through it.

    Parameters
    ----------
    A : array_like
        State matrix, shape (n, n), 1/s.
    B : array_like
        Input matrix, shape (n, m).
    step_s : float
        Hold interval, s, finite and >= 0 (0 gives ``(I, 0)``).

    Returns
    -------
    Ad : ndarray
        ``expm(A step_s)``, shape (n, n).
    Bd : ndarray
        ``integral_0^step_s expm(A s) ds B``, shape (n, m).

    Raises
    ------
    LinearSystemError
        A negative or non-finite step.
    """
    if not (math.isfinite(step_s) and step_s >= 0):
        raise LinearSystemError(f"step_s must be a finite hold interval >= 0 in s, got {step_s!r}")
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    n, m = A.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * step_s
    block[:n, n:] = B * step_s
    exponential = scipy.linalg.expm(block)
    return exponential[:n, :n].copy(), exponential[:n, n:].copy()


def _zoh(plant: PlantModel, dt: float) -> PlantModel:
    Ad, Bd = zoh_matrices(plant.A, plant.B, dt)
    return PlantModel(
        A=Ad,
        B=Bd,
        C=plant.C,
        D=plant.D,
        dt=dt,
        inputs=plant.inputs,
        outputs=plant.outputs,
        meta={**plant.meta, "discretization": "zoh"},
    )


def zoh_delayed(
    plant: PlantModel,
    dt: float = SAMPLE_PERIOD_S,
    delay_s: float = 0.0,
    delayed_inputs: Sequence[str] | None = None,
) -> PlantModel:
    """Zero-order-hold discretization when the held input acts ``delay_s`` after each sample
    instant (the modified z-transform).

    Input u_k, computed for sample instant t_k, acts on the plant from t_k + d to
    t_{k+1} + d; over [t_k, t_k + d) the previous input u_{k-1} still acts. With
    ``G(tau) = int_0^tau exp(A s) ds B`` and ``Phi(tau) = exp(A tau)``::

        x[k+1] = Phi(T) x[k] + Phi(T - d) G(d) u[k-1] + G(T - d) u[k]
        y[k]   = C x[k] + D u[k-1]                      (the input acting at t_k)

    For 0 < d the state grows by the delayed inputs' previous values (``u[k-1]``, appended
    after the plant's states, in the order of ``plant.inputs``); the result is exact for every
    d in [0, T] (d = T is one whole sample of delay). d = 0 returns :func:`zoh` itself.

    Parameters
    ----------
    plant : PlantModel
        Continuous; a discrete plant (period ``dt``) only with d = 0 or d = T.
    dt : float
        Sample period T, s.
    delay_s : float
        Delay d from each sample instant to the moment its input acts, s, 0 <= d <= T.
    delayed_inputs : sequence of str, optional
        Names of the delayed inputs (default: all); the others act at the sample instants.

    Returns
    -------
    PlantModel
        Discrete, period ``dt``, ``n_states + len(delayed)`` states (``n_states`` for d = 0),
        the same inputs and outputs, ``meta["discretization"] = "zoh"`` and
        ``meta["input_delay_s"] = d``.

    Raises
    ------
    LinearSystemError
        A bad period or delay, an unknown input name, or a fractional delay of a discrete plant.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise LinearSystemError(f"dt must be a positive sample period in s, got {dt!r}")
    if not (
        isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and 0.0 <= delay_s <= dt * (1 + 1e-12)
    ):
        raise LinearSystemError(f"delay_s must lie in [0, dt] = [0, {dt}] s, got {delay_s!r}")
    names = list(plant.inputs) if delayed_inputs is None else list(delayed_inputs)
    unknown = [name for name in names if name not in plant.inputs]
    if unknown:
        raise LinearSystemError(f"plant has inputs {list(plant.inputs)}, not {unknown}")
    if delay_s == 0.0 or not names:
        return zoh(plant, dt)
    delay_s = min(float(delay_s), dt)
    delayed = [plant.inputs.index(name) for name in plant.inputs if name in names]
    prompt = [i for i in range(len(plant.inputs)) if i not in delayed]
    if plant.is_continuous:
        n = plant.A.shape[0]
        phi_late, gamma_late = zoh_matrices(plant.A, plant.B, dt - delay_s)  # Phi(T - d), G(T - d)
        phi_early, gamma_early = zoh_matrices(plant.A, plant.B, delay_s)  # Phi(d), G(d)
        Ad = phi_late @ phi_early
        previous = phi_late @ gamma_early  # what u[k-1] adds over [t_k, t_k + d)
        current = gamma_late  # what u[k] adds over [t_k + d, t_{k+1})
        # A prompt input acts over the whole period: both shares are its own.
        prompt_gain = previous[:, prompt] + current[:, prompt]
    else:
        if abs(plant.dt - dt) > 1e-9 * dt:
            raise LinearSystemError(f"plant is discrete with dt = {plant.dt} s, expected {dt} s")
        if delay_s < dt:
            raise LinearSystemError(
                f"a delay of {delay_s} s, a fraction of the period {dt} s, needs a continuous plant "
                "(a discrete one only takes 0 or one whole period)"
            )
        n = plant.A.shape[0]
        Ad = plant.A
        previous, current = plant.B, np.zeros_like(plant.B)
        prompt_gain = plant.B[:, prompt]
    q = len(delayed)
    A = np.zeros((n + q, n + q))
    A[:n, :n] = Ad
    A[:n, n:] = previous[:, delayed]
    B = np.zeros((n + q, len(plant.inputs)))
    B[:n, delayed] = current[:, delayed]
    B[:n, prompt] = prompt_gain
    B[n:, delayed] = np.eye(q)
    C = np.hstack([plant.C, plant.D[:, delayed]])
    D = np.array(plant.D, dtype=float)
    D[:, delayed] = 0.0
    return PlantModel(
        A=A,
        B=B,
        C=C,
        D=D,
        dt=dt,
        inputs=plant.inputs,
        outputs=plant.outputs,
        meta={**plant.meta, "discretization": "zoh", "input_delay_s": delay_s},
    )


def sampled_poles_to_s(poles_z: ArrayLike, dt: float, reference_s: ArrayLike | None = None) -> np.ndarray:
    """Map z-plane poles to the s-plane: the one z -> s map of the testbed.

    ``s = (ln z + 2 pi j k) / dt``. Without ``reference_s`` the principal branch is used. With
    it (the open-loop continuous poles), each pole takes the branch that brings it nearest to a
    reference pole with the same sampled image, so a plant mode above the Nyquist frequency
    keeps its true frequency and damping in the closed-loop list.

    Parameters
    ----------
    poles_z : array_like
        Discrete poles, shape (n,) (or a scalar: a 0-d array is returned).
    dt : float
        Sample period, s.
    reference_s : array_like, optional
        Continuous reference poles, rad/s, shape (r,).

    Returns
    -------
    ndarray
        Continuous poles, rad/s, shape (n,).
    """
    poles_z = np.asarray(poles_z, dtype=complex)
    with np.errstate(divide="ignore"):
        principal = np.log(poles_z) / dt
    if reference_s is None or np.size(reference_s) == 0:
        return principal
    reference_s = np.asarray(reference_s, dtype=complex).ravel()
    ref_z = np.exp(reference_s * dt)
    out = principal.ravel().copy()
    step = 2 * math.pi / dt
    for i, (z, s0) in enumerate(zip(poles_z.ravel(), principal.ravel(), strict=True)):
        if not np.isfinite(s0):
            continue
        j = int(np.argmin(np.abs(ref_z - z)))
        k = round((reference_s[j].imag - s0.imag) / step)
        out[i] = s0 + 1j * k * step
    return out.reshape(principal.shape)


def is_real_pole(
    poles: ArrayLike, fraction: float = OSCILLATORY_IMAG_FRACTION, floor: float = 0.0
) -> bool | np.ndarray:
    """Whether each pole is real to round-off: the one rule that tells a real pole from a pair.

    A pole p is real when ``|Im p| <= fraction * max(floor, |p|)``. The defaults are the
    s-plane rule of :func:`modes_from_poles` (relative to |s|); discrete poles from an
    identification use ``fraction=SAMPLED_REAL_FRACTION, floor=SAMPLED_REAL_FLOOR`` (relative
    to max(1, |z|)). ``fraction=0`` makes only poles with an exactly zero imaginary part real.

    Parameters
    ----------
    poles : complex or array_like
        Poles, any shape (rad/s in the s-plane, dimensionless in the z-plane).
    fraction : float
        Largest imaginary part of a real pole, relative to the scale, >= 0.
    floor : float
        Least scale (same unit as the poles), >= 0.

    Returns
    -------
    bool or ndarray of bool
        A bool for a scalar pole (Python or NumPy number), else an array of the poles' shape.
    """
    if isinstance(poles, (complex, float, int, np.number)):
        pole = complex(poles)  # a scalar: plain floats, the same operations as the array form
        return abs(pole.imag) <= fraction * max(floor, abs(pole))
    values = np.asarray(poles, dtype=complex)
    return np.abs(values.imag) <= fraction * np.maximum(floor, np.abs(values))


def is_mode_pole(
    poles: ArrayLike, fraction: float = OSCILLATORY_IMAG_FRACTION, floor: float = 0.0
) -> bool | np.ndarray:
    """Whether each pole is the one member of a complex pair that stands for its mode.

    The upper-half-plane member of a pair that is not real by :func:`is_real_pole` (same
    ``fraction`` and ``floor``): ``Im p > fraction * max(floor, |p|)``, so each pair is counted
    once and real poles (with either sign of a round-off imaginary part) never.

    Parameters
    ----------
    poles : complex or array_like
        Poles, any shape.
    fraction, floor : float
        As for :func:`is_real_pole`.

    Returns
    -------
    bool or ndarray of bool
        A bool for a scalar pole (Python or NumPy number), else an array of the poles' shape.
    """
    if isinstance(poles, (complex, float, int, np.number)):
        pole = complex(poles)
        return pole.imag > fraction * max(floor, abs(pole))
    values = np.asarray(poles, dtype=complex)
    return values.imag > fraction * np.maximum(floor, np.abs(values))


def modes_from_poles(poles_s: np.ndarray, min_frequency_hz: float = MIN_MODE_FREQUENCY_HZ) -> list[Mode]:
    """The modes of a set of s-plane poles, ascending in frequency: the one definition of a mode.

    A mode is a finite pole that :func:`is_mode_pole` accepts with the s-plane defaults (in
    the upper half plane, imaginary part above ``OSCILLATORY_IMAG_FRACTION`` of its magnitude:
    real poles, such as the GHM dissipation coordinates, and real poles that rounding split
    into pairs are not modes) and whose natural frequency is at least ``min_frequency_hz``.
    Each pair is listed once.

    Parameters
    ----------
    poles_s : array_like
        Continuous-time poles in rad/s, shape (n,).
    min_frequency_hz : float
        Slower poles (Hz) are not modes.

    Returns
    -------
    list of Mode
        Natural frequency (Hz) and damping ratio of each mode, ascending in frequency.
    """
    modes = []
    for pole in np.asarray(poles_s, dtype=complex).ravel():
        if not np.isfinite(pole) or not is_mode_pole(pole):
            continue
        mode = pole_mode(pole)
        if mode.frequency_hz < min_frequency_hz:
            continue
        modes.append(mode)
    modes.sort(key=lambda mode: mode.frequency_hz)
    return modes


def match_poles(reference_s: np.ndarray, candidates_s: np.ndarray) -> list[int]:
    """Pair each reference pole with a distinct candidate pole, nearest first (global greedy).

    The distance is ``|s_c - s_r| / |s_r|``; returns, per reference pole, the candidate's index
    (or -1 when candidates ran out).

    Parameters
    ----------
    reference_s, candidates_s : array_like
        Complex poles, shapes (r,) and (c,).

    Returns
    -------
    list of int
        Length r.
    """
    reference_s = np.asarray(reference_s, dtype=complex)
    candidates_s = np.asarray(candidates_s, dtype=complex)
    pairs = []
    for i, ref in enumerate(reference_s):
        scale = max(abs(ref), 1e-9)
        for j, cand in enumerate(candidates_s):
            pairs.append((abs(cand - ref) / scale, i, j))
    pairs.sort()
    chosen = [-1] * len(reference_s)
    used: set[int] = set()
    for _, i, j in pairs:
        if chosen[i] == -1 and j not in used:
            chosen[i] = j
            used.add(j)
    return chosen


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
