"""The floor of the loop's targets: the graph beside its skeleton, on both transports (issue 13).

The skeleton (``skeleton.py``) is the graph's traffic with no node code: the same four roles,
topics, message types, QoS, publisher depths, executor and ``/clock`` readers, each doing the
least its node must do on the wire. Measured with the same probe as ``latency`` and
``lockstep`` (``loop_probe.py``), in alternation with the real graph (beam, speaker,
H-infinity controller, recorder), it answers what a target can ask of the nodes: a figure the
skeleton misses is a floor of rclpy and the DDS stack on this machine, not of the testbed's
code. The ratio graph / skeleton is what the node code adds.

Two transports, because they differ by a factor: ``user`` is what a session gets after
``source ./activate`` (the testbed's Fast DDS profile: UDP on 127.0.0.1 only, no shared
memory, on purpose: shared-memory segments are readable by every user of the host), ``bench``
what the other benchmarks of this directory use (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
with which rmw_fastrtps adds its shared-memory transport).

With ``floor.mixed=1`` (the default) each transport also runs the realtime skeleton with one
role at a time replaced by the testbed's node: which node's code adds the tail.

Options: ``floor.transports=user,bench`` (default both), ``floor.realtime_s`` (default 30),
``floor.lockstep_s`` (default 15), ``floor.warmup_s`` (default 3), ``floor.mixed=0|1``.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

from graph_nodes import NodeSet, probe_window, require, start_loop, start_node
from harness import BENCH_DIR, ROOT, BenchContext, BenchError, Child, add_source_paths, ratio

TITLE = "The floor: the graph against its skeleton (same traffic, no node code), both transports"
ORDER = 22
SAMPLE_RATE_HZ = 200.0
PERIOD_S = 1.0 / SAMPLE_RATE_HZ
ROLES = ("beam", "speaker", "controller", "recorder")
#: The loop's targets (issue 13), the same as ``bench_latency`` and ``bench_lockstep`` judge.
TARGET_P99_RATIO = 1.5
TARGET_P999_S = 2e-3
TARGET_CPU_PERCENT = 5.0
TARGET_REALTIME_FACTOR = 8.0
#: The testbed's Fast DDS profile, the one ``activate`` selects.
USER_PROFILE = ROOT / "ros_ws" / "src" / "acld_bringup" / "config" / "fastdds_localhost.xml"
TRANSPORTS = {
    "user": "UDP on 127.0.0.1, no shared memory (the testbed's profile, as after source ./activate)",
    "bench": "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: shared memory and UDP (the other benchmarks)",
}


def transport_env(ctx: BenchContext, transport: str) -> dict[str, str]:
    """The child environment of ``transport`` (see the module docstring)."""
    env = dict(ctx.env)
    if transport == "user":
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(USER_PROFILE)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def start_skeleton(ctx: BenchContext, nodes: NodeSet, clock: str, real: Sequence[str] = ()) -> None:
    """Start the four roles with ``clock`` (realtime or lockstep): the skeleton's, except the
    ``real`` ones, which are the testbed's nodes."""
    for role in ROLES:
        if role in real:
            start_node(ctx, nodes, role, clock)
            continue
        command = [sys.executable, str(BENCH_DIR / "skeleton.py"), role, "--clock", clock]
        nodes.children[role] = Child(command, ctx.env, ctx.work_dir / f"skeleton_{role}_{clock}.log")


def window(ctx: BenchContext, kind: str, clock: str, duration_s: float, warmup_s: float) -> dict[str, Any]:
    """One measuring window of the skeleton, the graph, or (``real:<role>``) the skeleton with one
    role the testbed's node: the probe's figures and CPU per role."""
    mode = "lockstep" if clock == "lockstep" else "latency"
    probe_args = ["--rate-hz", str(SAMPLE_RATE_HZ)] if mode == "lockstep" else []
    # Each window its own scratch directory: the graph's recorder refuses an existing bag.
    label = f"{kind.replace(':', '_')}_{clock}_{ctx.env['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
    ctx = dataclasses.replace(ctx, work_dir=ctx.work_dir / label)
    ctx.work_dir.mkdir(parents=True, exist_ok=True)
    with NodeSet(ctx) as nodes:
        if kind == "skeleton" or kind.startswith("real:"):
            start_skeleton(ctx, nodes, clock, real=kind.partition(":")[2].split(",") if ":" in kind else ())
        else:
            start_loop(ctx, nodes, clock, record=True)
        name = f"probe_{label}"
        data, cpu = probe_window(ctx, nodes, mode, duration_s, warmup_s, name=name, probe_args=probe_args)
        nodes.check_alive()
    return {"probe": data, "cpu_percent": cpu}


def _ms(value: float) -> str:
    return f"{value * 1e3:.3f} ms"


def _ratio_text(graph: float, skeleton: float) -> str:
    return f"{ratio(graph, skeleton):.2f}"


def run(ctx: BenchContext) -> dict[str, Any]:
    require(list(ROLES), ctx.env)
    add_source_paths()
    from acld_core.parameters import comma_list

    transports = list(comma_list(ctx.options.get("floor.transports", "user,bench")))
    unknown = [t for t in transports if t not in TRANSPORTS]
    if unknown or not transports:
        raise BenchError(f"--option floor.transports takes {', '.join(TRANSPORTS)}, got {unknown}")
    realtime_s = 5.0 if ctx.quick else float(ctx.options.get("floor.realtime_s", "30"))
    lockstep_s = 5.0 if ctx.quick else float(ctx.options.get("floor.lockstep_s", "15"))
    warmup = float(ctx.options.get("floor.warmup_s", "3"))
    mixed = ctx.options.get("floor.mixed", "1") not in ("0", "false", "no")
    measured: dict[str, dict[str, dict[str, Any]]] = {}
    for transport in transports:
        sub = dataclasses.replace(ctx, env=transport_env(ctx, transport))
        measured[transport] = {}
        for clock, duration in (("realtime", realtime_s), ("lockstep", lockstep_s)):
            # Skeleton first, then the graph: the pair is as close in time as the run allows.
            for kind in ("skeleton", "graph"):
                ctx.log(f"floor: {transport} transport, {clock}, {kind} ({duration:g} s)")
                measured[transport][f"{kind}_{clock}"] = window(sub, kind, clock, duration, warmup)
        if mixed:
            # Which node's code adds the tail: the skeleton with one role the real node.
            for role in ROLES:
                kind = f"real:{role}"
                ctx.log(f"floor: {transport} transport, realtime, skeleton with the real {role}")
                measured[transport][f"{kind}_realtime"] = window(sub, kind, "realtime", realtime_s, warmup)
    rows: list[dict[str, str]] = []
    targets: list[dict[str, Any]] = []
    for transport in transports:
        m = measured[transport]
        sk, gr = m["skeleton_realtime"], m["graph_realtime"]
        for key, label in (("p50", "p50"), ("p99", "p99"), ("p999", "p99.9"), ("max", "max")):
            s, g = sk["probe"][f"loop_{key}_s"], gr["probe"][f"loop_{key}_s"]
            rows.append(
                {
                    "quantity": f"sample to voltage, {label}",
                    "transport": transport,
                    "skeleton": _ms(s),
                    "graph": _ms(g),
                    "graph / skeleton": _ratio_text(g, s),
                }
            )
        for label, key in (("answered later than one period", "late_answers"), ("missed samples", "missed")):
            rows.append(
                {
                    "quantity": f"{label} (of {sk['probe']['samples']} / {gr['probe']['samples']})",
                    "transport": transport,
                    "skeleton": str(sk["probe"].get(key, "?")),
                    "graph": str(gr["probe"].get(key, "?")),
                    "graph / skeleton": "",
                }
            )
        for role in ROLES:
            s, g = sk["cpu_percent"][role], gr["cpu_percent"][role]
            rows.append(
                {
                    "quantity": f"realtime CPU, {role}, % of one core",
                    "transport": transport,
                    "skeleton": f"{s:.1f}",
                    "graph": f"{g:.1f}",
                    "graph / skeleton": _ratio_text(g, s),
                }
            )
        sk_l, gr_l = m["skeleton_lockstep"], m["graph_lockstep"]
        s, g = sk_l["probe"]["realtime_factor"], gr_l["probe"]["realtime_factor"]
        rows.append(
            {
                "quantity": "lockstep: simulated s per wall s",
                "transport": transport,
                "skeleton": f"{s:.2f}",
                "graph": f"{g:.2f}",
                "graph / skeleton": _ratio_text(g, s),
            }
        )
        for role in ROLES:
            per_step = []
            for run_ in (sk_l, gr_l):
                steps = run_["probe"]["steps_per_s"]
                per_step.append(10.0 * run_["cpu_percent"][role] / steps if steps > 0 else float("nan"))
            rows.append(
                {
                    "quantity": f"lockstep CPU s per 1000 steps, {role}",
                    "transport": transport,
                    "skeleton": f"{per_step[0]:.3f}",
                    "graph": f"{per_step[1]:.3f}",
                    "graph / skeleton": _ratio_text(per_step[1], per_step[0]),
                }
            )
        worst = max(ROLES, key=lambda role: sk["cpu_percent"][role])
        checks = []
        base = ctx.baseline
        if base:
            p99_sk = ratio(sk["probe"]["loop_p99_s"], base.rtt_p99_s)
            p99_gr = ratio(gr["probe"]["loop_p99_s"], base.rtt_p99_s)
            rows.append(
                {
                    "quantity": "sample to voltage p99 / fastest ping-pong RTT p99 (same run)",
                    "transport": transport,
                    "skeleton": f"{p99_sk:.2f}",
                    "graph": f"{p99_gr:.2f}",
                    "graph / skeleton": _ratio_text(p99_gr, p99_sk),
                }
            )
            checks.append(
                (
                    f"loop p99 within {TARGET_P99_RATIO:g} x the fastest ping-pong RTT p99",
                    p99_sk <= TARGET_P99_RATIO,
                    p99_gr <= TARGET_P99_RATIO,
                    f"skeleton {p99_sk:.2f}, graph {p99_gr:.2f} (ping-pong p99 {_ms(base.rtt_p99_s)})",
                )
            )
        for what, met_sk, met_gr, detail in (
            *checks,
            (
                f"loop p99.9 under {TARGET_P999_S * 1e3:g} ms",
                sk["probe"]["loop_p999_s"] < TARGET_P999_S,
                gr["probe"]["loop_p999_s"] < TARGET_P999_S,
                f"skeleton {_ms(sk['probe']['loop_p999_s'])}, graph {_ms(gr['probe']['loop_p999_s'])}",
            ),
            (
                f"CPU at most {TARGET_CPU_PERCENT:g} % of a core per node at 200 Hz",
                all(sk["cpu_percent"][r] <= TARGET_CPU_PERCENT for r in ROLES),
                all(gr["cpu_percent"][r] <= TARGET_CPU_PERCENT for r in ROLES),
                f"skeleton's highest: {worst} {sk['cpu_percent'][worst]:.1f} %",
            ),
            (
                f"lockstep at least {TARGET_REALTIME_FACTOR:g} x real time",
                sk_l["probe"]["realtime_factor"] >= TARGET_REALTIME_FACTOR,
                gr_l["probe"]["realtime_factor"] >= TARGET_REALTIME_FACTOR,
                f"skeleton {sk_l['probe']['realtime_factor']:.2f} x, "
                f"graph {gr_l['probe']['realtime_factor']:.2f} x",
            ),
        ):
            for kind, met in (("skeleton", met_sk), ("graph", met_gr)):
                target = f"{transport}: the {kind} meets: {what}"
                targets.append({"target": target, "met": met, "detail": detail})
    tables = []
    if mixed:
        mixed_rows = []
        for transport in transports:
            m = measured[transport]
            variants = [("skeleton", "skeleton_realtime")]
            variants += [(f"skeleton, real {role}", f"real:{role}_realtime") for role in ROLES]
            variants += [("graph", "graph_realtime")]
            for label, key in variants:
                probe = m[key]["probe"]
                mixed_rows.append(
                    {
                        "transport": transport,
                        "roles": label,
                        "p50": _ms(probe["loop_p50_s"]),
                        "p99": _ms(probe["loop_p99_s"]),
                        "p99.9": _ms(probe["loop_p999_s"]),
                        "late (over one period)": f"{probe.get('late_answers', '?')} of {probe['answered']}",
                    }
                )
        tables.append(
            {"title": "Which node's code adds the tail (realtime, sample to voltage)", "rows": mixed_rows}
        )
    notes = [
        "Transports: " + "; ".join(f"`{t}`: {TRANSPORTS[t]}" for t in transports) + ".",
        f"Each transport: the skeleton, then the graph, realtime ({realtime_s:g} s) and lockstep "
        f"({lockstep_s:g} s), each after a {warmup:g} s warm-up, one after the other in this run. "
        "Latency as in `latency` (answer's arrival at a probe on the beam's host minus the sample's "
        "stamp); CPU: user + system time of each process tree over the probe's window.",
        "A target the skeleton misses is below what rclpy and the DDS stack give this traffic on "
        "this machine: no change to the nodes' code can meet it on the same stack and topics.",
    ]
    return {
        "rows": rows,
        "tables": tables,
        "targets": targets,
        "notes": notes,
        "data": {"measured": measured, "realtime_s": realtime_s, "lockstep_s": lockstep_s},
    }
