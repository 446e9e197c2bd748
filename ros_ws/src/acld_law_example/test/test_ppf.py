"""The example law: found by the controller by its entry point, the filter it claims to be, and
more damping of the built-in beam's first mode in closed loop.

Run with ``python -m pytest ros_ws/src/acld_law_example/test`` after ``source ./activate``.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import scipy.signal

from acld_controller.design import built_in_plant, loop_modes
from acld_controller.loop import close_loop, sampled_design_plant
from acld_controller.plugins import installed_plugins, load_plugin
from acld_law_example.ppf import DEFAULT_GAIN_V_PER_M, MODE_1_HZ, PositivePositionFeedback

DT = 0.005


def test_the_controller_finds_the_law_by_its_entry_point():
    assert "ppf" in installed_plugins()
    law = load_plugin("ppf", DT)
    assert isinstance(law, PositivePositionFeedback) and law.dt == DT


def test_the_law_is_the_prewarped_ppf_filter():
    """Its impulse response's spectrum at the mode equals the continuous filter there (the
    prewarped Tustin map is exact at that frequency), its static gain is g."""
    law = PositivePositionFeedback(DT)
    impulse = [law.step(1.0 if k == 0 else 0.0) for k in range(4000)]
    w = 2 * math.pi * MODE_1_HZ
    z = cmath.exp(1j * w * DT)
    discrete = sum(v * z ** (-k) for k, v in enumerate(impulse))
    continuous = DEFAULT_GAIN_V_PER_M * w * w / ((1j * w) ** 2 + 2 * 0.5 * w * (1j * w) + w * w)
    assert abs(discrete - continuous) < 1e-6 * abs(continuous)
    law.reset()
    steady = [law.step(1e-3) for _ in range(2000)][-1]
    assert math.isclose(steady, 1e-3 * DEFAULT_GAIN_V_PER_M, rel_tol=1e-9)
    assert law.state() == law.z and all(math.isfinite(x) for x in law.state())


def test_the_law_damps_the_first_mode_of_the_built_in_beam():
    """Closed with the built-in beam sampled at 5 ms with the 2 ms actuation delay: stable, and
    the first mode's damping several times its open-loop value."""
    law = PositivePositionFeedback(DT)
    A, B, C, D = scipy.signal.tf2ss(list(law.b), [1.0, *law.a])
    plant = built_in_plant()
    assert close_loop(sampled_design_plant(plant, DT, 0.002), (A, B, C, D)).stable
    open_modes, closed_modes = loop_modes(plant, (A, B, C, D), DT, 0.002)
    first_open, first = open_modes[0], closed_modes[0]
    assert np.isclose(first_open.frequency_hz, MODE_1_HZ, atol=0.01)
    assert first is not None and first.damping_ratio > 3 * first_open.damping_ratio
