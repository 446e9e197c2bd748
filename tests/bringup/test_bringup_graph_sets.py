"""``graph --set T:NODE:PARAM:VALUE`` at any time: a set at 0 s is a start value of the
session's parameter file (in effect from the first sample, whenever the node's parameter
service comes up), a later one is queued until the node's parameter service answers (a node
still starting is not "not available": the set waits for it), never lost."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from acld_bringup.graph import parse_change
from acld_bringup.graph_plan import SessionOptions, session_events, session_parameters
from acld_bringup.metrics import load_session
from acld_core.contract import CONTROLLER_NODE, SPEAKER_NODE


def test_a_set_at_0_s_is_a_start_value_and_no_live_change(tmp_path):
    options = SessionOptions(
        bag=tmp_path / "bag",
        law="hinf",
        swaps=((0.0, "pd"), (2.0, "off")),
        changes=(
            parse_change("0:acld_speaker:amplitude_n:0.0"),
            parse_change("1.5:acld_speaker:signal:sine"),
        ),
    )
    document = session_parameters(options)
    assert document[SPEAKER_NODE]["ros__parameters"]["amplitude_n"] == 0.0
    assert document[CONTROLLER_NODE]["ros__parameters"]["controller"] == "pd"
    assert document[SPEAKER_NODE]["ros__parameters"]["signal"] == "white"  # the 1.5 s one is live
    assert session_events(options) == [
        (1.5, SPEAKER_NODE, "signal", "sine"),
        (2.0, CONTROLLER_NODE, "controller", "off"),
    ]


def _graph(tmp_path, *extra: str) -> subprocess.CompletedProcess:
    command = [
        "ros2", "run", "acld_bringup", "graph", "--controller", "none", "--signal", "white",
        "--bag", str(tmp_path / "session"), *extra,
    ]  # fmt: skip
    return subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.ros
@pytest.mark.timeout(360)
def test_a_lockstep_set_at_0_s_holds_from_the_first_sample(tmp_path):
    done = _graph(tmp_path, "--duration", "2", "--set", "0:acld_speaker:amplitude_n:0.0")
    assert done.returncode == 0, done.stderr[-3000:]
    assert "t = 0 s: acld_speaker amplitude_n -> 0.0 (a start value in the session's parameter file)" in (
        done.stderr
    )
    signals = load_session(tmp_path / "session")
    assert signals.time_s.size == 400 and signals.speaker_seen.all()
    assert np.all(signals.speaker_n == 0.0)  # no white force on any sample, the first included
    assert "amplitude_n: 0.0" in (tmp_path / "session.params.yaml").read_text()


@pytest.mark.ros
@pytest.mark.timeout(360)
def test_a_realtime_set_before_the_node_answers_is_queued_not_lost(tmp_path):
    """0.05 s into a realtime session the composed nodes are still importing: the set waits
    for the speaker's parameter service, then applies."""
    done = _graph(
        tmp_path, "--clock", "realtime", "--duration", "8", "--set", "0.05:acld_speaker:amplitude_n:0.0"
    )
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(x for x in done.stderr.splitlines() if "acld_speaker amplitude_n -> 0.0" in x)
    assert "refused" not in line and "not applied" not in done.stderr, done.stderr[-3000:]
    signals = load_session(tmp_path / "session")
    assert signals.speaker_seen.any()
    assert np.all(signals.speaker_n[-200:] == 0.0)  # the last second: the set holds
