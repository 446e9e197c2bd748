"""Bags in the rosbag2 layout with MCAP storage: message definitions, QoS, writer, reader,
metadata, ``ros2 bag info``'s text and reindexing. No rclpy here; README.md lists the modules.

The names below are the package's public surface (``import acld_bag as bag``;
``bag.read_info(path)``); each is defined once, in the module named beside it.
"""

from acld_bag.definitions import (
    leading_stamp_ns,
    message_definition,
    normalize_type_name,
    stamp_first,
    type_hash,
)
from acld_bag.errors import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    EmptyBagError,
    ForeignBagError,
    SchemaError,
    TruncatedBagError,
)
from acld_bag.info import format_info
from acld_bag.metadata import (
    StorageFileSpan,
    bagfile_information,
    qos_from_channel,
    read_bag_metadata,
    type_disagreements,
)
from acld_bag.qos import qos_profile, qos_to_yaml
from acld_bag.reader import BagReader, describe_prefix, read_info, read_messages
from acld_bag.records import (
    MCAP_MAGIC,
    METADATA_FILE,
    BagInfo,
    BagMessage,
    BagTopic,
    default_bag_name,
    file_order,
)
from acld_bag.writer import BagWriter

__all__ = [
    "MCAP_MAGIC",
    "METADATA_FILE",
    "BagError",
    "BagExistsError",
    "BagInfo",
    "BagMessage",
    "BagNotFoundError",
    "BagReader",
    "BagTopic",
    "BagWriter",
    "EmptyBagError",
    "ForeignBagError",
    "SchemaError",
    "StorageFileSpan",
    "TruncatedBagError",
    "bagfile_information",
    "default_bag_name",
    "describe_prefix",
    "file_order",
    "format_info",
    "leading_stamp_ns",
    "message_definition",
    "normalize_type_name",
    "qos_from_channel",
    "qos_profile",
    "qos_to_yaml",
    "read_bag_metadata",
    "read_info",
    "read_messages",
    "stamp_first",
    "type_disagreements",
    "type_hash",
]
