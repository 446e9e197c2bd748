"""Identification of the plant from aligned data: the method, the order, the modes, the intervals.

:func:`identify` runs OKID -> ERA (:mod:`acld_identification.okid`, :mod:`acld_identification.era`)
or the subspace method (:mod:`acld_identification.subspace`), or both (``auto``: the better fit
on held-out data wins); chooses the order from the stabilization diagram
(:mod:`acld_identification.stabilization`); refines the modes by output-error least squares
in open loop (:mod:`acld_identification.refine`), whose covariance gives each mode its 95 %
intervals (else the jackknife of :mod:`acld_identification.uncertainty`); and refuses
closed-loop data it cannot identify (:mod:`acld_identification.closed_loop`). No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from acld_core.blas import one_blas_thread
from acld_core.linsys import PlantModel, pole_mode, sampled_poles_to_s
from acld_identification import closed_loop as loop
from acld_identification import era, modal, refine, uncertainty
from acld_identification import stabilization as stab
from acld_identification import subspace as sub
from acld_identification.errors import IdentificationError
from acld_identification.okid import okid


@dataclass(frozen=True)
class Identification:
    """The whole identification's outcome (OKID -> ERA, or subspace), validated.

    Attributes
    ----------
    okid : OkidResult or None
        Markov parameters and observer diagnostics (OKID-ERA only).
    realization : era.EraResult
        The realization at the chosen order, every mode graded (spurious ones included).
    model : era.EraResult
        The realization with spurious modes and negative real poles removed (discrete).
    plant : PlantModel
        ``model`` in continuous time (dt = 0), inputs/outputs named.
    fit_percent : ndarray, shape (outputs,)
        Simulation fit of ``model`` on the held-out data (percent).
    method : str
        ``okid-era`` or ``subspace`` (the one ``auto`` picked).
    order_selection : dict
        How the order was chosen: ``rule`` ("given" or "stabilization"), the orders of the
        diagram, the stable modes found, and for ``auto`` each method's validation fit.
    stable_orders : list of tuple of int
        Per mode of ``model``: the orders at which it is stable (empty when not assessed).
    intervals : ndarray, shape (modes, 2, 2)
        Per mode of ``model``: 95 % intervals [frequency (Hz), damping] x [low, high]
        (NaN when not computed); see :mod:`acld_identification.uncertainty`.
    diagram : list of (int, list of era.EraMode)
        The stabilization diagram (empty when the order was given).
    closed_loop : object
        The closed-loop test of the data (:class:`acld_identification.closed_loop.LoopTest`).
    """

    okid: object
    realization: era.EraResult
    model: era.EraResult
    plant: object
    fit_percent: np.ndarray
    method: str = "okid-era"
    order_selection: dict = field(default_factory=dict)
    stable_orders: list = field(default_factory=list)
    intervals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    diagram: list = field(default_factory=list)
    closed_loop: object = None


METHODS = ("okid-era", "subspace", "auto")


def _stabilized(
    realization: era.EraResult, diagram, order_given: bool, order: int | None = None, chains=None
):
    """Grade by the stabilization diagram (unless the order was given): modes, stable orders.

    ``chains`` are the diagram's stable modes when the caller has them already.
    """

    if order_given or not diagram:
        return realization, [() for _ in realization.modes], []
    if chains is None:
        chains = stab.stable_modes(diagram, realization.dt)
    modes, stable_orders = stab.classify(
        realization.modes, chains, realization.order if order is None else order
    )
    return replace(realization, modes=modes), stable_orders, chains


def _okid_era(fit_part, dt, order, options, progress):
    """OKID -> ERA at the given order or the stabilization diagram's; returns a candidate."""

    rows, cols = options["rows"], options["cols"]
    n_markov = rows + cols + 2 if options["n_markov"] is None else options["n_markov"]
    ok = okid(
        fit_part.u,
        fit_part.y,
        n_markov,
        observer_order=options["observer_order"],
        max_observer_order=options["max_observer_order"],
        progress=progress,
    )
    orders = list(range(2, options["max_order"] + 1, 2))
    diagram, chains = [], None
    if order is None and not ok.exact:
        diagram = era.stabilization(ok.markov, dt, orders, rows, cols)
        chains = stab.stable_modes(diagram, dt)
        if chains:
            order = stab.select_order(diagram, chains)
        else:  # nothing stable: the singular values' rule, every mode graded by EMAC/MPC
            diagram = []

    def realize(at: int | None):
        realization = era.era(
            ok.markov, dt, order=at, rows=rows, cols=cols, max_order=options["max_order"], exact=ok.exact
        )
        return _stabilized(realization, diagram, not diagram, chains=chains)[:2]

    realization, stable_orders = realize(order)

    def replicate(us, ys, at):
        again = okid(us, ys, n_markov, observer_order=ok.observer_order)
        return era.era(again.markov, dt, order=at, rows=rows, cols=cols).modes

    return {
        "okid": ok,
        "order": int(realization.order),
        "realization": realization,
        "stable_orders": stable_orders,
        "diagram": diagram,
        "chains": chains or [],
        "realize": realize,
        "replicates": lambda at: [replicate(us, ys, at) for us, ys in uncertainty.blocks_of(fit_part)],
        "detail": {"observer_order": ok.observer_order, "hankel_block_rows": rows, "hankel_block_cols": cols},
    }


def _subspace(fit_part, dt, order, options):
    """PO-MOESP at the given order or the stabilization diagram's; returns a candidate."""

    q = len(fit_part.outputs)
    pairs = list(zip(fit_part.u, fit_part.y, strict=True))
    top = options["max_order"] if order is None else max(options["max_order"], order)
    horizon = options.get("horizon") or sub.horizon_for(top, q, dt, options["low_hz"])
    m = len(fit_part.inputs)
    if not options.get("horizon"):  # short records: at least 3 Hankel columns per row
        samples = sum(seg.shape[1] for seg in fit_part.y)
        horizon = max(sub.horizon_for(top, q), min(horizon, samples // (6 * (m + q) + 2)))
    fac = sub.factor(fit_part.u, fit_part.y, horizon, blocks=uncertainty.BLOCKS)
    diagram, chains = [], None
    U, sv = sub.observability(fac)
    if order is None:
        diagram = sub.stabilization(fac, pairs, dt, range(2, options["max_order"] + 1, 2), U=U, sv=sv)
        chains = stab.stable_modes(diagram, dt)
        if chains:
            order = stab.select_order(diagram, chains)
        else:  # nothing stable: the singular values' rule, every mode graded by EMAC/MPC
            diagram = []
            order = era.choose_order(sv, max_order=min(options["max_order"], U.shape[1] - q))

    def realize(at: int):
        model = sub.realize(fac, pairs, int(at), U, sv)
        scaled_C = model.C / fac.y_scale[:, None]
        scaled_B = model.B * fac.u_scale[None, :]
        modes = sub.grade(model.A, scaled_B, scaled_C, model.observability, dt)
        # Graded in the factor's scaled units (unit-RMS channels), as the diagram's modes are,
        # so that MPC and the shapes weigh every input alike; the realization is in data units.
        lam = np.linalg.eigvals(model.A)
        real_poles = np.sort(lam[modal.is_real(lam)].real)
        realization = era.EraResult(
            model.A, model.B, model.C, model.D, dt, int(model.order), sv, modes, real_poles, horizon, horizon
        )
        return _stabilized(realization, diagram, not diagram, int(at), chains)[:2]

    realization, stable_orders = realize(int(order))

    return {
        "okid": None,
        "order": int(order),
        "realization": realization,
        "stable_orders": stable_orders,
        "diagram": diagram,
        "chains": chains or [],
        "realize": realize,
        "replicates": lambda at: [uncertainty.poles(A, dt) for A, _ in sub.replicates(fac, int(at))],
        "detail": {"horizon": horizon},
    }


def _with_poles(model: era.EraResult, ref: refine.Refined) -> era.EraResult:
    """``model`` with the refined realization and each mode moved to its refined pole (same order)."""
    modes = []
    for mode in model.modes:
        i = int(np.argmin(np.abs(ref.start_poles - mode.eigenvalue)))
        lam = complex(ref.poles[i])
        s_mode = pole_mode(sampled_poles_to_s(lam, model.dt))
        modes.append(
            replace(
                mode,
                frequency_hz=s_mode.frequency_hz,
                damping_ratio=s_mode.damping_ratio,
                eigenvalue=lam,
            )
        )
    return replace(model, A=ref.A, B=ref.B, C=ref.C, D=ref.D, order=ref.A.shape[0], modes=modes)


def _refined(model, fit_part, check_part, signals):
    """Output-error refinement (:mod:`acld_identification.refine`): on the identification part
    (its held-out fit is reported), then on the whole record from there (the model written and
    its intervals), unless both would use the same samples.

    Returns ((model, intervals, fit, significant), detail), or (None, detail) when the
    refinement is refused; ``significant`` per mode (:meth:`refine.Refined.significant`).
    """
    dt = model.dt
    first = refine.refine(model.A, list(zip(fit_part.u, fit_part.y, strict=True)), dt)
    if first is None:
        return None, {"applied": False}
    fitted = _with_poles(model, first)
    fit = _validate(fitted, check_part, len(signals.outputs))
    final = first
    if fit_part is not signals:
        again = refine.refine(first.A, list(zip(signals.u, signals.y, strict=True)), dt)
        final = again if again is not None else first
    out = fitted if final is first else _with_poles(fitted, final)
    nearest = [int(np.argmin(np.abs(final.poles - m.eigenvalue))) for m in out.modes]
    ci = np.array([final.intervals[j] for j in nearest])
    significant = [final.significant(j) for j in nearest]
    detail = {
        "applied": True,
        "samples": int(final.samples),
        "evaluations": int(first.iterations + (final.iterations if final is not first else 0)),
        "cost_reduction": float(1.0 - first.cost / first.cost_start) if first.cost_start > 0 else 0.0,
    }
    return (out, ci.reshape(-1, 2, 2), fit, significant), detail


def _best_refined_order(candidate: dict, fit_part, check_part, outputs: int) -> dict:
    """``candidate`` at the order, among the diagram's orders at which every stable mode has a
    converged pole (:func:`acld_identification.stabilization.converged_orders`), whose model,
    refined by output error on the identification part, fits the held-out part best.

    The output-error refinement at the lowest converged order can be biased by the dynamics
    that order leaves out (a beam's viscoelastic poles near a mode: the stiff stack's 82 Hz
    damping +8 to +10 % at order 6, within 1 % at 12 to 24); the held-out fit tells the orders
    apart. ``candidate`` unchanged when at most one order qualifies.
    """
    orders = stab.converged_orders(candidate["diagram"], candidate["chains"])
    if len(orders) < 2:
        return candidate
    best, best_fit = None, -np.inf
    for at in orders:
        realization, stable_orders = candidate["realize"](at)
        model = era.remove_modes(realization)
        if not model.modes:
            continue
        first = refine.refine(model.A, list(zip(fit_part.u, fit_part.y, strict=True)), model.dt)
        fitted = model if first is None else _with_poles(model, first)
        score = float(np.nan_to_num(np.mean(_validate(fitted, check_part, outputs)), nan=-np.inf))
        if score > best_fit:
            best, best_fit = (at, realization, stable_orders, model), score
    if best is None:
        return candidate
    at, realization, stable_orders, model = best
    return {
        **candidate,
        "order": int(at),
        "realization": realization,
        "stable_orders": stable_orders,
        "model": model,
        "fit": _validate(model, check_part, outputs),
        "score": best_fit,
        "converged_orders": [int(o) for o in orders],
    }


def _checked_refinement(candidate: dict, fit_part, check_part, signals, judge: bool) -> dict:
    """``candidate`` with its output-error refinement (``refined``, ``refinement``: see
    :func:`_refined`) and the jackknife intervals of its first estimate (``jackknife``); with
    ``judge``, the refinement refused (``refinement["refused"]``, the reason) when a refined
    mode leaves the first estimate's interval over the converged orders
    (:func:`_outside_consistent`). Its ``score``, which the choice between methods reads, is
    then the first estimate's held-out fit.

    Only a subspace first estimate judges (``judge``): PO-MOESP's poles are consistent under
    white measurement noise in open loop, OKID-ERA's carry the bias of a finite observer order
    (a white-force session of the paper stack: its mode-2 damping 0.034 where the truth is
    0.027 and the refined 0.027), so they cannot tell a biased refinement from a good one."""
    model = candidate["model"]
    refined, refinement = _refined(model, fit_part, check_part, signals)
    ci = _jackknife(candidate, model, _stable_orders_of(candidate), signals.dt)
    out = {**candidate, "refined": refined, "refinement": refinement, "jackknife": ci}
    if judge and refined is not None and candidate["diagram"]:
        moved = _outside_consistent(
            refined[0], model, _with_spread(ci, _order_spread(model, candidate)), refined[3]
        )
        if moved:
            out.update(refined=None, refinement={"applied": False, "refused": moved})
            out["score"] = float(np.nan_to_num(np.mean(candidate["fit"]), nan=-np.inf))
    return out


def _stable_orders_of(candidate: dict) -> dict:
    """The orders at which each mode of ``candidate``'s realization is stable, by its eigenvalue."""
    return {
        complex(mode.eigenvalue): orders
        for mode, orders in zip(candidate["realization"].modes, candidate["stable_orders"], strict=True)
    }


def _jackknife(candidate: dict, model: era.EraResult, stable_of: dict, dt: float) -> np.ndarray:
    """Delete-one-block jackknife intervals (modes, 2, 2) of ``model``'s modes at the chosen
    order (:mod:`acld_identification.uncertainty`); NaN when a replicate has too few data."""
    try:
        replicates = candidate["replicates"](candidate["order"])
    except IdentificationError:
        return np.full((len(model.modes), 2, 2), np.nan)
    full = np.array([[m.frequency_hz, m.damping_ratio] for m in model.modes])
    orders_of = [len(stable_of.get(complex(m.eigenvalue), ())) for m in model.modes]
    priority = sorted(range(len(model.modes)), key=lambda i: -orders_of[i])
    matched = np.array([uncertainty.match(model.modes, rep, dt, priority) for rep in replicates])
    return uncertainty.jackknife_intervals(full, matched)


def _outside_consistent(
    refined: era.EraResult, model: era.EraResult, consistent: np.ndarray, significant: list[bool]
) -> str | None:
    """Why the output-error refinement is refused, or None: a refined mode significant in the
    output error (``significant``, per mode; the others are fitted noise, dropped later) outside the interval
    of the first (subspace or ERA) estimate over the converged orders (``consistent``:
    jackknife widened by the order spread, (modes, 2, 2)).

    The first estimates are consistent at every order at which the mode has converged; the
    output error is the maximum-likelihood estimate only when the model holds every dynamic
    the data show. The kept model holds the structural modes alone, and dynamics it leaves out
    (a viscoelastic core's relaxation poles near a mode, higher modes aliased into the band)
    pull the refined poles: on the twin's stiff stack the 82 Hz damping came out 7 % high,
    outside every converged order's estimate, all of which were within 1 % of the truth.
    A mode without a computed interval is not judged."""
    for k, (first, after) in enumerate(zip(model.modes, refined.modes, strict=True)):
        bounds = consistent[k]
        if not significant[k] or not np.all(np.isfinite(bounds)):
            continue
        for j, (name, value) in enumerate(
            (("frequency", after.frequency_hz), ("damping ratio", after.damping_ratio))
        ):
            if not bounds[j, 0] <= value <= bounds[j, 1]:
                return (
                    f"the output error moved the {first.frequency_hz:.4g} Hz mode's {name} to {value:.4g}, "
                    f"outside the first estimate's interval [{bounds[j, 0]:.4g}, {bounds[j, 1]:.4g}] over "
                    "the converged orders (dynamics the model leaves out bias it)"
                )
    return None


def _order_spread(model: era.EraResult, candidate: dict) -> list:
    """Per mode of ``model``: its stable chain's range over the converged orders the order was
    chosen among (else the chosen order and those above it)
    (:func:`acld_identification.stabilization.order_spread`), or None."""
    orders = candidate.get("converged_orders") or [
        o for o, _ in candidate["diagram"] if o >= candidate["order"]
    ]
    return [stab.order_spread(candidate["chains"] or [], mode.frequency_hz, orders) for mode in model.modes]


def _with_spread(ci: np.ndarray, spread: list) -> np.ndarray:
    """The intervals ``ci`` (modes, 2, 2) widened to hold each mode's model-order spread: the
    covariance (or jackknife) interval is that of one order; the orders above the chosen one fit
    the data as well, and where their poles differ, that is uncertainty too. A mode without a
    computed interval keeps none (the spread alone is no confidence interval)."""
    out = np.array(ci, dtype=float, copy=True)
    for i, extra in enumerate(spread):
        if extra is None or i >= out.shape[0] or not np.all(np.isfinite(out[i])):
            continue
        out[i, :, 0] = np.minimum(out[i, :, 0], extra[:, 0])
        out[i, :, 1] = np.maximum(out[i, :, 1], extra[:, 1])
    return out


def _validate(model: era.EraResult, check_part, outputs: int) -> np.ndarray:
    fits, weights = [], []
    for seg_u, seg_y in zip(check_part.u, check_part.y, strict=True):
        if seg_y.shape[1] > 10 * model.order:
            fits.append(era.fit_percent(model.A, model.B, model.C, model.D, seg_u, seg_y))
            weights.append(seg_y.shape[1])
    if not fits:
        return np.full(outputs, np.nan)
    return np.average(np.array(fits), axis=0, weights=weights)


@one_blas_thread
def identify(
    signals,
    order: int | None = None,
    validation_fraction: float = 0.2,
    observer_order: int | None = None,
    max_observer_order: int = 40,
    n_markov: int | None = None,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    keep_spurious: bool = False,
    continuous: bool = True,
    meta: dict | None = None,
    progress=None,
    method: str = "okid-era",
    intervals: bool = True,
    low_hz: float = 1.0,
    horizon: int | None = None,
    refine_modes: bool = True,
) -> Identification:
    """Identify the plant from :class:`acld_identification.preprocessing.Signals`, validated on held-out data.

    The first ``1 - validation_fraction`` of the samples identify the model, the rest measure
    its fit. Without ``order``, the order comes from the stabilization diagram (orders 2, 4,
    ..., ``max_order``; :mod:`acld_identification.stabilization`) and the modes that are not
    stable across orders are removed. The plant is continuous (dt = 0, exact inverse of the
    zero-order hold) unless ``continuous`` is False (then dt = the sample period).

    Parameters
    ----------
    signals : Signals
        Aligned, detrended data (inputs in N and V, output in m).
    order : int, optional
        Model order (states); by default from the stabilization diagram.
    validation_fraction : float
        Fraction of the samples held out for the fit, in [0, 0.9).
    observer_order, max_observer_order, n_markov, rows, cols :
        OKID / ERA options (see :func:`acld_identification.okid.okid` and :func:`era`).
    max_order : int
        Highest order of the stabilization diagram.
    keep_spurious : bool
        Keep the modes flagged spurious (and unstable poles) in the model.
    continuous : bool
        Continuous-time plant (else discrete, dt = sample period).
    meta : dict, optional
        Extra provenance for the plant file.
    progress : callable, optional
        OKID progress callback.
    method : {"okid-era", "subspace", "auto"}
        ``auto`` identifies with both and keeps the one with the better fit on the held-out
        data.
    intervals : bool
        Compute the 95 % intervals (delete-one-block jackknife, 10 more identifications).
    low_hz : float
        Lowest frequency of interest (Hz); sets the subspace horizon.
    horizon : int, optional
        Subspace past/future block rows (default from ``max_order`` and ``low_hz``).
    refine_modes : bool
        Refine the modes by output-error least squares (:mod:`acld_identification.refine`;
        open loop only): the poles, the model and the intervals then come from it.

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        Bad options, too little data for the order, closed-loop data for the subspace method,
        or a result that is no plant (unstable, or no mode left).
    """

    if not 0 <= validation_fraction < 0.9:
        raise IdentificationError(f"validation_fraction must be in [0, 0.9), got {validation_fraction!r}")
    if method not in METHODS:
        raise IdentificationError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if order is not None and (not isinstance(order, (int, np.integer)) or order < 1):
        raise IdentificationError(f"order must be a positive integer or None, got {order!r}")
    if validation_fraction > 0:
        fit_part, check_part = signals.split(validation_fraction)
    else:
        fit_part, check_part = signals, signals
    if rows is None:
        rows = 100 if cols is None else cols
    if cols is None:
        cols = rows
    loop_test = loop.detect(fit_part)
    if loop_test.closed and loop_test.explained > loop.NO_EXCITATION:
        raise IdentificationError(
            f"closed-loop data ({loop_test.describe()}): the voltage carries no excitation of its "
            "own, so the plant from the voltage cannot be told from the controller; record the "
            "session with the controller off, or add a test signal to the voltage"
        )
    if loop_test.closed and method == "subspace":
        raise IdentificationError(
            f"closed-loop data ({loop_test.describe()}): the subspace method is biased in closed "
            "loop; use --method okid-era, or record the session with the controller off"
        )
    options = {
        "rows": rows,
        "cols": cols,
        "n_markov": n_markov,
        "observer_order": observer_order,
        "max_observer_order": max_observer_order,
        "max_order": max_order,
        "low_hz": low_hz,
        "horizon": horizon,
    }
    wanted = ["okid-era", "subspace"] if method == "auto" else [method]
    if loop_test.closed and method == "auto":
        wanted = ["okid-era"]
    # The output-error refinement (open loop) gives the poles, the model and the intervals; the
    # jackknife is the fallback when it is refused or not asked for (closed loop).
    use_oe = refine_modes and not loop_test.closed
    candidates = {}
    errors = {}
    for name in wanted:
        try:
            if name == "okid-era":
                candidate = _okid_era(fit_part, signals.dt, order, options, progress)
            else:
                candidate = _subspace(fit_part, signals.dt, order, options)
            candidate["model"] = era.remove_modes(candidate["realization"], drop_spurious=not keep_spurious)
            candidate["fit"] = _validate(candidate["model"], check_part, len(signals.outputs))
            if use_oe and order is None and candidate["diagram"] and not keep_spurious:
                candidate = _best_refined_order(candidate, fit_part, check_part, len(signals.outputs))
            if use_oe and candidate["model"].modes:
                candidate = _checked_refinement(candidate, fit_part, check_part, signals, name == "subspace")
            candidates[name] = candidate
        except IdentificationError as err:
            if method != "auto":
                raise
            errors[name] = str(err)
    if not candidates:
        raise IdentificationError(
            "no method identified a model: " + "; ".join(f"{k}: {v}" for k, v in errors.items())
        )
    # The refined held-out fit where the order was chosen by it (both methods alike), else the
    # realization's own.
    chosen = max(
        candidates,
        key=lambda name: float(
            np.nan_to_num(candidates[name].get("score", np.mean(candidates[name]["fit"])), nan=-1e9)
        ),
    )
    candidate = candidates[chosen]
    realization, model, fit = candidate["realization"], candidate["model"], candidate["fit"]
    # Stable orders of the kept modes, and their intervals.
    stable_of = _stable_orders_of(candidate)
    refined, refinement = candidate.get("refined"), candidate.get("refinement", {"applied": False})
    ci = candidate.get("jackknife")
    if ci is None:
        ci = np.full((len(model.modes), 2, 2), np.nan)
        if intervals and model.modes:
            ci = _jackknife(candidate, model, stable_of, signals.dt)
    if refined is not None:
        ci = refined[1]
        significant = refined[3]
    checked = refined is not None or intervals
    if checked and model.modes and candidate["diagram"] and not keep_spurious:
        # A mode the data do not pin down is fitted noise, however stable across orders.
        # With the output-error refinement, also a mode that accounts for no more of the
        # output than noise would.
        why = [
            uncertainty.NOT_REPRODUCED
            if not uncertainty.reproduced(mode, bounds)
            else refine.NOT_SIGNIFICANT
            if refined is not None and not significant[i]
            else None
            for i, (mode, bounds) in enumerate(zip(model.modes, ci, strict=True))
        ]
        keep = [reason is None for reason in why]
        if not all(keep):
            dropped = {complex(m.eigenvalue): r for m, r in zip(model.modes, why, strict=True) if r}
            realization = replace(
                realization,
                modes=[
                    replace(m, flags=(*m.flags, dropped[complex(m.eigenvalue)]))
                    if complex(m.eigenvalue) in dropped
                    else m
                    for m in realization.modes
                ],
            )
            model = era.remove_modes(realization)
            ci = ci[np.array(keep)]
            fit = _validate(model, check_part, len(signals.outputs))
            if refined is not None:
                refined, refinement = (
                    (None, {"applied": False})
                    if not model.modes
                    else _refined(model, fit_part, check_part, signals)
                )
                ci = refined[1] if refined is not None else np.full((len(model.modes), 2, 2), np.nan)
    stable_orders = [stable_of.get(complex(mode.eigenvalue), ()) for mode in model.modes]
    if refined is not None:
        model, ci, fit, _ = refined
    spread = _order_spread(model, candidate) if candidate["diagram"] else []
    ci = _with_spread(ci, spread)
    if not intervals:
        ci = np.full((len(model.modes), 2, 2), np.nan)
    poles = np.linalg.eigvals(model.A)
    if not keep_spurious:
        if not model.modes:
            raise IdentificationError(
                f"no mode survived ({chosen}, order {realization.order}): the data do not identify "
                "a plant (too little excitation, or closed-loop data)"
            )
        if np.any(np.abs(poles) >= 1.0):
            raise IdentificationError(
                f"the identified model is unstable (largest |pole| {np.max(np.abs(poles)):.4f}, {chosen}): "
                "refusing to write it"
            )
    selection = {
        "rule": "stabilization" if candidate["diagram"] else "given" if order is not None else "rank",
        "order": candidate["order"],
        "orders": [int(o) for o, _ in candidate["diagram"]],
        "stable_modes": [
            {"frequency_hz": c.frequency_hz, "damping_ratio": c.damping_ratio, "orders": list(c.orders)}
            for c in candidate["chains"]
        ],
        "methods": {
            name: {"fit_percent": [float(f) for f in c["fit"]], **c["detail"]}
            for name, c in candidates.items()
        },
        "method_errors": errors,
        "closed_loop": loop_test.as_dict(),
        "refinement": refinement,
        "converged_orders": candidate.get("converged_orders", []),
        "order_spread": [None if x is None else x.tolist() for x in spread],
    }
    if continuous:
        A, B, C, D = era.to_continuous(model.A, model.B, model.C, model.D, signals.dt)
        dt = 0.0
    else:
        A, B, C, D, dt = model.A, model.B, model.C, model.D, signals.dt
    plant = PlantModel(
        A,
        B,
        C,
        D,
        dt=dt,
        inputs=tuple(signals.inputs),
        outputs=tuple(signals.outputs),
        meta={
            "source": "era" if chosen == "okid-era" else "subspace",
            "method": chosen,
            "sample_period_s": signals.dt,
            **candidate["detail"],
            "era_order": realization.order,
            "model_order": model.order,
            "fit_percent": [float(f) for f in fit],
            "removed_modes": [
                mode.as_dict() for mode in realization.modes if mode.spurious and not keep_spurious
            ],
            **(meta or {}),
        },
    )
    return Identification(
        candidate["okid"],
        realization,
        model,
        plant,
        fit,
        method=chosen,
        order_selection=selection,
        stable_orders=stable_orders,
        intervals=ci,
        diagram=candidate["diagram"],
        closed_loop=loop_test,
    )
