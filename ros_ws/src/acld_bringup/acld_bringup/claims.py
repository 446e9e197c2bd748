"""The paper's claims judged on what this testbed measured (no rclpy here).

Each claim is judged on one stack from the session metrics (:mod:`acld_bringup.metrics`, with
their intervals) and from numbers computed on the designs and the twin's model
(:class:`Evidence`). A verdict is "agrees" or "does not agree" only when the 95 % interval of the
metric lies wholly on one side of the claim's threshold; otherwise "inconclusive" with the
reason (:mod:`acld_bringup.evidence`). Claims about loops are judged on the equal-damping pair:
the H-infinity design and the PD designed to the same 20 C first-mode damping (law ``pd_eq``);
the PD at its own best (the best of the design command's gain sweep, by the
sine attenuation at the first mode) is shown beside it. Where no stable PD of the PD rule reaches the
H-infinity damping (the design refuses the target and names the reachable maximum), the pair
does not exist and a claim judged on it is inconclusive with that reason
(:func:`unreachable_reason`): never a PD of another damping in its place. Comparisons between
sessions are paired (the same seeds and force; :func:`acld_bringup.metrics.paired_response_db`);
a loop with more of its samples at the voltage limit than the protocol's tolerance decides
nothing (:func:`saturated`). Rows the paper does not claim (the controller's order, the
reduced controller's weighted norm) are ``paper=False``: the report's observations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from acld_bringup.evidence import (
    MATERIAL_DB,
    Interval,
    Verdict,
    all_of,
    difference,
    ratio,
    side,
    threshold_verdict,
    within_verdict,
)
from acld_bringup.labels import PD_EFFORT, PD_EQUAL
from acld_bringup.metrics import SessionMetrics, paired_response_db
from acld_bringup.protocol import CLIPPED_FRACTION_TOLERANCE, clipped_fraction_ok
from acld_controller.study import GAP_BAND_DB
from acld_core.contract import ACTIVE_TREATMENTS, DESIGN_TEMPERATURE_C, HOT_TEMPERATURE_C

#: The paper's H-infinity controller order before reduction, and after.
PAPER_FULL_ORDER = 13
PAPER_REDUCED_ORDER = 2
#: The reduced controller keeps the weighted specification when its weighted closed-loop norm
#: is within this factor of the full controller's.
REDUCTION_TOLERANCE = 1.1
#: Below this signal-to-noise ratio (structural power / laser-noise power in the band) a band
#: is laser noise and a change in it proves nothing.
MIN_BAND_SNR = 1.0
NO_HINF_DESIGN = "no H-infinity design in this run (none made, or every one failed)"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and what this project measured for it on one stack."""

    claim: str
    stack: str
    measured: str
    verdict: Verdict
    values: dict[str, Any] = field(default_factory=dict)
    #: False for a check of this project's own that the paper does not claim (the report
    #: shows those in a table of observations).
    paper: bool = True

    @property
    def agrees(self) -> bool | None:
        return self.verdict.agrees


@dataclass
class Evidence:
    """What the claims of one stack need besides the session metrics.

    Attributes
    ----------
    designs : dict
        ``{design key: design JSON}`` of the successful designs (``stack-treatment-law`` and
        ``identified-stack-treatment-hinf``).
    robustness : dict
        ``{(treatment, law): [(temperature C, eq 18 margin, stable), ...]}`` over 10-60 C.
    constrained_pd : dict
        ``{treatment: {...}}`` from :func:`acld_bringup.protocol.stability_constrained_pd`.
    first_mode_gap_db : dict
        ``{"speaker" | "voltage": {"identified": Interval or None, "twin": float, "note": str,
        "why": str}}``: ACLD minus AC/PCLD peak gain at the first mode of the identified open
        loop's speaker -> tip and voltage -> tip transfer functions.
    failures : dict
        ``{design key or session name: reason}`` of what failed.
    refused : dict
        ``{design key: reason}`` of the PD designs to a damping target (``pd_eq``,
        ``pd_effort``) refused because no stable PD of the PD rule reaches the target
        (:func:`unreachable_reason`).
    """

    designs: dict[str, dict[str, Any]] = field(default_factory=dict)
    robustness: dict[tuple[str, str], list[tuple[float, float, bool]]] = field(default_factory=dict)
    constrained_pd: dict[str, dict[str, Any]] = field(default_factory=dict)
    first_mode_gap_db: dict[str, Any] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)


def unreachable_reason(key: str, result: Mapping[str, Any]) -> str | None:
    """Why the targeted PD design ``key`` (``stack-treatment-pd_eq`` or ``-pd_effort``) does not
    exist, from the design command's JSON on its refusal (``reachable_damping``: the highest
    first-mode damping a stable PD reaches at 20 C); None when ``result`` is no such refusal."""
    reachable = result.get("reachable_damping")
    if not isinstance(reachable, (int, float)) or not math.isfinite(reachable):
        return None
    source = "the ACLD H-infinity damping" if key.endswith(PD_EFFORT) else "the H-infinity damping"
    target = result.get("damping_target")
    asked = f" {target:.4f}" if isinstance(target, (int, float)) and math.isfinite(target) else ""
    return f"no stable PD of the PD rule reaches {source}{asked} (max zeta1 {reachable:.4f} at 20 C)"


def _absent(evidence: Evidence, stack: str, treatment: str, law: str = PD_EQUAL) -> str:
    """The refusal of the targeted PD design a claim's pair needs ("" when it was made or
    failed for another reason)."""
    return evidence.refused.get(f"{stack}-{treatment}-{law}", "")


def _find(sessions: Sequence[SessionMetrics], **match: Any) -> SessionMetrics | None:
    for s in sessions:
        if all(getattr(s, key) == value for key, value in match.items()):
            return s
    return None


def _loop(
    on: Sequence[SessionMetrics], treatment: str, temperature_c: float, law: str, signal: str
) -> SessionMetrics | None:
    """The closed-loop session of ``treatment`` at ``temperature_c`` (C) with ``law`` and speaker
    ``signal``, or None."""
    match = {"treatment": treatment, "temperature_c": temperature_c, "law": law, "signal": signal}
    return _find(on, kind="closed_loop", **match)


def _txt(item: Interval | float | None, spec: str = ".3g", unit: str = "") -> str:
    if item is None:
        return "missing"
    if isinstance(item, Interval):
        return item.text(spec, unit)
    if isinstance(item, float) and not math.isfinite(item):
        return "missing"
    return f"{item:{spec}}{unit}"


def _why(session: SessionMetrics | None, field_name: str, what: str, absent: str = "") -> str:
    """Why ``session``'s ``field_name`` is missing; ``absent``: why the session does not exist."""
    if session is None:
        return absent or f"{what}: session not run"
    note = session.notes.get(field_name) or session.notes.get(field_name.split("_")[0] + "_mode")
    return f"{what}: {note}" if note else f"{what}: not computed"


def saturated(session: SessionMetrics | None, label: str) -> str:
    """Why a session's loop is not the linear loop a claim is about ("" when it is): more of its
    samples at the voltage limit than the protocol's tolerance
    (:func:`acld_bringup.protocol.clipped_fraction_ok`), or no limit known to count them."""
    if session is None:
        return ""
    if session.saturation_count is None:
        return f"{label}: saturation unknown (the session's parameters hold no voltage_limit_v)"
    if not clipped_fraction_ok(session.saturation_count, session.samples):
        return (
            f"{label}: the loop saturated ({session.saturation_count} of {session.samples} samples at "
            f"the voltage limit, more than {CLIPPED_FRACTION_TOLERANCE:g} of them)"
        )
    return ""


def linear(value: Interval | None, why: str, *checks: str) -> tuple[Interval | None, str]:
    """``value`` unless a check found the loop saturated (then None and that reason)."""
    problems = [c for c in checks if c]
    return (None, "; ".join(problems)) if problems else (value, why)


def _gated(value_why: tuple[Interval | None, str], threshold: float, above: bool, what: str) -> Verdict:
    return threshold_verdict(value_why[0], threshold, above, what, value_why[1])


def damping_gain(
    ol: SessionMetrics | None, cl: SessionMetrics | None, label: str, absent: str = ""
) -> tuple[Interval | None, str]:
    """Closed-loop over open-loop first-mode damping with its interval, or the reason it is
    missing (``absent``: why the closed-loop session does not exist)."""
    if cl is None and absent:
        return None, absent
    if ol is None or ol.first_mode_damping is None:
        return None, _why(ol, "first_mode", f"open loop ({label})")
    if cl is None or cl.first_mode_damping is None:
        return None, _why(cl, "first_mode", label)
    return linear(ratio(cl.first_mode_damping, ol.first_mode_damping), "", saturated(cl, label))


def _design_result(evidence: Evidence, key: str) -> dict[str, Any] | None:
    return evidence.designs.get(key)


def evaluate_claims(sessions: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> list[Claim]:
    """The paper's claims evaluated on the sessions of one ``stack`` (references attached)."""
    on = [s for s in sessions if s.stack == stack]
    claims = [
        _damping_doubled(on, stack, evidence),
        _spillover(on, stack, evidence),
        _hot_acpcld(on, stack, evidence),
        _figure15(on, stack, evidence),
        _effort(on, stack, evidence),
        _gap(stack, evidence, "speaker"),
        _gap(stack, evidence, "voltage"),
        _orders(stack, evidence),
        _reduction(stack, evidence),
        _robustness(stack, evidence),
        _constrained_pd(stack, evidence),
        _design_route(on, stack, evidence),
    ]
    return claims


def _damping_doubled(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    ol = _loop(on, "acld", DESIGN_TEMPERATURE_C, "off", "white")
    parts, verdicts, values = [], [], {}
    for law, label in ((PD_EQUAL, "PD (equal damping)"), ("hinf", "H-infinity")):
        cl = _loop(on, "acld", DESIGN_TEMPERATURE_C, law, "white")
        absent = _absent(evidence, stack, "acld") if law == PD_EQUAL else ""
        gain, why = damping_gain(ol, cl, label, absent)
        values[f"{law}_damping_gain"] = gain.as_dict() if gain else None
        verdicts.append(threshold_verdict(gain, 2.0, True, f"{label} zeta1 / open loop", why))
        parts.append(
            f"{label}: zeta1 {_txt(ol.first_mode_damping if ol else None, '.4f')} -> "
            f"{_txt(cl.first_mode_damping if cl else None, '.4f')}, x{_txt(gain, '.2f')} "
            "(model-free: FRF peak at mode 1 lower by "
            f"{_txt(cl.peak_reduction_db if cl else None, '+.1f', ' dB')})"
        )
    own = _loop(on, "acld", DESIGN_TEMPERATURE_C, "pd", "white")
    gain, _ = damping_gain(ol, own, "PD (own best)")
    parts.append(f"beside it, PD at its own best: x{_txt(gain, '.2f')}")
    return Claim(
        "Damping of the first mode more than doubled at 20 C by both controllers (ACLD)",
        stack,
        "; ".join(parts),
        all_of(verdicts, "95 % interval of each closed-loop / open-loop zeta1 ratio wholly > 2"),
        values,
    )


#: Mode-2 damping counts as lost when the closed-loop / open-loop zeta2 interval lies below this.
DAMPING_LOSS = 0.8


def _amplifies(
    ol: SessionMetrics | None, cl: SessionMetrics | None, label: str, absent: str = ""
) -> tuple[bool | None, str, Interval | None]:
    """Whether ``cl``'s loop amplifies mode 2 against open loop, decided by either metric: its
    mode-2 band louder (interval wholly > +1 dB) or its zeta2 lost (ratio wholly < 0.8); not
    amplified only when the band is wholly < +1 dB and the zeta2 ratio wholly > 0.8 (a missing
    ratio decides nothing). (decision, reason, ratio);
    ``absent``: why the session does not exist."""
    if cl is None:
        return None, _why(cl, "", label, absent), None
    problem = saturated(cl, label)
    if problem:
        return None, problem, None
    change = cl.mode2_change_db
    loss = None
    if ol is not None and ol.second_mode_damping is not None and cl.second_mode_damping is not None:
        loss = ratio(cl.second_mode_damping, ol.second_mode_damping)
    louder = side(change, MATERIAL_DB) if change is not None else 0
    lost = side(loss, DAMPING_LOSS) if loss is not None else 0
    if louder > 0 or lost < 0:
        return True, "", loss
    if louder < 0 and lost > 0:
        return False, "", loss
    parts = []
    if loss is None:
        parts.append(
            f"{label}'s zeta2 ratio not computed (mode 2 not identified with an interval in both sessions)"
        )
    if change is None:
        parts.append(f"{label}'s mode-2 change not computed")
    elif louder == 0:
        parts.append(
            f"the interval of {label}'s mode-2 change [{change.low:+.2g}, {change.high:+.2g}] dB holds +1 dB"
        )
    if loss is not None and lost == 0:
        parts.append(f"its zeta2 ratio [{loss.low:.2g}, {loss.high:.2g}] holds {DAMPING_LOSS:g}")
    return None, "; ".join(parts), loss


def _spillover(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    ol = _loop(on, "acld", DESIGN_TEMPERATURE_C, "off", "white")
    pd = _loop(on, "acld", DESIGN_TEMPERATURE_C, PD_EQUAL, "white")
    hinf = _loop(on, "acld", DESIGN_TEMPERATURE_C, "hinf", "white")
    own = _loop(on, "acld", DESIGN_TEMPERATURE_C, "pd", "white")
    centre = ol.band_centres_hz[1] if ol and ol.band_centres_hz else None
    snr = ol.second_band_snr if ol else None
    gate = (
        f"open-loop mode-2 band (twin's f2 +-15 %) SNR over laser noise >= {MIN_BAND_SNR:g}; a loop "
        f"amplifies mode 2 when its band change is wholly > +{MATERIAL_DB:g} dB or its zeta2 / open-loop "
        f"zeta2 is wholly < {DAMPING_LOSS:g}, and does not when the change is wholly < "
        f"+{MATERIAL_DB:g} dB and its zeta2 ratio is wholly > {DAMPING_LOSS:g}"
    )
    pd_says, pd_why, pd_loss = _amplifies(ol, pd, "PD", _absent(evidence, stack, "acld"))
    hinf_says, hinf_why, hinf_loss = _amplifies(ol, hinf, "H-infinity")
    measured = (
        f"mode-2 band at {_txt(centre, '.1f', ' Hz')} (ACLD, 20 C, white), open-loop SNR {_txt(snr, '.2g')}: "
        f"PD (equal damping) {_txt(pd.mode2_change_db if pd else None, '+.1f', ' dB')}, "
        f"H-infinity {_txt(hinf.mode2_change_db if hinf else None, '+.1f', ' dB')}; "
        f"PD at its own best {_txt(own.mode2_change_db if own else None, '+.1f', ' dB')}; model-free FRF "
        f"peak at mode 2: PD (equal damping) {_txt(pd.mode2_peak_change_db if pd else None, '+.1f', ' dB')}, "
        f"H-infinity {_txt(hinf.mode2_peak_change_db if hinf else None, '+.1f', ' dB')}; "
        f"zeta2 open loop {_txt(ol.second_mode_damping if ol else None, '.4f')}, "
        f"PD (equal damping) {_txt(pd.second_mode_damping if pd else None, '.4f')} "
        f"(x{_txt(pd_loss, '.2f')}), "
        f"H-infinity {_txt(hinf.second_mode_damping if hinf else None, '.4f')}"
    )
    if snr is None or snr < MIN_BAND_SNR:
        why = (
            f"the open-loop mode-2 band is laser noise (SNR {snr:.2g} < {MIN_BAND_SNR:g})"
            if snr is not None
            else _why(ol, "second_band_snr", "open-loop mode-2 band SNR")
        )
        verdict = Verdict(None, gate, why)
    else:
        verdict = all_of(
            [
                Verdict(pd_says, "", pd_why),
                Verdict(None if hinf_says is None else not hinf_says, "", hinf_why),
            ],
            gate,
        )
    return Claim(
        "PD amplifies the second mode (spillover), H-infinity does not",
        stack,
        measured,
        verdict,
        {
            "pd_eq_mode2_change_db": pd.mode2_change_db.as_dict() if pd and pd.mode2_change_db else None,
            "hinf_mode2_change_db": hinf.mode2_change_db.as_dict() if hinf and hinf.mode2_change_db else None,
            "pd_eq_zeta2_ratio": pd_loss.as_dict() if pd_loss else None,
            "open_loop_mode2_snr": snr,
        },
    )


def _hot_acpcld(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    # The paper's PD: tuned at 20 C (the best of the gain sweep), run at 50 C; the equal-damping
    # PD beside it.
    pd = _loop(on, "acpcld", HOT_TEMPERATURE_C, "pd", "sine")
    eq = _loop(on, "acpcld", HOT_TEMPERATURE_C, PD_EQUAL, "sine")
    hinf = _loop(on, "acpcld", HOT_TEMPERATURE_C, "hinf", "sine")
    wpd = _loop(on, "acpcld", HOT_TEMPERATURE_C, "pd", "white")
    whinf = _loop(on, "acpcld", HOT_TEMPERATURE_C, "hinf", "white")
    a_pd = pd.attenuation_db if pd else None
    a_eq = eq.attenuation_db if eq else None
    a_hinf = hinf.attenuation_db if hinf else None
    verdict = all_of(
        [
            _gated(
                linear(a_pd, _why(pd, "attenuation_db", "PD (tuned at 20 C) sine"), saturated(pd, "PD")),
                0.0,
                False,
                "PD's attenuation (dB)",
            ),
            _gated(
                linear(
                    a_hinf, _why(hinf, "attenuation_db", "H-infinity sine"), saturated(hinf, "H-infinity")
                ),
                0.0,
                True,
                "H-infinity's attenuation (dB)",
            ),
        ],
        "sine at the first mode: the 20 C-tuned PD's attenuation wholly < 0 dB and H-infinity's "
        "wholly > 0 dB",
    )
    return Claim(
        "AC/PCLD at 50 C: PD (tuned at 20 C) worse than open loop while H-infinity keeps attenuating",
        stack,
        "first-mode attenuation vs open loop (positive = quieter, paired, per unit force), sine: PD "
        f"tuned at 20 C (best of the gain sweep) {_txt(a_pd, '+.1f', ' dB')}, H-infinity "
        f"{_txt(a_hinf, '+.1f', ' dB')}; "
        f"beside them, PD at H-infinity's damping {_txt(a_eq, '+.1f', ' dB')}; white (mode-1 band): PD "
        f"{_txt(wpd.attenuation_db if wpd else None, '+.1f', ' dB')}, H-infinity "
        f"{_txt(whinf.attenuation_db if whinf else None, '+.1f', ' dB')}",
        verdict,
        {
            "sine_pd_db": a_pd.as_dict() if a_pd else None,
            "sine_pd_eq_db": a_eq.as_dict() if a_eq else None,
            "sine_hinf_db": a_hinf.as_dict() if a_hinf else None,
        },
    )


def hinf_minus_pd_db(
    hinf: SessionMetrics | None, pd: SessionMetrics | None, label: str, absent: str = ""
) -> tuple[Interval | None, str]:
    """H-infinity's sine attenuation minus ``pd``'s (dB), paired segment by segment on the same
    force (:func:`acld_bringup.metrics.paired_response_db`; the two attenuations' difference
    in quadrature where segments are missing), or why it is missing."""
    if pd is None or pd.attenuation_db is None:
        return None, _why(pd, "attenuation_db", f"{label} sine attenuation", absent)
    if hinf is None or hinf.attenuation_db is None:
        return None, _why(hinf, "attenuation_db", "H-infinity sine attenuation")
    diff = paired_response_db(pd, hinf, "tone") or difference(hinf.attenuation_db, pd.attenuation_db)
    return linear(diff, "", saturated(hinf, "H-infinity"), saturated(pd, label))


def _figure15(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    eq = _loop(on, "acpcld", DESIGN_TEMPERATURE_C, PD_EQUAL, "sine")
    hinf = _loop(on, "acpcld", DESIGN_TEMPERATURE_C, "hinf", "sine")
    own = _loop(on, "acpcld", DESIGN_TEMPERATURE_C, "pd", "sine")
    verdicts, values, parts = [], {}, []
    for law, label, pd, absent in (
        (PD_EQUAL, "PD (equal damping)", eq, _absent(evidence, stack, "acpcld")),
        ("pd", "PD (best of the gain sweep)", own, ""),
    ):
        diff, why = hinf_minus_pd_db(hinf, pd, label, absent)
        values[f"{law}_difference_db"] = diff.as_dict() if diff else None
        verdicts.append(_gated((diff, why), MATERIAL_DB, True, f"H-infinity minus {label} attenuation (dB)"))
        parts.append(
            f"{label} {_txt(pd.attenuation_db if pd else None, '+.1f', ' dB')}, H-infinity minus it "
            f"{_txt(diff, '+.1f', ' dB')}"
        )
    return Claim(
        "Figure 15: AC/PCLD at 20 C, H-infinity attenuates the first mode more than PD",
        stack,
        f"sine at the first mode, attenuation vs open loop (paired, per unit force): H-infinity "
        f"{_txt(hinf.attenuation_db if hinf else None, '+.1f', ' dB')}; " + "; ".join(parts),
        all_of(
            verdicts,
            f"95 % interval of H-infinity's minus each PD's attenuation (paired) wholly > "
            f"{MATERIAL_DB:g} dB: against the PD at equal damping and against the best PD of the gain sweep",
        ),
        values,
    )


def _effort(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    def pair(label: str) -> tuple[Interval | None, str, str]:
        acld = _find(on, kind="effort", treatment="acld", law=label)
        acpcld = _find(on, kind="effort", treatment="acpcld", law=label)
        refusals = [
            f"{name}: {why}"
            for name, t, session, design in (
                ("ACLD", "acld", acld, PD_EQUAL),
                ("AC/PCLD", "acpcld", acpcld, PD_EFFORT),
            )
            if session is None and label == PD_EFFORT and (why := _absent(evidence, stack, t, design))
        ]
        if refusals:
            return None, "", "; ".join(refusals)
        if acld is None or acpcld is None:
            missing = [t for t, s in (("ACLD", acld), ("AC/PCLD", acpcld)) if s is None]
            return None, "", f"effort session of {' and '.join(missing)} not run"
        if not (acpcld.voltage_rms_v > 0 and acld.voltage_rms_v > 0):
            return None, "", "a loop put out no voltage"
        problem = saturated(acld, "ACLD") or saturated(acpcld, "AC/PCLD")
        if problem:
            return None, "", f"{problem}: the loops are then not linear"
        # Noise-free, deterministic sessions: the ratio is exact (an interval of zero width).
        value = acld.voltage_rms_v / acpcld.voltage_rms_v
        text = f"{acld.voltage_rms_v:.3g} V / {acpcld.voltage_rms_v:.3g} V = {value:.2f}"
        return Interval.from_log(value, 1e-12), text, ""

    eq, eq_text, eq_why = pair(PD_EFFORT)
    own, own_text, own_why = pair("hinf")
    target = (_design_result(evidence, f"{stack}-acld-hinf") or {}).get("closed_loop_modes", [None])[0]
    zeta = target.get("damping_ratio") if target else None
    return Claim(
        "ACLD needs about half the control effort of AC/PCLD (same impulse into the controller)",
        stack,
        f"voltage RMS ACLD / AC-PCLD at equal damping (PD loops designed to zeta1 {_txt(zeta, '.4f')}): "
        f"{eq_text or f'missing ({eq_why})'}; H-infinity at its own best: "
        f"{own_text or f'missing ({own_why})'}",
        within_verdict(
            eq,
            0.3,
            0.7,
            "the RMS ratio at equal damping (noise-free sessions: exact)",
            eq_why or "no ratio",
        ),
        {"equal_damping_rms_ratio": eq.value if eq else None, "hinf_rms_ratio": own.value if own else None},
    )


def _gap(stack: str, evidence: Evidence, path: str) -> Claim:
    """The 20 dB row on the identified open loop's ``path``: ``speaker`` (the paper's Figure 9,
    speaker -> laser) or ``voltage`` (tip / voltage, shown second)."""
    gap = evidence.first_mode_gap_db.get(path) or {}
    identified = gap.get("identified")
    twin = gap.get("twin")
    what = "speaker -> laser, Figure 9" if path == "speaker" else "tip / voltage, beside Figure 9"
    return Claim(
        f"About 20 dB between ACLD and AC/PCLD at the first mode ({what}; identified open loop)",
        stack,
        f"ACLD minus AC/PCLD peak gain at the first mode: identified {_txt(identified, '+.1f', ' dB')}, "
        f"twin {_txt(twin, '+.1f', ' dB')}" + (f" ({gap['note']})" if gap.get("note") else ""),
        within_verdict(
            identified,
            *GAP_BAND_DB,
            "the identified gap (dB; interval from the two first-mode damping intervals)",
            gap.get("why", "identified plants missing"),
        ),
        {"identified_db": identified.as_dict() if identified else None, "twin_db": twin, "path": path},
    )


def _orders(stack: str, evidence: Evidence) -> Claim:
    parts, exact = [], []
    for key in (f"{stack}-acld-hinf", f"{stack}-acpcld-hinf", f"identified-{stack}-acld-hinf"):
        result = _design_result(evidence, key)
        if result is None:
            parts.append(f"{key}: {evidence.failures.get(key, 'not designed')}")
            continue
        full, reduced = result.get("full_order"), result.get("reduced_order")
        parts.append(f"{key}: full {full}, reduced {reduced}")
        exact.append(full == PAPER_FULL_ORDER and reduced == PAPER_REDUCED_ORDER)
    gate = (
        f"orders are integers (exact): full {PAPER_FULL_ORDER} and reduced {PAPER_REDUCED_ORDER} "
        "in every design"
    )
    return Claim(
        "H-infinity controller of order 13, reduced to order 2 (Schur balanced reduction)",
        stack,
        "; ".join(parts),
        all_of([Verdict(e, "") for e in exact], gate, NO_HINF_DESIGN),
        paper=False,
    )


def _reduction(stack: str, evidence: Evidence) -> Claim:
    parts, factors = [], []
    for treatment in ACTIVE_TREATMENTS:
        result = _design_result(evidence, f"{stack}-{treatment}-hinf")
        if result is None:
            continue
        full, reduced = result.get("gamma_full_plant"), result.get("gamma_reduced")
        if full and reduced:
            factors.append(reduced / full)
            parts.append(
                f"{treatment}: weighted norm {reduced:.3g} (order {result.get('reduced_order')}) vs "
                f"{full:.3g} (full order {result.get('full_order')}), x{reduced / full:.2f}"
            )
    gate = (
        f"weighted closed-loop norm of the reduced controller <= {REDUCTION_TOLERANCE:g} x the full "
        "one's (exact)"
    )
    verdict = all_of([Verdict(f <= REDUCTION_TOLERANCE, "") for f in factors], gate, NO_HINF_DESIGN)
    if not factors:
        summary = "designs missing"
    else:
        worst = max(factors)
        summary = "; ".join(parts) + (
            f": the order-{PAPER_REDUCED_ORDER} controller violates the weighted specification "
            f"{min(factors):.1f}-{worst:.1f}x its full design"
            if worst > REDUCTION_TOLERANCE
            else ""
        )
    return Claim(
        "The reduced (order 2) controller keeps the H-infinity design's weighted specification",
        stack,
        summary,
        verdict,
        {"norm_factors": factors},
        paper=False,
    )


def _robustness(stack: str, evidence: Evidence) -> Claim:
    parts, verdicts = [], []
    for treatment in ACTIVE_TREATMENTS:
        for law, label in (("hinf", "H-infinity"), (PD_EQUAL, "PD (equal damping)"), ("pd", "PD (own best)")):
            rows = evidence.robustness.get((treatment, law))
            if not rows:
                continue
            worst = min(rows, key=lambda r: r[1])
            unstable = [f"{t:g}" for t, _, stable in rows if not stable]
            parts.append(
                f"{treatment} {label}: lowest margin {worst[1]:.2g} at {worst[0]:g} C"
                + (f", unstable at {', '.join(unstable)} C" if unstable else "")
            )
            if law == "hinf":
                verdicts.append(Verdict(min(r[1] for r in rows) > 1.0, ""))
    gate = (
        "eq 18 margin (bound / actual multiplicative uncertainty) > 1 at every temperature, 10-60 C "
        "(model, exact)"
    )
    return Claim(
        "Figure 13: the H-infinity loop is guaranteed stable from 10 to 60 C (eq 18)",
        stack,
        "; ".join(parts) or "no design assessed",
        all_of(verdicts, gate, "no H-infinity design assessed (the model step did not run or failed)"),
        {f"{t}-{law}": rows for (t, law), rows in evidence.robustness.items()},
    )


def _constrained_pd(stack: str, evidence: Evidence) -> Claim:
    parts, verdicts = [], []
    for treatment in ACTIVE_TREATMENTS:
        found = evidence.constrained_pd.get(treatment)
        if not found:
            continue
        if found.get("error"):
            parts.append(f"{treatment}: {found['error']}")
            continue
        gain = found["damping_20c"] / found["open_loop_damping"]
        reachable = (found.get("reachable") or {}).get("damping")
        top = "the H-infinity damping" if reachable is None else "the highest damping a stable PD reaches"
        parts.append(
            f"{treatment}: the highest-damping PD stable at every temperature reaches zeta1 "
            f"{found['damping_20c']:.4f} at 20 C (open loop {found['open_loop_damping']:.4f}, x{gain:.2f}; "
            f"H-infinity {found['hinf_damping']:.4f})"
            + (
                ""
                if reachable is None
                else f"; no stable PD of the rule reaches the H-infinity damping at 20 C: scaled from "
                f"the highest it reaches, zeta1 {reachable:.4f}"
            )
            + ("" if found["bounded"] else f"; no PD up to {top} is unstable anywhere")
        )
        verdicts.append(Verdict(gain < 2.0, ""))
    gate = (
        "zeta1 gain at 20 C of the stable-over-10-60-C PD < 2 (model, exact; bisection on the scale of "
        "the equal-damping PD's gains, or of the highest-damping stable PD's where none reaches it)"
    )
    return Claim(
        "Conclusion: a PD constrained to be stable over 10-60 C does little (does not double zeta1)",
        stack,
        "; ".join(parts) or "no stability-constrained PD computed",
        all_of(verdicts, gate, "not computed (no equal-damping PD design, or the model step failed)"),
        {t: dict(v) for t, v in evidence.constrained_pd.items()},
    )


def _design_route(on: Sequence[SessionMetrics], stack: str, evidence: Evidence) -> Claim:
    key = f"identified-{stack}-acld-hinf"
    result = _design_result(evidence, key)
    ol = _loop(on, "acld", DESIGN_TEMPERATURE_C, "off", "white")
    run = _find(on, kind="redesign", treatment="acld")
    gain, why = damping_gain(ol, run, "identified-plant H-infinity on the twin")
    if result is None:
        why = f"design from the identified plant: {evidence.failures.get(key, 'not made')}"
    order = (
        f"full order {result.get('full_order')} (paper {PAPER_FULL_ORDER}), "
        f"reduced {result.get('reduced_order')}"
        if result
        else "no design"
    )
    return Claim(
        "The paper's route: H-infinity designed from the ERA-identified plant damps the beam (x2 zeta1)",
        stack,
        f"{order}; on the twin (ACLD, 20 C, white): zeta1 "
        f"{_txt(ol.first_mode_damping if ol else None, '.4f')} -> "
        f"{_txt(run.first_mode_damping if run else None, '.4f')}, x{_txt(gain, '.2f')}",
        threshold_verdict(gain, 2.0, True, "the twin's zeta1 gain with the identified-plant design", why),
        {
            "damping_gain": gain.as_dict() if gain else None,
            "full_order": result.get("full_order") if result else None,
        },
    )


def claims_by_stack(claims: Sequence[Claim]) -> Mapping[str, list[Claim]]:
    out: dict[str, list[Claim]] = {}
    for claim in claims:
        out.setdefault(claim.stack, []).append(claim)
    return out
