"""The plan of one session (no ROS): its options, its parameter file (a section per node), the
nodes it starts with their command lines, and the order they start and stop in."""

from __future__ import annotations

import argparse
import copy
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory

from acld_bringup.errors import GraphError
from acld_core.contract import (
    BEAM_NODE,
    BEAM_TEMPERATURE_RANGE_C,
    CLOCK_MODES,
    CONTROL_VOLTAGE,
    CONTROLLER_NODE,
    CONTROLLERS,
    DESIGN_TEMPERATURE_C,
    EXCITATION_NODE,
    FOXGLOVE_NODE,
    IDENTIFIER_NODE,
    LAW_NAME_PATTERN,
    RECORDER_NODE,
    SPEAKER_NODE,
    SPEAKER_SIGNALS,
    TREATMENTS,
)
from acld_core.lockstep import WAIT_SUBSCRIBERS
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


def is_law_name(name: object) -> bool:
    """A name the controller node may run: a built-in one, or any law name
    (:data:`acld_core.contract.LAW_NAME_PATTERN`); whether the node has it is the node's to say."""
    return isinstance(name, str) and (name in CONTROLLERS or re.fullmatch(LAW_NAME_PATTERN, name) is not None)


def law_argument(text: str) -> str:
    """argparse type of ``--controller``: ``none`` or a law name."""
    if text == "none" or is_law_name(text):
        return text
    raise argparse.ArgumentTypeError(f"{text!r} is no law name (a letter, then letters, digits, _ - or .)")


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
