"""Identification data as segments: checked (u, y) pairs, their channels, unit-RMS scales.

Arrays are (channels, samples): inputs u in N and V, outputs y in m (:mod:`acld_core.contract`).
OKID (:mod:`acld_identification.okid`) and the subspace method
(:mod:`acld_identification.subspace`) take their data through here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from acld_identification.errors import IdentificationError


def segments(u: Any, y: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Checked ``(u, y)`` segment pairs from one record or equally long lists of segments.

    Parameters
    ----------
    u, y : array_like or sequence of array_like
        Inputs, shape (m, samples), and outputs, shape (q, samples), per segment; every
        segment has the same m and q.

    Returns
    -------
    list of (ndarray, ndarray)
        Float pairs, shapes (m, N_i) and (q, N_i).

    Raises
    ------
    IdentificationError
        Mismatched shapes or lengths, NaN or infinite samples, or no segment.
    """
    if isinstance(u, np.ndarray) or not isinstance(u, Sequence):
        u, y = [u], [y]
    if not isinstance(y, Sequence) or len(u) != len(y):
        raise IdentificationError("u and y must both be arrays or equally long lists of segments")
    pairs = []
    for index, (u_seg, y_seg) in enumerate(zip(u, y, strict=True)):
        u_seg = np.atleast_2d(np.asarray(u_seg, dtype=float))
        y_seg = np.atleast_2d(np.asarray(y_seg, dtype=float))
        if u_seg.ndim != 2 or y_seg.ndim != 2:
            raise IdentificationError(f"segment {index}: u and y must be 2-D (channels, samples)")
        if u_seg.shape[1] != y_seg.shape[1]:
            raise IdentificationError(
                f"segment {index}: u has {u_seg.shape[1]} samples, y has {y_seg.shape[1]}; expected equal"
            )
        if not (np.all(np.isfinite(u_seg)) and np.all(np.isfinite(y_seg))):
            raise IdentificationError(f"segment {index}: u or y holds NaN or infinite samples")
        pairs.append((u_seg, y_seg))
    if not pairs:
        raise IdentificationError("no data segments given")
    m, q = pairs[0][0].shape[0], pairs[0][1].shape[0]
    for index, (u_seg, y_seg) in enumerate(pairs):
        if u_seg.shape[0] != m or y_seg.shape[0] != q:
            raise IdentificationError(
                f"segment {index} has {u_seg.shape[0]} inputs and {y_seg.shape[0]} outputs; "
                f"segment 0 has {m} and {q}"
            )
    return pairs


def pairs_u(pairs: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """The input arrays of segment pairs, shapes (m, N_i)."""
    return [seg_u for seg_u, _ in pairs]


def pairs_y(pairs: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """The output arrays of segment pairs, shapes (q, N_i)."""
    return [seg_y for _, seg_y in pairs]


def unit_rms_scales(pairs: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """RMS of every input and output channel over all segments, for scaling to unit RMS.

    Parameters
    ----------
    pairs : sequence of (ndarray, ndarray)
        Segment pairs from :func:`segments`.

    Returns
    -------
    u_scale : ndarray
        Input RMS values, shape (m,), in the inputs' units.
    y_scale : ndarray
        Output RMS values, shape (q,), m.

    Raises
    ------
    IdentificationError
        A channel that is identically zero.
    """
    u_scale = np.sqrt(np.mean(np.hstack(pairs_u(pairs)) ** 2, axis=1))
    y_scale = np.sqrt(np.mean(np.hstack(pairs_y(pairs)) ** 2, axis=1))
    for name, scale in (("u", u_scale), ("y", y_scale)):
        if np.any(scale == 0):
            zero = np.flatnonzero(scale == 0)
            raise IdentificationError(f"{name} has a channel that is identically zero: {zero}")
    return u_scale, y_scale
