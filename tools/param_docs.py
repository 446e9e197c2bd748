"""Generate the node tables of each package README from the nodes themselves.

Every node of the testbed is constructed in this process with its default parameters
(``rclpy.init``, the node class, then ``destroy_node``); its ParameterDescriptors
(``node.describe_parameters``), its parameter values (``node.get_parameter``) and the
publishers, subscriptions and services it created are written as Markdown tables between the
markers ``<!-- parameters:begin -->`` and ``<!-- parameters:end -->`` of
``ros_ws/src/<package>/README.md``. Nothing is spun, so no node publishes a message.

Usage::

    python tools/param_docs.py           # rewrite the regions
    python tools/param_docs.py --check   # exit 1 with a one-line summary when a README is stale

Nodes that need more than their defaults to be constructed:

- the player (``PlayerNode``) needs a bag: a one-message bag is written to a scratch
  directory and passed as ``bag_path``; its ``bag`` parameter is shown with its real default,
  ``""``;
- the recorder (``RecorderNode``) would create a timestamped bag in the working directory:
  it is given an ``output`` in the scratch directory, and ``output`` is shown as that
  timestamped default;
- the excitation node of ``graph excite`` is a class local to
  ``acld_bringup.excitation.excitation_main``: its factory is captured by handing that function a
  ``run_node`` that returns the factory instead of running it;
- the Foxglove live view (``acld_foxglove``) starts its WebSocket server at construction: its
  read-only ``port`` is set to 0 (any free port) through a parameter file, so that a live view
  already running on the default port is left alone, and ``port`` is shown with the module's
  default, ``acld_core.contract.FOXGLOVE_PORT``;
- the controller designs (or loads) its laws at construction, with its design cache in the
  scratch directory so that the user's cache is left alone. Its ``kp`` and ``kd`` defaults
  are computed by the PD rule and shown to four significant digits.

The nodes join a ROS domain of their own (``acld_core.domains``, the claims every graph of the
testbed takes) and stay on this host (the loopback-only profile of ``./activate``,
else rmw's ``LOCALHOST`` discovery range).
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import os
import sys
import tempfile
import textwrap
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

try:
    from acld_core.contract import FOXGLOVE_NODE, FOXGLOVE_PORT, PARAMETER_EVENTS_TOPIC
except ImportError as err:  # run outside the project's environment
    sys.exit(f"param_docs: {err} (run 'source ./activate' first)")

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros_ws" / "src"
BEGIN = "<!-- parameters:begin -->"
END = "<!-- parameters:end -->"
PACKAGES = ("acld_core", "acld_plant", "acld_controller", "acld_identification", "acld_bringup")

#: Parameters every rclpy node declares; listed once in the text instead of in every table.
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")
#: Topics every rclpy node has.
RCLPY_TOPICS = (PARAMETER_EVENTS_TOPIC, "/rosout")
#: Services every rclpy node serves (suffixes of ``<node>/...``).
RCLPY_SERVICES = (
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
    "get_type_description",
)
TYPE_NAMES = {
    1: "bool",
    2: "integer",
    3: "double",
    4: "string",
    5: "byte[]",
    6: "bool[]",
    7: "integer[]",
    8: "double[]",
    9: "string[]",
}

Factory = Callable[[Path], Any]


@dataclass(frozen=True)
class NodeSpec:
    """One node to document.

    Attributes
    ----------
    package : str
        The package whose README gets the tables.
    executables : str
        How the node is started, Markdown (e.g. ```` `ros2 run acld_plant beam` ````).
    factory : callable
        Builds the node in the current rclpy context; gets a scratch directory.
    note : str
        One sentence printed under the heading (how this construction differs from the default).
    shown_defaults : dict of str to str or callable
        Parameters whose default is shown as this Markdown text (or the text a callable
        returns) instead of the value read back (values that depend on the time, on the
        scratch directory or on an override below).
    overrides : dict of str to object
        Parameter values the node is built with (through a parameter file section of its own
        name), where a default would disturb this host.
    rounded : frozenset of str
        Double parameters whose default is computed at start, shown to four significant digits.
    """

    package: str
    executables: str
    factory: Factory
    note: str = ""
    shown_defaults: dict[str, str | Callable[[], str]] = field(default_factory=dict)
    rounded: frozenset[str] = frozenset()
    node_name: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Parameter:
    """One parameter as the node describes it."""

    name: str
    type: str
    default: str
    description: str
    range: str
    read_only: bool


@dataclass(frozen=True)
class Endpoint:
    """One topic or service endpoint of a node."""

    direction: str
    name: str
    type: str
    qos: str


@dataclass(frozen=True)
class NodeDoc:
    """What one node declared when it was constructed."""

    name: str
    spec: NodeSpec
    parameters: tuple[Parameter, ...]
    endpoints: tuple[Endpoint, ...]


# ------------------------------------------------------------------------------------------
# The nodes


def _beam(_scratch: Path) -> Any:
    from acld_plant.beam_node import BeamNode

    return BeamNode()


def _speaker(_scratch: Path) -> Any:
    from acld_plant.speaker_node import SpeakerNode

    return SpeakerNode()


def _controller(_scratch: Path) -> Any:
    from acld_controller.controller_node import ControllerNode

    return ControllerNode("hinf")


def _recorder(scratch: Path) -> Any:
    from acld_identification.recorder_node import RecorderNode

    return RecorderNode(output=str(scratch / "recorder_bag"))


def _player(scratch: Path) -> Any:
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    import acld_bag as bag
    from acld_core.contract import TIP_TOPIC
    from acld_identification.player_node import PlayerNode

    path = scratch / "player_bag"
    message = Vector3Stamped()
    message.header.stamp.nanosec = 5_000_000
    with bag.BagWriter(path) as writer:
        writer.add_topic(TIP_TOPIC, "geometry_msgs/msg/Vector3Stamped", [bag.qos_profile()])
        writer.write(TIP_TOPIC, serialize_message(message), 5_000_000, 5_000_000)
    return PlayerNode(str(path))


def _identifier(_scratch: Path) -> Any:
    from acld_identification.identifier_node import IdentifierNode

    return IdentifierNode()


def _excitation(_scratch: Path) -> Any:
    import acld_ros.spin as spin
    from acld_bringup import excitation

    captured: list[Callable[[], Any]] = []
    original = spin.run_node

    def capture(factory: Callable[[], Any], _args: list[str] | None = None) -> int:
        captured.append(factory)
        return 0

    spin.run_node = capture
    try:
        excitation.excitation_main([])
    finally:
        spin.run_node = original
    if not captured:
        raise RuntimeError("acld_bringup.excitation.excitation_main did not hand a node factory to run_node")
    return captured[0]()


def _foxglove(_scratch: Path) -> Any:
    from acld_bringup.foxglove_bridge import _make_node_class

    return _make_node_class()()


def _foxglove_default_port() -> str:
    return f"`{FOXGLOVE_PORT}`"


NODES: tuple[NodeSpec, ...] = (
    NodeSpec("acld_plant", "`ros2 run acld_plant beam`", _beam),
    NodeSpec("acld_plant", "`ros2 run acld_plant speaker`", _speaker),
    NodeSpec(
        "acld_controller",
        "`ros2 run acld_controller hinf`, `ros2 run acld_controller pd`",
        _controller,
        note="Constructed as `hinf`; the `pd` executable is the same node with `controller` "
        "defaulting to `pd`.",
        rounded=frozenset({"kp", "kd"}),
    ),
    NodeSpec(
        "acld_identification",
        "`ros2 run acld_identification record`, `ros2 bag record`",
        _recorder,
        note="Constructed with `output` in a scratch directory; `ros2 bag record` takes the same "
        "selection as command-line options.",
        shown_defaults={"output": "`rosbag2_YYYY_MM_DD-HH_MM_SS` (timestamped)"},
    ),
    NodeSpec(
        "acld_identification",
        "`ros2 run acld_identification play --ros-args -p bag:=BAG`, `ros2 bag play BAG`",
        _player,
        note="Constructed with a one-message bag; it refuses to start without one.",
        shown_defaults={"bag": '`""`'},
    ),
    NodeSpec("acld_identification", "`ros2 run acld_identification identifier`", _identifier),
    NodeSpec(
        "acld_bringup",
        "`ros2 run acld_bringup graph excite` (`graph --excitation V` starts it)",
        _excitation,
    ),
    NodeSpec(
        "acld_bringup",
        "`ros2 run acld_bringup foxglove` (`graph --foxglove [PORT]` starts it)",
        _foxglove,
        note="Constructed with `port` 0 (any free port), so that a running live view is left "
        "alone; shown with its default.",
        shown_defaults={"port": _foxglove_default_port},
        node_name=FOXGLOVE_NODE,
        overrides={"port": 0},
    ),
)


# ------------------------------------------------------------------------------------------
# Reading the nodes


def _format_number(value: float, rounded: bool) -> str:
    return f"{value:.4g}" if rounded else f"{value:.10g}"


def _format_value(value: object, rounded: bool = False) -> str:
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, float):
        return f"`{_format_number(value, rounded)}`"
    if isinstance(value, int):
        return f"`{value}`"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    if isinstance(value, list | tuple):
        items = ", ".join('""' if item == "" else str(item) for item in value)
        return f"`[{items}]`"
    return f"`{value}`"


def _format_range(descriptor: Any) -> str:
    parts = []
    for bounds in descriptor.floating_point_range:
        text = f"{_format_number(bounds.from_value, False)} to {_format_number(bounds.to_value, False)}"
        parts.append(text + (f", step {bounds.step:g}" if bounds.step else ""))
    for bounds in descriptor.integer_range:
        text = f"{bounds.from_value} to {bounds.to_value}"
        parts.append(text + (f", step {bounds.step}" if bounds.step > 1 else ""))
    if descriptor.additional_constraints:
        parts.append(descriptor.additional_constraints)
    return "; ".join(parts)


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _type_name(cls: type, kind: str) -> str:
    package = cls.__module__.split(".")[0]
    return f"{package}/{kind}/{cls.__name__}"


def _qos(profile: Any) -> str:
    if profile is None:
        return ""
    history = profile.history.name.lower().replace("_", "-")
    depth = f" {profile.depth}" if history == "keep-last" else ""
    text = f"{profile.reliability.name.lower().replace('_', '-')}, {history}{depth}"
    if profile.durability.name != "VOLATILE":
        text += f", {profile.durability.name.lower().replace('_', '-')}"
    return text


def describe(spec: NodeSpec, node: Any) -> NodeDoc:
    """Read one constructed node's parameters and endpoints.

    Parameters
    ----------
    spec : NodeSpec
        How the node was built and how to show it.
    node : rclpy.node.Node
        The constructed node.

    Returns
    -------
    NodeDoc
        Its parameters (rclpy's own left out) sorted by name, then its endpoints.
    """
    names = sorted(name for name in node._parameters if name not in RCLPY_PARAMETERS)
    descriptors = node.describe_parameters(names)
    parameters = []
    for name, descriptor in zip(names, descriptors, strict=True):
        value = node.get_parameter(name).value
        shown = spec.shown_defaults.get(name)
        default = (shown() if callable(shown) else shown) or _format_value(value, name in spec.rounded)
        parameters.append(
            Parameter(
                name=name,
                type=TYPE_NAMES.get(descriptor.type, str(descriptor.type)),
                default=default,
                description=_cell(descriptor.description),
                range=_cell(_format_range(descriptor)),
                read_only=bool(descriptor.read_only),
            )
        )
    endpoints = [
        Endpoint("publishes", p.topic_name, _type_name(p.msg_type, "msg"), _qos(p.qos_profile))
        for p in node.publishers
        if p.topic_name not in RCLPY_TOPICS
    ]
    endpoints += [
        Endpoint(
            "subscribes", s.topic_name, _type_name(s.msg_type, "msg"), _qos(getattr(s, "qos_profile", None))
        )
        for s in node.subscriptions
        if s.topic_name not in RCLPY_TOPICS
    ]
    own = f"/{node.get_name()}"
    for service in node.services:
        name = "/" + service.srv_name.lstrip("/")
        name = own + name[2:] if name.startswith("/~/") else name
        if name.startswith(own + "/") and name[len(own) + 1 :] in RCLPY_SERVICES:
            continue
        endpoints.append(Endpoint("serves", name, _type_name(service.srv_type, "srv"), ""))
    order = {"publishes": 0, "subscribes": 1, "serves": 2}
    endpoints.sort(key=lambda e: (order[e.direction], e.name))
    return NodeDoc(node.get_name(), spec, tuple(parameters), tuple(endpoints))


def collect(specs: tuple[NodeSpec, ...] = NODES) -> list[NodeDoc]:
    """Construct every node in this process and read it.

    Parameters
    ----------
    specs : tuple of NodeSpec
        The nodes to build, one at a time.

    Returns
    -------
    list of NodeDoc
        One per node, in the order of ``specs``.
    """
    for package in PACKAGES:
        source = str(SRC / package)
        if source not in sys.path:
            sys.path.insert(0, source)
    # Keep the nodes on this host: ./activate's loopback-only profile (SYSTEM_DEFAULT with a
    # profile file) is kept as it is, anything else becomes rmw's LOCALHOST range.
    profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE")
    if not (profile and os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "SYSTEM_DEFAULT"):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy

    from acld_core.domains import claimed_domain

    docs = []
    with tempfile.TemporaryDirectory(prefix="param_docs-") as scratch, claimed_domain() as domain:
        os.environ["ACLD_CACHE_DIR"] = str(Path(scratch) / "design_cache")
        args = ["param_docs", "--ros-args", "--log-level", "warn"]
        sections = [
            f"{spec.node_name}:\n  ros__parameters:\n"
            + "".join(f"    {name}: {value!r}\n" for name, value in spec.overrides.items())
            for spec in specs
            if spec.overrides
        ]
        if sections:
            overrides = Path(scratch) / "overrides.yaml"
            overrides.write_text("".join(sections), encoding="utf-8")
            args += ["--params-file", str(overrides)]
        rclpy.init(args=args, domain_id=domain)
        try:
            for index, spec in enumerate(specs):
                workdir = Path(scratch) / str(index)
                workdir.mkdir()
                # Nodes may print (the recorder's summary on close): keep stdout for the result.
                with contextlib.redirect_stdout(sys.stderr):
                    node = spec.factory(workdir)
                    try:
                        docs.append(describe(spec, node))
                    finally:
                        close = getattr(node, "close", None)
                        if callable(close):
                            close()
                        node.destroy_node()
        finally:
            if rclpy.ok():
                rclpy.shutdown()
    return docs


# ------------------------------------------------------------------------------------------
# Writing the READMEs


def render(package: str, docs: list[NodeDoc]) -> str:
    """The Markdown between the markers of one package README.

    Parameters
    ----------
    package : str
        The package.
    docs : list of NodeDoc
        Every documented node; those of other packages are ignored.

    Returns
    -------
    str
        The region's text, without the markers, starting and ending with a newline.
    """
    lines = [
        "",
        "<!-- Generated from the nodes' parameter descriptors by `python tools/param_docs.py`;",
        "     do not edit by hand. -->",
        "",
    ]
    mine = [doc for doc in docs if doc.spec.package == package]
    if not mine:
        lines += ["This package has no nodes.", ""]
        return "\n".join(lines)
    for doc in mine:
        intro = f"Started by {doc.spec.executables}. {doc.spec.note}".strip()
        lines += [f"### Node `{doc.name}`", "", *textwrap.wrap(intro, 100, break_on_hyphens=False)]
        lines += [
            "",
            "Topics and services with the default parameters (besides every node's `/rosout`,",
            "`/parameter_events` and parameter services):",
            "",
        ]
        lines += ["| direction | name | type | QoS |", "|---|---|---|---|"]
        lines += [f"| {e.direction} | `{e.name}` | `{e.type}` | {e.qos} |" for e in doc.endpoints]
        lines += [
            "",
            "Parameters (besides rclpy's `use_sim_time` and `start_type_description_service`):",
            "",
            "| name | type | default | description (unit) | range / choices | read-only |",
            "|---|---|---|---|---|---|",
        ]
        lines += [
            f"| `{p.name}` | {p.type} | {p.default} | {p.description} | {p.range} | "
            f"{'yes' if p.read_only else 'no'} |"
            for p in doc.parameters
        ]
        lines.append("")
    return "\n".join(lines)


def replace_region(text: str, region: str, path: Path) -> str:
    """``text`` with the part between the markers replaced by ``region``.

    Raises
    ------
    ValueError
        If the markers are missing or out of order.
    """
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"{path}: needs the markers {BEGIN} and {END}, in that order")
    return text[: start + len(BEGIN)] + "\n" + region + text[end:]


def main(argv: list[str] | None = None, out: IO[str] = sys.stdout) -> int:
    """Rewrite (or with ``--check`` compare) the generated regions of the package READMEs.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    out : file
        Where the summary goes.

    Returns
    -------
    int
        0 when the READMEs are (now) up to date, 1 when ``--check`` found one stale, 2 when a
        README lacks its markers, 3 when a node could not be built.
    """
    parser = argparse.ArgumentParser(prog="python tools/param_docs.py", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if a README is stale")
    args = parser.parse_args(argv)
    try:
        docs = collect()
    except Exception as err:  # a node that cannot be built is a finding, not a stale README
        traceback.print_exc()
        print(f"param_docs: could not build the nodes: {type(err).__name__}: {err}", file=out)
        return 3
    stale = []
    for package in PACKAGES:
        path = SRC / package / "README.md"
        text = path.read_text(encoding="utf-8") if path.exists() else ""
        try:
            wanted = replace_region(text, render(package, docs), path.relative_to(ROOT))
        except ValueError as err:
            print(f"param_docs: {err}", file=out)
            return 2
        if wanted == text:
            continue
        changed = sum(
            1
            for line in difflib.unified_diff(text.splitlines(), wanted.splitlines(), lineterm="", n=0)
            if line[:1] in "+-" and not line.startswith(("+++", "---"))
        )
        stale.append(f"{path.relative_to(ROOT)} ({changed} lines differ)")
        if not args.check:
            path.write_text(wanted, encoding="utf-8")
    if stale and args.check:
        print(f"param_docs: out of date: {', '.join(stale)}; run python tools/param_docs.py", file=out)
        return 1
    print(f"param_docs: {'rewrote ' + ', '.join(stale) if stale else 'up to date'}", file=out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
