"""``ros2 run acld_identification era BAG``: refit of the plant from a recorded session.

Methods: OKID + ERA, subspace (PO-MOESP), or ``auto`` (both, the better fit on the held-out data
wins). The order comes from the stabilization diagram unless ``--order`` is given; each mode
is refined by output-error least squares and carries a 95 % interval on frequency and damping
(the refinement's sandwich covariance; the delete-one-block jackknife where the refinement does
not apply: closed loop, records over 10 min at 200 Hz, ``--no-refine``). Closed-loop data
(the voltage is a feedback of the output) are refused by the subspace method and identified by
OKID + ERA from the measured inputs; a result that is no plant (unstable, no mode) is refused
with exit status 2. Writes a plant file (format acld-statespace/1, continuous time unless ``--discrete``) that
``ros2 run acld_controller design --plant`` reads, prints the modes (``--json`` for machines)
and draws the figures (``--plots DIR``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from acld_bag.errors import BagNotFoundError
from acld_core.formats import read_plant, write_plant
from acld_core.parameters import comma_list
from acld_identification import era, plots, preprocessing
from acld_identification.errors import AcldIdentificationError
from acld_identification.identify import identify
from acld_plant.beam import beam_model


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_identification era",
        description="Identify the beam (OKID + ERA or subspace) from a recorded bag and write plant.yaml.",
    )
    parser.add_argument(
        "--method",
        choices=("okid-era", "subspace", "auto"),
        default="auto",
        help="identification method (auto: both, the better validation fit wins)",
    )
    parser.add_argument(
        "--max-order", type=int, default=40, help="highest order of the stabilization diagram (40)"
    )
    parser.add_argument(
        "--no-intervals",
        action="store_true",
        help="skip the 95 %% intervals (without the output-error refinement also the check that "
        "the data blocks reproduce each mode: 10 fewer identifications)",
    )
    parser.add_argument(
        "--no-refine",
        action="store_true",
        help="keep the first estimate of the modes (no output-error refinement)",
    )
    parser.add_argument("bag", help="bag directory (rosbag2 layout, MCAP storage)")
    parser.add_argument(
        "--order", type=int, default=None, help="model order (default: from the stabilization diagram)"
    )
    parser.add_argument("--out", type=Path, default=None, help="plant file to write (acld-statespace/1)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    parser.add_argument("--plots", type=Path, default=None, help="directory for the figures")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument(
        "--inputs",
        default="speaker_force,control_voltage",
        help="comma-separated inputs to identify (default: speaker_force,control_voltage)",
    )
    parser.add_argument("--validation", type=float, default=0.2, help="fraction held out for the fit (0.2)")
    parser.add_argument("--observer-order", type=int, default=None, help="OKID observer order (default: BIC)")
    parser.add_argument(
        "--max-observer-order", type=int, default=40, help="largest observer order tried (40)"
    )
    parser.add_argument("--hankel-rows", type=int, default=100, help="Hankel block rows and columns (100)")
    parser.add_argument(
        "--keep-spurious", action="store_true", help="keep modes flagged spurious in the model"
    )
    parser.add_argument(
        "--discrete", action="store_true", help="write the discrete model (dt = sample period)"
    )
    parser.add_argument("--allow-truncated", action="store_true", help="use the readable prefix of a cut bag")
    parser.add_argument(
        "--model-plant",
        type=Path,
        default=None,
        help="reference plant file: its modes are listed against the identified ones (and plotted)",
    )
    parser.add_argument(
        "--treatment", default=None, help="reference beam model treatment (default: from bag)"
    )
    parser.add_argument("--temperature", type=float, default=None, help="reference model temperature, C")
    parser.add_argument("--stack", default=None, help="reference model stack (default: from bag or paper)")
    return parser


def _reference_model(args, parameters):
    """The model to compare with: --model-plant, else the beam model the bag's parameters name."""
    if args.model_plant is not None:
        return read_plant(args.model_plant), f"plant file {args.model_plant}"
    treatment = args.treatment or parameters.get("treatment")
    temperature = args.temperature if args.temperature is not None else parameters.get("temperature_c")
    if treatment is None or temperature is None:
        return None, "no reference (the bag names no treatment/temperature; give --model-plant)"
    stack = args.stack or parameters.get("stack") or "paper"
    options = {}
    try:
        if parameters.get("n_elements") is not None:
            options["n_elements"] = int(parameters["n_elements"])
        tip = float(parameters.get("tip_mass_kg", -1.0))
    except (TypeError, ValueError):
        tip = -1.0
    if tip > 0:  # a negative tip mass means "calibrated" on the beam node
        options["tip_mass_kg"] = tip
    model = beam_model(str(treatment), float(temperature), stack=str(stack), **options)
    return model, f"beam model {treatment} at {float(temperature):g} C, stack {stack}"


def _interval(bounds) -> list[float] | None:
    """[low, high] as JSON (None when the interval could not be computed)."""
    low, high = (float(b) for b in bounds)
    return None if not (low == low and high == high) else [low, high]


def _against_model(identified, model_modes, nyquist_hz: float) -> list[dict]:
    """Each model mode below ``nyquist_hz`` with the identified mode nearest in frequency (within
    10 %) and the relative errors."""
    out = []
    for mode in model_modes:
        nearest = min(identified, key=lambda m: abs(m.frequency_hz - mode.frequency_hz), default=None)
        if nearest is not None and abs(nearest.frequency_hz - mode.frequency_hz) > 0.1 * mode.frequency_hz:
            nearest = None
        if mode.frequency_hz >= nyquist_hz:
            continue  # above the sample rate's reach
        entry = {"model_frequency_hz": mode.frequency_hz, "model_damping_ratio": mode.damping_ratio}
        if nearest is not None:
            entry.update(
                frequency_hz=nearest.frequency_hz,
                damping_ratio=nearest.damping_ratio,
                frequency_error=(nearest.frequency_hz - mode.frequency_hz) / mode.frequency_hz,
                damping_error=(nearest.damping_ratio - mode.damping_ratio) / mode.damping_ratio,
            )
        out.append(entry)
    return out


def check_output(out: Path, bag: Path, force: bool) -> None:
    """Refuse, before any work, a plant file inside the bag (it would replace or join the
    recording) or over an existing file without ``force``; raise OSError with the reason."""
    bag_dir = Path(bag).resolve()
    if not bag_dir.exists():
        # Said first: a bag path that does not exist has no inside to compare with.
        raise BagNotFoundError(f"no bag at {bag}")
    bag_dir = bag_dir if bag_dir.is_dir() else bag_dir.parent
    target = Path(out).resolve()
    if target == bag_dir or bag_dir in target.parents:
        raise OSError(f"--out {out} is inside the bag {bag}: a plant file never goes into a recording")
    if target.exists() and not force:
        raise OSError(f"--out {out} exists; give --force to replace it")


def run(args: argparse.Namespace) -> dict:
    """Identify from ``args.bag``; returns the JSON-ready result (and writes files as asked)."""
    from tqdm import tqdm

    inputs = comma_list(args.inputs)
    if args.out is not None:
        check_output(args.out, args.bag, args.force)
    started = time.perf_counter()
    with tqdm(desc="reading bag", unit="msg", disable=None, file=sys.stderr, leave=False) as bar:
        data, info = preprocessing.signals_from_bag(
            args.bag, inputs=inputs, allow_truncated=args.allow_truncated, progress=bar.update
        )
    read_s = time.perf_counter() - started
    if not info.finalized:
        # Readable, but not as its recorder would have closed it: say so before using it.
        print(
            f"era: warning: bag {args.bag} was not finalized ({info.problem}); identifying from what it "
            f"holds; `ros2 bag reindex {args.bag}` repairs it",
            file=sys.stderr,
        )
    parameters = preprocessing.session_parameters(args.bag)
    result = identify(
        data,
        order=args.order,
        validation_fraction=args.validation,
        observer_order=args.observer_order,
        max_observer_order=args.max_observer_order,
        rows=args.hankel_rows,
        cols=args.hankel_rows,
        keep_spurious=args.keep_spurious,
        continuous=not args.discrete,
        method=args.method,
        max_order=args.max_order,
        intervals=not args.no_intervals,
        refine_modes=not args.no_refine,
        meta={
            "bag": str(Path(args.bag).name),
            "samples": data.samples,
            "sampling_issues": len(data.issues),
            **{f"session_{k}": v for k, v in parameters.items() if isinstance(v, (int, float, str))},
        },
    )
    identify_s = time.perf_counter() - started - read_s
    output = {
        "order": result.model.order,
        "era_order": result.realization.order,
        "observer_order": result.okid.observer_order if result.okid is not None else None,
        "method": result.method,
        "order_selection": result.order_selection,
        "modes": [
            {
                "frequency_hz": mode.frequency_hz,
                "damping_ratio": mode.damping_ratio,
                "emac": mode.emac,
                "mpc": mode.mpc,
                "frequency_hz_ci": _interval(ci[0]),
                "damping_ratio_ci": _interval(ci[1]),
                "stable_orders": list(orders),
            }
            for mode, ci, orders in zip(
                result.model.modes, result.intervals, result.stable_orders, strict=True
            )
        ],
        "removed_modes": [mode.as_dict() for mode in result.realization.modes if mode.spurious],
        "singular_values": [float(v) for v in result.realization.singular_values[:60]],
        # None (JSON null) when no held-out segment was long enough to fit (gaps can split one).
        "fit_percent": float(result.fit_percent[0]) if math.isfinite(result.fit_percent[0]) else None,
        "dt": float(result.plant.dt),
        "samples": data.samples,
        "sample_period_s": data.dt,
        "segments": len(data.y),
        "sampling_issues": [str(issue) for issue in data.issues[:20]],
        "sampling_issue_count": len(data.issues),
        "bag_finalized": bool(info.finalized),
        "read_s": read_s,
        "identify_s": identify_s,
    }
    if args.out is not None:
        write_plant(args.out, result.plant)
        output["plant_file"] = str(args.out)
    reference, described = None, None
    if args.model_plant is not None or args.plots is not None:
        reference, described = _reference_model(args, parameters)
        output["reference"] = described
    if reference is not None:
        output["model_modes"] = _against_model(result.model.modes, reference.modes(), 0.5 / data.dt)
    if args.plots is not None:
        args.plots.mkdir(parents=True, exist_ok=True)
        plots.frequency_responses(args.plots / "frequency_response.png", result.plant, reference)
        plots.singular_values(
            args.plots / "singular_values.png", result.realization.singular_values, result.realization.order
        )
        diagram = result.diagram
        if not diagram and result.okid is not None:  # order given: the diagram for the figure only
            diagram = era.stabilization(
                result.okid.markov,
                data.dt,
                range(2, args.max_order + 1, 2),
                args.hankel_rows,
                args.hankel_rows,
            )
        plots.stabilization(
            args.plots / "stabilization.png",
            diagram,
            f_max_hz=0.5 / data.dt,
            stable=result.order_selection.get("stable_modes", []),
            order=result.realization.order,
        )
        output["plots"] = sorted(str(p) for p in args.plots.glob("*.png"))
    return output


#: BLAS threads of the command unless the environment says otherwise: its matrices are at most
#: about 1000 x 1000, and on two shared cores a two-thread OpenBLAS was measured 100 times slower
#: than one thread on a 720 x 720 Cholesky factorization (1.09 s against 8 ms).
BLAS_THREADS = "1"


def _fit_text(fit_percent: float | None) -> str:
    """The held-out fit as the summary line says it, or why there is none."""
    if fit_percent is None:
        return (
            "no held-out fit (every held-out segment is shorter than 10 x the order; gaps split the record)"
        )
    return f"fit {fit_percent:.1f} % on held-out data"


def main(argv: list[str] | None = None) -> int:
    if "numpy" not in sys.modules:  # must precede numpy's import to take effect
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(name, BLAS_THREADS)
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        output = run(args)
    except (AcldIdentificationError, OSError, ValueError) as err:
        print(f"era: error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(output, indent=2))
    else:
        print(
            f"{output['method']}: order {output['order']} (realization {output['era_order']}, "
            f"{output['order_selection']['rule']}), {_fit_text(output['fit_percent'])}, "
            f"{output['samples']} samples"
        )
        for mode in output["modes"]:
            f_ci, z_ci = mode["frequency_hz_ci"], mode["damping_ratio_ci"]
            intervals = (
                f"  95 %: [{f_ci[0]:.3f}, {f_ci[1]:.3f}] Hz, [{z_ci[0]:.4f}, {z_ci[1]:.4f}]"
                if f_ci and z_ci
                else ""
            )
            print(
                f"  {mode['frequency_hz']:9.3f} Hz  damping {mode['damping_ratio']:.4f}  "
                f"EMAC {mode['emac']:.2f}  MPC {mode['mpc']:.2f}{intervals}"
            )
        for entry in output.get("model_modes", []):
            if "frequency_hz" in entry:
                print(
                    f"  model {entry['model_frequency_hz']:9.3f} Hz {entry['model_damping_ratio']:.4f}: "
                    f"frequency {100 * entry['frequency_error']:+.2f} %, "
                    f"damping {100 * entry['damping_error']:+.1f} %"
                )
            else:
                model = f"  model {entry['model_frequency_hz']:9.3f} Hz {entry['model_damping_ratio']:.4f}"
                print(f"{model}: not identified")
        for mode in output["removed_modes"]:
            print(f"  removed {mode['frequency_hz']:9.3f} Hz ({'; '.join(mode['flags'])})")
        if output["sampling_issue_count"]:
            print(
                f"  {output['sampling_issue_count']} sampling issues, first: {output['sampling_issues'][0]}"
            )
        if "plant_file" in output:
            print(f"wrote {output['plant_file']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
