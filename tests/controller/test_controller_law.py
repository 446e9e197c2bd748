"""Runtime controller: exact linear law, saturation with anti-windup, bumpless switch, gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import dlsim

from acld_controller.errors import LawError
from acld_controller.law import Controller
from acld_core.contract import CONTROLLER_OFF

DT = 0.005


def _second_order():
    r, theta = 0.95, 0.22
    A = np.array([[2 * r * math.cos(theta), -(r**2)], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[3000.0, -2500.0]])
    D = np.array([[40.0]])
    return A, B, C, D


def _first_order():
    return np.array([[0.6]]), np.array([[1.0]]), np.array([[-8000.0]]), np.array([[12000.0]])


def _signal(n, seed=1, amplitude=1e-3):
    t = np.arange(n) * DT
    rng = np.random.default_rng(seed)
    return amplitude * (np.sin(2 * math.pi * 7 * t) + 0.2 * rng.standard_normal(n))


def test_unsaturated_law_is_exactly_the_state_space_recursion():
    A, B, C, D = _second_order()
    y = _signal(400)
    controller = Controller({"hinf": (A, B, C, D)}, "hinf", voltage_limit_v=1e6)
    ours = np.array([controller.step(v, k).voltage_v for k, v in enumerate(y, start=1)])
    _, expected, _ = dlsim((A, B, C, D, DT), y)
    assert np.allclose(ours, expected[:, 0], rtol=1e-12, atol=1e-12)
    assert controller.saturations == 0


def test_saturation_clips_and_antiwindup_recovers_faster_than_plain_clipping():
    A, B, C, D = _second_order()
    y = np.concatenate([np.full(200, 2e-2), np.zeros(200)])  # a long push, then release
    limit = 5.0
    with_aw = Controller({"hinf": (A, B, C, D)}, "hinf", voltage_limit_v=limit)
    out = np.array([with_aw.step(v, k).voltage_v for k, v in enumerate(y, start=1)])
    assert np.max(np.abs(out)) <= limit + 1e-12
    assert with_aw.saturations > 0
    # Without anti-windup: same law, L = 0.
    plain = Controller({"hinf": (A, B, C, D)}, "hinf", voltage_limit_v=limit)
    plain.laws["hinf"].L[:] = 0.0
    out_plain = np.array([plain.step(v, k).voltage_v for k, v in enumerate(y, start=1)])
    # After release the unconstrained response decays; the wound-up state keeps the plain law
    # saturated or far from zero longer: compare the energy of the voltage after release.
    after = slice(200, 400)
    assert np.sum(out[after] ** 2) < np.sum(out_plain[after] ** 2)


def test_bumpless_switch_obeys_the_documented_bound():
    hinf, pd = _second_order(), _first_order()
    y = _signal(600, amplitude=5e-4)
    controller = Controller({"hinf": hinf, "pd": pd}, "hinf", voltage_limit_v=1e6)
    shadow = Controller({"hinf": hinf, "pd": pd}, "pd", voltage_limit_v=1e6)  # the incoming law alone
    volts, incoming = [], []
    for k, v in enumerate(y, start=1):
        if k == 300:
            mismatch = controller.switch("pd")
            assert mismatch == pytest.approx(volts[-1] - incoming[-1], abs=1e-9)
        volts.append(controller.step(v, k).voltage_v)
        incoming.append(shadow.step(v, k).voltage_v)
    step = abs(volts[299] - volts[298])
    bound = controller.bumpless_bound(incoming[299] - incoming[298], mismatch)
    assert abs(mismatch) > 1.0  # the laws really disagree: a plain switch would jump by that much
    assert step <= bound + 1e-9
    plain_jump = abs(incoming[299] - volts[298])  # what an unprepared switch would do
    assert step < 0.5 * plain_jump
    # The offset decays: after 1 s the applied voltage is the incoming law's.
    assert volts[-1] == pytest.approx(incoming[-1], abs=1e-6 * abs(mismatch))


def test_switch_to_off_ramps_the_voltage_down():
    controller = Controller({"hinf": _second_order()}, "hinf", voltage_limit_v=1e6)
    y = _signal(300)
    for k in range(1, 200):
        controller.step(y[k], k)
    v_before = controller.last_voltage
    controller.switch(CONTROLLER_OFF)
    v_next = controller.step(y[200], 200).voltage_v
    assert abs(v_next - v_before) <= (1 - controller.decay) * abs(v_before) + 1e-12
    for k in range(201, 300):
        last = controller.step(y[k], k).voltage_v
    assert abs(last) < abs(v_before) * controller.decay**90


def test_missing_samples_advance_the_state_with_the_held_measurement():
    law = _second_order()
    y = _signal(50)
    gappy = Controller({"hinf": law}, "hinf", voltage_limit_v=1e6)
    full = Controller({"hinf": law}, "hinf", voltage_limit_v=1e6)
    for k in range(1, 20):
        gappy.step(y[k], k)
        full.step(y[k], k)
    # Samples 20..22 are lost: the reference sees the held value y[19] there.
    for k in (20, 21, 22):
        full.step(y[19], k)
    a = gappy.step(y[23], 23)
    b = full.step(y[23], 23)
    assert a.missed == 3 and gappy.missed == 3
    assert a.voltage_v == pytest.approx(b.voltage_v, rel=1e-12)


def test_out_of_order_sample_is_refused_without_state_change():
    controller = Controller({"hinf": _second_order()}, "hinf", voltage_limit_v=1e6)
    controller.step(1e-3, 5)
    state = controller.laws["hinf"].x.copy()
    assert controller.step(2e-3, 5) is None
    assert controller.step(2e-3, 3) is None
    assert controller.out_of_order == 2
    assert np.array_equal(controller.laws["hinf"].x, state)


def test_long_gap_resets_the_states():
    controller = Controller({"hinf": _second_order()}, "hinf", voltage_limit_v=1e6, max_gap_samples=10)
    for k in range(1, 30):
        controller.step(1e-3, k)
    controller.step(0.0, 100)
    assert controller.resets == 1


def test_one_stamp_far_ahead_does_not_stop_control():
    """A single bogus stamp years ahead restarts the states; the real timeline then resumes."""
    controller = Controller({"hinf": _second_order()}, "hinf", voltage_limit_v=1e6, max_gap_samples=10)
    for k in range(1, 30):
        assert controller.step(1e-3, k) is not None
    assert controller.step(1e-3, 13_000_000_000) is not None  # a stamp in 2038
    answered = [controller.step(1e-3, k) for k in range(30, 60)]
    assert all(result is not None for result in answered)
    assert controller.resets == 2
    assert controller.out_of_order == 0
    assert controller.missed == 0
    # A small step back is still an out-of-order sample, refused without a state change.
    assert controller.step(1e-3, 55) is None
    assert controller.out_of_order == 1


def test_bad_arguments_are_refused_with_reasons():
    with pytest.raises(LawError, match="unstable"):
        Controller({"hinf": (np.array([[1.2]]), [[1.0]], [[1.0]], [[0.0]])}, "hinf", 10.0)
    with pytest.raises(LawError, match="active law must be one of"):
        Controller({"hinf": _second_order()}, "lqr", 10.0)
    with pytest.raises(LawError, match="voltage_limit_v"):
        Controller({"hinf": _second_order()}, "hinf", -1.0)
    controller = Controller({"hinf": _second_order()}, "hinf", 10.0)
    with pytest.raises(LawError, match="unknown law"):
        controller.switch("lqr")
    with pytest.raises(LawError, match="finite"):
        controller.step(float("nan"), 1)


def test_input_impulse_fires_once_at_its_time_and_rearms():
    from acld_controller.law import InputImpulse

    impulse = InputImpulse()
    assert [impulse.take(t) for t in (0.0, 1.0)] == [0.0, 0.0]  # not armed
    impulse.arm(2e-4, 0.5)
    assert [impulse.take(t) for t in (0.495, 0.5, 0.505, 0.51)] == [0.0, 2e-4, 0.0, 0.0]
    impulse.arm(-1e-4, 0.0)  # re-armed: the next sample gets it
    assert [impulse.take(t) for t in (0.6, 0.605)] == [-1e-4, 0.0]
    assert impulse.applied == 2
    impulse.arm(3e-4, -1.0)  # a negative time disarms
    assert impulse.take(10.0) == 0.0


def test_a_reading_near_the_float_limit_never_gives_a_nan_or_unlimited_voltage():
    controller = Controller({"hinf": _second_order(), "pd": _first_order()}, "hinf", voltage_limit_v=100.0)
    # (Readings beyond 1 m never get here: the node refuses them. This is the law's own guard.)
    y = [*_signal(50), 1.7e308, -1.7e308, *_signal(200, seed=2)]
    volts = [controller.step(v, k).voltage_v for k, v in enumerate(y, start=1)]
    assert all(math.isfinite(v) and abs(v) <= 100.0 for v in volts)
    assert controller.resets >= 1  # the overflowed states were restarted, and counted
    # After the restart the law is the plain recursion again: small readings, small voltages.
    assert max(abs(v) for v in volts[-50:]) < 100.0
    assert all(np.all(np.isfinite(law.x)) for law in controller.laws.values())
