"""Network exposure and DDS-Security (issue 7, item 12).

Discovery stays on the host by default, opens to another "host" (a network namespace) only
when asked to, and the security check tells the truth about the installed Fast DDS.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from support import wait_for

from acld_bringup import security

ROOT = Path(__file__).resolve().parents[2]
PEER = str(Path(__file__).resolve().parent / "netns_peer.py")


def received(process) -> list[int]:
    return [int(line.split()[1]) for line in process.output().splitlines() if line.startswith("recv ")]


def activated(variables: dict[str, str | None], name: str) -> str:
    """The value of ``name`` after ``source ./activate`` in a shell with ``variables`` set/unset."""
    env = {k: v for k, v in os.environ.items() if k not in variables}
    env.update({k: v for k, v in variables.items() if v is not None})
    result = subprocess.run(
        ["bash", "-c", f'source ./activate >/dev/null && printf "%s" "${{{name}:-<unset>}}"'],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_activate_keeps_discovery_on_this_host_unless_the_user_chose_otherwise():
    # This host only, by the testbed's Fast DDS profile (test_robustness_hostile_network.py).
    unset = {"ROS_AUTOMATIC_DISCOVERY_RANGE": None, "FASTRTPS_DEFAULT_PROFILES_FILE": None}
    assert activated(unset, "ROS_AUTOMATIC_DISCOVERY_RANGE") == "SYSTEM_DEFAULT"
    assert activated(unset, "FASTRTPS_DEFAULT_PROFILES_FILE").endswith("config/fastdds_localhost.xml")
    subnet = {**unset, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert activated(subnet, "ROS_AUTOMATIC_DISCOVERY_RANGE") == "SUBNET"
    # It opens nothing by itself: no static peers appear.
    assert activated({"ROS_STATIC_PEERS": None}, "ROS_STATIC_PEERS") == "<unset>"


def start_pair(launch, net, env_a: dict[str, str], env_b: dict[str, str]):
    # FASTDDS_BUILTIN_TRANSPORTS=UDPv4 in both: the namespaces share this host's /dev/shm. No
    # profile: the one ./activate installs would keep every socket on loopback.
    env_a = {"FASTRTPS_DEFAULT_PROFILES_FILE": "", **env_a}
    env_b = {"FASTRTPS_DEFAULT_PROFILES_FILE": "", **env_b}
    listener = launch(
        net.b.command([sys.executable, PEER, "listener", "--lifetime", "60"]),
        name="listener",
        env={"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", **env_b},
    )
    launch(
        net.a.command([sys.executable, PEER, "talker", "--lifetime", "60"]),
        name="talker",
        env={"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", **env_a},
    )
    return listener


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_localhost_discovery_never_reaches_another_host(netns_pair, launch):
    net = netns_pair
    localhost = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": ""}
    listener = start_pair(launch, net, localhost, localhost)
    assert wait_for(lambda: "ready" in listener.output(), timeout_s=30.0), launch.logs()
    # The talker publishes 50 samples per second; discovery across the veth takes well under
    # a second when it is allowed (next tests). Ten seconds without a single sample:
    listener.wait(10.0)
    assert received(listener) == []
    assert "matched" not in listener.output()


@pytest.mark.ros
@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "opening",
    [
        pytest.param({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, id="subnet-multicast"),
        pytest.param({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "static_peer": "yes"}, id="static-peer"),
    ],
)
def test_the_graph_opens_to_another_host_when_asked(netns_pair, launch, opening):
    net = netns_pair

    def env(side) -> dict[str, str]:
        values = {k: v for k, v in opening.items() if k != "static_peer"}
        values["ROS_STATIC_PEERS"] = side.peer_address if "static_peer" in opening else ""
        return values

    listener = start_pair(launch, net, env(net.a), env(net.b))
    assert wait_for(lambda: len(received(listener)) >= 10, timeout_s=60.0), launch.logs()


def test_security_check_agrees_with_the_fast_dds_build():
    report = security.inspect_security(timeout_s=60.0)
    assert report.library, "no Fast DDS library found under AMENT_PREFIX_PATH or the interpreter prefix"
    built_with_security = report.have_security == 1 and all(report.plugins.values())
    assert report.supported == built_with_security, report
    if not report.supported:
        # The live attempt failed for the reason the build explains, not for a missing key file.
        assert security.NO_SECURITY_MESSAGE in report.probe
        assert report.have_security == 0
        assert not any(report.plugins.values())


def test_symbol_search_finds_what_is_in_a_library(tmp_path):
    # Positive control on the real library: the TLS-over-TCP transport, built with OpenSSL, is
    # there under its mangled name, so an absent plugin name is a real absence.
    library, _ = security.find_fastdds(security.candidate_prefixes())
    assert library is not None
    assert b"TCPChannelResourceSecure" in library.read_bytes()
    fake = tmp_path / "libfake.so"
    fake.write_bytes(b"\0junk_ZN8eprosima8fastrtps4rtps8security5PKIDH4initEv\0")
    found = security.plugin_symbols(fake)
    assert found["authentication PKI-DH"] is True
    assert found["cryptography AES-GCM-GMAC"] is False


def test_have_security_is_read_from_the_header(tmp_path):
    header = tmp_path / "config.h"
    header.write_text("#ifndef HAVE_SECURITY\n#define HAVE_SECURITY 1\n#endif\n")
    assert security.read_have_security(header) == 1
    header.write_text("/* nothing */\n")
    assert security.read_have_security(header) is None
    assert security.read_have_security(None) is None


def test_security_command_exit_codes_follow_the_support(capsys):
    supported = security.inspect_security().supported
    assert security.security_main(["check"]) == (0 if supported else 1)
    assert "DDS-Security supported: " + ("yes" if supported else "no") in capsys.readouterr().out
    code = security.security_main(["create_keystore", "keystore"])
    err = capsys.readouterr().err
    if supported:
        assert code == 2 and "does not implement" in err
    else:
        assert code == 1 and "no DDS-Security plugins" in err
    assert security.security_main(["check", "--timeout", "0"]) == 2
    with pytest.raises(ValueError, match="timeout_s"):
        security.probe_secured_node(timeout_s=-1.0)


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_any_participant_on_the_domain_commands_the_actuator_and_sets_parameters(launch, ros):
    """What docs/robustness.md warns about: without DDS-Security, membership of the domain is enough."""
    from geometry_msgs.msg import Vector3Stamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from acld_core.contract import TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS

    beam = launch(["ros2", "run", "acld_plant", "beam", "--ros-args", "-p", "clock:=realtime"], name="beam")
    applied = []
    ros.node.create_subscription(Vector3Stamped, "/acld/applied_voltage", applied.append, SIGNAL_QOS)
    assert ros.spin_until(lambda: len(applied) > 10, timeout_s=120.0), launch.logs()

    # A stranger, not the controller, sets the voltage limit ...
    client = ros.node.create_client(SetParameters, "/acld_beam/set_parameters")
    limit = Parameter(
        name="voltage_limit_v",
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=150.0),
    )
    answer = ros.call(client, SetParameters.Request(parameters=[limit]))
    assert answer.results[0].successful, answer.results[0].reason

    # ... and drives the actuator: the beam applies only answers to its own samples, from one
    # publisher, but a stranger that reads the laser topic and copies its stamps is one.
    rogue = ros.node.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, SIGNAL_QOS)

    def answer(sample) -> None:
        command = Vector3Stamped()
        command.header.stamp = sample.header.stamp
        command.vector.x = 42.0
        rogue.publish(command)

    ros.node.create_subscription(Vector3Stamped, TIP_TOPIC, answer, SIGNAL_QOS)
    applied.clear()
    assert ros.spin_until(lambda: any(message.vector.x == 42.0 for message in applied), 30.0), [
        m.vector.x for m in applied[-10:]
    ]
    assert beam.alive()
