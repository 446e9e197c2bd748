"""A hostile neighbour floods the laser topic: 10 kHz of forged tip samples of the right type
while the beam, the speaker and the controller run (realtime, loopback, bounded in count).

Without a guard the controller answered every forged sample and its law ran on them; the
beam's watchdog held the actuator at 0 V on 961 of 1400 samples. The controller's input guard
(:mod:`acld_controller.input_guard`) admits one sample per slot of the beam's grid: the forged
ones (stamped with the neighbour's clock, in 1970, or 0) are dropped and counted, the flood is
reported at ERROR, and the beam's own samples are answered with the law's voltage.
"""

from __future__ import annotations

import sys
import time

import pytest
from geometry_msgs.msg import Vector3Stamped
from robustness_graph import (
    APPLIED,
    VOLTAGE,
    Timed,
    diagnostics_collector,
    latest,
    start,
    statuses,
    wait_status,
)

from acld_ros.topics import stamp_to_ns

pytestmark = pytest.mark.ros

#: Forged samples the neighbour sends, and their rate, Hz (3 s of flood).
FLOOD_SAMPLES = 30_000
FLOOD_RATE_HZ = 10_000.0

FLOODER = """
import sys, time
import rclpy
from geometry_msgs.msg import Vector3Stamped
from acld_ros.topics import SIGNAL_QOS, ns_to_stamp

count, rate = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("tip_flooder")
pub = node.create_publisher(Vector3Stamped, "/acld/tip_displacement", SIGNAL_QOS)
deadline = time.monotonic() + 30.0
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.05)
print("flooding", flush=True)
msg = Vector3Stamped()
start = time.monotonic()
for k in range(count):
    if k % 10 == 0:
        ahead = start + k / rate - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
        if time.monotonic() - start > 20.0:  # bounded in time whatever the load
            break
    stamp = node.get_clock().now().nanoseconds if k % 3 == 0 else (1_000_000 * k if k % 3 == 1 else 0)
    msg.header.stamp = ns_to_stamp(stamp)
    msg.vector.z = 2e-4 * (-1) ** k
    pub.publish(msg)
print(f"sent {k + 1} in {time.monotonic() - start:.2f} s", flush=True)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.timeout(240)
def test_a_10_khz_flood_of_forged_tip_samples_is_reported_and_control_goes_on(launch, ros, tmp_path):
    diagnostics = diagnostics_collector(ros)
    applied = Timed(ros, Vector3Stamped, APPLIED)
    volts = Timed(ros, Vector3Stamped, VOLTAGE)
    start(launch, "speaker", signal="sine", amplitude_n=0.002, frequency_hz=6.6)
    beam = start(launch, "beam", voltage_limit_v=200.0)
    controller = start(launch, "hinf")
    assert ros.spin_until(lambda: len(volts) >= 200, 120.0), launch.logs()
    before_status = wait_status(ros, diagnostics, "acld_controller", lambda s: True, 15.0)
    assert before_status is not None
    before_at = time.monotonic()  # the status was published at most a period before
    script = tmp_path / "flooder.py"
    script.write_text(FLOODER)
    flooder = launch([sys.executable, str(script), str(FLOOD_SAMPLES), str(FLOOD_RATE_HZ)], name="flooder")
    assert ros.spin_until(lambda: "flooding" in flooder.output(), 60.0), flooder.output()
    flood_from = time.monotonic()
    assert ros.spin_until(lambda: "sent " in flooder.output(), 60.0), flooder.output()
    flood_to = time.monotonic()
    ros.spin_for(1.5)  # a diagnostics period after the flood

    # The law ran on the beam's samples only: its steps from a status before the flood to one
    # after it are at most the 200 Hz grid's samples in that time (the forged ones would add
    # thousands), and the actuator got the law's voltages, not the watchdog's 0 V, on most of
    # the beam's samples during the flood (on a loaded 2-core machine the realtime beam's own
    # lateness trips its watchdog now and then: 85 to 100 % measured; 65 to 80 % with the guard
    # bypassed, whose law then stepped 2266 times in 6.1 s).
    after = wait_status(ros, diagnostics, "acld_controller", lambda s: s is not before_status, 5.0)
    assert after is not None
    after_at = time.monotonic()
    steps = int(after[2]["samples_handled"]) - int(before_status[2]["samples_handled"])
    assert 0 < steps <= 200 * (after_at - before_at + 1.0), (steps, after_at - before_at)
    answers = {stamp_to_ns(m.header.stamp): m.vector.x for _, m in volts.items}
    during = [m for t, m in applied.items if flood_from <= t <= flood_to]
    assert len(during) >= 100, (len(during), flooder.output())
    law = [m for m in during if m.vector.x != 0.0 and m.vector.x in answers.values()]
    assert len(law) >= 0.75 * len(during), (
        f"{len(during) - len(law)} of {len(during)} samples during the flood: not the law's voltage"
    )
    # Every answer but a few carries a stamp the beam gave one of its samples (0.04 % of the
    # forged wall-clock stamps land within 1 us of the grid, and one for the next slot is taken).
    beam_stamps = {stamp_to_ns(m.header.stamp) for _, m in applied.items}
    late = [s for s in answers if s > max(beam_stamps)]
    assert len([s for s in answers if s not in beam_stamps]) <= len(late) + 10  # a few land on the grid

    # The alarm is raised in the diagnostics periods of the flood (the newest may follow it).
    counted = wait_status(
        ros, diagnostics, "acld_controller", lambda s: int(s[2]["input_flood_alarms"]) >= 1, 15.0
    )
    assert counted is not None, latest(diagnostics, "acld_controller")
    alarms = [s for s in statuses(diagnostics, "acld_controller") if s[2].get("input_flood") == "True"]
    assert alarms, statuses(diagnostics, "acld_controller")[-3:]
    level, message, values = alarms[0]
    assert level == 2 and "input flood: " in message and "x the 200 Hz sample grid" in message, message
    assert float(values["input_arrival_ratio"]) > 1.5
    final = wait_status(
        ros, diagnostics, "acld_controller", lambda s: int(s[2]["input_dropped_samples"]) >= 1000, 15.0
    )
    assert final is not None, latest(diagnostics, "acld_controller")
    sent = int(flooder.output().split("sent ")[1].split()[0])
    assert int(final[2]["input_dropped_samples"]) <= sent
    assert controller.alive() and beam.alive(), launch.logs()
