"""The one aligned signal type: the loop's recorded signals on one sample grid.

Data convention: ``values`` has shape (channels, samples), one row per signal name of the
contract (``tip_displacement`` m, ``control_voltage`` V, ``speaker_force`` N); times come from
``header.stamp`` (the sample instant), never from the receive time.

Alignment rules (:func:`align_series`), defined here once for every reader of recorded data:

1. The grid is the stamps of the grid signal (the tip displacement: the beam's samples),
   sorted; a repeated stamp keeps its first sample and is reported as a duplicate.
2. Intervals are compared with the median interval dt: within ``jitter_tolerance * dt`` of dt
   is regular, a longer deviation below 1.5 dt is jitter, 1.5 dt or more is a gap; both are
   reported, with the sample index where they end.
3. Every other signal is taken at each grid stamp. When at least ``EXACT_MATCH_FRACTION`` of
   the grid stamps have a sample with the very same stamp (lockstep; the controller's voltage,
   stamped with the sample it answers), samples are matched by stamp and a grid sample without
   one is marked absent (value 0). Otherwise by zero-order hold: the latest sample stamped at or
   before the grid instant (a realtime speaker runs on its own timer); absent before the first.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Final

import numpy as np

from acld_core.contract import CONTROL_VOLTAGE, SPEAKER_FORCE, TIP_DISPLACEMENT
from acld_core.errors import SignalError

#: Fraction of grid stamps with an exactly matching sample above which a signal is matched by
#: stamp rather than held.
EXACT_MATCH_FRACTION: Final = 0.9
#: Stamps below this (s) are simulated time (lockstep, counted from 0), above it wall-clock time.
SIM_TIME_LIMIT_S: Final = 1e6

#: One recorded signal: (stamps in ns, shape (N,) int64; values, shape (N,) float64).
Series = tuple[np.ndarray, np.ndarray]


def decode_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """Stamp (ns) and x, y, z of a CDR-serialized ``geometry_msgs/msg/Vector3Stamped``.

    Plain CDR (XCDR1, as Fast DDS writes ROS 2 messages) aligns doubles to 8 bytes from the
    payload start, plain XCDR2 to 4; both byte orders.

    Parameters
    ----------
    data : bytes
        The serialized message, with its 4-byte encapsulation header.

    Returns
    -------
    tuple of (int, float, float, float)
        ``header.stamp`` in ns, then ``vector.x``, ``vector.y``, ``vector.z`` (in the unit of
        the signal carried: m, V or N).

    Raises
    ------
    SignalError
        Another encapsulation, or ``data`` too short for the message its header announces.
    """
    if len(data) < 16:
        raise SignalError(f"{len(data)} bytes cannot hold a Vector3Stamped")
    kind = data[1]
    if data[0] != 0 or kind not in (0, 1, 6, 7):
        raise SignalError(f"unsupported CDR encapsulation {data[:2].hex()}")
    endian = "<" if kind in (1, 7) else ">"
    align = 8 if kind in (0, 1) else 4
    sec, nanosec, length = struct.unpack_from(endian + "iII", data, 4)
    offset = 12 + length
    offset += -offset % align
    if 4 + offset + 24 > len(data):
        raise SignalError(f"Vector3Stamped of {len(data)} bytes is truncated (frame_id length {length})")
    x, y, z = struct.unpack_from(endian + "ddd", data, 4 + offset)
    return sec * 1_000_000_000 + nanosec, x, y, z


def encode_vector3_stamped(stamp_ns: int, x: float, y: float, z: float, frame_id: str = "") -> bytes:
    """CDR (little endian) of a ``geometry_msgs/msg/Vector3Stamped``: the inverse of
    :func:`decode_vector3_stamped`, for data made without a ROS graph (tests, synthetic bags).

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp``, ns (split into seconds and nanoseconds).
    x, y, z : float
        ``vector.x``, ``vector.y``, ``vector.z`` (the signal's SI unit: m, V or N).
    frame_id : str
        ``header.frame_id``.

    Returns
    -------
    bytes
        The serialized message: CDR little-endian encapsulation header, then the payload.
    """
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    text = frame_id.encode("utf-8") + b"\0"
    head = b"\x00\x01\x00\x00" + struct.pack("<iII", sec, nanosec, len(text)) + text
    head += b"\0" * ((-(len(head) - 4)) % 8)  # float64 aligned to 8 from the payload start
    return head + struct.pack("<ddd", x, y, z)


@dataclass(frozen=True)
class SamplingIssue:
    """One irregularity of the grid's stamps, or a grid sample a matched signal lacks.

    Attributes
    ----------
    kind : str
        'gap', 'jitter', 'duplicate' or 'missing NAME'.
    index : int
        Index on the grid of the sample after the irregular interval (or the one lacking).
    time_s : float
        Its stamp relative to the first grid stamp (s).
    interval_s : float
        The interval that ended there (s); 0 for duplicates and missing samples.
    """

    kind: str
    index: int
    time_s: float
    interval_s: float

    def __str__(self) -> str:
        where = f"{self.kind} at sample {self.index} (t = {self.time_s:.4f} s)"
        return f"{where}: interval {self.interval_s * 1e3:.3f} ms"


@dataclass(frozen=True)
class AlignedSignals:
    """Recorded signals on one sample grid.

    Attributes
    ----------
    time_ns : ndarray, shape (samples,)
        Grid stamps, ns (int64), strictly increasing.
    names : tuple of str
        Signal name of each row.
    values : ndarray, shape (channels, samples)
        Values in SI units (0 where a signal is absent).
    present : ndarray of bool, shape (channels, samples)
        Whether each signal had a sample for each grid stamp.
    matching : dict
        Per name, 'grid', 'stamp' (matched by stamp) or 'hold' (zero-order hold).
    issues : tuple of SamplingIssue
        What :func:`align_series` found irregular.
    """

    time_ns: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    present: np.ndarray
    matching: dict[str, str] = field(default_factory=dict)
    issues: tuple[SamplingIssue, ...] = ()

    def __post_init__(self) -> None:
        shape = (len(self.names), self.time_ns.size)
        if self.values.shape != shape or self.present.shape != shape:
            raise SignalError(
                f"values {self.values.shape} and present {self.present.shape} must have shape {shape}"
            )

    def __getitem__(self, name: str) -> np.ndarray:
        """The row of signal ``name``, shape (samples,)."""
        return self.values[self._row(name)]

    def seen(self, name: str) -> np.ndarray:
        """Which grid samples had a sample of ``name``, shape (samples,) bool.

        Parameters
        ----------
        name : str
            A signal name of :attr:`names`.

        Returns
        -------
        ndarray of bool, shape (samples,)
            The row of :attr:`present` for ``name``.

        Raises
        ------
        SignalError
            No signal ``name`` is aligned.
        """
        return self.present[self._row(name)]

    def _row(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise SignalError(f"no signal {name!r}; these are aligned: {list(self.names)}") from None

    @property
    def samples(self) -> int:
        """Number of grid samples."""
        return int(self.time_ns.size)

    @property
    def time_s(self) -> np.ndarray:
        """Grid stamps, s."""
        return self.time_ns * 1e-9

    @property
    def dt(self) -> float:
        """Median sample period, s (nan with fewer than 2 samples)."""
        return float(np.median(np.diff(self.time_ns))) * 1e-9 if self.samples > 1 else math.nan

    @property
    def origin_s(self) -> float:
        """Session time zero, s: the first step t_1 = dt for simulated-time stamps (lockstep; a
        bag whose recorder missed the first samples keeps its windows in place), else the first
        sample (wall-clock stamps, realtime)."""
        first = float(self.time_s[0])
        return self.dt if first < SIM_TIME_LIMIT_S else first

    def select(self, keep: np.ndarray) -> AlignedSignals:
        """The grid samples where ``keep`` (bool, shape (samples,)) is true.

        Parameters
        ----------
        keep : ndarray of bool, shape (samples,)
            Which grid samples to keep.

        Returns
        -------
        AlignedSignals
            The kept samples, with the same names, matching and issues.
        """
        return replace(
            self, time_ns=self.time_ns[keep], values=self.values[:, keep], present=self.present[:, keep]
        )

    def window(self, start_s: float, stop_s: float) -> AlignedSignals:
        """The samples with ``start_s <= t - origin_s < stop_s`` (session time, s).

        Parameters
        ----------
        start_s, stop_s : float
            Window bounds in session time (s from :attr:`origin_s`), ``0 <= start_s < stop_s``.

        Returns
        -------
        AlignedSignals
            The samples in the window (see :meth:`select`).

        Raises
        ------
        SignalError
            The bounds are not finite or not ordered as above.
        """
        if not (math.isfinite(start_s) and math.isfinite(stop_s) and 0 <= start_s < stop_s):
            raise SignalError(f"window must satisfy 0 <= start_s < stop_s, got [{start_s}, {stop_s})")
        rel = self.time_s - self.origin_s
        return self.select((rel >= start_s - 1e-9) & (rel < stop_s - 1e-9))

    def first(self, duration_s: float) -> AlignedSignals:
        """The samples of the first ``duration_s`` seconds of the session.

        Parameters
        ----------
        duration_s : float
            Length of the session's start to keep, s (positive, finite).

        Returns
        -------
        AlignedSignals
            The samples with ``t - origin_s < duration_s`` (see :meth:`select`).

        Raises
        ------
        SignalError
            ``duration_s`` is not a positive finite time.
        """
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise SignalError(f"duration_s must be a positive time in s, got {duration_s!r}")
        return self.select(self.time_s - self.origin_s < duration_s - 1e-9)

    # The loop's three signals, by the names a session's metrics use.
    @property
    def tip_m(self) -> np.ndarray:
        """Tip displacement, m, shape (samples,)."""
        return self[TIP_DISPLACEMENT.name]

    @property
    def voltage_v(self) -> np.ndarray:
        """Control voltage, V, shape (samples,) (0 where absent)."""
        return self[CONTROL_VOLTAGE.name]

    @property
    def speaker_n(self) -> np.ndarray:
        """Speaker force, N, shape (samples,) (0 where absent)."""
        return self[SPEAKER_FORCE.name]

    @property
    def voltage_seen(self) -> np.ndarray:
        """Which grid samples had a control voltage, bool, shape (samples,)."""
        return self.seen(CONTROL_VOLTAGE.name)

    @property
    def speaker_seen(self) -> np.ndarray:
        """Which grid samples had a speaker force, bool, shape (samples,)."""
        return self.seen(SPEAKER_FORCE.name)

    @property
    def voltage_found(self) -> int:
        """Number of grid samples with a control voltage."""
        return int(np.count_nonzero(self.voltage_seen))

    @property
    def speaker_found(self) -> int:
        """Number of grid samples with a speaker force."""
        return int(np.count_nonzero(self.speaker_seen))


def _sorted(series: Series) -> Series:
    stamps, values = np.asarray(series[0], dtype=np.int64), np.asarray(series[1], dtype=float)
    if stamps.shape != values.shape or stamps.ndim != 1:
        raise SignalError(f"stamps {stamps.shape} and values {values.shape} must be equal 1-D shapes")
    order = np.argsort(stamps, kind="stable")
    return stamps[order], values[order]


def align_series(
    series: Mapping[str, Series],
    grid: str = TIP_DISPLACEMENT.name,
    names: Sequence[str] | None = None,
    jitter_tolerance: float = 0.2,
    source: str = "the data",
) -> AlignedSignals:
    """Align stamped series on the stamps of ``grid`` (see the module docstring for the rules).

    Parameters
    ----------
    series : mapping
        Signal name -> (stamps in ns, shape (N,); values, shape (N,)).
    grid : str
        The signal whose stamps form the grid (its row is first).
    names : sequence of str, optional
        Signals to align besides ``grid`` (default: every other one in ``series``). A name with
        no samples gives a row that is absent everywhere.
    jitter_tolerance : float
        Allowed deviation of an interval from dt, as a fraction of dt, in (0, 0.5).
    source : str
        Named in error messages (e.g. the bag path).

    Returns
    -------
    AlignedSignals
        ``grid`` first, then ``names`` (or the other series) in order, on the de-duplicated
        sorted grid stamps, with per-signal matching ('grid', 'stamp' or 'hold') and the
        sampling issues found.

    Raises
    ------
    SignalError
        Fewer than 2 distinct grid stamps, or a bad argument.
    """
    if not 0 < jitter_tolerance < 0.5:
        raise SignalError(f"jitter_tolerance must be in (0, 0.5) of dt, got {jitter_tolerance!r}")
    if grid not in series:
        raise SignalError(f"{grid}: no samples in {source}")
    others = [name for name in (series if names is None else names) if name != grid]
    stamps, grid_values = _sorted(series[grid])
    keep = np.ones(stamps.size, dtype=bool)
    keep[1:] = np.diff(stamps) > 0
    issues: list[SamplingIssue] = []
    t_first = int(stamps[0]) if stamps.size else 0
    for index in np.flatnonzero(~keep):
        issues.append(SamplingIssue("duplicate", int(index), (stamps[index] - t_first) / 1e9, 0.0))
    time_ns = stamps[keep]
    if time_ns.size < 2:
        raise SignalError(f"{grid}: {time_ns.size} distinct stamps in {source}; at least 2 needed")
    intervals = np.diff(time_ns)
    dt_ns = float(np.median(intervals))
    gap = intervals >= 1.5 * dt_ns
    jitter = (~gap) & (np.abs(intervals - dt_ns) > jitter_tolerance * dt_ns)
    for index in np.flatnonzero(gap | jitter):
        kind = "gap" if gap[index] else "jitter"
        issues.append(
            SamplingIssue(kind, int(index + 1), (time_ns[index + 1] - t_first) / 1e9, intervals[index] / 1e9)
        )
    rows = [grid_values[keep]]
    seen = [np.ones(time_ns.size, dtype=bool)]
    matching = {grid: "grid"}
    for name in others:
        st, va = _sorted(series[name]) if name in series else (np.zeros(0, np.int64), np.zeros(0))
        index = np.searchsorted(st, time_ns, side="right") - 1
        valid = index >= 0
        index = np.clip(index, 0, None)
        held = va[index] if va.size else np.zeros(time_ns.size)
        exact = valid & (st[index] == time_ns) if st.size else valid
        if st.size and exact.mean() >= EXACT_MATCH_FRACTION:
            matching[name] = "stamp"
            for where in np.flatnonzero(~exact):
                issues.append(
                    SamplingIssue(f"missing {name}", int(where), (time_ns[where] - t_first) / 1e9, 0.0)
                )
            valid = exact
        else:
            matching[name] = "hold"
        rows.append(np.where(valid, held, 0.0))
        seen.append(valid)
    return AlignedSignals(
        time_ns=time_ns,
        names=(grid, *others),
        values=np.vstack(rows),
        present=np.vstack(seen),
        matching=matching,
        issues=tuple(issues),
    )
