"""The controller node's parameter table: names, defaults, units, ranges and their validation.

No rclpy here: the node declares each :class:`ParameterSpec` with the descriptor helpers of
the ROS layer and hands every set to :meth:`ParameterTable.refusal` before anything else
looks at it. The expensive checks (a PD's closed loop, a controller file) belong to the bank
(:mod:`acld_controller.bank`); this table only checks types, ranges and choices, and keeps the
values the node runs with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from acld_core.contract import ACTUATION_DELAY_S, CONTROLLERS, SAMPLE_PERIOD_S, TREATMENTS

#: Bounds of the live gains (V/m and V s/m) and of the voltage limit (V).
GAIN_LIMIT = 1e7
VOLTAGE_LIMIT_MAX_V = 1000.0
#: Largest test impulse on the controller's input, m (ten times the laser's useful range).
IMPULSE_LIMIT_M = 0.01
#: Ranges of the test-impulse parameters: m, and s (-1: none).
IMPULSE_RANGES = {"input_impulse_m": (-IMPULSE_LIMIT_M, IMPULSE_LIMIT_M), "input_impulse_at_s": (-1.0, 1e6)}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of the node.

    Attributes
    ----------
    name : str
        ROS parameter name.
    default : float or str
        Default value (a double or a string parameter).
    description : str
        What it is, with its unit.
    low, high : float, optional
        Inclusive range of a double parameter.
    choices : tuple of str
        The allowed values of a string parameter (empty: any string).
    read_only : bool
        Fixed at start.
    """

    name: str
    default: float | str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @property
    def is_float(self) -> bool:
        """True for a double parameter, False for a string one."""
        return isinstance(self.default, float)

    def problem(self, value: object) -> str | None:
        """None when ``value`` is acceptable, else the one-line reason it is refused."""
        if self.is_float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number, got {type(value).__name__}"
            if not math.isfinite(value):
                return f"{self.name} must be finite, got {value}"
            assert self.low is not None and self.high is not None
            if not self.low <= value <= self.high:
                return f"{self.name} = {value} is outside [{self.low}, {self.high}]"
            return None
        if not isinstance(value, str):
            return f"{self.name} must be a string, got {type(value).__name__}"
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
        return None


def controller_parameters(initial_law: str, kp: float, kd: float) -> tuple[ParameterSpec, ...]:
    """The node's parameters; ``initial_law`` is the default of ``controller``, ``kp`` (V/m) and
    ``kd`` (V s/m) the PD design rule's gains (the defaults of ``kp`` and ``kd``)."""
    return (
        ParameterSpec(
            "controller", initial_law, "active control law; the live swap (bumpless)", choices=CONTROLLERS
        ),
        ParameterSpec(
            "controller_file",
            "",
            "controller file (acld-controller/1) replacing the built-in design of its law; "
            "empty restores the built-in designs",
        ),
        ParameterSpec(
            "treatment", "acld", "beam treatment of the design model", choices=TREATMENTS, read_only=True
        ),
        ParameterSpec(
            "stack", "paper", "layer stack of the design model: paper, stiff or a file", read_only=True
        ),
        ParameterSpec(
            "design_temperature_c",
            20.0,
            "core temperature of the design model, C",
            low=-20.0,
            high=100.0,
            read_only=True,
        ),
        ParameterSpec(
            "actuation_delay_s",
            ACTUATION_DELAY_S,
            "actuation delay of the design model: time from a sample's instant to the moment its "
            "voltage acts, s (the beam's actuation_delay_s; 0: designs without delay)",
            low=0.0,
            high=SAMPLE_PERIOD_S,
            read_only=True,
        ),
        ParameterSpec(
            "voltage_limit_v",
            200.0,
            "saturation of the commanded voltage, V (anti-windup)",
            low=0.001,
            high=VOLTAGE_LIMIT_MAX_V,
        ),
        ParameterSpec(
            "input_impulse_m",
            0.0,
            "test impulse added once to the controller's input (laser reading), m; 0: none "
            "(the paper's Figure 18 impulse into the controller)",
            *IMPULSE_RANGES["input_impulse_m"],
        ),
        ParameterSpec(
            "input_impulse_at_s",
            -1.0,
            "session time of the test impulse, s: it is added to the first sample at or after "
            "it (session time: since the first sample answered, plus one period; sim time in "
            "lockstep); negative: none; setting it or input_impulse_m re-arms it",
            *IMPULSE_RANGES["input_impulse_at_s"],
        ),
        ParameterSpec(
            "kp", float(kp), "PD proportional gain, V/m (default: the design rule)", -GAIN_LIMIT, GAIN_LIMIT
        ),
        ParameterSpec(
            "kd",
            float(kd),
            "PD derivative gain, V s/m (filtered; default: the design rule)",
            -GAIN_LIMIT,
            GAIN_LIMIT,
        ),
    )


class ParameterTable:
    """The values the node runs with, and the cheap half of validating a set.

    Parameters
    ----------
    specs : iterable of ParameterSpec
        The parameters (see :func:`controller_parameters`).
    values : mapping, optional
        Start values overriding the defaults (what the node was started with).
    """

    def __init__(self, specs: Iterable[ParameterSpec], values: Mapping[str, object] | None = None):
        self.specs = {spec.name: spec for spec in specs}
        self.values: dict[str, object] = {name: spec.default for name, spec in self.specs.items()}
        for name, value in (values or {}).items():
            if name in self.specs:
                self.values[name] = float(value) if self.specs[name].is_float else value

    def refusal(self, updates: Mapping[str, object]) -> str | None:
        """None when every value of ``updates`` passes its spec, else the first reason.

        Names this table does not hold are left to the node (rclpy's own parameters).
        """
        for name, value in updates.items():
            spec = self.specs.get(name)
            if spec is None:
                continue
            if spec.read_only:
                return f"{name} is read-only (fixed at start)"
            reason = spec.problem(value)
            if reason:
                return reason
        return None

    def merged(self, updates: Mapping[str, object]) -> dict[str, object]:
        """The values after ``updates`` (not stored; see :meth:`commit`)."""
        values = dict(self.values)
        for name, value in updates.items():
            if name in self.specs:
                values[name] = float(value) if self.specs[name].is_float else value  # type: ignore[arg-type]
        return values

    def commit(self, updates: Mapping[str, object]) -> None:
        """Store ``updates`` (after the node accepted them)."""
        self.values = self.merged(updates)
