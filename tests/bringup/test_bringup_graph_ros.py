"""The real graph: Ctrl-C at any moment leaves a readable bag; a child that dies is reported."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
from support import wait_for

from acld_identification import bag

pytestmark = pytest.mark.ros


def _graph(launch, tmp_path, *extra, name="graph"):
    command = [
        "ros2", "run", "acld_bringup", "graph", "--controller", "none", "--signal", "white",
        "--duration", "600", "--bag", str(tmp_path / "session"), *extra,
    ]  # fmt: skip
    return launch(command, name=name)


def _children(tmp_path) -> dict[str, int]:
    """pid of each child node of the graph under test (their command lines name its params file)."""
    marker = str(tmp_path / "session.params.yaml")
    out = subprocess.run(["pgrep", "-a", "-f", marker], capture_output=True, text=True, check=False).stdout
    found = {}
    for line in out.splitlines():
        pid, _, command = line.partition(" ")
        for role, exe in (("beam", "/beam "), ("speaker", "/speaker "), ("recorder", "/record ")):
            if exe in command and "ros2_fallback" not in command and "ros2 run" not in command:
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


@pytest.mark.parametrize("moment", ["starting", "running"])
def test_ctrl_c_stops_the_graph_cleanly_with_a_finalized_bag(launch, tmp_path, moment):
    graph = _graph(launch, tmp_path)
    if moment == "starting":
        # The recorder is up (its bag exists), the beam not yet stepping.
        assert wait_for(lambda: (tmp_path / "session").exists(), 60), graph.output()
    else:
        assert wait_for(lambda: "first step" in _log(tmp_path, "beam"), 60), graph.output()
        # The recorder finds the beam's topics by discovery, which can lag a DDS announcement
        # period: the graph is "running" once tip samples reach the bag.
        assert wait_for(lambda: _recorded_tips(tmp_path / "session") > 100, 60), graph.output()
    # A terminal's Ctrl-C: SIGINT to the foreground group (ros2 run and the graph); the nodes run
    # in their own sessions, so only the graph stops them, in its order.
    graph.signal(signal.SIGINT)
    assert graph.wait(60) == 0, graph.output()
    out = graph.output()
    assert "interrupted" in out and "stopped recorder" in out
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
    graph = _graph(launch, tmp_path)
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
    graph = _graph(launch, tmp_path, "--params-file", str(params))
    code = graph.wait(90)
    out = graph.output()
    assert code == 3, out
    assert "beam exited on its own with code" in out
    assert "stopped recorder" in out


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
    # What graph started is graph_nodes' list (what launch/graph.launch.py starts too): the same
    # nodes and command lines, each node's section of the parameter file its parameters.
    from acld_bringup.graph import SessionOptions, default_params_file, graph_nodes, read_params_file

    options = SessionOptions(bag=tmp_path / "session", law="pd", clock="realtime", duration_s=600.0)
    expected = graph_nodes(options, read_params_file(default_params_file()))
    params_file = tmp_path / "session.params.yaml"
    written = read_params_file(params_file)
    assert {n.name: n.parameters for n in expected} == {
        name: written[name]["ros__parameters"] for name in (n.name for n in expected)
    }
    out = subprocess.run(["pgrep", "-a", "-f", str(params_file)], capture_output=True, text=True).stdout
    for node in expected:
        typed = " ".join(node.command(params_file.resolve())[1:])
        assert any(line.endswith(typed) for line in out.splitlines()), (typed, out)
