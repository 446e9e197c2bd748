"""The claims' gates on metrics and model numbers whose truth is set here."""

from __future__ import annotations

import pytest

from acld_bringup import claims as cl
from acld_bringup import metrics as mx
from acld_bringup.evidence import Interval


def _session(name, law, signal="white", kind="closed_loop", treatment="acld", temperature=20.0):
    session = mx.SessionMetrics(name, kind, treatment, temperature, "paper", law, signal, 20.0, 4000)
    session.saturation_count = 0  # counted against a known limit: no sample at it
    return session


def _by_claim(claims):
    return {c.claim.split(":")[0].split(" (")[0]: c for c in claims}


def _claims(sessions, evidence=None):
    return _by_claim(cl.evaluate_claims(sessions, "paper", evidence or cl.Evidence()))


def test_damping_doubled_is_decided_on_the_equal_damping_pair_and_its_intervals():
    ol, pd_eq, hinf = _session("ol", "off"), _session("eq", "pd_eq"), _session("h", "hinf")
    ol.first_mode_damping = Interval.from_log(0.02, 0.05)
    pd_eq.first_mode_damping = Interval.from_log(0.09, 0.05)
    hinf.first_mode_damping = Interval.from_log(0.09, 0.05)
    claim = _claims([ol, pd_eq, hinf])[
        "Damping of the first mode more than doubled at 20 C by both controllers"
    ]
    assert claim.verdict.text() == "agrees"
    # A loop at its voltage limit is not the linear loop the claim is about: more than the
    # protocol's tolerance (1e-3 of the 4000 samples) at the limit.
    hinf.saturation_count = 3
    claim = _claims([ol, pd_eq, hinf])[
        "Damping of the first mode more than doubled at 20 C by both controllers"
    ]
    assert claim.verdict.text() == "agrees"  # 3 of 4000: within the tolerance
    hinf.saturation_count = 5
    claim = _claims([ol, pd_eq, hinf])[
        "Damping of the first mode more than doubled at 20 C by both controllers"
    ]
    assert claim.verdict.agrees is None and "saturated (5 of 4000 samples" in claim.verdict.reason
    hinf.saturation_count = 0
    # A wide interval on one law: the pair does not decide.
    pd_eq.first_mode_damping = Interval.from_log(0.05, 0.5)
    claim = _claims([ol, pd_eq, hinf])[
        "Damping of the first mode more than doubled at 20 C by both controllers"
    ]
    assert claim.verdict.agrees is None and "holds 2" in claim.verdict.reason
    # The PD at its own best is shown, never judged: without the equal-damping PD, inconclusive.
    own = _session("own", "pd")
    own.first_mode_damping = Interval.from_log(0.09, 0.05)
    claim = _claims([ol, own, hinf])[
        "Damping of the first mode more than doubled at 20 C by both controllers"
    ]
    assert claim.verdict.agrees is None and "session not run" in claim.verdict.reason


def test_spillover_in_a_band_of_laser_noise_proves_nothing():
    ol, pd_eq, hinf = _session("ol", "off"), _session("eq", "pd_eq"), _session("h", "hinf")
    ol.band_centres_hz = [6.6, 46.8]
    pd_eq.mode2_change_db = Interval.from_linear(4.0, 0.5)
    hinf.mode2_change_db = Interval.from_linear(0.0, 0.5)
    # zeta2 of each loop at open loop's, +-10 %: its ratio [0.87, 1.15] decidedly not lost.
    for session in (ol, pd_eq, hinf):
        session.second_mode_damping = Interval.from_log(0.027, 0.1)
    ol.second_band_snr = 0.4
    claim = _claims([ol, pd_eq, hinf])["PD amplifies the second mode"]
    assert claim.verdict.agrees is None and "laser noise (SNR 0.4 < 1)" in claim.verdict.reason
    ol.second_band_snr = 5.0
    assert _claims([ol, pd_eq, hinf])["PD amplifies the second mode"].verdict.text() == "agrees"
    pd_eq.mode2_change_db = Interval.from_linear(0.0, 0.5)
    assert _claims([ol, pd_eq, hinf])["PD amplifies the second mode"].verdict.text() == "does not agree"
    # The band unchanged within its interval but zeta2 halved, decidedly: the PD amplifies mode 2.
    pd_eq.mode2_change_db = Interval.from_linear(0.8, 0.5)
    ol.second_mode_damping = Interval.from_log(0.027, 0.1)
    pd_eq.second_mode_damping = Interval.from_log(0.0135, 0.1)
    assert _claims([ol, pd_eq, hinf])["PD amplifies the second mode"].verdict.text() == "agrees"
    # H-infinity's change straddling +1 dB leaves its part, and the claim, undecided.
    hinf.mode2_change_db = Interval.from_linear(0.0, 1.2)
    claim = _claims([ol, pd_eq, hinf])["PD amplifies the second mode"]
    assert claim.verdict.agrees is None and "H-infinity's mode-2 change" in claim.verdict.reason
    # A quiet band alone does not show that H-infinity keeps mode 2: its zeta2 must be known too.
    hinf.mode2_change_db = Interval.from_linear(0.0, 0.5)
    assert _claims([ol, pd_eq, hinf])["PD amplifies the second mode"].verdict.text() == "agrees"
    hinf.second_mode_damping = None
    claim = _claims([ol, pd_eq, hinf])["PD amplifies the second mode"]
    assert claim.verdict.agrees is None and "H-infinity's zeta2 ratio not computed" in claim.verdict.reason


def test_a_loop_whose_saturation_was_not_counted_decides_nothing():
    pd = _session("pd", "pd", "sine", treatment="acpcld", temperature=50.0)
    hinf = _session("h", "hinf", "sine", treatment="acpcld", temperature=50.0)
    pd.attenuation_db, hinf.attenuation_db = Interval.from_linear(-3.0, 0.5), Interval.from_linear(5.0, 0.5)
    pd.saturation_count = None
    claim = _claims([pd, hinf])["AC/PCLD at 50 C"]
    assert claim.verdict.agrees is None and "saturation unknown" in claim.verdict.reason


def test_a_saturated_loop_decides_nothing_at_50_c():
    """Judged on the PD tuned at 20 C by the rule (the paper's), run at 50 C; the PD at the
    H-infinity damping is shown beside it and decides nothing."""
    pd = _session("pd", "pd", "sine", treatment="acpcld", temperature=50.0)
    eq = _session("eq", "pd_eq", "sine", treatment="acpcld", temperature=50.0)
    hinf = _session("h", "hinf", "sine", treatment="acpcld", temperature=50.0)
    pd.attenuation_db, hinf.attenuation_db = Interval.from_linear(-3.0, 0.5), Interval.from_linear(5.0, 0.5)
    eq.attenuation_db = Interval.from_linear(4.0, 0.5)
    claim = _claims([pd, eq, hinf])["AC/PCLD at 50 C"]
    assert claim.verdict.text() == "agrees" and "at H-infinity's damping +4.0 dB" in claim.measured
    pd.saturation_count = 502
    claim = _claims([pd, hinf])["AC/PCLD at 50 C"]
    assert (
        claim.verdict.agrees is None and "PD: the loop saturated (502 of 4000 samples" in claim.verdict.reason
    )


def test_effort_at_equal_damping_on_noise_free_sessions():
    sessions = []
    for treatment, volts in (("acld", 1.0), ("acpcld", 2.0)):
        for law in ("pd_effort", "hinf"):
            s = _session(f"{treatment}-{law}", law, "off", "effort", treatment)
            s.voltage_rms_v, s.saturation_count = volts * (3.0 if law == "hinf" else 1.0), 0
            sessions.append(s)
    claim = _claims(sessions)["ACLD needs about half the control effort of AC/PCLD"]
    assert claim.verdict.text() == "agrees" and claim.values["equal_damping_rms_ratio"] == pytest.approx(0.5)
    sessions[2].saturation_count = 40  # AC/PCLD's equal-damping loop saturated: not linear
    claim = _claims(sessions)["ACLD needs about half the control effort of AC/PCLD"]
    assert claim.verdict.agrees is None and "saturated" in claim.verdict.reason
    # The H-infinity pair shown beside it, absent: the row says why, not just "missing".
    sessions[2].saturation_count = 0
    without = [s for s in sessions if not (s.law == "hinf" and s.treatment == "acpcld")]
    claim = _claims(without)["ACLD needs about half the control effort of AC/PCLD"]
    assert claim.verdict.text() == "agrees"
    assert "H-infinity at its own best: missing (effort session of AC/PCLD not run)" in claim.measured


def test_model_rows_state_orders_norms_margins_and_the_constrained_pd():
    designs = {
        "paper-acld-hinf": {
            "full_order": 20,
            "reduced_order": 2,
            "gamma_full_plant": 1.0,
            "gamma_reduced": 7.8,
            "closed_loop_modes": [{"frequency_hz": 6.6, "damping_ratio": 0.11}],
        },
        "paper-acpcld-hinf": {
            "full_order": 20,
            "reduced_order": 2,
            "gamma_full_plant": 1.0,
            "gamma_reduced": 5.7,
        },
        "identified-paper-acld-hinf": {"full_order": 16, "reduced_order": 2},
    }
    evidence = cl.Evidence(
        designs=designs,
        robustness={
            ("acld", "hinf"): [(10.0, 3.0, True), (60.0, 1.5, True)],
            ("acld", "pd_eq"): [(10.0, 0.5, True), (60.0, 0.2, False)],
        },
        constrained_pd={
            "acld": {
                "scale": 0.3,
                "bounded": True,
                "unstable_at": [60.0],
                "damping_20c": 0.03,
                "open_loop_damping": 0.02,
                "hinf_damping": 0.11,
            }
        },
    )
    claims = _claims([], evidence)
    orders = claims["H-infinity controller of order 13, reduced to order 2"]
    assert (
        orders.verdict.text() == "does not agree" and "identified-paper-acld-hinf: full 16" in orders.measured
    )
    reduction = claims["The reduced"]
    assert reduction.verdict.text() == "does not agree"
    assert "violates the weighted specification 5.7-7.8x its full design" in reduction.measured
    robust = claims["Figure 13"]
    assert robust.verdict.text() == "agrees" and "unstable at 60 C" in robust.measured
    constrained = claims["Conclusion"]
    assert constrained.verdict.text() == "agrees" and "x1.50" in constrained.measured
    evidence.robustness[("acld", "hinf")] = [(10.0, 3.0, True), (60.0, 0.8, True)]
    assert _claims([], evidence)["Figure 13"].verdict.text() == "does not agree"
    route = claims["The paper's route"]
    assert route.verdict.agrees is None and "full order 16 (paper 13)" in route.measured


REFUSED = {
    "design failed": {
        "status": 1,
        "message": "design: damping target 0.0773 is out of reach",
        "result": {
            "law": "pd",
            "damping_target": 0.0773,
            "reachable_damping": 0.0512,
            "damping_target_requested": 0.0773,
        },
    }
}


def test_a_refused_equal_damping_design_makes_the_pair_claims_inconclusive_with_the_maximum():
    """No stable PD reaches the H-infinity damping: the equal-damping pair does not exist, and
    every claim judged on it says so with the reachable maximum (never a PD of another damping)."""
    reason = cl.unreachable_reason("paper-acld-pd_eq", REFUSED["design failed"]["result"])
    assert (
        reason
        == "no stable PD of the PD rule reaches the H-infinity damping 0.0773 (max zeta1 0.0512 at 20 C)"
    )
    effort_reason = cl.unreachable_reason("paper-acpcld-pd_effort", {"reachable_damping": 0.04})
    assert (
        effort_reason
        == "no stable PD of the PD rule reaches the ACLD H-infinity damping (max zeta1 0.0400 at 20 C)"
    )
    # A design that failed otherwise (no reachable maximum in its JSON) is no refusal.
    assert cl.unreachable_reason("paper-acld-pd_eq", {"law": "pd"}) is None
    assert cl.unreachable_reason("paper-acld-pd_eq", {"reachable_damping": float("nan")}) is None
    refused = {
        "paper-acld-pd_eq": reason,
        "paper-acpcld-pd_eq": reason.replace("0.0773", "0.0861").replace("0.0512", "0.0433"),
        "paper-acpcld-pd_effort": effort_reason,
    }
    evidence = cl.Evidence(refused=refused)
    ol, hinf = _session("ol", "off"), _session("h", "hinf")
    ol.first_mode_damping = Interval.from_log(0.011, 0.05)
    hinf.first_mode_damping = Interval.from_log(0.077, 0.05)
    ol.second_band_snr = 5.0
    hinf.mode2_change_db = Interval.from_linear(0.0, 0.5)
    sine = [_session(f"h-{c}", "hinf", "sine", treatment="acpcld", temperature=c) for c in (20.0, 50.0)]
    for s in sine:
        s.attenuation_db = Interval.from_linear(10.0, 0.5)
    effort = [_session(f"{t}-hinf", "hinf", "off", "effort", t) for t in ("acld", "acpcld")]
    for s in effort:
        s.voltage_rms_v = 1.0
    claims = _claims([ol, hinf, *sine, *effort], evidence)
    # H-infinity alone more than doubles zeta1; the PD part is the refusal: inconclusive with it.
    doubled = claims["Damping of the first mode more than doubled at 20 C by both controllers"]
    assert doubled.verdict.text() == f"inconclusive: {reason}"
    spill = claims["PD amplifies the second mode"]
    assert spill.verdict.agrees is None and reason in spill.verdict.reason
    verdict = claims["Figure 15"].verdict
    assert verdict.agrees is None and refused["paper-acpcld-pd_eq"] in verdict.reason
    # The 50 C claim is judged on the PD the rule tuned at 20 C, which needs no damping target.
    verdict = claims["AC/PCLD at 50 C"].verdict
    assert verdict.agrees is None and verdict.reason == "PD (tuned at 20 C) sine: session not run"
    effort_claim = claims["ACLD needs about half the control effort of AC/PCLD"]
    assert effort_claim.verdict.text() == f"inconclusive: ACLD: {reason}; AC/PCLD: {effort_reason}"
    # Without the refusal the same sessions say only that the session was not run.
    plain = _claims([ol, hinf, *sine, *effort])
    doubled = plain["Damping of the first mode more than doubled at 20 C by both controllers"]
    assert doubled.verdict.reason == "PD (equal damping): session not run"


def test_the_report_reads_the_refusal_and_its_maximum_from_the_manifest():
    from acld_bringup import report

    manifest = {
        "designs": {
            "stiff-acld-pd_eq": REFUSED["design failed"],
            "stiff-acld-hinf": {"status": 0, "result": {"full_order": 20}},
            "stiff-acpcld-pd_eq": {"status": 1, "message": "design: segfault", "result": {}},
        }
    }
    done, failed, refused = report._design_results(manifest)
    assert set(done) == {"stiff-acld-hinf"} and set(failed) == {"stiff-acld-pd_eq", "stiff-acpcld-pd_eq"}
    assert refused == {
        "stiff-acld-pd_eq": "no stable PD of the PD rule reaches the H-infinity damping 0.0773 "
        "(max zeta1 0.0512 at 20 C)"
    }


def test_the_constrained_pd_row_says_where_no_pd_reaches_the_hinf_damping():
    found = {
        "scale": 1.0,
        "bounded": False,
        "unstable_at": [],
        "damping_20c": 0.05,
        "open_loop_damping": 0.0108,
        "hinf_damping": 0.0773,
        "start": "reachable_maximum",
        "reachable": {"damping": 0.05},
    }
    claim = _claims([], cl.Evidence(constrained_pd={"acld": found}))["Conclusion"]
    assert (
        "no stable PD of the rule reaches the H-infinity damping at 20 C: scaled from the highest it "
        "reaches, zeta1 0.0500" in claim.measured
    )
    assert "no PD up to the highest damping a stable PD reaches is unstable anywhere" in claim.measured
    assert claim.verdict.text() == "does not agree"  # x4.63: the constraint does not bind here


def test_figure_15_is_the_paired_difference_against_both_pds():
    """H-infinity against the equal-damping PD and the rule's own best, each paired segment by
    segment on the same force: agrees only when it beats both by more than 1 dB."""
    ol, eq, own, hinf = (
        _session(n, law, "sine", treatment="acpcld")
        for n, law in (("o", "off"), ("e", "pd_eq"), ("p", "pd"), ("h", "hinf"))
    )
    wobble = [0.3, -0.2, 0.1, -0.3, 0.2, 0.0, -0.1, 0.2]  # common to all: the same disturbance
    ol.tone_segments_db = [-20.0 + w for w in wobble]
    eq.tone_segments_db = [-30.0 + w for w in wobble]
    own.tone_segments_db = [-26.0 + w for w in wobble]
    hinf.tone_segments_db = [-33.0 + w + 0.05 * (-1) ** k for k, w in enumerate(wobble)]
    mx.attach_references([ol, eq, own, hinf])
    claim = _claims([ol, eq, own, hinf])["Figure 15"]
    assert claim.verdict.text() == "agrees"
    assert claim.values["pd_eq_difference_db"]["value"] == pytest.approx(3.0)
    assert claim.values["pd_difference_db"]["value"] == pytest.approx(7.0)
    # paired: the wobble cancels, the interval is that of the difference (+-0.05 dB scatter)
    width = claim.values["pd_eq_difference_db"]["high"] - claim.values["pd_eq_difference_db"]["low"]
    assert width < 0.2
    # H-infinity level with the equal-damping PD: does not agree
    hinf.tone_segments_db = [-30.0 + w + 0.05 * (-1) ** k for k, w in enumerate(wobble)]
    mx.attach_references([ol, eq, own, hinf])
    assert _claims([ol, eq, own, hinf])["Figure 15"].verdict.text() == "does not agree"


def test_rows_the_paper_does_not_claim_are_observations():
    claims = cl.evaluate_claims([], "paper", cl.Evidence())
    observations = {c.claim.split(" (")[0].split(",")[0] for c in claims if not c.paper}
    assert observations == {
        "H-infinity controller of order 13",
        "The reduced",
    }
    gaps = [c for c in claims if c.claim.startswith("About 20 dB")]
    assert [c.values["path"] for c in gaps] == ["speaker", "voltage"] and all(c.paper for c in gaps)
