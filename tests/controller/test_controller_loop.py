"""Sampling maps, feedback loops and modal truncation of acld_controller.sampling."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from controller_plants import modal_plant
from scipy.signal import cont2discrete

from acld_controller.loop import close_loop
from acld_core.errors import LinearSystemError
from acld_core.linsys import PlantModel, frequency_response
from acld_core.reduction import modal_truncation
from acld_core.sampling import inverse_tustin, prewarp_constant, tustin, zoh

DT = 0.005


def test_tustin_is_exact_at_the_prewarp_frequency_and_inverts():
    plant = modal_plant()
    A, B, C, D = plant.A, plant.B[:, [1]], plant.C, plant.D[:, [1]]
    f0 = 7.0
    Ad, Bd, Cd, Dd = tustin(A, B, C, D, DT, f0)
    continuous = frequency_response(A, B, C, D, [f0])[0, 0, 0]
    discrete = frequency_response(Ad, Bd, Cd, Dd, [f0], DT)[0, 0, 0]
    assert abs(discrete / continuous - 1) < 1e-9
    # Elsewhere the map warps frequency: w_d = (2/dt) atan(w_c / c).
    c = prewarp_constant(DT, f0)
    f_c = 40.0
    f_d = (2 / DT) * math.atan(2 * math.pi * f_c / c) / (2 * math.pi)
    assert (
        abs(
            frequency_response(Ad, Bd, Cd, Dd, [f_d], DT)[0, 0, 0]
            / frequency_response(A, B, C, D, [f_c])[0, 0, 0]
            - 1
        )
        < 1e-9
    )
    back = inverse_tustin(Ad, Bd, Cd, Dd, DT, f0)
    f = np.array([0.5, 7.0, 30.0, 90.0])
    assert np.allclose(frequency_response(*back, f), frequency_response(A, B, C, D, f), rtol=1e-9)


def test_zoh_matches_scipy_and_refuses_a_foreign_period():
    plant = modal_plant()
    sampled = zoh(plant, DT)
    Ad, Bd, *_ = cont2discrete((plant.A, plant.B, plant.C, plant.D), DT, method="zoh")
    assert np.allclose(sampled.A, Ad, atol=1e-12) and np.allclose(sampled.B, Bd, atol=1e-15)
    assert zoh(sampled, DT) is sampled
    with pytest.raises(LinearSystemError, match="dt = 0.005"):
        zoh(sampled, 0.001)


def test_close_loop_matches_python_control_feedback():
    plant = modal_plant()
    sampled = zoh(plant, DT)
    K = (np.array([[0.5]]), np.array([[1.0]]), np.array([[-2e3]]), np.array([[-3e3]]))
    loop = close_loop(sampled, K)
    G = control.ss(sampled.A, sampled.B[:, [0, 1]], sampled.C, sampled.D, DT)
    Gd, Gv = G[0, 0], G[0, 1]
    Ks = control.ss(*K, DT)
    # Positive feedback v = K y: speaker -> tip is Gd / (1 - Gv K).
    expected = Gd * control.feedback(1, Gv * Ks, sign=+1)
    f = np.array([1.0, 6.9, 7.0, 7.1, 47.0, 90.0])
    ours = loop.frequency_response(f)[0, 0]
    theirs = np.array([complex(expected(np.exp(2j * math.pi * fk * DT))) for fk in f])
    assert np.allclose(ours, theirs, rtol=1e-8)


def test_modal_truncation_keeps_slow_poles_and_static_gain():
    plant = modal_plant()
    A, B, C, D = modal_truncation(plant.A, plant.B, plant.C, plant.D, max_frequency_hz=100.0)
    assert A.shape == (4, 4)
    kept = np.sort(np.abs(np.linalg.eigvals(A)) / (2 * math.pi))
    assert np.allclose(kept, [7, 7, 47, 47], rtol=1e-9)
    reduced = PlantModel(A, B, C, D)
    # Static gain exact; at 7 Hz the dropped 130 Hz mode is quasi-static (error ~ (7/130)^2 of it).
    assert np.allclose(reduced.frequency_response([0.0]), plant.frequency_response([0.0]), rtol=1e-9)
    ratio = reduced.frequency_response([7.0])[0, :, 0] / plant.frequency_response([7.0])[0, :, 0]
    assert np.all(np.abs(ratio - 1) < 1e-3)
