"""The beam's parameter table: defaults, one range per parameter, start and run-time checks (no ROS)."""

from __future__ import annotations

import re

import pytest

from acld_plant.beam_parameters import (
    BEAM_PARAMETERS,
    RUNTIME_PARAMETERS,
    SPECS,
    BeamParameters,
    defaults,
)


def test_every_numeric_range_is_quoted_once_in_its_description_from_the_same_bounds():
    for spec in BEAM_PARAMETERS:
        if spec.low is None:
            assert "{range}" not in spec.text, spec.name
            continue
        # The description quotes exactly the descriptor's bounds, and no other "a to b" range.
        quoted = re.findall(r"(-?[\d.e+-]+) to (-?[\d.e+-]+)", spec.description)
        assert quoted == [(spec.range_text.split(" to ")[0], spec.range_text.split(" to ")[1])], spec.name
        assert float(quoted[0][0]) == spec.low and float(quoted[0][1]) == spec.high, spec.name
    # The two that used to disagree with their range.
    assert SPECS["tip_mass_kg"].description.startswith("tip attachment mass in kg (-1 to 1)")
    assert (SPECS["voltage_limit_v"].low, SPECS["voltage_limit_v"].high) == (1e-3, 2000.0)
    assert "(0.001 to 2000)" in SPECS["voltage_limit_v"].description
    assert "(0 to 2147483647)" in SPECS["seed"].description
    assert "(1 to 1000000)" in SPECS["internal_rate_hz"].description


def test_defaults_are_valid_and_of_their_declared_type():
    values = defaults()
    assert BeamParameters.check_start(values) is None
    for spec in BEAM_PARAMETERS:
        assert type(values[spec.name]) is {"double": float, "integer": int, "string": str}[spec.kind]
        assert spec.check(spec.default) is None
    params = BeamParameters()
    assert params["clock"] == "realtime" and not params.lockstep
    assert params.substeps == 5
    assert set(RUNTIME_PARAMETERS) == {
        "temperature_c",
        "sensor_noise_m",
        "voltage_limit_v",
        "watchdog_timeout_s",
        "lockstep_timeout_s",
    }


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"internal_rate_hz": 1100.0}, "internal_rate_hz (1100) must be an integer multiple"),
        ({"internal_rate_hz": 100.0}, "integer multiple"),
        ({"temperature_c": 80.0}, "temperature_c = 80.0 is outside [10, 60] C, the validity range"),
        ({"tip_mass_kg": -1.5}, "tip_mass_kg = -1.5 is outside [-1, 1]"),
        ({"voltage_limit_v": 0.0}, "voltage_limit_v = 0.0 is outside [0.001, 2000]"),
        ({"sensor_noise_m": float("nan")}, "sensor_noise_m must be finite"),
        ({"n_elements": 5.0}, "n_elements must be an integer"),
        ({"temperature_c": True}, "temperature_c must be a number"),
        ({"clock": "fast"}, "clock must be one of realtime, lockstep, got 'fast'"),
        ({"treatment": "foam"}, "treatment must be one of acld, acpcld, pcld, bare"),
        ({"voltage_source_policy": "all"}, "voltage_source_policy must be one of any, first"),
        ({"lockstep_wait_for": "speaker, laser"}, "lockstep_wait_for lists ['laser']"),
        ({"no_such": 1.0}, "unknown beam parameter 'no_such'"),
        (
            {"actuation_delay_s": 0.0025},
            "actuation_delay_s (0.0025 s) must be a multiple of the internal step",
        ),
        (
            {"actuation_delay_s": 0.006},
            "actuation_delay_s (0.006 s) must be at most one sample period (0.005 s)",
        ),
        ({"actuation_delay_s": 0.002, "internal_rate_hz": 400.0}, "multiple of the internal step (0.0025 s"),
    ],
)
def test_a_bad_start_configuration_is_refused_with_one_line_naming_it(values, message):
    with pytest.raises(ValueError) as err:
        BeamParameters(values)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_changes_at_run_time_are_checked_without_side_effects_then_applied():
    params = BeamParameters({"clock": "lockstep", "lockstep_wait_for": "control_voltage, speaker"})
    assert params.lockstep and params.wait_for == ["control_voltage", "speaker"]
    assert params.check_change({"n_elements": 8}) == "n_elements is read-only while the beam runs"
    assert params.check_change({"use_sim_time": True}) == "use_sim_time is read-only while the beam runs"
    assert "temperature_c = 75.0 is outside [10, 60]" in params.check_change({"temperature_c": 75.0})
    # A refused set changes nothing, even when its first member was acceptable.
    assert params.check_change({"voltage_limit_v": 50.0, "clock": "realtime"})
    assert params["voltage_limit_v"] == 200.0
    # An integer is taken for a double (ros2 param set ... 30).
    assert params.check_change({"temperature_c": 30, "voltage_limit_v": 50.0}) is None
    params.apply({"temperature_c": 30, "voltage_limit_v": 50.0})
    assert params["temperature_c"] == 30.0 and type(params["temperature_c"]) is float
    assert params["voltage_limit_v"] == 50.0


def test_a_plant_file_fixes_the_temperature():
    params = BeamParameters({"plant_file": "plant.yaml"})
    assert params.check_change({"temperature_c": 30.0}) == (
        "temperature_c cannot change: the plant comes from plant_file, not the beam model"
    )
    assert params.check_change({"sensor_noise_m": 0.0}) is None


def test_the_actuation_delay_defaults_to_the_contract_and_takes_whole_internal_steps():
    from acld_core.contract import ACTUATION_DELAY_S, INTERNAL_STEP_S

    assert SPECS["actuation_delay_s"].default == ACTUATION_DELAY_S == 0.002
    assert BeamParameters()["internal_rate_hz"] == 1.0 / INTERNAL_STEP_S
    for delay in (0.0, 0.001, 0.002, 0.005):
        assert BeamParameters({"actuation_delay_s": delay})["actuation_delay_s"] == delay
    # A finer internal step allows finer delays; a coarser one only its own multiples.
    assert BeamParameters({"internal_rate_hz": 2000.0, "actuation_delay_s": 0.0025})
    assert BeamParameters({"internal_rate_hz": 200.0, "actuation_delay_s": 0.005})
    assert "actuation_delay_s" not in RUNTIME_PARAMETERS
