"""From recorded messages to identification data: aligned, split at gaps, detrended.

Data convention: arrays of shape (channels, samples); inputs ``speaker_force`` (N) and
``control_voltage`` (V), output ``tip_displacement`` (m), as the contract names them
(:mod:`acld_core.contract`). The alignment on the output's stamps (grid, duplicates, jitter and
gaps, matching by stamp or zero-order hold) is :func:`acld_core.aligned_signals.align_series`; on top of
it, in this order (each step reported in :class:`Signals.issues`):

1. A sample that an input matched by stamp lacks is dropped (the record is split there), and
   so are the output samples before the first sample of a held input.
2. The record is split into segments at every gap; identification never forms an equation
   across a gap (OKID rows come from one segment each).
3. Each segment's channels are detrended (a straight line removed), so offsets and drifts do
   not enter the Markov parameters.
4. Refused with :class:`~acld_core.errors.SignalError`: an input or output with no messages,
   an input that is constant (no excitation), fewer than ``min_samples`` usable samples, or a
   record in which more than half the intervals are irregular.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from acld_bag import BagMessage, BagReader, message_definition
from acld_core.aligned_signals import SamplingIssue, Series, align_series, decode_vector3_stamped
from acld_core.contract import (
    BEAM_NODE,
    PARAMETER_EVENTS_TOPIC,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    SIGNAL_TYPE,
    SIGNALS,
)
from acld_core.errors import SignalError


@dataclass(frozen=True)
class Signals:
    """Aligned, detrended identification data, split into contiguous segments.

    Attributes
    ----------
    dt : float
        Sample period (s), the median stamp interval.
    inputs, outputs : tuple of str
        Channel names.
    u, y : list of ndarray
        Per segment, inputs (len(inputs), samples) and outputs (len(outputs), samples).
    t0_ns : int
        First output stamp (ns).
    start_index : list of int
        Index of each segment's first sample on the full output grid.
    issues : list of SamplingIssue
    """

    dt: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    u: list[np.ndarray]
    y: list[np.ndarray]
    t0_ns: int
    start_index: list[int] = field(default_factory=list)
    issues: list[SamplingIssue] = field(default_factory=list)

    @property
    def samples(self) -> int:
        return sum(seg.shape[1] for seg in self.y)

    def split(self, fraction: float) -> tuple[Signals, Signals]:
        """(identification, validation): the last ``fraction`` of the samples held out."""
        if not 0 < fraction < 1:
            raise SignalError(f"fraction must be in (0, 1), got {fraction!r}")
        cut = round(self.samples * (1 - fraction))
        first_u, first_y, rest_u, rest_y, first_i, rest_i = [], [], [], [], [], []
        seen = 0
        for seg_u, seg_y, start in zip(self.u, self.y, self.start_index, strict=True):
            n = seg_y.shape[1]
            k = min(max(cut - seen, 0), n)
            if k > 0:
                first_u.append(seg_u[:, :k])
                first_y.append(seg_y[:, :k])
                first_i.append(start)
            if k < n:
                rest_u.append(seg_u[:, k:])
                rest_y.append(seg_y[:, k:])
                rest_i.append(start + k)
            seen += n

        def make(u, y, index):
            return Signals(self.dt, self.inputs, self.outputs, u, y, self.t0_ns, index, self.issues)

        return make(first_u, first_y, first_i), make(rest_u, rest_y, rest_i)


def series_from_messages(messages: Iterable[BagMessage], names: Sequence[str]) -> dict[str, Series]:
    """Per signal name (of the contract): (stamps ns int64, values float64) in arrival order.

    Raises
    ------
    SignalError
        A signal topic holds another message type, or a message cannot be decoded.
    """
    for name in names:
        if name not in SIGNALS:
            raise SignalError(f"unknown signal {name!r}; known: {sorted(SIGNALS)}")
    topics = {name: SIGNALS[name].topic for name in names}
    by_topic = {topic: name for name, topic in topics.items()}
    stamps: dict[str, list[int]] = {name: [] for name in topics}
    values: dict[str, list[float]] = {name: [] for name in topics}
    for message in messages:
        name = by_topic.get(message.topic)
        if name is None:
            continue
        if message.type != SIGNAL_TYPE:
            # Decoding another type's bytes as Vector3Stamped gives garbage or a bogus
            # "truncated" error: name the topic and both types instead.
            raise SignalError(
                f"topic {message.topic} holds {message.type} messages; the {name} signal must be "
                f"{SIGNAL_TYPE}"
            )
        decoded = decode_vector3_stamped(message.data)
        stamps[name].append(decoded[0])
        values[name].append(decoded[1 + SIGNALS[name].axis_index])
    return {name: (np.asarray(stamps[name], dtype=np.int64), np.asarray(values[name])) for name in topics}


def _remove_line(x: np.ndarray) -> np.ndarray:
    """Each channel of ``x`` (channels, samples >= 2) minus its least-squares straight line.

    The line's mean and slope in closed form about the middle sample, where the two are
    uncorrelated: the line ``scipy.signal.detrend`` fits (to round-off) in two passes over the
    data instead of an SVD of the (samples, 2) design matrix (0.1 s per call on an hour at
    200 Hz). Returns an array of the shape of ``x``, in its units.
    """
    x = np.asarray(x, dtype=float)
    t = np.arange(x.shape[-1], dtype=float)
    t -= t[-1] / 2.0
    mean = x.mean(axis=-1, keepdims=True)
    # einsum, not a matrix product: a BLAS call this long would wake OpenBLAS's threads.
    slope = np.einsum("...n,n->...", x, t)[..., None] / np.dot(t, t)
    return x - mean - slope * t


def align(
    series: dict[str, Series],
    inputs: Sequence[str] = PLANT_INPUTS,
    outputs: Sequence[str] = PLANT_OUTPUTS,
    jitter_tolerance: float = 0.2,
    min_samples: int = 400,
    detrend: bool = True,
    source: str = "the data",
) -> Signals:
    """Align stamped series for identification (see the module docstring for every rule).

    Parameters
    ----------
    series : dict
        Signal name -> (stamps in ns, shape (N,); values, shape (N,)).
    inputs, outputs : sequence of str
        Names in ``series``; the first output defines the sample grid.
    jitter_tolerance : float
        Allowed deviation of an interval from dt, as a fraction of dt.
    min_samples : int
        Fewest usable samples accepted.
    detrend : bool
        Remove a straight line from each channel of each segment.
    source : str
        Named in error messages (e.g. the bag path).
    """
    for name in (*inputs, *outputs):
        if name not in series or np.asarray(series[name][0]).size == 0:
            topic = SIGNALS[name].topic if name in SIGNALS else name
            raise SignalError(
                f"{name}: no samples on {topic} in {source}; every input must be excited and the "
                "output recorded (choose the inputs to identify with --inputs)"
            )
        stamps, values = (np.asarray(part) for part in series[name])
        bad = ~np.isfinite(values.astype(float))
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise SignalError(
                f"{name}: {int(bad.sum())} non-finite samples (NaN or inf) in {source}, the first "
                f"stamped {int(stamps[first]) * 1e-9:.3f} s; identification needs finite data"
            )
    grid_name = outputs[0]
    others = list(dict.fromkeys(name for name in (*inputs, *outputs) if name != grid_name))
    try:
        aligned = align_series(series, grid_name, others, jitter_tolerance=jitter_tolerance, source=source)
    except SignalError as err:
        raise SignalError(f"{err}; at least {min_samples} needed") from err
    issues = list(aligned.issues)
    irregular = sum(1 for issue in issues if issue.kind in ("gap", "jitter"))
    intervals = aligned.samples - 1
    dt_ns = aligned.dt * 1e9
    if irregular > intervals / 2:
        raise SignalError(
            f"{grid_name} in {source} is not uniformly sampled: {irregular} of {intervals} intervals "
            f"deviate from dt = {dt_ns / 1e6:.3f} ms by more than {jitter_tolerance:.0%}"
        )
    valid = np.all(aligned.present, axis=0)
    u_all = np.vstack([aligned[name] for name in inputs])
    y_all = np.vstack([aligned[name] for name in outputs])
    # Segments: runs of valid samples between gaps (an invalid sample is a gap of its own).
    breaks = np.zeros(aligned.samples + 1, dtype=bool)
    breaks[[issue.index for issue in issues if issue.kind == "gap"]] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[False], valid, [False]]).astype(int)))
    runs = list(zip(edges[::2], edges[1::2], strict=True))  # [start, stop) of valid runs
    pieces = []
    for a, b in runs:
        cuts = [a, *[int(i) for i in np.flatnonzero(breaks[a + 1 : b]) + a + 1], b]
        pieces.extend(itertools.pairwise(cuts))
    u_segments, y_segments, starts = [], [], []
    for a, b in pieces:
        if b - a < 2:
            continue
        seg_u, seg_y = u_all[:, a:b], y_all[:, a:b]
        if detrend:
            seg_u = _remove_line(seg_u)
            seg_y = _remove_line(seg_y)
        u_segments.append(seg_u)
        y_segments.append(seg_y)
        starts.append(int(a))
    total = sum(seg.shape[1] for seg in y_segments)
    if total < min_samples:
        raise SignalError(
            f"{total} usable samples in {source} (after alignment and gaps); at least {min_samples} "
            f"needed ({min_samples * dt_ns / 1e9:.1f} s at dt = {dt_ns / 1e6:.3f} ms)"
        )
    for k, name in enumerate(inputs):
        spread = max(float(np.std(seg[k])) for seg in u_segments)
        level = max(float(np.max(np.abs(series[name][1]))), 1e-300)
        if spread <= 1e-9 * level or spread == 0:
            raise SignalError(
                f"input {name} is constant in {source}: it does not excite the system; "
                "record with it excited, or leave it out with --inputs"
            )
    for k, name in enumerate(outputs):
        if max(float(np.std(seg[k])) for seg in y_segments) == 0:
            raise SignalError(f"output {name} is constant in {source}")
    return Signals(
        dt=aligned.dt,
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        u=u_segments,
        y=y_segments,
        t0_ns=int(aligned.time_ns[0]),
        start_index=starts,
        issues=issues,
    )


def signals_from_messages(
    messages: Iterable[BagMessage],
    inputs: Sequence[str] = PLANT_INPUTS,
    outputs: Sequence[str] = PLANT_OUTPUTS,
    **options,
) -> Signals:
    """Decode the signal topics of ``messages`` and :func:`align` them."""
    series = series_from_messages(messages, tuple(dict.fromkeys((*inputs, *outputs))))
    return align(series, inputs, outputs, **options)


def signals_from_bag(
    path: str | os.PathLike,
    inputs: Sequence[str] = PLANT_INPUTS,
    outputs: Sequence[str] = PLANT_OUTPUTS,
    allow_truncated: bool = False,
    progress: Callable[[int], None] | None = None,
    **options,
) -> tuple[Signals, object]:
    """Read a bag's signal topics and align them; returns (Signals, BagInfo).

    ``progress`` is called with 1 per message read (for a progress bar).
    """
    reader = BagReader(path, allow_truncated=allow_truncated)
    topics = [SIGNALS[name].topic for name in (*inputs, *outputs) if name in SIGNALS]

    def counted():
        for message in reader.messages(topics):
            if progress is not None:
                progress(1)
            yield message

    series = series_from_messages(counted(), tuple(dict.fromkeys((*inputs, *outputs))))
    return align(series, inputs, outputs, source=f"bag {path}", **options), reader.info


def session_parameters(path: str | os.PathLike, node: str = BEAM_NODE) -> dict[str, object]:
    """Parameters of ``node`` in a bag: metadata.yaml custom_data, then /parameter_events.

    Returns a dict such as {'treatment': 'acld', 'temperature_c': 20.0, 'stack': 'paper'};
    later parameter events override earlier values and custom_data.
    """
    from mcap_ros2._dynamic import generate_dynamic

    reader = BagReader(path, allow_truncated=True)
    events = list(reader.messages([PARAMETER_EVENTS_TOPIC]))
    assert reader.info is not None
    found: dict[str, object] = {}
    prefix = f"{node}."
    for key, value in reader.info.custom_data.items():
        if key.startswith(prefix):
            found[key[len(prefix) :]] = value
    if not events:
        return found
    decode = generate_dynamic(
        "rcl_interfaces/msg/ParameterEvent", message_definition("rcl_interfaces/msg/ParameterEvent")
    )
    decoder = decode["rcl_interfaces/msg/ParameterEvent"]
    for message in events:
        event = decoder(message.data)
        if event.node.lstrip("/").split("/")[-1] != node:
            continue
        for parameter in [*event.new_parameters, *event.changed_parameters]:
            value = parameter.value
            kind = value.type
            found[parameter.name] = {
                1: value.bool_value,
                2: value.integer_value,
                3: value.double_value,
                4: value.string_value,
            }.get(kind, found.get(parameter.name))
    return found
