"""Zero-order hold with an input delay (acld_core.sampling.zoh_delayed) against a fine-step
simulation of the continuous plant, and its limits: d = 0 is the plain ZOH, d = T one sample."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from acld_core.errors import LinearSystemError
from acld_core.linsys import PlantModel
from acld_core.sampling import zoh, zoh_delayed

T = 0.005
INPUTS = ("speaker_force", "control_voltage")


def two_mode_plant() -> PlantModel:
    """Two lightly damped modes (7 and 47 Hz), two inputs, one output with feedthrough."""
    blocks, b = [], []
    for f_hz, zeta, gains in ((7.0, 0.02, (1.0, -0.4)), (47.0, 0.03, (0.3, 0.8))):
        w = 2 * math.pi * f_hz
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]]))
        b.append(np.array([[0.0, 0.0], list(gains)]))
    A = scipy.linalg.block_diag(*blocks)
    B = np.vstack(b)
    C = np.array([[1.0, 0.002, -0.5, 0.001]])
    D = np.array([[0.01, 0.02]])
    return PlantModel(A, B, C, D, inputs=INPUTS, outputs=("tip_displacement",))


def fine_simulation(plant: PlantModel, u: np.ndarray, delays_s: np.ndarray, substeps: int) -> np.ndarray:
    """y at the sample instants of the continuous plant driven by held inputs u (k, m), input j
    of sample k acting from k T + delays_s[j]: exact integration over ``substeps`` per period
    (the delays are multiples of T / substeps, so the input is constant on each substep)."""
    n, m = plant.B.shape
    h = T / substeps
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = plant.A, plant.B
    step = scipy.linalg.expm(block * h)
    phi, gamma = step[:n, :n], step[:n, n:]
    shift = np.rint(delays_s / h).astype(int)
    x = np.zeros(n)
    ys = []
    for k in range(len(u)):
        for i in range(substeps):
            acting = np.array([u[k, j] if i >= shift[j] else (u[k - 1, j] if k else 0.0) for j in range(m)])
            if i == 0:
                ys.append(plant.C @ x + plant.D @ acting)
            x = phi @ x + gamma @ acting
    return np.array(ys)[:, 0]


def discrete_response(sampled: PlantModel, u: np.ndarray) -> np.ndarray:
    x = np.zeros(sampled.A.shape[0])
    ys = []
    for uk in u:
        ys.append(sampled.C @ x + sampled.D @ uk)
        x = sampled.A @ x + sampled.B @ uk
    return np.array(ys)[:, 0]


@pytest.mark.parametrize("delay_s", [0.0, 0.001, 0.002, 0.0035, T])
def test_the_delayed_zoh_is_the_continuous_plant_at_the_sample_instants(delay_s):
    plant = two_mode_plant()
    u = np.random.default_rng(11).standard_normal((300, 2))
    sampled = zoh_delayed(plant, T, delay_s, delayed_inputs=("control_voltage",))
    assert sampled.A.shape == ((4, 4) if delay_s == 0 else (5, 5))
    truth = fine_simulation(plant, u, np.array([0.0, delay_s]), substeps=1000)
    scale = np.max(np.abs(truth))
    np.testing.assert_allclose(discrete_response(sampled, u), truth, rtol=0, atol=1e-9 * scale)


def test_every_input_delayed_by_default():
    plant = two_mode_plant()
    u = np.random.default_rng(12).standard_normal((200, 2))
    sampled = zoh_delayed(plant, T, 0.002)
    assert sampled.A.shape == (6, 6) and sampled.meta["input_delay_s"] == 0.002
    truth = fine_simulation(plant, u, np.array([0.002, 0.002]), substeps=1000)
    np.testing.assert_allclose(
        discrete_response(sampled, u), truth, rtol=0, atol=1e-9 * np.max(np.abs(truth))
    )


def test_no_delay_is_the_plain_zoh_bit_for_bit_and_a_whole_period_is_one_sample_late():
    plant = two_mode_plant()
    plain = zoh(plant, T)
    same = zoh_delayed(plant, T, 0.0)
    for a, b in zip((plain.A, plain.B, plain.C, plain.D), (same.A, same.B, same.C, same.D), strict=True):
        assert np.array_equal(a, b)
    late = zoh_delayed(plant, T, T, delayed_inputs=("control_voltage",))
    u = np.random.default_rng(13).standard_normal((100, 2))
    shifted = u.copy()
    shifted[1:, 1], shifted[0, 1] = u[:-1, 1], 0.0
    np.testing.assert_allclose(
        discrete_response(late, u), discrete_response(plain, shifted), rtol=1e-12, atol=1e-15
    )
    # A discrete plant takes a whole period of delay too, exactly as its continuous parent.
    from_discrete = zoh_delayed(plain, T, T, delayed_inputs=("control_voltage",))
    np.testing.assert_allclose(
        discrete_response(from_discrete, u), discrete_response(late, u), rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"delay_s": -1e-4}, "delay_s must lie in [0, dt]"),
        ({"delay_s": 0.006}, "delay_s must lie in [0, dt]"),
        ({"delay_s": math.nan}, "delay_s must lie in [0, dt]"),
        ({"delay_s": 0.002, "delayed_inputs": ("voltage",)}, "not ['voltage']"),
        ({"delay_s": 0.002, "dt": 0.0}, "dt must be a positive sample period"),
    ],
)
def test_bad_arguments_are_refused_with_one_line(kwargs, fragment):
    with pytest.raises(LinearSystemError) as err:
        zoh_delayed(two_mode_plant(), **{"dt": T, **kwargs})
    assert fragment in str(err.value)


def test_a_fractional_delay_of_a_discrete_plant_is_refused():
    with pytest.raises(LinearSystemError, match="needs a continuous plant"):
        zoh_delayed(zoh(two_mode_plant(), T), T, 0.002)
