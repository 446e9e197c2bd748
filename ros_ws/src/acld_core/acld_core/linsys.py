"""The state-space model of the testbed, its poles and modes, and its frequency response.

Owns :class:`PlantModel` (``dt`` 0 for continuous time, else the sample period in s) and
:class:`Mode` (Hz, dimensionless damping); :func:`normalize_abcd` checks matrices once; the
z -> s pole map is :func:`sampled_poles_to_s`; whether a pole is real or one of a pair is
:func:`is_real_pole` / :func:`is_mode_pole`, and a mode :func:`modes_from_poles`. SI units;
frequencies in Hz at the public boundary, rad/s inside. Sampling (zero-order hold, Tustin) is
:mod:`acld_core.sampling`; model reduction and system norms :mod:`acld_core.reduction`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from acld_core.contract import PLANT_INPUTS, PLANT_OUTPUTS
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
