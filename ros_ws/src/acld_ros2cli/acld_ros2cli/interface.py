"""``ros2 interface list`` and ``ros2 interface show``, from the ament index."""

from __future__ import annotations

import argparse
import os
import sys

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_share_directory,
    get_resource,
    get_resources,
)

from acld_ros2cli.command import CommandError


def interface_path(type_name: str) -> str:
    """The installed ``.msg``/``.srv``/``.action`` file of ``pkg/kind/Type``."""
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise CommandError(f"Invalid name '{type_name}'. Expected three parts separated by '/'")
    package, kind, name = parts
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError as err:
        raise CommandError(f"Unknown package '{package}'") from err
    path = os.path.join(share, kind, f"{name}.{kind}")
    if not os.path.isfile(path):
        raise CommandError(f"Could not find the interface '{path}'")
    return path


def _show_interface(type_name: str, comments: bool, nested_comments: bool, indent: int) -> None:
    from rosidl_adapter.parser import (
        ACTION_REQUEST_RESPONSE_SEPARATOR,
        SERVICE_REQUEST_RESPONSE_SEPARATOR,
        parse_message_string,
    )

    package, _, name = type_name.split("/")
    with open(interface_path(type_name), encoding="utf-8") as handle:
        lines = [line.rstrip() for line in handle]
    for text in lines:
        nested = None
        if text not in (SERVICE_REQUEST_RESPONSE_SEPARATOR, ACTION_REQUEST_RESPONSE_SEPARATOR):
            spec = parse_message_string(pkg_name=package, msg_name=name, message_string=text)
            is_comment = bool(spec.annotations.get("comment")) and not spec.fields and not spec.constants
            entry = (spec.fields or spec.constants or [None])[0]
            trailing = entry.annotations.get("comment") if entry is not None else None
            if spec.fields and "/" in str(spec.fields[0].type):
                nested_type = str(spec.fields[0].type)
                nested_type = nested_type.split("[", 1)[0] if spec.fields[0].type.is_array else nested_type
                nested = nested_type.replace("/", "/msg/")
            if not comments:
                if not text or is_comment:
                    continue
                if trailing:
                    text = text[: text.find(trailing[0]) - 1].strip()
        print("\t" * indent + text if text else "")
        if nested:
            _show_interface(nested, nested_comments, nested_comments, indent + 1)


def cmd_interface(args: argparse.Namespace) -> int:
    if args.interface_verb == "show":
        type_name = args.type
        if type_name == "-":
            type_name = sys.stdin.readline().strip()
        _show_interface(type_name, not args.no_comments, args.all_comments, 0)
        return 0
    kinds = {"msg": "Messages", "srv": "Services", "action": "Actions"}
    found: dict[str, list[str]] = {kind: [] for kind in kinds}
    for package in sorted(get_resources("rosidl_interfaces")):
        content, _ = get_resource("rosidl_interfaces", package)
        for line in content.splitlines():
            kind, _, file_name = line.partition("/")
            stem, dot, extension = file_name.rpartition(".")
            if kind in kinds and dot and extension == kind:
                found[kind].append(f"{package}/{kind}/{stem}")
    wanted = [
        kind
        for kind, flag in (("msg", args.only_msgs), ("srv", args.only_srvs), ("action", args.only_actions))
        if flag
    ]
    for kind in wanted or list(kinds):
        print(f"{kinds[kind]}:")
        for name in sorted(found[kind]):
            print(f"    {name}")
    return 0


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 interface``'s verbs."""
    interface = verbs.add_parser("interface", help=text).add_subparsers(dest="interface_verb", required=True)
    interface_list = interface.add_parser("list", help="List all interface types available")
    interface_list.add_argument(
        "-m", "--only-msgs", action="store_true", help="Print out only the message types"
    )
    interface_list.add_argument(
        "-s", "--only-srvs", action="store_true", help="Print out only the service types"
    )
    interface_list.add_argument(
        "-a", "--only-actions", action="store_true", help="Print out only the action types"
    )
    show = interface.add_parser("show", help="Output the interface definition")
    comments = show.add_mutually_exclusive_group()
    comments.add_argument(
        "--all-comments",
        action="store_true",
        help="Show all comments, including for nested interface definitions",
    )
    comments.add_argument("--no-comments", action="store_true", help="Show no comments or whitespace")
    show.add_argument(
        "type",
        help="Show an interface definition (e.g. 'example_interfaces/msg/String'). Passing '-' "
        "reads the argument from stdin.",
    )
