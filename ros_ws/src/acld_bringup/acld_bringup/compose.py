"""``ros2 run acld_bringup compose NAME ... --ros-args --params-file FILE``: nodes in one process.

A container: the named nodes of the testbed run in one process, on one executor (the events
executor where rclpy has it), each with its own name, parameters and parameter services, so
``ros2 param set /acld_controller controller pd`` works as with one process per node. The
parameters come from a standard ROS 2 parameter file with a section per node name (as
``launch_ros`` passes them; ``graph`` writes one per session); each node takes its own
section (and ``/**``). The names are the executables of one node each (:data:`NODES`);
``--help`` lists them::

    ros2 run acld_bringup compose beam speaker hinf record --ros-args --params-file FILE

The nodes are constructed in the graph's start order whatever the order given (the recorder
first, the beam last: :data:`acld_bringup.graph_plan.START_ORDER`) and stopped in its safe stop
order, the recorder last; ``--drain S`` keeps the others spinning S seconds after the beam
has stopped (lockstep: samples still on their way reach the recorder while their writers
live). The container ends on SIGINT or SIGTERM, or when one of its nodes ends its work (the
player after its bag, a recorder whose disk failed: exit code 1). The messages between them
still go through the middleware (no intra-process shortcut), but one process, one interpreter
and one executor thread take the operating system's scheduling and the processes' wake-ups
off every hop.

What composing costs: a crash stops every node of the container, and all of them share one
interpreter lock and one priority. Fault tests and a rig deployment (a real beam, a
controller that must outlive a dead recorder) keep one process per node
(``graph --process-per-node``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from acld_bringup.graph_plan import START_ORDER, stop_sequence
from acld_core.contract import (
    BEAM_NODE,
    CONTROLLER_NODE,
    EXCITATION_NODE,
    FOXGLOVE_NODE,
    IDENTIFIER_NODE,
    PLAYER_NODE,
    RECORDER_NODE,
    SPEAKER_NODE,
)
from acld_ros.spin import run_nodes


@dataclass(frozen=True)
class Composable:
    """One node a container can run.

    Attributes
    ----------
    role : str
        Its role in a session (:data:`acld_bringup.graph_plan.START_ORDER`), which sets the start
        and stop order.
    node : str
        The node's name (its section of the parameter file).
    summary : str
        One line for ``--help``.
    factory : callable
        Returns the node's constructor (imports its module only when asked for).
    """

    role: str
    node: str
    summary: str
    factory: Callable[[], Callable[[], object]]


def _beam():
    from acld_plant.beam_node import BeamNode

    return BeamNode


def _speaker():
    from acld_plant.speaker_node import SpeakerNode

    return SpeakerNode


def _controller(law: str):
    def factory():
        from acld_controller.controller_node import ControllerNode

        return lambda: ControllerNode(law)

    return factory


def _recorder():
    from acld_identification.recorder_node import RecorderNode

    return RecorderNode


def _identifier():
    from acld_identification.identifier_node import IdentifierNode

    return IdentifierNode


def _player():
    from acld_identification.player_node import PlayerNode

    return PlayerNode


def _excitation():
    from acld_bringup.excitation import excitation_class

    return excitation_class()


def _foxglove():
    from acld_bringup.foxglove_bridge import _make_node_class

    return _make_node_class()


#: The nodes a container runs, by the name of their own executable.
NODES: dict[str, Composable] = {
    "beam": Composable("beam", BEAM_NODE, "the simulated beam (acld_plant beam)", _beam),
    "speaker": Composable("speaker", SPEAKER_NODE, "the disturbance speaker (acld_plant speaker)", _speaker),
    "hinf": Composable(
        "controller",
        CONTROLLER_NODE,
        "the controller, H-infinity at start (acld_controller hinf)",
        _controller("hinf"),
    ),
    "pd": Composable(
        "controller", CONTROLLER_NODE, "the controller, PD at start (acld_controller pd)", _controller("pd")
    ),
    "record": Composable(
        "recorder", RECORDER_NODE, "the bag recorder (acld_identification record)", _recorder
    ),
    "identifier": Composable(
        "identifier", IDENTIFIER_NODE, "the live identifier (acld_identification identifier)", _identifier
    ),
    "excite": Composable(
        "excitation", EXCITATION_NODE, "the white voltage excitation (acld_bringup graph excite)", _excitation
    ),
    "foxglove": Composable(
        "foxglove", FOXGLOVE_NODE, "the Foxglove live view (acld_bringup foxglove)", _foxglove
    ),
    "play": Composable(
        "player", PLAYER_NODE, "a bag player, parameter bag (acld_identification play)", _player
    ),
}


def compose_order(names: Sequence[str]) -> tuple[list[str], list[str]]:
    """The names in start order, and their node names in stop order (the beam first).

    Raises
    ------
    ValueError
        A name that is no composable node, or two nodes of one role (one name each).
    """
    unknown = [name for name in names if name not in NODES]
    if unknown:
        raise ValueError(f"no composable node {', '.join(map(repr, unknown))}; known: {', '.join(NODES)}")
    roles = [NODES[name].role for name in names]
    twice = sorted({role for role in roles if roles.count(role) > 1})
    if twice:
        raise ValueError(f"one node per role in a container, got several {', '.join(twice)} nodes")
    rank = {role: index for index, role in enumerate((*START_ORDER, "player"))}
    started = sorted(names, key=lambda name: rank[NODES[name].role])
    by_role = {NODES[name].role: NODES[name].node for name in names}
    stopped = [by_role[role] for role in stop_sequence(list(by_role), lockstep=True)]
    return started, stopped


def build_parser() -> argparse.ArgumentParser:
    listing = "\n".join(f"  {name:<11}{entry.node:<21}{entry.summary}" for name, entry in NODES.items())
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup compose",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run several nodes of the testbed in one process on one executor, each with its "
        "own name, parameters and parameter services. Parameters: --ros-args --params-file FILE, "
        "a section per node name.",
        epilog=f"nodes (name, node name, what):\n{listing}",
    )
    parser.add_argument("names", nargs="+", metavar="NAME", help="the nodes to run (see below)")
    parser.add_argument(
        "--drain",
        type=float,
        default=0.0,
        metavar="S",
        help="at the stop, spin the other nodes S seconds after the beam stopped (default 0)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = argv, []
    if "--ros-args" in argv:
        index = argv.index("--ros-args")
        own, ros_args = argv[:index], argv[index:]
    args = build_parser().parse_args(own)
    try:
        started, stopped = compose_order(args.names)
        if not (args.drain >= 0):
            raise ValueError(f"--drain must be a non-negative time in s, got {args.drain!r}")
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    factories = [NODES[name].factory() for name in started]
    return run_nodes(
        factories, [sys.argv[0], *ros_args], order=stopped, drain_after=BEAM_NODE, drain_s=args.drain
    )


if __name__ == "__main__":
    sys.exit(main())
