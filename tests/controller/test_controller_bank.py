"""The controller bank and the parameter table, in-process: the answer to each sample, swaps at
a sample boundary with the bumpless bound, PD gains and controller files, refusals with reasons.

The bank holds the node's default designs (acld, paper stack, 20 C) from the session's design
cache. Its answers are compared with the runtime core (:class:`acld_controller.law.Controller`)
driven by hand, so every voltage is checked to rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from acld_controller.bank import TIP_READING_LIMIT_M, Change, ControllerBank
from acld_controller.controller_file import ControllerFile, write_controller
from acld_controller.law import Controller
from acld_controller.params import ParameterTable, controller_parameters
from acld_core.contract import CONTROLLER_OFF

DT = 0.005
DT_NS = 5_000_000


@pytest.fixture(scope="module")
def template(design_cache):
    return ControllerBank.for_beam("acld", "paper", 20.0, "hinf", 200.0, DT, cache_dir=design_cache)


def fresh(template: ControllerBank) -> ControllerBank:
    """A new bank with the template's designs, nothing answered yet."""
    return ControllerBank(template.plant, template.builtin, "hinf", 200.0, DT, template.builtin_sources)


@pytest.fixture
def bank(template):
    return fresh(template)


def tip(k: int) -> float:
    """A tip reading, m: the first mode plus some of the second, a few tenths of a millimetre."""
    t = k * DT
    return 2e-4 * math.sin(2 * math.pi * 6.6 * t) + 5e-5 * math.sin(2 * math.pi * 30 * t)


def shadow(bank: ControllerBank, law: str) -> Controller:
    """A controller running ``law`` alone from the start (its own output, v_in)."""
    return Controller({n: d.matrices for n, d in bank.builtin.items()}, law, 200.0, dt=DT)


def alone(bank: ControllerBank, law: str, ks) -> list[float]:
    """The voltages of ``law`` running alone from the start over samples ``ks``."""
    replica = shadow(bank, law)
    return [replica.step(tip(k), k).voltage_v for k in ks]


def run(bank: ControllerBank, ks, posts=None) -> list[float]:
    """The bank's answers to samples ``ks``; ``posts[k]`` is posted just before sample k."""
    out = []
    for k in ks:
        if posts and k in posts:
            bank.post(posts[k])
        result = bank.answer(tip(k), k * DT_NS)
        out.append(result.voltage_v)
    return out


def step_and_bound(bank, volts, law_in, k_switch, mismatch):
    """The voltage step at the switch before sample ``k_switch`` and its documented bound."""
    ins = alone(bank, law_in, range(1, k_switch + 1)) if law_in != "off" else None
    incoming_step = 0.0 if ins is None else ins[-1] - ins[-2]
    step = abs(volts[k_switch - 1] - volts[k_switch - 2])
    return step, bank.controller.bumpless_bound(incoming_step, mismatch)


def test_answers_are_the_runtime_law_sample_for_sample(bank):
    replica = shadow(bank, "hinf")
    got = run(bank, range(1, 201))
    expected = [replica.step(tip(k), k).voltage_v for k in range(1, 201)]
    assert got == expected
    assert max(abs(v) for v in got) > 1.0  # the law does something at these readings


def test_a_swap_posted_between_samples_takes_effect_at_the_next_one_and_is_bumpless(bank):
    volts = run(bank, range(1, 301), posts={120: Change(active="pd")})
    replica = shadow(bank, "hinf")
    expected = [replica.step(tip(k), k).voltage_v for k in range(1, 120)]
    mismatch = replica.switch("pd")
    expected += [replica.step(tip(k), k).voltage_v for k in range(120, 301)]
    assert volts == expected  # hinf answers 1..119, pd (plus the decaying offset) from 120 on
    assert abs(mismatch) > 0.5  # the laws disagree: the bound is exercised
    assert bank.applied.last_mismatch_v == mismatch
    step, bound = step_and_bound(bank, volts, "pd", 120, mismatch)
    assert step <= bound + 1e-12
    # The offset decays geometrically: a^(i+1) after i samples of pd.
    pd_alone = alone(bank, "pd", range(1, 301))
    a = bank.controller.decay
    for i, k in enumerate(range(120, 301)):
        assert volts[k - 1] == pytest.approx(pd_alone[k - 1] + a ** (i + 1) * mismatch, rel=1e-9, abs=1e-9)


def test_the_schedule_hinf_pd_off_hinf_keeps_the_bumpless_bound_at_every_switch(bank):
    posts = {100: Change(active="pd"), 200: Change(active=CONTROLLER_OFF), 300: Change(active="hinf")}
    mismatches = {}
    volts = []
    for k in range(1, 401):
        if k in posts:
            bank.post(posts[k])
        volts.append(bank.answer(tip(k), k * DT_NS).voltage_v)
        if k in posts:
            mismatches[k] = bank.applied.last_mismatch_v
    assert bank.controller.switches == 3
    for k, law in ((100, "pd"), (200, CONTROLLER_OFF), (300, "hinf")):
        step, bound = step_and_bound(bank, volts, law, k, mismatches[k])
        assert step <= bound + 1e-12, (k, step, bound)
    assert abs(volts[298]) < 1e-3 * max(abs(v) for v in volts[:99])  # off: the offset decayed


def test_new_pd_gains_replace_the_running_pd_bumplessly(bank):
    kp, kd = bank.pd_gains
    change = bank.change_for({"kp": 0.5 * kp}, {"kp": kp, "kd": kd})
    assert isinstance(change, Change)
    ((name, matrices, source),) = change.laws
    assert (name, source) == ("pd", "parameters")
    bank.post(Change(active="pd"))
    volts = run(bank, range(1, 151))
    before = bank.controller.last_voltage
    bank.post(change)
    volts += run(bank, range(151, 301))
    assert bank.sources["pd"] == "parameters"
    # The new PD starts from rest; the last voltage is carried over as the decaying offset.
    replica = Controller({"pd": matrices}, "pd", 200.0, dt=DT)
    a = bank.controller.decay
    for i, k in enumerate(range(151, 301)):
        expected = replica.step(tip(k), k).voltage_v + a ** (i + 1) * before
        assert volts[k - 1] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    step = abs(volts[150] - volts[149])
    assert step <= bank.controller.bumpless_bound(replica_step(matrices, 151), before) + 1e-12


def replica_step(matrices, k):
    """A law started from rest at sample k: its own first step v_in[k] - v_in[k-1] (v_in[k-1] = 0)."""
    return Controller({"pd": matrices}, "pd", 200.0, dt=DT).step(tip(k), k).voltage_v


def test_refusals_come_with_their_reason_and_change_nothing(bank, tmp_path):
    table = ParameterTable(controller_parameters("hinf", *bank.pd_gains))
    for updates, fragment in (
        ({"kd": 1e9}, "kd = 1000000000.0 is outside [-10000000, 10000000]"),
        ({"voltage_limit_v": -5.0}, "voltage_limit_v = -5.0 is outside [0.001, 2000]"),
        ({"voltage_limit_v": math.nan}, "voltage_limit_v must be finite"),
        ({"input_impulse_m": 1.0}, "input_impulse_m = 1.0 is outside [-0.01, 0.01]"),
        ({"kp": "fast"}, "kp must be a number, got str"),
        ({"treatment": "pcld"}, "treatment is read-only"),
    ):
        assert fragment in table.refusal(updates), updates
    assert table.refusal({"controller": "pd", "kp": 1.0, "use_sim_time": True}) is None
    # The design model's temperature has the beam's range (the material data's), checked at start.
    design_temperature = table.specs["design_temperature_c"]
    assert design_temperature.check(5.0) == "design_temperature_c = 5.0 is outside [10, 60]"
    assert design_temperature.check(60.0) is None
    kp, kd = bank.pd_gains
    current = table.values
    # A PD that destabilizes the beam (the gains' sign reversed pumps the first mode).
    reason = bank.change_for({"kp": -kp, "kd": -kd}, current)
    assert reason == (
        f"PD with kp = {-kp:g} V/m, kd = {-kd:g} V s/m does not stabilize the design model of the beam"
    )
    # An unknown law: the bank knows the names (the laws loaded, the plug-ins installed).
    reason = bank.change_for({"controller": "lqr"}, current)
    assert reason.startswith(
        "controller must be one of hinf, pd, off or an installed plug-in law ("
    ) and reason.endswith("got 'lqr'")
    assert bank.change_for({"controller_file": str(tmp_path / "none.yaml")}, current).startswith(
        "controller_file refused: "
    )
    hinf = bank.builtin["hinf"]
    slow = ControllerFile(law="hinf", A=hinf.A, B=hinf.B, C=hinf.C, D=hinf.D, dt=0.01)
    write_controller(tmp_path / "slow.yaml", slow)
    assert bank.change_for({"controller_file": str(tmp_path / "slow.yaml")}, current) == (
        "controller_file refused: controller file "
        f"{tmp_path / 'slow.yaml'}: dt = 0.01 s, the node runs at 0.005 s (a discrete law runs at its "
        "own period only; save it continuous, dt 0, to have it discretized)"
    )
    unstable = ControllerFile(law="pd", A=[[1.2]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=DT)
    write_controller(tmp_path / "unstable.yaml", unstable)
    reason = bank.change_for({"controller_file": str(tmp_path / "unstable.yaml")}, current)
    assert "is itself unstable" in reason
    assert bank.refused_files == 3 and bank.refused_changes == 5
    # Nothing was posted, nothing changed: the answers are still the built-in hinf's.
    assert bank.pending == 0
    replica = shadow(bank, "hinf")
    assert run(bank, range(1, 51)) == [replica.step(tip(k), k).voltage_v for k in range(1, 51)]


def test_a_controller_file_replaces_its_law_and_empty_restores_the_built_in_designs(bank, tmp_path):
    pd = bank.builtin["pd"]
    scaled = ControllerFile(law="pd", A=pd.A, B=pd.B, C=0.5 * pd.C, D=0.5 * pd.D, dt=DT)
    path = tmp_path / "pd-half.yaml"
    write_controller(path, scaled)
    current = {"kp": 0.0, "kd": 0.0}
    change = bank.change_for({"controller_file": str(path), "controller": "pd"}, current)
    bank.post(change)
    half = run(bank, range(1, 101))
    assert bank.sources["pd"] == f"file {path}"
    full = alone(bank, "pd", range(1, 101))
    # From rest at sample 1 with no voltage before it: the offset is zero, half the built-in PD.
    np.testing.assert_allclose(half, 0.5 * np.array(full), rtol=1e-9, atol=1e-12)
    bank.post(bank.change_for({"controller_file": ""}, current))
    run(bank, range(101, 102))
    assert bank.sources == bank.builtin_sources


def test_start_up_parameters_are_checked_like_live_ones(template):
    kp, kd = template.pd_gains
    bank = fresh(template)
    bank.start_with(kp, kd, "")
    assert bank.sources["pd"] == template.sources["pd"]
    bank.start_with(0.8 * kp, kd, "")
    assert bank.sources["pd"] == "parameters"
    with pytest.raises(ValueError, match="does not stabilize the design model"):
        fresh(template).start_with(-kp, -kd, "")
    with pytest.raises(ValueError, match="controller_file refused"):
        fresh(template).start_with(kp, kd, "/nonexistent/controller.yaml")
    with pytest.raises(ValueError, match="controller must be one of"):
        ControllerBank(template.plant, template.builtin, "lqr", 200.0)


def test_readings_out_of_range_and_old_samples_get_no_answer(bank):
    assert bank.answer(math.nan, DT_NS) is None
    assert bank.answer(2 * TIP_READING_LIMIT_M, DT_NS) is None
    assert bank.rejected_samples == 2
    assert bank.answer(1e-4, 5 * DT_NS) is not None
    assert bank.answer(1e-4, 4 * DT_NS) is None  # older than the last: out of order
    assert bank.controller.out_of_order == 1 and bank.controller.samples == 1


def test_the_test_impulse_is_the_laws_impulse_response_and_re_arms(bank):
    amplitude = 1e-4
    bank.post(Change(impulse=(amplitude, 0.1)))
    quiet = [bank.answer(0.0, k * DT_NS).voltage_v for k in range(1, 41)]
    bank.post(Change(impulse=(amplitude, 0.4)))
    quiet += [bank.answer(0.0, k * DT_NS).voltage_v for k in range(41, 121)]
    replica = shadow(bank, "hinf")
    # Session time of sample k is k dt (the first sample is at dt): impulses at samples 20 and 80.
    expected = [replica.step(amplitude if k in (20, 80) else 0.0, k).voltage_v for k in range(1, 121)]
    assert quiet[:19] == [0.0] * 19
    np.testing.assert_allclose(quiet, expected, rtol=1e-12, atol=1e-15)
    assert bank.impulse.applied == 2


def test_gains_checked_off_the_sample_path_swap_in_at_a_boundary_and_stay_bumpless(bank):
    """The node runs the check while it keeps answering samples (here: the runner answers
    samples 101 to 110 before the check's result comes back); the answers meanwhile are the
    running PD's, and the new PD comes in at the first sample after the post, bumplessly."""
    kp, kd = bank.pd_gains
    bank.post(Change(active="pd"))
    volts = run(bank, range(1, 101))
    answered_meanwhile = []

    def runner(function, *args):
        answered_meanwhile.extend(run(bank, range(101, 111)))
        return function(*args)

    change = bank.change_for({"kd": 0.6 * kd}, {"kp": kp, "kd": kd}, runner=runner)
    assert isinstance(change, Change) and bank.pending == 0
    volts += answered_meanwhile
    assert volts == alone(bank, "pd", range(1, 111))  # the running PD throughout the check
    before = bank.controller.last_voltage
    bank.post(change)
    volts += run(bank, range(111, 201))
    ((_, matrices, _),) = change.laws
    replica = Controller({"pd": matrices}, "pd", 200.0, dt=DT)
    a = bank.controller.decay
    for i, k in enumerate(range(111, 201)):
        expected = replica.step(tip(k), k).voltage_v + a ** (i + 1) * before
        assert volts[k - 1] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    step = abs(volts[110] - volts[109])
    assert step <= bank.controller.bumpless_bound(replica_step(matrices, 111), before) + 1e-12


class _MidSample:
    """Runs ``handler`` once, from inside the answer to sample ``k``: after the active law's
    output for that sample was read into the voltage and before the laws were advanced (the
    interleaving of a parameter set handled between reading sample k and answering it)."""

    def __init__(self, law, k: int, handler):
        self.law, self.k, self.handler, self.sample = law, k, handler, 0
        self._update = law.update
        law.update = self.update

    def update(self, y, output, applied):
        self.sample += 1
        if self.sample == self.k:
            self.handler()
        self._update(y, output, applied)


def _bound_at(volts, ins, mismatch, decay, k):
    """|v[k] - v[k-1]| and its bound for a switch before sample ``k`` (1-based)."""
    return abs(volts[k - 1] - volts[k - 2]), abs(ins[k - 1] - ins[k - 2]) + (1 - decay) * abs(mismatch)


def test_a_swap_handled_inside_the_answer_to_a_sample_breaks_the_bound_unless_posted(template):
    """The ordering cause, deterministically. A swap applied directly to the running laws while
    sample k is being answered (here from inside the active law's update, as a parameter
    callback run from another thread or a nested dispatch would) mixes two configurations in
    one sample: the voltage is the old law's, the new law's anti-windup share and the switch
    offset are computed against sample k-1, and the next step leaves the bumpless bound. The
    bank's post() from the same point only queues the change: it lands whole before sample
    k + 1 and the bound holds."""
    k = 150
    pd_in = alone(template, "pd", range(1, 301))

    # Old ordering: the parameter handler switches the runtime controller in place.
    direct = shadow(template, "hinf")
    mismatch = {}
    _MidSample(direct.laws["hinf"], k, lambda: mismatch.setdefault("v", direct.switch("pd")))
    volts_direct = [direct.step(tip(j), j).voltage_v for j in range(1, 301)]
    step, bound = _bound_at(volts_direct, pd_in, volts_direct[k - 1] - pd_in[k - 1], direct.decay, k + 1)
    assert step > bound + 1.0, (step, bound)  # the bound is broken by volts, not by rounding

    # The bank: the same handler posts the change; it is applied at the next sample boundary.
    bank = fresh(template)
    _MidSample(bank.controller.laws["hinf"], k, lambda: bank.post(Change(active="pd")))
    volts = run(bank, range(1, 301))
    assert bank.controller.switches == 1
    replica = shadow(template, "hinf")
    expected = [replica.step(tip(j), j).voltage_v for j in range(1, k + 1)]
    replica_mismatch = replica.switch("pd")
    expected += [replica.step(tip(j), j).voltage_v for j in range(k + 1, 301)]
    assert volts == expected  # hinf answers 1..k whole, the switch falls before k + 1
    assert bank.applied.last_mismatch_v == replica_mismatch
    step, bound = _bound_at(volts, pd_in, replica_mismatch, bank.controller.decay, k + 1)
    assert step <= bound + 1e-12
    for j in range(k + 2, 301):  # and every later step adds no more than the decaying offset
        assert (
            abs(volts[j - 1] - volts[j - 2])
            <= abs(pd_in[j - 1] - pd_in[j - 2]) + abs(replica_mismatch) + 1e-12
        )


def test_changes_posted_from_another_thread_during_answers_always_land_on_a_boundary(template):
    """Whatever the executor does: a thread posts swaps at whatever moments the interpreter
    gives it while this one answers samples. Every answer is one configuration's: the replay
    with each switch placed before the sample where the bank applied it reproduces every
    voltage exactly."""
    import threading

    bank = fresh(template)
    schedule = ["pd", CONTROLLER_OFF, "hinf", "pd", "hinf"]

    def poster():
        for n, law in enumerate(schedule):
            while bank.controller.switches < n or bank.pending:
                pass  # spin until the previous swap was applied
            bank.post(Change(active=law))

    thread = threading.Thread(target=poster, daemon=True)
    thread.start()
    volts, switched_at = [], {}
    j = 0
    while bank.controller.switches < len(schedule) and j < 200_000:
        j += 1
        switches = bank.controller.switches
        volts.append(bank.answer(tip(j), j * DT_NS).voltage_v)
        if bank.controller.switches != switches:
            switched_at[j] = bank.controller.active
    thread.join(5.0)
    assert list(switched_at.values()) == schedule
    replica = shadow(template, "hinf")
    for i, v in enumerate(volts, start=1):
        if i in switched_at:
            replica.switch(switched_at[i])
        assert replica.step(tip(i), i).voltage_v == v, i


def test_a_swap_to_a_law_beyond_the_voltage_limit_keeps_the_bound_on_its_own_output(template):
    """The cause of the lockstep live-swap runs that "broke the bound": the incoming law's own
    output was beyond the voltage limit at the swap (the beam had rung up while off), and the
    check measured the incoming law's step after saturation. The documented bound is on the
    law's own output; measured so, it holds (with equality: v[k] itself is not clipped)."""
    limit = 10.0
    own = Controller({n: d.matrices for n, d in template.builtin.items()}, "hinf", limit, dt=DT)
    own_out, clipped = [0.0], [0.0]  # index j: sample j
    for j in range(1, 401):
        own_out.append(own.laws["hinf"].output(tip(j)))
        clipped.append(own.step(tip(j), j).voltage_v)
    # The first swap instant after 100 samples off where the incoming law asks for more than the
    # limit at both samples around the swap, rising.
    k = next(j for j in range(101, 401) if limit < own_out[j - 1] < own_out[j])
    bank = ControllerBank(template.plant, template.builtin, CONTROLLER_OFF, limit, DT)
    volts = run(bank, range(1, k))
    bank.post(Change(active="hinf"))
    volts += run(bank, range(k, k + 1))
    mismatch = bank.applied.last_mismatch_v
    step = abs(volts[-1] - volts[-2])
    on_clipped = bank.controller.bumpless_bound(clipped[k] - clipped[k - 1], mismatch)
    on_own = bank.controller.bumpless_bound(own_out[k] - own_out[k - 1], mismatch)
    assert clipped[k] == clipped[k - 1] == limit  # the clipped incoming law does not move
    assert step > on_clipped + 0.1  # the old check's measure: "broken"
    assert step <= on_own + 1e-9  # the documented bound holds


def test_the_default_model_loads_shipped_files_and_a_missing_design_is_refused(template, tmp_path):
    assert template.builtin_sources == {"hinf": "shipped", "pd": "shipped"}
    with pytest.raises(ValueError) as refused:
        ControllerBank.for_beam("acpcld", "stiff", 50.0, "hinf", 200.0, DT, cache_dir=tmp_path)
    assert str(refused.value) == (
        "no shipped or cached hinf and pd design for acpcld/stiff at 50 C with a 2 ms actuation delay "
        "(the node loads designs, it does not make them): run `ros2 run acld_controller design "
        "--node-cache --treatment acpcld --stack stiff --temperature 50.0 --actuation-delay-s 0.002`, "
        f"which writes both laws to the design cache {tmp_path}, where the node finds them at its next start"
    )
    assert list(tmp_path.iterdir()) == []  # nothing designed
    with pytest.raises(ValueError, match="treatment pcld has no actuator"):
        ControllerBank.for_beam("pcld", "paper", 20.0, "hinf", 200.0, DT, cache_dir=tmp_path)
