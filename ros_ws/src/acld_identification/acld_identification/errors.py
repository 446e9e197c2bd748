"""Errors of the acld_identification package.

Every error subclasses the matching builtin as well, so callers can catch either.
"""

from __future__ import annotations


class AcldIdentificationError(Exception):
    """Base class of every error raised by acld_identification."""


class BagError(AcldIdentificationError, OSError):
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
        The :class:`acld_identification.bag.BagInfo` of the readable prefix.
    """

    def __init__(self, message: str, readable: object = None):
        super().__init__(message)
        self.readable = readable


class SchemaError(BagError):
    """A message definition cannot be found or parsed in the ament index."""


class IdentificationError(AcldIdentificationError, ValueError):
    """OKID or ERA arguments are inconsistent, or the data cannot support the requested model."""
