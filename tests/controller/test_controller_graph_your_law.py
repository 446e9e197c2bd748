"""A user's LQG in the real lockstep graph: the bag's voltages are an independent simulation of
its file against the recorded tip, sample for sample.

A python-control LQG of the built-in beam is saved continuous to ``lqg.npz`` (Tustin prewarped
at the first mode) and sampled by python-control to a MATLAB-style ``matlab_lqg.mat`` (A, B, C,
D, Ts). The graph's controller loads both (``controller_files``, a directory) and runs one of
them from the first sample. Offline, the file is read by numpy / scipy.io, discretized by
python-control and run through ``scipy.signal.dlsim`` against the recorded tip. (The live swap
between loaded laws and its bumpless offset are tested in-process and against the node,
test_controller_your_laws.py and test_controller_node_your_laws.py.)
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
import scipy.io
import scipy.signal
from your_laws import lqg_design

from acld_bringup import graph_plan, graph_session
from acld_bringup.metrics import load_session
from acld_controller.controller_file import save
from acld_core.contract import CONTROL_VOLTAGE, CONTROLLER_NODE, TIP_DISPLACEMENT, VOLTAGE_LIMIT_V

pytestmark = pytest.mark.ros

DT = 0.005
DURATION_S = 3.0


def dlsim(A, B, C, D, y) -> np.ndarray:
    _, v, _ = scipy.signal.dlsim((A, B, C, D, DT), y)
    return v[:, 0]


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    """The directory of the two files, and each law's independent realization (A, B, C, D)."""
    lqg = lqg_design()
    directory = tmp_path_factory.mktemp("laws")
    npz = save(lqg, directory / "lqg.npz", prewarp_hz=6.6)
    sampled = ct.sample_system(lqg, DT, method="zoh")
    mat = directory / "matlab_lqg.mat"
    scipy.io.savemat(mat, {"A": sampled.A, "B": sampled.B, "C": sampled.C, "D": sampled.D, "Ts": DT})
    # The files, read without the testbed's reader.
    stored = np.load(npz)
    continuous = ct.ss(stored["A"], stored["B"], stored["C"], stored["D"])
    tustin = ct.sample_system(
        continuous, DT, method="tustin", prewarp_frequency=2 * math.pi * float(stored["prewarp_hz"])
    )
    m = scipy.io.loadmat(mat)
    assert float(m["Ts"][0, 0]) == DT
    realizations = {
        "lqg": (tustin.A, tustin.B, tustin.C, tustin.D),
        "matlab_lqg": (m["A"], m["B"], m["C"], m["D"]),
    }
    return directory, realizations


@pytest.mark.parametrize("law", ["lqg", "matlab_lqg"])
def test_a_users_lqg_in_a_lockstep_graph_answers_as_dlsim_of_its_file(
    tmp_path, design_cache, monkeypatch, laws, law
):
    directory, realizations = laws
    monkeypatch.setenv("ACLD_CACHE_DIR", str(design_cache))
    options = graph_plan.SessionOptions(
        bag=tmp_path / "session",
        law="hinf",
        signal="white",
        duration_s=DURATION_S,
        clock="lockstep",
        # The graph's --controller takes the built-in names; the node takes any loaded law.
        overrides={CONTROLLER_NODE: {"controller_files": [str(directory)], "controller": law}},
    )
    outcome = graph_session.run_session(
        options, graph_plan.read_params_file(graph_plan.default_params_file())
    )
    assert outcome.reason == "finished", outcome
    signals = load_session(tmp_path / "session")
    # Lockstep: every sample recorded with its answer, from the first.
    assert signals.seen(TIP_DISPLACEMENT.name).all() and signals.seen(CONTROL_VOLTAGE.name).all()
    assert signals.time_ns[0] == DT * 1e9  # the first sample of the session
    # The session's samples; after them the graph's stop sequence turns the controller off.
    session = (signals.time_ns - signals.time_ns[0]) * 1e-9 < DURATION_S - DT
    y = signals[TIP_DISPLACEMENT.name][session]
    v = signals[CONTROL_VOLTAGE.name][session]
    assert len(y) > 0.9 * DURATION_S / DT and np.all(np.isfinite(v))
    assert 1.0 < np.max(np.abs(v)) < VOLTAGE_LIMIT_V  # the law acts, never saturated
    expected = dlsim(*realizations[law], y)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
