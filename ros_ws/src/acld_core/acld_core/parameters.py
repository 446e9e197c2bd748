"""A node parameter described once: type, default, range or choices, description, run-time use.

No ROS in here. Every node's parameter table is a tuple of :class:`ParameterSpec`: what the
node declares (the shell turns each into a ``ParameterDescriptor``,
:func:`acld_ros.parameters.declare`) and what its plain checks use, so the range a
descriptor enforces and the range its description quotes are the same two numbers,
:attr:`ParameterSpec.low` and :attr:`ParameterSpec.high`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

#: Parameter types, as ROS names them in a descriptor.
DOUBLE: Final = "double"
INTEGER: Final = "integer"
STRING: Final = "string"
BOOL: Final = "bool"
STRING_ARRAY: Final = "string_array"


def comma_list(text: str) -> tuple[str, ...]:
    """The items of a comma-separated value, each stripped, blank items dropped.

    The one reading of a list given as text, for a string parameter (``lockstep_wait_for``,
    ``inputs``) and a command-line option (``--inputs``, ``--treatments``) alike.

    Parameters
    ----------
    text : str
        The value, e.g. ``"acld, acpcld"``.

    Returns
    -------
    tuple of str
        The items in order (``("acld", "acpcld")``); empty for a blank value. Spaces inside an
        item stay: an item is a name, not to be guessed at.
    """
    return tuple(item.strip() for item in str(text).split(",") if item.strip())


def _number(value: float) -> str:
    """A range bound as written: integers in full (``2147483647``, ``1000000``), others ``%g``."""
    if isinstance(value, int) or (float(value).is_integer() and abs(value) < 1e15):
        return str(int(value))
    return f"{value:g}"


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node.

    Attributes
    ----------
    name : str
        Parameter name.
    default : float, int, str or tuple of str
        Default value (its Python type is the parameter's type).
    kind : str
        ``"double"``, ``"integer"``, ``"string"``, ``"bool"`` or ``"string_array"``.
    text : str
        Description with the unit; ``{range}`` in it is replaced by the range, ``"low to high"``.
    low, high : float or int, optional
        Inclusive range of a number.
    choices : tuple of str, optional
        Allowed values of a string.
    subset_of : tuple of str, optional
        Allowed names of a string that is a comma-separated list of some of them (``""`` is
        the empty list).
    runtime : bool
        True when the parameter may change while the node runs; all others are read-only.
    """

    name: str
    default: float | int | str | tuple[str, ...]
    kind: str
    text: str
    low: float | int | None = None
    high: float | int | None = None
    choices: tuple[str, ...] | None = None
    subset_of: tuple[str, ...] | None = None
    runtime: bool = False

    @property
    def range_text(self) -> str:
        """The range as written in the description (``"10 to 60"``), ``""`` for none."""
        if self.low is None or self.high is None:
            return ""
        return f"{_number(self.low)} to {_number(self.high)}"

    @property
    def description(self) -> str:
        """The description with the range filled in."""
        return self.text.replace("{range}", self.range_text)

    def check(self, value: object) -> str | None:
        """None when ``value`` is of this parameter's type, in its range, choices or subset; else why not.

        Parameters
        ----------
        value : object
            A candidate value, in the parameter's unit (booleans are not numbers here).

        Returns
        -------
        str or None
            None when ``value`` is acceptable, else one line naming the parameter and the
            problem.
        """
        if self.kind == BOOL:
            return None if isinstance(value, bool) else f"{self.name} must be true or false, got {value!r}"
        if self.kind == STRING_ARRAY:
            if isinstance(value, (list, tuple)) and all(isinstance(item, str) for item in value):
                return None
            return f"{self.name} must be a list of strings, got {value!r}"
        if self.kind == STRING:
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {type(value).__name__}"
            if self.choices is not None and value not in self.choices:
                return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
            if self.subset_of is not None:
                unknown = [name for name in comma_list(value) if name not in self.subset_of]
                if unknown:
                    return f"{self.name} lists {unknown}; allowed: {', '.join(self.subset_of)}"
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{self.name} must be a number, got {type(value).__name__}"
        if self.kind == INTEGER and not isinstance(value, int):
            return f"{self.name} must be an integer, got {value!r}"
        if not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if self.low is not None and self.high is not None and not self.low <= value <= self.high:
            return f"{self.name} = {value} is outside [{_number(self.low)}, {_number(self.high)}]"
        return None
