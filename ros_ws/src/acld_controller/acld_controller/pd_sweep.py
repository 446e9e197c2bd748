"""The PD gain sweep: the PD rule at several damping targets, and the best of them by the
paper's own measure (the steady sine at the first mode, Figures 15 and 17) among the loops
that keep a gain margin.

The paper tuned its PD by "numerous trial parameter tuning of the PD gains": its PD is the
best of such a sweep, not one rule's. Along the rule's ray of gains the attenuation at the
first mode grows with the damping asked for up to the stability limit, so "best" alone would
pick a loop at the edge of instability; a tuner keeps a margin, here
:data:`MIN_GAIN_MARGIN` (both gains may double before the sampled loop is unstable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from acld_controller.design import ControllerDesign, design_controller
from acld_controller.errors import DesignError
from acld_controller.loop import close_loop, design_delay, sampled_design_plant
from acld_controller.pd import PdOptions
from acld_core.contract import SAMPLE_PERIOD_S, SPEAKER_FORCE
from acld_core.linsys import Matrices, PlantModel, fast_response

#: The damping targets of the sweep, x the open-loop first-mode damping.
PD_SWEEP_FACTORS = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)
#: Smallest gain margin (factor on both gains) a PD of the sweep must keep to be rated: 2 (6 dB).
MIN_GAIN_MARGIN = 2.0
#: The gain margin is searched up to this factor (a larger one is reported as this bound).
GAIN_MARGIN_SEARCH_MAX = 64.0
#: Bisection steps on the gain margin (relative resolution about 2**-12 of the bracket).
GAIN_MARGIN_BISECTIONS = 12


def sine_attenuation_db(
    plant: PlantModel,
    K: Matrices,
    frequency_hz: float,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> float | None:
    """How much quieter the tip is with the law ``K`` than in open loop under the speaker's
    sine at ``frequency_hz`` (Hz): 20 log10 of |speaker -> tip| of the sampled open loop over
    that of the sampled closed loop, dB (positive = quieter). None for an unstable loop."""
    sampled = sampled_design_plant(plant, dt, actuation_delay_s)
    closed = close_loop(sampled, K)
    if not closed.stable:
        return None
    i = sampled.inputs.index(SPEAKER_FORCE.name)
    f = np.array([frequency_hz])
    open_gain = abs(
        fast_response(sampled.A, sampled.B[:, [i]], sampled.C[[0]], sampled.D[[0]][:, [i]], f, dt)[0, 0, 0]
    )
    closed_gain = abs(
        fast_response(closed.A, closed.B[:, [0]], closed.C[[0]], closed.D[[0]][:, [0]], f, dt)[0, 0, 0]
    )
    return float(20 * math.log10(open_gain / closed_gain))


def gain_margin(
    plant: PlantModel, K: Matrices, dt: float = SAMPLE_PERIOD_S, actuation_delay_s: float | None = None
) -> float:
    """The factor g > 1 on the law ``K`` (its output scaled by g) at which the sampled loop
    with ``plant`` first becomes unstable; :data:`GAIN_MARGIN_SEARCH_MAX` when it is still
    stable there, 1.0 when the loop is unstable as designed. Doubling from 1, then bisection."""
    sampled = sampled_design_plant(plant, dt, actuation_delay_s)
    Ak, Bk, Ck, Dk = K

    def stable(g: float) -> bool:
        return close_loop(sampled, (Ak, Bk, g * np.asarray(Ck), g * np.asarray(Dk))).stable

    if not stable(1.0):
        return 1.0
    low, high = 1.0, 2.0
    while stable(high):
        if high >= GAIN_MARGIN_SEARCH_MAX:
            return GAIN_MARGIN_SEARCH_MAX
        low, high = high, 2.0 * high
    for _ in range(GAIN_MARGIN_BISECTIONS):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return high


@dataclass(frozen=True)
class SweepRow:
    """One PD of the sweep: the damping asked for (``factor`` x open loop) and what it does.

    ``attenuation_db`` (dB, at the first mode), ``zeta1`` (realized first-mode damping) and
    ``gain_margin`` are None when it was not designed; ``error`` then says why.
    """

    factor: float
    attenuation_db: float | None = None
    zeta1: float | None = None
    gain_margin: float | None = None
    error: str | None = None

    @property
    def rated(self) -> bool:
        """Designed, stable, and keeping :data:`MIN_GAIN_MARGIN`."""
        return (
            self.attenuation_db is not None
            and self.gain_margin is not None
            and self.gain_margin >= MIN_GAIN_MARGIN
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "factor": self.factor,
            "attenuation_db": self.attenuation_db,
            "zeta1": self.zeta1,
            "gain_margin": self.gain_margin,
            "rated": self.rated,
            "error": self.error,
        }


@dataclass(frozen=True)
class PdSweep:
    """Result of :func:`pd_gain_sweep`: every row, the index of the best rated one (None when
    none is rated) and its design."""

    rows: tuple[SweepRow, ...]
    best: int | None
    design: ControllerDesign | None

    def as_dict(self) -> dict[str, Any]:
        return {
            "rows": [row.as_dict() for row in self.rows],
            "best_factor": None if self.best is None else self.rows[self.best].factor,
            "min_gain_margin": MIN_GAIN_MARGIN,
            "measure": "sine attenuation at the first mode (dB, sampled loop)",
        }


def pd_gain_sweep(
    plant: PlantModel,
    factors: Sequence[float] = PD_SWEEP_FACTORS,
    options: PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> PdSweep:
    """The PD rule on ``plant`` at each damping factor of ``factors`` (increasing order) with
    the other ``options`` (filter ratio, target mode) unchanged, and the best rated one.

    Each factor's PD is rated by :func:`sine_attenuation_db` at the plant's first mode
    (the design's target) and its :func:`gain_margin`. Along the rule's ray the gains grow with
    the factor and the gain margin falls, so the sweep stops at the first factor whose PD is
    refused or keeps less than :data:`MIN_GAIN_MARGIN`; the factors after it are listed with
    that reason.
    """
    factors = sorted(float(f) for f in factors)
    if not factors or any(not (math.isfinite(f) and f > 1.0) for f in factors):
        raise DesignError(f"the sweep's damping factors must be finite and > 1, got {factors}")
    base = options or PdOptions()
    delay = design_delay(plant, actuation_delay_s)
    rows: list[SweepRow] = []
    designs: list[ControllerDesign | None] = []
    stop: str | None = None
    for factor in factors:
        if stop is not None:
            rows.append(SweepRow(factor, error=f"not designed: {stop}"))
            designs.append(None)
            continue
        asked = replace(base, damping_factor=factor, damping_target=None, kp=None, kd=None)
        try:
            with np.errstate(all="ignore"):
                design = design_controller(plant, "pd", pd_options=asked, dt=dt, actuation_delay_s=delay)
        except DesignError as err:  # out of the rule's reach
            rows.append(SweepRow(factor, error=str(err)))
            designs.append(None)
            stop = f"the PD at x{factor:g} was refused"
            continue
        K = design.controller.matrices
        margin = gain_margin(plant, K, dt, delay)
        closed = design.summary["closed_loop_modes"][0]  # the design's own sampled loop
        row = SweepRow(
            factor,
            attenuation_db=sine_attenuation_db(plant, K, design.summary["target_hz"], dt, delay),
            zeta1=None if closed is None else float(closed["damping_ratio"]),
            gain_margin=margin,
        )
        rows.append(row)
        designs.append(design)
        if margin < MIN_GAIN_MARGIN:
            stop = f"the PD at x{factor:g} keeps a gain margin of only x{margin:.3g}"
    rated = [i for i, row in enumerate(rows) if row.rated]
    best = max(rated, key=lambda i: rows[i].attenuation_db or -math.inf) if rated else None
    return PdSweep(tuple(rows), best, None if best is None else designs[best])
