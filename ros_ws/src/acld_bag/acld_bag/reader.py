"""Read a bag (:class:`BagReader`, :func:`read_messages`) and describe it (:func:`read_info`).

A finalized bag is described from its MCAP summaries; a truncated one by its readable prefix."""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from acld_bag.errors import (
    EmptyBagError,
    ForeignBagError,
    TruncatedBagError,
)
from acld_bag.metadata import bag_storage_files, check_magic, custom_data_of, qos_from_channel, ros_distro_of
from acld_bag.records import MCAP_MAGIC, METADATA_FILE, BagInfo, BagMessage, BagTopic


@dataclass
class _Tally:
    """What a read of a bag adds up, from its messages (a scan) or from its summaries.

    Attributes
    ----------
    types, qos, hashes, counts : dict by topic name
        Each topic's type name, offered QoS profiles, type description hash and message
        count, in the order the topics were first seen.
    start_ns, end_ns : int or None, int
        First and last log time of the messages counted, ns (None: none yet).
    size : int
        Bytes of the files read.
    rosbag2_record : dict or None
        The MCAP metadata record ``rosbag2`` (None: none read).
    """

    types: dict[str, str] = field(default_factory=dict)
    qos: dict[str, tuple[dict[str, Any], ...]] = field(default_factory=dict)
    hashes: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int = 0
    size: int = 0
    rosbag2_record: dict[str, str] | None = None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def add_topic(self, channel: Any, type_name: str) -> None:
        """The topic of an MCAP ``channel`` of type ``type_name`` (kept from its first channel)."""
        if channel.topic not in self.types:
            self.types[channel.topic] = type_name
            self.qos[channel.topic] = qos_from_channel(channel)
            self.hashes[channel.topic] = channel.metadata.get("topic_type_hash", "")
            self.counts[channel.topic] = 0

    def add_messages(self, topic: str, count: int) -> None:
        """``count`` more messages of ``topic``."""
        self.counts[topic] = self.counts.get(topic, 0) + count

    def add_span(self, first_ns: int, last_ns: int) -> None:
        """Messages logged from ``first_ns`` to ``last_ns``, ns: the span widens to hold them."""
        self.start_ns = first_ns if self.start_ns is None else min(self.start_ns, first_ns)
        self.end_ns = max(self.end_ns, last_ns)

    def info(self, path: Path, storage_files: tuple[Path, ...], finalized: bool, problem: str) -> BagInfo:
        """The :class:`BagInfo` of what was read."""
        return BagInfo(
            path=path,
            storage_file=storage_files[0],
            topics=tuple(
                BagTopic(
                    name=name,
                    type=type_name,
                    offered_qos_profiles=self.qos[name],
                    type_description_hash=self.hashes[name],
                    message_count=self.counts.get(name, 0),
                )
                for name, type_name in self.types.items()
            ),
            message_count=self.message_count,
            start_ns=self.start_ns or 0,
            end_ns=self.end_ns,
            size_bytes=self.size,
            finalized=finalized,
            problem=problem,
            custom_data=custom_data_of(path, self.rosbag2_record),
            storage_files=storage_files,
            ros_distro=ros_distro_of(path, self.rosbag2_record),
        )


class BagReader:
    """Read a rosbag2-layout MCAP bag written by the testbed or by rosbag2.

    Reading streams the files from the start, so a bag whose writer was killed is readable up
    to its last complete chunk. Iterate :meth:`messages`; :attr:`info` describes what was read.
    A split bag (``NAME_0.mcap``, ``NAME_1.mcap``, ...) is read file after file.

    Parameters
    ----------
    path : str or Path
        The bag directory (or one .mcap file).
    allow_truncated : bool
        False (default): :meth:`messages` raises TruncatedBagError after yielding the readable
        prefix of an unfinished bag. True: the prefix is yielded and ``info.problem`` says why
        the bag ended.
    """

    def __init__(self, path: str | os.PathLike, allow_truncated: bool = False):
        self.path = Path(path)
        self.allow_truncated = bool(allow_truncated)
        self.storage_files = tuple(bag_storage_files(self.path))
        self.storage_file = self.storage_files[0]
        check_magic(self.path, self.storage_file)
        self.info: BagInfo | None = None
        #: Message definition (``ros2msg`` schema text) of each type read so far.
        self.definitions: dict[str, str] = {}

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Yield messages in file order (log-time order for the testbed's writer).

        Raises
        ------
        ForeignBagError
            Profile is not ros2 or a channel is not CDR.
        TruncatedBagError
            After the readable prefix, when a file ends early and ``allow_truncated`` is False.
        """
        from mcap.exceptions import EndOfFile, McapError
        from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema, Statistics
        from mcap.stream_reader import StreamReader

        wanted = None if topics is None else set(topics)
        tally = _Tally()
        problem = ""
        read_problem = False
        all_footers = True
        for storage in self.storage_files:
            check_magic(self.path, storage)
            tally.size += storage.stat().st_size
            schemas: dict[int, str] = {}
            channels: dict[int, Channel] = {}
            saw_footer = False
            with storage.open("rb") as stream:
                reader = StreamReader(stream, skip_magic=False, emit_chunks=False, validate_crcs=True)
                records = reader.records
                while True:
                    try:
                        record = next(records)
                    except StopIteration:
                        break
                    except EndOfFile:
                        problem = (
                            f"{storage.name} ends without an MCAP footer after {tally.message_count} "
                            "messages (recording was not finalized, or the file was cut)"
                        )
                        break
                    except (McapError, EOFError, struct.error, ValueError, OSError) as err:
                        problem = (
                            f"{storage.name} ends early or is damaged after {tally.message_count} "
                            f"messages ({err})"
                        )
                        break
                    except Exception as err:  # zstd errors have no common base class
                        problem = (
                            f"{storage.name} ends early or is damaged after {tally.message_count} "
                            f"messages ({type(err).__name__}: {err})"
                        )
                        break
                    if isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            problem = f"message on unknown channel {record.channel_id} in {storage.name}"
                            break
                        tally.add_messages(channel.topic, 1)
                        tally.add_span(record.log_time, record.log_time)
                        if wanted is None or channel.topic in wanted:
                            yield BagMessage(
                                topic=channel.topic,
                                type=schemas.get(channel.schema_id, ""),
                                data=record.data,
                                log_time_ns=record.log_time,
                                publish_time_ns=record.publish_time,
                            )
                    elif isinstance(record, Header):
                        if record.profile != "ros2":
                            raise ForeignBagError(
                                f"bag {self.path}: MCAP profile is {record.profile!r}, expected 'ros2'"
                            )
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
                        self.definitions.setdefault(record.name, record.data.decode("utf-8", "replace"))
                    elif isinstance(record, Channel):
                        if record.message_encoding != "cdr":
                            raise ForeignBagError(
                                f"bag {self.path}: topic {record.topic} has message encoding "
                                f"{record.message_encoding!r}, expected 'cdr'"
                            )
                        if record.id not in channels:
                            channels[record.id] = record
                            tally.add_topic(record, schemas.get(record.schema_id, ""))
                    elif isinstance(record, Metadata) and record.name == "rosbag2":
                        tally.rosbag2_record = dict(record.metadata)
                    elif isinstance(record, (DataEnd, Statistics)):
                        pass
                    elif isinstance(record, Footer):
                        saw_footer = True
            if not problem and not saw_footer:
                problem = f"{storage.name} ends without an MCAP footer (recording was not finalized)"
            if problem:
                read_problem = not saw_footer
                all_footers = False
                break
        has_metadata = self.path.is_dir() and (self.path / METADATA_FILE).is_file()
        finalized = all_footers and not problem and (has_metadata or self.path.is_file())
        if all_footers and not problem and not finalized:
            problem = "metadata.yaml is missing (recording was not finalized)"
        self.info = tally.info(self.path, self.storage_files, finalized, problem)
        if read_problem and not self.allow_truncated:
            raise TruncatedBagError(
                f"bag {self.path} is truncated: {problem}; readable prefix: {describe_prefix(self.info)}",
                readable=self.info,
            )


def describe_prefix(info: BagInfo) -> str:
    """One line: messages per topic and the time span of what could be read."""
    per_topic = ", ".join(f"{t.name} {t.message_count}" for t in info.topics) or "no topics"
    return f"{info.message_count} messages ({per_topic}) over {info.duration_ns / 1e9:.3f} s"


def _summary_info(path: Path, files: Sequence[Path]) -> BagInfo | None:
    """The bag's info from the MCAP summaries alone (footer, statistics, channels, schemas).

    Reads a few kilobytes at the end of each file, whatever the bag's length. None when a file
    has no usable summary (a recording that was not finalized): the caller scans instead.
    """
    from mcap.reader import SeekingReader

    tally = _Tally()
    has_metadata = path.is_dir() and (path / METADATA_FILE).is_file()
    for storage in files:
        check_magic(path, storage)
        file_size = storage.stat().st_size
        tally.size += file_size
        if file_size < 2 * len(MCAP_MAGIC):
            return None
        with storage.open("rb") as stream:
            stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return None
            stream.seek(0)
            try:
                reader = SeekingReader(stream, validate_crcs=True)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return None
                if not has_metadata:
                    for record in reader.iter_metadata():
                        if record.name == "rosbag2":
                            tally.rosbag2_record = dict(record.metadata)
            except Exception:  # any damage: the scan says what it is
                return None
        if header.profile != "ros2":
            raise ForeignBagError(f"bag {path}: MCAP profile is {header.profile!r}, expected 'ros2'")
        statistics = summary.statistics
        for channel_id in sorted(summary.channels):
            channel = summary.channels[channel_id]
            if channel.message_encoding != "cdr":
                raise ForeignBagError(
                    f"bag {path}: topic {channel.topic} has message encoding "
                    f"{channel.message_encoding!r}, expected 'cdr'"
                )
            schema = summary.schemas.get(channel.schema_id)
            tally.add_topic(channel, schema.name if schema is not None else "")
            tally.add_messages(channel.topic, int(statistics.channel_message_counts.get(channel_id, 0)))
        if statistics.message_count:
            tally.add_span(int(statistics.message_start_time), int(statistics.message_end_time))
    finalized = has_metadata or path.is_file()
    return tally.info(
        path,
        tuple(files),
        finalized,
        "" if finalized else "metadata.yaml is missing (recording was not finalized)",
    )


def read_info(path: str | os.PathLike) -> BagInfo:
    """Describe a bag: from the MCAP summaries of a finalized bag (a few kilobytes, whatever
    its length), else by scanning it (a truncated bag is described by its readable prefix)."""
    path = Path(path)
    info = _summary_info(path, bag_storage_files(path))
    if info is not None:
        return info
    reader = BagReader(path, allow_truncated=True)
    for _ in reader.messages():
        pass
    assert reader.info is not None
    return reader.info


def read_messages(
    path: str | os.PathLike, topics: Iterable[str] | None = None, allow_truncated: bool = False
) -> tuple[list[BagMessage], BagInfo]:
    """All messages (optionally only ``topics``) and the bag's info; raises for empty bags."""
    reader = BagReader(path, allow_truncated=allow_truncated)
    messages = list(reader.messages(topics))
    assert reader.info is not None
    if reader.info.message_count == 0:
        raise EmptyBagError(f"bag {reader.path} holds no messages ({reader.info.problem or 'finalized'})")
    return messages, reader.info
