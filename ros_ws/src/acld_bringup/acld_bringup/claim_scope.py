"""Which claims a run's plan can decide (no rclpy here).

A subset run (``experiment --stacks paper --laws off,hinf``) does not run the sessions some
claims rest on. Those claims are not "session not run" failures of this run: the report lists
them once, apart, as outside this run's plan, with the options that would run them
(:func:`outside_plan`), and decides the claims inside the plan as usual.

:data:`NEEDS` says what each claim rests on: treatments, temperatures, session laws and
speaker signals of the closed-loop matrix, the identification sessions, the effort sessions.
A claim it does not name (the model-only rows: eq 18, the reduced controller's norm, the
stability-constrained PD) is inside every plan that designs anything.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from acld_bringup.labels import PD_EQUAL
from acld_core.contract import ACTIVE_TREATMENTS, CONTROLLER_OFF, DESIGN_TEMPERATURE_C, HOT_TEMPERATURE_C

#: The orders the options list their values in (the experiment's own).
LAW_ORDER = (CONTROLLER_OFF, PD_EQUAL, "hinf", "pd")
SIGNAL_ORDER = ("sine", "white")


@dataclass(frozen=True)
class Needs:
    """What one claim's evidence needs in a plan."""

    treatments: tuple[str, ...] = ()
    temperatures_c: tuple[float, ...] = ()
    laws: tuple[str, ...] = ()
    signals: tuple[str, ...] = ()
    identification: bool = False
    effort: bool = False


_ACLD_20C_WHITE = Needs(("acld",), (DESIGN_TEMPERATURE_C,), (CONTROLLER_OFF, PD_EQUAL, "hinf"), ("white",))
#: ``(beginning of the claim's text, its needs)``, for the claims of :mod:`acld_bringup.claims`.
NEEDS: tuple[tuple[str, Needs], ...] = (
    ("Damping of the first mode more than doubled", _ACLD_20C_WHITE),
    ("PD amplifies the second mode (spillover)", _ACLD_20C_WHITE),
    (
        "AC/PCLD at 50 C:",
        Needs(("acpcld",), (HOT_TEMPERATURE_C,), (CONTROLLER_OFF, "pd", "hinf"), ("sine",)),
    ),
    (
        "Figure 15:",
        Needs(("acpcld",), (DESIGN_TEMPERATURE_C,), (CONTROLLER_OFF, PD_EQUAL, "hinf", "pd"), ("sine",)),
    ),
    ("ACLD needs about half the control effort", Needs(ACTIVE_TREATMENTS, effort=True)),
    ("About 20 dB between ACLD and AC/PCLD", Needs(ACTIVE_TREATMENTS, identification=True)),
    ("H-infinity controller of order 13", Needs(ACTIVE_TREATMENTS, identification=True)),
    (
        "The paper's route:",
        Needs(("acld",), (DESIGN_TEMPERATURE_C,), (CONTROLLER_OFF,), ("white",), identification=True),
    ),
)


def needs_of(claim_text: str) -> Needs | None:
    """The needs of the claim whose text is ``claim_text`` (None: a claim of the model only)."""
    return next((needs for start, needs in NEEDS if claim_text.startswith(start)), None)


def _union(have: Sequence[Any], want: Sequence[Any], order: Sequence[Any]) -> list[Any]:
    both = set(have) | set(want)
    return [x for x in order if x in both] + sorted(x for x in both if x not in order)


def missing_options(needs: Needs, plan: Mapping[str, Any]) -> list[str]:
    """The options of ``experiment`` that would run what ``needs`` asks and ``plan`` (the
    manifest's) lacks; empty when the plan has it all."""
    out = []
    treatments = list(plan.get("treatments", ACTIVE_TREATMENTS))
    temperatures = [float(t) for t in plan.get("temperatures_c", (DESIGN_TEMPERATURE_C, HOT_TEMPERATURE_C))]
    laws = list(plan.get("laws", LAW_ORDER))
    signals = list(plan.get("signals", SIGNAL_ORDER))
    if not set(needs.treatments) <= set(treatments):
        out.append("--treatments " + ",".join(_union(treatments, needs.treatments, ACTIVE_TREATMENTS)))
    if not set(needs.temperatures_c) <= set(temperatures):
        values = sorted(set(temperatures) | set(needs.temperatures_c))
        out.append("--temperatures " + ",".join(f"{t:g}" for t in values))
    if not set(needs.laws) <= set(laws):
        out.append("--laws " + ",".join(_union(laws, needs.laws, LAW_ORDER)))
    if not set(needs.signals) <= set(signals):
        out.append("--signals " + ",".join(_union(signals, needs.signals, SIGNAL_ORDER)))
    if needs.identification and not plan.get("identification", True):
        out.append("without --no-identification")
    if needs.effort and not plan.get("effort", True):
        out.append("without --no-effort")
    return out


def outside_plan(
    claims: Sequence[Any], plan: Mapping[str, Any]
) -> tuple[list[Any], list[tuple[Any, list[str]]]]:
    """``(claims inside the plan, [(claim, options that would run it)] outside it)``; a claim
    outside is listed once (the first stack's), however many stacks the plan has."""
    inside, outside, seen = [], [], set()
    for claim in claims:
        needs = needs_of(claim.claim)
        options = missing_options(needs, plan) if needs is not None else []
        if not options:
            inside.append(claim)
        elif claim.claim not in seen:
            seen.add(claim.claim)
            outside.append((claim, options))
    return inside, outside


def outside_section(outside: Sequence[tuple[Any, list[str]]]) -> list[str]:
    """The report's list of the claims outside the run's plan (empty when there are none)."""
    if not outside:
        return []
    return [
        "## Claims outside this run's plan",
        "",
        "This run's plan does not include the sessions these rest on; they are not decided here. "
        "The options of `ros2 run acld_bringup experiment` that would run them:",
        "",
        "| claim | not in this run's plan: add |",
        "|---|---|",
        *(
            f"| {claim.claim} | {'; '.join(f'`{o}`' if o.startswith('--') else o for o in options)} |"
            for claim, options in outside
        ),  # fmt: skip
        "",
    ]
