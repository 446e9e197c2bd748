"""Message definitions from the ament index: type names, ``ros2msg`` schema text, RIHS01
type hashes, and the stamp at the head of a CDR payload. No rclpy here."""

from __future__ import annotations

import json
import struct
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from acld_bag.errors import (
    BagError,
    SchemaError,
)

#: The line between a type's text and each dependency in a ``ros2msg`` schema.
SEPARATOR = "=" * 80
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
