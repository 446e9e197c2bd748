"""Imports sit at module level; a function imports only a heavy optional module, deferred on purpose.

Two checks:

* every ``import`` inside a function of a package module is of a module in
  :data:`HEAVY_OPTIONAL` (or, in the few modules of :data:`DEFERRED_IN`, of what only one part
  of the module needs, such as rclpy); anything else fails as ``file:line imports X inside
  FUNC``;
* importing a node's or command's entry module loads none of :data:`HEAVY_OPTIONAL` unless
  :data:`ENTRY_NEEDS` says it needs it on every path.

A function-level import cannot be hiding an import cycle: tests/test_core_boundaries.py finds
cycles through function bodies too, so a cycle is no reason to import inside a function here.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros_ws" / "src"
PACKAGES = tuple(sorted(path.parent.name for path in SRC.glob("*/package.xml")))

#: Heavy optional modules (top-level names): a function may import them, so that a module
#: needing them on one path only does not load them for every other path.
HEAVY_OPTIONAL = {
    # Figures only; loading pyplot costs more than the rest of a command's imports together.
    "matplotlib": "figures",
    # dask's scheduler and the pickler it ships with: only experiments run with --workers.
    "distributed": "parallel experiments",
    "cloudpickle": "parallel experiments",
    # foxglove-sdk (a native WebSocket server): only the live view.
    "foxglove": "live view",
    # rosbags: only synthetic rosbag2 SQLite bags (tests of the reader against rosbag2's format).
    "rosbags": "synthetic rosbag2 bags",
    # The MCAP library (it loads zstandard, lz4 and importlib.metadata): only reading or
    # writing a bag; the message definitions in acld_bag.definitions serve the live view
    # and the identifier, which touch no bag.
    "mcap": "bag storage",
    # mcap_ros2's internals (its dynamic CDR decoder): only a bag's /parameter_events.
    "mcap_ros2": "parameter events of a bag",
    # python-control: only the conversion to its types (the core computes with scipy and SLICOT).
    "control": "conversion to python-control",
    # slycot (SLICOT, Fortran): only H-infinity synthesis and the norms that need it.
    "slycot": "SLICOT routines",
    # tqdm: progress bars of long commands, not needed by their parsers and library functions.
    "tqdm": "progress bars",
    # OpenSSL's bindings: only making certificates (the live view's start, a cluster's TLS files).
    "cryptography": "certificates",
    # The real ros2cli, present in a full ROS 2 install only.
    "ros2cli": "hand-over to the real ros2 command",
}

#: ROS's Python client, its interfaces and the testbed's layer on them.
ROS = (
    "rclpy",
    "rcl_interfaces",
    "rosgraph_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "rosidl_parser",
    "rosidl_adapter",
    "acld_ros",
)

#: Modules a part of which runs without ROS (or, for the ros2 fallback, the launcher of every
#: node): what only their other part needs waits in the functions of that part.
#: file (below ros_ws/src) -> (modules or packages a function may import there, why).
DEFERRED_IN = {
    "acld_bringup/acld_bringup/engine.py": (
        ("socket", "sys", "acld_bringup.engine"),
        "the workspace probe and the task runner are sent to Dask workers by value "
        "(cloudpickle): what they use is imported on the worker, where they run",
    ),
    "acld_controller/acld_controller/design_cli.py": (
        ("acld_controller.plots",),
        "the design figures (matplotlib) only with --plots",
    ),
    "acld_plant/acld_plant/model_cli.py": (
        ("acld_plant.plots",),
        "the model figures (matplotlib) only with a figure option (--authority-plot, --modulus-plot, --out)",
    ),
    **{
        f"acld_bringup/acld_bringup/{module}.py": (
            (*ROS, "numpy"),
            "the supervisor and the experiment runner import the graph's modules without rclpy (the "
            "nodes are child processes); the session monitor and the excitation node (`graph excite`) "
            "bring ROS, and numpy for the noise",
        )
        for module in ("graph_monitor", "excitation")
    },
    "acld_bringup/acld_bringup/foxglove_bridge.py": (
        ROS,
        "LiveView, the bridge's core, is tested and the layout written without ROS; main builds "
        "the node class",
    ),
    # The ros2 stand-in: every node starts through `ros2 run`, which needs the standard library
    # and the ament index only; the verbs that look at the graph bring rclpy, numpy (messages'
    # arrays), yaml and the security probe in the functions that need them.
    **{
        f"acld_ros2cli/acld_ros2cli/{module}.py": (
            (*ROS, "numpy", "yaml", "acld_bringup.security"),
            "`ros2 run` imports the stand-in's parser of every verb; what only a verb needs waits in it",
        )
        for module in ("cli", "introspection", "node", "topic", "service", "param", "interface", "messages")
    },
    "acld_bag/acld_bag/writer.py": (
        ("acld_bag.mcap_append",),
        "the MCAP append extends mcap's writer: it loads mcap, so it waits for the first file written",
    ),
    "acld_bringup/acld_bringup/compose.py": (
        (
            "acld_plant.beam_node",
            "acld_plant.speaker_node",
            "acld_controller.controller_node",
            "acld_identification.recorder_node",
            "acld_identification.identifier_node",
            "acld_identification.player_node",
            "acld_bringup.excitation",
            "acld_bringup.foxglove_bridge",
        ),
        "a container imports only the node modules it runs (each brings its package's model, "
        "designs or bag storage); `--help` and a refused name none",
    ),
    "acld_ros2cli/acld_ros2cli/bag.py": (
        ("acld_identification.recorder_node", "acld_ros"),
        "`ros2 bag info` reads files only; the recorder node (rclpy) waits for the verb that starts it",
    ),
    "acld_identification/acld_identification/play_cli.py": (
        ("acld_identification.player_node", "acld_ros"),
        "the player's options parse without rclpy; the player node waits for the verb that starts it",
    ),
}

#: Modules not yet checked (empty: every module follows the rule).
PENDING: set[str] = set()

#: Entry modules that need a heavy optional module on every path: module -> those modules.
ENTRY_NEEDS: dict[str, set[str]] = {}


def package_modules() -> list[Path]:
    return sorted(path for package in PACKAGES for path in (SRC / package / package).glob("*.py"))


def imported_names(node: ast.Import | ast.ImportFrom, module: str) -> list[str]:
    """The absolute dotted names one import statement in ``module`` imports."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        parent = module.split(".")[: -node.level]
        base = ".".join([*parent, base] if base else parent)
    return [f"{base}.{alias.name}" for alias in node.names]


def function_imports(source: str, module: str) -> list[tuple[int, str, str]]:
    """(line, imported name, qualified function name) of each import inside a function of
    ``source``, the text of the module named ``module``."""
    found = []

    def visit(node: ast.AST, scope: tuple[str, ...], in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, (*scope, child.name), True)
            elif isinstance(child, ast.ClassDef):
                visit(child, (*scope, child.name), in_function)
            elif isinstance(child, (ast.Import, ast.ImportFrom)):
                if in_function:
                    names = imported_names(child, module)
                    found.extend((child.lineno, name, ".".join(scope)) for name in names)
            else:
                visit(child, scope, in_function)

    visit(ast.parse(source), (), False)
    return found


def module_name(path: Path) -> str:
    """``acld_plant.beam`` for ros_ws/src/acld_plant/acld_plant/beam.py."""
    return ".".join(path.relative_to(SRC).with_suffix("").parts[1:])


def within(name: str, modules) -> bool:
    """True when ``name`` is one of ``modules`` or inside one of them (dotted names)."""
    return any(name == module or name.startswith(f"{module}.") for module in modules)


def allowed(relative: str, name: str) -> bool:
    """True when a function of ``relative`` (path below ros_ws/src) may import ``name``."""
    deferred, _why = DEFERRED_IN.get(relative, ((), ""))
    return within(name, HEAVY_OPTIONAL) or within(name, deferred)


def test_imports_inside_functions_are_heavy_optional_modules_only():
    problems = []
    for path in package_modules():
        relative = path.relative_to(SRC).as_posix()
        if relative in PENDING:
            continue
        problems.extend(
            f"{relative}:{line} imports {name} inside {function}"
            for line, name, function in function_imports(path.read_text(encoding="utf-8"), module_name(path))
            if not allowed(relative, name)
        )
    assert not problems, "\n".join(problems)


def test_the_tables_name_files_that_exist():
    existing = {path.relative_to(SRC).as_posix() for path in package_modules()}
    assert set(PENDING) <= existing, sorted(set(PENDING) - existing)
    assert set(DEFERRED_IN) <= existing, sorted(set(DEFERRED_IN) - existing)


def test_the_check_finds_an_import_inside_a_function():
    source = textwrap.dedent(
        """
        import os

        class A:
            def f(self):
                import sys
                from . import sibling

                def g():
                    from matplotlib import pyplot
        """
    )
    assert function_imports(source, "acld_x.m") == [
        (6, "sys", "A.f"),
        (7, "acld_x.sibling", "A.f"),
        (10, "matplotlib.pyplot", "A.f.g"),
    ]
    assert not allowed("acld_x/acld_x/m.py", "sys")
    assert allowed("acld_x/acld_x/m.py", "matplotlib.pyplot")
    assert not allowed("acld_x/acld_x/m.py", "rclpy.node.Node")
    assert allowed("acld_bringup/acld_bringup/graph_monitor.py", "rclpy.node.Node")
    assert allowed("acld_ros2cli/acld_ros2cli/bag.py", "acld_ros.spin.run_node")
    assert not allowed("acld_ros2cli/acld_ros2cli/bag.py", "acld_ros_x")
    assert not allowed("acld_ros2cli/acld_ros2cli/bag.py", "acld_bag.reader")


def entry_modules() -> list[str]:
    """The modules every entry point of the packages' setup.py names (console scripts, plugins)."""
    found = set()
    for package in PACKAGES:
        tree = ast.parse((SRC / package / "setup.py").read_text(encoding="utf-8"))
        for call in ast.walk(tree):
            if not isinstance(call, ast.Call):
                continue
            for keyword in call.keywords:
                if keyword.arg == "entry_points":
                    entries = ast.literal_eval(keyword.value)
                    for specs in entries.values():
                        found.update(spec.split("=", 1)[1].split(":")[0].strip() for spec in specs)
    return sorted(found)


ENTRIES = entry_modules()

PROBE = """
import importlib, json, sys
sys.path[:0] = sys.argv[1].split(",")
importlib.import_module(sys.argv[2])
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules} & set(sys.argv[3].split(",")))))
"""


def test_every_entry_point_is_found():
    assert {"acld_plant.beam_node", "acld_bringup.graph", "acld_identification.era_cli"} <= set(ENTRIES)


@pytest.mark.parametrize("module", ENTRIES)
def test_an_entry_module_loads_no_heavy_optional_module_it_does_not_always_need(module):
    paths = ",".join(str(SRC / package) for package in PACKAGES)
    result = subprocess.run(
        [sys.executable, "-c", PROBE, paths, module, ",".join(sorted(HEAVY_OPTIONAL))],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    loaded = set(json.loads(result.stdout.strip().splitlines()[-1]))
    assert loaded == ENTRY_NEEDS.get(module, set()), f"importing {module} loads {sorted(loaded)}"
