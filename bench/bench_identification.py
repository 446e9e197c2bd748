"""Identification against its peers on seeded synthetic truth and on the twin's model.

Case classes (``acld_identification.synthetic``, seeded; the truth travels with each case):

- ``few modes``: 1-2 modes, 60 s, per-mode SNR 2-20, two inputs;
- ``many modes``: 3-6 modes, 120 s, SNR 1-20, one or two inputs;
- ``close pair``: 2-4 modes with one pair 3-8 % apart, 90 s, SNR 2-20;
- ``low SNR``: 1-3 modes, 300 s, SNR 0.5-2;
- ``twin``: the beam model (``beam_model``, 20 C) of both stacks (paper, stiff) and both
  treatments (ACLD, AC-PCLD) by exact ZOH at 200 Hz, white force 0.004 N and white voltage 40 V
  (the demo's identification excitation), laser noise 20 um, 180 s; truth = the model's first
  two modes. The twin sweep repeats this for 10, 30, 60 and 120 s sessions, two seeded
  sessions each (this project only): the shortest session length that meets the target.

This project runs as the ``era`` command does (``method="auto"``: OKID-ERA and subspace, the
better held-out fit wins; order from the stabilization diagram; the modes refined by output
error, intervals from its sandwich covariance; records longer than 10 min at 200 Hz keep the
subspace estimate and the jackknife intervals). The
peers are given the true order (2 x modes; 4 on the twin): python-control ``markov(y, u, 250)``
+ ``eigensys_realization``, mdof ``sysid(method="okid-era")`` and ``sysid(method="srim")``,
nfoursid ``NFourSID(num_block_rows=max(20, order))``; mdof's OKID-ERA with ``m=100`` Markov
parameters (its default of 300 took 3 to 10 minutes per case on this machine). Errors are
relative, over the modes with SNR >= 1 (every mode in the low-SNR class; a mode missed counts
as the error of the nearest pole found, 100 % if none).
Coverage: the fraction of true frequencies and damping ratios inside this project's 95 %
intervals (NaN intervals count as misses), over the peer cases and ``COVERAGE_CASES`` more
seeded cases per synthetic class (this project only). Ratios are this project's worst error
(and time) over the best peer's on the same class.

Options (``--option identification.KEY=VALUE``): ``classes`` (comma-separated class names,
``twin`` included, which also runs the one-hour case; ``hour`` runs the one-hour case alone;
default all), ``peers`` (0: not rerun; the peers do not depend on this
project's code, so their numbers on the same seeded cases come from the last run recorded in
``results.json``, named in the method column), ``coverage_cases`` (per
class), ``sweep`` (0: no twin session-length sweep), ``hour`` (0: no one-hour case).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np

TITLE = "Identification: this project against python-control, mdof and nfoursid"
ORDER = 60

CLASSES = {
    "few modes": {"n_modes": (1, 2), "seconds": 60.0, "snr_range": (2.0, 20.0), "inputs": 2},
    "many modes": {"n_modes": (3, 6), "seconds": 120.0, "snr_range": (1.0, 20.0), "inputs": None},
    "close pair": {"n_modes": (2, 4), "seconds": 90.0, "snr_range": (2.0, 20.0), "inputs": 2, "close": True},
    "low SNR": {"n_modes": (1, 3), "seconds": 300.0, "snr_range": (0.5, 2.0), "inputs": 2},
}
TWINS = (("paper", "acld"), ("paper", "acpcld"), ("stiff", "acld"), ("stiff", "acpcld"))
TWIN_SECONDS = 180.0
#: Session lengths (s) of the twin sweep: how long an identification session must be.
SWEEP_SECONDS = (10.0, 30.0, 60.0, 120.0)
#: Seeded sessions per sweep cell (a length meets the target when every one of them does).
SWEEP_SEEDS = 2
#: Extra seeded cases per synthetic class for the interval coverage (this project only).
COVERAGE_CASES = 10


def _poles(A, dt):
    lam = np.linalg.eigvals(np.atleast_2d(A)).astype(complex)
    lam = lam[lam.imag > 1e-9]
    s = np.log(lam) / dt
    return [(abs(p) / (2 * math.pi), -p.real / abs(p)) for p in s]


def _errors(found, truth):
    """Per true mode (f, zeta): relative frequency and damping error of the nearest pole."""
    out = []
    for f, z in truth:
        if not found:
            out.append((1.0, 1.0))
            continue
        best = min(found, key=lambda p: abs(p[0] - f) / f + 0.1 * abs(math.log(max(p[1], 1e-9) / z)))
        out.append((abs(best[0] - f) / f, abs(best[1] - z) / z))
    return out


def _synthetic(name, spec, seed):
    from acld_identification import synthetic

    rng = np.random.default_rng([seed, 7])
    lo, hi = spec["n_modes"]
    case = synthetic.random_case(
        seed,
        n_modes=int(rng.integers(lo, hi + 1)),
        seconds=spec["seconds"],
        inputs=spec["inputs"],
        close_pair=spec.get("close", False),
        snr_range=spec["snr_range"],
    )
    u, y = synthetic.simulate_case(case)
    truth = [(m.frequency_hz, m.damping_ratio) for m in case.modes if m.snr >= 1.0 or name == "low SNR"]
    return u, y, case.dt, truth, 2 * len(case.modes), case.inputs


def _twin(stack, treatment, seconds, seed):
    import scipy.signal

    from acld_identification import era
    from acld_plant.beam import beam_model

    model = beam_model(treatment, 20.0, stack=stack)
    dt = 0.005
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), dt)
    rng = np.random.default_rng(seed)
    n, warm = int(seconds / dt), 4000
    u = np.vstack([rng.normal(size=n + warm) * 0.004, rng.normal(size=n + warm) * 40.0])
    y = era.simulate(Ad, Bd, Cd, Dd, u)[:, warm:] + 20e-6 * rng.normal(size=(1, n))
    truth = [(m.frequency_hz, m.damping_ratio) for m in model.modes()[:2]]
    return u[:, warm:], y, dt, truth, 4, ("speaker_force", "control_voltage")


def _ours(u, y, dt, truth, inputs):
    from acld_identification import preprocessing
    from acld_identification.identify import identify

    stamps = np.arange(1, y.shape[1] + 1, dtype=np.int64) * round(dt * 1e9)
    series = {"tip_displacement": (stamps, y[0])}
    series.update({name: (stamps, u[i]) for i, name in enumerate(inputs)})
    start = time.perf_counter()
    result = identify(preprocessing.align(series, inputs=inputs), method="auto")
    seconds = time.perf_counter() - start
    found = [(m.frequency_hz, m.damping_ratio) for m in result.model.modes]
    covered = total = 0
    for f, z in truth:
        total += 2
        if not found:
            continue
        i = int(np.argmin([abs(p[0] - f) for p in found]))
        (f_lo, f_hi), (z_lo, z_hi) = result.intervals[i]
        covered += int(f_lo <= f <= f_hi) + int(z_lo <= z <= z_hi)
    return _errors(found, truth), seconds, covered, total, result.method


def _peer(name, u, y, dt, order):
    start = time.perf_counter()
    if name == "python-control markov + ERA":
        import control

        markov = control.markov(y, u, 250)
        system, _ = control.eigensys_realization(markov, order, dt=dt)
        A = system.A
    elif name.startswith("mdof"):
        import mdof

        method = "srim" if "SRIM" in name else "okid-era"
        extra = {"m": MDOF_OKID_MARKOV} if method == "okid-era" else {}
        A = mdof.sysid(u, y, dt=dt, method=method, order=order, **extra)[0]
    else:
        import pandas
        from nfoursid.nfoursid import NFourSID

        columns = {f"u{i}": u[i] for i in range(u.shape[0])}
        columns["y0"] = y[0]
        frame = pandas.DataFrame(columns)
        model = NFourSID(frame, ["y0"], [f"u{i}" for i in range(u.shape[0])], num_block_rows=max(20, order))
        model.subspace_identification()
        A = model.system_identification(rank=order)[0].a
    return _poles(A, dt), time.perf_counter() - start


#: Markov parameters of mdof's OKID (its default, 300, took 3 to 10 minutes per case here).
MDOF_OKID_MARKOV = 100
PEERS = ("python-control markov + ERA", "mdof OKID-ERA", "mdof SRIM", "nfoursid N4SID")


def _cached_peers(cases) -> dict:
    """Peer results on ``cases`` ((class, label) pairs) from ``bench/results.json``, if recorded.

    The peers do not depend on this project's code, and the cases are seeded: their numbers
    from an earlier run of this benchmark with the same seed stand for a rerun.
    """
    path = Path(__file__).resolve().parent / "results.json"
    try:
        entry = json.loads(path.read_text())["entries"]["identification"]
        raw = entry["body"]["data"]["cases"]
    except (OSError, KeyError, ValueError):
        return {"run": None, "cases": []}
    found = []
    for item in raw:
        # A peer's figures already reused from an earlier run are named "METHOD (run N)":
        # they keep the run that measured them.
        cited = re.fullmatch(r"(.*) \(run (\d+)\)", str(item.get("method", "")))
        method, run = item.get("method"), entry.get("run")
        if cited:
            method, run = cited.group(1), int(cited.group(2))
        if method in PEERS and (item.get("class"), item.get("case")) in cases:
            found.append({**item, "method": method, "run": run})
    return {"run": entry.get("run"), "cases": found}


def _compare(cls, ours, peers, rows, targets):
    """The ratio row and the damping target of one class against its best peer."""
    best_z = min(peers.items(), key=lambda kv: kv[1]["z"])
    times = [v["t"] for v in peers.values() if v["t"] == v["t"]]
    best_t = min(times) if times else float("nan")
    rows.append(
        {
            "class": cls,
            "method": f"ratio to best peer ({best_z[0]})",
            "worst freq err": f"{ours['f'] / max(min(p['f'] for p in peers.values()), 1e-12):.2f}",
            "worst damping err": f"{ours['z'] / max(best_z[1]['z'], 1e-12):.2f}",
            "95 % coverage": "",
            "time (sum)": f"{ours['t'] / best_t:.2f}",
        }
    )
    targets.append(
        {
            "target": f"{cls}: worst damping error below the best peer's ({best_z[0]})",
            "met": ours["z"] < best_z[1]["z"],
            "detail": f"{100 * ours['z']:.2f} % vs {100 * best_z[1]['z']:.2f} %",
        }
    )


def run(ctx) -> dict:
    import warnings

    options = ctx.options or {}
    wanted = options.get("identification.classes")
    wanted = set(wanted.split(",")) if wanted else set(CLASSES) | {"twin"}
    peers = PEERS if options.get("identification.peers", "1") not in ("0", "no") else ()
    per_class = 1 if ctx.quick else 2
    cases = [
        (name, spec, ctx.seed * 1000 + 10 * k + i)
        for i, (name, spec) in enumerate(CLASSES.items())
        for k in range(per_class)
        if name in wanted
    ]
    extra = int(options.get("identification.coverage_cases", 2 if ctx.quick else COVERAGE_CASES))
    coverage_cases = [
        (name, spec, ctx.seed * 1000 + 500 + 10 * k + i)
        for i, (name, spec) in enumerate(CLASSES.items())
        for k in range(extra)
        if name in wanted
    ]
    twins = (TWINS[:1] if ctx.quick else TWINS) if "twin" in wanted else ()
    summary: dict[str, dict] = {}
    raw = []

    def record(cls, label, method, errors, seconds, extra=None):
        entry = summary.setdefault(cls, {}).setdefault(method, {"f": 0.0, "z": 0.0, "t": 0.0, "cov": [0, 0]})
        entry["f"] = max(entry["f"], max(e[0] for e in errors))
        entry["z"] = max(entry["z"], max(e[1] for e in errors))
        entry["t"] += seconds
        if extra:
            entry["cov"][0] += extra[0]
            entry["cov"][1] += extra[1]
        raw.append({"class": cls, "case": label, "method": method, "errors": errors, "seconds": seconds})

    work = [
        (name, f"seed {seed}", lambda s=spec, n=name, sd=seed: _synthetic(n, s, sd))
        for name, spec, seed in cases
    ]
    work += [
        (
            "twin",
            f"{stack} {treatment}",
            lambda st=stack, tr=treatment: _twin(st, tr, 30.0 if ctx.quick else TWIN_SECONDS, ctx.seed),
        )
        for stack, treatment in twins
    ]
    coverage = {"covered": 0, "total": 0, "cases": 0}
    for cls, spec, seed in coverage_cases:
        ctx.log(f"coverage: {cls} seed {seed}")
        u, y, dt, truth, _, inputs = _synthetic(cls, spec, seed)
        _, _, covered, total, _ = _ours(u, y, dt, truth, inputs)
        coverage["covered"] += covered
        coverage["total"] += total
        coverage["cases"] += 1
        raw.append(
            {"class": cls, "case": f"seed {seed}", "method": "coverage", "covered": covered, "total": total}
        )
    for cls, label, make in work:
        ctx.log(f"{cls}: {label}")
        u, y, dt, truth, order, inputs = make()
        errors, seconds, covered, total, chosen = _ours(u, y, dt, truth, inputs)
        record(cls, label, "this project (auto order)", errors, seconds, (covered, total))
        for peer in peers:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    found, seconds = _peer(peer, u, y, dt, order)
                record(cls, label, peer, _errors(found, truth), seconds)
            except Exception as err:  # a peer that fails on a case counts as missing every mode
                ctx.log(f"  {peer} failed: {err}")
                record(cls, label, peer, [(1.0, 1.0)] * len(truth), float("nan"))
    if not peers:  # the peers' numbers on the same seeded cases from the last run that has them
        cached = _cached_peers({(cls, label) for cls, label, _ in work})
        for item in cached["cases"]:
            record(
                item["class"],
                item["case"],
                f"{item['method']} (run {item['run']})",
                item["errors"],
                item["seconds"],
            )
    rows, targets = [], []
    for cls, methods in summary.items():
        ours = methods["this project (auto order)"]
        others = {k: v for k, v in methods.items() if k != "this project (auto order)"}
        for method, v in methods.items():
            cov = f"{100 * v['cov'][0] / v['cov'][1]:.0f} % of {v['cov'][1]}" if v["cov"][1] else "-"
            rows.append(
                {
                    "class": cls,
                    "method": method,
                    "worst freq err": f"{100 * v['f']:.3f} %",
                    "worst damping err": f"{100 * v['z']:.2f} %",
                    "95 % coverage": cov,
                    "time (sum)": f"{v['t']:.2f} s",
                }
            )
        if others:
            _compare(cls, ours, others, rows, targets)
        targets.append(
            {
                "target": f"{cls}: every mode within 0.5 % in frequency",
                "met": ours["f"] < 0.005,
                "detail": f"worst {100 * ours['f']:.3f} %",
            }
        )
    twin = summary.get("twin", {}).get("this project (auto order)")
    if twin:
        targets.append(
            {
                "target": f"twin ({TWIN_SECONDS:g} s, 0.004 N + 40 V white): modes 1-2 within 0.5 % / 5 %",
                "met": twin["f"] < 0.005 and twin["z"] < 0.05,
                "detail": f"worst {100 * twin['f']:.3f} % frequency, {100 * twin['z']:.2f} % damping",
            }
        )
    sweep_rows = []
    do_sweep = options.get("identification.sweep", "1") not in ("0", "no") and not ctx.quick
    for stack, treatment in TWINS if do_sweep and "twin" in wanted else ():
        cells = {"stack, treatment": f"{stack}, {treatment}"}
        for seconds_of_data in SWEEP_SECONDS:
            ctx.log(f"twin sweep: {stack} {treatment} {seconds_of_data:g} s")
            worst_f = worst_z = 0.0
            for k in range(SWEEP_SEEDS):
                u, y, dt, truth, _, inputs = _twin(stack, treatment, seconds_of_data, ctx.seed + 2 + k)
                try:
                    errors, _, _, _, chosen = _ours(u, y, dt, truth, inputs)
                except Exception as err:  # a refusal counts as a miss of every mode
                    ctx.log(f"  refused: {err}")
                    errors, chosen = [(1.0, 1.0)] * len(truth), "refused"
                worst_f = max(worst_f, max(e[0] for e in errors))
                worst_z = max(worst_z, max(e[1] for e in errors))
                raw.append(
                    {
                        "class": "twin sweep",
                        "case": f"{stack} {treatment} {seconds_of_data:g} s seed {ctx.seed + 2 + k}",
                        "method": chosen,
                        "errors": errors,
                    }
                )
            met = "meets" if worst_f < 0.005 and worst_z < 0.05 else "misses"
            cells[f"{seconds_of_data:g} s"] = f"{met}: {100 * worst_f:.3f} % / {100 * worst_z:.2f} %"
        sweep_rows.append(cells)
    do_hour = options.get("identification.hour", "1") not in ("0", "no") and not ctx.quick
    # One hour of the twin (ACLD, paper stack), this project only.
    if do_hour and ("twin" in wanted or "hour" in wanted):
        ctx.log("twin: one hour")
        u, y, dt, truth, _, inputs = _twin("paper", "acld", 3600.0, ctx.seed + 1)
        cpu = time.process_time()
        errors, seconds, covered, total, chosen = _ours(u, y, dt, truth, inputs)
        cpu = time.process_time() - cpu
        load = os.getloadavg()[0]
        rows.append(
            {
                "class": "twin, 60 min (720,000 samples)",
                "method": f"this project (auto order, {chosen})",
                "worst freq err": f"{100 * max(e[0] for e in errors):.3f} %",
                "worst damping err": f"{100 * max(e[1] for e in errors):.2f} %",
                "95 % coverage": f"{100 * covered / total:.0f} % of {total}",
                "time (sum)": f"{seconds:.2f} s (CPU {cpu:.2f} s, load {load:.1f})",
            }
        )
        targets.append(
            {
                "target": "one hour of data in under 2 s",
                "met": seconds < 2.0,
                "detail": f"{seconds:.1f} s wall, {cpu:.1f} s CPU at load average {load:.1f} on "
                f"{os.cpu_count()} cores (method auto with intervals)",
            }
        )
    synthetic_classes = [cls for cls in summary if cls in CLASSES]
    covered = coverage["covered"] + sum(
        summary[c]["this project (auto order)"]["cov"][0] for c in synthetic_classes
    )
    total = coverage["total"] + sum(
        summary[c]["this project (auto order)"]["cov"][1] for c in synthetic_classes
    )
    cases_counted = coverage["cases"] + sum(1 for name, _, _ in cases)
    if total:  # no synthetic class run (the one-hour case alone): no coverage to report
        targets.append(
            {
                "target": "95 % intervals cover the truth 90-99 % of the time (synthetic set)",
                "met": 0.90 <= covered / total <= 0.99,
                "detail": f"{covered} of {total} intervals ({100 * covered / total:.1f} %) "
                f"over {cases_counted} seeded cases",
            }
        )
    return {
        "rows": rows,
        "tables": [
            {
                "title": "Twin session length (white 0.004 N + 40 V, laser noise 20 um): worst frequency / "
                f"damping error of modes 1-2 against the model over {SWEEP_SEEDS} seeded sessions, "
                "target 0.5 % / 5 %",
                "rows": sweep_rows,
            }
        ]
        if sweep_rows
        else [],
        "targets": targets,
        "notes": [
            __doc__.strip(),
            "Load average (1, 5, 15 min) at the end of the run: "
            + ", ".join(f"{x:.1f}" for x in os.getloadavg())
            + f" on {os.cpu_count()} cores; times scale with it.",
        ],
        "data": {"cases": raw},
    }
