"""The experiment's command steps, each a task one worker runs: the designs (``ros2 run
acld_controller design``, seeding the node's design cache), the ERA identification, the redesign
from an identified plant and the twin-model computations; the :class:`StepContext` each is sent
with and the :class:`StepRecord` each returns for the manifest. The graph sessions:
:mod:`acld_bringup.experiment_sessions`.
"""

from __future__ import annotations

import glob
import json
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from acld_bringup.experiment_plan import NODE_LAW, Session, design_key, identified_key
from acld_bringup.labels import PD_EFFORT, PD_EQUAL
from acld_bringup.protocol import CLIPPED_FRACTION_TOLERANCE, PD_FILTER_RATIO, model_evidence
from acld_core.contract import DESIGN_TEMPERATURE_C


@dataclass
class StepRecord:
    """One step's outcome for the manifest."""

    name: str
    kind: str
    wall_s: float
    status: int
    files: dict[str, str] = field(default_factory=dict)
    result: dict[str, Any] = field(default_factory=dict)
    message: str = ""


def run_command(
    command: Sequence[str], log: Path, env: dict[str, str] | None = None, timeout_s: float = 600.0
):
    """Run a command, output to ``log``; (exit status, stdout text, wall s)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    with log.open("w") as stream:
        try:
            result = subprocess.run(
                list(command),
                stdout=subprocess.PIPE,
                stderr=stream,
                text=True,
                env=env,
                timeout=timeout_s,
                check=False,
            )
        except subprocess.TimeoutExpired as err:
            stream.write(f"\ntimed out after {timeout_s} s\n")
            return -1, (err.stdout or "") if isinstance(err.stdout, str) else "", time.monotonic() - start
    stream_text = result.stdout or ""
    with log.open("a") as stream:
        stream.write("\n--- stdout ---\n" + stream_text)
    return result.returncode, stream_text, time.monotonic() - start


def last_json(text: str) -> dict[str, Any]:
    """The last JSON object printed on stdout (commands print it with ``--json``)."""
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                break
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        start = text.find("{")
        if start >= 0:
            try:
                return json.loads(text[start:])
            except json.JSONDecodeError:
                pass
    return {}


@dataclass(frozen=True)
class StepContext:
    """What every step needs, sent with it to the worker that runs it.

    Attributes
    ----------
    results : Path
        The results directory (on storage every worker sees at this path).
    voltage_limit_v : float
        The actuator limit of every session, V.
    actuation_delay_s : float
        The actuation delay every design includes, s (0: designs without delay).
    clipped_fraction_tolerance : float
        Largest fraction of a closed-loop run's voltage samples at the limit before it is run
        again at lower speaker amplitudes.
    """

    results: Path
    voltage_limit_v: float
    actuation_delay_s: float = 0.0
    clipped_fraction_tolerance: float = CLIPPED_FRACTION_TOLERANCE

    def delay_options(self) -> list[str]:
        """The designer's delay option."""
        return ["--actuation-delay-s", f"{self.actuation_delay_s:g}"]

    @property
    def bags(self) -> Path:
        return self.results / "bags"

    @property
    def designs(self) -> Path:
        return self.results / "designs"

    @property
    def logs(self) -> Path:
        return self.results / "logs"

    def design_file(self, key: str) -> Path:
        return self.designs / f"{key}.yaml"


def design_step(
    ctx: StepContext, stack: str, treatment: str, law: str, damping_target: float | None = None
) -> StepRecord:
    """Design one law for the built-in beam at 20 C (``ros2 run acld_controller design``).

    ``law`` is a design law label: ``hinf``, ``pd`` (each at its own best: for the PD, the best
    of the design command's gain sweep, ``--damping-sweep``, by the sine attenuation at the
    first mode among the PDs keeping a gain margin of 2), or ``pd_eq`` / ``pd_effort``: the PD
    rule with ``--damping-target damping_target``. Every PD of the
    experiment has its derivative filter at :data:`acld_bringup.protocol.PD_FILTER_RATIO` x its
    target mode (``--filter-ratio``); a target no stable PD of the rule reaches is refused
    (the command's JSON names the reachable maximum).
    """
    key = design_key(stack, treatment, law)
    out = ctx.design_file(key)
    command = [
        "ros2", "run", "acld_controller", "design",
        "--treatment", treatment, "--temperature", f"{DESIGN_TEMPERATURE_C:g}", "--stack", stack,
        "--law", NODE_LAW[law], "--out", str(out), "--json",
    ]  # fmt: skip
    if law in (PD_EQUAL, PD_EFFORT):
        if damping_target is None:
            return StepRecord(
                key, "design", 0.0, 2, {}, {}, f"{law}: no damping target (its H-infinity design failed)"
            )
        command += ["--damping-target", f"{damping_target:.6g}"]
    elif law == "pd":
        command += ["--damping-sweep"]
    if NODE_LAW[law] == "pd":
        command += ["--filter-ratio", f"{PD_FILTER_RATIO:g}"]
    command += ctx.delay_options()
    files = {"controller": str(out)}
    if law == "hinf" and treatment == "acld":  # the paper's Figures 10 to 13 are ACLD's
        plots = ctx.designs / f"{key}-plots"
        command += ["--plots", str(plots)]
        files["plots"] = str(plots)
    status, text, wall = run_command(command, ctx.logs / f"design-{key}.log")
    result = last_json(text)
    if NODE_LAW[law] == "pd":
        result["filter_ratio"] = PD_FILTER_RATIO
    record = StepRecord(key, "design", wall, status, files, result)
    if damping_target is not None:
        record.result["damping_target_requested"] = damping_target
    if status != 0:
        record.message = " ".join(ctx.logs.joinpath(f"design-{key}.log").read_text(errors="replace").split())[
            -400:
        ]
    return record


def design_damping(record: StepRecord) -> float | None:
    """The first-mode damping ratio of a design's 20 C closed loop (its JSON), None if failed."""
    if record.status != 0:
        return None
    modes = record.result.get("closed_loop_modes") or []
    first = modes[0] if modes else None
    return float(first["damping_ratio"]) if first else None


def redesign_step(ctx: StepContext, stack: str, treatment: str, plant: Path) -> StepRecord:
    """Design H-infinity from an identified plant file."""
    key = identified_key(stack, treatment)
    out = ctx.design_file(key)
    command = [
        "ros2", "run", "acld_controller", "design", "--plant", str(plant), "--law", "hinf",
        "--out", str(out), "--json", *ctx.delay_options(),
    ]  # fmt: skip
    status, text, wall = run_command(command, ctx.logs / f"design-{key}.log")
    files = {"controller": str(out), "plant": str(plant)}
    return StepRecord(key, "redesign", wall, status, files, last_json(text))


def era_step(ctx: StepContext, session: Session) -> StepRecord:
    """Identify the plant from an identification session's bag (``ros2 run ... era``)."""
    bag = ctx.bags / session.name
    key = f"{session.stack}-{session.treatment}"
    out = ctx.results / "identified" / f"{key}.yaml"
    plots = ctx.results / "identified" / f"{key}-plots"
    command = [
        "ros2", "run", "acld_identification", "era", str(bag), "--out", str(out),
        "--plots", str(plots), "--json",
    ]  # fmt: skip
    status, text, wall = run_command(command, ctx.logs / f"era-{key}.log")
    files = {"plant": str(out), "bag": str(bag), "plots": str(plots)}
    record = StepRecord(f"era-{key}", "era", wall, status, files, last_json(text))
    record.result.update(stack=session.stack, treatment=session.treatment)
    return record


def era_inputs(session: Session) -> tuple[str, ...]:
    """Globs (under the results directory) of what :func:`era_step` reads: the session's bag
    and the parameter file beside it (shipped to the worker when it returns its files)."""
    name = glob.escape(session.name)
    return (f"bags/{name}/**/*", f"bags/{name}.params.yaml")


def model_step(
    ctx: StepContext, stack: str, treatment: str, files: dict[str, str], temperatures_c: tuple[float, ...]
) -> StepRecord:
    """The twin-model computations of one stack and treatment (:func:`protocol.model_evidence`):
    each session loop's modes, eq 18 over 10-60 C and the stability-constrained PD."""
    key = f"{stack}-{treatment}"
    out = ctx.results / "model" / f"{key}.json"
    start = time.monotonic()
    try:
        evidence = model_evidence(stack, treatment, files, temperatures_c, ctx.actuation_delay_s)
    except Exception as err:  # reported in the manifest; the report says the claim is missing
        return StepRecord(
            f"model-{key}", "model", time.monotonic() - start, 1, {}, {}, f"{type(err).__name__}: {err}"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(evidence, indent=1), encoding="utf-8")
    return StepRecord(f"model-{key}", "model", time.monotonic() - start, 0, {"evidence": str(out)})
