"""The README's and docs/ros2-cli.md's ``ros2`` commands, typed as they are written there.

Every ``ros2`` line of their ``bash`` blocks is run through the installed ``ros2`` with the same
arguments by one of the tests below (:data:`TYPED` lists them; a new line in the docs that no
test types fails ``test_every_documented_command_is_typed_by_a_test``), except the lines
:data:`NOT_HERE` names with the reason.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from support import wait_for

import acld_bag as bag

ROS2 = shutil.which("ros2")
pytestmark = [
    pytest.mark.skipif(ROS2 is None, reason="run through `make test` (source ./activate first)"),
    pytest.mark.ros,
]


ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = (ROOT / "README.md", ROOT / "docs" / "ros2-cli.md")

#: Documented commands that cannot run here, with the reason.
NOT_HERE = {
    "ros2 launch": "ros2 launch needs the launch and launch_ros packages (a full ROS 2 install; no "
    "wheels on the package index): the launch file's node list is tested in test_bringup_graph.py",
}


def documented_commands() -> list[str]:
    """The ``ros2`` lines of the ``bash`` blocks of DOCUMENTS: continuations joined, comments
    and the prompt-less shell lines (``source``, ``make``) left out."""
    commands = []
    for document in DOCUMENTS:
        for block in re.findall(r"```bash\n(.*?)```", document.read_text(), flags=re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.split(" #", 1)[0].strip()
                if line.startswith("ros2 "):
                    commands.append(" ".join(line.split()))
    return commands


#: The commands the tests type (each test adds what it runs, as written in the docs).
TYPED: set[str] = set()


def _typed(command: str, cwd, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """A documented line through the installed ``ros2``, split as a shell splits it, run in ``cwd``."""
    TYPED.add(command)
    words = shlex.split(command)
    assert words[0] == "ros2", command
    return subprocess.run(
        [ROS2, *words[1:]], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL, cwd=cwd
    )


def _launch_typed(launch, command: str, cwd, name: str):
    """A documented long-running line (a node, a graph) started with the ``launch`` fixture."""
    TYPED.add(command)
    return launch([ROS2, *shlex.split(command)[1:]], name=name, cwd=cwd)


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ROS2, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL, check=False
    )


def _recorded(path: Path, topic: str) -> int:
    """Messages on ``topic`` in the readable prefix of a bag still being written (0 if none yet)."""
    try:
        return sum(1 for m in bag.BagReader(path, allow_truncated=True).messages() if m.topic == topic)
    except (OSError, ValueError):
        return 0


def test_the_by_hand_session_recorded_with_ros2_bag_record(launch, tmp_path):
    """README: the H-infinity design, then beam, speaker, controller (on that design) and
    ``ros2 bag record -a`` each as typed, and the live parameter commands of the tour."""
    designed = _typed(
        "ros2 run acld_controller design --treatment acld --temperature 20 --out hinf.yaml --json", tmp_path
    )
    assert designed.returncode == 0, designed.stdout + designed.stderr
    json.loads(designed.stdout)
    assert (tmp_path / "hinf.yaml").is_file()
    beam = _launch_typed(launch, "ros2 run acld_plant beam", tmp_path, "beam")
    typed = "ros2 run acld_plant speaker --ros-args -p signal:=white -p amplitude_n:=0.01 -p seed:=4"
    speaker = _launch_typed(launch, typed, tmp_path, "speaker")
    controller = _launch_typed(
        launch,
        "ros2 run acld_controller hinf --ros-args -p controller_file:=hinf.yaml",
        tmp_path,
        "controller",
    )
    bag_path = tmp_path / "tour-by-hand"
    recorder = _launch_typed(launch, "ros2 bag record -a -o tour-by-hand", tmp_path, "record")
    # The README's live commands, from a second shell.
    assert wait_for(lambda: "/acld_beam" in ros2("node", "list").stdout.split(), 60.0), beam.output()
    accepted = ros2("param", "set", "/acld_beam", "temperature_c", "50.0")
    assert accepted.returncode == 0 and accepted.stdout.strip() == "Set parameter successful", accepted.stderr
    refused = ros2("param", "set", "/acld_beam", "temperature_c", "75.0")
    assert refused.returncode == 1 and refused.stderr.startswith("Setting parameter failed: "), refused.stderr
    assert ros2("param", "get", "/acld_beam", "temperature_c").stdout.strip() == "Double value is: 50.0"
    echoed = ros2("topic", "echo", "/diagnostics", "--once")
    assert echoed.returncode == 0, echoed.stderr
    document = next(d for d in yaml.safe_load_all(echoed.stdout) if d is not None)
    # Each node publishes its own array; --once prints the first to arrive, of any of them.
    names = {status["name"] for status in document["status"]}
    assert names and names <= {"acld_beam", "acld_speaker", "acld_controller"}, names
    dumped = yaml.safe_load(ros2("param", "dump", "/acld_beam").stdout)
    assert dumped["/acld_beam"]["ros__parameters"]["temperature_c"] == 50.0
    # Ctrl-C finalizes the bag, once the controller's voltages reach it.
    assert wait_for(lambda: _recorded(bag_path, "/acld/control_voltage") > 0, 90.0), controller.output()
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.output()
    assert "Traceback" not in recorder.output(), recorder.output()
    info = ros2("bag", "info", str(bag_path))
    assert info.returncode == 0, info.stderr
    found = bag.read_info(bag_path)
    assert found.finalized and found.topic("/acld/tip_displacement").message_count > 0
    assert "Topic: /acld/tip_displacement | Type: geometry_msgs/msg/Vector3Stamped | Count: " in info.stdout
    assert speaker.alive() and beam.alive() and controller.alive(), controller.output()
    assert found.topic("/acld/control_voltage").message_count > 0


def test_the_live_swap_and_the_recorded_bag_as_typed(launch, tmp_path):
    """README "A live swap on the wall clock": the graph, the law set to each value the README
    names, an unknown law refused with its reason, the diagnostics once; then ``ros2 bag info``
    on the bag the graph recorded."""
    (tmp_path / "results").mkdir()
    graph = _launch_typed(
        launch,
        "ros2 run acld_bringup graph --clock realtime --duration 60 --bag results/tour-swap",
        tmp_path,
        "graph",
    )
    assert wait_for(lambda: "/acld_controller" in ros2("node", "list").stdout.split(), 90.0), graph.output()
    # The values the README names. A bare `off` is YAML's false for `ros2 param set` (rclpy's
    # rule, as in ros2cli): the string needs its quotes.
    for typed_law, law in (("pd", "pd"), ("hinf", "hinf"), ("\"'off'\"", "off"), ("pd", "pd")):
        typed = _typed(f"ros2 param set /acld_controller controller {typed_law}", tmp_path)
        assert typed.returncode == 0, typed.stdout + typed.stderr
        assert typed.stdout.strip() == "Set parameter successful"
        got = _typed("ros2 param get /acld_controller controller", tmp_path)
        assert got.stdout.strip() == f"String value is: {law}", got.stdout + got.stderr
    refused = _typed("ros2 param set /acld_controller controller lqr", tmp_path)
    assert refused.returncode == 1 and refused.stderr.startswith("Setting parameter failed: "), refused.stderr
    assert "lqr" in refused.stderr, refused.stderr
    assert (
        _typed("ros2 param get /acld_controller controller", tmp_path).stdout.strip() == "String value is: pd"
    )
    echoed = _typed("ros2 topic echo /diagnostics --once", tmp_path)
    assert echoed.returncode == 0, echoed.stderr
    document = next(d for d in yaml.safe_load_all(echoed.stdout) if d is not None)
    assert document["status"][0]["name"].startswith("acld_")
    path = tmp_path / "results" / "tour-swap"
    assert wait_for(lambda: any(path.glob("*.mcap")), 30.0), graph.output()
    graph.signal(signal.SIGINT)
    assert graph.wait(60.0) == 0, graph.output()
    info = _typed("ros2 bag info results/tour-swap", tmp_path)
    assert info.returncode == 0, info.stdout + info.stderr
    found = bag.read_info(path)
    assert found.finalized
    tips = found.topic("/acld/tip_displacement").message_count
    assert tips > 0
    assert (
        f"Topic: /acld/tip_displacement | Type: geometry_msgs/msg/Vector3Stamped | Count: {tips} "
        in info.stdout
    )
    assert f"Messages:          {found.message_count}" in info.stdout, info.stdout


def test_the_tour_sessions_as_typed(tmp_path):
    """README: the model, a lockstep session of the whole graph and its ``bag info``, then the
    identification session, the fit from its bag and the design from the fit."""
    model = _typed("ros2 run acld_plant model --treatment acld --temperature 20 --json", tmp_path)
    assert model.returncode == 0, model.stderr
    json.loads(model.stdout)
    (tmp_path / "results").mkdir()
    session = _typed(
        "ros2 run acld_bringup graph --treatment acld --controller hinf --signal white --duration 10 "
        "--bag results/tour-hinf",
        tmp_path,
    )
    assert session.returncode == 0, session.stdout + session.stderr
    info = _typed("ros2 bag info results/tour-hinf", tmp_path)
    assert info.returncode == 0, info.stdout + info.stderr
    recorded = bag.read_info(tmp_path / "results" / "tour-hinf")
    # 10 s of sim time at 200 Hz: every tip sample recorded and no more (the beam takes exactly
    # duration / dt steps), the file's summary printed.
    assert recorded.topic("/acld/tip_displacement").message_count == 2000
    assert f"Messages:          {recorded.message_count}" in info.stdout
    ident = _typed(
        "ros2 run acld_bringup graph --controller none --excitation 40 --signal white --duration 20 "
        "--bag results/tour-ident",
        tmp_path,
    )
    assert ident.returncode == 0, ident.stdout + ident.stderr
    fit = _typed("ros2 run acld_identification era results/tour-ident --out plant.yaml --json", tmp_path)
    assert fit.returncode == 0, fit.stdout + fit.stderr
    json.loads(fit.stdout)
    redesign = _typed("ros2 run acld_controller design --plant plant.yaml --out from-data.yaml", tmp_path)
    assert redesign.returncode == 0, redesign.stdout + redesign.stderr
    assert (tmp_path / "from-data.yaml").is_file()


def test_the_reindex_of_a_killed_recording_as_typed(tmp_path):
    """docs/ros2-cli.md: ``ros2 bag reindex`` on a bag as a SIGKILLed recorder leaves it (its
    file copied while the writer held a chunk open, no metadata.yaml), then ``ros2 bag info``."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    live = tmp_path / "live" / "killed"
    writer = bag.BagWriter(live, chunk_period_s=60.0)
    writer.add_topic("/acld/tip_displacement", "geometry_msgs/msg/Vector3Stamped")
    for k in range(1, 301):
        msg = Vector3Stamped()
        msg.header.stamp.nanosec = 5_000_000 * (k % 200)
        msg.header.stamp.sec = k // 200
        writer.write("/acld/tip_displacement", serialize_message(msg), 1_000_000_000 + 5_000_000 * k)
        if k == 200:
            writer.flush()  # the chunk on disk; the 100 after it stay in the open chunk
    (tmp_path / "results" / "killed").mkdir(parents=True)
    shutil.copyfile(live / "killed_0.mcap", tmp_path / "results" / "killed" / "killed_0.mcap")
    writer.close()
    done = _typed("ros2 bag reindex results/killed", tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("reindexed results/killed: recovered 200 messages"), done.stdout
    info = _typed("ros2 bag info results/killed", tmp_path)
    assert info.returncode == 0 and "Messages:          200\n" in info.stdout, info.stdout + info.stderr


def test_every_documented_command_is_typed_by_a_test():
    """Run after the tests above (file order): each ``ros2`` line of the docs was typed by one
    of them, or is one NOT_HERE explains. Run alone, it checks the parser and says it skipped."""
    documented = documented_commands()
    assert "ros2 param set /acld_controller controller pd" in documented  # the parser finds them
    assert "ros2 bag info results/tour-hinf" in documented
    untyped = [
        c for c in documented if c not in TYPED and not any(c.startswith(prefix) for prefix in NOT_HERE)
    ]
    if not TYPED:
        pytest.skip("the typing tests of this file did not run in this session (they fill TYPED)")
    assert untyped == [], f"documented but typed by no test: {untyped}"
