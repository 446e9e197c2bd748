"""A subset run's report: claims whose sessions are outside the run's plan are listed once,
apart, with the options that would run them; the claims inside the plan are decided as usual."""

from __future__ import annotations

from pathlib import Path

from acld_bringup import claim_scope, report_markdown
from acld_bringup.claims import Evidence, evaluate_claims
from acld_bringup.markdown_sections import insert_section

FULL = {
    "stacks": ["paper", "stiff"],
    "treatments": ["acld", "acpcld"],
    "temperatures_c": [20.0, 50.0],
    "laws": ["off", "pd_eq", "hinf", "pd"],
    "signals": ["white", "sine"],
    "identification": True,
    "effort": True,
}


def claims_of(stacks):
    return [c for stack in stacks for c in evaluate_claims([], stack, Evidence())]


def test_every_claim_is_named_in_the_needs_or_is_a_model_row():
    texts = {c.claim for c in claims_of(["paper"])}
    unnamed = {t for t in texts if claim_scope.needs_of(t) is None}
    assert len(unnamed) == 3 and all(
        t.startswith(("The reduced (order 2)", "Figure 13:", "Conclusion:")) for t in unnamed
    ), unnamed
    inside, outside = claim_scope.outside_plan(claims_of(["paper"]), FULL)
    assert outside == [] and len(inside) == len(texts)


def test_laws_off_hinf_on_the_paper_stack_puts_the_pd_claims_apart_once():
    plan = {**FULL, "stacks": ["paper"], "laws": ["off", "hinf"]}
    claims = claims_of(["paper", "stiff"])  # a claim outside is listed once, not per stack
    inside, outside = claim_scope.outside_plan(claims, plan)
    apart = {c.claim.split(" ")[0]: options for c, options in outside}
    assert len(outside) == 4 == len(apart)
    assert apart["Damping"] == ["--laws off,pd_eq,hinf"] and apart["PD"] == ["--laws off,pd_eq,hinf"]
    assert apart["AC/PCLD"] == ["--laws off,hinf,pd"] and apart["Figure"] == ["--laws off,pd_eq,hinf,pd"]
    # Inside the plan: decided as usual (here with no sessions: "session not run" or missing).
    assert {c.claim for c in inside}.isdisjoint(c.claim for c, _ in outside)
    assert len(inside) == 2 * (len(claims) // 2 - 4)
    section = claim_scope.outside_section(outside)
    text = "\n".join(section)
    assert text.count("| Damping of the first mode") == 1 and "session not run" not in text
    assert "`--laws off,pd_eq,hinf`" in text


def test_missing_treatments_temperatures_signals_and_steps_name_their_options():
    plan = {
        **FULL,
        "treatments": ["acld"],
        "temperatures_c": [20.0],
        "signals": ["white"],
        "identification": False,
        "effort": False,
    }
    _, outside = claim_scope.outside_plan(claims_of(["paper"]), plan)

    def options(start: str) -> list[str]:
        return next(o for c, o in outside if c.claim.startswith(start))

    assert options("AC/PCLD at 50 C") == [
        "--treatments acld,acpcld",
        "--temperatures 20,50",
        "--signals sine,white",
    ]
    assert options("ACLD needs about half") == [
        "--treatments acld,acpcld",
        "without --no-effort",
    ]
    assert options("The paper's route") == ["without --no-identification"]


def test_the_report_lists_them_apart_before_the_protocol():
    plan = {**FULL, "stacks": ["paper"], "laws": ["off", "hinf"]}
    inside, outside = claim_scope.outside_plan(claims_of(["paper"]), plan)
    manifest = {"plan": plan, "sessions": [], "runs": []}
    text = report_markdown.render_markdown(manifest, [], inside, {}, [], Path("."))
    text = insert_section(text, claim_scope.outside_section(outside), before="## Protocol and assumptions")
    claims_table = text[
        text.index("## Claims of the paper") : text.index("## Claims outside this run's plan")
    ]
    assert "Damping of the first mode more than doubled" not in claims_table
    assert "The paper's route" in claims_table
    assert text.index("## Claims outside this run's plan") < text.index("## Protocol and assumptions")
    assert text.count("## Claims outside this run's plan") == 1
