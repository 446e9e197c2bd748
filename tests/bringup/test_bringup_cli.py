"""The experiment's comma-separated options (acld_core.parameters.comma_list, acld_bringup.cli),
parsed one way by both commands, with the same one-line errors."""

from __future__ import annotations

import subprocess

import pytest

from acld_bringup import experiment
from acld_bringup import temperature_study as ts
from acld_bringup.cli import comma_temperatures
from acld_core.parameters import comma_list


def test_items_are_stripped_and_blank_items_dropped():
    assert comma_list("acld, acpcld") == ("acld", "acpcld")
    assert comma_list(" paper ,,thin, ") == ("paper", "thin")
    assert comma_list("") == () and comma_list(" , ") == ()
    # Spaces inside an item stay: an item is a name, not to be guessed at.
    assert comma_list("ac ld") == ("ac ld",)


def test_temperatures_are_numbers_in_c_or_one_error():
    assert comma_temperatures("20, 45") == (20.0, 45.0)
    assert comma_temperatures("") == ()
    with pytest.raises(ValueError, match=r"^--temperatures must be numbers in C, got '20,warm'$"):
        comma_temperatures("20,warm")


@pytest.mark.parametrize("main", [experiment.main, ts.main], ids=["experiment", "temperature study"])
def test_both_commands_refuse_bad_temperatures_with_the_same_line(main, tmp_path, capsys):
    assert main(["--results", str(tmp_path / "r"), "--temperatures", "20,warm"]) == 2
    err = capsys.readouterr().err
    assert err == "error: --temperatures must be numbers in C, got '20,warm'\n"
    assert not (tmp_path / "r").exists()


def test_the_experiments_subsets_list_their_choices_and_refuse_others():
    parser = experiment.build_parser()
    text = parser.format_help()
    assert "comma-separated, of acld, acpcld (default all)" in text
    assert "comma-separated, of off, pd_eq, hinf, pd (default all)" in text
    typed = subprocess.run(
        ["ros2", "run", "acld_bringup", "experiment", "--laws", "hinf,lqr"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert typed.returncode == 2
    assert "error: argument --laws: 'lqr' given; choose from off, pd_eq, hinf, pd" in typed.stderr
