"""The controller node's parameter table: names, defaults, units, ranges and their validation.

No rclpy here: the node declares each :class:`~acld_core.parameters.ParameterSpec` with the
descriptor helpers of the ROS layer and hands every set to :meth:`ParameterTable.refusal` before anything else
looks at it. The expensive checks (a PD's closed loop, a controller file) and the names ``controller`` may
take (the laws loaded, the plug-ins installed) belong to the bank (:mod:`acld_controller.bank`);
this table only checks types, ranges and choices, and keeps the values the node runs with.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from acld_core.contract import (
    ACTUATION_DELAY_S,
    BEAM_TEMPERATURE_RANGE_C,
    DESIGN_TEMPERATURE_C,
    SAMPLE_PERIOD_S,
    TREATMENTS,
    VOLTAGE_LIMIT_MAX_V,
    VOLTAGE_LIMIT_V,
)
from acld_core.parameters import DOUBLE, STRING, STRING_ARRAY, ParameterSpec

#: Bounds of the live gains (V/m and V s/m) and of the voltage limit (V).
GAIN_LIMIT = 1e7
#: Largest test impulse on the controller's input, m (ten times the laser's useful range).
IMPULSE_LIMIT_M = 0.01
#: Ranges of the test-impulse parameters: m, and s (-1: none).
IMPULSE_RANGES = {"input_impulse_m": (-IMPULSE_LIMIT_M, IMPULSE_LIMIT_M), "input_impulse_at_s": (-1.0, 1e6)}


def controller_parameters(initial_law: str, kp: float, kd: float) -> tuple[ParameterSpec, ...]:
    """The node's parameters; ``initial_law`` is the default of ``controller``, ``kp`` (V/m) and
    ``kd`` (V s/m) the PD design rule's gains (the defaults of ``kp`` and ``kd``)."""
    low_m, high_m = IMPULSE_RANGES["input_impulse_m"]
    low_s, high_s = IMPULSE_RANGES["input_impulse_at_s"]
    return (
        ParameterSpec(
            "controller",
            initial_law,
            STRING,
            "active control law: hinf, pd, off, a law of the controller files or an installed "
            "plug-in; the live swap (bumpless)",
            runtime=True,
        ),
        ParameterSpec(
            "controller_files",
            ("",),
            STRING_ARRAY,
            "controller files (.yaml, .npz, .mat) and directories of them, loaded as laws by "
            "their names (hinf and pd replace the built-in designs); [''] loads none",
            runtime=True,
        ),
        ParameterSpec(
            "controller_file",
            "",
            STRING,
            "one controller file (.yaml, .npz, .mat) loaded as its law (hinf and pd replace the "
            "built-in designs); empty restores the built-in designs",
            runtime=True,
        ),
        ParameterSpec("treatment", "acld", STRING, "beam treatment of the design model", choices=TREATMENTS),
        ParameterSpec("stack", "paper", STRING, "layer stack of the design model: paper, stiff or a file"),
        ParameterSpec(
            "design_temperature_c",
            DESIGN_TEMPERATURE_C,
            DOUBLE,
            "core temperature of the design model, C ({range}, the beam's range: the data the "
            "core's material model is fitted to)",
            low=BEAM_TEMPERATURE_RANGE_C[0],
            high=BEAM_TEMPERATURE_RANGE_C[1],
        ),
        ParameterSpec(
            "actuation_delay_s",
            ACTUATION_DELAY_S,
            DOUBLE,
            "actuation delay of the design model: time from a sample's instant to the moment its "
            "voltage acts, s ({range}; the beam's actuation_delay_s; 0: designs without delay)",
            low=0.0,
            high=SAMPLE_PERIOD_S,
        ),
        ParameterSpec(
            "voltage_limit_v",
            VOLTAGE_LIMIT_V,
            DOUBLE,
            "saturation of the commanded voltage, V ({range}; anti-windup)",
            low=0.001,
            high=VOLTAGE_LIMIT_MAX_V,
            runtime=True,
        ),
        ParameterSpec(
            "input_impulse_m",
            0.0,
            DOUBLE,
            "test impulse added once to the controller's input (laser reading), m ({range}); 0: none "
            "(the paper's Figure 18 impulse into the controller)",
            low=low_m,
            high=high_m,
            runtime=True,
        ),
        ParameterSpec(
            "input_impulse_at_s",
            -1.0,
            DOUBLE,
            "session time of the test impulse, s ({range}): it is added to the first sample at or "
            "after it (session time: since the first sample answered, plus one period; sim time in "
            "lockstep); negative: none; setting it or input_impulse_m re-arms it",
            low=low_s,
            high=high_s,
            runtime=True,
        ),
        ParameterSpec(
            "kp",
            float(kp),
            DOUBLE,
            "PD proportional gain, V/m ({range}; default: the design rule)",
            low=-GAIN_LIMIT,
            high=GAIN_LIMIT,
            runtime=True,
        ),
        ParameterSpec(
            "kd",
            float(kd),
            DOUBLE,
            "PD derivative gain, V s/m ({range}; filtered; default: the design rule)",
            low=-GAIN_LIMIT,
            high=GAIN_LIMIT,
            runtime=True,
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
                self.values[name] = float(value) if self.specs[name].kind == DOUBLE else value

    def refusal(self, updates: Mapping[str, object]) -> str | None:
        """None when every value of ``updates`` passes its spec, else the first reason.

        Names this table does not hold are left to the node (rclpy's own parameters).
        """
        for name, value in updates.items():
            spec = self.specs.get(name)
            if spec is None:
                continue
            if not spec.runtime:
                return f"{name} is read-only (fixed at start)"
            reason = spec.check(value)
            if reason:
                return reason
        return None

    def merged(self, updates: Mapping[str, object]) -> dict[str, object]:
        """The values after ``updates`` (not stored; see :meth:`commit`)."""
        values = dict(self.values)
        for name, value in updates.items():
            if name in self.specs:
                values[name] = float(value) if self.specs[name].kind == DOUBLE else value  # type: ignore[arg-type]
        return values

    def commit(self, updates: Mapping[str, object]) -> None:
        """Store ``updates`` (after the node accepted them)."""
        self.values = self.merged(updates)
