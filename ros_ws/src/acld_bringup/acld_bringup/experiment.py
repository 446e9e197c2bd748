"""``ros2 run acld_bringup experiment`` (what ``make demo`` runs): the paper's study end to end.

Every session runs through the real node graph (``ros2 run acld_bringup graph``, lockstep, so
a session of a few seconds of sim time takes a few seconds of wall time), two at a time on
separate ROS domains, and is recorded to a bag under ``RESULTS/bags/``. The steps:

1. designs: ``ros2 run acld_controller design`` once per stack, treatment and law, from the
   20 C model: H-infinity and the PD rule each at its own best, then a PD designed to the
   H-infinity design's first-mode damping (``pd_eq``, the equal-damping pair the claims are
   judged on) and, for the control effort at equal damping, an AC/PCLD PD designed to the
   ACLD H-infinity design's damping; every design includes the actuation delay, every PD has
   its derivative filter at :data:`acld_bringup.protocol.PD_FILTER_RATIO` x its first mode;
2. identification (20 C, each stack and treatment): white force on the speaker and a white
   voltage on the actuator (the graph's excitation source instead of the controller), then
   ``ros2 run acld_identification era`` on each bag and an H-infinity redesign from each
   identified ACLD model (``design --plant``, the paper's route), run in closed loop;
3. closed loop, on the ``paper`` and the ``stiff`` stack: {ACLD, AC/PCLD} x {20 C, 50 C} x
   {open loop, PD at the H-infinity damping, PD at its own best, H-infinity designed at 20 C}
   x {white, sine at the first mode}, the speaker's amplitudes of each group chosen from the
   twin so that no loop of it saturates (:func:`acld_bringup.experiment_plan.session_amplitudes`);
   a run with more voltage samples at the limit than the tolerance runs again at half the
   amplitudes (:func:`acld_bringup.experiment_sessions.session_step`);
4. control effort (Figure 18): as in the paper, the same one-sample impulse goes into the
   controller's input (``input_impulse_m`` of the controller node, in metres of laser reading)
   of the H-infinity loop of each treatment, and of the PD loops at equal damping, at 20 C on
   a quiet beam (no speaker, no laser noise), on both stacks; the voltages are compared;
5. a live swap: ACLD at 20 C under white noise, open loop -> PD -> H-infinity through the
   controller's parameter service while the session runs;
6. the report (``results/report.md``), computed from the bags.

``results/manifest.yaml`` lists every step with its files and wall time, and every graph run
with the size and SHA-256 of each file of its bag as the worker that ran it wrote them.

Where the steps run: a local Dask cluster (``--jobs``) or an existing one (``--scheduler``),
with ``--results`` on storage every worker shares, or with ``--return-bags`` each worker sends
its steps' files (bags, logs, designs, identified plants) back to the client, which writes them
under ``--results`` (see :mod:`acld_bringup.engine`); the ERA step is then given the bag it
identifies.

This module is the command line; the plan is :mod:`acld_bringup.experiment_plan`, the run
:mod:`acld_bringup.experiment_runner`, its steps :mod:`acld_bringup.experiment_steps` and
:mod:`acld_bringup.experiment_sessions`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from acld_bringup import report
from acld_bringup.cli import comma_subset, comma_temperatures
from acld_bringup.engine import EngineError
from acld_bringup.experiment_plan import (
    RUN_ORDER,
    SIGNALS,
    TEMPERATURES_C,
    Durations,
    Plan,
    model_first_mode_hz,
)
from acld_bringup.experiment_runner import Experiment
from acld_bringup.your_controllers import LawOptionError, parse_law_options
from acld_core.contract import ACTIVE_TREATMENTS, ACTUATION_DELAY_S, STACKS
from acld_core.formats import write_manifest
from acld_core.parameters import comma_list


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup experiment",
        description="Run the paper's experiment through the node graph (lockstep) and write the report.",
    )
    parser.add_argument("--results", default="results", help="results directory (default results)")
    parser.add_argument(
        "--study",
        choices=("temperature",),
        help="run a study instead: temperature = the 10-60 C map (its options: --study temperature -h)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="workers of the local Dask cluster: sessions at a time (default 2)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the steps on this existing Dask cluster instead (workers with the workspace installed "
        "and --results on storage they share, or --return-bags)",
    )
    parser.add_argument(
        "--return-bags",
        action="store_true",
        help="workers send each step's files (bags, logs, designs) back and the client writes them "
        "under --results (no shared storage needed)",
    )
    parser.add_argument(
        "--temperatures", default=",".join(f"{t:g}" for t in TEMPERATURES_C), help="C, comma-separated"
    )
    for option, choices in (
        ("--treatments", ACTIVE_TREATMENTS),
        ("--stacks", STACKS),
        ("--laws", RUN_ORDER),
        ("--signals", SIGNALS),
    ):
        parser.add_argument(
            option,
            type=comma_subset(choices),
            default=",".join(choices),
            help=f"comma-separated, of {', '.join(choices)} (default all)",
        )
    parser.add_argument(
        "--law",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="also run your law NAME from a controller file (YAML, .npz or .mat) in every closed-loop "
        "group, beside the built-in laws; the report compares it with them (repeatable)",
    )
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every session length (default 1)")
    parser.add_argument(
        "--actuation-delay-s",
        type=float,
        default=ACTUATION_DELAY_S,
        help=f"time from a sample to its voltage acting, s, for the beam and every design (default "
        f"{ACTUATION_DELAY_S:g}; 0: none)",
    )
    parser.add_argument("--no-identification", action="store_true")
    parser.add_argument("--no-effort", action="store_true")
    parser.add_argument("--no-swap", action="store_true")
    parser.add_argument("--no-report", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    args = build_parser().parse_args(argv)

    try:
        temperatures = comma_temperatures(args.temperatures)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.actuation_delay_s) and args.actuation_delay_s >= 0):
        print(f"error: --actuation-delay-s must be >= 0 s, got {args.actuation_delay_s}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.scale) and args.scale > 0):
        print(f"error: --scale must be positive, got {args.scale}", file=sys.stderr)
        return 2
    try:
        user_laws = parse_law_options(
            args.law,
            [(st, tr) for st in comma_list(args.stacks) for tr in comma_list(args.treatments)],
            args.actuation_delay_s,
        )
    except LawOptionError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    plan = Plan(
        treatments=comma_list(args.treatments),
        temperatures_c=temperatures,
        stacks=comma_list(args.stacks),
        laws=comma_list(args.laws),
        signals=comma_list(args.signals),
        identification=not args.no_identification,
        effort=not args.no_effort,
        swap=not args.no_swap,
        durations=Durations().scaled(args.scale),
        actuation_delay_s=args.actuation_delay_s,
        user_laws=user_laws,
    )
    if args.scheduler is None and args.jobs < 1:
        print(f"error: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    experiment = Experiment(
        plan,
        Path(args.results),
        jobs=args.jobs,
        progress=not args.no_progress,
        scheduler=args.scheduler,
        return_bags=args.return_bags,
    )
    modes: dict[tuple[str, str, float], float] = {}

    def first_mode(stack: str, treatment: str, temperature: float) -> float:
        key = (stack, treatment, temperature)
        if key not in modes:
            modes[key] = model_first_mode_hz(stack, treatment, temperature)
        return modes[key]

    try:
        manifest = experiment.run(first_mode)
    except EngineError as err:  # no scheduler, no usable worker, a task that kept losing its worker
        print(f"error: {err}", file=sys.stderr)
        return 2
    failed = [r["name"] for r in manifest["runs"] if r["status"] != 0]
    failed += [name for name, d in manifest["designs"].items() if d["status"] != 0]
    print(
        f"[experiment] {len(manifest['sessions'])} sessions in {len(manifest['runs'])} graph runs, "
        f"{manifest['wall_s']:.1f} s wall" + (f"; failed: {', '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    status = 0 if not failed else 1
    if not args.no_report:
        report_start = time.monotonic()
        report.write_report(Path(args.results))
        manifest["report_wall_s"] = round(time.monotonic() - report_start, 3)
        manifest["total_wall_s"] = round(manifest["wall_s"] + manifest["report_wall_s"], 3)
        write_manifest(Path(args.results), manifest)
        print(
            f"[experiment] report {Path(args.results) / 'report.md'} "
            f"(total {manifest['total_wall_s']:.1f} s wall)",
            file=sys.stderr,
        )
    return status


if __name__ == "__main__":
    sys.exit(main())
