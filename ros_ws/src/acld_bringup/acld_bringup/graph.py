"""``ros2 run acld_bringup graph``: start, supervise and stop the testbed's node graph.

One session is one graph: the beam, the speaker, the controller and the recorder (optionally
a voltage excitation source for identification, the identifier, and the Foxglove live view
with ``--foxglove [PORT]``). By default they run composed, in one container process
(``ros2 run acld_bringup compose beam speaker hinf record ... --ros-args --params-file FILE``,
:mod:`acld_bringup.compose`: one executor, no process hop between them); with
``--process-per-node`` each is a separate process started with
``ros2 run PKG EXE --ros-args --params-file FILE``. The one parameter file is standard ROS 2
YAML with a section per node name; :func:`acld_bringup.graph_plan.session_parameters` makes
it from the options (on top of an optional base file), and it is written beside the bag.

Supervision (the core below has no ROS in it and is tested without a graph):

* start: recorder, identifier, controller, excitation and speaker at once; the beam when all
  of them are in the graph, so that everything which answers or records its samples is
  there before the first one (in lockstep the beam also holds its first step until its
  inputs have publishers, ``lockstep_wait_for``, and its laser topic has a matched
  subscription from each node that takes it, ``lockstep_wait_subscribers``; the speaker,
  excitation and controller wait for those takers before they start, so that every reader
  has sample 1: :mod:`acld_core.lockstep`);
* the session ends when its duration has passed (wall seconds in realtime; in lockstep the
  beam takes exactly ``duration / dt`` steps, ``lockstep_duration_s``, and the session ends
  when the inputs applied over its last step are seen on ``/acld/applied_voltage``), on
  Ctrl-C / SIGTERM, or when a child dies;
* stop order: the controller is first switched to ``off`` through its parameter service and
  stopped (so the beam's watchdog holds the actuator at 0 V), then the excitation, speaker,
  beam and identifier, and the recorder last, so that its bag is finalized with everything
  the others published. In lockstep the beam (the clock) is stopped right after the switch to
  ``off``, and the others ``LOCKSTEP_DRAIN_S`` later, so that samples still on their way to
  the recorder arrive while their writers live. Each child gets SIGINT, then SIGTERM, then
  SIGKILL. A container stops its nodes in the same order (``--drain``), on one SIGINT.
* a child that dies on its own is reported with its exit code, the rest of the graph is
  stopped in the same safe order and the command exits with status 3.

The ``excite`` sub-command is the voltage excitation source of the identification sessions:
a speaker-like publisher of a seeded white-noise voltage on ``/acld/control_voltage`` (x axis),
one sample per ``/clock`` tick in lockstep or on a wall timer in realtime.

This module is the command line (and the launch file's arguments); the session's plan is
:mod:`acld_bringup.graph_plan`, the child processes' supervisor
:mod:`acld_bringup.graph_supervisor`, the ROS monitor :mod:`acld_bringup.graph_monitor`, one
session from start to stop :mod:`acld_bringup.graph_session`, the excitation node
:mod:`acld_bringup.excitation` and the progress lines :mod:`acld_bringup.progress`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory

from acld_bringup.errors import GraphError
from acld_bringup.excitation import excitation_main
from acld_bringup.graph_plan import SessionOptions, default_params_file, law_argument, read_params_file
from acld_bringup.graph_session import run_session
from acld_bringup.progress import ProgressLines
from acld_core.contract import (
    CLOCK_MODES,
    CONTROLLERS,
    DESIGN_TEMPERATURE_C,
    FOXGLOVE_HOST,
    FOXGLOVE_PORT,
    SPEAKER_NODE,
    SPEAKER_SIGNALS,
    TREATMENTS,
)
from acld_core.safe_files import read_plain_yaml

#: The launch file's arguments: the ``graph`` options a launched graph takes (it runs until it is
#: stopped, without ``--duration``, ``--swap`` or ``--set``), with their launch descriptions.
#: Their defaults are the command line's (:data:`LAUNCH_ARGUMENTS`).
LAUNCH_DESCRIPTIONS: dict[str, str] = {
    "treatment": f"one of {', '.join(TREATMENTS)}",
    "temperature": "beam temperature, C",
    "stack": "paper, stiff or a stack file",
    "controller": f"law at start, one of {', '.join(CONTROLLERS)}; none: no controller node",
    "controller_file": "controller.yaml for the controller node",
    "signal": f"speaker signal, one of {', '.join(SPEAKER_SIGNALS)}",
    "clock": f"one of {', '.join(CLOCK_MODES)}",
    "bag": "bag directory (default results/session-YYYYmmdd-HHMMSS)",
    "params_file": "base ROS 2 parameter file (default: the installed config/graph.yaml)",
    "excitation": "RMS V of a white voltage excitation (needs controller:=none)",
    "identifier": "also start the identifier node (true/false)",
    "foxglove": "also start the Foxglove live view on this port (empty: none)",
    "process_per_node": "one process per node (true/false; false: every node in one container)",
}


def _launch_arguments() -> dict[str, tuple[str, str]]:
    """name -> (default, description) of each launch argument, the default being the command
    line's (:func:`build_parser`) as launch text (``""`` for none, ``false``)."""
    parser = build_parser()
    arguments = {}
    for name, description in LAUNCH_DESCRIPTIONS.items():
        default = parser.get_default(name)
        text = "" if default is None else str(default).lower() if isinstance(default, bool) else str(default)
        arguments[name] = (text, description)
    return arguments


def presets_dir() -> Path:
    """The launch presets: ``share/acld_bringup/launch/presets`` when installed, else the
    source tree's ``launch/presets``."""
    try:
        installed = Path(get_package_share_directory("acld_bringup")) / "launch" / "presets"
        if installed.is_dir():
            return installed
    except Exception:  # not installed through colcon, or no ament index
        pass
    return Path(__file__).resolve().parents[1] / "launch" / "presets"


def launch_preset(name: str) -> dict[str, str]:
    """The launch arguments of preset ``name`` (``launch/presets/NAME.yaml``, or a path to
    such a file): a mapping of argument names to values. Raises GraphError."""
    path = Path(name) if name.endswith(".yaml") else presets_dir() / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in presets_dir().glob("*.yaml"))
        raise GraphError(f"no launch preset {name!r} (known: {', '.join(known)})")
    document = read_plain_yaml(path, "launch preset", error=GraphError) or {}
    if not isinstance(document, dict):
        raise GraphError(f"launch preset {path} must map argument names to values, got {document!r}")
    unknown = sorted(set(document) - set(LAUNCH_ARGUMENTS))
    if unknown:
        raise GraphError(f"launch preset {path}: unknown arguments {unknown}")
    return {key: "" if value is None else str(value).lower() if isinstance(value, bool) else str(value)
            for key, value in document.items()}  # fmt: skip


def options_from_launch_arguments(values: Mapping[str, str]) -> tuple[SessionOptions, dict[str, Any] | None]:
    """The session options and base parameters named by the launch file's arguments.

    ``values`` maps names of :data:`LAUNCH_ARGUMENTS` to their text, and ``preset`` to a
    preset (:func:`launch_preset`); an argument missing or empty takes the preset's value,
    else its default. Raises GraphError naming a value that is not understood.
    """
    unknown = sorted(set(values) - set(LAUNCH_ARGUMENTS) - {"preset"})
    if unknown:
        raise GraphError(f"unknown launch arguments {unknown}; known: preset, {', '.join(LAUNCH_ARGUMENTS)}")
    preset = launch_preset(values["preset"]) if values.get("preset") else {}
    text = {
        name: str(values.get(name) or preset.get(name) or default).strip()
        for name, (default, _) in LAUNCH_ARGUMENTS.items()
    }

    def number(name: str) -> float:
        try:
            return float(text[name])
        except ValueError as err:
            raise GraphError(f"{name} must be a number, got {text[name]!r}") from err

    for flag in ("identifier", "process_per_node"):
        if text[flag].lower() not in ("true", "false"):
            raise GraphError(f"{flag} must be true or false, got {text[flag]!r}")
    port = None
    if text["foxglove"]:
        try:
            port = int(text["foxglove"])
        except ValueError as err:
            raise GraphError(f"foxglove must be a TCP port, got {text['foxglove']!r}") from err
    params_file = text["params_file"] or default_params_file()
    options = SessionOptions(
        bag=Path(text["bag"]) if text["bag"] else Path("results") / time.strftime("session-%Y%m%d-%H%M%S"),
        treatment=text["treatment"],
        temperature_c=number("temperature"),
        stack=text["stack"],
        law=None if text["controller"] == "none" else text["controller"],
        signal=text["signal"],
        clock=text["clock"],
        controller_file=text["controller_file"],
        excitation_v=number("excitation"),
        identifier=text["identifier"].lower() == "true",
        foxglove_port=port,
        process_per_node=text["process_per_node"].lower() == "true",
    )
    return options, (read_params_file(params_file) if params_file else None)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup graph",
        description="Start the beam, speaker, controller and recorder from one parameter file, composed "
        "in one process (default) or one process each, supervise them and stop them safely "
        "(controller off first, recorder last).",
    )
    parser.add_argument("--treatment", choices=TREATMENTS, default="acld")
    parser.add_argument(
        "--temperature",
        type=float,
        default=DESIGN_TEMPERATURE_C,
        help=f"beam temperature, C (default {DESIGN_TEMPERATURE_C:g})",
    )
    parser.add_argument("--stack", default="paper", help="paper, stiff or a stack file (default paper)")
    parser.add_argument(
        "--controller",
        type=law_argument,
        default="hinf",
        metavar="LAW",
        help=f"law at start: {', '.join(CONTROLLERS)}, a law of --controller-file or an installed "
        "plug-in (the node refuses a name it does not have); none: no controller node",
    )
    parser.add_argument(
        "--controller-file",
        default="",
        help="controller file for the controller node (YAML, .npz or .mat; its law runs under its name)",
    )
    parser.add_argument(
        "--signal", choices=SPEAKER_SIGNALS, default="white", help="speaker signal (default white)"
    )
    parser.add_argument(
        "--duration", type=float, default=10.0, help="sim s in lockstep, wall s in realtime (default 10)"
    )
    parser.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    parser.add_argument("--bag", default=None, help="bag directory (default results/session-YYYYmmdd-HHMMSS)")
    parser.add_argument(
        "--params-file",
        default=None,
        help="base ROS 2 parameter file, a section per node (default: the installed config/graph.yaml)",
    )
    parser.add_argument(
        "--excitation",
        type=float,
        default=0.0,
        help="RMS V of a white voltage excitation (needs --controller none)",
    )
    parser.add_argument("--identifier", action="store_true", help="also start the identifier node")
    parser.add_argument(
        "--foxglove",
        nargs="?",
        type=int,
        const=FOXGLOVE_PORT,
        default=None,
        metavar="PORT",
        help=f"also start the Foxglove live view on ws://{FOXGLOVE_HOST}:PORT (default port {FOXGLOVE_PORT})",
    )
    parser.add_argument(
        "--process-per-node",
        action="store_true",
        help="one process per node (fault tests, a rig); default: every node in one container process",
    )
    parser.add_argument(
        "--swap",
        action="append",
        default=[],
        metavar="T:LAW",
        help="swap the controller to LAW at session time T s (repeatable), e.g. 5:pd",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="T:NODE:PARAM:VALUE",
        help=f"set a node's parameter at session time T s (repeatable), e.g. 10:{SPEAKER_NODE}:signal:sine",
    )
    return parser


#: The launch file's arguments: name -> (default, description).
LAUNCH_ARGUMENTS: dict[str, tuple[str, str]] = _launch_arguments()


def parse_change(text: str) -> tuple[float, str, str, Any]:
    """``"10:acld_speaker:signal:sine"`` -> ``(10.0, "acld_speaker", "signal", "sine")`` (YAML value)."""
    parts = text.split(":", 3)
    try:
        if len(parts) != 4:
            raise ValueError
        return float(parts[0]), parts[1], parts[2], yaml.safe_load(parts[3])
    except (ValueError, yaml.YAMLError) as err:
        raise GraphError(
            f"--set expects T:NODE:PARAM:VALUE such as 10:{SPEAKER_NODE}:signal:sine, got {text!r}"
        ) from err


def parse_swap(text: str) -> tuple[float, str]:
    """``"5:pd"`` -> ``(5.0, "pd")``."""
    time_text, sep, law = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(time_text), law
    except ValueError as err:
        raise GraphError(f"--swap expects T:LAW such as 5:pd, got {text!r}") from err


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "excite":
        return excitation_main([sys.argv[0], *argv[1:]])
    # ros2 run may hand us --ros-args; the graph itself takes none.
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    args = build_parser().parse_args(argv)
    try:
        params_file = args.params_file or default_params_file()
        base = read_params_file(params_file) if params_file else None
        bag = Path(args.bag) if args.bag else Path("results") / time.strftime("session-%Y%m%d-%H%M%S")
        options = SessionOptions(
            bag=bag,
            treatment=args.treatment,
            temperature_c=args.temperature,
            stack=args.stack,
            law=None if args.controller == "none" else args.controller,
            signal=args.signal,
            duration_s=args.duration,
            clock=args.clock,
            controller_file=args.controller_file,
            excitation_v=args.excitation,
            identifier=args.identifier,
            swaps=tuple(parse_swap(text) for text in args.swap),
            changes=tuple(parse_change(text) for text in args.set),
            foxglove_port=args.foxglove,
            process_per_node=args.process_per_node,
        )
        arrangement = "one process per node" if options.process_per_node else "composed"
        print(
            f"[graph] session {bag}: {', '.join(options.roles)} ({arrangement})", file=sys.stderr, flush=True
        )
        outcome = run_session(
            options,
            base,
            install_signal_handlers=True,
            progress=ProgressLines(options.duration_s, options.clock, sys.stderr),
        )
    except GraphError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    codes = ", ".join(f"{role} {code}" for role, code in outcome.exit_codes.items())
    print(f"[graph] {outcome.reason}; stopped {codes}; bag {bag}", file=sys.stderr, flush=True)
    return outcome.exit_status


if __name__ == "__main__":
    sys.exit(main())
