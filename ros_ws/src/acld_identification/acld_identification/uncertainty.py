"""95 % intervals on modal frequency and damping by the delete-one-block jackknife.

The record is cut into K contiguous blocks of equal length (``BLOCKS``, 10). The model is
identified K more times at the chosen order, each time without one block (the subspace method
reuses its Gram matrix minus that block's share; OKID refits without the block). Each final mode
is matched to the nearest admissible pole of every replicate (within 5 % in frequency). With
theta_(k) the replicate estimates and theta_bar their mean, the jackknife variance is

    var = (K - 1) / K * sum_k (theta_(k) - theta_bar)^2,

and the interval theta_hat -/+ t_(0.975, K-1) sqrt(var), Student's t with K - 1 degrees of
freedom. Damping is treated on a log scale (the interval is multiplicative and stays positive).
Replicates in which a mode has no matching pole are left out of that mode's interval (with
fewer than 3 left the interval is NaN).

References
----------
B. Efron, C. Stein, "The jackknife estimate of variance", Annals of Statistics 9(3), 1981.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.stats import t as student_t

from acld_core.contract import INTERVAL_LEVEL
from acld_core.linsys import pole_mode, sampled_poles_to_s
from acld_identification import modal
from acld_identification.errors import IdentificationError
from acld_identification.stabilization import admissible

BLOCKS = 10
MATCH_TOLERANCE = 0.05
#: A mode is reproduced by the data blocks when its 95 % interval is narrower than this in
#: frequency (relative full width) and in damping (ratio of the bounds).
REPRODUCED_FREQUENCY_WIDTH = 0.04
REPRODUCED_DAMPING_RATIO = 4.0
NOT_REPRODUCED = "not reproduced across data blocks"


class Pole(NamedTuple):
    """A pole as frequency (Hz) and damping ratio."""

    frequency_hz: float
    damping_ratio: float


def poles(A: np.ndarray, dt: float) -> list[Pole]:
    """Oscillatory poles of a discrete A (upper half plane) as (frequency Hz, damping)."""
    lam = np.linalg.eigvals(np.atleast_2d(A)).astype(complex)
    lam = lam[modal.is_mode(lam)]
    modes = [pole_mode(s) for s in sampled_poles_to_s(lam, dt)]
    return [Pole(mode.frequency_hz, mode.damping_ratio) for mode in modes]


def match(modes, replicate, dt: float, priority=None) -> np.ndarray:
    """(frequency Hz, damping) of the replicate pole nearest each mode; NaN where none.

    Among the replicate's admissible poles within ``MATCH_TOLERANCE`` in frequency, the one
    with the least |df| / f + 0.1 |d log zeta| (each replicate pole serves one mode at most).

    Parameters
    ----------
    modes : list of EraMode
        The final modes.
    replicate : list of EraMode or Pole
        Poles of one replicate.
    dt : float
        Sample period (s).
    priority : sequence of int, optional
        Order in which the modes pick their pole (default: as given); the identification lets
        the modes stable over the most orders pick first, so that a spurious neighbour cannot
        take a physical mode's pole.

    Returns
    -------
    ndarray, shape (len(modes), 2)
    """
    out = np.full((len(modes), 2), np.nan)
    candidates = [p for p in replicate if admissible(p, dt)]
    used: set[int] = set()
    for i in range(len(modes)) if priority is None else priority:
        mode = modes[i]
        best, best_distance = None, np.inf
        for j, other in enumerate(candidates):
            df = abs(other.frequency_hz - mode.frequency_hz) / mode.frequency_hz
            if j in used or df > MATCH_TOLERANCE or mode.damping_ratio <= 0:
                continue
            distance = df + 0.1 * abs(math.log(other.damping_ratio / mode.damping_ratio))
            if distance < best_distance:
                best, best_distance = j, distance
        if best is not None:
            used.add(best)
            out[i] = candidates[best].frequency_hz, candidates[best].damping_ratio
    return out


def jackknife_intervals(
    full: np.ndarray, replicates: np.ndarray, level: float = INTERVAL_LEVEL
) -> np.ndarray:
    """Jackknife intervals on frequency (linear) and damping (log scale).

    Parameters
    ----------
    full : ndarray, shape (modes, 2)
        Estimates from all the data: frequency (Hz), damping ratio.
    replicates : ndarray, shape (K, modes, 2)
        Delete-one-block estimates (NaN where a mode was not found).
    level : float
        Coverage of the interval.

    Returns
    -------
    ndarray, shape (modes, 2, 2)
        [mode, quantity, (low, high)].
    """
    full = np.asarray(full, dtype=float)
    replicates = np.asarray(replicates, dtype=float)
    if replicates.ndim != 3 or replicates.shape[1:] != full.shape:
        raise IdentificationError(
            f"replicates must have shape (K, {full.shape[0]}, 2), got {replicates.shape}"
        )
    if not 0 < level < 1:
        raise IdentificationError(f"level must be in (0, 1), got {level!r}")
    out = np.full((full.shape[0], 2, 2), np.nan)
    for i in range(full.shape[0]):
        for j in range(2):
            values = replicates[:, i, j]
            values = values[np.isfinite(values) & (values > 0)]
            K = values.size
            if K < 3 or not full[i, j] > 0:
                continue
            if j == 1:
                values, centre = np.log(values), math.log(full[i, j])
            else:
                centre = full[i, j]
            half = student_t.ppf(0.5 + level / 2, K - 1) * math.sqrt(
                (K - 1) / K * np.sum((values - values.mean()) ** 2)
            )
            low, high = centre - half, centre + half
            out[i, j] = (math.exp(low), math.exp(high)) if j == 1 else (low, high)
    return out


def blocks_of(signals, blocks: int = BLOCKS):
    """Per block k, the data without it: (u segments, y segments) lists, for OKID replicates."""
    total = signals.samples
    edges = [round(total * k / blocks) for k in range(blocks + 1)]
    out = []
    for k in range(blocks):
        lo, hi = edges[k], edges[k + 1]
        us, ys = [], []
        seen = 0
        for seg_u, seg_y in zip(signals.u, signals.y, strict=True):
            n = seg_y.shape[1]
            a, b = max(lo - seen, 0), min(hi - seen, n)
            if b <= 0 or a >= n:  # block not in this segment
                us.append(seg_u)
                ys.append(seg_y)
            else:
                if a > 0:
                    us.append(seg_u[:, :a])
                    ys.append(seg_y[:, :a])
                if b < n:
                    us.append(seg_u[:, b:])
                    ys.append(seg_y[:, b:])
            seen += n
        out.append((us, ys))
    return out


def reproduced(mode, bounds: np.ndarray) -> bool:
    """Whether the replicates reproduce ``mode``: its interval exists and is narrow.

    ``bounds`` is the mode's entry of :func:`jackknife_intervals` (shape (2, 2)). A physical
    mode is found in every replicate at nearly the same frequency and damping; a pole that
    models one record's noise is not (its interval is missing or spans a factor in damping).
    """
    (f_low, f_high), (z_low, z_high) = np.asarray(bounds, dtype=float)
    if not np.all(np.isfinite([f_low, f_high, z_low, z_high])) or z_low <= 0:
        return False
    width = (f_high - f_low) / mode.frequency_hz
    return bool(width < REPRODUCED_FREQUENCY_WIDTH and z_high / z_low < REPRODUCED_DAMPING_RATIO)
