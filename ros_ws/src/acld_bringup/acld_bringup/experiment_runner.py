"""The experiment's run: :class:`Experiment` puts the steps of a
:class:`~acld_bringup.experiment_plan.Plan` in order on the engine (:mod:`acld_bringup.engine`:
a local Dask cluster of ``--jobs`` workers, or the one at ``--scheduler``) and writes
``results/manifest.yaml``.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from acld_bringup.engine import Engine
from acld_bringup.errors import ExperimentError
from acld_bringup.experiment_plan import (
    NODE_LAW,
    Plan,
    Session,
    closed_loop_sessions,
    damping_source,
    design_key,
    effort_sessions,
    identification_sessions,
    identified_sessions,
    required_designs,
    session_amplitudes,
    session_noise_m,
    spillover_lengths,
    swap_sessions,
)
from acld_bringup.experiment_sessions import session_step
from acld_bringup.experiment_steps import (
    StepContext,
    StepRecord,
    design_damping,
    design_step,
    era_inputs,
    era_step,
    model_step,
    redesign_step,
)
from acld_bringup.labels import PD_EQUAL
from acld_bringup.protocol import PD_FILTER_RATIO, Amplitudes
from acld_core.contract import LAWS, MANIFEST, MANIFEST_FORMAT
from acld_core.formats import write_manifest


def any_step(ctx: StepContext, kind: str, *args: Any) -> StepRecord:
    """Run the step named ``kind`` (``session`` or ``model``): one task function for a mixed map."""
    return {"session": session_step, "model": model_step}[kind](ctx, *args)


class Experiment:
    """Runs a :class:`Plan` into a results directory, its steps as tasks of an :class:`Engine`.

    ``jobs`` workers on a local cluster, or the workers of the Dask cluster at ``scheduler``.
    ``return_bags``: the workers send the steps' files back to the client instead of writing
    them on shared storage (None: the enclosing :func:`acld_bringup.engine.options`, default
    shared storage).
    """

    def __init__(
        self,
        plan: Plan,
        results: Path,
        jobs: int = 2,
        progress: bool = True,
        scheduler: str | None = None,
        return_bags: bool | None = None,
    ):
        self.plan = plan
        self.results = Path(results)
        self.jobs = max(1, int(jobs))
        self.scheduler = scheduler
        self.return_bags = return_bags
        self.progress = progress
        self.records: list[StepRecord] = []
        self.sessions: list[Session] = []
        self.context = StepContext(
            self.results.resolve(),
            plan.voltage_limit_v,
            plan.actuation_delay_s,
            plan.clipped_fraction_tolerance,
        )
        self._engine: Engine | None = None
        #: The speaker's amplitudes of each closed-loop group of the last run.
        self.amplitudes: dict[tuple[str, str, float], Amplitudes] = {}
        #: The spillover group's white window of each stack (:func:`spillover_lengths`).
        self.spillover: dict[tuple[str, str, float], dict[str, Any]] = {}
        #: Whether the engine of the last run returned the files to the client.
        self.returned_files = False

    def run_many(
        self,
        step: Callable[..., StepRecord],
        calls: Sequence[tuple[Any, ...]],
        label: str,
        bar,
        inputs: Sequence[Sequence[str]] | None = None,
    ) -> list[StepRecord]:
        """``step(context, *call)`` for every call on the engine; records in call order.

        ``inputs``: per call, globs of the files under the results directory it reads besides
        the designs and identified plants (see :meth:`acld_bringup.engine.Engine.map`)."""
        if self._engine is None:
            raise ExperimentError("the experiment's engine is not running (call run())")

        def done(record: StepRecord) -> None:
            if bar is not None:
                bar.set_postfix_str(f"{label}: {record.name} ({record.wall_s:.1f} s)", refresh=False)
                bar.update(1)
            if record.status != 0:
                bar_write = bar.write if bar is not None else print
                bar_write(f"[experiment] {record.kind} {record.name} failed (status {record.status})")
                if record.message:
                    bar_write(record.message)

        records = self._engine.map(step, [(self.context, *call) for call in calls], done, inputs=inputs)
        self.records.extend(records)
        return records

    def run(self, first_mode_hz: Callable[[str, str, float], float]) -> dict[str, Any]:
        from tqdm import tqdm

        start = time.monotonic()
        closed = closed_loop_sessions(self.plan, first_mode_hz)
        ident = identification_sessions(self.plan)
        special = effort_sessions(self.plan) + swap_sessions(self.plan)
        redesign = identified_sessions(self.plan)
        self.sessions = ident + closed + special + redesign
        designs = required_designs(closed + special)
        own_best = [d for d in designs if d[2] in LAWS]
        targeted = [d for d in designs if d not in own_best]
        total = (
            len(designs)
            + len(self.sessions)
            + 2 * len(ident)
            + len(self.plan.stacks) * len(self.plan.treatments)
        )
        bar = tqdm(total=total, desc="experiment", unit="step", disable=not self.progress, dynamic_ncols=True)
        try:
            with Engine(self.jobs, self.scheduler, return_files=self.return_bags) as engine:
                # The previous results go only once the engine runs (an unreachable scheduler
                # loses nothing).
                clean_results(self.results)
                self._engine = engine
                self.returned_files = engine.return_files
                first = self.run_many(design_step, own_best, "design", bar)
                dampings = {r.name: design_damping(r) for r in first}
                self.run_many(
                    design_step,
                    [(*d, dampings.get(damping_source(*d) or "")) for d in targeted],
                    "design",
                    bar,
                )
                designed = {r.name for r in self.records if r.kind == "design" and r.status == 0}
                # The disturbance of each closed-loop group, from the twin and the designs.
                self.amplitudes = session_amplitudes(
                    self.plan, self.context.design_file, designed, first_mode_hz
                )
                self.spillover = spillover_lengths(
                    self.plan, self.context.design_file, designed, self.amplitudes
                )
                closed = closed_loop_sessions(
                    self.plan,
                    first_mode_hz,
                    self.amplitudes,
                    {key: v["white_s"] for key, v in self.spillover.items()},
                )
                self.sessions = ident + closed + special + redesign
                ident_records = self.run_many(session_step, [(s,) for s in ident], "identification", bar)
                identified = [s for s, r in zip(ident, ident_records, strict=False) if r.status == 0]
                era_records = self.run_many(
                    era_step, [(s,) for s in identified], "era", bar, [era_inputs(s) for s in identified]
                )
                redesign_records = self.run_many(
                    redesign_step,
                    [
                        (r.result["stack"], r.result["treatment"], Path(r.files["plant"]))
                        for r in era_records
                        if r.status == 0 and r.result["treatment"] == "acld"
                    ],
                    "redesign",
                    bar,
                )
                ready = {r.name for r in redesign_records if r.status == 0}
                runnable = [s for s in [*closed, *special] if not s.design or s.design in designed]
                runnable += [s for s in redesign if s.design in ready]
                for s in [*closed, *special, *redesign]:
                    if s not in runnable:
                        self.records.append(
                            StepRecord(
                                s.name, s.kind, 0.0, 3, {}, {}, f"not run: its design {s.design} failed"
                            )
                        )
                        bar.update(1)
                models = [
                    (
                        "model",
                        stack,
                        treatment,
                        {
                            law: str(self.context.design_file(design_key(stack, treatment, law)))
                            for law in ("hinf", "pd", PD_EQUAL)
                            if design_key(stack, treatment, law) in designed
                        },
                        tuple(self.plan.temperatures_c),
                    )
                    for stack in self.plan.stacks
                    for treatment in self.plan.treatments
                    if design_key(stack, treatment, "hinf") in designed
                ]
                # The model computations run beside the sessions (first, as they are the longest).
                self.run_many(any_step, models + [("session", s) for s in runnable], "session", bar)
        finally:
            self._engine = None
            bar.close()
        manifest = self.manifest(time.monotonic() - start)
        write_manifest(self.results, manifest)
        return manifest

    def manifest(self, wall_s: float) -> dict[str, Any]:
        by_name = {r.name: r for r in self.records}
        return {
            "format": MANIFEST_FORMAT,
            "wall_s": round(wall_s, 3),
            "jobs": self.jobs,
            "scheduler": self.scheduler,
            "return_bags": self.returned_files,
            "plan": {
                "treatments": list(self.plan.treatments),
                "temperatures_c": list(self.plan.temperatures_c),
                "stacks": list(self.plan.stacks),
                "laws": list(self.plan.laws),
                "signals": list(self.plan.signals),
                "identification": self.plan.identification,
                "effort": self.plan.effort,
                "swap": self.plan.swap,
                "user_laws": dict(self.plan.user_laws),
                "durations_s": asdict(self.plan.durations),
                "speaker_amplitude_n": self.plan.speaker_amplitude_n,
                "sine_amplitude_n": self.plan.sine_amplitude_n,
                "white_high_hz": self.plan.white_high_hz,
                "excitation_v": self.plan.excitation_v,
                "own_best_temperatures_c": list(self.plan.own_best_temperatures_c),
                "actuation_delay_s": self.plan.actuation_delay_s,
                "voltage_limit_v": self.plan.voltage_limit_v,
                "sensor_noise_m": session_noise_m(),
                "voltage_budget_fraction": self.plan.voltage_budget_fraction,
                "clipped_fraction_tolerance": self.plan.clipped_fraction_tolerance,
                "pd_filter_ratio": PD_FILTER_RATIO,
                "amplitudes": {
                    f"{stack}-{treatment}-{temperature:.0f}C": chosen.as_dict()
                    for (stack, treatment, temperature), chosen in self.amplitudes.items()
                },
                "spillover_lengths": {
                    f"{stack}-{treatment}-{temperature:.0f}C": chosen
                    for (stack, treatment, temperature), chosen in self.spillover.items()
                },
            },
            "designs": {r.name: asdict(r) for r in self.records if r.kind in ("design", "redesign")},
            "identified": {r.name: asdict(r) for r in self.records if r.kind == "era"},
            "model": {r.name: asdict(r) for r in self.records if r.kind == "model"},
            "runs": [
                {
                    "name": s.name,
                    "bag": str(Path("bags") / s.name),
                    "duration_s": s.duration_s,
                    "status": by_name[s.name].status if s.name in by_name else None,
                    "wall_s": round(by_name[s.name].wall_s, 3) if s.name in by_name else None,
                    "attempts": by_name[s.name].result.get("attempts") if s.name in by_name else None,
                    "recording_gaps": by_name[s.name].result.get("gaps", []) if s.name in by_name else [],
                    "amplitude_factor": by_name[s.name].result.get("amplitude_factor", 1.0)
                    if s.name in by_name
                    else None,
                    "clipping": by_name[s.name].result.get("clipping", []) if s.name in by_name else [],
                    "bag_files": by_name[s.name].result.get("bag_files", {}) if s.name in by_name else {},
                    "message": by_name[s.name].message if s.name in by_name else "",
                }
                for s in self.sessions
            ],
            "sessions": [
                {
                    "name": view,
                    "run": s.name,
                    "kind": s.kind,
                    "stack": s.stack,
                    "treatment": s.treatment,
                    "temperature_c": s.temperature_c,
                    "law": s.law,
                    "node_law": NODE_LAW.get(s.law, s.law) if s.law is not None else None,
                    "signal": signal,
                    "duration_s": round(stop - start, 6),
                    "window_s": [start, stop],
                    "design": s.design,
                    "swaps": [list(swap) for swap in s.swaps],
                    "bag": str(Path("bags") / s.name),
                    "status": by_name[s.name].status if s.name in by_name else None,
                    "wall_s": round(by_name[s.name].wall_s, 3) if s.name in by_name else None,
                }
                for s in self.sessions
                for view, signal, start, stop in s.views()
            ],
        }


def clean_results(results: Path) -> None:
    """Remove what a previous experiment wrote (only the directories it creates)."""
    results.mkdir(parents=True, exist_ok=True)
    for name in ("bags", "designs", "identified", "logs", "figures", "model"):
        path = results / name
        if path.is_dir():
            shutil.rmtree(path)
    for name in (MANIFEST, "report.md", "report.html", "metrics.json"):
        path = results / name
        if path.exists():
            path.unlink()
