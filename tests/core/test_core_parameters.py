"""One node parameter described once (acld_core.parameters.ParameterSpec): its description
quotes the same bounds its check enforces, and every kind refuses with one line."""

from __future__ import annotations

import math

import pytest

from acld_core.parameters import BOOL, DOUBLE, INTEGER, STRING, STRING_ARRAY, ParameterSpec, comma_list

RATE = ParameterSpec("rate_hz", 200.0, DOUBLE, "sample rate in Hz ({range})", 1.0, 1e6)
COUNT = ParameterSpec("n_elements", 5, INTEGER, "elements ({range})", 1, 2147483647)
MODE = ParameterSpec("clock", "realtime", STRING, "timing", choices=("realtime", "lockstep"))
INPUTS = ParameterSpec("wait_for", "", STRING, "inputs", subset_of=("control_voltage", "speaker"))
LOCKSTEP = ParameterSpec("lockstep", False, BOOL, "paced by acknowledgements")
TOPICS = ParameterSpec("topics", ("",), STRING_ARRAY, "extra topics")


def test_the_description_quotes_the_bounds_the_check_enforces():
    assert RATE.description == "sample rate in Hz (1 to 1000000)"
    assert COUNT.description == "elements (1 to 2147483647)"
    assert MODE.description == "timing" and MODE.range_text == ""
    assert RATE.check(1.0) is None and RATE.check(1e6) is None
    above = math.nextafter(1e6, 2e6)
    assert RATE.check(above) == f"rate_hz = {above} is outside [1, 1000000]"


@pytest.mark.parametrize(
    ("spec", "value", "reason"),
    [
        (RATE, "200", "rate_hz must be a number, got str"),
        (RATE, True, "rate_hz must be a number, got bool"),
        (RATE, float("nan"), "rate_hz must be finite, got nan"),
        (RATE, 0.5, "rate_hz = 0.5 is outside [1, 1000000]"),
        (COUNT, 5.0, "n_elements must be an integer, got 5.0"),
        (COUNT, 0, "n_elements = 0 is outside [1, 2147483647]"),
        (MODE, 1, "clock must be a string, got int"),
        (MODE, "fast", "clock must be one of realtime, lockstep, got 'fast'"),
        (INPUTS, "speaker, laser", "wait_for lists ['laser']; allowed: control_voltage, speaker"),
        (LOCKSTEP, 1, "lockstep must be true or false, got 1"),
        (LOCKSTEP, "true", "lockstep must be true or false, got 'true'"),
        (TOPICS, "/a", "topics must be a list of strings, got '/a'"),
        (TOPICS, ["/a", 3], "topics must be a list of strings, got ['/a', 3]"),
    ],
)
def test_each_kind_refuses_with_one_line(spec, value, reason):
    assert spec.check(value) == reason


def test_a_string_array_accepts_lists_of_strings_empty_names_included():
    assert TOPICS.check(["/a", "*"]) is None and TOPICS.check([""]) is None and TOPICS.check(()) is None


@pytest.mark.parametrize("value", ["", "speaker", "control_voltage, speaker", " speaker ,control_voltage,"])
def test_a_subset_accepts_any_list_of_its_names(value):
    assert INPUTS.check(value) is None


def test_comma_list_drops_blanks_and_empty_items():
    assert comma_list(" a, b ,,c ") == ("a", "b", "c")
    assert comma_list("") == ()
