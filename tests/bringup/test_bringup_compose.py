"""Composed nodes in-process: the beam and the speaker in one context, on one executor (each kind).

Each keeps its own name, its own section of one parameter file and its own parameter
services; the lockstep beam's cooperative step and the speaker's /clock callback share one
thread (acld_ros.spin.spin_nodes) and the beam takes exactly lockstep_duration_s / dt steps,
each answered by the speaker. The container's process tests are in test_bringup_graph_ros.py.
"""

from __future__ import annotations

import time

import pytest
import yaml

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from acld_plant.beam_node import BeamNode  # noqa: E402
from acld_plant.speaker_node import SpeakerNode  # noqa: E402
from acld_ros import spin  # noqa: E402
from acld_ros.spin import (  # noqa: E402
    EVENTS_EXECUTOR,
    SINGLE_THREADED_EXECUTOR,
    close_nodes,
    make_executor,
    spin_nodes,
)

KINDS = [
    pytest.param(
        EVENTS_EXECUTOR,
        marks=pytest.mark.skipif(
            not spin.events_executor_available(), reason="this rclpy has no events executor"
        ),
    ),
    SINGLE_THREADED_EXECUTOR,
]


class Until:
    """A stop request for spin_nodes that holds once ``predicate()`` does, or after ``timeout_s``."""

    def __init__(self, predicate, timeout_s: float = 30.0) -> None:
        self.predicate = predicate
        self.deadline = time.monotonic() + timeout_s

    @property
    def requested(self) -> bool:
        return self.predicate() or time.monotonic() > self.deadline


@pytest.mark.parametrize("kind", KINDS)
def test_beam_and_speaker_in_one_process_keep_their_parameters_and_step_together(tmp_path, kind):
    steps = 20
    params = tmp_path / "params.yaml"
    params.write_text(
        yaml.safe_dump(
            {
                "acld_beam": {
                    "ros__parameters": {
                        "clock": "lockstep",
                        "seed": 3,
                        "n_elements": 2,
                        "lockstep_duration_s": steps * 0.005,
                        "lockstep_wait_for": "speaker",
                    }
                },
                "acld_speaker": {"ros__parameters": {"use_sim_time": True, "seed": 11, "signal": "white"}},
            }
        )
    )
    context = Context()
    rclpy.init(args=["compose", "--ros-args", "--params-file", str(params)], context=context)
    executor, _ = make_executor(context, kind)
    nodes = [SpeakerNode(context=context), BeamNode(context=context)]
    speaker, beam = nodes
    caller = rclpy.create_node("acld_compose_caller", context=context, start_parameter_services=False)
    try:
        for node in (*nodes, caller):
            executor.add_node(node)
        assert (beam.get_name(), speaker.get_name()) == ("acld_beam", "acld_speaker")
        assert beam.get_parameter("seed").value == 3 and speaker.get_parameter("seed").value == 11
        assert not beam.has_parameter("signal") and not speaker.has_parameter("lockstep_duration_s")

        spin_nodes(
            executor,
            nodes,
            Until(lambda: beam.stepper.published >= steps and speaker.core.published >= steps),
        )
        # A little more: a beam that went on would publish more samples now.
        spin_nodes(executor, nodes, Until(lambda: False, timeout_s=0.3))
        assert beam.stepper.published == steps and beam.stepper.missed == 0
        assert speaker.core.published == steps

        # Each node's own parameter services answer for it alone.
        for name, parameter, ok in (
            ("acld_speaker", Parameter("seed", value=12), True),
            ("acld_beam", Parameter("lockstep_timeout_s", value=0.4), True),
            ("acld_beam", Parameter("seed", value=4), False),  # read-only while running
        ):
            client = AsyncParameterClient(caller, name)
            assert client.wait_for_services(timeout_sec=10.0)
            future = client.set_parameters([parameter])
            spin_nodes(executor, nodes, Until(future.done, timeout_s=10.0))
            assert future.result().results[0].successful is ok, (name, parameter.name)
        assert speaker.get_parameter("seed").value == 12 and beam.get_parameter("seed").value == 3
        assert beam.get_parameter("lockstep_timeout_s").value == 0.4
    finally:
        executor.remove_node(caller)
        caller.destroy_node()
        close_nodes(executor, nodes, order=("acld_beam",))
        context.try_shutdown()
