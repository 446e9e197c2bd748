"""Every declared parameter of every node set to wrong types, NaN, infinities, huge, negative, empty.

For each node the test discovers the parameters (``list_parameters`` and ``describe_parameters``
through the ``ros`` probe) and lets hypothesis set them, one ``set_parameters`` call at a time,
to values of every ROS parameter type (bool, integer, double, string and the arrays), with NaN,
infinities, the largest and most negative numbers, empty and odd strings, and values inside the
declared range (so that accepted changes are exercised too), and to names that do not exist.

What must hold after every call:

* refused: a reason is given, and ``get_parameters`` still returns the previous value;
* accepted: the name was declared, and ``get_parameters`` returns exactly the value set;
* the node is alive and its parameter list has not changed (no parameter appears or vanishes);
* the actuator stays within its limit throughout: every ``/acld/control_voltage`` within the
  controller's ``voltage_limit_v`` and every voltage the beam applied (``/acld/applied_voltage``)
  within the beam's, both finite, whatever the limits were changed to along the way.
"""

from __future__ import annotations

import math
import os
import time

import pytest
from geometry_msgs.msg import Vector3Stamped
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import ParameterType
from robustness_graph import (
    APPLIED,
    DT_NS,
    SPEAKER,
    TIP,
    VOLTAGE,
    Limits,
    Params,
    Timed,
    choices,
    diagnostics_collector,
    latest,
    same_value,
    start,
    vector,
)

from acld_ros.topics import SIGNAL_QOS, stamp_to_ns

pytestmark = pytest.mark.ros

T = ParameterType
EXAMPLES = 40
#: A limit change may take effect anywhere between its request and its answer; samples are
#: judged against every limit in force within this margin (s) of their arrival at the probe.
MARGIN_S = 0.25

SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 1.7976931348623157e308, -1.7976931348623157e308, -1.0, 0.0)
SPECIAL_FLOATS += (-0.0, 5e-324, 1e-300, 1e300)
SPECIAL_INTS = (0, -1, 1, 2**63 - 1, -(2**63), 2**31, -(2**31) - 1, 10**12)
SPECIAL_STRINGS = (
    "",
    " ",
    "nan",
    "inf",
    "-1",
    "1e400",
    "/nonexistent/dir/file.yaml",
    "..",
    "acld,pd",
    "ÿ\t\n",
)
UNKNOWN_NAMES = ("no_such_parameter", "temperature", "voltage_limit", "a.b", "qos_overrides./x.reliability")
#: Always tried: an empty name (rclpy 7.1 lets it through to the node's own callback, because
#: its undeclared-name check tests the names for truth) and a plain unknown one.
EXPLICIT = (("", T.PARAMETER_BOOL, False), ("no_such_parameter", T.PARAMETER_DOUBLE, 1.0))
text = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=24)


def typed_values(kind: int, descriptor=None) -> st.SearchStrategy:
    """Values of one parameter type; inside the descriptor's range often, to exercise acceptance."""
    if kind == T.PARAMETER_BOOL:
        return st.booleans()
    if kind == T.PARAMETER_INTEGER:
        options = [st.sampled_from(SPECIAL_INTS), st.integers(-(10**6), 10**6)]
        if descriptor is not None and descriptor.integer_range:
            r = descriptor.integer_range[0]
            options.append(st.integers(min(r.from_value, r.to_value), max(r.from_value, r.to_value)))
        return st.one_of(options)
    if kind == T.PARAMETER_DOUBLE:
        options = [st.sampled_from(SPECIAL_FLOATS), st.floats()]
        if descriptor is not None and descriptor.floating_point_range:
            r = descriptor.floating_point_range[0]
            low, high = sorted((r.from_value, r.to_value))
            options += [st.floats(low, high), st.floats(low, high)]
        return st.one_of(options)
    if kind == T.PARAMETER_STRING:
        options = [st.sampled_from(SPECIAL_STRINGS), text]
        if descriptor is not None and choices(descriptor):
            options += [st.sampled_from(choices(descriptor))] * 2
        return st.one_of(options)
    if kind == T.PARAMETER_BYTE_ARRAY:
        return st.lists(st.integers(0, 255), max_size=4)
    if kind == T.PARAMETER_BOOL_ARRAY:
        return st.lists(st.booleans(), max_size=4)
    if kind == T.PARAMETER_INTEGER_ARRAY:
        return st.lists(st.sampled_from(SPECIAL_INTS), max_size=4)
    if kind == T.PARAMETER_DOUBLE_ARRAY:
        return st.lists(st.sampled_from(SPECIAL_FLOATS), max_size=4)
    if kind == T.PARAMETER_STRING_ARRAY:
        return st.lists(st.one_of(st.sampled_from(SPECIAL_STRINGS), text), max_size=4)
    raise AssertionError(f"unknown parameter type {kind}")


ALL_KINDS = (
    T.PARAMETER_BOOL,
    T.PARAMETER_INTEGER,
    T.PARAMETER_DOUBLE,
    T.PARAMETER_STRING,
    T.PARAMETER_BYTE_ARRAY,
    T.PARAMETER_BOOL_ARRAY,
    T.PARAMETER_INTEGER_ARRAY,
    T.PARAMETER_DOUBLE_ARRAY,
    T.PARAMETER_STRING_ARRAY,
)


class Fuzzer:
    """Sets one node's parameters from hypothesis examples and checks every answer."""

    def __init__(self, ros, node: str, processes: list, launch):
        self.params = Params(ros, node)
        self.node = node
        self.processes = processes
        self.launch = launch
        self.names = self.params.names()
        assert self.names, f"{node} declares no parameters"
        #: Contract breaches that do not stop the run (listed together at its end).
        self.problems: list[str] = []
        self.descriptors = {}
        for name in self.names:
            found = self.params.describe([name])
            if name in found:
                self.descriptors[name] = found[name]
            else:
                self.problems.append(f"describe_parameters returns no descriptor for declared {name!r}")
        self.current = self.params.get(self.names)
        self.settable = [n for n in self.descriptors if not self.descriptors[n].read_only]
        self.watchers: dict[str, list] = {}
        self.log: list[str] = []

    def watch(self, name: str, callback) -> None:
        """``callback(value, outcome)`` after every accepted change of parameter ``name``."""
        self.watchers.setdefault(name, []).append(callback)

    def strategy(self) -> st.SearchStrategy:
        @st.composite
        def one(draw):
            pick = draw(st.integers(0, 9))
            if pick == 0:
                name = draw(st.one_of(st.sampled_from(UNKNOWN_NAMES), text))
            elif pick <= 6 and self.settable:
                name = draw(st.sampled_from(self.settable))
            else:
                name = draw(st.sampled_from(self.names))
            descriptor = self.descriptors.get(name)
            declared = descriptor.type if descriptor is not None and descriptor.type in ALL_KINDS else None
            if declared is not None and draw(st.integers(0, 9)) < 6:
                kind = declared
            else:
                kind = draw(st.sampled_from(ALL_KINDS))
            return name, kind, draw(typed_values(kind, descriptor))

        return one()

    def alive(self) -> None:
        for process in self.processes:
            assert process.alive(), (
                f"{process.args} died; calls so far:\n" + "\n".join(self.log) + (f"\n{self.launch.logs()}")
            )

    def apply(self, name: str, kind: int, value) -> None:
        self.alive()
        self.log.append(f"set {name!r} = {value!r} (type {kind})")
        try:
            outcome = self.params.set(name, kind, value)
        except TimeoutError as err:
            self.alive()
            raise AssertionError(f"{self.node} hung on {self.log[-1]}: {err}") from err
        verdict = "accepted" if outcome.successful else "refused: " + outcome.reason
        self.log[-1] += f" -> {verdict} ({outcome.answered_at - outcome.requested_at:.3f} s)"
        self.alive()
        if name in self.current:
            now = self.params.get([name])[name]
        if not outcome.successful:
            assert outcome.reason.strip(), f"refused without a reason: {self.log[-1]}"
            if name in self.current:
                assert same_value(now, self.current[name]), f"a refused change altered {name}: {now}"
            return
        if name not in self.current:
            problem = f"an undeclared parameter was accepted and created: {self.log[-1]}"
            if problem not in self.problems:
                self.problems.append(problem)
            return
        assert same_value(now, (kind, value)), f"accepted {value!r} for {name}, reads back {now!r}"
        self.current[name] = now
        for callback in self.watchers.get(name, []):
            callback(value, outcome)

    def run(self, examples: int = EXAMPLES) -> None:
        @settings(
            max_examples=examples,
            deadline=None,
            derandomize=False,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
            database=None,
            # The node keeps its state from one example to the next, so a failing example is
            # not reproducible on its own: no shrinking; the call log shows the whole sequence.
            phases=(Phase.explicit, Phase.generate),
        )
        @given(change=self.strategy())
        def fuzz(change):
            self.apply(*change)

        for change in EXPLICIT:
            fuzz = example(change=change)(fuzz)
        fuzz()
        if os.environ.get("ACLD_FUZZ_LOG"):
            print(f"{self.node}:", *self.log, sep="\n  ")
        self.alive()
        names = self.params.names()
        if names != self.names:
            self.problems.append(f"the parameters changed from {self.names} to {names}")

    def check(self) -> None:
        """Fail with every contract breach collected during the run."""
        assert not self.problems, f"{self.node}:\n" + "\n".join(self.problems)


#: Probe monotonic time minus ROS system time (s): a message's stamp on the probe's clock.
STAMP_TO_PROBE_S = time.monotonic() - time.time()


def within(samples: Timed, limits: Limits, axis: str = "x") -> None:
    """Every sample finite and within a limit in force between its stamp and its arrival.

    The node limited the value somewhere between the sample's instant (its stamp) and the
    probe's receive time; on a loaded machine that span can exceed any fixed margin, so the
    bound is the largest limit in force anywhere in it.
    """
    for when, msg in samples.items:
        value = getattr(msg.vector, axis)
        stamped = stamp_to_ns(msg.header.stamp) * 1e-9 + STAMP_TO_PROBE_S
        bound = limits.bound(min(stamped, when), MARGIN_S, until_t=when)
        assert math.isfinite(value) and abs(value) <= bound, f"{value} beyond the limit {bound}"


def float_parameter(fuzzer: Fuzzer, name: str) -> float:
    return float(fuzzer.current[name][1])


class Commander:
    """Answers every tip sample with a command from a cycle that overruns any limit."""

    CYCLE = (1e6, -1e6, 150.0, -150.0, math.nan, math.inf, 5000.0, 0.3, -2500.0)

    def __init__(self, ros):
        self.k = 0
        self.pub = ros.node.create_publisher(Vector3Stamped, VOLTAGE, SIGNAL_QOS)
        ros.node.create_subscription(Vector3Stamped, TIP, self._on_tip, SIGNAL_QOS)

    def _on_tip(self, msg) -> None:
        self.k += 1
        answer = Vector3Stamped()
        answer.header.stamp = msg.header.stamp
        answer.vector.x = self.CYCLE[self.k % len(self.CYCLE)]
        self.pub.publish(answer)


def test_beam_parameters(launch, ros):
    applied = Timed(ros, Vector3Stamped, APPLIED)
    tips = Timed(ros, Vector3Stamped, TIP)
    Commander(ros)
    beam = start(launch, "beam", watchdog_timeout_s=1.0)
    assert ros.spin_until(lambda: len(applied) >= 20, 30.0), launch.logs()
    fuzzer = Fuzzer(ros, "acld_beam", [beam], launch)
    limits = Limits(float_parameter(fuzzer, "voltage_limit_v"))
    fuzzer.watch("voltage_limit_v", limits.accepted)
    fuzzer.run()
    ros.spin_for(0.5)
    within(applied, limits)
    assert all(math.isfinite(m.vector.z) for _, m in tips.items)
    assert len(applied) > 40, "the beam stopped applying voltages"
    # The diagnostics agree with the parameters (temperature: once the model is rebuilt).
    diagnostics = diagnostics_collector(ros)
    temperature = float_parameter(fuzzer, "temperature_c")

    def agrees():
        status = latest(diagnostics, "acld_beam")
        return status is not None and math.isclose(
            float(status[2]["temperature_c"]), temperature, rel_tol=1e-5
        )

    assert ros.spin_until(agrees, 10.0), (temperature, latest(diagnostics, "acld_beam"))
    fuzzer.check()


def test_speaker_parameters(launch, ros):
    forces = Timed(ros, Vector3Stamped, SPEAKER)
    speaker = start(launch, "speaker", signal="sine", amplitude_n=0.2, force_limit_n=0.5)
    assert ros.spin_until(lambda: len(forces) >= 20, 30.0), launch.logs()
    fuzzer = Fuzzer(ros, "acld_speaker", [speaker], launch)
    limits = Limits(float_parameter(fuzzer, "force_limit_n"))
    fuzzer.watch("force_limit_n", limits.accepted)
    fuzzer.run()
    ros.spin_for(0.5)
    within(forces, limits, "z")
    diagnostics = diagnostics_collector(ros)

    def agrees():
        status = latest(diagnostics, "acld_speaker")
        return (
            status is not None
            and status[2]["signal"] == fuzzer.current["signal"][1]
            and math.isclose(
                float(status[2]["amplitude_n"]), float_parameter(fuzzer, "amplitude_n"), rel_tol=1e-5
            )
        )

    assert ros.spin_until(agrees, 5.0), latest(diagnostics, "acld_speaker")
    fuzzer.check()


def test_controller_parameters(launch, ros):
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    speaker = start(launch, "speaker", signal="sine", amplitude_n=0.01)
    beam = start(launch, "beam", voltage_limit_v=150.0)
    controller = start(launch, "hinf")
    assert ros.spin_until(lambda: len(volts) >= 20, 90.0), launch.logs()
    fuzzer = Fuzzer(ros, "acld_controller", [controller, beam, speaker], launch)
    limits = Limits(float_parameter(fuzzer, "voltage_limit_v"))
    fuzzer.watch("voltage_limit_v", limits.accepted)
    fuzzer.run(examples=25)  # a gain change re-checks the closed loop: seconds each
    ros.spin_for(0.5)
    within(volts, limits)
    within(applied, Limits(150.0))
    assert len(volts) > 40, "the controller stopped answering"
    diagnostics = diagnostics_collector(ros)

    def agrees():
        status = latest(diagnostics, "acld_controller")
        return (
            status is not None
            and status[2]["active_law"] == fuzzer.current["controller"][1]
            and math.isclose(
                float(status[2]["voltage_limit_v"]), float_parameter(fuzzer, "voltage_limit_v"), rel_tol=1e-5
            )
        )

    assert ros.spin_until(agrees, 15.0), latest(diagnostics, "acld_controller")
    fuzzer.check()


def test_recorder_parameters(launch, ros, tmp_path):
    import acld_bag as bag

    output = tmp_path / "session"
    recorder = start(launch, "record", output=str(output))
    pub = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 30.0), launch.logs()
    fuzzer = Fuzzer(ros, "acld_recorder", [recorder], launch)
    for k in range(1, 51):
        pub.publish(vector(k * DT_NS, z=1e-5 * k))
        ros.spin_for(0.002)
    fuzzer.run()
    for k in range(51, 101):
        pub.publish(vector(k * DT_NS, z=1e-5 * k))
        ros.spin_for(0.002)
    ros.spin_for(1.0)
    assert recorder.stop() == 0, launch.logs()
    info = bag.read_info(output)
    assert info.finalized and info.topic(TIP).message_count == 100, bag.format_info(info)
    fuzzer.check()


def test_player_parameters(launch, ros, tmp_path):
    from rclpy.serialization import serialize_message

    import acld_bag as bag

    path = tmp_path / "slow"
    with bag.BagWriter(path) as writer:
        writer.add_topic(TIP, "geometry_msgs/msg/Vector3Stamped", [bag.qos_profile()])
        for k in range(1, 1201):  # 10 Hz for 120 s: the player is still playing at the end
            stamp = k * 100_000_000
            writer.write(TIP, serialize_message(vector(stamp, z=1e-5)), stamp, stamp)
    tips = Timed(ros, Vector3Stamped, TIP)
    player = start(launch, "play", bag=str(path))
    assert ros.spin_until(lambda: len(tips) >= 3, 30.0), launch.logs()
    fuzzer = Fuzzer(ros, "acld_player", [player], launch)
    fuzzer.run()
    # The player refuses a rate that is not a positive finite factor when it starts; a running
    # player must not accept one either.
    rate = float_parameter(fuzzer, "rate")
    assert math.isfinite(rate) and rate > 0, f"the player holds rate = {rate}; calls:\n" + "\n".join(
        fuzzer.log
    )
    fuzzer.check()


def test_identifier_parameters(launch, ros, tmp_path):
    from std_srvs.srv import Trigger

    identifier = start(launch, "identifier", output=str(tmp_path / "plant.yaml"))
    fuzzer = Fuzzer(ros, "acld_identification", [identifier], launch)
    fuzzer.run()
    client = ros.node.create_client(Trigger, "/acld_identification/identify")
    response = ros.call(client, Trigger.Request(), timeout_s=30.0)
    fuzzer.alive()
    assert not response.success and response.message.strip(), "nothing was received: identify must refuse"
    fuzzer.check()


def test_use_sim_time_is_fixed_at_start_and_diagnostics_keep_coming(launch, ros):
    diagnostics = diagnostics_collector(ros)
    start(launch, "speaker", signal="sine", amplitude_n=0.01)
    params = Params(ros, "acld_speaker")
    assert ros.spin_until(lambda: latest(diagnostics, "acld_speaker") is not None, 30.0), launch.logs()
    refused = params.set("use_sim_time", T.PARAMETER_BOOL, True)
    assert not refused.successful and "fixed at start" in refused.reason
    assert params.set("use_sim_time", T.PARAMETER_BOOL, False).successful  # its value: a no-op
    assert params.get(["use_sim_time"])["use_sim_time"] == (T.PARAMETER_BOOL, False)
    # The node's ROS timers still run on the wall clock: fresh diagnostics arrive.
    count = len(diagnostics)
    assert ros.spin_until(lambda: len(diagnostics) >= count + 2, 10.0)
