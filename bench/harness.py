"""Shared pieces of the benchmark harness: the context handed to every benchmark, statistics,
child processes and the description of the machine.

Every ``bench/bench_*.py`` module imports what it needs from here (``from harness import ...``;
``run.py`` puts ``bench/`` on ``sys.path``). This module never imports rclpy, so a benchmark of
a numerical core runs without a ROS graph.
"""

from __future__ import annotations

import json
import math
import os
import platform
import select
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

BENCH_DIR = Path(__file__).resolve().parent
ROOT = BENCH_DIR.parent
SOURCE_PACKAGES = tuple(sorted(path.parent.name for path in (ROOT / "ros_ws" / "src").glob("*/package.xml")))


class BenchError(RuntimeError):
    """A benchmark could not be carried out (a process did not start, no data arrived)."""


class BenchSkipError(Exception):
    """Raised by a benchmark's ``run`` when a prerequisite is missing; the message says which."""


def add_source_paths() -> None:
    """Put the packages' sources (``ros_ws/src/<package>``) first on ``sys.path``.

    Benchmarks of a numerical core then measure the code in the tree, not an older build.
    """
    for package in SOURCE_PACKAGES:
        source = str(ROOT / "ros_ws" / "src" / package)
        if source not in sys.path:
            sys.path.insert(0, source)


@dataclass(frozen=True)
class Baseline:
    """The bare rclpy ping-pong measured at the start of the same run (times in s).

    With both executors measured, each figure is the fastest of the two (lowest time, most
    round trips per second) and ``executors`` names the executor that gave it, so that every
    ratio a benchmark reports is against the fastest ping-pong.
    """

    rtt_p50_s: float
    rtt_p99_s: float
    rtt_p999_s: float
    rtt_max_s: float
    round_trips_per_s: float
    executors: Mapping[str, str] = field(default_factory=dict)

    def executor_of(self, name: str) -> str:
        """The executor whose ping-pong gave field ``name`` (``""`` if one executor ran)."""
        return self.executors.get(name, "")

    @classmethod
    def from_result(cls, data: Mapping[str, Any]) -> Baseline:
        """From ``bench_pingpong``'s data: per executor under ``"executors"``, else one run."""
        runs = data.get("executors") or {"": data}
        fields: dict[str, float] = {}
        sources: dict[str, str] = {}
        for name in ("rtt_p50_s", "rtt_p99_s", "rtt_p999_s", "rtt_max_s", "round_trips_per_s"):
            pick = max if name == "round_trips_per_s" else min
            kind = pick(runs, key=lambda k, n=name: float(runs[k][n]))
            fields[name] = float(runs[kind][name])
            if kind:
                sources[name] = kind
        return cls(**fields, executors=sources)


@dataclass(frozen=True)
class BenchContext:
    """What ``run.py`` hands to every benchmark's ``run(ctx)``.

    Attributes
    ----------
    duration_override_s
        ``--duration`` from the command line (s), or None; read it through :meth:`duration`.
    quick
        ``--quick``: a smoke run; every benchmark should shrink its sizes and durations.
    seed
        Seed for every random generator a benchmark uses.
    domain_id
        The ROS_DOMAIN_ID of this run (already in ``env``); chosen at random unless given.
    env
        Environment for child processes: the caller's, plus the domain and LOCALHOST discovery.
    work_dir
        A scratch directory for this benchmark (bags, logs); removed unless ``--keep``.
    baseline
        The ping-pong baseline of this run, or None if it was not run (``--only`` without it).
    options
        The ``--option KEY=VALUE`` pairs of the command line.
    name
        The benchmark's name (``bench_<name>.py``).
    """

    duration_override_s: float | None
    quick: bool
    seed: int
    domain_id: int
    env: Mapping[str, str]
    work_dir: Path
    baseline: Baseline | None = None
    options: Mapping[str, str] = field(default_factory=dict)
    name: str = ""

    def duration(self, default_s: float, quick_s: float = 3.0) -> float:
        """The measuring time a benchmark should use (s).

        In order: ``--option <name>.duration_s=S`` for this benchmark only, ``--duration``
        for all, ``quick_s`` under ``--quick``, else ``default_s``.

        Raises
        ------
        BenchError
            If the ``<name>.duration_s`` option is not a positive number.
        """
        key = f"{self.name}.duration_s"
        if key in self.options:
            try:
                value = float(self.options[key])
            except ValueError as err:
                raise BenchError(
                    f"--option {key} must be a number of seconds, got {self.options[key]!r}"
                ) from err
            if not value > 0:
                raise BenchError(f"--option {key} must be > 0 s, got {value}")
            return value
        if self.duration_override_s is not None:
            return self.duration_override_s
        return quick_s if self.quick else default_s

    def log(self, message: str) -> None:
        """A progress line on stderr (results go into the returned dict, never to stdout)."""
        print(f"[bench] {message}", file=sys.stderr, flush=True)


def summarize(samples_s: Sequence[float] | np.ndarray, prefix: str) -> dict[str, float]:
    """p50, p99, p99.9, max, mean and count of a latency sample set (s).

    Parameters
    ----------
    samples_s
        Latencies in seconds, shape (n,), n >= 1, all finite.
    prefix
        Key prefix, e.g. ``"rtt"`` gives ``rtt_p50_s`` ... ``rtt_count``.

    Raises
    ------
    BenchError
        If ``samples_s`` is empty or holds a non-finite value.
    """
    values = np.asarray(samples_s, dtype=float).ravel()
    if values.size == 0:
        raise BenchError(f"summarize({prefix!r}): no samples to summarize")
    if not np.all(np.isfinite(values)):
        raise BenchError(f"summarize({prefix!r}): samples hold non-finite values")
    p50, p99, p999 = np.percentile(values, [50.0, 99.0, 99.9])
    return {
        f"{prefix}_p50_s": float(p50),
        f"{prefix}_p99_s": float(p99),
        f"{prefix}_p999_s": float(p999),
        f"{prefix}_max_s": float(values.max()),
        f"{prefix}_mean_s": float(values.mean()),
        f"{prefix}_count": int(values.size),
    }


def ratio(value: float, reference: float) -> float:
    """``value / reference``, NaN when the reference is not a positive finite number."""
    if not (math.isfinite(reference) and reference > 0.0):
        return math.nan
    return value / reference


class Child:
    """A child process in its own process group; stopped (SIGINT, SIGTERM, SIGKILL) by ``stop``."""

    def __init__(self, args: Sequence[str], env: Mapping[str, str], log_path: Path):
        self.args = [str(a) for a in args]
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = log_path.open("wb")
        self.popen = subprocess.Popen(
            self.args,
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
            env=dict(env),
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def communicate(self, timeout_s: float) -> str:
        """Wait for the child to exit and return its stdout; BenchError if it overruns or fails."""
        try:
            out, _ = self.popen.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired as err:
            self.stop()
            raise BenchError(f"{self.args} did not finish in {timeout_s} s; log: {self.log_path}") from err
        if self.popen.returncode != 0:
            raise BenchError(
                f"{self.args} exited with {self.popen.returncode}; log: {self.log_path}\n{self.log_tail()}"
            )
        return out.decode(errors="replace")

    def read_line(self, timeout_s: float) -> str | None:
        """One line of stdout: None if none arrived within ``timeout_s``, "" at end of output.

        For children that write whole lines and flush them (a marker such as ``MEASURING``).
        """
        assert self.popen.stdout is not None
        ready, _, _ = select.select([self.popen.stdout], [], [], timeout_s)
        if not ready:
            return None
        return self.popen.stdout.readline().decode(errors="replace")

    def log_tail(self, n_chars: int = 2000) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")[-n_chars:]

    def stop(self, grace_s: float = 5.0) -> int | None:
        for signum, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if not self.alive():
                break
            try:
                os.killpg(self.popen.pid, signum)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if self.popen.stdout is not None:
            self.popen.stdout.close()
        self._log.close()
        return self.popen.returncode


def process_tree_cpu_s(pid: int, skip: str | None = None) -> float | None:
    """User + system CPU time (s) of ``pid`` and all its live descendants, from /proc; None if gone.

    ``skip``: descendants whose command line contains it are left out, with theirs.
    """
    tick = os.sysconf("SC_CLK_TCK")
    children: dict[int, list[int]] = {}
    stats: dict[int, float] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:
            continue
        # Fields after the command name (which may hold spaces) start at ") ".
        fields = text[text.rindex(")") + 2 :].split()
        child_pid, parent = int(entry.name), int(fields[1])
        children.setdefault(parent, []).append(child_pid)
        stats[child_pid] = (int(fields[11]) + int(fields[12])) / tick
    if pid not in stats:
        return None
    total, stack = 0.0, [pid]
    while stack:
        current = stack.pop()
        if skip and current != pid and skip in _cmdline(current):
            continue
        total += stats.get(current, 0.0)
        stack.extend(children.get(current, []))
    return total


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def process_children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc), empty if it has none or is gone."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def leaf_process(pid: int) -> int:
    """Follow single-child links down from ``pid`` (``ros2 run`` -> the node): the node's pid."""
    for _ in range(16):  # bounded: wrappers are at most a few levels deep
        children = process_children(pid)
        if len(children) != 1:
            return pid
        pid = children[0]
    return pid


def rss_bytes(pid: int) -> int | None:
    """Resident set size of one process (bytes, from /proc/<pid>/status), None if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def machine_description() -> dict[str, str]:
    """CPU model, cores, memory, kernel, load, Python and ROS wheel versions (no host name, no paths)."""
    info: dict[str, str] = {}
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info["cpu"] = cpu
    info["cores available"] = str(len(os.sched_getaffinity(0)))
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory"] = f"{int(line.split()[1]) / 1024**2:.1f} GiB"
                break
    except OSError:
        pass
    info["kernel"] = f"{platform.system()} {platform.release()}"
    # Other work on the machine moves every figure; the ratios to the baseline much less.
    info["load average (1, 5, 15 min)"] = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    info["python"] = platform.python_version()
    try:
        from importlib.metadata import version

        info["rclpy wheel"] = version("ros-jazzy-rclpy")
        info["Fast DDS"] = version("ros-fastrtps")
    except Exception:  # metadata missing: report what we have
        pass
    try:
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        info["commit"] = commit + (" (with local changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def load_json_line(text: str) -> dict[str, Any]:
    """The last line of ``text`` that parses as a JSON object (children print one result line)."""
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                value = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(value, dict):
                return value
    raise BenchError(f"no JSON result line in the child's output: {text[-500:]!r}")


def now_utc() -> str:
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
