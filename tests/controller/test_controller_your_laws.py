"""Users' controllers in the bank, in-process: linear laws from files under any name (YAML, .npz,
.mat; continuous or discrete), a bank of them from ``controller_files``, Python plug-ins found by
entry point, and the watchdog that stops a plug-in that raises, returns NaN or is too slow.

Every voltage is compared with an independent computation: the file read by numpy or scipy
directly, discretized by python-control, simulated by ``scipy.signal.dlsim``.
"""

from __future__ import annotations

import math
import sys

import control as ct
import numpy as np
import pytest
import scipy.io
import scipy.signal
from your_laws import FAILS_AT_STEP, SLEEP_S, install_faulty_plugins, lqg_design

from acld_controller.bank import Change, ControllerBank
from acld_controller.controller_file import ControllerFile, read_controller, save, write_controller
from acld_controller.errors import ControllerFileError
from acld_controller.law import Controller
from acld_controller.params import ParameterTable, controller_parameters
from acld_core.contract import CONTROLLER_OFF
from acld_law_example.ppf import PositivePositionFeedback

DT = 0.005
DT_NS = 5_000_000
PREWARP_HZ = 6.6


@pytest.fixture(scope="module")
def template(design_cache):
    return ControllerBank.for_beam("acld", "paper", 20.0, "hinf", 200.0, DT, cache_dir=design_cache)


@pytest.fixture
def bank(template):
    return ControllerBank(template.plant, template.builtin, "hinf", 200.0, DT, template.builtin_sources)


@pytest.fixture(scope="module")
def lqg():
    return lqg_design()


@pytest.fixture
def faulty(tmp_path, monkeypatch):
    """The misbehaving plug-ins, installed for this test only."""
    root = install_faulty_plugins(tmp_path / "plugins")
    monkeypatch.syspath_prepend(str(root))
    yield root
    sys.modules.pop("faulty_laws", None)


def tip(k: int) -> float:
    """A tip reading, m: the first mode plus some of the second, a few micrometres (the LQG
    answers well inside the 200 V limit, so no sample saturates)."""
    t = k * DT
    return 5e-6 * math.sin(2 * math.pi * 6.6 * t) + 1e-6 * math.sin(2 * math.pi * 30 * t)


def answers(bank: ControllerBank, ks, posts=None) -> list[float]:
    out = []
    for k in ks:
        if posts and k in posts:
            bank.post(posts[k])
        out.append(bank.answer(tip(k), k * DT_NS).voltage_v)
    return out


def current(bank: ControllerBank) -> dict[str, object]:
    kp, kd = bank.pd_gains
    return {"kp": kp, "kd": kd, "input_impulse_m": 0.0, "input_impulse_at_s": -1.0, "controller": "hinf"}


def dlsim(A, B, C, D, dt, ks) -> np.ndarray:
    """The law's voltages for the tip readings of samples ``ks``, from rest (scipy)."""
    _, v, _ = scipy.signal.dlsim((A, B, C, D, dt), np.array([tip(k) for k in ks]))
    return v[:, 0]


def test_an_lqg_saved_to_npz_and_mat_runs_as_an_independent_simulation_of_the_file(bank, lqg, tmp_path):
    """A continuous LQG saved with ``save`` to .npz (Tustin prewarped at the mode) and the same
    LQG sampled by python-control and exported as MATLAB does (A, B, C, D, Ts; no name): both
    load through ``controller_files`` under their names, and each one's answers from the first
    sample equal dlsim of the file read by numpy / scipy.io and discretized by python-control."""
    npz = save(lqg, tmp_path / "lqg.npz", prewarp_hz=PREWARP_HZ)
    sampled = ct.sample_system(lqg, DT, method="zoh")
    mat = tmp_path / "matlab_lqg.mat"
    scipy.io.savemat(mat, {"A": sampled.A, "B": sampled.B, "C": sampled.C, "D": sampled.D, "Ts": DT})
    ks = range(1, 801)
    # The independent simulations: the files read without the testbed's reader.
    stored = np.load(npz)
    assert float(stored["Ts"]) == 0.0 and str(stored["method"]) == "tustin"
    continuous = ct.ss(stored["A"], stored["B"], stored["C"], stored["D"])
    by_control = ct.sample_system(
        continuous, DT, method="tustin", prewarp_frequency=2 * math.pi * float(stored["prewarp_hz"])
    )
    expected_npz = dlsim(by_control.A, by_control.B, by_control.C, by_control.D, DT, ks)
    m = scipy.io.loadmat(mat)
    expected_mat = dlsim(m["A"], m["B"], m["C"], m["D"], float(m["Ts"][0, 0]), ks)
    assert 1.0 < np.max(np.abs(expected_npz)) < 200.0  # the law acts, unsaturated
    for law, expected in (("lqg", expected_npz), ("matlab_lqg", expected_mat)):
        fresh = ControllerBank(bank.plant, bank.builtin, "hinf", 200.0, DT, bank.builtin_sources)
        change = fresh.change_for({"controller_files": [str(tmp_path)], "controller": law}, current(fresh))
        assert isinstance(change, Change), change
        assert sorted(name for name, _, _ in change.laws) == ["lqg", "matlab_lqg"]
        fresh.post(change)
        got = answers(fresh, ks)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
        assert fresh.controller.active == law and fresh.sources[law].startswith(f"file {tmp_path}")
    # The YAML format holds the same law: read back, it is the .npz's to the last bit.
    yaml_law = read_controller(save(lqg, tmp_path / "lqg-copy.yaml", law="lqg", prewarp_hz=PREWARP_HZ))
    npz_law = read_controller(npz)
    for name in "ABCD":
        assert np.array_equal(getattr(yaml_law, name), getattr(npz_law, name))


def test_a_continuous_law_is_discretized_by_the_method_its_file_states(lqg, tmp_path):
    """Tustin prewarped at f: the discrete response at f is the continuous one there; plain
    Tustin and ZOH are python-control's maps of the same law (same transfer function)."""
    w = 2 * math.pi * PREWARP_HZ
    law = read_controller(save(lqg, tmp_path / "t.mat", prewarp_hz=PREWARP_HZ)).discrete(DT)
    assert law.meta["discretized"] == {
        "method": "tustin",
        "prewarp_hz": PREWARP_HZ,
        "dt": DT,
        "from": "continuous",
    }
    discrete = ct.ss(*law.matrices, DT)
    assert abs(discrete(np.exp(1j * w * DT)) - lqg(1j * w)) < 1e-9 * abs(lqg(1j * w))
    frequencies = 2 * math.pi * np.array([0.5, 6.6, 20.0, 60.0])
    for method, options, reference in (
        ("tustin", {}, ct.sample_system(lqg, DT, method="bilinear")),
        ("zoh", {}, ct.sample_system(lqg, DT, method="zoh")),
    ):
        loaded = read_controller(save(lqg, tmp_path / f"{method}.yaml", method=method, **options)).discrete(
            DT
        )
        assert loaded.meta["discretized"]["method"] == method and loaded.dt == DT
        ours = ct.ss(*loaded.matrices, DT)
        for omega in frequencies:
            z = np.exp(1j * omega * DT)
            assert abs(ours(z) - reference(z)) < 1e-9 * abs(reference(z)), (method, omega)
    # A prewarp frequency beyond Nyquist cannot be met: one line.
    with pytest.raises(ControllerFileError, match=r"prewarp_hz must be in \(0, 100.0\) Hz"):
        read_controller(save(lqg, tmp_path / "far.yaml", prewarp_hz=150.0)).discrete(DT)


def test_bad_files_get_one_clear_line_each(bank, lqg, tmp_path):
    """A bad shape, a discrete law at another period, an unstable loop: each is one line naming
    the file and the cause; allow_unstable accepts the last with a warning."""
    two_inputs = tmp_path / "mimo.npz"
    np.savez(two_inputs, A=np.eye(2) * 0.5, B=np.ones((2, 2)), C=np.ones((1, 2)), D=np.zeros((1, 2)), Ts=DT)
    slow = tmp_path / "slow.mat"
    sampled = ct.sample_system(lqg, 0.01, method="zoh")
    scipy.io.savemat(slow, {"A": sampled.A, "B": sampled.B, "C": sampled.C, "D": sampled.D, "Ts": 0.01})
    # The LQG with its sign reversed: positive feedback on the first mode.
    pumping = ct.ss(lqg.A, lqg.B, -lqg.C, lqg.D)
    unstable = save(pumping, tmp_path / "pump.yaml", prewarp_hz=PREWARP_HZ)
    reasons = {
        two_inputs: "B must have shape (2, 1) (one input: tip displacement), got (2, 2)",
        slow: "dt = 0.01 s, the node runs at 0.005 s (a discrete law runs at its own period only",
        unstable: "does not stabilize the design model of the beam",
    }
    for path, fragment in reasons.items():
        reason = bank.change_for({"controller_files": [str(path)]}, current(bank))
        assert isinstance(reason, str) and "\n" not in reason, reason
        assert reason.startswith("controller_files refused: ") and str(path) in reason and fragment in reason
    assert bank.refused_files == 3 and bank.pending == 0
    allowed = save(
        pumping, tmp_path / "pump-allowed.npz", law="pump", prewarp_hz=PREWARP_HZ, allow_unstable=True
    )
    change = bank.change_for({"controller_files": [str(allowed)]}, current(bank))
    assert isinstance(change, Change) and change.bank_files == ("pump",)
    ((name, warning),) = change.warnings
    assert name == "pump" and "does not stabilize" in warning and "allow_unstable" in warning
    bank.post(change)
    assert bank.warnings == {"pump": warning}
    # A law that is itself unstable cannot run in hot standby: refused even with allow_unstable.
    grows = ControllerFile("grows", [[1.01]], [[1.0]], [[1.0]], [[0.0]], DT, allow_unstable=True)
    reason = bank.change_for(
        {"controller_file": str(write_controller(tmp_path / "g.yaml", grows))}, current(bank)
    )
    assert "is itself unstable" in reason


def test_the_bank_follows_controller_files_and_refuses_to_unload_the_active_law(bank, lqg, tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    save(lqg, one / "lqg.npz", prewarp_hz=PREWARP_HZ)
    save(lqg, two / "lqg2.yaml", prewarp_hz=PREWARP_HZ)
    bank.post(bank.change_for({"controller_files": [str(one)], "controller": "lqg"}, current(bank)))
    assert bank.choices()[0] == ("hinf", "pd", "lqg", CONTROLLER_OFF)
    reason = bank.change_for({"controller_files": [str(two)]}, {**current(bank), "controller": "lqg"})
    assert (
        reason
        == "controller_files refused: it no longer holds lqg, the active law; swap to another law first"
    )
    change = bank.change_for({"controller_files": [str(two)], "controller": "hinf"}, current(bank))
    assert change.remove == ("lqg",)
    bank.post(change)
    answers(bank, range(1, 3))
    assert set(bank.controller.laws) == {"hinf", "pd", "lqg2"} and bank.controller.active == "hinf"
    # Two files of one name are refused together.
    save(lqg, one / "lqg.mat", law="lqg2")
    reason = bank.change_for({"controller_files": [str(one), str(two)]}, current(bank))
    assert reason.startswith("controller_files refused: law lqg2 is in both")


def test_a_plug_in_found_by_entry_point_swaps_in_and_out_bumplessly(bank):
    """The example law, found by its entry-point name: swapped in while hinf runs, its answers
    are its own plus the decaying offset of the last voltage, within the bumpless bound; swapped
    back out to hinf (in hot standby all along), the same."""
    ks = range(1, 601)
    assert "ppf" in bank.choices()[1]
    change = bank.change_for({"controller": "ppf"}, current(bank))
    assert isinstance(change, Change) and [name for name, _, _ in change.plugins] == ["ppf"]
    volts = answers(bank, range(1, 200))
    before = bank.controller.last_voltage
    bank.post(change)
    volts += answers(bank, range(200, 400))
    assert bank.sources["ppf"] == "plug-in acld_law_example.ppf:PositivePositionFeedback"
    own = PositivePositionFeedback(DT)
    ppf_alone = [own.step(tip(k)) for k in range(200, 400)]
    a = bank.controller.decay
    for i, k in enumerate(range(200, 400)):
        assert volts[k - 1] == pytest.approx(ppf_alone[i] + a ** (i + 1) * before, rel=1e-9, abs=1e-12)
    assert abs(volts[199] - volts[198]) <= bank.controller.bumpless_bound(ppf_alone[0], before) + 1e-12
    # Out again: hinf has run in hot standby; the step is within the bound.
    mismatch_before = bank.controller.last_voltage
    volts += answers(bank, range(400, 601), posts={400: Change(active="hinf")})
    hinf = Controller({"hinf": bank.builtin["hinf"].matrices}, "hinf", 200.0, dt=DT)
    hinf_alone = [hinf.step(tip(k), k).voltage_v for k in ks]
    mismatch = bank.applied.last_mismatch_v
    assert mismatch == pytest.approx(mismatch_before - hinf_alone[398], abs=1e-12)
    step = abs(volts[399] - volts[398])
    assert step <= bank.controller.bumpless_bound(hinf_alone[399] - hinf_alone[398], mismatch) + 1e-12
    assert bank.controller.switches == 2


@pytest.mark.parametrize(
    ("law", "reason"),
    [
        ("raising", "step raised ZeroDivisionError: the law divided by zero"),
        ("nan", "step returned nan"),
        ("sleeping", "longer than the period 0.005 s"),
    ],
)
def test_a_failing_plug_in_is_stopped_and_the_loop_runs_on_at_zero_volts(bank, faulty, law, reason):
    """Active from sample 1, the plug-in answers -1e5 y until its step 20; then the watchdog
    stops it: that sample and every later one is answered with 0 V (off), the reason is kept,
    the standby laws go on, and selecting the law again loads a fresh instance."""
    bank.post(bank.change_for({"controller": law}, current(bank)))
    volts = answers(bank, range(1, 61))
    expected = [-1e5 * tip(k) for k in range(1, FAILS_AT_STEP + 1)]
    assert volts[:FAILS_AT_STEP] == pytest.approx(expected, rel=1e-12)
    assert volts[FAILS_AT_STEP:] == [0.0] * (60 - FAILS_AT_STEP)
    c = bank.controller
    assert c.active == CONTROLLER_OFF and c.watchdog_stops == 1 and law not in c.laws
    assert reason in c.stopped[law] and c.last_fault.startswith(f"law {law} stopped by the watchdog: ")
    assert c.last_fault.endswith("; running off (0 V)")
    assert set(c.laws) == {"hinf", "pd"} and c.samples == 60
    # The other laws kept running: hinf's state is that of hinf alone over the 60 samples.
    hinf = Controller({"hinf": bank.builtin["hinf"].matrices}, "hinf", 200.0, dt=DT)
    for k in range(1, 61):
        hinf.step(tip(k), k)
    np.testing.assert_allclose(c.laws["hinf"].x, hinf.laws["hinf"].x, rtol=1e-12, atol=1e-300)
    again = bank.change_for({"controller": law}, {**current(bank), "controller": "hinf"})
    assert isinstance(again, Change) and again.plugins[0][1].steps == 0
    if law == "sleeping":
        assert SLEEP_S > 5 * DT


def test_a_standby_plug_in_that_fails_is_stopped_without_touching_the_active_law(bank, faulty):
    bank.post(bank.change_for({"controller": "raising"}, current(bank)))
    bank.post(Change(active="hinf"))  # raising is loaded, and stays in hot standby
    volts = answers(bank, range(1, 41))
    hinf = Controller({"hinf": bank.builtin["hinf"].matrices}, "hinf", 200.0, dt=DT)
    assert volts == pytest.approx([hinf.step(tip(k), k).voltage_v for k in range(1, 41)], rel=1e-12)
    assert bank.controller.active == "hinf" and "raising" in bank.controller.stopped


def test_plug_ins_that_cannot_run_are_refused_with_the_reason(bank, faulty, monkeypatch):
    table = ParameterTable(controller_parameters("hinf", *bank.pd_gains))
    assert table.refusal({"controller": "anything"}) is None  # the bank knows the names
    reason = bank.change_for({"controller": "nonesuch"}, current(bank))
    assert reason.startswith("controller must be one of hinf, pd, off or an installed plug-in law (")
    assert "counting" in reason and "ppf" in reason and reason.endswith("got 'nonesuch'")
    monkeypatch.setattr(PositivePositionFeedback, "__init__", lambda self, dt: setattr(self, "dt", 0.01))
    assert bank.change_for({"controller": "ppf"}, current(bank)) == (
        "controller refused: plug-in law ppf runs at dt = 0.01 s, the node at 0.005 s"
    )


class _Drifting:
    """A plug-in whose state turns NaN at its 5th step while its voltage stays finite."""

    dt = DT

    def __init__(self):
        self.x = 0.0

    def reset(self):
        self.x = 0.0

    def step(self, y):
        self.x = math.nan if self.x >= 4 else self.x + 1
        return 0.0 if math.isnan(self.x) else y

    def state(self):
        return [self.x]


def test_the_watchdog_reads_the_state_and_the_clock_it_is_given():
    """A non-finite state() stops the law before its voltage goes wrong; the time limit is
    judged on the clock the runtime is given (here a clock that advances 6 ms per call)."""
    controller = Controller({}, CONTROLLER_OFF, 200.0, dt=DT)
    controller.set_plugin("drifting", _Drifting())
    controller.switch("drifting")
    volts = [controller.step(1e-3, k).voltage_v for k in range(1, 8)]
    assert volts[:4] == [1e-3] * 4 and volts[4:] == [0.0, 0.0, 0.0]
    assert controller.stopped == {"drifting": "state() is not a sequence of finite numbers"}
    ticks = iter(np.arange(0.0, 1.0, 0.006))
    controller.set_plugin("slow", PositivePositionFeedback(DT), clock=lambda: float(next(ticks)))
    controller.switch("slow")
    assert controller.step(1e-3, 8).voltage_v == 0.0 and controller.active == CONTROLLER_OFF
    assert controller.stopped["slow"] == "step took 0.006 s, longer than the period 0.005 s"


def test_the_node_may_start_on_a_law_of_its_files_or_a_plug_in(template, lqg, tmp_path):
    """start_with: the start-up parameters go through the same checks as a live set."""
    save(lqg, tmp_path / "lqg.npz", prewarp_hz=PREWARP_HZ)
    kp, kd = template.pd_gains
    for files, law in (([str(tmp_path / "lqg.npz")], "lqg"), ((), "ppf")):
        bank = ControllerBank(
            template.plant, template.builtin, CONTROLLER_OFF, 200.0, DT, template.builtin_sources
        )
        bank.start_with(kp, kd, "", files, law)
        assert bank.controller.active == law and bank.pending == 0 and law in bank.loaded
    bank = ControllerBank(
        template.plant, template.builtin, CONTROLLER_OFF, 200.0, DT, template.builtin_sources
    )
    with pytest.raises(
        ValueError, match="controller must be one of hinf, pd, off or an installed plug-in law"
    ):
        bank.start_with(kp, kd, "", (), "lqr")
