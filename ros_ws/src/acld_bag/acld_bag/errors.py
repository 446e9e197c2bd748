"""Errors of the acld_bag package.

Every error subclasses the matching builtin as well (a bag error is an ``OSError``), so
callers can catch either.
"""

from __future__ import annotations


class BagError(OSError):
    """A bag cannot be written or read."""


class BagExistsError(BagError, FileExistsError):
    """The output bag already exists; bags are never overwritten."""


class BagNotFoundError(BagError, FileNotFoundError):
    """No bag at the given path."""


class ForeignBagError(BagError):
    """The path holds something that is not a ros2-profile MCAP bag in the rosbag2 layout."""


class EmptyBagError(BagError):
    """The bag holds no messages (or none on the requested topics)."""


class TruncatedBagError(BagError):
    """The bag ends early (a recorder that was killed); ``readable`` says what could be read.

    Attributes
    ----------
    readable : object
        The :class:`acld_bag.records.BagInfo` of the readable prefix.
    """

    def __init__(self, message: str, readable: object = None):
        super().__init__(message)
        self.readable = readable


class SchemaError(BagError):
    """A message definition cannot be found or parsed in the ament index."""
