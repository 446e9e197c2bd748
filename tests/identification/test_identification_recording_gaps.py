"""What a recording misses (acld_bag.recording_gaps): gaps of the sample grid and
the recorder's stalls, found while recording, stored in the bag, printed by ``ros2 bag info``."""

from __future__ import annotations

import random
import shutil
import subprocess

import yaml

import acld_bag as bag
from acld_bag.recording_gaps import (
    LEARN_STAMPS,
    GapDetector,
    StallWatch,
    gaps_from_custom_data,
)
from acld_core.aligned_signals import encode_vector3_stamped
from acld_identification.recorder_session import RecorderSession

TIP = "/acld/tip_displacement"
VOLTAGE = "/acld/control_voltage"
PERIOD = 5_000_000
T0 = 1_700_000_000_000_000_000
ROS2 = shutil.which("ros2") or "ros2"


def test_a_hole_in_the_grid_is_one_gap_with_the_samples_it_lost():
    detector = GapDetector([TIP])
    stamps = [T0 + k * PERIOD for k in range(1000) if not 300 <= k < 640]
    found = [gap for s in stamps if (gap := detector.note(TIP, s)) is not None]
    assert [(g.after_ns, g.before_ns, g.missing) for g in found] == [
        (T0 + 299 * PERIOD, T0 + 640 * PERIOD, 340)
    ]
    assert detector.missing_samples == 340 and detector.gap_count == 1
    assert detector.checked() == {TIP: 0.005}
    assert "340 samples missing between" in found[0].describe()


def test_a_hole_among_the_first_stamps_is_found_once_the_period_is_learned():
    detector = GapDetector([TIP])
    for k in [0, 1, 2, 7, *range(8, 40)]:
        detector.note(TIP, T0 + k * PERIOD)
    assert detector.missing_samples == 4 and detector.gap_count == 1


def test_stamps_off_any_grid_are_left_unchecked_rather_than_guessed():
    rng = random.Random(11)
    detector = GapDetector([VOLTAGE])
    t = T0
    for _ in range(500):
        t += PERIOD + rng.randrange(-2_000_000, 2_000_000)  # a wall-clock timer's jitter
        detector.note(VOLTAGE, t)
    assert detector.unchecked() == [VOLTAGE] and detector.gap_count == 0


def test_repeats_and_a_step_back_are_not_gaps_and_other_topics_are_ignored():
    detector = GapDetector([TIP])
    stamps = [T0 + k * PERIOD for k in range(LEARN_STAMPS)]
    stamps += [stamps[-1], stamps[-3], T0 + LEARN_STAMPS * PERIOD]
    for s in stamps:
        assert detector.note(TIP, s) is None
        assert detector.note("/clock", s * 3) is None
    assert detector.missing_samples == 0


def test_stalls_are_ticks_that_came_late():
    watch = StallWatch(0.25, threshold_s=0.5)
    lengths = [watch.tick(t) for t in (0.0, 0.25, 0.5, 2.6, 2.85, 3.2)]
    assert lengths[:3] == [None, None, None] and abs(lengths[3] - 1.85) < 1e-9 and lengths[4:] == [None, None]
    assert watch.stalls == 1 and abs(watch.longest_s - 1.85) < 1e-9


def test_the_session_stores_the_table_and_says_what_is_missing(tmp_path):
    session = RecorderSession(tmp_path / "holey", sim_time=True)
    for topic, kind in session.contract_topics():
        session.track(topic, kind)
    for k in range(1, 801):
        if not 200 <= k < 538:
            session.record(TIP, encode_vector3_stamped(k * PERIOD, 0.0, 0.0, 1e-6, "tip"), k * PERIOD)
    session.tick(10.0)
    session.tick(12.5)  # a pause of 2.25 s beyond the 0.25 s period
    line = session.finish()
    assert line.endswith(
        "; warning: 338 samples missing in 1 gaps of the sample grid; the recorder stalled 1 times,"
        " 2.25 s at most (ros2 bag info lists them)"
    )
    custom = yaml.safe_load((tmp_path / "holey" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]["custom_data"]
    assert custom["acld_recording.missing_samples"] == "338" and custom["acld_recording.time"] == "sim"
    (gap,) = gaps_from_custom_data(custom)
    assert (gap.topic, gap.after_ns, gap.before_ns, gap.missing) == (TIP, 199 * PERIOD, 538 * PERIOD, 338)
    text = bag.format_info(bag.read_info(tmp_path / "holey"))
    assert (
        "Gaps:              338 samples missing: /acld/tip_displacement: 338 samples missing between" in text
    )
    assert "(simulated time: the beam's lockstep clock)" in text
    shown = subprocess.run(
        [ROS2, "bag", "info", str(tmp_path / "holey")], capture_output=True, text=True, timeout=60
    )
    assert shown.returncode == 0 and "Gaps:              338 samples missing" in shown.stdout


def test_a_whole_recording_has_no_gap_line(tmp_path):
    session = RecorderSession(tmp_path / "whole")
    for topic, kind in session.contract_topics():
        session.track(topic, kind)
    for k in range(1, 400):
        session.record(TIP, encode_vector3_stamped(k * PERIOD, 0.0, 0.0, 1e-6, "tip"), T0 + k * PERIOD)
    assert "warning" not in session.finish()
    text = bag.format_info(bag.read_info(tmp_path / "whole"))
    assert "Gaps:" not in text and "simulated time" not in text
