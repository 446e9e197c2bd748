"""Hostile files (issue 16): the controller, plant and stack readers, and the controller node.

The probes of the issue, each now a clear one-line refusal: a binary (``/bin/ls``), a wrong
type under a key (``meta: "x"``), a FIFO nobody writes to, an aliased 1500 x 1500 matrix in a
33 kB file, the same matrix written out, and orders beyond the limit. Through the controller
node's ``controller_file`` parameter each is refused with the reason, the running laws stay as
they were, and every tip sample sent meanwhile is answered.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterType
from robustness_graph import DT_NS, TIP, VOLTAGE, Params, diagnostics_collector, latest, start, vector

from acld_controller.controller_file import (
    MAX_CONTROLLER_FILE_BYTES,
    MAX_CONTROLLER_ORDER,
    ControllerFileError,
    read_controller,
    write_controller,
)
from acld_plant.errors import StackError
from acld_plant.stack import load_stack
from acld_ros.topics import SIGNAL_QOS

HEADER = "format: acld-controller/1\nlaw: hinf\ndt: 0.005\n"


def zeros_law(order: int, dt: float = 0.005, entry: str = "0") -> str:
    row = "[" + ", ".join([entry] * order) + "]"
    return (
        f"format: acld-controller/1\nlaw: hinf\ndt: {dt}\n"
        f"A: [{', '.join([row] * order)}]\n"
        f"B: [{', '.join(['[0]'] * order)}]\nC: [{row}]\nD: [[0]]\n"
    )


def aliased_1500(path: Path) -> Path:
    """The issue's probe: a 1500 x 1500 matrix built from one aliased row, about 33 kB."""
    row = "[" + ", ".join(["0.1234567890123"] * 1500) + "]"
    text = HEADER + f"row: &r {row}\nA: [{', '.join(['*r'] * 1500)}]\nB: [[1]]\nC: [[1]]\nD: [[0]]\n"
    path.write_text(text)
    assert 20_000 < path.stat().st_size < 40_000
    return path


def probes(tmp_path: Path) -> list[tuple[str, Path, str]]:
    """(probe, path, what the refusal must say) for each hostile controller file."""
    binary = tmp_path / "ls"
    shutil.copyfile("/bin/ls", binary)
    meta = tmp_path / "meta.yaml"
    meta.write_text(HEADER + "A: [[0.5]]\nB: [[1]]\nC: [[1]]\nD: [[0]]\nmeta: x\n")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    written = tmp_path / "written-1500.yaml"
    written.write_text(zeros_law(1500))
    order = tmp_path / "order.yaml"
    order.write_text(zeros_law(MAX_CONTROLLER_ORDER + 1))
    return [
        ("binary", binary, "is not UTF-8 text"),
        ("meta-string", meta, f"controller file {meta}: meta must be a mapping, got str"),
        ("fifo", fifo, "is a FIFO, not a regular file"),
        ("aliased-1500", aliased_1500(tmp_path / "alias.yaml"), "YAML anchors (&r) are refused"),
        ("written-1500", written, f"more than the limit of {MAX_CONTROLLER_FILE_BYTES}"),
        ("order-201", order, f"A has {MAX_CONTROLLER_ORDER + 1} rows, more than the limit"),
        ("directory", tmp_path, "is a directory, not a regular file"),
        ("missing", tmp_path / "none.yaml", "No such file"),
    ]


def test_each_hostile_controller_file_is_one_line_naming_the_cause(tmp_path):
    for probe, path, message in probes(tmp_path):
        with pytest.raises(ControllerFileError) as err:
            read_controller(path)
        text = str(err.value)
        assert message in text and "\n" not in text, (probe, text)


def test_an_order_at_the_limit_is_still_read(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(zeros_law(MAX_CONTROLLER_ORDER, entry="1.2345678901234567e-300"))
    assert path.stat().st_size < MAX_CONTROLLER_FILE_BYTES
    assert read_controller(path).order == MAX_CONTROLLER_ORDER


def test_hostile_stack_files_are_one_line(tmp_path):
    fifo = tmp_path / "stack.yaml"
    os.mkfifo(fifo)
    alias = tmp_path / "alias.yaml"
    alias.write_text("format: acld-stack/1\nname: &n x\nother: *n\n")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    for path, message in [(fifo, "is a FIFO"), (alias, "anchors"), (binary, "not UTF-8")]:
        with pytest.raises(StackError) as err:
            load_stack(str(path))
        assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_controller_refuses_hostile_files_and_keeps_answering_every_sample(launch, ros, tmp_path):
    from acld_controller.design import built_in_plant, cached_design

    controller = start(launch, "hinf")
    answered: dict[int, float] = {}

    def on_voltage(msg: Vector3Stamped) -> None:
        answered[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg.vector.x

    ros.node.create_subscription(Vector3Stamped, VOLTAGE, on_voltage, 1000)
    tip = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    sent: list[int] = []

    def send() -> None:  # 200 Hz samples on the sample grid, a small deterministic signal
        stamp = (len(sent) + 1) * DT_NS
        tip.publish(vector(stamp, z=1e-4 * ((len(sent) % 40) - 20) / 20))
        sent.append(stamp)

    timer = ros.node.create_timer(DT_NS * 1e-9, send)
    assert ros.spin_until(lambda: len(answered) >= 20, 120.0), launch.logs()
    params = Params(ros, "acld_controller")
    outcomes = []
    for probe, path, message in probes(tmp_path):
        before = len(answered)
        outcome = params.set("controller_file", ParameterType.PARAMETER_STRING, str(path))
        outcomes.append((probe, outcome.successful, outcome.reason))
        assert not outcome.successful and message in outcome.reason, (probe, outcome.reason)
        assert controller.alive(), launch.logs()
        assert ros.spin_until(lambda: len(answered) > before + 5, 10.0), (probe, launch.logs())  # noqa: B023
    assert params.get(["controller_file"])["controller_file"][1] == ""

    # A good file is still taken, and the empty path restores the built-in designs.
    good = write_controller(tmp_path / "good.yaml", cached_design(built_in_plant(), "hinf", None, 0.005)[0])
    outcome = params.set("controller_file", ParameterType.PARAMETER_STRING, str(good))
    assert outcome.successful, outcome.reason
    assert params.set("controller_file", ParameterType.PARAMETER_STRING, "").successful

    # Nothing lost silently: once the probe stops sending, every sample sent since the first
    # answer (the controller had matched the probe's publisher) is answered or, if the
    # transport dropped it (a reader descheduled for longer than its queue), counted missed.
    timer.cancel()
    first, last = min(answered), sent[-1]
    expected = [s for s in sent if s >= first]
    assert ros.spin_until(lambda: last in answered, 10.0), launch.logs()
    diagnostics = diagnostics_collector(ros)

    def settled():
        status = latest(diagnostics, "acld_controller")
        return status if status and int(status[2]["samples_handled"]) == len(answered) else None

    status = ros.spin_until(settled, 10.0)
    assert status is not None, latest(diagnostics, "acld_controller")
    unanswered = len(set(expected) - set(answered))
    missing = sorted(set(expected) - set(answered))
    assert int(status[2]["missed_samples"]) == unanswered, (unanswered, status, missing[:5])
    assert unanswered < len(expected) // 10, (unanswered, len(expected))
    assert int(status[2]["refused_controller_files"]) == len(outcomes)
    assert controller.alive()


def test_the_speaker_force_limit_is_the_rigs_and_is_checked(tmp_path):
    from importlib import resources

    from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N

    assert load_stack("paper").rig.speaker_force_limit_n == DEFAULT_SPEAKER_FORCE_LIMIT_N
    text = resources.files("acld_plant").joinpath("data", "paper.yaml").read_text(encoding="utf-8")
    assert "\nrig:\n" in text
    path = tmp_path / "rig.yaml"

    def with_limit(value: str) -> str:
        path.write_text(text.replace("\nrig:\n", f"\nrig:\n  speaker_force_limit_n: {value}\n"))
        return str(path)

    assert load_stack(with_limit("2.5")).rig.speaker_force_limit_n == 2.5
    for bad, message in [("-1", "must be > 0"), ("x", "must be a number")]:
        with pytest.raises(StackError, match=f"rig: speaker_force_limit_n {message}"):
            load_stack(with_limit(bad))


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_a_check_beyond_the_time_limit_is_killed_and_refused(monkeypatch, tmp_path):
    """The backstop behind the size and order limits: a check that hangs (here the child
    sleeps) is killed at the time limit and the file refused; the next check runs normally.
    The check runs in a process of its own: what it runs is pickled to it by name, so the
    stand-ins are library functions (time.sleep, str), not patched methods of the node."""
    import rclpy

    from acld_controller import controller_node

    context = rclpy.Context()
    rclpy.init(context=context)
    monkeypatch.setattr(controller_node, "CONTROLLER_FILE_TIME_LIMIT_S", 0.5)
    node = controller_node.ControllerNode.__new__(controller_node.ControllerNode)
    try:
        rclpy.node.Node.__init__(node, "acld_controller_time_limit", context=context)
        node.dt = 0.005
        node.subscription = node.create_subscription(Vector3Stamped, TIP, lambda _msg: None, SIGNAL_QOS)
        node._sample_waiter = controller_node.SubscriptionWaiter(node, [node.subscription])
        node._checks = controller_node.CheckWorker()
        slow = str(tmp_path / "slow.yaml")
        what = f"controller_file refused: reading and checking {slow}"
        reason = node._off_path(what, time.sleep, 60.0)
        assert reason == f"controller_file refused: reading and checking {slow} took longer than 0.5 s"
        assert node._off_path(what, str, "refused: x checked") == "refused: x checked"
    finally:
        node.close()
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_nodes_started_on_hostile_files_exit_with_one_line(launch, tmp_path):
    """A FIFO as the beam's plant_file or stack, an alias bomb as the controller's
    controller_file: each node refuses to start with exit code 2 and one line, at once."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    bomb = aliased_1500(tmp_path / "alias.yaml")
    cases = [
        (["acld_plant", "beam", "-p", f"plant_file:={fifo}"], "plant file", "is a FIFO"),
        (["acld_plant", "beam", "-p", f"stack:={fifo}"], "stack file", "is a FIFO"),
        (["acld_controller", "hinf", "-p", f"controller_file:={bomb}"], "controller file", "anchors"),
    ]
    for (package, executable, *params), what, cause in cases:
        process = launch(["ros2", "run", package, executable, "--ros-args", *params], name=executable)
        assert process.wait(90.0) == 2, launch.logs()
        text = process.output()
        errors = [line for line in text.splitlines() if line.startswith("error: ")]
        assert len(errors) == 1 and what in errors[0] and cause in errors[0], text
        assert "Traceback" not in text, text
