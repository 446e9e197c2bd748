"""One session from start to stop: the plan written beside the bag, the supervisor started in
order, the monitor watching, the timed changes (``--swap``, ``--set``) applied, the safe stop."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from acld_bringup.errors import GraphError
from acld_bringup.graph_monitor import GraphMonitor
from acld_bringup.graph_plan import (
    CONTAINER,
    EXECUTABLES,
    LOCKSTEP_DRAIN_S,
    SessionOptions,
    graph_container,
    graph_nodes,
    params_path_for,
    session_changes,
    session_events,
    session_parameters,
    write_params_file,
)
from acld_bringup.graph_supervisor import Outcome, Supervisor
from acld_core.contract import (
    SAMPLE_PERIOD_S,
)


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
