"""Graph supervisor core (no ROS): parameter file, start and stop order, a dying child, Ctrl-C."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest
from support import wait_for

from acld_bringup import graph, graph_plan, graph_supervisor, progress
from acld_bringup.errors import GraphError
from acld_plant.beam_parameters import SPECS as BEAM_SPECS


def test_parameter_file_has_a_section_per_node_with_the_options(tmp_path):
    options = graph_plan.SessionOptions(
        bag=tmp_path / "s1",
        treatment="acpcld",
        temperature_c=50.0,
        stack="stiff",
        law="pd",
        signal="sine",
        controller_file="designs/acpcld.yaml",
        overrides={"acld_speaker": {"frequency_hz": 6.8}, "acld_beam": {"seed": 3}},
    )
    doc = graph_plan.session_parameters(options)
    assert set(doc) == {"acld_beam", "acld_speaker", "acld_recorder", "acld_controller"}
    beam = doc["acld_beam"]["ros__parameters"]
    assert beam["treatment"] == "acpcld" and beam["temperature_c"] == 50.0 and beam["stack"] == "stiff"
    assert beam["clock"] == "lockstep" and beam["seed"] == 3
    assert beam["lockstep_wait_for"] == "control_voltage,speaker"
    assert beam["lockstep_wait_subscribers"] == 2  # the controller and the recorder take the samples
    assert "use_sim_time" not in beam  # the beam owns the clock
    controller = doc["acld_controller"]["ros__parameters"]
    assert controller["controller"] == "pd" and controller["controller_file"] == "designs/acpcld.yaml"
    assert controller["use_sim_time"] is True
    assert doc["acld_speaker"]["ros__parameters"] == {
        "signal": "sine",
        "frequency_hz": 6.8,
        "use_sim_time": True,
        "lockstep_wait_subscribers": 2,  # it publishes once both takers are known
    }
    assert controller["lockstep_wait_subscribers"] == 1  # the recorder, besides itself
    assert doc["acld_recorder"]["ros__parameters"]["output"] == str(tmp_path / "s1")
    path = graph_plan.write_params_file(graph_plan.params_path_for(options.bag), doc)
    assert path.name == "s1.params.yaml"
    assert graph_plan.read_params_file(path) == doc


def test_lockstep_beam_waits_for_every_node_that_takes_the_laser_samples(tmp_path):
    identification = graph_plan.SessionOptions(
        bag=tmp_path / "id", law=None, excitation_v=2.0, identifier=True
    )
    beam = graph_plan.session_parameters(identification)["acld_beam"]["ros__parameters"]
    assert beam["lockstep_wait_for"] == "control_voltage,speaker"  # the excitation drives the voltage
    assert beam["lockstep_wait_subscribers"] == 2  # recorder and identifier; no controller
    doc = graph_plan.session_parameters(identification)
    assert doc["acld_excitation"]["ros__parameters"]["lockstep_wait_subscribers"] == 2
    assert doc["acld_speaker"]["ros__parameters"]["lockstep_wait_subscribers"] == 2
    open_loop = graph_plan.SessionOptions(bag=tmp_path / "ol", law=None)
    doc = graph_plan.session_parameters(open_loop)
    beam = doc["acld_beam"]["ros__parameters"]
    assert beam["lockstep_wait_for"] == "speaker" and beam["lockstep_wait_subscribers"] == 1
    assert doc["acld_speaker"]["ros__parameters"]["lockstep_wait_subscribers"] == 1


def test_realtime_session_has_no_sim_time_and_identification_has_excitation_not_controller(tmp_path):
    options = graph_plan.SessionOptions(bag=tmp_path / "id", law=None, excitation_v=2.0, clock="realtime")
    assert options.roles == ("recorder", "excitation", "speaker", "beam")
    doc = graph_plan.session_parameters(options)
    assert "acld_controller" not in doc
    assert doc["acld_excitation"]["ros__parameters"] == {"amplitude_v": 2.0, "use_sim_time": False}
    assert "lockstep_wait_for" not in doc["acld_beam"]["ros__parameters"]
    for node in ("acld_beam", "acld_speaker", "acld_excitation"):
        assert "lockstep_wait_subscribers" not in doc[node]["ros__parameters"]  # wall clock: no wait


def test_base_file_supplies_defaults_and_options_win(tmp_path):
    base_path = tmp_path / "base.yaml"
    base_path.write_text(
        "acld_beam:\n  ros__parameters:\n    temperature_c: 35.0\n    sensor_noise_m: 1.0e-5\n"
        "acld_speaker:\n  ros__parameters:\n    amplitude_n: 0.2\n"
    )
    base = graph_plan.read_params_file(base_path)
    doc = graph_plan.session_parameters(
        graph_plan.SessionOptions(bag=tmp_path / "b", temperature_c=20.0), base
    )
    assert doc["acld_beam"]["ros__parameters"]["temperature_c"] == 20.0
    assert doc["acld_beam"]["ros__parameters"]["sensor_noise_m"] == 1e-5
    assert doc["acld_speaker"]["ros__parameters"]["amplitude_n"] == 0.2
    assert base["acld_beam"]["ros__parameters"]["temperature_c"] == 35.0  # the base is not modified


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"treatment": "foam"}, "treatment"),
        ({"law": "no law!"}, "law"),
        ({"signal": "square"}, "signal"),
        ({"clock": "fast"}, "clock"),
        ({"duration_s": 0.0}, "duration_s"),
        ({"temperature_c": float("nan")}, "temperature_c"),
        ({"swaps": ((20.0, "pd"),), "duration_s": 10.0}, "swap time"),
        ({"swaps": ((2.0, "9lqr"),)}, "swap law"),
        ({"swaps": ((2.0, "pd"),), "law": None}, "swaps need a controller"),
        ({"changes": ((12.0, "acld_speaker", "signal", "sine"),), "duration_s": 10.0}, "change time"),
    ],
)
def test_bad_options_are_refused_naming_the_argument(tmp_path, kwargs, word):
    with pytest.raises(GraphError, match=word):
        graph_plan.SessionOptions(bag=tmp_path / "x", **kwargs)


def test_the_graph_takes_the_temperatures_the_beam_takes(tmp_path):
    # The session is refused before any child starts exactly where the beam would refuse it.
    spec = BEAM_SPECS["temperature_c"]
    assert (spec.low, spec.high) == (10.0, 60.0)
    for temperature in (spec.low, 35.0, spec.high):
        options = graph_plan.SessionOptions(bag=tmp_path / "ok", temperature_c=temperature)
        assert options.temperature_c == temperature
        assert spec.check(temperature) is None
    for temperature in (spec.low - 0.5, spec.high + 0.5, -40.0, 100.0):
        assert spec.check(temperature) is not None
        with pytest.raises(GraphError, match=r"temperature_c must lie in \[10, 60\] C \(the beam's range\)"):
            graph_plan.SessionOptions(bag=tmp_path / "no", temperature_c=temperature)


def test_live_changes_parse_from_the_command_line():
    assert graph.parse_change("10:acld_speaker:signal:sine") == (10.0, "acld_speaker", "signal", "sine")
    assert graph.parse_change("2.5:acld_beam:temperature_c:50.0") == (2.5, "acld_beam", "temperature_c", 50.0)
    assert graph.parse_swap("5:pd") == (5.0, "pd")
    with pytest.raises(GraphError, match="T:NODE:PARAM:VALUE"):
        graph.parse_change("10:acld_speaker:signal")


def test_bad_parameter_files_are_refused(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("acld_beam:\n  treatment: acld\n")
    with pytest.raises(GraphError, match="ros__parameters"):
        graph_plan.read_params_file(path)
    path.write_text("- a\n- b\n")
    with pytest.raises(GraphError, match="mapping"):
        graph_plan.read_params_file(path)
    with pytest.raises(GraphError, match="cannot read"):
        graph_plan.read_params_file(tmp_path / "missing.yaml")


def test_stop_order_puts_the_actuator_source_first_and_the_recorder_last():
    roles = ["recorder", "controller", "speaker", "beam", "identifier"]
    order = graph_plan.stop_sequence(roles)
    assert order[0] == "controller" and order[-1] == "recorder"
    assert order.index("beam") < order.index("recorder")
    assert graph_plan.start_sequence(roles) == ["recorder", "identifier", "controller", "speaker", "beam"]
    with pytest.raises(GraphError, match="unknown roles"):
        graph_plan.start_sequence(["recorder", "laser"])


def test_child_commands_use_ros2_run_with_the_one_parameter_file(tmp_path):
    command = graph_plan.child_command("controller", tmp_path / "p.yaml")
    assert command[:4] == ["ros2", "run", "acld_controller", "hinf"]
    assert command[-2:] == ["--params-file", str(tmp_path / "p.yaml")]
    assert graph_plan.child_command("excitation", "p.yaml")[:5] == [
        "ros2",
        "run",
        "acld_bringup",
        "graph",
        "excite",
    ]


# A fake child: records when it got SIGINT, exits 0 on it (or exits with CODE after DELAY s).
FAKE = textwrap.dedent(
    """
    import signal, sys, time
    role, log, code, delay = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    def stop(*_):
        with open(log, "a") as f:
            f.write(f"{role} {time.monotonic():.6f}\\n")
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    print("ready", flush=True)
    start = time.monotonic()
    while True:
        time.sleep(0.01)
        if delay >= 0 and time.monotonic() - start > delay:
            print(f"{role} failing on purpose", flush=True)
            sys.exit(code)
    """
)


def _fake_commands(tmp_path, fail: str | None = None, code: int = 0, delay: float = -1.0):
    script = tmp_path / "fake.py"
    script.write_text(FAKE)
    log = tmp_path / "stops.log"
    roles = ["recorder", "controller", "speaker", "beam"]
    return (
        {
            role: [sys.executable, str(script), role, str(log), str(code), str(delay if role == fail else -1)]
            for role in roles
        },
        log,
    )


def _stop_order(log) -> list[str]:
    lines = [line.split() for line in log.read_text().splitlines()]
    return [role for role, _ in sorted(lines, key=lambda item: float(item[1]))]


def test_a_child_that_dies_is_reported_with_its_exit_code_and_the_rest_stop_in_safe_order(tmp_path):
    commands, log = _fake_commands(tmp_path, fail="speaker", code=7, delay=0.5)
    events: list[str] = []
    calls: list[str] = []
    supervisor = graph_supervisor.Supervisor(
        commands, tmp_path / "logs", on_event=events.append, before_stop=lambda: calls.append("off")
    )
    assert supervisor.start() is None
    outcome = supervisor.watch(done=lambda: False)
    assert outcome.reason == "child_died" and outcome.failed == "speaker" and outcome.failed_code == 7
    assert outcome.exit_status == graph_plan.EXIT_CHILD_DIED
    assert any("speaker exited on its own with code 7" in e for e in events)
    assert any("speaker failing on purpose" in e for e in events)  # its last log lines
    assert calls == ["off"]  # the controller was switched off before anything stopped
    assert _stop_order(log) == ["controller", "beam", "recorder"]
    assert outcome.stop_sequence == ["controller", "speaker", "beam", "recorder"]
    assert outcome.exit_codes == {"controller": 0, "speaker": 7, "beam": 0, "recorder": 0}


def test_interrupt_stops_every_child_controller_first_recorder_last(tmp_path):
    commands, log = _fake_commands(tmp_path)
    supervisor = graph_supervisor.Supervisor(commands, tmp_path / "logs", on_event=lambda _: None)
    supervisor.start()
    start = time.monotonic()
    outcome = supervisor.watch(
        done=lambda: time.monotonic() - start > 0.5 and (supervisor.interrupt() or False)
    )
    assert outcome.reason == "interrupted"
    assert _stop_order(log) == ["controller", "speaker", "beam", "recorder"]
    assert all(code == 0 for code in outcome.exit_codes.values())
    assert all(child.poll() is not None for child in supervisor.children.values())


def test_lockstep_stops_the_beam_first_and_gives_the_recorder_time_before_the_rest(tmp_path):
    commands, log = _fake_commands(tmp_path)
    calls: list[str] = []
    supervisor = graph_supervisor.Supervisor(
        commands,
        tmp_path / "logs",
        on_event=lambda _: None,
        before_stop=lambda: calls.append("off"),
        lockstep_drain_s=0.6,
    )
    supervisor.start()
    # Stop once every fake child has installed its SIGINT handler (it says so).
    assert wait_for(lambda: all("ready" in c.tail() for c in supervisor.children.values()), timeout_s=30.0)
    outcome = supervisor.stop()
    assert calls == ["off"]  # the controller is switched to off (0 V) before anything stops
    assert outcome.stop_sequence == ["beam", "controller", "speaker", "recorder"]
    assert _stop_order(log) == ["beam", "controller", "speaker", "recorder"]
    stopped = {line.split()[0]: float(line.split()[1]) for line in log.read_text().splitlines()}
    assert stopped["controller"] - stopped["beam"] >= 0.6  # the drain: sim time stands still
    assert graph_plan.stop_sequence(["recorder", "controller", "beam"], lockstep=True) == [
        "beam",
        "controller",
        "recorder",
    ]


def test_a_child_that_ignores_sigint_is_terminated(tmp_path):
    stubborn = tmp_path / "stubborn.py"
    stubborn.write_text(
        "import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nprint('ignoring', flush=True)\n"
        "time.sleep(60)\n"
    )
    supervisor = graph_supervisor.Supervisor(
        {"beam": [sys.executable, str(stubborn)]}, tmp_path / "logs", grace_s=0.3, on_event=lambda _: None
    )
    supervisor.start()
    assert wait_for(lambda: "ignoring" in supervisor.children["beam"].tail(), timeout_s=30.0)
    outcome = supervisor.stop()
    assert outcome.exit_codes["beam"] == -15  # SIGTERM after the SIGINT grace


def test_children_get_sigterm_when_the_supervisor_is_killed(tmp_path):
    """A supervisor killed before it could stop its children (SIGKILL runs no handler) leaves
    none behind: each child, in a session of its own, gets SIGTERM (a recorder can still
    finalize its bag) instead of living on."""
    child = tmp_path / "child.py"
    child.write_text(
        textwrap.dedent(
            """
            import os, signal, sys, time
            def on_term(*_):
                open(sys.argv[1], "w").write(f"terminated {os.getpid()}")
                sys.exit(0)
            signal.signal(signal.SIGTERM, on_term)
            print("ready", flush=True)
            end = time.monotonic() + 60
            while time.monotonic() < end:
                time.sleep(0.05)
            """
        )
    )
    parent = tmp_path / "parent.py"
    parent.write_text(
        textwrap.dedent(
            f"""
            import sys, time
            from acld_bringup.graph_supervisor import Supervisor
            supervisor = Supervisor(
                {{"recorder": [sys.executable, {str(child)!r}, {str(tmp_path / "out")!r}]}},
                {str(tmp_path / "logs")!r},
                on_event=lambda _: None,
            )
            supervisor.start()
            end = time.monotonic() + 30
            while "ready" not in supervisor.children["recorder"].tail() and time.monotonic() < end:
                time.sleep(0.05)
            print("child", supervisor.children["recorder"].popen.pid, flush=True)
            time.sleep(60)
            """
        )
    )
    env = {**__import__("os").environ, "PYTHONPATH": ":".join(sys.path)}
    process = subprocess.Popen(
        [sys.executable, str(parent)], stdout=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    child_pid = None
    try:
        line = process.stdout.readline()  # bounded: the parent prints within its 30 s wait
        assert line.startswith("child "), line
        child_pid = int(line.split()[1])
        process.kill()
        process.wait(10)
        out = tmp_path / "out"
        assert wait_for(lambda: out.exists() and out.read_text().startswith("terminated"), timeout_s=30.0)
        assert out.read_text() == f"terminated {child_pid}"  # the child itself, not a wrapper
        assert wait_for(lambda: not _alive(child_pid), timeout_s=30.0)
    finally:
        process.kill()
        process.wait(10)
        if child_pid is not None and _alive(child_pid):
            __import__("os").kill(child_pid, 9)


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a running (not zombie) process."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_graph_command_refuses_bad_options_with_status_2(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from acld_bringup.graph import main; sys.exit(main())",
            "--duration",
            "-1",
            "--bag",
            str(tmp_path / "b"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        env={**__import__("os").environ, "PYTHONPATH": ":".join(sys.path)},
    )
    assert result.returncode == 2 and "duration_s" in result.stderr
    assert not (tmp_path / "b").exists()


def test_the_parameter_template_names_the_real_nodes_and_is_applied_under_the_options(tmp_path):
    from pathlib import Path

    template = Path(graph.__file__).resolve().parents[1] / "config" / "graph.yaml"
    base = graph_plan.read_params_file(template)
    nodes = {node for _, _, node in graph_plan.EXECUTABLES.values()}
    assert set(base) <= nodes
    doc = graph_plan.session_parameters(
        graph_plan.SessionOptions(bag=tmp_path / "t", temperature_c=50.0), base
    )
    beam = doc["acld_beam"]["ros__parameters"]
    assert (
        beam["temperature_c"] == 50.0
        and beam["voltage_limit_v"] == base["acld_beam"]["ros__parameters"]["voltage_limit_v"]
    )


# ---------------------------------------------------------------------------------------------
# The node list both launchers start: graph_nodes (graph and launch/graph.launch.py)

LAUNCH_FILE = graph.Path(graph.__file__).resolve().parents[1] / "launch" / "graph.launch.py"


def test_graph_nodes_are_the_roles_with_their_parameter_file_sections(tmp_path):
    base = {"acld_beam": {"ros__parameters": {"seed": 7}}, "acld_other": {"ros__parameters": {"x": 1}}}
    options = graph_plan.SessionOptions(bag=tmp_path / "s", law=None, excitation_v=2.0, identifier=True)
    nodes = graph_plan.graph_nodes(options, base)
    assert [n.role for n in nodes] == list(options.roles)
    document = graph_plan.session_parameters(options, base)
    for node in nodes:
        assert (node.package, node.executable, node.name) == graph_plan.EXECUTABLES[node.role]
        assert node.parameters == document[node.name]["ros__parameters"]
        assert node.command("p.yaml") == graph_plan.child_command(node.role, "p.yaml")
    excitation = next(n for n in nodes if n.role == "excitation")
    assert excitation.arguments == ("excite",) and excitation.parameters["amplitude_v"] == 2.0
    assert next(n for n in nodes if n.role == "beam").parameters["seed"] == 7


def test_launch_arguments_and_presets_give_the_graph_options(tmp_path):
    options, _ = graph.options_from_launch_arguments(
        {"preset": "realtime_pd", "temperature": "35.0", "bag": str(tmp_path / "b")}
    )
    assert (options.clock, options.law, options.temperature_c, options.bag) == (
        "realtime",
        "pd",
        35.0,
        tmp_path / "b",
    )
    identification, _ = graph.options_from_launch_arguments({"preset": "identification", "bag": "x"})
    assert identification.roles == ("recorder", "identifier", "excitation", "speaker", "beam")
    assert identification.excitation_v == 2.0
    live, _ = graph.options_from_launch_arguments({"preset": "live_view", "foxglove": "9000", "bag": "x"})
    assert live.foxglove_port == 9000 and live.clock == "realtime"
    defaults, _ = graph.options_from_launch_arguments({"bag": "x"})
    assert defaults == graph_plan.SessionOptions(bag=graph.Path("x"))
    for values, message in (
        ({"preset": "nope"}, "no launch preset 'nope' \\(known: identification, live_view"),
        ({"temperature": "warm"}, "temperature must be a number, got 'warm'"),
        ({"identifier": "yes"}, "identifier must be true or false"),
        ({"controller": "lqr gains"}, "law must be one of"),
        ({"speed": "1"}, "unknown launch arguments \\['speed'\\]"),
    ):
        with pytest.raises(GraphError, match=message):
            graph.options_from_launch_arguments(values)


def test_the_launch_file_starts_graph_nodes_with_their_parameters(tmp_path, monkeypatch):
    """Where launch_ros is importable: the launch file's Node actions are graph_nodes' nodes."""
    # launch_ros first: the package's own launch/ directory is an importable namespace "launch".
    pytest.importorskip("launch_ros", reason="launch_ros is not installed (no wheel on the package index)")
    import importlib.util

    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument

    spec = importlib.util.spec_from_file_location("graph_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    declared = [e.name for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    assert declared == ["preset", *graph.LAUNCH_ARGUMENTS]
    context = LaunchContext()
    for name in declared:
        context.launch_configurations[name] = ""
    chosen = {"preset": "identification", "bag": str(tmp_path / "b"), "process_per_node": "true"}
    context.launch_configurations.update(chosen)
    started = []
    monkeypatch.setattr(module, "Node", lambda **kwargs: started.append(kwargs) or kwargs)
    module.launch_nodes(context)
    options, base = graph.options_from_launch_arguments(chosen)
    expected = graph_plan.graph_nodes(options, base, until_stopped=True)
    assert [(k["package"], k["executable"], k["name"], k["arguments"]) for k in started] == [
        (n.package, n.executable, n.name, list(n.arguments)) for n in expected
    ]
    assert [k["parameters"] for k in started] == [[dict(n.parameters)] for n in expected]
    from launch_ros.actions import Node

    assert all(isinstance(Node(**k), Node) for k in started)  # launch_ros takes them as given
    # By default one container: graph_container's command, its parameter file a section per node.
    context.launch_configurations["process_per_node"] = ""
    started.clear()
    module.launch_nodes(context)
    container = graph_plan.graph_container(
        graph.options_from_launch_arguments({**chosen, "process_per_node": ""})[0], base, until_stopped=True
    )
    assert [(k["package"], k["executable"], k["arguments"]) for k in started] == [
        ("acld_bringup", "compose", list(container.arguments))
    ]
    assert graph_plan.read_params_file(started[0]["parameters"][0]) == container.parameters
    assert isinstance(Node(**started[0]), Node)


def test_a_composed_session_is_one_container_of_its_nodes(tmp_path):
    """graph_container: the compose names of the session's roles, the whole parameter file, a
    drain in lockstep; no node-name remapping on its command line (it would rename every node)."""
    from acld_bringup import compose

    options = graph_plan.SessionOptions(bag=tmp_path / "s", law="pd", identifier=True, duration_s=3.0)
    container = graph_plan.graph_container(options)
    assert container.arguments == ("record", "identifier", "hinf", "speaker", "beam", "--drain", "1")
    assert container.parameters == graph_plan.session_parameters(options)
    assert container.parameters["acld_controller"]["ros__parameters"]["controller"] == "pd"
    assert container.parameters["acld_beam"]["ros__parameters"]["lockstep_duration_s"] == 3.0
    command = container.command("p.yaml")
    assert command[:4] == ["ros2", "run", "acld_bringup", "compose"] and "-r" not in command
    assert command[-3:] == ["--ros-args", "--params-file", "p.yaml"]
    realtime = graph_plan.graph_container(graph_plan.SessionOptions(bag=tmp_path / "r", clock="realtime"))
    assert "--drain" not in realtime.arguments
    assert "lockstep_duration_s" not in realtime.parameters["acld_beam"]["ros__parameters"]
    # A launched graph has no duration: its lockstep beam steps until it is stopped.
    launched = graph_plan.graph_container(options, until_stopped=True)
    assert launched.parameters["acld_beam"]["ros__parameters"]["lockstep_duration_s"] == 0.0
    # Every role of a session has a composable node of that role and node name.
    for role, name in graph_plan.COMPOSE_NAMES.items():
        assert (compose.NODES[name].role, compose.NODES[name].node) == (role, graph_plan.EXECUTABLES[role][2])
    assert graph_plan.start_sequence([graph_plan.CONTAINER]) == [graph_plan.CONTAINER]
    assert graph_plan.stop_sequence([graph_plan.CONTAINER]) == [graph_plan.CONTAINER]


def test_the_container_starts_in_start_order_and_stops_the_beam_first():
    from acld_bringup import compose

    started, stopped = compose.compose_order(["beam", "speaker", "hinf", "record"])
    assert started == ["record", "hinf", "speaker", "beam"]
    assert stopped == ["acld_beam", "acld_controller", "acld_speaker", "acld_recorder"]
    with pytest.raises(ValueError, match="no composable node 'laser'; known: beam, speaker"):
        compose.compose_order(["beam", "laser"])
    with pytest.raises(ValueError, match="one node per role in a container, got several controller"):
        compose.compose_order(["hinf", "pd"])


def test_a_long_session_says_its_progress_every_ten_seconds_of_session_time():
    import io

    out = io.StringIO()
    report = progress.ProgressLines(60.0, "realtime", out)
    for t in (0.0, 4.9, 10.02, 10.5, 19.99, 31.0, 59.9, 60.0):
        report(t)
    assert out.getvalue().splitlines() == [
        "[graph] session time 10 of 60 s (realtime)",
        "[graph] session time 30 of 60 s (realtime)",
        "[graph] session time 50 of 60 s (realtime)",
    ]
