"""The ROS descriptor of each parameter spec (acld_ros.parameters.descriptor_of): the type,
the range or the allowed names, and the read-only flag a user sees in `ros2 param describe`."""

from __future__ import annotations

from rcl_interfaces.msg import ParameterType

from acld_core.parameters import BOOL, DOUBLE, INTEGER, STRING, STRING_ARRAY, ParameterSpec
from acld_plant.beam_parameters import BEAM_PARAMETERS
from acld_ros.parameters import descriptor_of


def test_a_double_carries_its_range_and_is_read_only_unless_runtime():
    spec = ParameterSpec("gain", 1.0, DOUBLE, "gain ({range})", -2.5, 2.5, runtime=True)
    descriptor = descriptor_of(spec)
    assert descriptor.type == ParameterType.PARAMETER_DOUBLE
    assert descriptor.description == "gain (-2.5 to 2.5)"
    (bounds,) = descriptor.floating_point_range
    assert (bounds.from_value, bounds.to_value) == (-2.5, 2.5)
    assert descriptor.read_only is False
    assert descriptor_of(ParameterSpec("gain", 1.0, DOUBLE, "gain", -2.5, 2.5)).read_only is True


def test_an_integer_carries_an_inclusive_unit_step_range():
    (bounds,) = descriptor_of(ParameterSpec("n", 5, INTEGER, "n", 1, 60)).integer_range
    assert (bounds.from_value, bounds.to_value, bounds.step) == (1, 60, 1)


def test_strings_list_their_choices_or_the_names_of_their_subset():
    choices = descriptor_of(ParameterSpec("clock", "realtime", STRING, "t", choices=("realtime", "lockstep")))
    assert choices.additional_constraints == "one of: realtime, lockstep"
    subset = descriptor_of(ParameterSpec("w", "", STRING, "t", subset_of=("control_voltage", "speaker")))
    assert subset.additional_constraints == "comma-separated subset of: control_voltage, speaker"


def test_every_string_parameter_of_the_beam_with_allowed_values_shows_them():
    by_name = {spec.name: descriptor_of(spec) for spec in BEAM_PARAMETERS}
    assert by_name["lockstep_wait_for"].additional_constraints == (
        "comma-separated subset of: control_voltage, speaker"
    )
    for spec in BEAM_PARAMETERS:
        if spec.choices:
            assert by_name[spec.name].additional_constraints == "one of: " + ", ".join(spec.choices)


def test_a_bool_is_a_bool_descriptor_and_the_player_table_keeps_its_read_only_flags():
    from acld_identification.playback import PLAYER_PARAMETERS

    descriptor = descriptor_of(ParameterSpec("lockstep", False, BOOL, "paced"))
    assert descriptor.type == ParameterType.PARAMETER_BOOL and descriptor.read_only is True
    flags = {spec.name: descriptor_of(spec).read_only for spec in PLAYER_PARAMETERS}
    assert flags == {"bag": True, "rate": False, "lockstep": True, "clock_hz": True}


def test_a_string_array_is_a_string_array_descriptor_and_the_recorder_table_is_read_only():
    from acld_identification.recorder_node import RECORDER_PARAMETERS

    descriptor = descriptor_of(ParameterSpec("topics", ("",), STRING_ARRAY, "extra topics"))
    assert descriptor.type == ParameterType.PARAMETER_STRING_ARRAY and descriptor.read_only is True
    assert [(spec.name, descriptor_of(spec).read_only) for spec in RECORDER_PARAMETERS] == [
        ("output", True),
        ("topics", True),
    ]
