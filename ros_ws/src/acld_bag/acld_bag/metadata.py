"""metadata.yaml of a bag: written (:func:`bagfile_information`), read and checked
(:func:`read_bag_metadata`), and the storage files it lists."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from acld_bag.definitions import normalize_type_name
from acld_bag.errors import (
    BagNotFoundError,
    EmptyBagError,
    ForeignBagError,
    TruncatedBagError,
)
from acld_bag.records import (
    MCAP_MAGIC,
    METADATA_FILE,
    METADATA_MAX_BYTES,
    METADATA_VERSION,
    BagInfo,
    BagTopic,
    file_order,
)
from acld_core.safe_files import (
    expect_mapping,
    expect_strings,
    load_plain_yaml,
    path_inside,
    read_plain_yaml,
)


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


def bag_storage_files(path: Path) -> list[Path]:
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


def custom_data_of(path: Path, rosbag2_record: Mapping[str, str] | None) -> dict[str, str]:
    try:
        found = _bag_metadata(path, rosbag2_record).get("custom_data") or {}
        return {str(k): str(v) for k, v in found.items()}
    except (AttributeError, TypeError):
        return {}


def ros_distro_of(path: Path, rosbag2_record: Mapping[str, str] | None) -> str:
    return str(_bag_metadata(path, rosbag2_record).get("ros_distro") or "")


def qos_from_channel(channel: Any) -> tuple[dict[str, Any], ...]:
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = load_plain_yaml(str(text), "offered_qos_profiles", error=ForeignBagError) if text else ()
    except ForeignBagError:
        return ()  # QoS of a topic are informative only: unreadable ones are left out
    if not isinstance(profiles, list):
        return ()
    return tuple(profile for profile in profiles if isinstance(profile, dict))


def check_magic(bag_path: Path, storage: Path) -> None:
    with storage.open("rb") as stream:
        magic = stream.read(len(MCAP_MAGIC))
    if len(magic) < len(MCAP_MAGIC):
        raise EmptyBagError(f"bag {bag_path}: {storage.name} has {len(magic)} bytes, no MCAP header")
    if magic != MCAP_MAGIC:
        raise ForeignBagError(f"bag {bag_path}: {storage.name} is not an MCAP file (bad magic)")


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
