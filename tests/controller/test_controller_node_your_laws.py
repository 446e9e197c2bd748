"""The controller node as a process with users' laws: started on an LQG from ``controller_files``
it answers as dlsim of the file; ``ros2 param describe`` lists the laws and the plug-ins; a
plug-in that raises is stopped by the watchdog, the node answers 0 V and says so in
/diagnostics. The bank's logic is tested in-process (test_controller_your_laws.py).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import scipy.signal
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters
from your_laws import FAILS_AT_STEP, install_faulty_plugins, lqg_design

from acld_controller.controller_file import read_controller, save
from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, stamp_to_ns

pytestmark = pytest.mark.ros

TIP, VOLTAGE = "/acld/tip_displacement", "/acld/control_voltage"
DT = 0.005
DT_NS = 5_000_000


def tip(k: int) -> float:
    t = k * DT
    return 5e-6 * math.sin(2 * math.pi * 6.6 * t) + 1e-6 * math.sin(2 * math.pi * 30 * t)


def test_the_node_runs_a_users_lqg_lists_the_laws_and_survives_a_failing_plug_in(
    launch, ros, design_cache, tmp_path
):
    lqg_path = save(lqg_design(), tmp_path / "laws" / "lqg.npz", prewarp_hz=6.6)
    plugins = install_faulty_plugins(tmp_path / "plugins")
    pythonpath = os.pathsep.join(filter(None, [str(plugins), os.environ.get("PYTHONPATH")]))
    process = launch(
        [
            "ros2", "run", "acld_controller", "hinf", "--ros-args",
            "-p", f"controller_files:=['{lqg_path.parent}']",
            "-p", "controller:=lqg",
        ],
        name="controller",
        env={"ACLD_CACHE_DIR": str(design_cache), "PYTHONPATH": pythonpath},
    )  # fmt: skip
    pub = ros.node.create_publisher(Vector3Stamped, TIP, SIGNAL_QOS)
    answers: dict[int, float] = {}
    ros.node.create_subscription(
        Vector3Stamped,
        VOLTAGE,
        lambda m: answers.__setitem__(stamp_to_ns(m.header.stamp), m.vector.x),
        SIGNAL_QOS,
    )
    diagnostics = ros.collect(DiagnosticArray, "/diagnostics")
    ready = ros.spin_until(
        lambda: ros.node.count_subscribers(TIP) > 0 and ros.node.count_publishers(VOLTAGE) > 0, 60.0
    )
    assert ready, process.output()
    describer = ros.node.create_client(DescribeParameters, "/acld_controller/describe_parameters")
    (descriptor,) = ros.call(describer, DescribeParameters.Request(names=["controller"])).descriptors
    assert descriptor.additional_constraints.startswith("one of: hinf, pd, lqg, off; installed plug-ins: ")
    for name in ("counting", "nan", "ppf", "raising", "sleeping"):
        assert name in descriptor.additional_constraints
    ros.spin_for(0.3)

    def send(k: int) -> float:
        msg = Vector3Stamped()
        msg.header.stamp = ns_to_stamp(k * DT_NS)
        msg.vector.z = tip(k)
        pub.publish(msg)
        assert ros.spin_until(lambda: k * DT_NS in answers, 5.0), f"no answer to {k}\n{process.output()}"
        return answers[k * DT_NS]

    got = [send(k) for k in range(1, 301)]
    law = read_controller(lqg_path).discrete(DT)
    _, expected, _ = scipy.signal.dlsim((*law.matrices, DT), np.array([tip(k) for k in range(1, 301)]))
    np.testing.assert_allclose(got, expected[:, 0], rtol=0, atol=1e-9 * np.max(np.abs(expected)))

    setter = ros.node.create_client(SetParameters, "/acld_controller/set_parameters")
    value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="raising")
    (result,) = ros.call_once(
        setter,
        SetParameters.Request(parameters=[Parameter(name="controller", value=value)]),
        SetParameters.Request(parameters=[]),
    ).results
    assert result.successful, result.reason
    after = [send(k) for k in range(301, 301 + FAILS_AT_STEP + 40)]
    assert after[-30:] == [0.0] * 30 and any(abs(v) > 0.1 for v in after[:FAILS_AT_STEP])

    def stopped() -> bool:
        for array in diagnostics:
            for status in array.status:
                if "law raising stopped by the watchdog: step raised ZeroDivisionError" in status.message:
                    return True
        return False

    assert ros.spin_until(stopped, 10.0), [s.message for a in diagnostics for s in a.status][-3:]
    assert send(400) == 0.0  # still answering
