"""rosbag2's spelling of the options every ``ros2 bag`` verb shares: storage ids, the bag
path argument, the topic options of record and play, the ``[ERROR] [ros2bag]`` line, and the
argparse types of its numbers, regular expressions and remap rules."""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from typing import Any

#: Storage plugins this implementation has (rosbag2's ``-s`` choices).
STORAGE_IDS = ("mcap",)


def print_error(text: str) -> str:
    """A ros2bag error line (``[ERROR] [ros2bag]: ...``)."""
    return f"[ERROR] [ros2bag]: {text}"


def number_type(kind: type, low: float, strict: bool, range_message: str) -> Callable[[str], float]:
    """An argparse type: a finite ``kind`` (int or float) above ``low`` (``strict``) or at
    least ``low``, with rosbag2's messages (``{text}`` in ``range_message`` is the input)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{text} is not the valid type ({kind.__name__})") from err
        inside = value > low if strict else value >= low
        if not inside or value == float("inf"):
            raise argparse.ArgumentTypeError(range_message.format(text=text))
        return value

    parse.__name__ = f"{'positive' if strict else 'not_negative'}_{kind.__name__}"
    return parse


#: argparse types: a float > 0 (rosbag2's rule for --rate, --clock and --delay), a float >= 0
#: (--start-offset), an int >= 0.
positive_float = number_type(float, 0.0, True, "{text} is not in the valid range (> 0.0)")
not_negative_float = number_type(float, 0.0, False, "Value {text} is less than zero.")
not_negative_int = number_type(int, 0, False, "Value {text} is less than zero.")


def existing_path(text: str) -> str:
    """argparse type: the bag path must exist (rosbag2's message)."""
    if not os.path.exists(text):
        raise argparse.ArgumentTypeError(f"Bag path '{text}' does not exist!")
    return text


def regex(text: str) -> str:
    try:
        re.compile(text)
    except re.error as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not a valid regular expression: {err}") from err
    return text


def remap_rule(text: str) -> str:
    old, sep, new = text.partition(":=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"remap rule {text!r} is not of the form old_topic:=new_topic")
    return text


# --------------------------------------------------------------------------------------------


def add_topic_list(parser: Any, flag: str, metavar: str, text: str) -> None:
    """A rosbag2 option taking a space-delimited list of topic names (``--topics``,
    ``--exclude-topics`` of record and play); ``parser`` may be a group."""
    parser.add_argument(flag, type=str, default=[], metavar=metavar, nargs="+", help=text)


def add_topic_regex(parser: Any, flags: tuple[str, str], text: str) -> None:
    """A rosbag2 option taking a regular expression over topic names (``-e/--regex``,
    ``-x/--exclude-regex`` of record and play); empty: none."""
    parser.add_argument(*flags, default="", type=regex, help=text)


def add_bag_arguments(parser: argparse.ArgumentParser, text: str) -> None:
    """The bag path and rosbag2's ``-s/--storage`` of the verbs that open a bag."""
    parser.add_argument("bag_path", type=existing_path, help=text)
    parser.add_argument(
        "-s",
        "--storage",
        default="",
        choices=STORAGE_IDS,
        help="Storage implementation of bag. By default attempts to detect automatically - use "
        "this argument to override.",
    )


# --------------------------------------------------------------------------------------------
