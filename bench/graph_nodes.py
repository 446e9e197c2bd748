"""Start the testbed's nodes for a benchmark, each as its own ``ros2 run`` process, or all in
one container (``ros2 run acld_bringup compose``, :func:`start_container`).

    with NodeSet(ctx) as nodes:
        nodes.start("beam", ["-p", "clock:=realtime"])
        nodes.start("controller")
        ...
        nodes.cpu_seconds()          # {name: CPU s of the process tree}

A node whose package is not built (no installed module) raises ``BenchSkipError`` naming it.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from harness import (
    BENCH_DIR,
    BenchContext,
    BenchError,
    BenchSkipError,
    Child,
    load_json_line,
    process_tree_cpu_s,
)

#: name -> (package, executable, module that must be installed)
NODES = {
    "beam": ("acld_plant", "beam", "beam_node"),
    "speaker": ("acld_plant", "speaker", "speaker_node"),
    "controller": ("acld_controller", "hinf", "controller_node"),
    "recorder": ("acld_identification", "record", "recorder_node"),
}


def installed_module(package: str, module: str, env) -> Path | None:
    """The installed ``<package>/<module>.py`` under the package's ament prefix, or None."""
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if not prefix or Path(prefix).name != package:
            continue
        found = sorted(Path(prefix).glob(f"lib/python3*/site-packages/{package}/{module}.py"))
        if found:
            return found[0]
    return None


def require(names, env) -> None:
    """BenchSkipError unless every named node's module is installed (``make build`` done)."""
    missing = []
    for name in names:
        package, executable, module = NODES[name]
        if installed_module(package, module, env) is None:
            missing.append(f"{package} {executable} ({package}/{module}.py not installed)")
    if missing:
        raise BenchSkipError("nodes not available yet: " + "; ".join(missing) + " (run make build)")


class NodeSet:
    """The nodes of one benchmark run; all stopped on exit, even on failure."""

    def __init__(self, ctx: BenchContext, skip_cmdline: str | None = None):
        self.ctx = ctx
        self.children: dict[str, Child] = {}
        #: Descendants whose command line contains this are not counted in the CPU.
        self.skip_cmdline = skip_cmdline

    def __enter__(self) -> NodeSet:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()

    def start(self, name: str, ros_args: list[str] | None = None, args: list[str] | None = None) -> Child:
        package, executable, _ = NODES[name]
        command = ["ros2", "run", package, executable, *(args or [])]
        if ros_args:
            command += ["--ros-args", *ros_args]
        child = Child(command, self.ctx.env, self.ctx.work_dir / f"{name}.log")
        self.children[name] = child
        return child

    def check_alive(self) -> None:
        for name, child in self.children.items():
            if not child.alive():
                raise BenchError(f"node {name} exited ({child.popen.returncode}):\n{child.log_tail()}")

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system, s) of each node's process tree so far."""
        return {
            name: process_tree_cpu_s(child.pid, self.skip_cmdline) or 0.0
            for name, child in self.children.items()
        }

    def stop_all(self) -> None:
        for child in reversed(list(self.children.values())):
            child.stop()


class CpuMeter:
    """CPU use of each node over a wall-clock window: ``begin()``, then ``end()`` -> {name: %}."""

    def __init__(self, nodes: NodeSet):
        self.nodes = nodes
        self._start: tuple[float, dict[str, float]] | None = None

    def begin(self) -> None:
        self._start = (time.monotonic(), self.nodes.cpu_seconds())

    def end(self) -> dict[str, float]:
        if self._start is None:
            raise BenchError("CpuMeter.end() before begin()")
        t0, cpu0 = self._start
        wall = time.monotonic() - t0
        cpu1 = self.nodes.cpu_seconds()
        return {name: 100.0 * (cpu1[name] - cpu0.get(name, 0.0)) / wall for name in cpu1}


def cpu_table(cpu: dict[str, float], names: Sequence[str], samples_per_s: float) -> list[dict[str, str]]:
    """Rows of each node's CPU: % of one core and CPU s per 1000 samples at ``samples_per_s`` (Hz).

    Per sample is what the nodes' code decides; the percentage also moves with the rate, which
    in lockstep is whatever the graph reached.
    """
    rows = []
    for name in names:
        percent = cpu.get(name, float("nan"))
        per_1000 = 10.0 * percent / samples_per_s if samples_per_s > 0 else float("nan")
        rows.append(
            {
                "node": name,
                "CPU, % of one core": f"{percent:.1f}",
                "CPU s per 1000 samples": f"{per_1000:.3f}",
            }
        )
    return rows


def node_ros_args(ctx: BenchContext, name: str, clock: str) -> list[str]:
    """The ``--ros-args`` of node ``name`` in the benchmarks' loop with the beam's ``clock``
    (realtime or lockstep; the others on sim time in lockstep)."""
    sim = ["-p", "use_sim_time:=true"] if clock == "lockstep" else []
    if name == "beam":
        return ["-p", f"clock:={clock}"]
    if name == "speaker":
        return ["-p", "signal:=white", "-p", f"seed:={ctx.seed}", *sim]
    if name == "controller":
        return ["-p", "controller:=hinf", *sim]
    mode = "lockstep" if clock == "lockstep" else "latency"
    return ["-p", f"output:={ctx.work_dir / f'{mode}_bag'}", *sim]


def start_node(ctx: BenchContext, nodes: NodeSet, name: str, clock: str) -> Child:
    """Start node ``name`` of the loop (:func:`node_ros_args`). ``--option
    graph.recorder_nice=N`` starts the recorder at niceness N (a comparison)."""
    child = nodes.start(name, node_ros_args(ctx, name, clock))
    nice = int(ctx.options.get("graph.recorder_nice", "0")) if name == "recorder" else 0
    if nice:
        os.setpriority(os.PRIO_PGRP, child.pid, nice)
    return child


def start_loop(ctx: BenchContext, nodes: NodeSet, clock: str, record: bool) -> list[str]:
    """Start beam, speaker (white), H-infinity controller and (``record``) the recorder with
    the beam's ``clock`` (:func:`start_node`); the names."""
    for name in ("beam", "speaker", "controller", *(("recorder",) if record else ())):
        start_node(ctx, nodes, name, clock)
    return list(nodes.children)


#: name in NODES -> (name in ``compose``, node name).
COMPOSED = {
    "beam": ("beam", "acld_beam"),
    "speaker": ("speaker", "acld_speaker"),
    "controller": ("hinf", "acld_controller"),
    "recorder": ("record", "acld_recorder"),
}


def node_parameters(ctx: BenchContext, name: str, clock: str) -> dict:
    """The parameters of :func:`node_ros_args` as a parameter file section's mapping."""
    args = node_ros_args(ctx, name, clock)
    values = {}
    for flag, assignment in zip(args[::2], args[1::2], strict=True):
        key, _, text = assignment.partition(":=")
        assert flag == "-p"
        values[key] = True if text == "true" else int(text) if text.isdigit() else text
    return values


def start_container(ctx: BenchContext, nodes: NodeSet, clock: str, record: bool) -> list[str]:
    """The loop of :func:`start_loop` composed in one process (``ros2 run acld_bringup compose``,
    one executor), with the same parameters from a parameter file; the node names it runs."""
    import yaml

    names = ["beam", "speaker", "controller", *(("recorder",) if record else ())]
    document = {COMPOSED[name][1]: {"ros__parameters": node_parameters(ctx, name, clock)} for name in names}
    params = ctx.work_dir / f"compose_{clock}.yaml"
    params.write_text(yaml.safe_dump(document), encoding="utf-8")
    command = ["ros2", "run", "acld_bringup", "compose", *(COMPOSED[n][0] for n in names)]
    command += ["--ros-args", "--params-file", str(params)]
    nodes.children["compose"] = Child(command, ctx.env, ctx.work_dir / f"compose_{clock}.log")
    return names


def probe_window(
    ctx: BenchContext,
    nodes: NodeSet,
    mode: str,
    duration_s: float,
    warmup_s: float,
    name: str = "probe",
    probe_args: Sequence[str] = (),
) -> tuple[dict, dict[str, float]]:
    """One window of ``loop_probe.py <mode>`` (latency or lockstep) on the running ``nodes``:
    the probe's figures for ``duration_s`` after ``warmup_s`` (s), and each node's CPU (% of one
    core) over the probe's measuring window, which opens once the graph answers."""
    probe = Child(
        [
            sys.executable,
            str(BENCH_DIR / "loop_probe.py"),
            mode,
            "--duration",
            str(duration_s),
            "--warmup",
            str(warmup_s),
            *probe_args,
            "--start-timeout",
            "180",
        ],
        ctx.env,
        ctx.work_dir / f"{name}.log",
    )
    try:
        wait_for_marker(probe, nodes, timeout_s=180.0 + warmup_s + 30.0)
        meter = CpuMeter(nodes)
        meter.begin()
        data = load_json_line(probe.communicate(timeout_s=duration_s + 60.0))
        cpu = meter.end()
    finally:
        probe.stop()
    if "error" in data:
        raise BenchError(f"{name}: {data['error']}")
    return data, cpu


def measure_graph(
    ctx: BenchContext,
    clock: str,
    duration_s: float,
    warmup_s: float,
    record: bool,
    probe_args: Sequence[str] = (),
) -> tuple[dict, dict[str, float], list[str]]:
    """Run the loop of :func:`start_loop`, measure with ``loop_probe.py <mode>`` (latency in
    realtime, lockstep otherwise) for ``duration_s`` after ``warmup_s`` (:func:`probe_window`),
    and return the probe's figures, each node's CPU (% of one core) over the probe's
    measuring window, and the node names."""
    names = ["beam", "speaker", "controller"] + (["recorder"] if record else [])
    require(names, ctx.env)
    mode = "lockstep" if clock == "lockstep" else "latency"
    with NodeSet(ctx) as nodes:
        start_loop(ctx, nodes, clock, record)
        data, cpu = probe_window(ctx, nodes, mode, duration_s, warmup_s, probe_args=probe_args)
        nodes.check_alive()
    return data, cpu, names


def wait_for_marker(probe: Child, nodes: NodeSet, timeout_s: float) -> None:
    """Read the probe's stdout until its ``MEASURING`` line; nodes must stay alive meanwhile."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        nodes.check_alive()
        line = probe.read_line(timeout_s=1.0)
        if line is None:
            continue
        if line == "":
            raise BenchError(f"probe exited before measuring:\n{probe.log_tail()}")
        if line.strip() == "MEASURING":
            return
    raise BenchError(f"probe did not start measuring within {timeout_s} s:\n{probe.log_tail()}")
