"""Errors of the acld_identification package.

Every error subclasses the matching builtin as well, so callers can catch either. The errors
of reading and writing bags are :mod:`acld_bag.errors`'s.
"""

from __future__ import annotations


class AcldIdentificationError(Exception):
    """Base class of every error raised by acld_identification."""


class IdentificationError(AcldIdentificationError, ValueError):
    """OKID or ERA arguments are inconsistent, or the data cannot support the requested model."""
