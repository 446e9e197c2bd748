"""The real graph: Ctrl-C at any moment leaves a readable bag; a child that dies is reported;
composed and one process per node, a lockstep session records the same messages, exactly
duration / dt of each signal.

The fault tests (a child killed, a child that cannot start) run one process per node, the
arrangement they are about; the others run the default, composed graph, or both.
"""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
from support import wait_for

import acld_bag as bag
from acld_core.contract import APPLIED_VOLTAGE_TOPIC, SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC

pytestmark = pytest.mark.ros


def _graph(launch, tmp_path, *extra, name="graph"):
    command = [
        "ros2", "run", "acld_bringup", "graph", "--controller", "none", "--signal", "white",
        "--duration", "600", "--bag", str(tmp_path / "session"), *extra,
    ]  # fmt: skip
    return launch(command, name=name)


def _children(tmp_path) -> dict[str, int]:
    """pid of each child of the graph under test (their command lines name its params file)."""
    marker = str(tmp_path / "session.params.yaml")
    out = subprocess.run(["pgrep", "-a", "-f", marker], capture_output=True, text=True, check=False).stdout
    found = {}
    children = (
        ("beam", "/beam "),
        ("speaker", "/speaker "),
        ("recorder", "/record "),
        ("compose", "/compose "),
    )
    for line in out.splitlines():
        pid, _, command = line.partition(" ")
        for role, exe in children:
            if exe in command and "acld_ros2cli" not in command and "ros2 run" not in command:
                found[role] = int(pid)
    return found


def _log(tmp_path, role: str) -> str:
    path = tmp_path / "session.logs" / f"{role}.log"
    return path.read_text(errors="replace") if path.exists() else ""


def _recorded_tips(path) -> int:
    """Tip samples in the readable prefix of a bag still being written (0 if none yet)."""
    try:
        reader = bag.BagReader(path, allow_truncated=True)
        return sum(1 for message in reader.messages() if message.topic == "/acld/tip_displacement")
    except (OSError, ValueError):
        return 0


def _read(path):
    reader = bag.BagReader(path)
    counts: dict[str, int] = {}
    for message in reader.messages():
        counts[message.topic] = counts.get(message.topic, 0) + 1
    return reader.info, counts


@pytest.mark.parametrize(
    ("moment", "arrangement"),
    [("starting", "--process-per-node"), ("running", "--process-per-node"), ("running", "composed")],
)
def test_ctrl_c_stops_the_graph_cleanly_with_a_finalized_bag(launch, tmp_path, moment, arrangement):
    composed = arrangement == "composed"
    graph = _graph(launch, tmp_path, *(() if composed else (arrangement,)))
    beam_log = "compose" if composed else "beam"
    if moment == "starting":
        # The recorder is up (its bag exists), the beam not yet stepping.
        assert wait_for(lambda: (tmp_path / "session").exists(), 60), graph.output()
    else:
        assert wait_for(lambda: "first step" in _log(tmp_path, beam_log), 60), graph.output()
        # The recorder finds the beam's topics by discovery, which can lag a DDS announcement
        # period: the graph is "running" once tip samples reach the bag.
        assert wait_for(lambda: _recorded_tips(tmp_path / "session") > 100, 60), graph.output()
    # A terminal's Ctrl-C: SIGINT to the foreground group (ros2 run and the graph); the nodes run
    # in their own sessions, so only the graph stops them, in its order.
    graph.signal(signal.SIGINT)
    assert graph.wait(60) == 0, graph.output()
    out = graph.output()
    assert "interrupted" in out and ("stopped compose" if composed else "stopped recorder") in out
    if "stopped beam" in out:
        assert out.index("stopped beam") < out.index("stopped recorder")
    info, counts = _read(tmp_path / "session")
    assert info.finalized
    if moment == "running":
        # Seconds of lockstep at 200 Hz: every tip sample has its /clock tick.
        assert counts["/acld/tip_displacement"] > 100
        # The recorder may match /clock and the tip topic a few steps apart (each by its own
        # discovery), so compare the two over the window both cover.
        recorded = list(bag.BagReader(tmp_path / "session").messages())
        stamps = {
            topic: [m.publish_time_ns for m in recorded if m.topic == topic]
            for topic in ("/clock", "/acld/tip_displacement")
        }
        low = max(min(v) for v in stamps.values())
        high = min(max(v) for v in stamps.values())
        inside = [sum(1 for t in v if low <= t <= high) for v in stamps.values()]
        assert abs(inside[0] - inside[1]) <= 1, inside
    assert not _children(tmp_path)  # no node left behind


def test_a_crashed_child_is_reported_and_the_graph_stops_with_a_readable_bag(launch, tmp_path):
    graph = _graph(launch, tmp_path, "--process-per-node")
    assert wait_for(lambda: "starting beam" in graph.output(), 60), graph.output()
    assert wait_for(lambda: "speaker" in _children(tmp_path) and "beam" in _children(tmp_path), 30)
    assert wait_for(lambda: "first step" in _log(tmp_path, "beam"), 60), _log(tmp_path, "beam")
    assert wait_for(lambda: _recorded_tips(tmp_path / "session") > 50, 60), graph.output()
    os.kill(_children(tmp_path)["speaker"], signal.SIGKILL)
    code = graph.wait(60)
    out = graph.output()
    assert code == 3, out
    assert "speaker exited on its own with code" in out
    assert out.index("stopped beam") < out.index("stopped recorder")
    info, counts = _read(tmp_path / "session")
    assert info.finalized and counts["/acld/tip_displacement"] > 50


def test_a_child_that_cannot_start_is_reported_with_its_exit_code(launch, tmp_path):
    params = tmp_path / "base.yaml"
    params.write_text("acld_beam:\n  ros__parameters:\n    n_elements: 0\n")
    graph = _graph(launch, tmp_path, "--params-file", str(params), "--process-per-node")
    code = graph.wait(90)
    out = graph.output()
    assert code == 3, out
    assert "beam exited on its own with code" in out
    assert "stopped recorder" in out


def test_a_container_whose_node_cannot_start_exits_with_its_reason(launch, tmp_path):
    """Composed, a node refused at start stops the whole container: exit code 2, the node's
    one line in its log, the nodes made before it destroyed (the recorder's bag finalized)."""
    params = tmp_path / "base.yaml"
    params.write_text("acld_beam:\n  ros__parameters:\n    n_elements: 0\n")
    graph = _graph(launch, tmp_path, "--params-file", str(params))
    code = graph.wait(90)
    out = graph.output()
    assert code == 3, out
    assert "compose exited on its own with code 2" in out
    assert "error: acld_beam: Invalid parameter value (0)" in _log(tmp_path, "compose")
    info, _ = _read(tmp_path / "session")
    assert info.finalized


#: The signals of a session and /clock: every message is a pure function of the seeds.
SIGNAL_TOPICS = ("/clock", TIP_TOPIC, VOLTAGE_TOPIC, SPEAKER_TOPIC, APPLIED_VOLTAGE_TOPIC)


def _signal_messages(path) -> dict[str, list[bytes]]:
    """The serialized messages of each signal topic in publication order (stamps included)."""
    messages: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in SIGNAL_TOPICS}
    for message in bag.BagReader(path).messages():
        if message.topic in messages:
            messages[message.topic].append((message.publish_time_ns, bytes(message.data)))
    return {topic: [data for _, data in sorted(entries)] for topic, entries in messages.items()}


def test_composed_and_process_per_node_record_the_same_lockstep_session(launch, tmp_path):
    """The same seeds give the same bag either way: every message of every signal topic equal,
    byte for byte (stamps included), and exactly duration / dt of each (the beam takes that many
    steps and no more, however late the stop comes)."""
    duration_s, dt = 1.5, 0.005
    bags = {}
    for arrangement in ("composed", "--process-per-node"):
        path = tmp_path / arrangement.strip("-")
        command = [
            "ros2", "run", "acld_bringup", "graph", "--clock", "lockstep", "--duration", f"{duration_s}",
            "--controller", "hinf", "--signal", "white", "--bag", str(path),
            *(() if arrangement == "composed" else (arrangement,)),
        ]  # fmt: skip
        graph = launch(command, name=f"graph-{arrangement.strip('-')}")
        assert graph.wait(180) == 0, graph.output()
        bags[arrangement] = _signal_messages(path)
    composed, separate = bags["composed"], bags["--process-per-node"]
    samples = round(duration_s / dt)
    for topic in SIGNAL_TOPICS:
        assert len(composed[topic]) == samples, (topic, len(composed[topic]))
        assert composed[topic] == separate[topic], topic
    # Not a constant: the controller answered with voltages that vary from sample to sample.
    assert len(set(composed[VOLTAGE_TOPIC])) == samples


def test_every_node_names_its_executor_in_its_diagnostics(launch, tmp_path, ros):
    """Realtime graph with a PD: the beam, the speaker and the controller run on the executor
    of acld_ros.spin.make_executor (the events executor where this rclpy has it) and say so on
    /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from acld_ros.spin import EXECUTOR_KINDS, executor_kind

    graph = launch(
        ["ros2", "run", "acld_bringup", "graph", "--controller", "pd", "--clock", "realtime",
         "--signal", "white", "--duration", "600", "--bag", str(tmp_path / "session")],
        name="graph-pd",
    )  # fmt: skip
    seen: dict[str, str] = {}

    def on_diagnostics(message) -> None:
        for status in message.status:
            seen[status.name] = next((v.value for v in status.values if v.key == "executor"), "")

    ros.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    nodes = ("acld_beam", "acld_speaker", "acld_controller")
    assert ros.spin_until(lambda: all(n in seen for n in nodes), 90), (seen, graph.output())
    assert all(seen[n] in EXECUTOR_KINDS for n in nodes), seen
    assert all(seen[n] == executor_kind() for n in nodes), seen
    # What graph started is graph_container's command (what launch/graph.launch.py starts too),
    # its nodes graph_nodes' list, each node's section of the parameter file its parameters.
    from acld_bringup.graph_plan import (
        SessionOptions,
        default_params_file,
        graph_container,
        graph_nodes,
        read_params_file,
    )

    options = SessionOptions(bag=tmp_path / "session", law="pd", clock="realtime", duration_s=600.0)
    base = read_params_file(default_params_file())
    expected = graph_nodes(options, base)
    params_file = tmp_path / "session.params.yaml"
    written = read_params_file(params_file)
    assert {n.name: n.parameters for n in expected} == {
        name: written[name]["ros__parameters"] for name in (n.name for n in expected)
    }
    out = subprocess.run(["pgrep", "-a", "-f", str(params_file)], capture_output=True, text=True).stdout
    typed = " ".join(graph_container(options, base).command(params_file.resolve())[1:])
    assert any(line.endswith(typed) for line in out.splitlines()), (typed, out)


def test_a_supervisor_that_joins_after_the_last_step_still_learns_the_session_ended(launch):
    """A container's beam waits for the session's readers, not for the supervisor: with a
    recorder and a speaker matched fast, it took all its steps before the supervisor's monitor
    was matched, the monitor never saw the last applied voltage, and the graph waited for good.
    The beam's latched /acld/lockstep_done reaches a monitor matched later."""
    from acld_bringup.graph_monitor import GraphMonitor

    beam = launch(
        ["ros2", "run", "acld_plant", "beam", "--ros-args", "-p", "clock:=lockstep",
         "-p", "lockstep_duration_s:=0.5", "-p", "use_sim_time:=true"],
        name="beam",
    )  # fmt: skip
    assert wait_for(lambda: "steps done" in beam.output() or not beam.alive(), 60.0), beam.output()
    assert "lockstep: 100 steps done (0.5 s)" in beam.output()
    monitor = GraphMonitor(lockstep=True)
    try:
        assert wait_for(lambda: monitor.finished_s is not None, 20.0), "the monitor never learned of the end"
        assert monitor.finished_s == pytest.approx(0.5)
        assert monitor.stepped_s == 0.0  # the applied voltages went by before it was matched
    finally:
        monitor.close()
