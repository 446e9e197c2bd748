"""What the offline tools say about a bag that is not what it should be, as the user types them:
``era`` on a path that does not exist and on a bag its recorder did not finalize, ``ros2 bag
play`` and ``ros2 bag info`` on a bag whose metadata.yaml names another type than its schema."""

from __future__ import annotations

import shutil
import subprocess

import pytest
import yaml

import acld_bag as bag
from acld_identification import synthetic

ROS2 = shutil.which("ros2") or "ros2"


def run(*args, cwd=None, timeout=300):
    return subprocess.run(
        [ROS2, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd, check=False
    )


def small_bag(path):
    case = synthetic.random_case(seed=5, n_modes=2, seconds=30.0, inputs=2, close_pair=False)
    u, y = synthetic.simulate_case(case)
    return synthetic.write_bag(path, case, u, y)


def test_era_on_a_path_that_does_not_exist_says_so_whatever_the_output(tmp_path):
    done = run("run", "acld_identification", "era", "nosuchbag", "--out", "x.yaml", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == "era: error: no bag at nosuchbag"
    assert not (tmp_path / "x.yaml").exists()


def test_era_warns_about_a_bag_without_metadata_and_still_identifies(tmp_path):
    path = small_bag(tmp_path / "session")
    (path / "metadata.yaml").unlink()
    done = run("run", "acld_identification", "era", str(path), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (
        f"era: warning: bag {path} was not finalized (metadata.yaml is missing (recording was not "
        f"finalized)); identifying from what it holds; `ros2 bag reindex {path}` repairs it"
    ) in done.stderr
    assert "RuntimeWarning" not in done.stderr


def test_a_metadata_type_that_disagrees_with_the_schema_is_said_by_info_and_play(tmp_path):
    path = small_bag(tmp_path / "session")
    document = yaml.safe_load((path / "metadata.yaml").read_text())
    topics = document["rosbag2_bagfile_information"]["topics_with_message_count"]
    first = topics[0]["topic_metadata"]
    schema_type, first["type"] = first["type"], "std_msgs/msg/String"
    (path / "metadata.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
    line = (
        f"{first['name']}: metadata.yaml says std_msgs/msg/String, its MCAP schema is {schema_type}; "
        "the messages are read as the schema's type"
    )
    assert bag.type_disagreements(bag.read_info(path)) == [line]
    info = run("bag", "info", str(path))
    assert info.returncode == 0 and f"ros2 bag info: warning: {line}" in info.stderr
    played = run("bag", "play", str(path), "--playback-duration", "0.2", timeout=120)
    assert f"[WARN] [ros2bag]: {line}" in played.stderr, played.stderr


def test_era_without_a_held_out_fit_says_why_and_writes_strict_json(tmp_path, monkeypatch, capsys):
    """A record whose gaps leave every held-out segment shorter than 10 x the order has no
    held-out fit: the summary line says why (not "fit nan %"), and --json writes null (NaN is
    not JSON)."""
    import json

    from acld_identification import era_cli

    path = small_bag(tmp_path / "session")
    real = era_cli.run(era_cli.build_parser().parse_args([str(path)]))
    assert real["fit_percent"] is not None and 0.0 < real["fit_percent"] <= 100.0
    monkeypatch.setattr(era_cli, "run", lambda args: {**real, "fit_percent": None})
    assert era_cli.main([str(path)]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert "no held-out fit (every held-out segment is shorter than 10 x the order" in line
    assert "nan" not in line
    assert era_cli.main([str(path), "--json"]) == 0
    document = json.loads(capsys.readouterr().out, parse_constant=lambda name: pytest.fail(name))
    assert document["fit_percent"] is None
