"""What a bag is made of, as plain records: a topic, a message, the bag's info; the file
names and magic of the rosbag2 layout. Times are integer nanoseconds."""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

METADATA_FILE = "metadata.yaml"
#: Size limit of a bag's metadata.yaml, bytes (a day of recording split hourly needs a few kB).
METADATA_MAX_BYTES = 4 * 1024 * 1024
METADATA_VERSION = 9
MCAP_MAGIC = b"\x89MCAP0\r\n"


def default_bag_name() -> str:
    """rosbag2's default bag name: rosbag2_YYYY_MM_DD-HH_MM_SS (local time)."""
    return datetime.datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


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


def file_order(path: Path) -> tuple[int, str]:
    """Sort key of ``NAME_<k>.mcap``: the split index k, then the name."""
    head, _, tail = path.stem.rpartition("_")
    return (int(tail) if head and tail.isdigit() else -1, path.name)
