"""Bags in the rosbag2 layout with MCAP storage: writer, reader and message definitions.

No rclpy here: the writer takes, and the reader returns, raw CDR bytes together with the
ROS type name (``pkg/msg/Type``). Times are integer nanoseconds at this boundary.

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

import datetime
import io
import json
import os
import struct
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from acld_core.safe_files import (
    expect_mapping,
    expect_strings,
    load_plain_yaml,
    path_inside,
    read_plain_yaml,
    replace_file,
)
from acld_identification.errors import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    EmptyBagError,
    ForeignBagError,
    SchemaError,
    TruncatedBagError,
)
from acld_identification.recording_gaps import GAPS_KEY, MISSING_KEY, TIME_KEY, gaps_from_custom_data

METADATA_FILE = "metadata.yaml"
#: Size limit of a bag's metadata.yaml, bytes (a day of recording split hourly needs a few kB).
METADATA_MAX_BYTES = 4 * 1024 * 1024
METADATA_VERSION = 9
SEPARATOR = "=" * 80
MCAP_MAGIC = b"\x89MCAP0\r\n"
PRIMITIVE_TYPES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)
#: Types whose CDR payload starts with a stamp (sec int32, nanosec uint32) right after the
#: 4-byte encapsulation header: their first field is a std_msgs/Header or a Time.
_STAMP_FIRST_FIELD = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


# --------------------------------------------------------------------------------------------
# Message definitions from the ament index


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``; raise SchemaError otherwise."""
    if not isinstance(type_name, str):
        raise SchemaError(f"type_name must be a string such as 'std_msgs/msg/Header', got {type_name!r}")
    parts = type_name.strip().split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(parts) and parts[1] == "msg":
        return type_name.strip()
    raise SchemaError(f"type_name {type_name!r} is not of the form 'pkg/msg/Type'")


def _share_dir(package: str) -> Path:
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError as err:
        raise SchemaError(
            f"message package {package!r} is not in the ament index (AMENT_PREFIX_PATH); "
            "source the environment script first"
        ) from err


def msg_text(type_name: str) -> str:
    """The ``.msg`` text of ``type_name`` as installed in the ament index share directory."""
    package, _, name = normalize_type_name(type_name).split("/")
    path = _share_dir(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as err:
        raise SchemaError(f"no definition for {type_name}: cannot read {path}") from err


def _fields(type_name: str, text: str | None = None) -> list[tuple[str, bool]]:
    """(base type, is_primitive) of every field of a ``.msg``, in order; constants left out."""
    package = normalize_type_name(type_name).split("/")[0]
    text = msg_text(type_name) if text is None else text
    found: list[tuple[str, bool]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2 or "=" in tokens[1] or "=" in tokens[0]:
            continue
        base = tokens[0].split("[", 1)[0].split("<=", 1)[0]
        if base in PRIMITIVE_TYPES:
            found.append((base, True))
        elif "/" in base:
            found.append((normalize_type_name(base), False))
        elif base == "Header":
            found.append(("std_msgs/msg/Header", False))
        else:
            found.append((f"{package}/msg/{base}", False))
    return found


def field_types(type_name: str, text: str | None = None) -> list[str]:
    """Complex field types of a ``.msg`` (``pkg/msg/Type``), in order of appearance."""
    return [base for base, primitive in _fields(type_name, text) if not primitive]


def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition: the type's text, then every dependency appended.

    Each dependency (depth first, each once) follows a line of 80 ``=`` and a line
    ``MSG: pkg/msg/Type``, as rosbag2 writes MCAP schemas.
    """
    type_name = normalize_type_name(type_name)
    main = msg_text(type_name)
    order: list[str] = []

    def visit(name: str, text: str) -> None:
        for dependency in field_types(name, text):
            if dependency not in order and dependency != type_name:
                order.append(dependency)
                visit(dependency, msg_text(dependency))

    visit(type_name, main)
    parts = [main.rstrip("\n")]
    for dependency in order:
        parts.append(f"{SEPARATOR}\nMSG: {dependency}\n{msg_text(dependency).rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash from the installed ``.json`` type description, or '' if unknown."""
    package, _, name = normalize_type_name(type_name).split("/")
    path = _share_dir(package) / "msg" / f"{name}.json"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    for entry in document.get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return str(entry.get("hash_string", ""))
    return ""


def stamp_first(type_name: str) -> bool:
    """True when the type's first field is a std_msgs/Header or a builtin_interfaces/Time."""
    fields = _fields(type_name)
    return bool(fields) and fields[0][0] in _STAMP_FIRST_FIELD


def leading_stamp_ns(data: bytes) -> int:
    """Stamp (ns) of a CDR message whose first field is a Header or a Time."""
    if len(data) < 12:
        raise BagError(f"CDR message of {len(data)} bytes is too short to hold a stamp")
    little = data[1] == 1
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def default_bag_name() -> str:
    """rosbag2's default bag name: rosbag2_YYYY_MM_DD-HH_MM_SS (local time)."""
    return datetime.datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


# --------------------------------------------------------------------------------------------
# QoS profiles as plain data


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize offered QoS profiles (rosbag2 v9 style dicts) as the YAML string of a channel."""
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip()


def qos_profile(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = 0,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) stores it.

    Durations of 0 ns mean "infinite", written as rosbag2 does (sec 2147483647, nsec 4294967295).
    """

    def duration(ns: int) -> dict[str, int]:
        if ns <= 0 or ns >= 2**63 - 1:
            return {"sec": 2147483647, "nsec": 4294967295}
        return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}

    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": duration(deadline_ns),
        "lifespan": duration(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": False,
    }


# --------------------------------------------------------------------------------------------
# Records


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, ROS type, QoS, hash, and how many messages it holds."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[dict[str, Any], ...] = ()
    type_description_hash: str = ""
    message_count: int = 0


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: raw CDR ``data``; log time = receive time, publish time = stamp (ns)."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds (or, for a truncated bag, its readable prefix).

    Attributes
    ----------
    path : Path
        The bag directory.
    storage_file : Path
        The (first) MCAP file.
    topics : tuple of BagTopic
        Topics, in channel order, with message counts.
    message_count : int
        Messages in total.
    start_ns, end_ns : int
        First and last log time (ns since the epoch); 0 for an empty bag.
    size_bytes : int
        Size of the MCAP file.
    finalized : bool
        True when the MCAP summary and metadata.yaml were written (a clean stop).
    problem : str
        Why the bag is not complete ('' when finalized and intact).
    custom_data : dict
        rosbag2 ``custom_data`` of metadata.yaml (the testbed stores the beam's parameters).
    storage_files : tuple of Path
        Every MCAP file of the bag, in order (more than one when the recording was split).
    ros_distro : str
        The ROS distribution that wrote the bag ('' when the bag does not say).
    """

    path: Path
    storage_file: Path
    topics: tuple[BagTopic, ...]
    message_count: int
    start_ns: int
    end_ns: int
    size_bytes: int
    finalized: bool
    problem: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)
    storage_files: tuple[Path, ...] = ()
    ros_distro: str = ""

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    def topic(self, name: str) -> BagTopic | None:
        return next((topic for topic in self.topics if topic.name == name), None)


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

        from acld_identification import mcap_append

        self.storage_file = self.path / f"{self.path.name}_{len(self._files)}.mcap"
        self._stream = self.storage_file.open("xb")
        self._writer = Writer(self._stream, chunk_size=self._chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="acld_identification")
        self._append = mcap_append.appender(self._writer)  # add_message's bytes, fewer calls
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


@dataclass(frozen=True)
class StorageFileSpan:
    """One storage file as metadata.yaml lists it: name, first and last log time (ns), count."""

    name: str
    start_ns: int
    end_ns: int
    message_count: int


def bagfile_information(
    topics: Sequence[BagTopic], files: Sequence[StorageFileSpan], custom_data: Mapping[str, str] | None
) -> dict[str, Any]:
    """The metadata.yaml document (``rosbag2_bagfile_information``, version 9) of a bag.

    Parameters
    ----------
    topics : sequence of BagTopic
        Every topic, in the order to list, each with its message count.
    files : sequence of StorageFileSpan
        The storage files in order; the bag's start and duration are taken from them.
    custom_data : mapping of str to str, optional
        rosbag2 ``custom_data`` (None or empty: none).
    """
    used = [f for f in files if f.message_count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.end_ns for f in used), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(topic.message_count for topic in topics),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic.name,
                        "type": topic.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [dict(p) for p in topic.offered_qos_profiles],
                        "type_description_hash": topic.type_description_hash,
                    },
                    "message_count": topic.message_count,
                }
                for topic in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.name for f in files],
            "files": [
                {
                    "path": f.name,
                    "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                    "duration": {"nanoseconds": max(0, f.end_ns - f.start_ns)},
                    "message_count": f.message_count,
                }
                for f in files
            ],
            "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()} or None,
            "ros_distro": "jazzy",
        }
    }


# --------------------------------------------------------------------------------------------
# Reader


def file_order(path: Path) -> tuple[int, str]:
    """Sort key of ``NAME_<k>.mcap``: the split index k, then the name."""
    head, _, tail = path.stem.rpartition("_")
    return (int(tail) if head and tail.isdigit() else -1, path.name)


def read_bag_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of the bag directory ``path``, its fields checked.

    metadata.yaml is read through :mod:`acld_core.safe_files` (a regular file of at most
    :data:`METADATA_MAX_BYTES`, plain YAML without aliases); ``storage_identifier`` must be a
    string, ``relative_file_paths`` a list of strings, ``custom_data`` a mapping and
    ``ros_distro`` a string, where given.

    Raises
    ------
    ForeignBagError
        One line naming the file and the field.
    """
    metadata = path / METADATA_FILE
    document = read_plain_yaml(metadata, "bag metadata", max_bytes=METADATA_MAX_BYTES, error=ForeignBagError)
    where = f"bag metadata {metadata}"
    document = expect_mapping(document, where, error=ForeignBagError)
    info = expect_mapping(
        document.get("rosbag2_bagfile_information"),
        f"{where}: rosbag2_bagfile_information",
        error=ForeignBagError,
    )
    for key in ("storage_identifier", "ros_distro"):
        if info.get(key) is not None and not isinstance(info[key], str):
            raise ForeignBagError(f"{where}: {key} must be a string, got {type(info[key]).__name__}")
    if info.get("relative_file_paths") is not None:
        expect_strings(info["relative_file_paths"], f"{where}: relative_file_paths", error=ForeignBagError)
    if info.get("custom_data") is not None:
        expect_mapping(info["custom_data"], f"{where}: custom_data", error=ForeignBagError)
    return info


def _storage_files(path: Path) -> list[Path]:
    """The MCAP files of a bag directory (or the file itself); raise for missing/foreign paths.

    The files listed in metadata.yaml must lie inside the bag directory."""
    if not path.exists():
        raise BagNotFoundError(f"no bag at {path}")
    if path.is_file():
        return [path]
    metadata = path / METADATA_FILE
    if metadata.is_file():
        info = read_bag_metadata(path)
        storage = info.get("storage_identifier") or ""
        relative = list(info.get("relative_file_paths") or [])
        if storage != "mcap":
            raise ForeignBagError(f"bag {path} uses storage {storage!r}; only 'mcap' is supported")
        if not relative:
            raise ForeignBagError(f"bag {path}: metadata.yaml lists no storage file")
        files = [
            path_inside(name, path, f"bag {path}: storage file", error=ForeignBagError) for name in relative
        ]
        for candidate in files:
            if not candidate.is_file():
                raise TruncatedBagError(
                    f"bag {path}: storage file {candidate.name} listed in metadata is missing"
                )
        return files
    candidates = sorted(path.glob("*.mcap"), key=file_order)
    if not candidates:
        if any(path.iterdir()):
            raise ForeignBagError(f"{path} holds neither metadata.yaml nor an .mcap file: not a rosbag2 bag")
        raise EmptyBagError(f"bag directory {path} is empty (no metadata.yaml, no .mcap file)")
    return candidates


def _bag_metadata(path: Path, rosbag2_record: Mapping[str, str] | None) -> dict[str, Any]:
    """rosbag2_bagfile_information from metadata.yaml, else from the MCAP ``rosbag2`` record."""
    metadata = path / METADATA_FILE if path.is_dir() else None
    if metadata is not None and metadata.is_file():
        return dict(read_bag_metadata(path))
    if rosbag2_record and "serialized_metadata" in rosbag2_record:
        try:
            loaded = load_plain_yaml(
                str(rosbag2_record["serialized_metadata"]),
                f"bag {path}: rosbag2 record",
                error=ForeignBagError,
            )
            found = dict(loaded) if isinstance(loaded, dict) else {}
        except ForeignBagError:
            found = {}  # a copy of metadata.yaml inside the MCAP file: unusable, ignored
        found.setdefault("ros_distro", rosbag2_record.get("ros_distro", ""))
        return found
    return {}


def _custom_data(path: Path, rosbag2_record: Mapping[str, str] | None) -> dict[str, str]:
    try:
        found = _bag_metadata(path, rosbag2_record).get("custom_data") or {}
        return {str(k): str(v) for k, v in found.items()}
    except (AttributeError, TypeError):
        return {}


def _ros_distro(path: Path, rosbag2_record: Mapping[str, str] | None) -> str:
    return str(_bag_metadata(path, rosbag2_record).get("ros_distro") or "")


def _qos_from_channel(channel: Any) -> tuple[dict[str, Any], ...]:
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = load_plain_yaml(str(text), "offered_qos_profiles", error=ForeignBagError) if text else ()
    except ForeignBagError:
        return ()  # QoS of a topic are informative only: unreadable ones are left out
    if not isinstance(profiles, list):
        return ()
    return tuple(profile for profile in profiles if isinstance(profile, dict))


def _check_magic(bag_path: Path, storage: Path) -> None:
    with storage.open("rb") as stream:
        magic = stream.read(len(MCAP_MAGIC))
    if len(magic) < len(MCAP_MAGIC):
        raise EmptyBagError(f"bag {bag_path}: {storage.name} has {len(magic)} bytes, no MCAP header")
    if magic != MCAP_MAGIC:
        raise ForeignBagError(f"bag {bag_path}: {storage.name} is not an MCAP file (bad magic)")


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
        self.storage_files = tuple(_storage_files(self.path))
        self.storage_file = self.storage_files[0]
        _check_magic(self.path, self.storage_file)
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
        topic_types: dict[str, str] = {}
        topic_qos: dict[str, tuple[dict[str, Any], ...]] = {}
        topic_hash: dict[str, str] = {}
        counts: dict[str, int] = {}
        start_ns: int | None = None
        end_ns = 0
        problem = ""
        read_problem = False
        all_footers = True
        rosbag2_record: dict[str, str] | None = None
        size = 0
        for storage in self.storage_files:
            _check_magic(self.path, storage)
            size += storage.stat().st_size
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
                            f"{storage.name} ends without an MCAP footer after {sum(counts.values())} "
                            "messages (recording was not finalized, or the file was cut)"
                        )
                        break
                    except (McapError, EOFError, struct.error, ValueError, OSError) as err:
                        problem = (
                            f"{storage.name} ends early or is damaged after {sum(counts.values())} "
                            f"messages ({err})"
                        )
                        break
                    except Exception as err:  # zstd errors have no common base class
                        problem = (
                            f"{storage.name} ends early or is damaged after {sum(counts.values())} "
                            f"messages ({type(err).__name__}: {err})"
                        )
                        break
                    if isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            problem = f"message on unknown channel {record.channel_id} in {storage.name}"
                            break
                        counts[channel.topic] = counts.get(channel.topic, 0) + 1
                        start_ns = record.log_time if start_ns is None else min(start_ns, record.log_time)
                        end_ns = max(end_ns, record.log_time)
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
                            if record.topic not in topic_types:
                                topic_types[record.topic] = schemas.get(record.schema_id, "")
                                topic_qos[record.topic] = _qos_from_channel(record)
                                topic_hash[record.topic] = record.metadata.get("topic_type_hash", "")
                                counts.setdefault(record.topic, 0)
                    elif isinstance(record, Metadata) and record.name == "rosbag2":
                        rosbag2_record = dict(record.metadata)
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
        self.info = BagInfo(
            path=self.path,
            storage_file=self.storage_file,
            topics=tuple(
                BagTopic(
                    name=name,
                    type=type_name,
                    offered_qos_profiles=topic_qos[name],
                    type_description_hash=topic_hash[name],
                    message_count=counts.get(name, 0),
                )
                for name, type_name in topic_types.items()
            ),
            message_count=sum(counts.values()),
            start_ns=start_ns or 0,
            end_ns=end_ns,
            size_bytes=size,
            finalized=finalized,
            problem=problem,
            custom_data=_custom_data(self.path, rosbag2_record),
            storage_files=self.storage_files,
            ros_distro=_ros_distro(self.path, rosbag2_record),
        )
        if read_problem and not self.allow_truncated:
            raise TruncatedBagError(
                f"bag {self.path} is truncated: {problem}; readable prefix: {describe_prefix(self.info)}",
                readable=self.info,
            )


def type_disagreements(info: BagInfo) -> list[str]:
    """Topics whose type in metadata.yaml is not the type of their MCAP schema, one line each.

    The MCAP schema is what the messages were serialized with, and what the reader and the
    player go by; a metadata.yaml that says otherwise was edited or belongs to another bag.
    """
    if not info.path.is_dir() or not (info.path / METADATA_FILE).is_file():
        return []
    listed = read_bag_metadata(info.path).get("topics_with_message_count") or []
    said: dict[str, str] = {}
    for entry in listed if isinstance(listed, list) else []:
        topic = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if (
            isinstance(topic, dict)
            and isinstance(topic.get("name"), str)
            and isinstance(topic.get("type"), str)
        ):
            said[topic["name"]] = normalize_type_name(topic["type"])
    return [
        f"{topic.name}: metadata.yaml says {said[topic.name]}, its MCAP schema is {topic.type}; "
        "the messages are read as the schema's type"
        for topic in info.topics
        if topic.name in said and topic.type and said[topic.name] != topic.type
    ]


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

    topic_types: dict[str, str] = {}
    topic_qos: dict[str, tuple[dict[str, Any], ...]] = {}
    topic_hash: dict[str, str] = {}
    counts: dict[str, int] = {}
    start_ns: int | None = None
    end_ns = 0
    size = 0
    rosbag2_record: dict[str, str] | None = None
    has_metadata = path.is_dir() and (path / METADATA_FILE).is_file()
    for storage in files:
        _check_magic(path, storage)
        file_size = storage.stat().st_size
        size += file_size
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
                            rosbag2_record = dict(record.metadata)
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
            if channel.topic not in topic_types:
                schema = summary.schemas.get(channel.schema_id)
                topic_types[channel.topic] = schema.name if schema is not None else ""
                topic_qos[channel.topic] = _qos_from_channel(channel)
                topic_hash[channel.topic] = channel.metadata.get("topic_type_hash", "")
                counts[channel.topic] = 0
            counts[channel.topic] += int(statistics.channel_message_counts.get(channel_id, 0))
        if statistics.message_count:
            first = int(statistics.message_start_time)
            start_ns = first if start_ns is None else min(start_ns, first)
            end_ns = max(end_ns, int(statistics.message_end_time))
    finalized = has_metadata or path.is_file()
    return BagInfo(
        path=path,
        storage_file=files[0],
        topics=tuple(
            BagTopic(
                name=name,
                type=type_name,
                offered_qos_profiles=topic_qos[name],
                type_description_hash=topic_hash[name],
                message_count=counts[name],
            )
            for name, type_name in topic_types.items()
        ),
        message_count=sum(counts.values()),
        start_ns=start_ns or 0,
        end_ns=end_ns,
        size_bytes=size,
        finalized=finalized,
        problem="" if finalized else "metadata.yaml is missing (recording was not finalized)",
        custom_data=_custom_data(path, rosbag2_record),
        storage_files=tuple(files),
        ros_distro=_ros_distro(path, rosbag2_record),
    )


def read_info(path: str | os.PathLike) -> BagInfo:
    """Describe a bag: from the MCAP summaries of a finalized bag (a few kilobytes, whatever
    its length), else by scanning it (a truncated bag is described by its readable prefix)."""
    path = Path(path)
    info = _summary_info(path, _storage_files(path))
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


def _info_time(ns: int) -> str:
    """A time point as rosbag2's info prints it: local date and time, then seconds.nanoseconds.

    Integer arithmetic throughout, so the nanoseconds are exact.
    """
    seconds, nanoseconds = divmod(int(ns), 1_000_000_000)
    moment = datetime.datetime.fromtimestamp(seconds).astimezone()
    date = f"{moment:%b} {moment.day:2d} {moment:%Y}"
    return f"{date} {moment:%H:%M:%S}.{nanoseconds:09d} ({seconds}.{nanoseconds:09d})"


def _info_size(n: int) -> str:
    """A byte count as rosbag2's info prints it (B without decimals, then KiB ... TiB)."""
    size, index = float(n), 0
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    while size >= 1024 and index < 4:
        size /= 1024
        index += 1
    return f"{size:.0f} B" if index == 0 else f"{size:.1f} {units[index]}"


def format_info(info: BagInfo) -> str:
    """The bag as ``ros2 bag info`` prints it (rosbag2's layout, times in local time).

    After rosbag2's lines, the testbed adds ``Custom data:`` when the bag has some, ``Gaps:``
    when its recorder found samples missing on the sample grid
    (:mod:`acld_identification.recording_gaps`), and ``Status: NOT FINALIZED`` for the readable
    prefix of a recording that was not finalized. Start and end of a lockstep recording are
    marked as simulated time.
    """
    pad = " " * 19
    files = [p.name for p in (info.storage_files or (info.storage_file,))]
    seconds, nanoseconds = divmod(info.duration_ns, 1_000_000_000)
    out = io.StringIO()
    out.write("\n")
    out.write("Files:             " + f"\n{pad}".join(files) + "\n")
    out.write(f"Bag size:          {_info_size(info.size_bytes)}\n")
    out.write("Storage id:        mcap\n")
    out.write(f"ROS Distro:        {info.ros_distro or 'unknown'}\n")
    out.write(f"Duration:          {seconds}.{nanoseconds:09d}s\n")
    simulated = (
        " (simulated time: the beam's lockstep clock)" if info.custom_data.get(TIME_KEY) == "sim" else ""
    )
    out.write(f"Start:             {_info_time(info.start_ns)}{simulated}\n")
    out.write(f"End:               {_info_time(info.start_ns + info.duration_ns)}{simulated}\n")
    out.write(f"Messages:          {info.message_count}\n")
    lines = [
        f"Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | Serialization Format: cdr"
        for t in info.topics
    ]
    out.write("Topic information: " + f"\n{pad}".join(lines) + "\n")
    out.write("Service:           0\n")
    out.write("Service information: \n")
    shown = {k: v for k, v in info.custom_data.items() if k != GAPS_KEY}
    if shown:
        out.write("Custom data:       " + ", ".join(f"{k}={v}" for k, v in shown.items()) + "\n")
    gaps = gaps_from_custom_data(info.custom_data)
    if gaps:
        listed = [gap.describe() for gap in gaps]
        total = info.custom_data.get(MISSING_KEY, str(sum(g.missing for g in gaps)))
        out.write(f"Gaps:              {total} samples missing: " + f"\n{pad}".join(listed) + "\n")
    if not info.finalized:
        out.write(f"Status:            NOT FINALIZED: {info.problem}; counts are of the readable prefix\n")
    return out.getvalue()
