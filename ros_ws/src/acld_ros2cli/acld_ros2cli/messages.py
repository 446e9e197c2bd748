"""Messages as ros2cli shows and fills them (rosidl_runtime_py's conventions): interface
classes by name, messages to YAML and CSV, YAML values into messages."""

from __future__ import annotations

import array
import importlib
import importlib.util
import sys
from collections import OrderedDict

from acld_ros2cli.command import CommandError


def import_interface(type_name: str, kind: str = "msg"):
    """``pkg/msg/Type`` (or ``pkg/Type``) to the Python class; ``kind`` is msg or srv."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(parts):
        raise CommandError(f"The passed {'message' if kind == 'msg' else 'service'} type is invalid")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError, ValueError) as err:
        raise CommandError(f"The passed {'message' if kind == 'msg' else 'service'} type is invalid") from err


def import_message(type_name: str):
    return import_interface(type_name, "msg")


def _abbreviated(value, field_type) -> str:
    from rosidl_parser import definition

    item = field_type.value_type
    if isinstance(item, definition.BasicType):
        item_name = item.typename
    elif isinstance(item, definition.AbstractWString):
        item_name = "wstring"
    elif isinstance(item, definition.AbstractString):
        item_name = "string"
    elif isinstance(item, definition.NamespacedType):
        item_name = "/".join(item.namespaced_name())
    else:
        item_name = "unknown"
    if isinstance(field_type, definition.Array):
        return f"<array type: {item_name}[{field_type.size}]>"
    if isinstance(field_type, definition.BoundedSequence):
        return f"<sequence type: {item_name}[{field_type.maximum_size}], length: {len(value)}>"
    return f"<sequence type: {item_name}, length: {len(value)}>"


def message_to_ordered(
    message, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
):
    """A message as nested OrderedDicts of plain values (field order kept)."""
    out = OrderedDict()
    for (name, _), field_type in zip(
        message.get_fields_and_field_types().items(), message.SLOT_TYPES, strict=True
    ):
        out[name] = _plain(getattr(message, name), field_type, truncate_length, no_arr, no_str)
    return out


def _plain(value, field_type, truncate_length, no_arr, no_str):
    import numpy

    if isinstance(value, bytes):
        text = "".join(chr(c) for c in value[:truncate_length] if True)
        return text + "..." if truncate_length is not None and len(value) > truncate_length else text
    if isinstance(value, str):
        if no_str:
            return f"<string length: <{len(value)}>>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        if no_arr and field_type is not None:
            return _abbreviated(value, field_type)
        kind = tuple if isinstance(value, tuple) else list
        items = list(value)
        cut = truncate_length is not None and len(items) > truncate_length
        if cut:
            items = items[:truncate_length]
        items = [_plain(item, None, truncate_length, no_arr, no_str) for item in items]
        return kind([*items, "..."] if cut else items)
    if isinstance(value, numpy.number):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return message_to_ordered(value, truncate_length, no_arr, no_str)


def _yaml_dumper():
    import yaml

    class Dumper(yaml.Dumper):
        pass

    def ordered(dumper, data):
        return yaml.nodes.MappingNode(
            "tag:yaml.org,2002:map",
            [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()],
        )

    Dumper.add_representer(OrderedDict, ordered)
    return Dumper


def message_to_yaml(
    message, truncate_length: int | None = None, no_arr=False, no_str=False, flow_style=False
):
    """A message as YAML, as ``ros2 topic echo`` prints it (block style, field order)."""
    import yaml

    return yaml.dump(
        message_to_ordered(message, truncate_length, no_arr, no_str),
        Dumper=_yaml_dumper(),
        allow_unicode=True,
        width=sys.maxsize,
        default_flow_style=flow_style,
    )


def message_to_csv(message, truncate_length: int | None = None, no_arr=False, no_str=False) -> str:
    """A message as ``ros2 topic echo --csv`` prints it: the values, comma-separated."""
    import numpy

    def text(value, field_type=None) -> str:
        if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
            if no_arr and field_type is not None:
                return _abbreviated(value, field_type)
            parts = []
            for index, item in enumerate(value):
                if truncate_length is not None and index >= truncate_length:
                    parts.append("...")
                    break
                parts.append(text(item))
            return ",".join(parts)
        if isinstance(value, (bool, bytes, float, int, str, numpy.number)):
            if no_str and isinstance(value, str):
                value = f"<string length: <{len(value)}>>"
            elif (
                isinstance(value, (bytes, str))
                and truncate_length is not None
                and len(value) > truncate_length
            ):
                value = value[:truncate_length] + (b"..." if isinstance(value, bytes) else "...")
            return str(value)
        return message_to_csv(value, truncate_length, no_arr, no_str)

    return ",".join(
        text(getattr(message, name), field_type)
        for name, field_type in zip(message.get_fields_and_field_types(), message.SLOT_TYPES, strict=True)
    )


def set_message_fields(message, values, node=None) -> list:
    """Fill ``message`` from a mapping (as ``ros2 topic pub`` and ``ros2 service call`` do).

    Nested messages take mappings, sequences of messages take lists of mappings; a primitive
    is converted to the field's type. A ``builtin_interfaces/Time`` given as ``now`` and a
    ``std_msgs/Header`` given as ``auto`` are stamped at each publication: the returned list
    holds their setters (each takes a ``builtin_interfaces/msg/Time``).
    """
    from rosidl_parser import definition

    if values is None:
        return []
    if not isinstance(values, dict):
        raise CommandError(f"The passed value needs to be a dictionary in YAML format, got {values!r}")
    fields = dict(zip(message.get_fields_and_field_types(), message.SLOT_TYPES, strict=True))
    setters: list = []
    for name, value in values.items():
        if name not in fields:
            raise CommandError(
                f"Failed to populate field: {type(message).__name__} has no field {name!r} "
                f"(fields: {', '.join(fields)})"
            )
        field_type = fields[name]
        current = getattr(message, name)
        if isinstance(field_type, definition.NamespacedType):
            qualified = "/".join(field_type.namespaced_name())
            if qualified == "builtin_interfaces/msg/Time" and value == "now":
                setters.append(lambda stamp, m=message, n=name: setattr(m, n, stamp))
                continue
            if qualified == "std_msgs/msg/Header" and value == "auto":
                setters.append(lambda stamp, h=current: setattr(h, "stamp", stamp))
                continue
            setters += set_message_fields(current, value, node)
            continue
        if isinstance(field_type, definition.AbstractNestedType) and isinstance(
            field_type.value_type, definition.NamespacedType
        ):
            if not isinstance(value, list):
                raise CommandError(f"Failed to populate field: {name} takes a list, got {value!r}")
            module = importlib.import_module(".".join(field_type.value_type.namespaces))
            item_class = getattr(module, field_type.value_type.name)
            items = []
            for item_values in value:
                item = item_class()
                setters += set_message_fields(item, item_values, node)
                items.append(item)
            value = items
        elif isinstance(current, (bool, int, float, str)) and not isinstance(value, type(current)):
            try:
                value = type(current)(value)
            except (TypeError, ValueError) as err:
                raise CommandError(f"Failed to populate field: {name}: {err}") from err
        try:
            setattr(message, name, value)
        except (AssertionError, TypeError, ValueError) as err:
            raise CommandError(f"Failed to populate field: {name} = {value!r}: {err}") from err
    return setters


def load_values(text: str):
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise CommandError(f"The passed value is not valid YAML: {err}") from err
