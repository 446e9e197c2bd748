"""BeamSimulator: exact ZOH, laser noise, voltage guard, watchdog, runtime plant change.

The simulator must work for any continuous PlantModel, so these tests use small modal models
whose responses are known in closed form (a lightly damped mode near 7 Hz and one near 47 Hz,
like the treated beam's first two modes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from acld_core import sampling
from acld_core.linsys import PlantModel
from acld_plant.errors import AcldPlantError, SimulatorError
from acld_plant.simulator import BeamSimulator

FS = 200.0
DT = 1.0 / FS


def modal_model(
    frequencies_hz=(7.0, 47.0), damping=(0.02, 0.05), force_gain=(1.0, 0.6), volt_gain=(-2e-3, 1e-3)
):
    """Modal model: states [q_1..q_m, q_1'..q_m'], tip displacement y = sum q_i (m).

    Each mode obeys q'' + 2 zeta w q' + w^2 q = b_f F + b_v V (b_f in 1/kg, b_v in N/(V kg)).
    """
    w = 2 * math.pi * np.asarray(frequencies_hz, dtype=float)
    z = np.asarray(damping, dtype=float)
    m = w.size
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    A[m:, :m] = -np.diag(w**2)
    A[m:, m:] = -np.diag(2 * z * w)
    B = np.zeros((2 * m, 2))
    B[m:, 0] = force_gain
    B[m:, 1] = volt_gain
    C = np.zeros((1, 2 * m))
    C[0, :m] = 1.0
    return PlantModel(A=A, B=B, C=C, D=np.zeros((1, 2)), meta={"source": "test modal model"})


def test_sample_matrices_equal_scipy_zoh_and_internal_steps():
    model = modal_model()
    sim = BeamSimulator(model, sample_rate_hz=FS, internal_rate_hz=1000.0, sensor_noise_m=0.0)
    Phi, Gamma = sim.sample_matrices
    Ad_ref, Bd_ref, *_ = cont2discrete((model.A, model.B, model.C, model.D), DT, method="zoh")
    np.testing.assert_allclose(Phi, Ad_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Gamma, Bd_ref, rtol=1e-10, atol=1e-16)
    Ad, Bd = sim.internal_matrices
    Ad_h, Bd_h, *_ = cont2discrete((model.A, model.B, model.C, model.D), 1e-3, method="zoh")
    np.testing.assert_allclose(Ad, Ad_h, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_h, rtol=1e-10, atol=1e-18)
    # Five held internal steps reach the same state as one sample step.
    x = np.array([1e-3, -2e-4, 0.01, 0.3])
    u = np.array([0.2, 5.0])
    xi = x.copy()
    for _ in range(5):
        xi = Ad @ xi + Bd @ u
    np.testing.assert_allclose(Phi @ x + Gamma @ u, xi, rtol=1e-12, atol=1e-15)


def test_the_internal_step_is_the_foundation_zero_order_hold():
    model = modal_model()
    sim = BeamSimulator(model, sample_rate_hz=FS, internal_rate_hz=1000.0, sensor_noise_m=0.0)
    Ad, Bd = sim.internal_matrices
    Ad_ref, Bd_ref = sampling.zoh_matrices(model.A, model.B, 1e-3)
    np.testing.assert_array_equal(Ad, Ad_ref)
    np.testing.assert_array_equal(Bd, Bd_ref)
    # One internal step of zoh() on the plant is the same map.
    sampled = sampling.zoh(model, 1e-3)
    np.testing.assert_allclose(Ad, sampled.A, rtol=1e-12, atol=0)
    np.testing.assert_allclose(Bd, sampled.B, rtol=1e-12, atol=0)


def test_free_response_matches_the_damped_oscillator_in_closed_form():
    f, zeta = 7.0, 0.02
    sim = BeamSimulator(modal_model((f,), (zeta,), (1.0,), (0.0,)), sample_rate_hz=FS, sensor_noise_m=0.0)
    q0 = 1e-3
    sim.state = [q0, 0.0]
    y = sim.run(np.zeros(400))
    wn = 2 * math.pi * f
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(400) * DT
    exact = q0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-12 * q0 * 1e3)


def test_held_force_settles_at_the_static_deflection():
    model = modal_model()
    sim = BeamSimulator(model, sample_rate_hz=FS, sensor_noise_m=0.0)
    force = 0.05
    y = sim.run(np.full(4000, force))  # 20 s: the 7 Hz mode at 2 % decays by e^-17
    w = 2 * math.pi * np.array([7.0, 47.0])
    static = force * float(np.sum(np.array([1.0, 0.6]) / w**2))
    assert y[-1] == pytest.approx(static, rel=1e-6)


def test_sensor_noise_has_the_set_deviation_and_is_a_pure_function_of_seed_and_sample():
    sigma = 20e-6
    n = 20000
    sim = BeamSimulator(modal_model(), sensor_noise_m=sigma, seed=7)
    y = sim.run(np.zeros(n))  # the plant stays at rest: readings are pure noise
    # Sample standard deviation of n Gaussian numbers: relative standard error 1/sqrt(2n).
    assert np.std(y) == pytest.approx(sigma, rel=4 / math.sqrt(2 * n))
    assert abs(np.mean(y)) < 4 * sigma / math.sqrt(n)
    # Whiteness: lag-1 autocorrelation within 4 standard errors of 0.
    assert abs(np.corrcoef(y[:-1], y[1:])[0, 1]) < 4 / math.sqrt(n)
    again = BeamSimulator(modal_model(), sensor_noise_m=sigma, seed=7)
    readings = []
    for _ in range(50):
        first = again.measure()
        assert again.measure() == first  # reading twice does not consume noise
        readings.append(first)
        again.advance()
    np.testing.assert_array_equal(readings, y[:50])
    other = BeamSimulator(modal_model(), sensor_noise_m=sigma, seed=8).run(np.zeros(50))
    assert not np.allclose(other, y[:50])


def test_nan_and_infinite_voltages_are_refused_counted_and_the_last_good_value_held():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, voltage_limit_v=100.0)
    assert sim.applied_voltage_v == 0.0
    assert sim.command_voltage(math.nan) is False  # no good value yet: 0 V stays
    assert sim.applied_voltage_v == 0.0
    assert sim.command_voltage(12.5) is True
    sim.advance()
    for bad in (math.nan, math.inf, -math.inf, "twelve"):
        assert sim.command_voltage(bad) is False
        assert sim.advance() == 12.5
    stats = sim.stats()
    assert stats.refused_voltage == 5
    assert stats.clamped_voltage == 0
    assert sim.apply_speaker_force(math.nan) is False
    assert sim.stats().refused_speaker == 1


def test_out_of_limit_voltages_are_clamped_and_counted():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, voltage_limit_v=100.0)
    assert sim.command_voltage(250.0) is True
    assert sim.advance() == 100.0
    assert sim.command_voltage(-1e9) is True
    assert sim.advance() == -100.0
    assert sim.command_voltage(100.0) is True  # on the limit: not clamped
    assert sim.advance() == 100.0
    assert sim.stats().clamped_voltage == 2
    sim.set_voltage_limit(40.0)  # a lower limit also bounds the held command
    assert sim.advance() == 40.0


def test_watchdog_applies_zero_volts_after_the_timeout_and_recovers():
    timeout = 0.1
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, watchdog_timeout_s=timeout)
    for _ in range(50):  # never commanded: 0 V, not a trip
        assert sim.advance() == 0.0
    assert sim.stats().watchdog_trips == 0
    sim.command_voltage(30.0)
    applied = [sim.advance() for _ in range(40)]
    limit = round(timeout * FS)  # 20 samples of silence
    assert applied[:limit] == [30.0] * limit
    assert applied[limit:] == [0.0] * (40 - limit)
    stats = sim.stats()
    assert stats.watchdog_trips == 1 and stats.watchdog_active
    sim.command_voltage(math.nan)  # a refused command does not feed the watchdog
    assert sim.advance() == 0.0
    sim.command_voltage(-8.0)
    assert sim.advance() == -8.0
    assert not sim.stats().watchdog_active
    for _ in range(limit + 5):
        sim.advance()
    assert sim.stats().watchdog_trips == 2


def test_commanding_every_sample_never_trips_the_watchdog():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, watchdog_timeout_s=DT)
    for k in range(200):
        sim.command_voltage(math.sin(k / 10))
        sim.advance()
    assert sim.stats().watchdog_trips == 0


def test_set_plant_carries_displacement_and_velocity_without_a_jump_and_changes_the_plant():
    cold = modal_model((7.0, 47.0), (0.02, 0.05))
    warm = modal_model((6.2, 41.0), (0.04, 0.08))
    sim = BeamSimulator(cold, sensor_noise_m=0.0)
    force = 0.05 * np.sin(2 * math.pi * 7.0 * np.arange(300) * DT)
    sim.run(force)
    y_before, v_before = sim.tip_displacement(), sim.tip_velocity()
    state = sim.state
    assert abs(y_before) > 1e-5 and abs(v_before) > 1e-4
    sim.set_plant(warm)
    assert sim.tip_displacement() == pytest.approx(y_before, rel=1e-12)
    assert sim.tip_velocity() == pytest.approx(v_before, rel=1e-12)
    assert sim.sample_index == 300
    assert sim.stats().plant_changes == 1 and sim.stats().plant_changed_at == 300
    after = sim.run(np.zeros(200))
    # The continuation is the new plant's free response from the carried state ...
    reference = BeamSimulator(warm, sensor_noise_m=0.0)
    reference.state = state
    np.testing.assert_allclose(after, reference.run(np.zeros(200)), rtol=0, atol=1e-15)
    # ... and it differs from what the old plant would have done.
    old = BeamSimulator(cold, sensor_noise_m=0.0)
    old.state = state
    assert np.max(np.abs(after - old.run(np.zeros(200)))) > 0.3 * np.max(np.abs(after))


def test_set_plant_with_other_state_count_needs_physical_states_in_meta():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0)
    one_mode = modal_model((7.0,), (0.02,), (1.0,), (0.0,))
    with pytest.raises(SimulatorError, match="physical"):
        sim.set_plant(one_mode)
    assert sim.model.n_states == 4  # unchanged after the refusal
    # With meta naming the physical states they are carried over, the rest start at zero.
    three = PlantModel(
        A=np.diag([-1.0, -2.0, -3.0]),
        B=np.ones((3, 2)),
        C=[[1.0, 0.0, 0.0]],
        D=[[0.0, 0.0]],
        meta={"physical_states": [0, 1]},
    )
    two = PlantModel(
        A=np.diag([-1.0, -2.0]),
        B=np.ones((2, 2)),
        C=[[1.0, 0.0]],
        D=[[0.0, 0.0]],
        meta={"n_physical_states": 2},
    )
    sim = BeamSimulator(three, sensor_noise_m=0.0)
    sim.state = [1.0, 2.0, 3.0]
    sim.set_plant(two)
    np.testing.assert_array_equal(sim.state, [1.0, 2.0])
    # The beam model's layout: meta["state_slices"] with displacement and velocity ranges.
    four = PlantModel(
        A=-np.eye(4),
        B=np.ones((4, 2)),
        C=[[1.0, 0, 0, 0]],
        D=[[0.0, 0.0]],
        meta={"state_slices": {"displacement": [0, 1], "velocity": [1, 2], "ghm": [2, 4]}},
    )
    sim.set_plant(four)
    np.testing.assert_array_equal(sim.state, [1.0, 2.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"internal_rate_hz": 1100.0}, "integer multiple"),
        ({"sample_rate_hz": -1.0}, "sample_rate_hz"),
        ({"sensor_noise_m": math.nan}, "sensor_noise_m"),
        ({"voltage_limit_v": 0.0}, "voltage_limit_v"),
        ({"watchdog_timeout_s": -0.1}, "watchdog_timeout_s"),
        ({"seed": -3}, "seed"),
    ],
)
def test_bad_arguments_are_refused_with_the_argument_named(kwargs, match):
    with pytest.raises(SimulatorError, match=match):
        BeamSimulator(modal_model(), **kwargs)


def test_discrete_or_misnamed_models_are_refused():
    model = modal_model()
    discrete = PlantModel(A=np.eye(4) * 0.5, B=model.B, C=model.C, D=model.D, dt=0.005)
    with pytest.raises(SimulatorError, match="continuous"):
        BeamSimulator(discrete)
    renamed = PlantModel(A=model.A, B=model.B, C=model.C, D=model.D, inputs=("a", "b"))
    with pytest.raises(ValueError, match="inputs"):  # SimulatorError is a ValueError too
        BeamSimulator(renamed)
    with pytest.raises(AcldPlantError):
        BeamSimulator(model, internal_rate_hz=0.0)


def test_an_absurd_but_finite_speaker_force_is_clamped_and_counted():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, speaker_force_limit_n=2.0)
    assert sim.apply_speaker_force(1.7e308)
    assert sim.apply_speaker_force(-3.0)
    assert sim.apply_speaker_force(1.5)
    assert sim.stats().clamped_speaker == 2
    assert sim.stats().speaker_force_n == 1.5
    sim.apply_speaker_force(1.7e308)
    held = sim.stats().speaker_force_n
    assert held == 2.0
    for _ in range(20):
        sim.advance()
    assert np.all(np.isfinite(sim.state))


def test_the_period_split_around_a_publication_is_bit_identical_to_one_advance():
    # begin_period (free response, next noise) after a publication, end_period when the inputs
    # are known: the same numbers as advance(), bit for bit, also across a plant change.
    rng = np.random.default_rng(3)
    volts, forces = rng.normal(0, 50, 300), rng.normal(0, 0.05, 300)
    whole = BeamSimulator(modal_model(), sensor_noise_m=1e-5, seed=2)
    split = BeamSimulator(modal_model(), sensor_noise_m=1e-5, seed=2)
    expected, got = [], []
    for k in range(300):
        if k == 150:
            for sim in (whole, split):
                sim.set_plant(modal_model(damping=(0.04, 0.06)))
        expected.append(whole.measure())
        whole.command_voltage(volts[k])
        whole.apply_speaker_force(forces[k])
        whole.advance()
        got.append(split.measure())
        split.begin_period()
        if k == 150:
            split.set_plant(modal_model(damping=(0.04, 0.06)))  # a change after begin_period
        split.command_voltage(volts[k])
        split.apply_speaker_force(forces[k])
        split.end_period()
    assert got == expected
    assert np.array_equal(split.state, whole.state)


def zoh_pair(A, B, tau):
    """``(expm(A tau), integral_0^tau expm(A s) ds B)`` from one matrix exponential (exact ZOH)."""
    from scipy.linalg import expm

    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A * tau, B * tau
    e = expm(block)
    return e[:n, :n], e[:n, n:]


def test_a_voltage_step_with_an_actuation_delay_is_the_analytic_zoh_with_that_delay():
    # With delay d the voltage commanded for sample k acts over [t_k + d, t_{k+1}), the previous
    # one over [t_k, t_k + d): x_{k+1} = Phi x_k + G1 u_{k-1} + G0 u_k with
    # G0 = Gamma(dt - d), G1 = expm(A (dt - d)) Gamma(d) (the discrete plant with a fractional
    # input delay), computed here straight from the continuous model.
    model = modal_model()
    d = 0.002
    volts = np.r_[np.zeros(5), np.full(60, 80.0)]  # a step at sample 5
    sim = BeamSimulator(model, sensor_noise_m=0.0, actuation_delay_s=d)
    assert (sim.delay_steps, sim.actuation_delay_s) == (2, d)
    readings = sim.run(np.zeros(volts.size), volts)
    Phi, _ = zoh_pair(model.A, model.B[:, 1:], DT)
    E_rest, G0 = zoh_pair(model.A, model.B[:, 1:], DT - d)
    _, G_d = zoh_pair(model.A, model.B[:, 1:], d)
    G1 = E_rest @ G_d
    x, previous, expected = np.zeros(model.n_states), 0.0, []
    for v in volts:
        expected.append(float(model.C[0] @ x))
        x = Phi @ x + G1[:, 0] * previous + G0[:, 0] * v
        previous = v
    scale = np.max(np.abs(expected))
    assert scale > 1e-4  # the beam moved (80 V on 1e-3 m/(V s^2) modes)
    np.testing.assert_allclose(readings, expected, rtol=0, atol=1e-12 * scale)
    # The first period of the step: the delayed beam has moved less than the undelayed one.
    undelayed = BeamSimulator(model, sensor_noise_m=0.0).run(np.zeros(volts.size), volts)
    assert readings[5] == undelayed[5] == 0.0
    assert 0 < abs(readings[6]) < abs(undelayed[6])
    assert np.max(np.abs(readings - undelayed)) > 0.02 * scale  # 1e10 x the rounding above


def test_no_actuation_delay_is_bit_identical_to_holding_the_inputs_over_the_period():
    # d = 0: x_{k+1} = Phi x_k + Gamma u_k computed as before the delay existed, bit for bit.
    rng = np.random.default_rng(8)
    volts, forces = rng.normal(0, 50, 400), rng.normal(0, 0.05, 400)
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, actuation_delay_s=0.0)
    readings = sim.run(forces, volts)
    Phi, Gamma = sim.sample_matrices
    C = np.ascontiguousarray(modal_model().C[0])
    x, x_next, gu, u, expected = (np.zeros(4), np.empty(4), np.empty(4), np.zeros(2), [])
    for k in range(400):
        expected.append(float(C.dot(x)))
        u[0], u[1] = forces[k], volts[k]
        np.dot(Phi, x, out=x_next)
        np.dot(Gamma, u, out=gu)
        x_next += gu
        x, x_next = x_next, x
    assert list(readings) == expected


def internal_steps(sim, x, schedule):
    """Reference: ``n`` internal ZOH steps of one period, ``schedule[j]`` the inputs at step j."""
    Ad, Bd = sim.internal_matrices
    for u in schedule:
        x = Ad @ x + Bd @ np.asarray(u, dtype=float)
    return x


def test_inputs_changed_within_a_period_are_integrated_exactly_over_the_internal_steps():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, actuation_delay_s=0.002)
    sim.state = np.array([1e-4, -2e-5, 3e-3, 1e-3])
    x0 = sim.state
    sim.command_voltage(10.0)  # from step 2 (the delay)
    sim.apply_speaker_force(0.2, act_step=1)
    sim.command_voltage(-30.0, act_step=4)  # a second, late one from step 4
    assert sim.end_period() == -30.0
    expected = internal_steps(sim, x0, [(0, 0), (0.2, 0), (0.2, 10), (0.2, 10), (0.2, -30)])
    np.testing.assert_allclose(sim.state, expected, rtol=1e-12, atol=1e-18)
    # The inputs at the end go on: the next period starts with them (and the delay's share of
    # the next command sees -30 V before it).
    x1 = sim.state
    sim.command_voltage(5.0)
    sim.end_period()
    expected = internal_steps(sim, x1, [(0.2, -30), (0.2, -30), (0.2, 5), (0.2, 5), (0.2, 5)])
    np.testing.assert_allclose(sim.state, expected, rtol=1e-12, atol=1e-18)
    # A change at the end of the period acts from the next one only.
    x2 = sim.state
    sim.command_voltage(7.0, act_step=5)
    sim.end_period()
    np.testing.assert_allclose(sim.state, internal_steps(sim, x2, [(0.2, 5)] * 5), rtol=1e-12, atol=1e-18)
    x3 = sim.state
    sim.end_period()
    np.testing.assert_allclose(sim.state, internal_steps(sim, x3, [(0.2, 7)] * 5), rtol=1e-12, atol=1e-18)


def test_a_plant_change_within_a_period_keeps_its_input_changes():
    one = BeamSimulator(modal_model(), sensor_noise_m=0.0, actuation_delay_s=0.003)
    two = BeamSimulator(modal_model(), sensor_noise_m=0.0, actuation_delay_s=0.003)
    for sim in (one, two):
        sim.command_voltage(20.0)
        sim.end_period()
    one.command_voltage(-20.0)
    one.set_plant(modal_model(damping=(0.05, 0.05)))  # after the change was scheduled
    two.set_plant(modal_model(damping=(0.05, 0.05)))
    two.command_voltage(-20.0)
    one.end_period()
    two.end_period()
    np.testing.assert_allclose(one.state, two.state, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize(
    ("delay", "match"),
    [
        (0.0015, r"actuation_delay_s \(0.0015 s\) must be a multiple of the internal step \(0.001 s"),
        (0.006, r"actuation_delay_s \(0.006 s\) must be at most one sample period \(0.005 s\)"),
        (-0.001, "actuation_delay_s must be non-negative"),
    ],
)
def test_an_actuation_delay_off_the_internal_steps_or_beyond_a_period_is_refused(delay, match):
    with pytest.raises(SimulatorError, match=match):
        BeamSimulator(modal_model(), actuation_delay_s=delay)
    assert BeamSimulator(modal_model(), actuation_delay_s=0.005).delay_steps == 5


def test_the_watchdog_puts_zero_volts_from_the_delay_on():
    sim = BeamSimulator(modal_model(), sensor_noise_m=0.0, watchdog_timeout_s=0.01, actuation_delay_s=0.002)
    sim.command_voltage(50.0)
    applied = [sim.advance() for _ in range(4)]
    assert applied == [50.0, 50.0, 0.0, 0.0] and sim.stats().watchdog_trips == 1
    # Period 2 had 50 V until t_2 + 2 ms, then 0 V.
    replay = BeamSimulator(modal_model(), sensor_noise_m=0.0, actuation_delay_s=0.002)
    replay.command_voltage(50.0)
    replay.advance()
    replay.advance()
    x = replay.state
    replay.command_voltage(0.0)
    replay.advance()
    sim2 = BeamSimulator(modal_model(), sensor_noise_m=0.0, watchdog_timeout_s=0.01, actuation_delay_s=0.002)
    sim2.command_voltage(50.0)
    for _ in range(3):
        sim2.advance()
    np.testing.assert_array_equal(sim2.state, replay.state)
    assert not np.array_equal(x, replay.state)
