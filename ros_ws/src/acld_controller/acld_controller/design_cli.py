"""``ros2 run acld_controller design``: design an H-infinity or PD controller file.

Examples::

    ros2 run acld_controller design --treatment acld --temperature 20 --out hinf.yaml --json
    ros2 run acld_controller design --plant plant.yaml --law pd --out pd.yaml --plots figs/
    ros2 run acld_controller design --treatment acpcld --temperature 20 --stack stiff \\
        --design-file weights.yaml --out c.yaml
    ros2 run acld_controller design --treatment acld --out hinf.yaml --robustness --json
    ros2 run acld_controller design --treatment acpcld --law pd --damping-sweep --out pd.yaml
    ros2 run acld_controller design --node-cache --treatment acpcld --stack stiff \\
        --temperature 30.0 --actuation-delay-s 0.002

``--node-cache`` makes the controller node's own designs instead of one file: both laws with
their default options for the built-in model, written to the design cache
(:func:`acld_controller.design.default_cache_dir`), where ``ros2 run acld_controller hinf``
with the same ``treatment``, ``stack``, ``design_temperature_c`` and ``actuation_delay_s``
loads them (the node never designs; it names this command when a design is missing). A law
already shipped or cached is not designed again.

Exit codes: 0 done, 1 the design failed (synthesis, unstable loop, a PD damping target no
stable PD reaches: the line names the highest damping one reaches, and ``--json`` prints it as
``reachable_damping``; a sweep in which no PD keeps the gain margin), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from acld_controller.controller_file import write_controller
from acld_controller.design import (
    NODE_CACHE_OPTION,
    DesignRequest,
    built_in_plant,
    default_cache_dir,
    design_controller,
    node_designs,
    read_design_file,
)
from acld_controller.errors import AcldControllerError, DesignError, SynthesisError, UnstableLoopError
from acld_controller.hinf import HinfWeights
from acld_controller.pd import PdOptions, UnreachableDampingError
from acld_controller.pd_sweep import MIN_GAIN_MARGIN, PD_SWEEP_FACTORS, pd_gain_sweep
from acld_controller.robustness import robustness_matrix
from acld_core.contract import ACTUATION_DELAY_S, DESIGN_TEMPERATURE_C, LAWS, TREATMENTS
from acld_core.errors import AcldCoreError, SlicotError
from acld_core.formats import read_plant
from acld_plant.errors import AcldPlantError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="design", description="Design the ACLD beam's H-infinity or PD controller (200 Hz, discrete)."
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--plant", type=Path, help="plant file (acld-statespace/1), continuous or dt = 0.005 s"
    )
    source.add_argument("--treatment", choices=TREATMENTS, help="built-in beam model")
    parser.add_argument(
        "--temperature",
        type=float,
        default=DESIGN_TEMPERATURE_C,
        help=f"core temperature, C (default {DESIGN_TEMPERATURE_C:g})",
    )
    parser.add_argument("--stack", default="paper", help="layer stack: paper, stiff or a stack file")
    parser.add_argument("--law", choices=LAWS, default="hinf", help="control law (default hinf)")
    parser.add_argument("--design-file", type=Path, help="YAML with 'hinf:' weights and/or 'pd:' options")
    parser.add_argument(
        "--damping-target",
        type=float,
        metavar="ZETA",
        help="PD only: first-mode damping ratio the PD rule must reach, in (0, 1) (overrides the "
        "design file's pd.damping_target; e.g. the H-infinity design's, for a comparison at equal "
        "damping); a target no stable PD reaches is refused with the highest damping one reaches",
    )
    parser.add_argument(
        "--damping-sweep",
        nargs="?",
        const=",".join(f"{f:g}" for f in PD_SWEEP_FACTORS),
        metavar="F1,F2,...",
        help="PD only: the PD rule at each damping target F x the open-loop first-mode damping "
        f"(default {','.join(f'{f:g}' for f in PD_SWEEP_FACTORS)}); writes the one whose sampled loop "
        "attenuates the speaker's sine at the first mode most among those keeping a gain margin of "
        f"x{MIN_GAIN_MARGIN:g} (the paper's tuning by trials; --json lists the sweep as 'sweep')",
    )
    parser.add_argument(
        "--filter-ratio",
        type=float,
        metavar="R",
        help="PD only: derivative filter corner over the target mode's frequency (default 10, or the "
        "design file's pd.filter_ratio); a lower one keeps the derivative's gain off a mode near Nyquist",
    )
    parser.add_argument(
        "--actuation-delay-s",
        type=float,
        metavar="S",
        help="time from a sample's instant to the moment its voltage acts, s, in [0, 0.005] "
        f"(default {ACTUATION_DELAY_S:g} for a built-in or continuous plant, 0 for a discrete "
        "identified one; 0 gives the designs without delay)",
    )
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", type=Path, help="controller file to write (acld-controller/1)")
    target.add_argument(
        NODE_CACHE_OPTION,
        action="store_true",
        help="instead of --out: design both laws with their default options for the built-in model "
        "and write them to the design cache the controller node loads at start-up "
        "($ACLD_CACHE_DIR, else $XDG_CACHE_HOME/acld_controller, else ~/.cache/acld_controller); "
        "laws already shipped or cached are not designed again",
    )
    parser.add_argument("--plots", type=Path, help="directory for Figures 10 to 13 (PNG)")
    parser.add_argument("--robustness", action="store_true", help="also run the 10-60 C robustness matrix")
    parser.add_argument("--json", action="store_true", help="print machine-readable results")
    return parser


def _finite(value):
    """JSON cannot carry inf/NaN: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_finite(item) for item in value]
    return value


#: The options that shape one design file, which the node's own designs (``--node-cache``) do
#: not take: those are the default designs of the built-in model.
_NOT_WITH_NODE_CACHE = ("plant", "design_file", "damping_target", "damping_sweep", "filter_ratio", "plots")


def node_cache(args: argparse.Namespace) -> int:
    """``--node-cache``: the controller node's designs of the built-in model into the cache."""
    given = [name for name in _NOT_WITH_NODE_CACHE if getattr(args, name) is not None]
    given += ["law"] * (args.law != "hinf") + ["robustness"] * bool(args.robustness)
    if given:
        options = ", ".join("--" + name.replace("_", "-") for name in given)
        print(
            f"design: {NODE_CACHE_OPTION} makes the node's default designs of both laws: not with {options}",
            file=sys.stderr,
        )
        return 2
    treatment = args.treatment or "acld"
    delay = ACTUATION_DELAY_S if args.actuation_delay_s is None else args.actuation_delay_s
    rows = []
    try:
        if not math.isfinite(args.temperature):
            raise DesignError(f"--temperature must be finite, got {args.temperature}")
        plant, stored = node_designs(treatment, args.stack, args.temperature, delay)
        for law, found in stored.items():
            start = time.perf_counter()
            if found is not None:
                rows.append({"law": law, "source": found.source, "path": str(found.path), "time_s": 0.0})
                continue
            request = DesignRequest(plant, law, actuation_delay_s=delay)
            design = request.design()
            if not design.summary["stable"]:
                raise UnstableLoopError(f"the {law} design does not stabilize the full-order sampled plant")
            path = request.cache_path()
            write_controller(path, design.controller)
            rows.append(
                {"law": law, "source": "designed", "path": str(path), "time_s": time.perf_counter() - start}
            )
    except (SynthesisError, SlicotError, UnstableLoopError) as err:
        print(f"design: {err}", file=sys.stderr)
        return 1
    except (AcldControllerError, AcldCoreError, AcldPlantError, ValueError) as err:
        print(f"design: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"design: cannot write the design cache: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"node_cache": rows, "cache_dir": str(default_cache_dir())}, indent=2))
    else:
        for row in rows:
            what = f"designed in {row['time_s']:.1f} s" if row["source"] == "designed" else row["source"]
            print(f"{row['law']}: {row['path']} ({what})")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.node_cache:
        return node_cache(args)
    try:
        if args.plant is not None:
            plant = read_plant(args.plant)
        else:
            if not math.isfinite(args.temperature):
                raise DesignError(f"--temperature must be finite, got {args.temperature}")
            plant = built_in_plant(args.treatment or "acld", args.temperature, args.stack)
        weights, options = (
            read_design_file(args.design_file) if args.design_file else (HinfWeights(), PdOptions())
        )
        if args.damping_target is not None:
            if args.law != "pd":
                raise DesignError("--damping-target is an option of the PD rule: use it with --law pd")
            options = replace(options, damping_target=args.damping_target)  # validated by PdOptions
        if args.filter_ratio is not None:
            if args.law != "pd":
                raise DesignError("--filter-ratio is an option of the PD rule: use it with --law pd")
            options = replace(options, filter_ratio=args.filter_ratio)  # validated by PdOptions
        if args.damping_sweep is not None:
            design, sweep = _swept_design(args, plant, options)
            if design is None:
                print(f"design: {_no_rated_pd(sweep)}", file=sys.stderr)
                if args.json:
                    print(json.dumps(_finite({"sweep": sweep}), indent=2))
                return 1
        else:
            sweep = None
            design = design_controller(
                plant,
                args.law,
                hinf_weights=weights,
                pd_options=options,
                actuation_delay_s=args.actuation_delay_s,
            )
    except UnreachableDampingError as err:
        print(f"design: {err}", file=sys.stderr)
        if args.json:
            print(json.dumps(_finite(err.as_dict()), indent=2))
        return 1
    except (SynthesisError, SlicotError) as err:
        print(f"design: {err}", file=sys.stderr)
        return 1
    except (AcldControllerError, AcldCoreError, AcldPlantError, ValueError, OSError) as err:
        print(f"design: {err}", file=sys.stderr)
        return 2
    summary = dict(design.summary)
    if sweep is not None:
        summary["sweep"] = sweep
    if not summary["stable"]:
        print(
            "design: the realized controller does not stabilize the full-order sampled plant", file=sys.stderr
        )
        return 1
    try:
        write_controller(args.out, design.controller)
    except OSError as err:
        print(f"design: cannot write {args.out}: {err.strerror}", file=sys.stderr)
        return 2
    summary["out"] = str(args.out)
    if args.plots is not None:
        summary["plots"] = [str(p) for p in _plots(args, plant, design, weights, options)]
    if args.robustness:
        start = time.perf_counter()
        rows = robustness_matrix(
            progress=None if args.json else lambda label: print(f"  {label}", file=sys.stderr),
            actuation_delay_s=args.actuation_delay_s,
        )
        summary["robustness"] = [row.as_dict() for row in rows]
        summary["robustness_time_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(_finite(summary), indent=2))
    else:
        _print_human(summary)
    return 0


def _swept_design(args, plant, options):
    """The best PD of the ``--damping-sweep`` (None when no PD keeps the margin) and the sweep."""
    if args.law != "pd":
        raise DesignError("--damping-sweep is an option of the PD rule: use it with --law pd")
    if args.damping_target is not None:
        raise DesignError(
            "--damping-sweep and --damping-target exclude each other: the sweep sets the targets"
        )
    try:
        factors = [float(item) for item in args.damping_sweep.split(",") if item.strip()]
    except ValueError as err:
        raise DesignError(
            f"--damping-sweep must be comma-separated numbers, got {args.damping_sweep!r}"
        ) from err
    result = pd_gain_sweep(plant, factors, options, actuation_delay_s=args.actuation_delay_s)
    return result.design, result.as_dict()


def _no_rated_pd(sweep: dict) -> str:
    first = sweep["rows"][0]
    why = first["error"] or f"gain margin x{first['gain_margin']:.3g}"
    return (
        f"no PD of the sweep keeps a gain margin of x{sweep['min_gain_margin']:g}; the lowest "
        f"target (x{first['factor']:g} the open-loop damping): {why}"
    )


def _plots(args, plant, design, weights, options):
    from acld_controller.plots import save_design_figures

    other_law = "pd" if design.law == "hinf" else "hinf"
    other = design_controller(
        plant, other_law, hinf_weights=weights, pd_options=options, actuation_delay_s=args.actuation_delay_s
    )
    hinf = design.hinf or other.hinf
    pd = design.pd or other.pd
    beams = None
    if args.plant is None:
        treatment = args.treatment or "acld"
        beams = {f"{t:g} C": built_in_plant(treatment, t, args.stack) for t in (10.0, 20.0, 30.0, 50.0, 60.0)}
    return save_design_figures(args.plots, plant, hinf, pd, beams, actuation_delay_s=args.actuation_delay_s)


def _print_human(summary: dict) -> None:
    print(f"law: {summary['law']}   written to {summary['out']}")
    if summary.get("gamma") is not None:
        print(
            f"gamma {summary['gamma']:.4f} (optimum {summary['gamma_optimal']:.4f}); full order "
            f"{summary['full_order']} -> reduced {summary['reduced_order']}; closed-loop norm on the "
            f"full plant {summary['gamma_full_plant']:.4f} -> {summary['gamma_reduced']:.4f} "
            f"({summary['gamma_change_percent']:+.1f} %)"
        )
    else:
        print(f"kp {summary['kp']:.6g} V/m, kd {summary['kd']:.6g} V s/m, tau {summary['tau_s']:.4g} s")
    if summary.get("sweep"):
        sweep = summary["sweep"]
        print(f"sweep (best by {sweep['measure']}, gain margin >= x{sweep['min_gain_margin']:g}):")
        for row in sweep["rows"]:
            mark = "*" if row["factor"] == sweep["best_factor"] else " "
            if row["attenuation_db"] is None:
                print(f" {mark} x{row['factor']:<5g} {row['error']}")
            else:
                zeta1 = "-" if row["zeta1"] is None else f"{row['zeta1']:.4f}"
                print(
                    f" {mark} x{row['factor']:<5g} zeta1 {zeta1}  attenuation "
                    f"{row['attenuation_db']:+.2f} dB  gain margin x{row['gain_margin']:.3g}"
                )
    print("mode   open loop (Hz, zeta)    closed loop (Hz, zeta)")
    for i, (o, c) in enumerate(zip(summary["open_loop_modes"], summary["closed_loop_modes"], strict=True)):
        closed = f"{c['frequency_hz']:8.2f}  {c['damping_ratio']:.4f}" if c else "   -"
        print(f"{i + 1:4d}  {o['frequency_hz']:8.2f}  {o['damping_ratio']:.4f}      {closed}")
    print(
        f"design time {summary['design_time_s']:.2f} s; stable on the full-order plant: {summary['stable']}"
    )
    for row in summary.get("robustness", []):
        print(
            f"{row['stack']:6s} {row['treatment']:7s} {row['law']:5s} {row['temperature_c']:5.1f} C  "
            f"guaranteed {row['guaranteed']!s:5s} stable {row['stable']!s:5s} margin {row['margin']:.3g}"
        )
    for path in summary.get("plots", []):
        print(f"figure: {path}")


if __name__ == "__main__":
    sys.exit(main())
