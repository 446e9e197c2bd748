"""Declaring a table of :class:`~acld_core.parameters.ParameterSpec` on a node (shell, rclpy).

The beam and the speaker describe their parameters in plain tables
(:data:`acld_plant.beam_parameters.BEAM_PARAMETERS`,
:data:`acld_plant.speaker_core.SPEAKER_PARAMETERS`); this turns each spec into its
``ParameterDescriptor`` (read-only unless settable at run time) and declares it.
"""

from __future__ import annotations

from collections.abc import Iterable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node

from acld_core.parameters import DOUBLE, INTEGER, ParameterSpec
from acld_plant.ros_common import float_descriptor, int_descriptor, string_descriptor


def descriptor_of(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: its type, description, range or choices, read-only flag."""
    read_only = not spec.runtime
    if spec.kind == DOUBLE:
        return float_descriptor(spec.description, spec.low, spec.high, read_only=read_only)
    if spec.kind == INTEGER:
        return int_descriptor(spec.description, spec.low, spec.high, read_only=read_only)
    return string_descriptor(spec.description, spec.choices, read_only=read_only)


def declare(node: Node, specs: Iterable[ParameterSpec]) -> dict[str, object]:
    """Declare every spec on ``node`` and return the start values by name.

    Raises
    ------
    ValueError
        One line, prefixed with the node's name, when a start value has the wrong type (a
        double written without a decimal point) or lies outside its range.
    """
    values = {}
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, descriptor_of(spec))
        except InvalidParameterTypeException as err:
            raise ValueError(f"{node.get_name()}: {err} (write a double with a decimal point: 30.0)") from err
        except ParameterException as err:  # a start value out of its range
            raise ValueError(f"{node.get_name()}: {err}") from err
        values[spec.name] = node.get_parameter(spec.name).value
    return values
