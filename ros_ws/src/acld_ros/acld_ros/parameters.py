"""Node parameters on the ROS side: descriptors, the on-set answers, the guard every node
installs, and declaring a table of :class:`~acld_core.parameters.ParameterSpec`.

The beam and the speaker describe their parameters in plain tables
(:data:`acld_plant.beam_parameters.BEAM_PARAMETERS`,
:data:`acld_plant.speaker_core.SPEAKER_PARAMETERS`); :func:`declare` turns each spec into its
``ParameterDescriptor`` (read-only unless settable at run time) and declares it. Shell code
(rclpy).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node

from acld_core.parameters import BOOL, DOUBLE, INTEGER, STRING_ARRAY, ParameterSpec
from acld_ros.parameter_service import harden_parameter_services


def float_descriptor(
    description: str, low: float | None = None, high: float | None = None, read_only: bool = False
) -> ParameterDescriptor:
    """A double parameter descriptor; ``description`` should state the unit."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only
    )
    if low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
    return descriptor


def int_descriptor(
    description: str, low: int | None = None, high: int | None = None, read_only: bool = False
) -> ParameterDescriptor:
    """An integer parameter descriptor with an optional inclusive range."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only
    )
    if low is not None and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return descriptor


def string_descriptor(
    description: str,
    choices: Iterable[str] | None = None,
    read_only: bool = False,
    subset_of: Iterable[str] | None = None,
) -> ParameterDescriptor:
    """A string parameter descriptor; the allowed values are listed in ``additional_constraints``:
    ``choices`` for one of them, ``subset_of`` for a comma-separated list of some of them."""
    descriptor = ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, description=description, read_only=read_only
    )
    if choices is not None:
        descriptor.additional_constraints = "one of: " + ", ".join(choices)
    elif subset_of is not None:
        descriptor.additional_constraints = "comma-separated subset of: " + ", ".join(subset_of)
    return descriptor


def refuse(reason: str) -> SetParametersResult:
    """The on-set callback's answer that refuses a change and says why."""
    return SetParametersResult(successful=False, reason=reason)


def accept() -> SetParametersResult:
    return SetParametersResult(successful=True)


def guard_parameter_sets(node: Node) -> None:
    """Refuse what no node of the testbed may take: a parameter ``node`` never declared (the
    empty name included) and a change of ``use_sim_time`` while it runs.

    rclpy 7.1 checks for undeclared names with ``any(names)``, so a parameter named "" slips
    through and would be created. ``use_sim_time`` is the node's timing mode (realtime, or
    lockstep on the beam's /clock), fixed at start: switched on a running realtime node it
    would stop every ROS timer (diagnostics included) until a /clock arrives. Call this after
    the node has declared all its parameters: the callback also runs for declarations.
    It also hardens the node's parameter services (:func:`harden_parameter_services`): a
    malformed request is answered with the reason instead of ending the node.
    """
    started_with = bool(node.get_parameter("use_sim_time").value)

    def check(parameters) -> SetParametersResult:
        for parameter in parameters:
            if not parameter.name or not node.has_parameter(parameter.name):
                return refuse(f"parameter {parameter.name!r} is not declared by {node.get_name()}")
            if parameter.name == "use_sim_time" and parameter.value != started_with:
                return refuse(
                    f"use_sim_time is fixed at start ({str(started_with).lower()}): it is the node's "
                    "timing mode; restart the node with --ros-args -p use_sim_time:=... to change it"
                )
        return accept()

    node.add_on_set_parameters_callback(check)
    harden_parameter_services(node)
    for line in unknown_start_parameters(node):
        node.get_logger().warning(line)


def unknown_start_parameters(node: Node) -> list[str]:
    """One line per parameter given at start (``-p NAME:=VALUE``, a params file section) that
    ``node`` does not declare, with the nearest declared names; rclpy ignores them silently.

    Call it once every parameter is declared.
    """
    declared = set(node._parameters)  # rclpy keeps no public list of what was declared
    given = getattr(node, "_parameter_overrides", {})  # rclpy's start values, by name
    lines = []
    for name in sorted(n for n in given if n not in declared):
        near = difflib.get_close_matches(name, sorted(declared), n=2)
        hint = f" (did you mean {' or '.join(repr(n) for n in near)}?)" if near else ""
        lines.append(f"parameter {name!r} given at start is not declared by {node.get_name()}: ignored{hint}")
    return lines


def descriptor_of(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: its type, description, range or choices, read-only flag."""
    read_only = not spec.runtime
    if spec.kind == DOUBLE:
        return float_descriptor(spec.description, spec.low, spec.high, read_only=read_only)
    if spec.kind == INTEGER:
        return int_descriptor(spec.description, spec.low, spec.high, read_only=read_only)
    if spec.kind == BOOL:
        return ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL, description=spec.description, read_only=read_only
        )
    if spec.kind == STRING_ARRAY:
        return ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, description=spec.description, read_only=read_only
        )
    return string_descriptor(spec.description, spec.choices, read_only=read_only, subset_of=spec.subset_of)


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
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            node.declare_parameter(spec.name, default, descriptor_of(spec))
        except InvalidParameterTypeException as err:
            raise ValueError(f"{node.get_name()}: {err} (write a double with a decimal point: 30.0)") from err
        except ParameterException as err:  # a start value out of its range
            raise ValueError(f"{node.get_name()}: {err}") from err
        values[spec.name] = node.get_parameter(spec.name).value
    return values
