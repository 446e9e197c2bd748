"""What every verb of the ``ros2`` stand-in shares: the command-line error and the argument
types of ros2cli's options."""

from __future__ import annotations

import argparse
import math


class CommandError(Exception):
    """A command-line error: printed on stderr, exit code 1."""


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from err
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number")
    return value


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from err
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def add_timeout_argument(parser: argparse.ArgumentParser, default: float, text: str) -> None:
    parser.add_argument("--timeout", metavar="N", type=positive_float, default=default, help=text)
