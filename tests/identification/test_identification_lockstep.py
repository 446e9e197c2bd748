"""End to end in lockstep: beam + speaker (white) + white voltage + recorder -> era -> plant.yaml
-> design --plant -> a controller that stabilizes the (true) beam."""

from __future__ import annotations

import json
import signal
import subprocess

import numpy as np
import pytest
import scipy.signal

import acld_bag as bag
from acld_identification import era_cli
from acld_plant.beam import beam_model

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SAMPLES = 6000  # 30 s of sim time at 200 Hz
VOLTAGE_RMS_V = 30.0


def test_lockstep_session_identified_and_redesigned(launch, ros, tmp_path, capsys):
    from geometry_msgs.msg import Vector3Stamped

    from acld_core.contract import SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS

    session = tmp_path / "session"
    recorder = launch(
        ["ros2", "run", "acld_identification", "record", "--ros-args", "-p", f"output:={session}"]
    )
    voltage = ros.node.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, SIGNAL_QOS)
    rng = np.random.default_rng(5)
    white = rng.normal(size=SAMPLES + 100) * VOLTAGE_RMS_V
    answered = []

    def answer(sample):  # the open-loop "controller": white voltage stamped with the sample's stamp
        command = Vector3Stamped()
        command.header.stamp = sample.header.stamp
        command.vector.x = float(white[min(len(answered), white.size - 1)])
        voltage.publish(command)
        answered.append(sample.header.stamp.sec * 1_000_000_000 + sample.header.stamp.nanosec)

    ros.node.create_subscription(Vector3Stamped, TIP_TOPIC, answer, SIGNAL_QOS)
    assert ros.spin_until(lambda: voltage.get_subscription_count() > 0, 30.0), launch.logs()
    speaker = launch(
        [
            "ros2",
            "run",
            "acld_plant",
            "speaker",
            "--ros-args",
            "-p",
            "signal:=white",
            "-p",
            "amplitude_n:=0.1",
            "-p",
            "seed:=3",
            "-p",
            "use_sim_time:=true",
        ],
        name="speaker",
    )
    probe_speaker = ros.node.create_subscription(Vector3Stamped, SPEAKER_TOPIC, lambda m: None, SIGNAL_QOS)
    assert ros.spin_until(lambda: ros.node.count_publishers(SPEAKER_TOPIC) > 0, 30.0), launch.logs()
    beam = launch(
        [
            "ros2",
            "run",
            "acld_plant",
            "beam",
            "--ros-args",
            "-p",
            "clock:=lockstep",
            "-p",
            "treatment:=acld",
            "-p",
            "temperature_c:=20.0",
            "-p",
            "lockstep_timeout_s:=2.0",
            # The first step waits for the inputs' publishers and for both laser subscribers
            # (this probe and the recorder), so the bag holds the session from sample 1.
            "-p",
            "lockstep_wait_for:=control_voltage,speaker",
            "-p",
            "lockstep_wait_subscribers:=2",
        ],
        name="beam",
    )
    assert ros.spin_until(lambda: len(answered) >= SAMPLES, 120.0), launch.logs()
    beam.signal(signal.SIGINT)
    speaker.signal(signal.SIGINT)
    beam.wait(10.0)
    speaker.wait(10.0)
    ros.spin_for(1.0)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(30.0) == 0, recorder.output()
    ros.node.destroy_subscription(probe_speaker)

    info = bag.read_info(session)
    assert info.finalized
    # The recorder was matched before the first step and the lockstep writers keep 2000 samples
    # for a reader that lags: the bag holds every sample from t_1 = 5 ms on, without a gap. Only
    # the last few the beam published before it was stopped (its writer goes with it) may be
    # missing.
    tips, _ = bag.read_messages(session, topics=[TIP_TOPIC])
    stamps = np.array([m.publish_time_ns for m in tips])
    assert stamps.size >= SAMPLES - 20
    assert np.array_equal(stamps, 5_000_000 * np.arange(1, stamps.size + 1))
    # The recorder asked the beam which model it runs; era finds it for the Figure 9 reference.
    assert info.custom_data["acld_beam.treatment"] == "acld"
    assert float(info.custom_data["acld_beam.temperature_c"]) == 20.0

    plant_file = tmp_path / "plant.yaml"
    figures = tmp_path / "figs"
    assert era_cli.main([str(session), "--out", str(plant_file), "--json", "--plots", str(figures)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["reference"].startswith("beam model acld at 20 C")
    assert (figures / "frequency_response.png").stat().st_size > 10_000
    truth = beam_model("acld", 20.0).modes()
    for mode in truth[:2]:
        best = min(result["modes"], key=lambda m: abs(m["frequency_hz"] - mode.frequency_hz))
        assert abs(best["frequency_hz"] - mode.frequency_hz) < 0.01 * mode.frequency_hz
        assert abs(best["damping_ratio"] - mode.damping_ratio) < 0.10 * mode.damping_ratio

    controller_file = tmp_path / "controller.yaml"
    design = subprocess.run(
        [
            "ros2",
            "run",
            "acld_controller",
            "design",
            "--plant",
            str(plant_file),
            "--out",
            str(controller_file),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert design.returncode == 0, design.stderr
    from acld_controller.controller_file import read_controller

    controller = read_controller(controller_file)
    # Closed loop of the TRUE beam (not the identified model) with the redesigned controller,
    # u_k answering y_k with no extra delay, as in lockstep.
    model = beam_model("acld", 20.0)
    Ap, Bp, Cp, Dp, _ = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), controller.dt)
    Bv = Bp[:, [model.inputs.index("control_voltage")]]
    Ac, Bc, Cc, Dc = controller.A, controller.B, controller.C, controller.D
    closed = np.block([[Ap + Bv @ Dc @ Cp, Bv @ Cc], [Bc @ Cp, Ac]])
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
