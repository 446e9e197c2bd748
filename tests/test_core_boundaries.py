"""The functional core never imports rclpy (nor matplotlib): each core module is imported in a
fresh interpreter in which those imports fail."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path
from xml.etree import ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Every package of the workspace, the foundation first.
PACKAGES = tuple(sorted(path.parent.name for path in (ROOT / "ros_ws" / "src").glob("*/package.xml")))

#: Shell modules: they wire ROS (rclpy) to the core, so they may import it.
#: The packages acld_ros (the ROS layer every node shares) and acld_ros2cli (the ros2 command)
#: are shell as a whole.
ROS_SHELL = {"graph", "compose", "experiment"}
ROS_PACKAGES = {"acld_ros", "acld_ros2cli"}
#: Modules that draw or drive command lines: they may import matplotlib.
FIGURE_SHELL = {"plots", "report", "experiment", "graph"}


def modules() -> list[tuple[str, str]]:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / "ros_ws" / "src" / package / package).glob("*.py")):
            if path.stem != "__init__":
                found.append((package, path.stem))
    return found


def is_ros_shell(package: str, name: str) -> bool:
    return package in ROS_PACKAGES or name in ROS_SHELL or name.endswith("_node")


def is_figure_shell(package: str, name: str) -> bool:
    return name in FIGURE_SHELL or name.endswith("_cli") or is_ros_shell(package, name)


BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def __init__(self, names):
        self.names = names
    def find_spec(self, fullname, path=None, target=None):
        if fullname.split(".")[0] in self.names:
            raise ImportError(f"{fullname} is not available to the core")
        return None
sys.meta_path.insert(0, Block(set(sys.argv[1].split(","))))
sys.path[:0] = sys.argv[3].split(",")
import importlib
importlib.import_module(sys.argv[2])
"""


def import_without(blocked: list[str], module: str) -> subprocess.CompletedProcess:
    paths = ",".join(str(ROOT / "ros_ws" / "src" / package) for package in PACKAGES)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(BLOCKER), ",".join(blocked), module, paths],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


CORE = [(package, name) for package, name in modules() if not is_ros_shell(package, name)]


@pytest.mark.parametrize(("package", "name"), CORE, ids=[f"{p}.{n}" for p, n in CORE])
def test_core_module_imports_without_rclpy(package, name):
    blocked = ["rclpy"] if is_figure_shell(package, name) else ["rclpy", "matplotlib"]
    result = import_without(blocked, f"{package}.{name}")
    assert result.returncode == 0, result.stderr[-2000:]


def test_the_blocker_really_blocks():
    result = import_without(["rclpy"], "acld_ros.spin")
    assert result.returncode != 0
    assert "rclpy is not available to the core" in result.stderr


def test_the_core_of_each_package_exists():
    names = {name for _package, name in CORE}
    assert {"contract", "linsys", "formats", "slicot", "errors"} <= names


FOUNDATION = [name for package, name in modules() if package == "acld_core"]


@pytest.mark.parametrize("name", FOUNDATION)
def test_the_foundation_imports_no_other_package_of_the_testbed(name):
    others = [package for package in PACKAGES if package != "acld_core"]
    result = import_without(["rclpy", "matplotlib", *others], f"acld_core.{name}")
    assert result.returncode == 0, result.stderr[-2000:]


def import_graph() -> dict[str, set[str]]:
    """Module -> the testbed modules it imports anywhere in its text (function bodies too)."""
    paths = {
        f"{package}.{path.stem}": path
        for package in PACKAGES
        for path in (ROOT / "ros_ws" / "src" / package / package).glob("*.py")
    }
    graph: dict[str, set[str]] = {name: set() for name in paths}
    for name, path in paths.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                targets = [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
            elif isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                continue
            # ``import acld_bag`` imports the package's __init__ (its public surface).
            targets = [f"{t}.__init__" if t in PACKAGES else t for t in targets]
            graph[name].update(t for t in targets if t in paths and t != name)
    return graph


def test_no_import_cycles_not_even_through_imports_inside_functions():
    graph = import_graph()
    cycles = []
    for start in graph:
        # Depth-first search for a path back to start.
        stack = [(start, [start])]
        seen: set[str] = set()
        while stack:
            node, path = stack.pop()
            for successor in graph[node]:
                if successor == start:
                    cycles.append(" -> ".join([*path, start]))
                elif successor not in seen:
                    seen.add(successor)
                    stack.append((successor, [*path, successor]))
    assert not cycles, "import cycles:\n" + "\n".join(sorted(set(cycles)))


SHELL = [(package, name) for package, name in modules() if is_ros_shell(package, name)]


@pytest.mark.parametrize(("package", "name"), SHELL, ids=[f"{p}.{n}" for p, n in SHELL])
def test_every_shell_module_imports(package, name):
    """Nodes and command lines import (a name that moved or was renamed fails here, not at start)."""
    result = import_without([], f"{package}.{name}")
    assert result.returncode == 0, result.stderr[-2000:]


def declared_dependencies() -> dict[str, set[str]]:
    """Package -> the testbed packages its package.xml names as exec_depend."""
    declared = {}
    for package in PACKAGES:
        root = ElementTree.parse(ROOT / "ros_ws" / "src" / package / "package.xml").getroot()
        declared[package] = {e.text for e in root.iter("exec_depend") if e.text in PACKAGES}
    return declared


def test_every_package_a_module_imports_is_declared_and_the_packages_form_no_cycle():
    """colcon orders the build by package.xml: an import of an undeclared testbed package works
    in this workspace by accident (and a declared cycle would not build)."""
    declared = declared_dependencies()
    undeclared = sorted(
        f"{module} imports {target} ({target.split('.')[0]} is not an exec_depend of {module.split('.')[0]})"
        for module, targets in import_graph().items()
        for target in targets
        if target.split(".")[0] != module.split(".")[0]
        and target.split(".")[0] not in declared[module.split(".")[0]]
    )
    assert not undeclared, "\n".join(undeclared)
    order: list[str] = []
    remaining = dict(declared)
    while remaining:
        ready = [p for p, deps in remaining.items() if deps <= set(order)]
        assert ready, f"package dependency cycle among {sorted(remaining)}"
        order.extend(sorted(ready))
        for package in ready:
            del remaining[package]
