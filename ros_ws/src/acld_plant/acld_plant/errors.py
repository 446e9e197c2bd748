"""Errors of the acld_plant package.

Every error subclasses the matching builtin as well, so callers can catch either.
"""

from __future__ import annotations


class AcldPlantError(Exception):
    """Base class of every error raised by acld_plant."""


class StackError(AcldPlantError, ValueError):
    """A layer-stack description is unknown, incomplete or physically invalid."""


class ModelError(AcldPlantError, ValueError):
    """Arguments for building the beam model are out of range or inconsistent."""


class SimulatorError(AcldPlantError, ValueError):
    """Arguments for the discrete-time beam simulator are out of range or inconsistent."""


class SpeakerSignalError(AcldPlantError, ValueError):
    """A speaker signal specification is unknown or out of range."""


class ViscoelasticError(AcldPlantError, ValueError):
    """A viscoelastic material, temperature, frequency band or GHM fit request is invalid."""
