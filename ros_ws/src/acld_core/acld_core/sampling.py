"""Sampling of linear models: the one zero-order hold, prewarped Tustin and its inverse.

Owns :func:`zoh_matrices` (the one matrix exponential every zero-order hold goes through),
:func:`zoh` and :func:`zoh_delayed` (a held input acting a delay after each sample), and
:func:`tustin` / :func:`inverse_tustin` with :func:`prewarp_constant`. Times in s, frequencies
in Hz. The model type is :class:`acld_core.linsys.PlantModel`; the derivation of the delayed
hold is in docs/control.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from acld_core.contract import SAMPLE_PERIOD_S
from acld_core.errors import LinearSystemError
from acld_core.linsys import Matrices, PlantModel, normalize_abcd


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
