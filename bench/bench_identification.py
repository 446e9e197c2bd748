"""Identification against its peers on seeded synthetic truth and on the twin's model.

Case classes (``acld_identification.synthetic``, seeded; the truth travels with each case):

- ``few modes``: 1-2 modes, 60 s, per-mode SNR 2-20, two inputs;
- ``many modes``: 3-6 modes, 120 s, SNR 1-20, one or two inputs;
- ``close pair``: 2-4 modes with one pair 3-8 % apart, 90 s, SNR 2-20;
- ``low SNR``: 1-3 modes, 300 s, SNR 0.5-2;
- ``twin``: the beam model (``beam_model``, 20 C) of both stacks (paper, stiff) and both
  treatments (ACLD, AC-PCLD) by exact ZOH at 200 Hz, white force 0.004 N and white voltage 40 V
  (the demo's identification excitation), laser noise 20 um, 180 s; truth = the model's first
  two modes. The twin sweep repeats this for 20, 60, 180 and 300 s sessions (this project only).

This project runs as the ``era`` command does (``method="auto"``: OKID-ERA and subspace, the
better held-out fit wins; order from the stabilization diagram; intervals by the jackknife). The
peers are given the true order (2 x modes; 4 on the twin): python-control ``markov(y, u, 250)``
+ ``eigensys_realization``, mdof ``sysid(method="okid-era")`` and ``sysid(method="srim")``,
nfoursid ``NFourSID(num_block_rows=max(20, order))``; mdof's OKID-ERA with ``m=100`` Markov
parameters (its default of 300 took 3 to 10 minutes per case on this machine). Errors are
relative, over the modes with SNR >= 1 (every mode in the low-SNR class; a mode missed counts
as the error of the nearest pole found, 100 % if none).
Coverage: the fraction of true frequencies and damping ratios inside this project's 95 %
intervals (NaN intervals count as misses). Ratios are this project's worst error (and time)
over the best peer's on the same class.
"""

from __future__ import annotations

import math
import os
import time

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
SWEEP_SECONDS = (20.0, 60.0, 180.0, 300.0)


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
    from acld_identification import signals
    from acld_identification.identify import identify

    stamps = np.arange(1, y.shape[1] + 1, dtype=np.int64) * round(dt * 1e9)
    series = {"tip_displacement": (stamps, y[0])}
    series.update({name: (stamps, u[i]) for i, name in enumerate(inputs)})
    start = time.perf_counter()
    result = identify(signals.align(series, inputs=inputs), method="auto")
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


def run(ctx) -> dict:
    import warnings

    per_class = 1 if ctx.quick else 2
    cases = [
        (name, spec, ctx.seed * 1000 + 10 * k + i)
        for i, (name, spec) in enumerate(CLASSES.items())
        for k in range(per_class)
    ]
    twins = TWINS[:1] if ctx.quick else TWINS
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
    for cls, label, make in work:
        ctx.log(f"{cls}: {label}")
        u, y, dt, truth, order, inputs = make()
        errors, seconds, covered, total, chosen = _ours(u, y, dt, truth, inputs)
        record(cls, label, "this project (auto order)", errors, seconds, (covered, total))
        for peer in PEERS:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    found, seconds = _peer(peer, u, y, dt, order)
                record(cls, label, peer, _errors(found, truth), seconds)
            except Exception as err:  # a peer that fails on a case counts as missing every mode
                ctx.log(f"  {peer} failed: {err}")
                record(cls, label, peer, [(1.0, 1.0)] * len(truth), float("nan"))
    rows, targets = [], []
    for cls, methods in summary.items():
        ours = methods["this project (auto order)"]
        peers = {k: v for k, v in methods.items() if k != "this project (auto order)"}
        best_z = min(peers.items(), key=lambda kv: kv[1]["z"])
        best_t = min(v["t"] for v in peers.values() if v["t"] == v["t"])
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
    for stack, treatment in TWINS if not ctx.quick else ():
        cells = {"stack, treatment": f"{stack}, {treatment}"}
        for seconds_of_data in SWEEP_SECONDS:
            ctx.log(f"twin sweep: {stack} {treatment} {seconds_of_data:g} s")
            u, y, dt, truth, _, inputs = _twin(stack, treatment, seconds_of_data, ctx.seed + 2)
            errors, _, _, _, chosen = _ours(u, y, dt, truth, inputs)
            worst_f, worst_z = max(e[0] for e in errors), max(e[1] for e in errors)
            met = "meets" if worst_f < 0.005 and worst_z < 0.05 else "misses"
            cells[f"{seconds_of_data:g} s"] = (
                f"{met}: {100 * worst_f:.3f} % / {100 * worst_z:.2f} % ({chosen})"
            )
            raw.append(
                {
                    "class": "twin sweep",
                    "case": f"{stack} {treatment} {seconds_of_data:g} s",
                    "method": chosen,
                    "errors": errors,
                }
            )
        sweep_rows.append(cells)
    if not ctx.quick:  # one hour of the twin (ACLD, paper stack), this project only
        ctx.log("twin: one hour")
        u, y, dt, truth, _, inputs = _twin("paper", "acld", 3600.0, ctx.seed + 1)
        errors, seconds, covered, total, chosen = _ours(u, y, dt, truth, inputs)
        rows.append(
            {
                "class": "twin, 60 min (720,000 samples)",
                "method": f"this project (auto order, {chosen})",
                "worst freq err": f"{100 * max(e[0] for e in errors):.3f} %",
                "worst damping err": f"{100 * max(e[1] for e in errors):.2f} %",
                "95 % coverage": f"{100 * covered / total:.0f} % of {total}",
                "time (sum)": f"{seconds:.2f} s",
            }
        )
        targets.append(
            {
                "target": "one hour of data in under 2 s",
                "met": seconds < 2.0,
                "detail": f"{seconds:.1f} s (method auto with intervals)",
            }
        )
    covered = sum(v["this project (auto order)"]["cov"][0] for v in summary.values())
    total = sum(v["this project (auto order)"]["cov"][1] for v in summary.values())
    targets.append(
        {
            "target": "95 % intervals cover the truth 90-99 % of the time",
            "met": total > 0 and 0.90 <= covered / total <= 0.99,
            "detail": f"{covered} of {total} ({100 * covered / max(total, 1):.1f} %)",
        }
    )
    return {
        "rows": rows,
        "tables": [
            {
                "title": "Twin session length (white 0.004 N + 40 V, laser noise 20 um): worst frequency / "
                "damping error of modes 1-2 against the model, target 0.5 % / 5 %",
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
