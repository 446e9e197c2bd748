"""Write a bag in the rosbag2 layout with MCAP storage (:class:`BagWriter`).

Layout (as rosbag2 writes it)::

    NAME/metadata.yaml        rosbag2_bagfile_information, version 9
    NAME/NAME_0.mcap          profile ros2, zstd chunks
    NAME/NAME_1.mcap ...      when the recording is split by size or duration

The MCAP file holds one schema per type (encoding ``ros2msg``, data = the ``.msg`` text with
every dependency appended after a line of 80 ``=`` and ``MSG: pkg/msg/Type``), channels with
message encoding ``cdr`` and metadata ``offered_qos_profiles`` and ``topic_type_hash``, a
Statistics record, and a metadata record ``rosbag2`` whose key ``serialized_metadata`` repeats
metadata.yaml. Each chunk is closed at least every ``chunk_period_s`` (1 s), so a writer that
is killed leaves a file readable up to its last closed chunk.

References
----------
MCAP format specification and ros2 profile, https://mcap.dev/spec
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from acld_bag.definitions import message_definition, normalize_type_name, type_hash
from acld_bag.errors import (
    BagError,
    BagExistsError,
)
from acld_bag.metadata import StorageFileSpan, bagfile_information
from acld_bag.qos import qos_to_yaml
from acld_bag.reader import read_info
from acld_bag.records import METADATA_FILE, BagInfo, BagTopic
from acld_core.safe_files import (
    replace_file,
)

# --------------------------------------------------------------------------------------------
# Writer


class BagWriter:
    """Write a rosbag2-layout MCAP bag; refuses to overwrite; a context manager.

    Parameters
    ----------
    path : str or Path
        Bag directory ``NAME``; must not exist. ``NAME/NAME_0.mcap`` and ``NAME/metadata.yaml``
        are created (``NAME_1.mcap`` and so on when the recording is split).
    chunk_period_s : float
        A chunk is closed (compressed, written and flushed to the OS) at the latest this many
        seconds (wall clock) after it was opened, on the next write or :meth:`flush_due`.
    chunk_size_bytes : int
        A chunk is also closed when it grows beyond this size.
    custom_data : mapping of str to str
        rosbag2 ``custom_data`` stored in metadata.yaml (may be updated until :meth:`close`).
    max_file_size_bytes : int
        Split: a new storage file is started before a message that would be written to a file
        of at least this many bytes (rosbag2's ``--max-bag-size``); 0 (default) never splits.
    max_file_duration_ns : int
        Split: a new storage file is started before a message whose log time is at least this
        many nanoseconds after the file's first one (rosbag2's ``--max-bag-duration``); 0
        (default) never splits.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        chunk_period_s: float = 1.0,
        chunk_size_bytes: int = 1 << 20,
        custom_data: Mapping[str, str] | None = None,
        max_file_size_bytes: int = 0,
        max_file_duration_ns: int = 0,
    ):
        if not (isinstance(chunk_period_s, (int, float)) and 0 < chunk_period_s <= 60):
            raise BagError(f"chunk_period_s must be in (0, 60] s, got {chunk_period_s!r}")
        for name, value in (
            ("max_file_size_bytes", max_file_size_bytes),
            ("max_file_duration_ns", max_file_duration_ns),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BagError(f"{name} must be an integer >= 0 (0: no split), got {value!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagExistsError(f"bag {self.path} already exists; refusing to overwrite it")
        if not self.path.name:
            raise BagError(f"bag path {path!r} has no name")
        try:
            self.path.mkdir(parents=True)
        except FileExistsError as err:
            raise BagExistsError(f"bag {self.path} already exists; refusing to overwrite it") from err
        self._chunk_size = int(chunk_size_bytes)
        self._max_size = int(max_file_size_bytes)
        self._max_duration_ns = int(max_file_duration_ns)
        self._chunk_period_ns = int(chunk_period_s * 1e9)
        self._chunk_opened_ns: int | None = None
        self._definitions: dict[str, str] = {}
        self._topics: dict[str, BagTopic] = {}
        self._counts: dict[str, int] = {}
        self._sequence = 0
        #: Per storage file: [path, first log time or None, last log time, message count].
        self._files: list[list[Any]] = []
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self._closed = False
        self._open_file()

    def _open_file(self) -> None:
        """Start storage file ``NAME_<k>.mcap`` and declare every topic known so far in it."""
        from mcap.writer import CompressionType, Writer

        from acld_bag.mcap_append import appender

        self.storage_file = self.path / f"{self.path.name}_{len(self._files)}.mcap"
        self._stream = self.storage_file.open("xb")
        self._writer = Writer(self._stream, chunk_size=self._chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="acld_bag")
        self._append = appender(self._writer)  # add_message's bytes, fewer calls
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._files.append([self.storage_file, None, 0, 0])
        self._pending_bytes = 0
        self._chunk_opened_ns = None
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic: BagTopic) -> None:
        if topic.type not in self._schemas:
            self._schemas[topic.type] = self._writer.register_schema(
                name=topic.type, encoding="ros2msg", data=self._definitions[topic.type].encode("utf-8")
            )
        metadata = {"offered_qos_profiles": qos_to_yaml(topic.offered_qos_profiles)}
        if topic.type_description_hash:
            metadata["topic_type_hash"] = topic.type_description_hash
        self._channels[topic.name] = self._writer.register_channel(
            topic=topic.name, message_encoding="cdr", schema_id=self._schemas[topic.type], metadata=metadata
        )

    def _finish_file(self) -> None:
        """Write the open file's summary and the rosbag2 metadata record, and close it."""
        serialized = yaml.safe_dump(self._metadata()["rosbag2_bagfile_information"], sort_keys=False)
        try:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": serialized, "ros_distro": "jazzy"})
            self._writer.finish()
        finally:
            self._stream.close()

    def _split_due(self, log_time_ns: int) -> bool:
        current = self._files[-1]
        if current[3] == 0:
            return False
        if self._max_duration_ns and log_time_ns - current[1] >= self._max_duration_ns:
            return True
        return bool(self._max_size) and self._stream.tell() + self._pending_bytes >= self._max_size

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    @property
    def storage_files(self) -> tuple[Path, ...]:
        """The storage files written so far, in order."""
        return tuple(entry[0] for entry in self._files)

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        definition: str | None = None,
    ) -> None:
        """Declare a topic (once). ``definition`` defaults to the one built from the ament index."""
        self._check_open()
        if not isinstance(name, str) or not name.startswith("/"):
            raise BagError(f"topic name must be an absolute ROS name such as '/clock', got {name!r}")
        type_name = normalize_type_name(type_name)
        if name in self._topics:
            if self._topics[name].type != type_name:
                raise BagError(f"topic {name} already added with type {self._topics[name].type}")
            return
        if type_name not in self._definitions:
            text = definition if definition is not None else message_definition(type_name)
            self._definitions[type_name] = text
        topic = BagTopic(
            name=name,
            type=type_name,
            offered_qos_profiles=tuple(dict(p) for p in offered_qos_profiles),
            type_description_hash=type_hash(type_name),
        )
        self._register(topic)
        self._topics[name] = topic
        self._counts[name] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one raw CDR message; ``log_time_ns`` = receive time, publish time = its stamp."""
        # The recorder's path for every message: plain comparisons and one lookup each, no
        # helper calls that the common case (no split, chunk not due) does not need.
        if self._closed:
            raise BagError(f"bag {self.path} is already closed")
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f"topic {topic!r} was not added to bag {self.path}; call add_topic first")
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if (self._max_duration_ns or self._max_size) and self._split_due(log_time_ns):
            self._finish_file()
            self._open_file()
            channel = self._channels[topic]
        self._append(
            channel,
            log_time_ns,
            data if type(data) is bytes else bytes(data),
            publish_time_ns,
            self._sequence,
        )
        self._sequence += 1
        self._pending_bytes += len(data) + 31  # message record overhead
        self._counts[topic] += 1
        current = self._files[-1]
        if current[1] is None or log_time_ns < current[1]:
            current[1] = log_time_ns
        if log_time_ns > current[2]:
            current[2] = log_time_ns
        current[3] += 1
        if self._chunk_opened_ns is None:
            self._chunk_opened_ns = time.monotonic_ns()
        elif time.monotonic_ns() - self._chunk_opened_ns >= self._chunk_period_ns:
            self.flush()

    def flush_due(self) -> bool:
        """Close the open chunk if it is older than ``chunk_period_s``; True if one was closed."""
        if self._closed or self._chunk_opened_ns is None:
            return False
        if time.monotonic_ns() - self._chunk_opened_ns < self._chunk_period_ns:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the open chunk now and hand everything written to the operating system."""
        self._check_open()
        self._writer.flush()
        self._stream.flush()
        self._pending_bytes = 0
        self._chunk_opened_ns = None

    def close(self) -> BagInfo:
        """Finish the MCAP summary (statistics, indexes, rosbag2 metadata) and metadata.yaml.

        The returned info is read from the summaries just written (it does not rescan the bag).
        """
        if self._closed:
            return read_info(self.path)
        metadata = self._metadata()
        try:
            self._finish_file()
        finally:
            self._closed = True
        replace_file(self.path / METADATA_FILE, yaml.safe_dump(metadata, sort_keys=False))
        return read_info(self.path)

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is already closed")

    def _metadata(self) -> dict[str, Any]:
        topics = [replace(topic, message_count=self._counts[topic.name]) for topic in self._topics.values()]
        files = [
            StorageFileSpan(path.name, first or 0, last, count) for path, first, last, count in self._files
        ]
        return bagfile_information(topics, files, self.custom_data)
