"""What a recorder decides, without ROS: topics, stamps, splits, finalization, a full disk.

:class:`RecorderSession` takes the raw CDR bytes a subscription received and writes them to a
rosbag2-layout MCAP bag (:class:`acld_bag.writer.BagWriter`, which splits the storage
files by size or duration); it says which topics of the graph to subscribe to, which stamp each
message is logged with, stops at the first failed write (disk full, quota, I/O error) and
finalizes the bag as far as the disk allows, with the one line to print. ``recorder_node``
only wires it to rclpy.

Times are integer nanoseconds (log time = receive time, publish time = the message's header
stamp where its type starts with one).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import acld_bag as bag
from acld_bag.recording_gaps import TIME_KEY, GapDetector, StallWatch
from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    BEAM_NODE,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    PARAMETER_EVENTS_TOPIC,
    SIGNAL_TYPE,
    SPEAKER_TOPIC,
    TIP_TOPIC,
    VOLTAGE_TOPIC,
)
from acld_core.lockstep import laser_last

CONTRACT_TOPICS = {
    TIP_TOPIC: SIGNAL_TYPE,
    VOLTAGE_TOPIC: SIGNAL_TYPE,
    SPEAKER_TOPIC: SIGNAL_TYPE,
    APPLIED_VOLTAGE_TOPIC: SIGNAL_TYPE,
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
}
DISCOVERED_TOPICS = (PARAMETER_EVENTS_TOPIC, DIAGNOSTICS_TOPIC)
#: Topics whose stamps follow the beam's sample grid: checked for gaps
#: (:class:`acld_bag.recording_gaps.GapDetector`).
GRID_TOPICS = tuple(topic for topic, kind in CONTRACT_TOPICS.items() if kind == SIGNAL_TYPE)
#: Beam parameters stored in the bag's custom_data (as ``acld_beam.<name>``), so that ``era``
#: knows which model the session ran: asked when the beam appears (again until it answers, see
#: :class:`acld_core.retry.RetriedRequest`), then followed on /parameter_events (the beam is the contract's
#: BEAM_NODE).
BEAM_PARAMETERS = (
    "treatment",
    "temperature_c",
    "stack",
    "n_elements",
    "tip_mass_kg",
    "sensor_noise_m",
    "clock",
)


@dataclass(frozen=True)
class RecordSelection:
    """Which topics a recorder records (rosbag2's record options).

    Attributes
    ----------
    topics : tuple of str
        Topics recorded by name.
    all_topics : bool
        Every topic (hidden ones only with ``include_hidden``).
    regex : str
        Topics whose name contains a match of this regular expression.
    exclude_regex : str
        Topics whose name contains a match are not recorded (on top of the others).
    exclude_topics : tuple of str
        Topics not recorded (on top of the others).
    include_hidden : bool
        Hidden topics (a name part starting with ``_``) too.
    contract : bool
        The testbed's contract topics, ``/parameter_events`` and ``/diagnostics`` always (the
        ``acld_recorder`` node's default); False for ``ros2 bag record``.
    """

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    regex: str = ""
    exclude_regex: str = ""
    exclude_topics: tuple[str, ...] = ()
    include_hidden: bool = False
    contract: bool = True

    def wants(self, topic: str) -> bool:
        """True when ``topic`` is to be recorded."""
        if not self.include_hidden and any(part.startswith("_") for part in topic.split("/")):
            return False
        if topic in self.exclude_topics or (self.exclude_regex and re.search(self.exclude_regex, topic)):
            return False
        if self.contract and (topic in CONTRACT_TOPICS or topic in DISCOVERED_TOPICS):
            return True
        return self.all_topics or topic in self.topics or bool(self.regex and re.search(self.regex, topic))


class RecorderSession:
    """One recording: the bag, the topics it tracks, and why it stopped (if it did).

    Parameters
    ----------
    path : str or os.PathLike
        Bag directory to create (refused if it exists: :class:`bag.BagExistsError`).
    selection : RecordSelection
        The topics to record.
    custom_data : mapping of str to str, optional
        Stored in metadata.yaml's ``custom_data`` (the beam's parameters are added to it).
    max_bag_size : int
        Split into a new storage file at this size, bytes (0: never).
    max_bag_duration_s : int
        Split into a new storage file after this long of log time, s (0: never).
    chunk_period_s : float
        A chunk is closed at the latest this long after it was opened, s (wall clock): what
        a SIGKILL can lose.
    tick_period_s : float
        The period at which :meth:`tick` is called, s: a longer pause is a stall of the
        recorder (:attr:`stalls`).
    sim_time : bool
        Log times are the beam's /clock (lockstep) rather than the wall clock; stored in
        custom_data (``acld_recording.time``) so that ``ros2 bag info`` can say so.

    What the bag misses is kept as it is recorded: :attr:`gaps` (the sample grid of the signal
    topics) and :attr:`stalls` (the recorder's own pauses); :meth:`finish` stores both in
    custom_data and says so in its line.
    """

    def __init__(
        self,
        path,
        selection: RecordSelection | None = None,
        *,
        custom_data: Mapping[str, str] | None = None,
        max_bag_size: int = 0,
        max_bag_duration_s: int = 0,
        chunk_period_s: float = 1.0,
        tick_period_s: float = 0.25,
        sim_time: bool = False,
    ) -> None:
        self.selection = selection if selection is not None else RecordSelection()
        self.writer = bag.BagWriter(
            path,
            chunk_period_s=chunk_period_s,
            custom_data=custom_data,
            max_file_size_bytes=int(max_bag_size),
            max_file_duration_ns=int(max_bag_duration_s) * 1_000_000_000,
        )
        self._types: dict[str, str] = {}
        self._stamped: dict[str, bool] = {}
        # Topics whose channel the bag has (added with their first message); the writer's
        # ``counts`` would copy a dict per message to say the same.
        self._declared: set[str] = set()
        #: Messages written so far.
        self.received = 0
        #: Why recording stopped early (a write failed), or None.
        self.failure: str | None = None
        self.writer.custom_data.setdefault(TIME_KEY, "sim" if sim_time else "wall")
        self.gaps = GapDetector(GRID_TOPICS)
        self.stalls = StallWatch(tick_period_s)

    @property
    def path(self):
        return self.writer.path

    @property
    def recording(self) -> bool:
        """True until the bag is finalized or a write failed."""
        return self.failure is None and not self.writer.closed

    @property
    def tracked(self) -> dict[str, str]:
        """Topic -> message type of every topic subscribed to so far."""
        return dict(self._types)

    def contract_topics(self) -> list[tuple[str, str]]:
        """The contract topics (name, type) to subscribe to at start (reliable, deep queue), in
        the order to subscribe: the laser topic last (rule 1 of :mod:`acld_core.lockstep`)."""
        wanted = [(topic, kind) for topic, kind in CONTRACT_TOPICS.items() if self.selection.wants(topic)]
        return laser_last(wanted, topic_of=lambda item: item[0])

    def to_subscribe(self, graph: Iterable[tuple[str, Sequence[str], int]]) -> list[tuple[str, str]]:
        """The topics of ``graph`` to subscribe to now, as (name, type).

        ``graph`` holds (topic, its types, its number of publishers) as the graph lists them.
        A topic is taken when the selection wants it, it is not tracked yet, its first type
        is a message type and it has a publisher (whose QoS the subscription must match).
        """
        chosen = []
        for topic, types, publishers in graph:
            if topic in self._types or not types or publishers <= 0:
                continue
            if not self.selection.wants(topic) or "/msg/" not in types[0]:
                continue
            chosen.append((topic, types[0]))
        return chosen

    def track(self, topic: str, type_name: str) -> None:
        """Record ``topic`` from now on (call once its subscription exists)."""
        type_name = bag.normalize_type_name(type_name)
        self._types[topic] = type_name
        self._stamped[topic] = bag.stamp_first(type_name)

    def record(
        self,
        topic: str,
        data: bytes,
        received_ns: int,
        offered_qos: Callable[[], Sequence[Mapping[str, Any]]] = tuple,
    ) -> bool:
        """Write one message; True when written.

        Parameters
        ----------
        topic : str
            A tracked topic.
        data : bytes
            The message's CDR bytes, written untouched.
        received_ns : int
            Its log time, ns (receive time, or the ROS time under sim time); <= 0 is not
            written (sim time before the first /clock).
        offered_qos : callable
            The publishers' QoS as rosbag2 profile dicts, asked when the topic's first message
            is written (the bag's channel records them).

        A failed write stops the recording (:attr:`failure` says why); nothing more is written.
        """
        if not self.recording or received_ns <= 0:
            return False
        stamp = received_ns
        if self._stamped[topic]:
            try:
                stamp = bag.leading_stamp_ns(data)
            except bag.BagError:
                stamp = received_ns
        try:
            if topic not in self._declared:
                self.writer.add_topic(topic, self._types[topic], offered_qos())
                self._declared.add(topic)
            self.writer.write(topic, data, received_ns, stamp)
        except OSError as err:
            self._fail(err)
            return False
        self.received += 1
        if self._stamped[topic]:
            self.gaps.note(topic, stamp)
        return True

    def note_parameters(self, node: str, values: Mapping[str, object], newer: bool = True) -> None:
        """Keep the beam's model parameters among ``values`` (name -> bool, int, float or str;
        None, another type, is left out) in custom_data; ``newer=False`` (an answer to a
        question asked earlier) keeps what a parameter event stored already."""
        if node.lstrip("/").split("/")[-1] != BEAM_NODE or self.writer.closed:
            return
        for name, value in values.items():
            key = f"{BEAM_NODE}.{name}"
            if name not in BEAM_PARAMETERS or value is None or (not newer and key in self.writer.custom_data):
                continue
            self.writer.custom_data[key] = str(value)

    def tick(self, now_s: float | None = None) -> bool:
        """The periodic work: close a chunk that is due, and time the pause since the last
        tick (monotonic ``now_s``, s; default now). True while still recording."""
        if not self.recording:
            return False
        self.stalls.tick(time.monotonic() if now_s is None else now_s)
        try:
            self.writer.flush_due()
        except OSError as err:
            self._fail(err)
            return False
        return True

    def _fail(self, err: OSError) -> None:
        if self.failure is None:
            # The message whose write failed is counted: the writer holds it in the chunk whose
            # write failed, so the bag can hold it (that chunk fitted, the next record did not).
            self.failure = (
                f"recording to {self.writer.path} stopped at message {self.received + 1}, whose write "
                f"failed: {err.strerror or err}"
            )

    def finish(self) -> str:
        """Finalize the bag (summary, statistics, metadata.yaml); the one line to print.

        After a failed write, or when the disk is still full, the line starts with
        ``error:`` and :attr:`failure` is set; what is on disk stays readable up to its last
        complete chunk. Calling it again returns the same kind of line without writing.
        """
        if not self.writer.closed:
            self.writer.custom_data.update(self.gaps.custom_data(self.stalls.longest_s))
        try:
            info = self.writer.close()
        except Exception as err:  # the disk is still full: what is on disk stays readable
            return self._unfinalized(err)
        if self.failure is not None:
            return f"error: {self.failure}; bag finalized ({bag.describe_prefix(info)})"
        line = f"recorded {info.message_count} messages to {info.path} ({bag.describe_prefix(info)})"
        return line + self.losses()

    def losses(self) -> str:
        """``""``, or what the recording misses, as the tail of the recorder's line."""
        parts = []
        if self.gaps.missing_samples:
            missing, count = self.gaps.missing_samples, self.gaps.gap_count
            parts.append(f"{missing} samples missing in {count} gaps of the sample grid")
        if self.stalls.stalls:
            parts.append(
                f"the recorder stalled {self.stalls.stalls} times, {self.stalls.longest_s:.2f} s at most"
            )
        return f"; warning: {'; '.join(parts)} (ros2 bag info lists them)" if parts else ""

    def _unfinalized(self, err: Exception) -> str:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else f"{type(err).__name__}: {err}"
        detail = ""
        if self.failure is None:
            self.failure = f"finalizing {self.writer.path} failed: {reason}"
        else:
            detail = f"; finalizing failed too: {reason}"
        try:
            readable = bag.describe_prefix(bag.read_info(self.writer.path))
        except bag.BagError as read_err:
            readable = f"nothing readable: {read_err}"
        return f"error: {self.failure}{detail}; the bag is not finalized, readable: {readable}"
