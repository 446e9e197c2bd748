"""``experiment --law NAME=FILE``, in-process: the option's checks (one line, before any
session), your law's sessions in the plan, and the report's "Your controllers" rows computed
from the session metrics (paired against H-infinity and the PD)."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from acld_bringup import experiment, experiment_plan, your_controllers
from acld_bringup.evidence import Interval
from acld_bringup.metrics import SessionMetrics, paired_response_db
from acld_bringup.your_controllers import LawOptionError, parse_law_options
from acld_controller.controller_file import save

BEAMS = [("paper", "acld")]


@pytest.fixture(scope="module")
def quiet_law(tmp_path_factory):
    """A law of yours that commands nothing (0 V out): stable, and the beam's loop with it is
    its open loop, stable too."""
    path = tmp_path_factory.mktemp("laws") / "quiet.npz"
    save(ct.ss([[-50.0]], [[1.0]], [[0.0]], [[0.0]]), path)
    return path


def test_a_good_option_gives_the_name_and_the_absolute_file(quiet_law, monkeypatch):
    monkeypatch.chdir(quiet_law.parent)
    assert parse_law_options(["quiet=quiet.npz"], BEAMS, 0.002) == (("quiet", str(quiet_law)),)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("quiet", "--law expects NAME=FILE such as lqg=lqg.npz, got 'quiet'"),
        ("9lives={file}", "the name must match"),
        ("hinf={file}", "'hinf' is a name of the experiment's own laws"),
        ("pd_eq={file}", "'pd_eq' is a name of the experiment's own laws"),
        ("quiet=/no/such/file.npz", "controller_file refused: "),
        ("other={file}", "the file's law is named 'quiet', not 'other' (write --law quiet="),
    ],
)
def test_a_bad_option_gets_one_line(quiet_law, text, fragment):
    with pytest.raises(LawOptionError) as err:
        parse_law_options([text.format(file=quiet_law)], BEAMS, 0.002)
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_a_name_given_twice_and_a_destabilizing_law_are_refused(quiet_law, tmp_path):
    with pytest.raises(LawOptionError, match="the name 'quiet' is given twice"):
        parse_law_options([f"quiet={quiet_law}", f"quiet={quiet_law}"], BEAMS, 0.002)
    wild = save(ct.ss([[-50.0]], [[1.0]], [[1e9]], [[1e7]]), tmp_path / "wild.npz")  # 1e7 V/m
    with pytest.raises(LawOptionError, match=r"--law wild=.* \(paper stack, acld\): controller_file refused"):
        parse_law_options([f"wild={wild}"], BEAMS, 0.002)


def test_the_command_refuses_a_bad_option_before_any_session(tmp_path, capsys):
    results = tmp_path / "results"
    status = experiment.main(["--results", str(results), "--law", "lqg=missing.npz", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("error: --law lqg=missing.npz ("), err
    assert not results.exists()


def test_your_law_runs_in_every_closed_loop_group_from_its_file(quiet_law):
    plan = experiment_plan.Plan(
        stacks=("paper",), laws=("off", "hinf"), user_laws=(("quiet", str(quiet_law)),)
    )
    closed = experiment_plan.closed_loop_sessions(plan, lambda *_: 6.6)
    mine = [s for s in closed if s.law == "quiet"]
    assert len(mine) == len(plan.treatments) * len(plan.temperatures_c)
    for s in mine:
        hinf = next(
            h
            for h in closed
            if h.law == "hinf" and (h.treatment, h.temperature_c) == (s.treatment, s.temperature_c)
        )
        assert s.controller_file == str(quiet_law) and s.design == ""
        # The same force, seeds and windows as the built-in laws of its group.
        assert s.overrides == hinf.overrides and s.changes == hinf.changes
        assert [w[1:] for w in s.views()] == [w[1:] for w in hinf.views()]
        assert s.views()[0][0] == f"paper-{s.treatment}-{s.temperature_c:.0f}C-quiet-white"
    # The node gets your file and starts on your law; the built-in laws it designs itself.
    assert experiment_plan.NODE_LAW.get("quiet", "quiet") == "quiet"


def _white(name: str, law: str, segments: list[float], volts: float) -> SessionMetrics:
    m = SessionMetrics(name, "closed_loop", "acld", 20.0, "paper", law, "white", 10.0, 2000)
    m.first_band_segments_db = segments
    m.first_band_power_m2 = Interval.from_log(1e-10, 0.1)
    m.first_mode_damping = Interval.from_log(0.1, 0.05)
    m.voltage_rms_v = volts
    m.saturation_count = 4
    return m


def test_the_report_rows_of_your_law_come_from_its_metrics_and_pair_it_with_hinf_and_pd():
    rng = np.random.default_rng(24)
    base = list(rng.normal(-60.0, 1.0, 8))
    rows = [
        _white("paper-acld-20C-hinf-white", "hinf", base, 10.9),
        _white("paper-acld-20C-pd-white", "pd", [b + 1.5 for b in base], 21.3),
        _white(
            "paper-acld-20C-lqg-white", "lqg", [b - 2.0 + 0.1 * rng.standard_normal() for b in base], 13.8
        ),
    ]
    table = your_controllers.comparison_rows(rows, ["lqg"])
    assert [line.split(" | ")[0] for line in table] == [
        "| paper-acld-20C-hinf-white",
        "| paper-acld-20C-pd-white",
        "| paper-acld-20C-lqg-white",
    ]
    cells = table[-1].strip("|").split(" | ")
    versus_hinf = paired_response_db(rows[2], rows[0], "first_band")
    versus_pd = paired_response_db(rows[2], rows[1], "first_band")
    assert versus_hinf is not None and versus_pd is not None
    assert cells[7].strip() == "13.8" and cells[8].strip() == f"{4 / 2000:.2g}"
    assert cells[9].startswith(f"{versus_hinf.value:+.1f} [") and cells[10].startswith(
        f"{versus_pd.value:+.1f} ["
    )
    assert versus_hinf.value == pytest.approx(-2.0, abs=0.2) and versus_pd.value == pytest.approx(
        -3.5, abs=0.2
    )
    rms = 1e6 * math.sqrt(1e-10)
    assert cells[6].startswith(f"{rms:.3g} [")
    # The built-in laws' rows have no pairing against themselves.
    assert table[0].rstrip(" |").endswith("| - | -")


def test_the_section_is_placed_before_the_results_and_absent_without_laws_of_yours():
    text = "# R\n\n## Claims\n\nx\n\n## Results\n\ny\n"
    assert your_controllers.insert_section(text, []) == text
    placed = your_controllers.insert_section(text, ["## Your controllers", "", "rows", ""])
    assert (
        placed.index("## Your controllers") < placed.index("## Results") and placed.count("## Results") == 1
    )
    assert your_controllers.report_section(None, {"plan": {}}, [], {}, []) == []
