"""Hostile bag metadata (issue 16): one line naming the field, never a path out of the bag.

The probes of the issue on ``metadata.yaml``: bytes that are not text, ``custom_data: "x"``,
``relative_file_paths: [123]``, a storage path out of the bag (``../other/x.mcap``) and a
1.9 kB alias bomb. Each is refused by the reader (:mod:`acld_bag.reader`, which reads
the file through :mod:`acld_core.safe_files`) and by ``bag info`` and ``era`` with a one-line
reason, in bounded time; a well-formed bag next to it is still read.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped
from test_robustness_bags import (
    DT_NS,
    TIP,
    VECTOR,
    assert_clear_refusal,
    bag_info,
    era,
    vector_cdr,
    write_session,
)

import acld_bag as bag
from acld_bag.errors import BagError, ForeignBagError


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return write_session(tmp_path_factory.mktemp("hostile") / "good", seconds=3.0)


def copy_with_metadata(good: Path, target: Path, edit) -> Path:
    """A copy of ``good`` whose metadata.yaml is replaced by ``edit(text)`` (text or bytes)."""
    shutil.copytree(good, target)
    metadata = target / "metadata.yaml"
    new = edit(metadata.read_text())
    if isinstance(new, bytes):
        metadata.write_bytes(new)
    else:
        metadata.write_text(new)
    return target


def with_field(name: str, value) -> callable:
    def edit(text: str) -> str:
        document = yaml.safe_load(text)
        document["rosbag2_bagfile_information"][name] = value
        return yaml.safe_dump(document, sort_keys=False)

    return edit


def alias_bomb(text: str) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    return text + "\n".join(lines) + "\n"


def probes(good: Path, root: Path) -> list[tuple[str, Path, str]]:
    other = write_session(root / "other", seconds=1.0)
    return [
        ("garbage", copy_with_metadata(good, root / "garbage", lambda _: bytes(range(256)) * 8), "not utf-8"),
        (
            "custom-data",
            copy_with_metadata(good, root / "custom", with_field("custom_data", "x")),
            "custom_data must be a mapping, got str",
        ),
        (
            "relative-int",
            copy_with_metadata(good, root / "relint", with_field("relative_file_paths", [123])),
            "relative_file_paths[0] must be a string, got int",
        ),
        (
            "escape",
            copy_with_metadata(
                good, root / "escape", with_field("relative_file_paths", [f"../{other.name}/other_0.mcap"])
            ),
            "leads outside",
        ),
        ("alias-bomb", copy_with_metadata(good, root / "bomb", alias_bomb), "anchors"),
        (
            "not-a-mapping",
            copy_with_metadata(good, root / "list", lambda _: "- 1\n- 2\n"),
            "must be a mapping, got list",
        ),
    ]


def test_each_hostile_metadata_is_one_line_naming_the_field(good, tmp_path):
    assert bag.read_info(good).message_count > 0
    for probe, path, message in probes(good, tmp_path):
        with pytest.raises(ForeignBagError) as err:
            bag.read_info(path)
        text = str(err.value)
        assert message in text.lower() or message in text, (probe, text)
        assert "\n" not in text, (probe, text)
        assert isinstance(err.value, BagError)


def test_a_storage_path_out_of_the_bag_is_never_followed(good, tmp_path):
    other = write_session(tmp_path / "other", seconds=1.0)
    escape = copy_with_metadata(
        good, tmp_path / "escape", with_field("relative_file_paths", [f"../{other.name}/other_0.mcap"])
    )
    (escape / "good_0.mcap").unlink()  # only the other bag's file could be read
    with pytest.raises(ForeignBagError, match="leads outside"):
        list(bag.BagReader(escape).messages())


def test_the_rosbag2_record_and_qos_metadata_of_the_mcap_are_read_as_plain_yaml():
    class Channel:
        def __init__(self, text: str) -> None:
            self.metadata = {"offered_qos_profiles": text}

    assert bag.qos_from_channel(Channel("- &a {history: 1}\n- *a\n")) == ()
    assert bag.qos_from_channel(Channel("- {history: 1, depth: 10}\n")) == ({"history": 1, "depth": 10},)


def test_bag_info_and_era_refuse_each_hostile_metadata_with_one_line(good, tmp_path):
    for probe, path, message in probes(good, tmp_path):
        for result in (bag_info(path), era(path)):
            assert_clear_refusal(result, message)
            assert len(result.stderr.strip().splitlines()) == 1, (probe, result.stderr)


# --------------------------------------------------------------------------------------------
# play: a topic of a type not installed here, a huge gap in the recording

T0_NS = 1_700_000_000_000_000_000


def write_tip_bag(path: Path, log_times_ns: list[int], extra_topic: str | None = None) -> Path:
    with bag.BagWriter(path) as writer:
        writer.add_topic(TIP, VECTOR, [bag.qos_profile()])
        if extra_topic is not None:
            writer.add_topic(
                extra_topic, "acld_absent_msgs/msg/Nothing", [bag.qos_profile()], definition="float64 x"
            )
        for k, log_time in enumerate(log_times_ns, start=1):
            writer.write(TIP, vector_cdr(k * DT_NS, z=1e-4 * k), log_time, k * DT_NS)
            if extra_topic is not None:
                writer.write(extra_topic, bytes(12), log_time, log_time)
    return path


def play_and_count(launch, ros, path: Path, *extra: str, expected: int) -> tuple[object, list]:
    received = ros.collect(Vector3Stamped, TIP, 1000)
    # The player plays once the subscribers it has discovered are matched and stay so for
    # 0.5 s; on a loaded machine it can find none by then (this probe's announcement still on
    # its way) and play 200 messages in 0.25 s to nobody. rosbag2's --delay is the user's way
    # to give discovery time; matching goes on during it.
    player = launch(
        [sys.executable, "-m", "acld_ros2cli.bag", "play", str(path), "--delay", "3", *extra],
        name="play",
    )
    assert ros.spin_until(lambda: len(received) >= expected, 90.0), launch.logs()
    assert player.wait(30.0) == 0, launch.logs()
    return player, received


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_play_skips_a_topic_of_a_type_not_installed_and_plays_the_others(launch, ros, tmp_path, monkeypatch):
    monkeypatch.setattr(bag.writer, "type_hash", lambda _type: "")  # the writer would look it up
    path = write_tip_bag(
        tmp_path / "unknown", [T0_NS + k * DT_NS for k in range(1, 201)], extra_topic="/absent"
    )
    monkeypatch.undo()
    player, received = play_and_count(launch, ros, path, "--rate", "4", expected=200)
    assert [m.vector.z for m in received] == [pytest.approx(1e-4 * k) for k in range(1, 201)]
    text = player.output()
    assert (
        "warning: skipping /absent (200 messages): its type acld_absent_msgs/msg/Nothing is not installed"
        in text
    )
    assert "Traceback" not in text


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_play_reports_and_skips_a_gap_beyond_the_limit(launch, ros, tmp_path):
    first = [T0_NS + k * DT_NS for k in range(1, 201)]  # 1 s, then an hour of nothing, then 1 s
    second = [T0_NS + 3600 * 10**9 + k * DT_NS for k in range(1, 201)]
    path = write_tip_bag(tmp_path / "gap", first + second)
    player, received = play_and_count(launch, ros, path, "--max-gap", "2", expected=400)
    assert len(received) == 400
    text = player.output()
    assert "play: skipping a gap of 3599.005 s in the recording" in text, text
    assert "(max gap 2 s)" in text and "played 400 messages" in text


@pytest.mark.ros
def test_era_never_writes_its_plant_into_a_bag_nor_over_a_file_without_force(tmp_path):
    """``era BAG --out BAG/BAG_0.mcap`` once replaced a recording with a plant file."""
    from acld_identification import synthetic

    case = synthetic.Case(
        "one-mode", seed=7, modes=(synthetic.TruthMode(9.0, 0.02, 10.0),), seconds=20.0, input_rms=(0.1, 0.0)
    )
    u, y = synthetic.simulate_case(case)
    bag = synthetic.write_bag(tmp_path / "rec", case, u, y)
    recording = next(bag.glob("*.mcap"))
    before = recording.read_bytes()

    def era(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            ["ros2", "run", "acld_identification", "era", str(bag), "--inputs", "speaker_force", *args],
            capture_output=True,
            text=True,
            timeout=300,
        )

    inside = era("--out", str(recording))
    assert inside.returncode == 2 and "inside the bag" in inside.stderr, inside.stderr
    assert recording.read_bytes() == before
    existing = tmp_path / "plant.yaml"
    existing.write_text("keep me\n")
    over = era("--out", str(existing))
    assert over.returncode == 2 and "--force" in over.stderr, over.stderr
    assert existing.read_text() == "keep me\n"
    forced = era("--out", str(existing), "--force")
    assert forced.returncode == 0, forced.stderr
    assert existing.read_text().startswith("format: acld-statespace/1")
