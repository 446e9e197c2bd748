"""Errors of the acld_core package.

Every error subclasses the matching builtin as well, so callers can catch either.
"""

from __future__ import annotations


class AcldCoreError(Exception):
    """Base class of every error raised by acld_core."""


class LinearSystemError(AcldCoreError, ValueError):
    """A state-space model or a linear-systems operation got inconsistent or invalid input."""


class SlicotError(LinearSystemError, RuntimeError):
    """A SLICOT routine refused its input, failed, or slycot is not installed."""


class FormatError(AcldCoreError, ValueError):
    """A testbed file (plant, controller, manifest) is missing, unreadable or inconsistent."""


class PlantFileError(FormatError):
    """A plant file (format acld-statespace/1) is missing, unreadable or inconsistent."""


class SignalError(AcldCoreError, ValueError):
    """Recorded signals cannot be decoded or aligned (too few samples, bad shapes, no input)."""
