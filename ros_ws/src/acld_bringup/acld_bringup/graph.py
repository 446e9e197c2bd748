"""``ros2 run acld_bringup graph``: start, supervise and stop the testbed's node graph.

One session is one graph: the beam, the speaker, the controller and the recorder (optionally
a voltage excitation source for identification, the identifier, and the Foxglove live view
with ``--foxglove [PORT]``). By default they run composed, in one container process
(``ros2 run acld_bringup compose beam speaker hinf record ... --ros-args --params-file FILE``,
:mod:`acld_bringup.compose`: one executor, no process hop between them); with
``--process-per-node`` each is a separate process started with
``ros2 run PKG EXE --ros-args --params-file FILE``. The one parameter file is standard ROS 2
YAML with a section per node name; :func:`session_parameters` makes it from the options (on
top of an optional base file), and it is written beside the bag.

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
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory

from acld_bringup.errors import GraphError
from acld_bringup.parent_death import tied_command
from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    BEAM_NODE,
    BEAM_TEMPERATURE_RANGE_C,
    CLOCK_MODES,
    CLOCK_TOPIC,
    CONTROL_VOLTAGE,
    CONTROLLER_NODE,
    CONTROLLERS,
    DESIGN_TEMPERATURE_C,
    EXCITATION_NODE,
    FOXGLOVE_HOST,
    FOXGLOVE_NODE,
    FOXGLOVE_PORT,
    IDENTIFIER_NODE,
    LAW_NAME_PATTERN,
    LOCKSTEP_DONE_TOPIC,
    RECORDER_NODE,
    SAMPLE_PERIOD_S,
    SAMPLE_RATE_HZ,
    SPEAKER_NODE,
    SPEAKER_SIGNALS,
    TREATMENTS,
    VOLTAGE_TOPIC,
)
from acld_core.lockstep import WAIT_SUBSCRIBERS, publisher_wait_spec, start_wait_line
from acld_core.parameters import DOUBLE, INTEGER, ParameterSpec
from acld_core.safe_files import read_plain_yaml

#: Roles of the graph's nodes, in start order.
START_ORDER = ("recorder", "identifier", "controller", "excitation", "speaker", "foxglove", "beam")
#: The one child of a composed session: the container of every node.
CONTAINER = "compose"
#: Lockstep: time between stopping the beam and stopping the rest, s (see Supervisor).
LOCKSTEP_DRAIN_S = 1.0
#: Roles whose node subscribes to the laser topic /acld/tip_displacement.
TIP_SUBSCRIBERS = ("recorder", "identifier", "controller")
#: Stop order: the actuator's source first, the recorder last.
#: The live view goes first: it can set parameters, the controller's among them.
STOP_ORDER = ("foxglove", "controller", "excitation", "speaker", "beam", "identifier", "recorder")

#: role -> (package, executable, node name)
EXECUTABLES: dict[str, tuple[str, str, str]] = {
    "beam": ("acld_plant", "beam", BEAM_NODE),
    "speaker": ("acld_plant", "speaker", SPEAKER_NODE),
    "controller": ("acld_controller", "hinf", CONTROLLER_NODE),
    "recorder": ("acld_identification", "record", RECORDER_NODE),
    "identifier": ("acld_identification", "identifier", IDENTIFIER_NODE),
    "excitation": ("acld_bringup", "graph", EXCITATION_NODE),
    "foxglove": ("acld_bringup", "foxglove", FOXGLOVE_NODE),
}
#: role -> name of the node in ``ros2 run acld_bringup compose NAME ...`` (acld_bringup.compose).
COMPOSE_NAMES: dict[str, str] = {
    "beam": "beam",
    "speaker": "speaker",
    "controller": "hinf",
    "recorder": "record",
    "identifier": "identifier",
    "excitation": "excite",
    "foxglove": "foxglove",
}


#: Exit status of ``graph`` when a child died on its own.
EXIT_CHILD_DIED = 3


# --------------------------------------------------------------------------------------------
# The session's options and its parameter file (pure)


@dataclass(frozen=True)
class SessionOptions:
    """What one graph session runs.

    Attributes
    ----------
    bag : Path
        Bag directory the recorder writes (must not exist yet).
    treatment : str
        One of ``TREATMENTS``.
    temperature_c : float
        Beam temperature in degrees Celsius.
    stack : str
        ``paper``, ``stiff`` or a stack file.
    law : str
        Controller law at start: ``hinf``, ``pd`` or ``off``; None runs no controller.
    signal : str
        Speaker signal, one of ``SPEAKER_SIGNALS``.
    duration_s : float
        Session length: sim seconds in lockstep, wall seconds in realtime.
    clock : str
        ``lockstep`` or ``realtime``.
    controller_file : str
        controller.yaml for the controller node ('' lets the node design its own).
    excitation_v : float
        RMS of the white voltage excitation in V (0: no excitation source). Used only when
        ``law`` is None (the excitation replaces the controller on the voltage topic).
    identifier : bool
        Also start the identifier node.
    overrides : dict
        ``{node_name: {param: value}}`` applied last (e.g. speaker amplitude, seeds, PD gains).
    swaps : tuple of (float, str)
        Live controller swaps ``(time_s, law)`` through the parameter service, time in the
        session's clock (sim s in lockstep).
    changes : tuple of (float, str, str, value)
        Other live parameter changes ``(time_s, node, parameter, value)``, e.g. the speaker's
        signal switched from white to sine mid-session.
    foxglove_port : int, optional
        Also run the Foxglove live view (``acld_bringup foxglove``) on ws://127.0.0.1:PORT
        (0: any free port); None runs none.
    process_per_node : bool
        One process per node; False (the default) runs them composed in one container.
    """

    bag: Path
    treatment: str = "acld"
    temperature_c: float = DESIGN_TEMPERATURE_C
    stack: str = "paper"
    law: str | None = "hinf"
    signal: str = "white"
    duration_s: float = 10.0
    clock: str = "lockstep"
    controller_file: str = ""
    excitation_v: float = 0.0
    identifier: bool = False
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    swaps: tuple[tuple[float, str], ...] = ()
    changes: tuple[tuple[float, str, str, Any], ...] = ()
    foxglove_port: int | None = None
    process_per_node: bool = False

    def __post_init__(self) -> None:
        if self.treatment not in TREATMENTS:
            raise GraphError(f"treatment must be one of {TREATMENTS}, got {self.treatment!r}")
        if self.law is not None and not is_law_name(self.law):
            raise GraphError(
                f"law must be one of {CONTROLLERS}, the name of a law of a controller file or plug-in, "
                f"or None, got {self.law!r}"
            )
        if self.signal not in SPEAKER_SIGNALS:
            raise GraphError(f"signal must be one of {SPEAKER_SIGNALS}, got {self.signal!r}")
        if self.clock not in CLOCK_MODES:
            raise GraphError(f"clock must be one of {CLOCK_MODES}, got {self.clock!r}")
        # The beam's own range: a temperature it would refuse at start is refused here, before
        # any child runs.
        low_c, high_c = BEAM_TEMPERATURE_RANGE_C
        if not (math.isfinite(self.temperature_c) and low_c <= self.temperature_c <= high_c):
            raise GraphError(
                f"temperature_c must lie in [{low_c:g}, {high_c:g}] C (the beam's range), "
                f"got {self.temperature_c!r}"
            )
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise GraphError(f"duration_s must be a positive time in s, got {self.duration_s!r}")
        if not (math.isfinite(self.excitation_v) and self.excitation_v >= 0):
            raise GraphError(
                f"excitation_v must be a non-negative RMS voltage in V, got {self.excitation_v!r}"
            )
        for time_s, law in self.swaps:
            if not is_law_name(law):
                raise GraphError(f"swap law must be one of {CONTROLLERS} or a law's name, got {law!r}")
            if not (math.isfinite(time_s) and 0 <= time_s < self.duration_s):
                raise GraphError(f"swap time must lie in [0, duration_s={self.duration_s}) s, got {time_s!r}")
        for time_s, node, name, _ in self.changes:
            if not (math.isfinite(time_s) and 0 <= time_s < self.duration_s):
                raise GraphError(
                    f"change time must lie in [0, duration_s={self.duration_s}) s, got {time_s!r}"
                )
            if not (isinstance(node, str) and node and isinstance(name, str) and name):
                raise GraphError(f"a change names a node and a parameter, got {node!r} and {name!r}")
        if self.foxglove_port is not None and not (
            isinstance(self.foxglove_port, int) and 0 <= self.foxglove_port <= 65535
        ):
            raise GraphError(f"foxglove_port must be a TCP port in [0, 65535], got {self.foxglove_port!r}")
        if self.swaps and self.law is None:
            raise GraphError("swaps need a controller (law must not be None)")

    @property
    def roles(self) -> tuple[str, ...]:
        """The children this session starts, in start order."""
        wanted = {"recorder", "speaker", "beam"}
        if self.law is not None:
            wanted.add("controller")
        elif self.excitation_v > 0:
            wanted.add("excitation")
        if self.identifier:
            wanted.add("identifier")
        if self.foxglove_port is not None:
            wanted.add("foxglove")
        return tuple(role for role in START_ORDER if role in wanted)


def session_changes(options: SessionOptions) -> list[tuple[float, str, str, Any]]:
    """Every parameter change of a session: its swaps (``controller`` of the controller node)
    and its other changes, ``(time s, node, parameter, value)``."""
    return [(at, CONTROLLER_NODE, "controller", law) for at, law in options.swaps] + list(options.changes)


def session_events(options: SessionOptions) -> list[tuple[float, str, str, Any]]:
    """The live parameter changes of a session (its swaps and changes) after 0 s, in time order.

    A change at 0 s is no live change: :func:`session_parameters` writes it into the session's
    parameter file, so it holds from the node's first sample whenever its parameter service
    comes up (a set through the service at 0 s could miss a node still starting)."""
    return sorted((e for e in session_changes(options) if e[0] > 0), key=lambda event: event[0])


def session_parameters(
    options: SessionOptions, base: Mapping[str, Any] | None = None, until_stopped: bool = False
) -> dict[str, Any]:
    """The session's parameter file as a mapping ``{node_name: {"ros__parameters": {...}}}``.

    ``base`` (a parsed parameter file) supplies defaults; the options override it, and
    ``options.overrides`` override both. Nodes other than the beam get ``use_sim_time`` in
    lockstep. The lockstep beam takes ``options.duration_s`` of steps, or, ``until_stopped``
    (a launched graph, which has no duration), steps until it is stopped.
    """
    document: dict[str, Any] = copy.deepcopy(dict(base or {}))
    lockstep = options.clock == "lockstep"
    start_waits: dict[str, int] = {}

    def section(role: str) -> dict[str, Any]:
        node = EXECUTABLES[role][2]
        entry = document.setdefault(node, {})
        if not isinstance(entry, dict):
            raise GraphError(f"parameter file section {node!r} must be a mapping, got {entry!r}")
        params = entry.setdefault("ros__parameters", {})
        if not isinstance(params, dict):
            raise GraphError(f"{node}.ros__parameters must be a mapping, got {params!r}")
        return params

    beam = section("beam")
    beam.update(
        treatment=options.treatment,
        stack=options.stack,
        temperature_c=float(options.temperature_c),
        clock=options.clock,
    )
    if lockstep:
        # Hold the first step until the inputs of this session have their publishers.
        inputs = ["speaker"]
        if options.law is not None or options.excitation_v > 0:
            inputs.insert(0, CONTROL_VOLTAGE.name)
        beam["lockstep_wait_for"] = ",".join(inputs)
        # Exactly duration / dt steps, then none: the session's length does not depend on when
        # the stop reaches the beam.
        beam["lockstep_duration_s"] = 0.0 if until_stopped else float(options.duration_s)
        # ... and until everything that takes the laser samples is matched, and the writers of
        # the speaker, the controller and the excitation have seen those takers first, so that
        # every reader has sample 1 however late its discovery came (acld_core.lockstep).
        takers = sum(role in TIP_SUBSCRIBERS for role in options.roles)
        beam[WAIT_SUBSCRIBERS] = takers
        start_waits = {"speaker": takers, "excitation": takers, "controller": takers - 1}
    speaker = section("speaker")
    speaker["signal"] = options.signal
    recorder = section("recorder")
    recorder["output"] = str(options.bag)
    if options.law is not None:
        controller = section("controller")
        controller.update(
            controller=options.law,
            treatment=options.treatment,
            stack=options.stack,
        )
        if options.controller_file:
            controller["controller_file"] = str(options.controller_file)
    elif options.excitation_v > 0:
        section("excitation")["amplitude_v"] = float(options.excitation_v)
    if options.identifier:
        section("identifier")
    if options.foxglove_port is not None:
        section("foxglove")["port"] = int(options.foxglove_port)
    for role in options.roles:
        params = section(role)
        if role not in ("beam", "foxglove"):  # the live view keeps wall timers
            params["use_sim_time"] = lockstep
        if lockstep and start_waits.get(role, 0) > 0:
            params[WAIT_SUBSCRIBERS] = start_waits[role]
    for node, params in options.overrides.items():
        entry = document.setdefault(node, {}).setdefault("ros__parameters", {})
        entry.update(dict(params))
    # Swaps and changes at 0 s: start values (the live ones are session_events').
    for at, node, name, value in session_changes(options):
        if at > 0:
            continue
        document.setdefault(node, {}).setdefault("ros__parameters", {})[name] = value
    return document


def read_params_file(path: str | os.PathLike) -> dict[str, Any]:
    """Parse a ROS 2 parameter file; raise GraphError naming the problem."""
    path = Path(path)
    document = read_plain_yaml(path, "parameter file", error=GraphError)
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise GraphError(f"parameter file {path} must hold a mapping of node names, got {document!r}")
    for node, entry in document.items():
        if not isinstance(entry, dict) or "ros__parameters" not in entry:
            raise GraphError(f"parameter file {path}: section {node!r} lacks 'ros__parameters'")
    return document


def default_params_file() -> Path | None:
    """The installed template ``share/acld_bringup/config/graph.yaml`` (None if not installed)."""
    try:
        path = Path(get_package_share_directory("acld_bringup")) / "config" / "graph.yaml"
    except Exception:  # not installed through colcon, or no ament index
        return None
    return path if path.exists() else None


def write_params_file(path: str | os.PathLike, document: Mapping[str, Any]) -> Path:
    """Write a parameter file (standard ROS 2 YAML) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(dict(document), sort_keys=False), encoding="utf-8")
    return path


def params_path_for(bag: str | os.PathLike) -> Path:
    """Where a session's parameter file is kept: ``BAG.params.yaml`` beside the bag directory."""
    bag = Path(bag)
    return bag.with_name(bag.name + ".params.yaml")


@dataclass(frozen=True)
class GraphNode:
    """One node of a session as a launcher starts it (``graph`` or ``graph.launch.py``).

    Attributes
    ----------
    role : str
        The node's role in the session (``beam``, ``speaker``, ...; see START_ORDER).
    package, executable : str
        What ``ros2 run`` (or launch_ros's ``Node``) starts.
    name : str
        The node's name (``__node`` remapping).
    arguments : tuple of str
        Arguments before ``--ros-args`` (the excitation's ``excite``).
    parameters : dict
        The node's parameters (its section of the session's parameter file).
    """

    role: str
    package: str
    executable: str
    name: str
    arguments: tuple[str, ...]
    parameters: Mapping[str, Any]

    def command(self, params_file: str | os.PathLike) -> list[str]:
        """``ros2 run`` command line of this node with the session's parameter file (a
        container, ``name`` empty, takes no node-name remapping: it would rename every node)."""
        remap = ["-r", f"__node:={self.name}"] if self.name else []
        return [
            "ros2", "run", self.package, self.executable, *self.arguments,
            "--ros-args", *remap, "--params-file", str(params_file),
        ]  # fmt: skip


def graph_nodes(
    options: SessionOptions, base: Mapping[str, Any] | None = None, until_stopped: bool = False
) -> list[GraphNode]:
    """The nodes of a session in start order, with their parameters: what ``graph`` starts
    (one ``ros2 run`` per node on the session's parameter file) and what
    ``launch/graph.launch.py`` starts (one launch_ros ``Node`` each).

    Parameters
    ----------
    options : SessionOptions
    base : mapping, optional
        A parsed parameter file the options are applied on (:func:`session_parameters`).
    until_stopped : bool
        A graph without a duration (the launch file's): see :func:`session_parameters`.
    """
    document = session_parameters(options, base, until_stopped)
    nodes = []
    for role in options.roles:
        package, executable, name = EXECUTABLES[role]
        nodes.append(
            GraphNode(
                role=role,
                package=package,
                executable=executable,
                name=name,
                arguments=("excite",) if role == "excitation" else (),
                parameters=copy.deepcopy(document[name]["ros__parameters"]),
            )
        )
    return nodes


def graph_container(
    options: SessionOptions, base: Mapping[str, Any] | None = None, until_stopped: bool = False
) -> GraphNode:
    """The container of a composed session (``ros2 run acld_bringup compose NAME ...``): its
    ``parameters`` are the whole parameter file, a section per node (``until_stopped``: see
    :func:`session_parameters`).

    In lockstep it drains LOCKSTEP_DRAIN_S after the beam stopped, as the supervisor does
    between the processes of a session run one process per node.
    """
    document = session_parameters(options, base, until_stopped)
    names = tuple(COMPOSE_NAMES[role] for role in options.roles)
    drain = ("--drain", f"{LOCKSTEP_DRAIN_S:g}") if options.clock == "lockstep" else ()
    return GraphNode(CONTAINER, "acld_bringup", "compose", "", (*names, *drain), document)


def child_command(role: str, params_file: str | os.PathLike) -> list[str]:
    """``ros2 run`` command line of one child."""
    package, executable, node = EXECUTABLES[role]
    arguments = ("excite",) if role == "excitation" else ()
    return GraphNode(role, package, executable, node, arguments, {}).command(params_file)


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


# --------------------------------------------------------------------------------------------
# Supervisor core (no ROS): what to start, in which order to stop, what happened


class Child:
    """One supervised child process in its own process group, output to a log file."""

    def __init__(self, role: str, command: Sequence[str], log_path: Path, env: Mapping[str, str] | None):
        self.role = role
        self.command = list(command)
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("wb")
        # Own session: a Ctrl-C on the terminal reaches the supervisor only, which then stops
        # the children in the safe order. Tied to the supervisor: if it is killed before it
        # could stop them, each child gets SIGTERM (a recorder still finalizes its bag) rather
        # than living on in a domain the next graph may claim.
        self.popen = subprocess.Popen(
            tied_command(self.command),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=dict(env) if env is not None else None,
            start_new_session=True,
        )

    def poll(self) -> int | None:
        return self.popen.poll()

    def signal(self, signum: int) -> None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signum)
            except (ProcessLookupError, PermissionError):
                pass

    def stop(self, grace_s: float) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL; the exit code."""
        for signum, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self.signal(signum)
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        try:  # anything left in the group (a node whose ros2 run wrapper already exited)
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._log.close()
        return self.popen.returncode

    def tail(self, lines: int = 15) -> str:
        try:
            self._log.flush()
        except ValueError:
            pass
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])


@dataclass
class Outcome:
    """How a session ended.

    Attributes
    ----------
    reason : str
        ``finished`` (duration reached), ``interrupted`` (Ctrl-C / SIGTERM) or ``child_died``.
    failed : str or None
        Role of the child that died on its own.
    failed_code : int or None
        Its exit code (negative: killed by that signal).
    exit_codes : dict
        Exit code of every child after the stop, by role.
    stop_sequence : list of str
        Roles in the order they were stopped.
    """

    reason: str
    failed: str | None = None
    failed_code: int | None = None
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    stop_sequence: list[str] = field(default_factory=list)

    @property
    def exit_status(self) -> int:
        return EXIT_CHILD_DIED if self.reason == "child_died" else 0


def stop_sequence(roles: Sequence[str], lockstep: bool = False) -> list[str]:
    """The roles present in ``roles`` in safe stop order (unknown roles just before the recorder).

    In lockstep the beam goes first: it is the clock, so once it stops nothing else publishes,
    and the samples still on their way to the recorder can arrive while their writers live.
    """
    known = [role for role in STOP_ORDER if role in roles]
    if lockstep and "beam" in known:
        known.remove("beam")
        known.insert(0, "beam")
    unknown = [role for role in roles if role not in STOP_ORDER]
    if "recorder" in known:
        known.remove("recorder")
        return [*known, *unknown, "recorder"]
    return [*known, *unknown]


def start_sequence(roles: Sequence[str]) -> list[str]:
    """The roles in start order (a container, :data:`CONTAINER`, alone)."""
    if list(roles) == [CONTAINER]:
        return [CONTAINER]
    unknown = [role for role in roles if role not in START_ORDER]
    if unknown:
        raise GraphError(f"unknown roles {unknown}; expected some of {START_ORDER} or {CONTAINER} alone")
    return [role for role in START_ORDER if role in roles]


class Supervisor:
    """Starts children in order, watches them, stops them in the safe order.

    Parameters
    ----------
    commands : dict
        ``{role: command line}``.
    log_dir : Path
        One log file per child, ``ROLE.log``.
    env : dict, optional
        Environment of the children (default: this process's).
    grace_s : float
        Time each child is given to exit after SIGINT, s.
    before_stop : callable, optional
        Called once before the stop sequence (the shell switches the controller off there).
    on_event : callable, optional
        ``on_event(text)`` for progress lines (default: print to stderr).
    lockstep_drain_s : float, optional
        Lockstep graphs: stop the beam first, then wait this long (s) before stopping the
        others, so that the recorder receives every sample still in flight, including
        reliable repairs of samples its transport dropped while it was descheduled.
    """

    def __init__(
        self,
        commands: Mapping[str, Sequence[str]],
        log_dir: str | os.PathLike,
        env: Mapping[str, str] | None = None,
        grace_s: float = 5.0,
        before_stop: Callable[[], None] | None = None,
        on_event: Callable[[str], None] | None = None,
        lockstep_drain_s: float | None = None,
    ):
        self.commands = {role: list(command) for role, command in commands.items()}
        self.lockstep_drain_s = lockstep_drain_s
        self.order = start_sequence(list(self.commands))
        self.log_dir = Path(log_dir)
        self.env = dict(env) if env is not None else dict(os.environ)
        self.grace_s = float(grace_s)
        self.before_stop = before_stop
        self._t0 = time.monotonic()
        self.on_event = on_event or (
            lambda text: print(
                f"[graph +{time.monotonic() - self._t0:.2f} s] {text}", file=sys.stderr, flush=True
            )
        )
        self.children: dict[str, Child] = {}
        self._interrupted = threading.Event()
        self._stopped = False

    def interrupt(self) -> None:
        """Ask the supervisor to stop the graph (safe from a signal handler)."""
        self._interrupted.set()

    @property
    def interrupted(self) -> bool:
        return self._interrupted.is_set()

    def start(self, ready: Callable[[str], bool] | None = None, ready_timeout_s: float = 30.0) -> str | None:
        """Start the children: all but the last at once, then, once they are ready, the last.

        The last in start order is the beam, whose first sample must find everything that
        answers or records it; ``ready(role)`` tells when a child is up (its node is in the
        graph). Returns None when all started, else the role of a child that died while
        starting.
        """
        if not self.order:
            return None
        *first, last = self.order
        for role in first:
            self.children[role] = Child(role, self.commands[role], self.log_dir / f"{role}.log", self.env)
        deadline = time.monotonic() + ready_timeout_s
        waiting = list(first) if ready is not None else []
        while waiting:
            for role in list(waiting):
                if self.children[role].poll() is not None:
                    return role
                if ready(role):
                    waiting.remove(role)
            if not waiting or self.interrupted:
                break
            if time.monotonic() > deadline:
                self.on_event(f"not seen in the graph after {ready_timeout_s:g} s: {', '.join(waiting)}")
                break
            time.sleep(0.05)
        if self.interrupted:
            return None
        self.on_event(f"started {', '.join(first)}; starting {last}" if first else f"starting {last}")
        self.children[last] = Child(last, self.commands[last], self.log_dir / f"{last}.log", self.env)
        return None

    def dead_child(self) -> tuple[str, int] | None:
        """The first child (in start order) that has exited, with its exit code."""
        for role in self.order:
            child = self.children.get(role)
            if child is not None:
                code = child.poll()
                if code is not None:
                    return role, code
        return None

    def watch(self, done: Callable[[], bool], poll_s: float = 0.05) -> Outcome:
        """Wait until ``done()``, an interrupt or a child's death; then stop everything."""
        while True:
            dead = self.dead_child()
            if dead is not None:
                role, code = dead
                self.on_event(f"{role} exited on its own with code {code}; stopping the graph")
                tail = self.children[role].tail()
                if tail:
                    self.on_event(f"last lines of {role}:\n{tail}")
                outcome = Outcome("child_died", failed=role, failed_code=code)
                break
            if self.interrupted:
                outcome = Outcome("interrupted")
                break
            if done():
                outcome = Outcome("finished")
                break
            time.sleep(poll_s)
        self.stop(outcome)
        return outcome

    def stop(self, outcome: Outcome | None = None) -> Outcome:
        """Stop every child in the safe order (idempotent)."""
        outcome = outcome or Outcome("interrupted")
        if self._stopped:
            return outcome
        self._stopped = True
        if self.before_stop is not None and ({"controller", CONTAINER} & set(self.children)):
            try:
                self.before_stop()
            except Exception as err:  # the stop must go on whatever the parameter call did
                self.on_event(f"could not switch the controller off before stopping: {err}")
        lockstep = self.lockstep_drain_s is not None
        for role in stop_sequence(list(self.children), lockstep=lockstep):
            code = self.children[role].stop(self.grace_s)
            outcome.stop_sequence.append(role)
            outcome.exit_codes[role] = code
            self.on_event(f"stopped {role} (exit code {code})")
            if lockstep and role == "beam" and "recorder" in self.children:
                time.sleep(self.lockstep_drain_s)
        return outcome


# --------------------------------------------------------------------------------------------
# ROS shell: the session's monitor (clock, node discovery, live swaps) and the excitation node


class GraphMonitor:
    """An rclpy node in the supervisor: reads /clock, sees nodes appear, swaps controllers."""

    def __init__(self, lockstep: bool):
        import rclpy
        from rclpy.context import Context
        from rosgraph_msgs.msg import Clock

        from acld_ros.spin import close_executor, make_executor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node(
            f"acld_graph_{os.getpid()}", context=self.context, start_parameter_services=False
        )
        self._close_executor = close_executor
        self.executor, self.executor_name = make_executor(self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0
        self.clock_messages = 0
        #: Lockstep: stamp of the newest report of applied inputs, s (the beam's last step
        #: closed: its report stamped t_N comes after the step's inputs were applied).
        self.stepped_s = 0.0
        #: Lockstep: sim time of the beam's last step once it said so (latched), s; else None.
        self.finished_s: float | None = None
        if lockstep:
            from geometry_msgs.msg import Vector3Stamped

            from acld_ros.topics import LATCHED_QOS

            self.node.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, 10)
            self.node.create_subscription(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, self._on_applied, 10)
            # A container's beam can take every step before this node is matched: the applied
            # voltages are then missed, the latched word that it is done is not.
            self.node.create_subscription(Clock, LOCKSTEP_DONE_TOPIC, self._on_done, LATCHED_QOS)
        self._lock = threading.Lock()
        self._clients: dict[str, Any] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _on_clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.clock_messages += 1

    def _on_done(self, msg) -> None:
        self.finished_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_applied(self, msg) -> None:
        self.stepped_s = max(self.stepped_s, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                with self._lock:
                    self.executor.spin_once(timeout_sec=0.02)
            except Exception:  # shutdown race
                if not self._running:
                    return
                time.sleep(0.02)

    def node_names(self) -> set[str]:
        with self._lock:
            return {name for name, _ in self.node.get_node_names_and_namespaces()}

    def set_controller(self, law: str, timeout_s: float = 2.0) -> str | None:
        """Set ``/acld_controller controller`` to ``law``; None on success, else the reason."""
        return self.set_parameter(CONTROLLER_NODE, "controller", law, timeout_s)

    def _client(self, service: str):
        """The session's one SetParameters client of ``service`` (made on first use)."""
        from rcl_interfaces.srv import SetParameters

        with self._lock:
            # One client per service for the session: a fresh client's first answer is the one
            # Fast DDS can lose (acld_core.retry), and a kept client pays discovery once.
            client = self._clients.get(service)
            if client is None:
                client = self._clients[service] = self.node.create_client(SetParameters, service)
        return client

    def parameters_ready(self, node: str) -> bool:
        """Whether ``/node``'s parameter service answers now (a node still starting has none)."""
        client = self._client(f"/{node}/set_parameters")
        with self._lock:
            return bool(client.service_is_ready())

    def set_parameter(self, node: str, name: str, value: Any, timeout_s: float = 2.0) -> str | None:
        """Set parameter ``name`` of ``/node`` through its parameter service; None or the reason."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        from acld_ros.services import call_once, sleep_until

        if isinstance(value, bool):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        elif isinstance(value, int):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        elif isinstance(value, float):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(value))
        service = f"/{node}/set_parameters"
        client = self._client(service)
        if not client.wait_for_service(timeout_sec=timeout_s):
            return f"parameter service {service} not available"
        request = SetParameters.Request(parameters=[Parameter(name=name, value=parameter_value)])
        # Sent once, so a refused set is counted once by the node (acld_ros.services.call_once).
        response = call_once(
            lambda: client.call_async(request),
            lambda: client.call_async(SetParameters.Request(parameters=[])),
            (client, client.srv_name),
            sleep_until,
            timeout_s,
            withdraw=client.remove_pending_request,
        )
        if response is None:
            return f"no answer from {service} in {timeout_s} s"
        result = response.results[0]
        return None if result.successful else (result.reason or "refused")

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self._close_executor(self.executor, self.node)
        self.node.destroy_node()
        self.context.try_shutdown()


def run_session(
    options: SessionOptions,
    base_params: Mapping[str, Any] | None = None,
    log_dir: str | os.PathLike | None = None,
    env: Mapping[str, str] | None = None,
    on_event: Callable[[str], None] | None = None,
    progress: Callable[[float], None] | None = None,
    install_signal_handlers: bool = False,
) -> Outcome:
    """Run one session through the real graph; return how it ended.

    Parameters
    ----------
    options : SessionOptions
    base_params : dict, optional
        A parsed parameter file the options are applied on.
    log_dir : path, optional
        Child logs (default ``BAG.logs`` beside the bag).
    env : dict, optional
        Environment of the children and of the monitor (ROS_DOMAIN_ID ...).
    on_event : callable, optional
        Receives progress lines.
    progress : callable, optional
        ``progress(elapsed_s)`` with the session time reached, called while it runs.
    install_signal_handlers : bool
        Turn SIGINT/SIGTERM into a clean stop (for the command line).
    """
    bag = Path(options.bag)
    if bag.exists():
        raise GraphError(f"bag {bag} already exists; choose another name (bags are never overwritten)")
    document = session_parameters(options, base_params)
    params_file = write_params_file(params_path_for(bag), document)
    log_dir = Path(log_dir) if log_dir is not None else bag.with_name(bag.name + ".logs")
    if options.process_per_node:
        commands = {
            node.role: node.command(params_file.resolve()) for node in graph_nodes(options, base_params)
        }
    else:
        commands = {CONTAINER: graph_container(options, base_params).command(params_file.resolve())}
    env = dict(env) if env is not None else dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    saved_env = {key: os.environ.get(key) for key in ("ROS_DOMAIN_ID",)}
    if "ROS_DOMAIN_ID" in env:
        os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    lockstep = options.clock == "lockstep"
    monitor = GraphMonitor(lockstep)
    for key, value in saved_env.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value

    def switch_off() -> None:
        reason = monitor.set_controller("off", timeout_s=1.0)
        if reason is not None:
            raise RuntimeError(reason)
        # Let the beam apply the 0 V command for a few samples before the controller goes.
        time.sleep(0.1)

    # A container drains inside the grace its SIGINT gives it (one process per node: between two).
    grace_s = 5.0 + (LOCKSTEP_DRAIN_S if lockstep and not options.process_per_node else 0.0)
    supervisor = Supervisor(
        commands,
        log_dir,
        env=env,
        grace_s=grace_s,
        before_stop=switch_off if options.law is not None else None,
        on_event=on_event,
        lockstep_drain_s=LOCKSTEP_DRAIN_S if lockstep else None,
    )
    previous = {}
    if install_signal_handlers:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda *_: supervisor.interrupt())
    try:
        nodes = {role: EXECUTABLES[role][2] for role in options.roles}
        for at, node, name, value in session_changes(options):
            if at <= 0:
                supervisor.on_event(
                    f"t = 0 s: {node} {name} -> {value} (a start value in the session's parameter file)"
                    + ("" if node in nodes.values() else f"; no node {node} runs in this session")
                )
        # A container's nodes start together, in start order, inside it: nothing to wait for.
        failed = supervisor.start(ready=lambda role: nodes.get(role, role) in monitor.node_names())
        if failed is not None:
            code = supervisor.children[failed].poll()
            supervisor.on_event(f"{failed} exited while starting with code {code}")
            tail = supervisor.children[failed].tail()
            if tail:
                supervisor.on_event(f"last lines of {failed}:\n{tail}")
            return supervisor.stop(Outcome("child_died", failed=failed, failed_code=code))
        start_wall = time.monotonic()
        # The changes at 0 s are start values of the session's parameter file (session_events).
        events = session_events(options)

        def elapsed() -> float:
            return monitor.sim_time_s if lockstep else time.monotonic() - start_wall

        # Lockstep: the beam's last step (duration / dt) closed, up to rounding of the stamps.
        last_step_s = options.duration_s - 0.5 * SAMPLE_PERIOD_S

        def done() -> bool:
            now = elapsed()
            for event in [e for e in events if now >= e[0]]:
                at, node, name, value = event
                if any(e[1] == node for e in events[: events.index(event)]):
                    continue  # an earlier change of the same node is still queued: keep the order
                if not monitor.parameters_ready(node):
                    continue  # queued until the node's parameter service answers
                events.remove(event)
                reason = monitor.set_parameter(node, name, value)
                late = f" (due at {at:g} s, queued until the node's parameter service answered)"
                supervisor.on_event(
                    f"t = {now:.3f} s: {node} {name} -> {value}"
                    + (late if now - at > 0.5 else "")
                    + (f" refused: {reason}" if reason else "")
                )
            if progress is not None:
                progress(now)
            if lockstep:
                return monitor.stepped_s >= last_step_s or monitor.finished_s is not None
            return now >= options.duration_s

        outcome = supervisor.watch(done)
        for at, node, name, value in events:
            supervisor.on_event(
                f"t = {at:g} s: {node} {name} -> {value} not applied: /{node}/set_parameters never answered "
                "during the session"
            )
        return outcome
    finally:
        supervisor.stop()
        monitor.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


# --------------------------------------------------------------------------------------------
# The excitation node (identification sessions): white voltage on /acld/control_voltage


#: What the excitation does once the takers are seen (its parameter text and its log line).
EXCITATION_STARTS = "creates its publisher"
#: Parameters of the ``acld_excitation`` node (all read-only).
EXCITATION_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("amplitude_v", 1.0, DOUBLE, "RMS of the white voltage, V", 0.0, 1000.0),
    ParameterSpec("seed", 7, INTEGER, "noise seed", 0, 2**31 - 1),
    ParameterSpec("sample_rate_hz", SAMPLE_RATE_HZ, DOUBLE, "sample rate (realtime), Hz", 1.0, 10000.0),
    publisher_wait_spec(EXCITATION_STARTS),
)


def excitation_class():
    """The ``acld_excitation`` node class (rclpy is imported here, not with this module)."""
    import numpy as np
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from acld_ros.parameters import declare, guard_parameter_sets
    from acld_ros.spin import laser_start_ready, start_when
    from acld_ros.topics import SIGNAL_QOS, ns_to_stamp, signal_publisher_qos, stamp_to_ns

    class Excitation(Node):
        """Seeded white-noise voltage, one sample per /clock tick (lockstep) or per timer tick."""

        def __init__(self, **node_options: Any) -> None:
            super().__init__(EXCITATION_NODE, **node_options)
            values = declare(self, EXCITATION_PARAMETERS)
            guard_parameter_sets(self)
            self.amplitude = float(values["amplitude_v"])
            self.rate = float(values["sample_rate_hz"])
            self.seed = int(values["seed"])
            self.lockstep = bool(self.get_parameter("use_sim_time").value)
            wait = int(values[WAIT_SUBSCRIBERS])
            self.wait_subscribers = wait if self.lockstep else 0
            self.publisher = None
            if not self.lockstep:
                self.publisher = self.create_publisher(
                    Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(False)
                )
                self.create_timer(1.0 / self.rate, self.on_timer)
                return
            # The /clock reader from the start (the beam waits for the publisher, not for it).
            self.create_subscription(Clock, CLOCK_TOPIC, self.on_clock, SIGNAL_QOS)
            if not self.wait_subscribers:
                self.start_publishing()
            else:
                self.get_logger().info(start_wait_line(self.wait_subscribers, EXCITATION_STARTS))
                start_when(self, laser_start_ready(self, self.wait_subscribers), self.start_publishing)

        def start_publishing(self) -> None:
            # Rule 2 of acld_core.lockstep: the writer, created once every reader is known.
            self.publisher = self.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(True))

        def value(self, stamp_ns: int) -> float:
            # A pure function of (seed, sample index): reproducible, independent of delivery.
            index = round(stamp_ns * 1e-9 * self.rate)
            rng = np.random.default_rng([self.seed, index])
            return self.amplitude * float(rng.standard_normal())

        def publish_at(self, stamp_ns: int) -> None:
            msg = Vector3Stamped()
            msg.header.stamp = ns_to_stamp(stamp_ns)
            msg.header.frame_id = "excitation"
            msg.vector.x = self.value(stamp_ns)
            self.publisher.publish(msg)

        def on_clock(self, msg) -> None:
            if self.publisher is not None:  # else no sample is asked for yet
                self.publish_at(stamp_to_ns(msg.clock))

        def on_timer(self) -> None:
            self.publish_at(self.get_clock().now().nanoseconds)

    return Excitation


def excitation_main(args: Sequence[str]) -> int:
    """Run the ``acld_excitation`` node (``graph excite --ros-args ...``)."""
    from acld_ros.spin import run_node

    return run_node(excitation_class(), list(args))


# --------------------------------------------------------------------------------------------
# Command line


def is_law_name(name: object) -> bool:
    """A name the controller node may run: a built-in one, or any law name
    (:data:`acld_core.contract.LAW_NAME_PATTERN`); whether the node has it is the node's to say."""
    return isinstance(name, str) and (name in CONTROLLERS or re.fullmatch(LAW_NAME_PATTERN, name) is not None)


def law_argument(text: str) -> str:
    """argparse type of ``--controller``: ``none`` or a law name."""
    if text == "none" or is_law_name(text):
        return text
    raise argparse.ArgumentTypeError(f"{text!r} is no law name (a letter, then letters, digits, _ - or .)")


#: A progress line every this many seconds of session time (or of wall time, realtime).
PROGRESS_EVERY_S = 10.0


class ProgressLines:
    """``graph``'s progress while a session runs: one line each :data:`PROGRESS_EVERY_S` of
    session time, ``[graph] session time 20 of 60 s (realtime)``, in a log as on a terminal.

    Parameters
    ----------
    duration_s : float
        The session's length, s.
    clock : str
        ``realtime`` or ``lockstep`` (said in the line).
    stream : text stream
        Where the lines go.
    every_s : float
        Session time between two lines, s.
    """

    def __init__(self, duration_s: float, clock: str, stream: Any, every_s: float = PROGRESS_EVERY_S) -> None:
        self.duration_s, self.clock, self.stream, self.every_s = (
            float(duration_s),
            clock,
            stream,
            float(every_s),
        )
        self._next_s = self.every_s

    def __call__(self, elapsed_s: float) -> None:
        if elapsed_s < self._next_s or elapsed_s >= self.duration_s:
            return
        reached = self.every_s * math.floor(elapsed_s / self.every_s)
        print(
            f"[graph] session time {reached:g} of {self.duration_s:g} s ({self.clock})",
            file=self.stream,
            flush=True,
        )
        self._next_s = reached + self.every_s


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
