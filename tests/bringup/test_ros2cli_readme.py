"""The README's ``ros2`` commands on the testbed's own nodes, typed as the README has them."""

from __future__ import annotations

import shutil
import signal
import subprocess

import pytest
import yaml
from support import wait_for

from acld_identification import bag

ROS2 = shutil.which("ros2")
pytestmark = [
    pytest.mark.skipif(ROS2 is None, reason="run through `make test` (source ./activate first)"),
    pytest.mark.ros,
]


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ROS2, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL, check=False
    )


def test_the_by_hand_session_recorded_with_ros2_bag_record(launch, tmp_path):
    beam = launch([ROS2, "run", "acld_plant", "beam"], name="beam")
    speaker = launch(
        [ROS2, "run", "acld_plant", "speaker", "--ros-args", "-p", "signal:=white", "-p", "amplitude_n:=0.01",
         "-p", "seed:=4"],
        name="speaker",
    )  # fmt: skip
    bag_path = tmp_path / "tour-by-hand"
    recorder = launch([ROS2, "bag", "record", "-a", "-o", str(bag_path)], name="record")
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
    assert {status["name"] for status in document["status"]} & {"acld_beam", "acld_speaker"}
    dumped = yaml.safe_load(ros2("param", "dump", "/acld_beam").stdout)
    assert dumped["/acld_beam"]["ros__parameters"]["temperature_c"] == 50.0
    # Ctrl-C finalizes the bag.
    assert wait_for(lambda: any(bag_path.glob("*.mcap")), 30.0), recorder.output()
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.output()
    assert "Traceback" not in recorder.output(), recorder.output()
    info = ros2("bag", "info", str(bag_path))
    assert info.returncode == 0, info.stderr
    found = bag.read_info(bag_path)
    assert found.finalized and found.topic("/acld/tip_displacement").message_count > 0
    assert "Topic: /acld/tip_displacement | Type: geometry_msgs/msg/Vector3Stamped | Count: " in info.stdout
    assert speaker.alive() and beam.alive()
