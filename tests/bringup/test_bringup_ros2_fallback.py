"""The fallback ``ros2`` command: executables resolve, ``run`` passes arguments, exit codes and
signals through, and ``param set`` reports a node's refusal."""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from support import start_talker, wait_for

ROS2 = shutil.which("ros2")

pytestmark = pytest.mark.skipif(ROS2 is None, reason="run through `make test` (source ./activate first)")

#: Every executable the contract (docs/contract.md) names, by package.
CONTRACT_EXECUTABLES = {
    "acld_plant": {"beam", "speaker", "model"},
    "acld_controller": {"hinf", "pd", "design"},
    "acld_identification": {"record", "play", "identifier", "era"},
    "acld_bringup": {"graph", "compose", "experiment", "report"},
}


def ros2(*args: str, env: dict | None = None, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ROS2, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
        check=False,
    )


@pytest.fixture
def fake_package(tmp_path) -> dict:
    """An ament prefix holding one package with test executables, first on AMENT_PREFIX_PATH."""
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "acld_fake").touch()
    bin_dir = prefix / "lib" / "acld_fake"
    bin_dir.mkdir(parents=True)
    scripts = {
        "echo_args": """
            import json, sys
            print(json.dumps(sys.argv[1:]))
            sys.exit(int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 0)
            """,
        "wait_for_term": """
            import signal, sys, time
            def on_term(signum, frame):
                print("got", signum, flush=True)
                sys.exit(42)
            signal.signal(signal.SIGTERM, on_term)
            print("ready", flush=True)
            time.sleep(30)
            sys.exit(3)
            """,
        "count_sigint": """
            import signal, sys, time
            count = 0
            def on_int(signum, frame):
                global count
                count += 1
            signal.signal(signal.SIGINT, on_int)
            print("ready", flush=True)
            deadline = time.monotonic() + 30
            while count == 0 and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(1.0)  # a slow shutdown, during which a second SIGINT would land
            sys.exit(40 + count)
            """,
    }
    for name, body in scripts.items():
        path = bin_dir / name
        path.write_text(f"#!{sys.executable}\n" + textwrap.dedent(body).lstrip())
        path.chmod(path.stat().st_mode | stat.S_IXUSR)
    (bin_dir / "not_executable").write_text("data\n")
    return {"AMENT_PREFIX_PATH": f"{prefix}{os.pathsep}{os.environ.get('AMENT_PREFIX_PATH', '')}"}


def test_every_contract_executable_resolves():
    listed = ros2("pkg", "executables")
    assert listed.returncode == 0, listed.stderr
    found: dict[str, set[str]] = {}
    for line in listed.stdout.splitlines():
        package, executable = line.split()
        found.setdefault(package, set()).add(executable)
    for package, executables in CONTRACT_EXECUTABLES.items():
        assert executables <= found.get(package, set()), (package, found.get(package))
        per_package = ros2("pkg", "executables", package)
        assert sorted(per_package.stdout.split("\n")[:-1]) == sorted(
            f"{package} {name}" for name in found[package]
        )


def test_package_list_holds_the_workspace_and_the_message_packages():
    packages = ros2("pkg", "list").stdout.split()
    for name in (*CONTRACT_EXECUTABLES, "geometry_msgs", "rcl_interfaces", "std_srvs"):
        assert name in packages


def test_run_passes_arguments_and_exit_code(fake_package):
    result = ros2(
        "run", "acld_fake", "echo_args", "7", "--flag", "x y", "--ros-args", "-p", "a:=1", env=fake_package
    )
    assert result.returncode == 7
    assert result.stdout.strip() == '["7", "--flag", "x y", "--ros-args", "-p", "a:=1"]'
    assert ros2("run", "acld_fake", "echo_args", env=fake_package).returncode == 0


def test_run_reports_unknown_package_and_executable(fake_package):
    missing_package = ros2("run", "acld_no_such_package", "x", env=fake_package)
    assert missing_package.returncode == 1
    assert "Package 'acld_no_such_package' not found" in missing_package.stderr
    for name in ("no_such_executable", "not_executable"):
        missing = ros2("run", "acld_fake", name, env=fake_package)
        assert missing.returncode == 1
        assert "No executable found" in missing.stderr


def test_run_forwards_sigterm_and_returns_the_child_code(fake_package):
    process = subprocess.Popen(
        [ROS2, "run", "acld_fake", "wait_for_term"],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, **fake_package},
    )
    try:
        assert process.stdout.readline().strip() == "ready"
        process.send_signal(signal.SIGTERM)  # only the ros2 process: it must pass it on
        assert process.wait(timeout=10) == 42
        assert "got 15" in process.stdout.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_run_lets_a_group_sigint_reach_the_child_exactly_once(fake_package):
    process = subprocess.Popen(
        [ROS2, "run", "acld_fake", "count_sigint"],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, **fake_package},
        start_new_session=True,
    )
    try:
        assert process.stdout.readline().strip() == "ready"
        os.killpg(process.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        assert process.wait(timeout=10) == 41
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


REFUSING_NODE = """
import sys
import rclpy
from rcl_interfaces.msg import SetParametersResult
rclpy.init()
node = rclpy.create_node("acld_refuser")
node.declare_parameter("gain", 1.0)
node.declare_parameter("label", "a")
def check(params):
    for p in params:
        if p.name == "gain" and not 0.0 <= p.value <= 10.0:
            return SetParametersResult(successful=False, reason=f"gain = {p.value} is outside [0, 10]")
    return SetParametersResult(successful=True)
node.add_on_set_parameters_callback(check)
print("up", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


@pytest.mark.ros
def test_param_set_prints_the_refusal_reason_and_fails(launch, tmp_path):
    script = tmp_path / "refuser.py"
    script.write_text(REFUSING_NODE)
    node = launch([sys.executable, str(script)], name="refuser")
    assert wait_for(lambda: "up" in node.output(), 20), node.output()

    refused = ros2("param", "set", "/acld_refuser", "gain", "25.0")
    assert refused.returncode != 0
    assert "Setting parameter failed: gain = 25.0 is outside [0, 10]" in refused.stderr
    assert ros2("param", "get", "/acld_refuser", "gain").stdout.strip() == "Double value is: 1.0"

    accepted = ros2("param", "set", "/acld_refuser", "gain", "2.5")
    assert accepted.returncode == 0, accepted.stderr
    assert accepted.stdout.strip() == "Set parameter successful"
    assert ros2("param", "get", "/acld_refuser", "gain").stdout.strip() == "Double value is: 2.5"

    listed = ros2("param", "list", "/acld_refuser").stdout.split()
    assert {"gain", "label", "use_sim_time"} <= set(listed)
    dumped = ros2("param", "dump", "/acld_refuser").stdout
    import yaml

    assert yaml.safe_load(dumped)["/acld_refuser"]["ros__parameters"]["gain"] == 2.5
    assert ros2("param", "get", "/acld_no_such_node", "gain", "--timeout", "1").returncode != 0


@pytest.mark.ros
def test_node_and_topic_verbs_see_a_running_talker(launch, tmp_path):
    start_talker(launch, tmp_path, "acld_talker", {"/acld/test_signal": "vector"}, 0.02)
    assert wait_for(lambda: "/acld_talker" in ros2("node", "list").stdout.split(), 20)
    # A fresh participant learns remote endpoints a moment after the participants themselves,
    # as with ros2cli without its daemon: ask again until the talker's topic shows.
    listed = "/acld/test_signal [geometry_msgs/msg/Vector3Stamped]"
    assert wait_for(lambda: listed in ros2("topic", "list", "-t").stdout, 30)

    echoed = ros2("topic", "echo", "/acld/test_signal", "--once")
    assert echoed.returncode == 0
    import yaml

    message = yaml.safe_load(echoed.stdout.split("---")[0])
    assert message["header"]["frame_id"] == "tip"
    assert message["vector"]["z"] > 0 and message["vector"]["x"] == 0.0

    # --duration ends the command by itself: ros2() raises TimeoutExpired if it is still running
    # after its timeout (no wall-clock bound is asserted).
    hz = ros2("topic", "hz", "/acld/test_signal", "--duration", "3.5")
    assert hz.returncode == 0, hz.stderr
    rates = [float(line.split(":")[1]) for line in hz.stdout.splitlines() if line.startswith("average rate")]
    assert rates, hz.stdout
    # The talker's timer is 50 Hz; allow for a loaded machine.
    assert 35.0 < rates[-1] < 60.0


def test_help_lists_the_verbs():
    text = ros2("--help").stdout
    for verb in ("run", "pkg", "node", "topic", "param", "bag", "security"):
        assert f"  {verb} " in text


def test_security_verb_reports_the_middleware_without_dds_security():
    # The PyPI Fast DDS is built without its security plugins: `check` says so and fails.
    result = ros2("security", "check", timeout=120)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "DDS-Security supported: no" in result.stdout
    refused = ros2("security", "create_keystore", "keys", timeout=120)
    assert refused.returncode == 1
    assert "no DDS-Security plugins" in refused.stderr


def test_hands_over_to_a_real_ros2cli_when_importable(tmp_path):
    fake = tmp_path / "ros2cli"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "cli.py").write_text("import sys\ndef main():\n    print('real', sys.argv[1:])\n    return 5\n")
    env = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    result = ros2("topic", "list", env=env)
    assert result.returncode == 5
    assert result.stdout.strip() == "real ['topic', 'list']"


def test_fallback_module_does_not_shadow_ros2cli():
    root = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "acld_ros2cli" / "acld_ros2cli"
    assert not (root / "ros2cli.py").exists()


def test_without_the_workspace_sourced_the_command_says_to_source_activate():
    """`source .venv/bin/activate` alone: the virtual environment, not the colcon workspace."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [ROS2, "run", "acld_plant", "beam"], capture_output=True, text=True, timeout=60, env=env, check=False
    )
    assert done.returncode == 1
    assert done.stderr.strip() == (
        "ros2: the testbed workspace is not sourced in this shell: run 'source ./activate' in the "
        "checkout (.venv/bin/activate alone does not source it)"
    )
    assert "Traceback" not in done.stderr
