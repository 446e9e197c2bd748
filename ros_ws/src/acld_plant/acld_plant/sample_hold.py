"""The beam simulator's sampling arithmetic: the composed zero-order hold, delays, state carry-over.

Owns :func:`period_matrices` (one sample period of internal ZOH steps), :func:`delay_steps`
(the actuation delay in internal steps), :func:`physical_state_indices` (the states carried
across a model change) and the argument checks of :mod:`acld_plant.simulator`. Times in s,
rates in Hz; the one matrix exponential is :func:`acld_core.sampling.zoh_matrices`.
"""

from __future__ import annotations

import math

import numpy as np

from acld_core.linsys import PlantModel
from acld_core.sampling import zoh_matrices
from acld_plant.errors import SimulatorError


def physical_state_indices(model: PlantModel) -> np.ndarray | None:
    """Indices of the model's physical states (displacements and velocities), from ``meta``.

    ``meta["state_slices"]`` (the beam model's ``displacement`` and ``velocity`` ranges,
    ``[start, stop]`` each), ``meta["physical_states"]`` (a list of state indices) or
    ``meta["n_physical_states"]`` (the first n states) is honoured; None when the model does
    not say.
    """
    meta = model.meta or {}
    slices = meta.get("state_slices")
    if isinstance(slices, dict) and "displacement" in slices and "velocity" in slices:
        indices = np.concatenate([np.arange(*slices["displacement"]), np.arange(*slices["velocity"])])
    elif "physical_states" in meta:
        indices = np.asarray(meta["physical_states"], dtype=int).ravel()
    elif "n_physical_states" in meta:
        indices = np.arange(int(meta["n_physical_states"]))
    else:
        return None
    if indices.size and (indices.min() < 0 or indices.max() >= model.n_states):
        raise SimulatorError(
            f"meta physical state indices must lie in [0, {model.n_states}), got {indices.tolist()}"
        )
    return indices


def check_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise SimulatorError(f"{name} must be a number, got {value!r}") from err
    if not (math.isfinite(value) and value > 0):
        raise SimulatorError(f"{name} must be positive and finite, got {value!r}")
    return value


def delay_steps(actuation_delay_s: float, internal_rate_hz: float, substeps: int) -> int:
    """The actuation delay in internal steps; SimulatorError unless a whole number in 0..substeps.

    Parameters
    ----------
    actuation_delay_s : float
        Delay, s: from 0 to one sample period (``substeps / internal_rate_hz``), a multiple of
        the internal step ``1 / internal_rate_hz`` (to 1e-9 of a step).
    internal_rate_hz : float
        Internal rate, Hz.
    substeps : int
        Internal steps per sample period.
    """
    delay = check_nonnegative("actuation_delay_s", actuation_delay_s)
    steps = delay * internal_rate_hz
    whole = round(steps)
    if abs(steps - whole) > 1e-9 * max(1.0, steps):
        raise SimulatorError(
            f"actuation_delay_s ({delay:g} s) must be a multiple of the internal step "
            f"({1.0 / internal_rate_hz:g} s, 1 / internal_rate_hz)"
        )
    if whole > substeps:
        raise SimulatorError(
            f"actuation_delay_s ({delay:g} s) must be at most one sample period "
            f"({substeps / internal_rate_hz:g} s)"
        )
    return int(whole)


def check_nonnegative(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise SimulatorError(f"{name} must be a number, got {value!r}") from err
    if not (math.isfinite(value) and value >= 0):
        raise SimulatorError(f"{name} must be non-negative and finite, got {value!r}")
    return value


def period_matrices(
    A: np.ndarray, B: np.ndarray, internal_rate_hz: float, substeps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact zero-order hold of one sample period made of ``substeps`` internal steps.

    Parameters
    ----------
    A, B : ndarray
        Continuous model, shapes (n, n) and (n, m).
    internal_rate_hz : float
        Internal rate, Hz (step ``h = 1 / internal_rate_hz``).
    substeps : int
        Internal steps per sample period, n_s >= 1.

    Returns
    -------
    Ad, Bd : ndarray
        ZOH over one internal step, shapes (n, n) and (n, m).
    Phi, Gamma : ndarray
        ZOH over the sample period, ``Ad^n_s`` and ``sum_i Ad^i Bd``, shapes (n, n), (n, m).
    S : ndarray
        ``S[j] = sum_{i < n_s - j} Ad^i Bd``, the state at the period's end per unit of input
        held from internal step j on (``S[0] = Gamma``, ``S[n_s] = 0``), shape (n_s + 1, n, m).
    """
    Ad, Bd = zoh_matrices(A, B, 1.0 / internal_rate_hz)
    Phi = np.linalg.matrix_power(Ad, substeps)
    Gamma = np.zeros_like(Bd)
    power = np.eye(Ad.shape[0])
    for _ in range(substeps):
        Gamma += power @ Bd
        power = Ad @ power
    S = np.zeros((substeps + 1, *Bd.shape))
    power = np.eye(Ad.shape[0])
    for i in range(substeps):
        S[substeps - 1 - i] = S[substeps - i] + power @ Bd
        power = Ad @ power
    return Ad, Bd, Phi, Gamma, S
