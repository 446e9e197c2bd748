"""The controller node as a process: answers through DDS, the live swap hinf -> pd -> off -> hinf
through the parameter service, refusals coming back with their reason, lockstep with the beam.

What the node computes is the controller bank's, tested in-process (test_controller_bank.py);
these tests keep what needs processes.

The designs are put in a cache directory first (the node finds them there and starts in well
under a second). The recorded voltages are replayed offline through the same runtime core
(:class:`acld_controller.law.Controller`) with the same designs: the node must reproduce it
sample for sample, and at every switch the voltage step must respect the documented bumpless
bound ``|v[k] - v[k-1]| <= |v_in[k] - v_in[k-1]| + (1 - a) |mismatch|``.
"""

from __future__ import annotations

import math
import os
import re
import shlex
import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rosgraph_msgs.msg import Clock

from acld_controller.controller_file import read_controller
from acld_controller.design import built_in_plant, cached_design
from acld_controller.law import Controller
from acld_core.contract import CONTROLLER_OFF
from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, stamp_to_ns

pytestmark = pytest.mark.ros

TIP, VOLTAGE = "/acld/tip_displacement", "/acld/control_voltage"
DT = 0.005
DT_NS = 5_000_000
SCHEDULE = ("hinf", "pd", CONTROLLER_OFF, "hinf")


@pytest.fixture(scope="module")
def designs(design_cache):
    """Cache directory with the node's default designs, and the laws themselves."""
    cache = design_cache
    plant = built_in_plant("acld", 20.0, "paper")
    laws = {law: cached_design(plant, law, None, DT, cache)[0].matrices for law in ("hinf", "pd")}
    return cache, laws


def start_controller(launch, cache, executable="hinf", **params):
    args = ["ros2", "run", "acld_controller", executable, "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return launch(args, name=f"controller-{executable}", env={"ACLD_CACHE_DIR": str(cache)})


def probe_controller(ros, process):
    """Tip publisher, ``{stamp ns: answered voltage}``, diagnostics and parameter-set client of
    a started controller, once it is matched."""
    pub = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    answers: dict[int, float] = {}
    ros.node.create_subscription(
        Vector3Stamped,
        VOLTAGE,
        lambda m: answers.__setitem__(stamp_to_ns(m.header.stamp), m.vector.x),
        SIGNAL_QOS,
    )
    diagnostics = ros.collect(DiagnosticArray, "/diagnostics")
    setter = ros.node.create_client(SetParameters, "/acld_controller/set_parameters")
    ready = ros.spin_until(
        lambda: ros.node.count_subscribers(TIP) > 0 and ros.node.count_publishers(VOLTAGE) > 0, 60.0
    )
    assert ready, process.output()
    return pub, answers, diagnostics, setter


def string_param(name, value):
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))


def double_param(name, value):
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))


def set_params(ros, client, *parameters):
    request = SetParameters.Request(parameters=list(parameters))
    return ros.call(client, request, timeout_s=10.0).results


def get_param(ros, client, name):
    return ros.call(client, GetParameters.Request(names=[name]), timeout_s=10.0).values[0]


def _clone(controller: Controller) -> Controller:
    import copy

    return copy.deepcopy(controller)


def test_swap_through_the_parameter_service_with_probe_samples(launch, ros, designs):
    cache, laws = designs
    process = start_controller(launch, cache, "hinf")
    pub, answers, diagnostics, setter = probe_controller(ros, process)
    getter = ros.node.create_client(GetParameters, "/acld_controller/get_parameters")
    ros.spin_for(0.3)

    ys, sent = [], []  # (k, y) pairs and the indices actually sent
    n = 420
    for k in range(1, n + 1):
        t = k * DT
        y = 2e-4 * math.sin(2 * math.pi * 6.6 * t) + 5e-5 * math.sin(2 * math.pi * 30 * t)
        if 150 <= k <= 152:
            continue  # three lost samples
        msg = Vector3Stamped()
        msg.header.stamp = ns_to_stamp(k * DT_NS)
        msg.vector.z = y
        pub.publish(msg)
        assert ros.spin_until(lambda k=k: k * DT_NS in answers, 5.0), (
            f"no answer to sample {k}\n{process.output()}"
        )
        ys.append((k, y))
        sent.append(k)
        if k == 60:
            # Refusals travel back through the service with their reason and change nothing
            # (the table and the bank's checks are tested in-process, test_controller_bank.py).
            for parameter, fragment in (
                (string_param("controller", "lqr"), "controller must be one of"),
                (string_param("controller_file", "/nonexistent/controller.yaml"), "controller_file refused"),
            ):
                (result,) = set_params(ros, setter, parameter)
                assert not result.successful and result.reason, parameter.name
                assert fragment in result.reason
            assert get_param(ros, getter, "controller").string_value == "hinf"
        if k == 61:
            # An out-of-order sample gets no answer.
            old = Vector3Stamped()
            old.header.stamp = ns_to_stamp(30 * DT_NS)
            old.vector.z = 1e-3
            pub.publish(old)
        if k in (120, 220, 320):
            target = SCHEDULE[(120, 220, 320).index(k) + 1]
            (result,) = set_params(ros, setter, string_param("controller", target))
            assert result.successful, result.reason
    stamps = sorted(answers)
    assert stamps == [k * DT_NS for k in sent]  # every answer carries its sample's stamp, once
    # Offline replay: the replica bridges the lost samples as the node must (hold the last y).
    checks = _replay_with_gaps(laws, sent, dict(ys), answers)
    for k, step, bound, _ in checks:
        assert step <= bound + 1e-6, f"switch before sample {k}: step {step} V > bound {bound} V"
    assert any(abs(m) > 0.5 for *_, m in checks), "the laws did not disagree: the bound was not exercised"
    # /diagnostics comes at 1 Hz: wait for a report issued after the last switch.
    ros.spin_until(lambda: any(_value(d, "switches") == "3" for d in diagnostics), 5.0)
    last = next(d for d in reversed(diagnostics) if _value(d, "switches") == "3")
    assert _value(last, "missed_samples") == "3"
    assert _value(last, "out_of_order_samples") == "1"
    assert _value(last, "active_law") == "hinf"
    assert _value(last, "switches") == "3"
    assert _value(last, "hinf_source") == "shipped"  # the default model: the package's file


def _replay_with_gaps(laws, sent, by_k, answers):
    ys = [by_k[k] for k in sent]
    vs = [answers[k * DT_NS] for k in sent]
    replica = Controller(dict(laws), SCHEDULE[0], 200.0, dt=DT)
    shadows = {name: Controller(dict(laws), name, 200.0, dt=DT) for name in laws}
    position, checks, previous_v = 0, [], None
    previous_in = {name: 0.0 for name in (*laws, CONTROLLER_OFF)}
    for k, y, v in zip(sent, ys, vs, strict=True):
        out = _clone(replica).step(y, k).voltage_v
        if not math.isclose(out, v, rel_tol=1e-7, abs_tol=1e-9) and position + 1 < len(SCHEDULE):
            position += 1
            name = SCHEDULE[position]
            mismatch = replica.switch(name)
            out = _clone(replica).step(y, k).voltage_v
            # The bound is on the incoming law's own output (before saturation): a law that
            # asks for more than the voltage limit at the swap has its own step, not the
            # clipped one (test_controller_bank.py, saturated incoming law).
            incoming = 0.0 if name == CONTROLLER_OFF else _clone(shadows[name]).laws[name].output(y)
            checks.append(
                (
                    k,
                    abs(v - previous_v),
                    replica.bumpless_bound(incoming - previous_in[name], mismatch),
                    mismatch,
                )
            )
        assert math.isclose(out, v, rel_tol=1e-7, abs_tol=1e-9), f"sample {k}: node {v} V, replica {out} V"
        replica.step(y, k)
        for name, shadow in shadows.items():
            shadow.step(y, k)
            previous_in[name] = shadow.laws[name].last_output
        previous_v = v
    assert position == len(SCHEDULE) - 1, f"only {position} of {len(SCHEDULE) - 1} switches found"
    return checks


def _value(array, key):
    for status in array.status:
        if status.name == "acld_controller":
            for item in status.values:
                if item.key == key:
                    return item.value
    return None


def test_a_combination_without_a_design_is_refused_naming_the_command_that_makes_it(launch, ros, tmp_path):
    """The node never designs: at 25 C (not shipped) and an empty cache it exits at start with
    one line naming the design command; after that command it loads both laws from the cache
    and answers."""
    cache = tmp_path / "cache"
    refused = start_controller(launch, cache, design_temperature_c=25.0)
    assert refused.wait(60.0) == 2, refused.output()
    (line,) = [text for text in refused.output().splitlines() if text.strip()]
    assert line.startswith("error: no shipped or cached hinf and pd design for acld/paper at 25 C with a 2")
    assert line.endswith(f"design cache {cache}, where the node finds them at its next start")
    (command,) = re.findall(r"`([^`]+)`", line)
    assert command == (
        "ros2 run acld_controller design --node-cache --treatment acld --stack paper "
        "--temperature 25.0 --actuation-delay-s 0.002"
    )
    assert not cache.exists()  # refused before anything was made
    made = subprocess.run(
        shlex.split(command), env={**os.environ, "ACLD_CACHE_DIR": str(cache)}, capture_output=True, text=True
    )
    assert made.returncode == 0, made.stderr
    files = sorted(path.name for path in cache.iterdir())
    assert [name.split("-")[0] for name in files] == ["hinf", "pd"]
    assert all(f"{cache / name} (designed in" in made.stdout for name in files)
    process = start_controller(launch, cache, design_temperature_c=25.0)
    pub, answers, diagnostics, _ = probe_controller(ros, process)
    sample = Vector3Stamped()
    sample.header.stamp = ns_to_stamp(DT_NS)
    sample.vector.z = 1e-4
    pub.publish(sample)
    assert ros.spin_until(lambda: DT_NS in answers, 10.0), process.output()
    laws = {path.name.split("-")[0]: read_controller(path).matrices for path in cache.iterdir()}
    expected = Controller(laws, "hinf", 200.0, dt=DT).step(1e-4, 1).voltage_v
    assert math.isclose(answers[DT_NS], expected, rel_tol=1e-9, abs_tol=1e-12)  # the cached hinf
    assert ros.spin_until(lambda: any(_value(d, "pd_source") for d in diagnostics), 5.0)
    assert {_value(diagnostics[-1], "hinf_source"), _value(diagnostics[-1], "pd_source")} == {"cache"}


def test_swap_while_the_beam_runs_in_lockstep(launch, ros, designs):
    cache, laws = designs
    tips: dict[int, float] = {}
    volts: dict[int, float] = {}
    ros.node.create_subscription(
        Vector3Stamped, TIP, lambda m: tips.__setitem__(stamp_to_ns(m.header.stamp), m.vector.z), SIGNAL_QOS
    )
    volt_reader = ros.node.create_subscription(
        Vector3Stamped,
        VOLTAGE,
        lambda m: volts.__setitem__(stamp_to_ns(m.header.stamp), m.vector.x),
        SIGNAL_QOS,
    )
    # The probe is the speaker: it answers each /clock with a force stamped t_k, so the beam
    # waits for it too and the probe cannot fall behind and lose samples on a loaded machine.
    speaker = ros.node.create_publisher(Vector3Stamped, "/acld/speaker", SIGNAL_QOS)

    def on_clock(msg):
        stamp_ns = stamp_to_ns(msg.clock)
        force = Vector3Stamped()
        force.header.stamp = msg.clock
        force.vector.z = 0.004 * math.sin(2 * math.pi * 6.6 * stamp_ns * 1e-9)
        speaker.publish(force)

    ros.node.create_subscription(Clock, "/clock", on_clock, SIGNAL_QOS)
    controller = start_controller(launch, cache, "hinf", use_sim_time="true")
    # The probe must see the graph before the beam takes its first step (the replay starts at k = 1):
    # its voltage reader matched to the controller here, its tip reader counted by the beam
    # (lockstep_wait_subscribers: the controller's and the probe's).
    assert ros.spin_until(lambda: volt_reader.get_publisher_count() > 0, 60.0), controller.output()
    ros.spin_for(0.5)
    beam = launch(
        [
            "ros2", "run", "acld_plant", "beam", "--ros-args",
            "-p", "clock:=lockstep", "-p", "lockstep_wait_for:=control_voltage,speaker",
            "-p", "sensor_noise_m:=2e-5", "-p", "lockstep_timeout_s:=2.0",
            "-p", "lockstep_wait_subscribers:=2",
        ],
        name="beam",
    )  # fmt: skip
    setter = ros.node.create_client(SetParameters, "/acld_controller/set_parameters")
    assert ros.spin_until(lambda: len(volts) > 50, 90.0), beam.output() + controller.output()
    for name in SCHEDULE[1:]:
        start = len(volts)
        (result,) = set_params(ros, setter, string_param("controller", name))
        assert result.successful, result.reason
        assert ros.spin_until(lambda start=start: len(volts) > start + 150, 30.0)
    (refused,) = set_params(ros, setter, string_param("controller", "bogus"))
    assert not refused.successful and "controller must be one of" in refused.reason
    beam.stop()
    ros.spin_for(0.3)
    common = sorted(set(tips) & set(volts))
    assert len(common) > 450
    first, last = common[0], common[-1]
    assert first == DT_NS, "the probe missed the first samples"
    # Lockstep: one answer per sample, none missing, stamps of the samples themselves.
    assert common == list(range(first, last + DT_NS, DT_NS))
    sent = [s // DT_NS for s in common]
    checks = _replay_with_gaps(laws, sent, {s // DT_NS: tips[s] for s in common}, volts)
    assert len(checks) == 3
    for k, step, bound, _ in checks:
        assert step <= bound + 1e-6, f"switch before sample {k}: step {step} V > bound {bound} V"
    assert np.max(np.abs([volts[s] for s in common])) <= 200.0


def test_a_test_impulse_at_the_controller_input_gives_the_laws_impulse_response(launch, ros, designs):
    """Figure 18's test: a one-sample impulse added to the controller's input at a set session
    time; re-armed through the parameter service; out-of-range amplitudes refused."""
    cache, laws = designs
    amplitude = 1e-4
    process = start_controller(launch, cache, "hinf", input_impulse_m=amplitude, input_impulse_at_s=0.1)
    pub, answers, diagnostics, setter = probe_controller(ros, process)
    ros.spin_for(0.3)
    for k in range(1, 121):
        msg = Vector3Stamped()
        msg.header.stamp = ns_to_stamp(k * DT_NS)  # session time k dt: the first sample is at dt
        pub.publish(msg)  # a quiet beam: every reading is 0 m
        assert ros.spin_until(lambda k=k: k * DT_NS in answers, 5.0), process.output()
        if k == 40:
            (refused,) = set_params(ros, setter, double_param("input_impulse_m", 1.0))
            assert not refused.successful and "input_impulse_m" in refused.reason
            (result,) = set_params(ros, setter, double_param("input_impulse_at_s", 0.4))
            assert result.successful, result.reason
    # The node's answers are the law's response to impulses at samples 20 (0.1 s) and 80 (0.4 s).
    replica = Controller(dict(laws), "hinf", 200.0, dt=DT)
    expected = [replica.step(amplitude if k in (20, 80) else 0.0, k).voltage_v for k in range(1, 121)]
    got = [answers[k * DT_NS] for k in range(1, 121)]
    assert got[:19] == [0.0] * 19  # nothing before the impulse
    np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-12)
    assert max(abs(v) for v in got[19:79]) > 1e-3  # the impulse moved the voltage
    ros.spin_until(lambda: any(_value(d, "input_impulses") == "2" for d in diagnostics), 5.0)
    assert any(_value(d, "input_impulses") == "2" for d in diagnostics)
