"""The identifier node: accumulates live samples and identifies on ~/identify."""

from __future__ import annotations

import json
import time

import control
import numpy as np
import pytest
from test_identification_okid_era import DT, GAINS, TRUTH, _modal_system

from acld_core.formats import read_plant

pytestmark = pytest.mark.ros


def test_identify_service_answers_with_the_modes_and_writes_the_plant(launch, ros, tmp_path):
    from geometry_msgs.msg import Vector3Stamped
    from std_srvs.srv import Trigger

    from acld_core.contract import SPEAKER_TOPIC, TIP_TOPIC, VOLTAGE_TOPIC
    from acld_ros.topics import SIGNAL_QOS, ns_to_stamp

    out = tmp_path / "live_plant.yaml"
    launch(["ros2", "run", "acld_identification", "identifier", "--ros-args", "-p", f"output:={out}"])
    client = ros.node.create_client(Trigger, "/acld_identification/identify")
    empty = ros.call(client, Trigger.Request(), timeout_s=30.0)
    assert not empty.success and "no samples" in empty.message

    system = control.c2d(_modal_system(TRUTH, GAINS), DT)
    rng = np.random.default_rng(4)
    n = 5000
    u = np.vstack([rng.normal(size=n) * 0.5, rng.normal(size=n) * 10.0])
    y = control.forced_response(system, U=u).outputs.reshape(-1)
    y = y + 0.01 * y.std() * rng.normal(size=n)
    publishers = {
        topic: ros.node.create_publisher(Vector3Stamped, topic, SIGNAL_QOS)
        for topic in (TIP_TOPIC, SPEAKER_TOPIC, VOLTAGE_TOPIC)
    }
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers.values()), 20.0)
    start = time.monotonic()
    for k in range(n):
        stamp = ns_to_stamp((k + 1) * 5_000_000)
        for topic, axis, value in (
            (TIP_TOPIC, "z", y[k]),
            (SPEAKER_TOPIC, "z", u[0, k]),
            (VOLTAGE_TOPIC, "x", u[1, k]),
        ):
            msg = Vector3Stamped()
            msg.header.stamp = stamp
            setattr(msg.vector, axis, float(value))
            publishers[topic].publish(msg)
        while time.monotonic() < start + (k + 1) / 500.0:  # 500 samples per second
            pass
    ros.spin_for(1.0)
    answer = ros.call(client, Trigger.Request(), timeout_s=120.0)
    assert answer.success, answer.message
    result = json.loads(answer.message)
    # Unlike the recorder, the identifier does not promise every sample on a loaded machine;
    # samples it missed are dropped by stamp (never filled with stale inputs).
    assert 0.9 * n <= result["samples"] <= n
    for frequency, zeta in TRUTH:
        best = min(result["modes"], key=lambda m: abs(m["frequency_hz"] - frequency))
        assert abs(best["frequency_hz"] - frequency) < 0.01 * frequency
        assert abs(best["damping_ratio"] - zeta) < 0.10 * zeta
    plant = read_plant(out)
    assert plant.inputs == ("speaker_force", "control_voltage") and plant.dt == 0.0
