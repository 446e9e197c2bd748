"""A user's LQG in the real lockstep graph: the bag's voltages are an independent simulation of
its files against the recorded tip, sample for sample.

A python-control LQG of the built-in beam is saved continuous to ``lqg.npz`` (Tustin prewarped
at the first mode) and sampled by python-control to a MATLAB-style ``matlab_lqg.mat`` (A, B, C,
D, Ts). The graph's controller loads both (``controller_files``), runs ``lqg`` from the first
sample and is switched to ``matlab_lqg`` half-way through. Offline, each file is read by numpy /
scipy.io, discretized by python-control and run through ``scipy.signal.dlsim`` against the
recorded tip: before the switch the voltages are the .npz law's, after it the .mat law's plus
the bumpless offset ``a^(i+1) delta`` of :mod:`acld_controller.law`.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
import scipy.io
import scipy.signal
from your_laws import lqg_design

from acld_bringup import graph
from acld_bringup.metrics import load_session
from acld_controller.controller_file import save
from acld_core.contract import CONTROL_VOLTAGE, CONTROLLER_NODE, TIP_DISPLACEMENT, VOLTAGE_LIMIT_V

pytestmark = pytest.mark.ros

DT = 0.005
SWITCH_S = 2.0
DURATION_S = 4.0


def dlsim(A, B, C, D, y) -> np.ndarray:
    _, v, _ = scipy.signal.dlsim((A, B, C, D, DT), y)
    return v[:, 0]


def test_a_users_lqg_in_a_lockstep_graph_answers_as_dlsim_of_its_files(tmp_path, design_cache, monkeypatch):
    lqg = lqg_design()
    laws = tmp_path / "laws"
    npz = save(lqg, laws / "lqg.npz", prewarp_hz=6.6)
    sampled = ct.sample_system(lqg, DT, method="zoh")
    mat = laws / "matlab_lqg.mat"
    scipy.io.savemat(mat, {"A": sampled.A, "B": sampled.B, "C": sampled.C, "D": sampled.D, "Ts": DT})
    monkeypatch.setenv("ACLD_CACHE_DIR", str(design_cache))
    options = graph.SessionOptions(
        bag=tmp_path / "session",
        law="hinf",
        signal="white",
        duration_s=DURATION_S,
        clock="lockstep",
        # The graph's --controller takes the built-in names; the node takes any loaded law.
        overrides={CONTROLLER_NODE: {"controller_files": [str(laws)], "controller": "lqg"}},
        changes=((SWITCH_S, CONTROLLER_NODE, "controller", "matlab_lqg"),),
    )
    base = graph.read_params_file(graph.default_params_file())
    outcome = graph.run_session(options, base)
    assert outcome.reason == "finished", outcome
    signals = load_session(tmp_path / "session")
    # The session's samples; after them the graph's stop sequence turns the controller off.
    session = (signals.time_ns - signals.time_ns[0]) * 1e-9 < DURATION_S - DT
    y = signals[TIP_DISPLACEMENT.name][session]
    v = signals[CONTROL_VOLTAGE.name][session]
    # Lockstep: every sample recorded with its answer, from the first.
    assert signals.seen(TIP_DISPLACEMENT.name).all() and signals.seen(CONTROL_VOLTAGE.name).all()
    assert signals.time_ns[0] == DT * 1e9  # the first sample of the session
    assert len(y) > 0.9 * DURATION_S / DT and np.all(np.isfinite(v))
    assert 1.0 < np.max(np.abs(v)) < VOLTAGE_LIMIT_V  # the law acts, never saturated
    # The files, read without the testbed's reader.
    stored = np.load(npz)
    continuous = ct.ss(stored["A"], stored["B"], stored["C"], stored["D"])
    tustin = ct.sample_system(
        continuous, DT, method="tustin", prewarp_frequency=2 * math.pi * float(stored["prewarp_hz"])
    )
    m = scipy.io.loadmat(mat)
    v_npz = dlsim(tustin.A, tustin.B, tustin.C, tustin.D, y)
    v_mat = dlsim(m["A"], m["B"], m["C"], m["D"], y)
    tolerance = 1e-9 * np.max(np.abs(v_npz))
    # The switch lands on the first sample the .npz law no longer answers.
    off = np.flatnonzero(np.abs(v - v_npz) > tolerance)
    assert off.size, "the switch to matlab_lqg never came"
    k = int(off[0])
    assert abs(k * DT - SWITCH_S) < 1.0
    np.testing.assert_allclose(v[:k], v_npz[:k], rtol=0, atol=tolerance)
    # After it: the .mat law (in hot standby since the first sample) plus the decaying offset.
    a = math.exp(-DT / 0.05)
    delta = v[k - 1] - v_mat[k - 1]
    assert abs(delta) > 0  # the two discretizations differ a little: the offset is exercised
    expected = v_mat[k:] + delta * a ** np.arange(1, len(v) - k + 1)
    np.testing.assert_allclose(v[k:], expected, rtol=0, atol=tolerance)
