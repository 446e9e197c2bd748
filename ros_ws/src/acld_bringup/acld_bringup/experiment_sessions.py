"""One session of the experiment through the graph (``ros2 run acld_bringup graph``, lockstep) on
a ROS domain claimed for it: run again at lower speaker amplitudes while its voltage clips, and
recorded again while the recorder misses samples; the digests of its bag's files for the manifest.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from acld_bringup.experiment_plan import NODE_LAW, Session, newtons
from acld_bringup.experiment_steps import StepContext, StepRecord, run_command
from acld_bringup.graph_plan import default_params_file, read_params_file
from acld_bringup.metrics import load_session, saturation_count
from acld_bringup.protocol import RERUN_AMPLITUDE_FACTOR, RERUN_ATTEMPTS, clipped_fraction_ok
from acld_core.contract import BEAM_NODE, CONTROLLER_NODE, DESIGN_TEMPERATURE_C, SAMPLE_RATE_HZ, SPEAKER_NODE
from acld_core.domains import claimed_domain


def scaled_speaker(session: Session, factor: float) -> Session:
    """``session`` with every speaker amplitude (its start value and its changes) times
    ``factor``."""
    overrides = {node: dict(params) for node, params in session.overrides.items()}
    if "amplitude_n" in overrides.get(SPEAKER_NODE, {}):
        overrides[SPEAKER_NODE]["amplitude_n"] = newtons(overrides[SPEAKER_NODE]["amplitude_n"] * factor)
    changes = tuple(
        (
            at,
            node,
            name,
            newtons(value * factor) if (node, name) == (SPEAKER_NODE, "amplitude_n") else value,
        )
        for at, node, name, value in session.changes
    )
    return replace(session, overrides=overrides, changes=changes)


def remove_bag(bag: Path) -> None:
    """Remove a session's bag, its parameter file and its node logs (before it runs again)."""
    shutil.rmtree(bag, ignore_errors=True)
    for extra in (bag.with_name(bag.name + ".params.yaml"), bag.with_name(bag.name + ".logs")):
        if extra.is_dir():
            shutil.rmtree(extra, ignore_errors=True)
        elif extra.exists():
            extra.unlink()


def clipped_samples(bag: Path, limit_v: float) -> tuple[int, int]:
    """(voltage samples at the limit, samples) of a recorded session (0, 0 when unreadable)."""
    try:
        voltage = load_session(bag).voltage_v
    except Exception:
        return 0, 0
    return int(saturation_count(voltage, limit_v) or 0), int(voltage.size)


def session_step(ctx: StepContext, session: Session) -> StepRecord:
    """Run one session through the graph (lockstep) on a ROS domain claimed for it.

    A closed-loop run whose voltage samples at the limit exceed the tolerance
    (:func:`acld_bringup.protocol.clipped_fraction_ok`) is run again with the speaker's
    amplitudes times :data:`~acld_bringup.protocol.RERUN_AMPLITUDE_FACTOR`, at most
    :data:`~acld_bringup.protocol.RERUN_ATTEMPTS` times; the record lists every level's
    clipped samples (``clipping``) and the final ``amplitude_factor``.
    """
    factor, clipping = 1.0, []
    rerun = session.kind == "closed_loop" and "amplitude_n" in session.overrides.get(SPEAKER_NODE, {})
    for level in range(RERUN_ATTEMPTS + 1):
        record = _session_run(ctx, scaled_speaker(session, factor) if factor != 1.0 else session)
        if record.status != 0 or not rerun or record.message:
            break
        clipped, samples = clipped_samples(ctx.bags / session.name, ctx.voltage_limit_v)
        passed = clipped_fraction_ok(clipped, samples, ctx.clipped_fraction_tolerance)
        clipping.append(
            {"amplitude_factor": factor, "clipped": clipped, "samples": samples, "passed": passed}
        )
        if passed or level == RERUN_ATTEMPTS:
            break
        factor *= RERUN_AMPLITUDE_FACTOR
        remove_bag(ctx.bags / session.name)
    record.result["amplitude_factor"] = factor
    record.result["clipping"] = clipping
    if clipping and not clipping[-1]["passed"]:
        record.message = (
            f"{clipping[-1]['clipped']} of {clipping[-1]['samples']} voltage samples at the limit at "
            f"{factor:g} x the chosen amplitudes (tolerance {ctx.clipped_fraction_tolerance:g})"
        )
    return record


def _session_run(ctx: StepContext, session: Session) -> StepRecord:
    """One run of ``session`` through the graph, recorded again (up to 3 attempts) when the
    recorder missed samples."""
    bag = ctx.bags / session.name
    overrides = {node: dict(params) for node, params in session.overrides.items()}
    overrides.setdefault(BEAM_NODE, {})["voltage_limit_v"] = ctx.voltage_limit_v
    if session.law is not None:
        controller = overrides.setdefault(CONTROLLER_NODE, {})
        controller["design_temperature_c"] = DESIGN_TEMPERATURE_C
        controller["voltage_limit_v"] = ctx.voltage_limit_v
    template = default_params_file()
    base = read_params_file(template) if template else {}
    for node, params in overrides.items():
        base.setdefault(node, {}).setdefault("ros__parameters", {}).update(params)
    base_file = ctx.logs / "params" / f"{session.name}.base.yaml"
    base_file.parent.mkdir(parents=True, exist_ok=True)
    base_file.write_text(yaml.safe_dump(base, sort_keys=False))
    command = [
        "ros2", "run", "acld_bringup", "graph",
        "--treatment", session.treatment, "--temperature", f"{session.temperature_c:g}",
        "--stack", session.stack, "--signal", session.signal, "--duration", f"{session.duration_s:g}",
        "--clock", "lockstep", "--bag", str(bag), "--params-file", str(base_file),
        "--controller", NODE_LAW.get(session.law, session.law) if session.law is not None else "none",
    ]  # fmt: skip
    if session.design:
        command += ["--controller-file", str(ctx.design_file(session.design).resolve())]
    elif session.controller_file:  # a law of yours: the node starts on it, the built-in laws beside
        command += ["--controller-file", session.controller_file]
    if session.excitation_v > 0:
        command += ["--excitation", f"{session.excitation_v:g}"]
    for at, law in session.swaps:
        command += ["--swap", f"{at:g}:{law}"]
    for at, node, name, value in session.changes:
        command += ["--set", f"{at:g}:{node}:{name}:{value}"]
    log = ctx.logs / f"graph-{session.name}.log"
    with claimed_domain() as domain:
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}
        gaps = []
        for attempt in range(3):
            status, _, wall = run_command(command, log, env=env)
            # The recorder must have every step (the beam waits for its match, the writers
            # keep 10 s of samples and the graph gives it time before the writers go, but
            # a busy machine can still starve it); otherwise the session is run again.
            gap = recording_gap(bag, session.duration_s) if status == 0 else None
            complete = status == 0 and gap is None
            if gap is not None:
                gaps.append(f"attempt {attempt + 1}: {gap}")
            if status != 0 or complete or attempt == 2:
                break
            remove_bag(bag)
    record = StepRecord(
        session.name, session.kind, wall, status, {"bag": str(bag)}, {"attempts": attempt + 1, "gaps": gaps}
    )
    if bag.is_dir():
        record.result["bag_files"] = bag_digests(bag)
    if status != 0:
        record.message = log.read_text(errors="replace")[-1500:]
    elif not complete:
        record.message = "the recorder missed samples in all 3 attempts: " + "; ".join(gaps)
    return record


def bag_digests(bag: Path) -> dict[str, dict[str, Any]]:
    """``{path relative to the bag directory: {"bytes": size, "sha256": hex digest}}`` of every
    file of the bag ``bag`` (a directory), in path order."""
    digests: dict[str, dict[str, Any]] = {}
    for path in sorted(bag.rglob("*")):
        if not path.is_file():
            continue
        sha = hashlib.sha256()
        with path.open("rb") as stream:
            for chunk in iter(lambda stream=stream: stream.read(1 << 20), b""):
                sha.update(chunk)
        digests[path.relative_to(bag).as_posix()] = {"bytes": path.stat().st_size, "sha256": sha.hexdigest()}
    return digests


def recording_gap(bag: Path, duration_s: float, sample_rate_hz: float = SAMPLE_RATE_HZ) -> str | None:
    """None when a lockstep bag holds every step of its session's ``duration_s`` (each laser
    sample t_k = k dt, k = 1 .. duration_s / dt, and the sample of each input the bag holds at
    all), else what is missing (a recorder matched late, or descheduled until its transport
    dropped samples, misses some)."""
    try:
        signals = load_session(bag).first(duration_s)
    except Exception as err:
        return f"unreadable: {err}"
    steps = round(duration_s * sample_rate_hz)
    have = np.round(signals.time_s * sample_rate_hz).astype(np.int64)
    missing = np.setdiff1d(np.arange(1, steps + 1), have)
    if missing.size:
        return f"{missing.size} of {steps} laser samples missing (first: step {int(missing[0])})"
    for topic, seen in (("voltage", signals.voltage_seen), ("speaker", signals.speaker_seen)):
        if seen.any() and not seen.all():
            first = int(np.flatnonzero(~seen)[0]) + 1
            return f"{int((~seen).sum())} {topic} samples missing (first: step {first})"
    return None
