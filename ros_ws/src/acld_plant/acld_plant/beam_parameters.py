"""The beam node's parameters: one table of defaults, types, ranges and descriptions, and its checks.

No ROS in here: the node (:mod:`acld_plant.beam_node`) declares each
:class:`~acld_core.parameters.ParameterSpec` of :data:`BEAM_PARAMETERS` and asks
:class:`BeamParameters` whether a start configuration or a change at run time is acceptable.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

from acld_core.contract import (
    ACTUATION_DELAY_S,
    BEAM_TEMPERATURE_RANGE_C,
    CLOCK_MODES,
    DESIGN_TEMPERATURE_C,
    INTERNAL_RATE_HZ,
    SAMPLE_RATE_HZ,
    TREATMENTS,
    VOLTAGE_LIMIT_MAX_V,
    VOLTAGE_LIMIT_V,
)
from acld_core.lockstep import MAX_WAIT_SUBSCRIBERS, WAIT_SUBSCRIBERS
from acld_core.parameters import DOUBLE, INTEGER, STRING, ParameterSpec, comma_list
from acld_plant.errors import SimulatorError
from acld_plant.sample_hold import delay_steps
from acld_plant.simulator import DEFAULT_SENSOR_NOISE_M
from acld_plant.voltage_gate import VOLTAGE_SOURCE_POLICIES

#: Inputs ``lockstep_wait_for`` may name.
WAITABLE_INPUTS: Final = ("control_voltage", "speaker")
#: The viscoelastic model's validity range (acld_plant.viscoelastic.VALID_TEMPERATURE_C is it).
_LOW_C, _HIGH_C = BEAM_TEMPERATURE_RANGE_C

#: Every parameter of the beam node, in declaration order.
BEAM_PARAMETERS: Final = (
    ParameterSpec(
        "treatment",
        "acld",
        STRING,
        "beam treatment: acld (voltage on the constraining layer), acpcld (passive PCLD plus a "
        "bottom piezo actuator), pcld (passive only), bare",
        choices=TREATMENTS,
    ),
    ParameterSpec("stack", "paper", STRING, "layer stack: paper, stiff, or the path of a stack file"),
    ParameterSpec(
        "plant_file",
        "",
        STRING,
        "optional continuous plant file (acld-statespace/1) simulated instead of the finite-element "
        "model; temperature_c is then fixed",
    ),
    ParameterSpec(
        "temperature_c",
        DESIGN_TEMPERATURE_C,
        DOUBLE,
        "core temperature in degrees C ({range}, the validity range of the viscoelastic model); "
        "settable at run time",
        _LOW_C,
        _HIGH_C,
        runtime=True,
    ),
    ParameterSpec("n_elements", 5, INTEGER, "number of finite elements ({range})", 1, 100),
    ParameterSpec(
        "tip_mass_kg",
        -1.0,
        DOUBLE,
        "tip attachment mass in kg ({range}); a negative value stands for the model's calibrated mass",
        -1.0,
        1.0,
    ),
    ParameterSpec(
        "sensor_noise_m",
        DEFAULT_SENSOR_NOISE_M,
        DOUBLE,
        "laser noise standard deviation per sample in m ({range}; default 20e-6, the paper's sensor "
        "accuracy)",
        0.0,
        1e-3,
        runtime=True,
    ),
    ParameterSpec(
        "voltage_limit_v",
        VOLTAGE_LIMIT_V,
        DOUBLE,
        "clamp of the applied control voltage in V ({range})",
        1e-3,
        VOLTAGE_LIMIT_MAX_V,
        runtime=True,
    ),
    ParameterSpec(
        "watchdog_timeout_s",
        0.1,
        DOUBLE,
        "time in s without a valid voltage command after which 0 V is applied ({range}, counted in "
        "sample time)",
        0.001,
        60.0,
        runtime=True,
    ),
    ParameterSpec(
        "clock",
        "realtime",
        STRING,
        "realtime (wall clock) or lockstep (the beam publishes /clock and waits for inputs)",
        choices=CLOCK_MODES,
    ),
    ParameterSpec(
        "sample_rate_hz", SAMPLE_RATE_HZ, DOUBLE, "laser sample rate in Hz ({range})", 1.0, 10000.0
    ),
    ParameterSpec(
        "internal_rate_hz",
        INTERNAL_RATE_HZ,
        DOUBLE,
        "ZOH discretization rate in Hz, an integer multiple of sample_rate_hz ({range})",
        1.0,
        1e6,
    ),
    ParameterSpec("seed", 0, INTEGER, "seed of the laser noise ({range})", 0, 2**31 - 1),
    ParameterSpec(
        "actuation_delay_s",
        ACTUATION_DELAY_S,
        DOUBLE,
        "time in s from a sample's instant to the moment the voltage answering it acts ({range}, at "
        "most one sample period, a multiple of 1 / internal_rate_hz; 0: from the sample instant); "
        "until then the previous voltage acts",
        0.0,
        1.0,
    ),
    ParameterSpec(
        "lockstep_timeout_s",
        0.5,
        DOUBLE,
        "wall time in s the lockstep beam waits for the inputs of one sample ({range})",
        0.001,
        60.0,
        runtime=True,
    ),
    ParameterSpec(
        "lockstep_duration_s",
        0.0,
        DOUBLE,
        "lockstep: sim time in s after which the beam takes no further step ({range}; rounded to "
        "whole samples; 0: step until stopped)",
        0.0,
        1e7,
    ),
    ParameterSpec(
        "lockstep_wait_for",
        "",
        STRING,
        "lockstep: comma-separated inputs (control_voltage, speaker) whose publisher must be present "
        "before the first step",
        subset_of=WAITABLE_INPUTS,
    ),
    ParameterSpec(
        "voltage_source_policy",
        "refuse-multiple",
        STRING,
        "what to do with more than one publisher on /acld/control_voltage: refuse-multiple (hold 0 V "
        "until one remains), first (apply the first answer to each sample), any (apply every "
        "answer); always reported at ERROR",
        choices=VOLTAGE_SOURCE_POLICIES,
    ),
    ParameterSpec(
        WAIT_SUBSCRIBERS,
        0,
        INTEGER,
        "lockstep: matched reliable subscriptions the laser topic must have before the first step "
        "({range}; the graph counts the takers it starts)",
        0,
        MAX_WAIT_SUBSCRIBERS,
    ),
)

#: The specs by name.
SPECS: Final = {spec.name: spec for spec in BEAM_PARAMETERS}
#: Parameters that may change while the node runs.
RUNTIME_PARAMETERS: Final = tuple(spec.name for spec in BEAM_PARAMETERS if spec.runtime)


def defaults() -> dict[str, float | int | str]:
    """Every parameter at its default."""
    return {spec.name: spec.default for spec in BEAM_PARAMETERS}


class BeamParameters:
    """The beam's parameter values: checked as a whole at start, checked and applied per change.

    Parameters
    ----------
    values : mapping of str to value
        Start values; missing names take their defaults, unknown names are refused.

    Raises
    ------
    ValueError
        With one line naming the first parameter that is wrong and why.
    """

    def __init__(self, values: Mapping[str, object] | None = None) -> None:
        merged: dict[str, object] = dict(defaults())
        for name, value in (values or {}).items():
            if name not in SPECS:
                raise ValueError(f"unknown beam parameter {name!r}")
            merged[name] = value
        reason = self.check_start(merged)
        if reason:
            raise ValueError(reason)
        self._values = merged

    def __getitem__(self, name: str):
        return self._values[name]

    def as_dict(self) -> dict[str, object]:
        """A copy of every value."""
        return dict(self._values)

    @property
    def lockstep(self) -> bool:
        """True in the lockstep clock mode."""
        return self._values["clock"] == "lockstep"

    @property
    def substeps(self) -> int:
        """Internal steps per sample period (``internal_rate_hz / sample_rate_hz``)."""
        return round(float(self._values["internal_rate_hz"]) / float(self._values["sample_rate_hz"]))

    @property
    def wait_for(self) -> list[str]:
        """The inputs named by ``lockstep_wait_for``."""
        return list(comma_list(str(self._values["lockstep_wait_for"])))

    @staticmethod
    def check_start(values: Mapping[str, object]) -> str | None:
        """Reason to refuse a whole start configuration, or None.

        Every value is checked against its spec (type, range, choices; ``lockstep_wait_for``
        may name only :data:`WAITABLE_INPUTS`), then across parameters: ``internal_rate_hz``
        must be an integer multiple of ``sample_rate_hz``, ``actuation_delay_s`` a multiple of
        the internal step and at most one sample period.
        """
        for spec in BEAM_PARAMETERS:
            reason = spec.check(values[spec.name])
            if reason:
                if spec.name == "temperature_c":
                    reason += " C, the validity range of the viscoelastic core model"
                return reason
        internal, sample = float(values["internal_rate_hz"]), float(values["sample_rate_hz"])
        ratio = internal / sample
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            return (
                f"internal_rate_hz ({internal:g}) must be an integer multiple of sample_rate_hz ({sample:g})"
            )
        try:
            delay_steps(float(values["actuation_delay_s"]), internal, round(ratio))  # type: ignore[arg-type]
        except SimulatorError as err:
            return str(err)
        return None

    def check_change(self, changes: Mapping[str, object]) -> str | None:
        """Reason to refuse a set of changes at run time (no side effects), or None.

        Only :data:`RUNTIME_PARAMETERS` may change; an integer is taken for a double;
        ``temperature_c`` is fixed when the plant comes from ``plant_file``.
        """
        for name, value in changes.items():
            spec = SPECS.get(name)
            if spec is None or not spec.runtime:  # rclpy's own (use_sim_time) included
                return f"{name} is read-only while the beam runs"
            if spec.kind == DOUBLE and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            reason = spec.check(value)
            if reason:
                if name == "temperature_c":
                    reason += " C, the validity range of the viscoelastic core model"
                return reason
            if name == "temperature_c" and self._values["plant_file"]:
                return "temperature_c cannot change: the plant comes from plant_file, not the beam model"
        return None

    def apply(self, changes: Mapping[str, object]) -> None:
        """Record accepted changes (call :meth:`check_change` first)."""
        for name, value in changes.items():
            if SPECS[name].kind == DOUBLE:
                value = float(value)  # type: ignore[arg-type]
            self._values[name] = value
