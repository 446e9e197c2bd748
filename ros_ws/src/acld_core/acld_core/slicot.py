"""The one wrapper of the SLICOT routines the testbed uses, with named results.

slycot returns tuples whose order differs from routine to routine; everything the testbed
needs from them goes through the functions here, which take the tolerances as arguments,
validate their input, turn SLICOT's failures into :class:`~acld_core.errors.SlicotError`
(or ``None`` where failure is an answer, as for an infeasible H-infinity level) and return
frozen records. slycot is imported on first use, with a clear message when it is missing.

References
----------
P. Benner, V. Mehrmann, V. Sima, S. Van Huffel, A. Varga, "SLICOT - A subroutine library in
systems and control theory", Applied and Computational Control, Signals, and Circuits, 1999.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from acld_core.errors import LinearSystemError, SlicotError


def _slycot(routine: str) -> ModuleType:
    try:
        import slycot
    except ImportError as err:  # pragma: no cover - slycot is pinned in requirements.txt
        raise SlicotError(f"{routine} needs slycot (pip install slycot)") from err
    return slycot


@dataclass(frozen=True)
class PeakGain:
    """Result of :func:`peak_gain` (AB13DD).

    Attributes
    ----------
    gain : float
        L-infinity norm: the largest singular value of the frequency response.
    frequency_rad : float
        Where it peaks: rad/s for a continuous system, rad/sample for a discrete one.
    """

    gain: float
    frequency_rad: float


def peak_gain(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, discrete: bool, tol: float
) -> PeakGain:
    """L-infinity norm of ``(A, B, C, D)`` by SLICOT AB13DD (Bruinsma-Steinbuch).

    Parameters
    ----------
    A, B, C, D : array_like
        Shapes (n, n), (n, m), (p, n), (p, m).
    discrete : bool
        True for a discrete-time system.
    tol : float
        Relative accuracy of the norm, > 0.

    Returns
    -------
    PeakGain
        The norm (in the system's output unit per input unit) and the frequency of its peak.

    Raises
    ------
    SlicotError
        slycot is not installed, or AB13DD fails.
    LinearSystemError
        ``tol`` is not positive.
    """
    slycot = _slycot("AB13DD")
    if not tol > 0:
        raise LinearSystemError(f"tol must be a positive relative accuracy, got {tol!r}")
    n, m = np.shape(B)
    p = np.shape(C)[0]
    try:
        gain, frequency = slycot.ab13dd(
            "D" if discrete else "C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D, tol
        )
    except (ValueError, ArithmeticError) as err:
        raise SlicotError(f"AB13DD failed: {err}") from err
    return PeakGain(gain=float(gain), frequency_rad=float(frequency))


@dataclass(frozen=True)
class BalancedReduction:
    """Result of :func:`balanced_reduction` (AB09AD / AB09MD).

    Attributes
    ----------
    A, B, C : ndarray
        Reduced model, shapes (order, order), (order, m), (p, order).
    order : int
        Order of the reduced model (SLICOT lowers a requested order above the minimal one).
    hankel_singular_values : ndarray
        Hankel singular values of the stable part, descending, shape (stable states,).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    order: int
    hankel_singular_values: np.ndarray


def balanced_reduction(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, order: int, balanced: bool, unstable: int, tol: float
) -> BalancedReduction:
    """Square-root balanced truncation of a continuous system to ``order`` states.

    Parameters
    ----------
    A, B, C : ndarray
        Shapes (n, n), (n, m), (p, n), continuous time.
    order : int
        Requested order, 0 < order <= n.
    balanced : bool
        True: balanced coordinates (JOB='B'); False: the balancing-free variant (JOB='N').
    unstable : int
        Number of poles with Re >= 0; when positive, AB09MD separates and keeps them.
    tol : float
        SLICOT's tolerance on the Hankel singular values (0 lets SLICOT choose).

    Returns
    -------
    BalancedReduction
        The reduced ``A``, ``B``, ``C`` (``D`` is unchanged by truncation), its order and the
        Hankel singular values.

    Raises
    ------
    SlicotError
        slycot is not installed, or AB09AD / AB09MD fails.
    """
    slycot = _slycot("AB09AD")
    n, m = B.shape
    p = C.shape[0]
    job = "B" if balanced else "N"
    try:
        with warnings.catch_warnings():
            # AB09AD/AB09MD warn, and lower nr, when the requested order exceeds the minimal
            # one; the lowered order is returned in the result, so the warning says nothing more.
            warnings.filterwarnings("ignore", category=slycot.exceptions.SlycotResultWarning)
            if unstable:
                out = slycot.ab09md("C", job, "N", n, m, p, A, B, C, alpha=0.0, nr=order, tol=tol)
                nr, Ar, Br, Cr, hsv = out[0], out[1], out[2], out[3], out[5]
            else:
                nr, Ar, Br, Cr, hsv = slycot.ab09ad("C", job, "N", n, m, p, A, B, C, nr=order, tol=tol)
    except (ValueError, ArithmeticError) as err:
        raise SlicotError(f"balanced truncation (AB09AD/AB09MD) failed: {err}") from err
    nr = int(nr)
    return BalancedReduction(
        A=np.asarray(Ar)[:nr, :nr],
        B=np.asarray(Br)[:nr, :],
        C=np.asarray(Cr)[:, :nr],
        order=nr,
        hankel_singular_values=np.asarray(hsv, dtype=float),
    )


@dataclass(frozen=True)
class HinfController:
    """Result of :func:`hinf_controller` (SB10AD, suboptimal mode).

    Attributes
    ----------
    A, B, C, D : ndarray
        Controller from the measurements to the controls.
    gamma : float
        The level the controller was computed for.
    rcond_control, rcond_measurement : float
        Reciprocal condition numbers of the control and measurement transformations.
    rcond_x_riccati, rcond_y_riccati : float
        Reciprocal condition number estimates of the X and Y Riccati equations.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    gamma: float
    rcond_control: float
    rcond_measurement: float
    rcond_x_riccati: float
    rcond_y_riccati: float

    @property
    def rcond(self) -> tuple[float, float, float, float]:
        """The four reciprocal condition numbers in SLICOT's order."""
        return (self.rcond_control, self.rcond_measurement, self.rcond_x_riccati, self.rcond_y_riccati)


def hinf_controller(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    n_controls: int,
    n_measurements: int,
    gamma: float,
    gtol: float = 0.0,
    actol: float = 0.0,
) -> HinfController | None:
    """The central H-infinity controller at level ``gamma`` (SLICOT SB10AD, JOB=4), or None.

    Parameters
    ----------
    A, B, C, D : ndarray
        Generalized plant, continuous time; the last ``n_controls`` inputs are controls and the
        last ``n_measurements`` outputs measurements.
    gamma : float
        The level, > 0.
    gtol, actol : float
        SB10AD's tolerances on gamma and on the closed-loop poles (0 lets SLICOT choose).

    Returns
    -------
    HinfController or None
        None when SB10AD finds ``gamma`` infeasible (a Riccati equation has no stabilizing
        solution, or the spectral-radius condition fails).
    """
    slycot = _slycot("SB10AD")
    if not gamma > 0:
        raise LinearSystemError(f"gamma must be positive, got {gamma!r}")
    n = A.shape[0]
    n_out, n_in = D.shape
    try:
        result = slycot.sb10ad(
            n,
            n_in,
            n_out,
            n_controls,
            n_measurements,
            float(gamma),
            A,
            B,
            C,
            D,
            job=4,
            gtol=gtol,
            actol=actol,
        )
    except slycot.exceptions.SlycotArithmeticError:
        return None
    except (slycot.exceptions.SlycotParameterError, ValueError) as err:
        raise SlicotError(f"SB10AD refused the generalized plant: {err}") from err
    _gamma_est, Ak, Bk, Ck, Dk, _Ac, _Bc, _Cc, _Dc, rcond = result
    return HinfController(
        A=np.asarray(Ak),
        B=np.asarray(Bk),
        C=np.asarray(Ck),
        D=np.asarray(Dk),
        gamma=float(gamma),
        rcond_control=float(rcond[0]),
        rcond_measurement=float(rcond[1]),
        rcond_x_riccati=float(rcond[2]),
        rcond_y_riccati=float(rcond[3]),
    )
