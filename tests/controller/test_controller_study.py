"""``ros2 run acld_controller study``: the what-would-it-take sweeps of the treatment's layers.

Physics on small grids (a stiffer constraining layer raises f1, the ACLD - AC/PCLD gap grows
with the core's lever arm and shrinks as the constraining layer pulls the neutral axis up, a
softer core under a stiff layer moves f1 more between 20 and 50 C), exact reproduction of
``model --json`` by a point of the grid, the command's files and its refusals. The study is
``acld_controller.study``, its command ``acld_controller.study_cli``: the command as typed,
and acld_plant's ``model`` refusing the study's options with one line naming it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import itertools
import json
import subprocess
from importlib import resources

import pytest
import yaml

from acld_controller import study, study_cli
from acld_controller.study_cli import main
from acld_plant import model_cli
from acld_plant.beam import paper_comparison
from acld_plant.stack import load_stack

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *args, command=main):
    code = command(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def by_name(rows):
    return {row["name"]: row for row in rows}


@pytest.fixture(scope="module")
def core_thickness_rows():
    """Paper stack, core 0.25 to 2 mm (Table 2: 0.5 mm), with the PD test."""
    sweep = study.Sweep("h2", "paper", {"h2": (0.25e-3, 0.5e-3, 1e-3, 2e-3)})
    return study.run_sweep(sweep)


def test_the_base_point_reproduces_model_json_exactly(capsys, core_thickness_rows):
    base = by_name(core_thickness_rows)["paper"]
    assert base["error"] is None and base["h2_m"] == 0.5e-3 and base["g"] == 1.0
    code, out, _ = run(
        capsys, "--treatment", "acld", "acpcld", "--temperature", "20", "50", "--json", command=model_cli.main
    )
    assert code == 0
    for model in json.loads(out)["models"]:
        tag = f"{model['treatment']}_%s_{model['temperature_c']:g}"
        assert model["modes"][0]["frequency_hz"] == base[tag % "f1" + "_hz"]
        assert model["modes"][0]["damping_ratio"] == base[tag % "zeta1"]
        assert model["modes"][1]["frequency_hz"] == base[tag % "f2" + "_hz"]
        if model["temperature_c"] == 20.0:
            assert model["voltage_gain_db"] == base[f"{model['treatment']}_gain_20_db"]
        if model["treatment"] == "acld":
            assert model["shear_lag_length_m"] == base[f"shear_lag_{model['temperature_c']:g}_m"]
    comparison = {row["quantity"]: row["predicted"] for row in paper_comparison()["rows"]}
    assert base["gap_20_db"] == comparison["ACLD minus AC/PCLD first-mode gain from voltage (dB)"]


def test_one_display_of_the_swept_values_names_the_variants_and_the_figure_ticks():
    # The variant's name and the figure's ticks and axes read the same formatter.
    assert study.value_text("h1", 5e-5) == "50 um"
    assert study.value_text("h2", 1.23456e-3) == "1.235 mm"
    assert study.value_text("h2", 1.23456e-3, digits=3) == "1.23 mm"
    assert study.value_text("e1", 61e9) == "61 GPa"
    assert study.value_text("g", 0.3) == "x0.3"
    name = study.variant_name(load_stack("paper"), {"h2": 1.23456e-3, "g": 0.3})
    assert name == "paper[h2=1.235 mm, G x0.3]"
    assert [study.axis_name(key) for key in study.PARAMETERS] == [
        "h1 constraining layer thickness",
        "E1 constraining layer Young's modulus",
        "h2 core thickness",
        "G core shear modulus factor",
    ]
    base = {"h2_m": 2e-3}
    assert study_cli._ticks(study, "h2", [1e-3, 2e-3], base) == ["1 mm", "2 mm*"]


def test_a_variant_reproduces_model_json_for_the_same_stack_file(capsys, tmp_path):
    values = {"h1": 2e-4, "e1": 61e9, "h2": 1e-3, "g": 0.3}
    paper = load_stack("paper")
    document = study.variant_document(paper, values)
    assert document["name"] == "paper[h1=0.2 mm, E1=61 GPa, h2=1 mm, G x0.3]"
    assert document["bottom_actuator"]["thickness_m"] == 2e-4  # follows the constraining layer
    assert document["bottom_actuator"]["youngs_modulus_pa"] == 61e9
    assert document["sensor"] == study.stack_document(paper)["sensor"]  # the sensor film stays
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    stack = study.variant(paper, values)
    assert dataclasses.replace(load_stack(path), origin=stack.origin) == stack
    core = stack.core.material
    assert core.glassy_shear_modulus_pa == 0.3 * paper.core.material.glassy_shear_modulus_pa
    row = study.evaluate(stack, pd=False)
    code, out, _ = run(
        capsys,
        *("--stack", str(path), "--treatment", "acld", "acpcld", "--temperature", "20", "50", "--json"),
        command=model_cli.main,
    )
    assert code == 0
    for model in json.loads(out)["models"]:
        tag = f"{model['treatment']}_%s_{model['temperature_c']:g}"
        assert model["stack"] == document["name"]
        assert model["modes"][0]["frequency_hz"] == row[tag % "f1" + "_hz"]
        assert model["modes"][0]["damping_ratio"] == row[tag % "zeta1"]
        if model["temperature_c"] == 20.0:
            assert model["voltage_gain_db"] == row[f"{model['treatment']}_gain_20_db"]


def test_the_base_stack_is_never_changed_and_its_own_values_give_the_stack_itself(core_thickness_rows):
    resource = resources.files("acld_plant").joinpath("data", "paper.yaml")
    digest = hashlib.sha256(resource.read_bytes()).hexdigest()
    paper = load_stack("paper")
    assert study.variant(paper, study.base_values(paper)) is paper
    study.run_sweep(study.Sweep("g", "paper", {"g": (0.5,)}), pd=False)
    assert hashlib.sha256(resource.read_bytes()).hexdigest() == digest
    assert load_stack("paper") == paper
    assert paper.core.thickness_m == 0.5e-3 and paper.constraining.thickness_m == 28e-6


def test_a_thicker_core_widens_the_gap_through_the_lever_arm(core_thickness_rows):
    rows = sorted(core_thickness_rows, key=lambda row: row["h2_m"])
    gaps = [row["gap_20_db"] for row in rows]
    assert all(b > a + 1.0 for a, b in itertools.pairwise(gaps)), gaps
    # The PVDF film stays rigidly bonded (shear lag of millimetres against a 263 mm beam), so
    # the gap follows the lever arms: 7.0 dB at Table 2's 0.5 mm, about 15 dB at 2 mm.
    assert by_name(rows)["paper"]["gap_20_db"] == pytest.approx(7.03, abs=0.01)
    assert 14.0 <= rows[-1]["gap_20_db"] <= 16.0 and rows[-1]["gap_about_20db"]
    assert [row["gap_about_20db"] for row in rows] == [False, False, False, True]
    lags = [row["shear_lag_20_m"] for row in rows]
    assert all(b > a for a, b in itertools.pairwise(lags)) and lags[-1] < 0.01


def test_the_pd_test_gives_the_control_documents_numbers_and_never_fails_on_this_grid(core_thickness_rows):
    base = by_name(core_thickness_rows)["paper"]
    # docs/control.md: 50 C, acpcld, paper: open loop 0.0162, PD tuned at 20 C 0.0525.
    assert base["pd_open_zeta1_50"] == pytest.approx(0.0162, abs=1e-4)
    assert base["pd_zeta1_50"] == pytest.approx(0.0525, abs=2e-4)
    assert base["pd_zeta1_20_target"] == pytest.approx(3 * base["acpcld_zeta1_20"], rel=1e-9)
    assert base["pd_zeta1_20"] == pytest.approx(base["pd_zeta1_20_target"], rel=0.02)
    assert base["pd_target_hz"] == pytest.approx(base["acpcld_f1_20_hz"], rel=1e-3)
    for row in core_thickness_rows:
        assert row["pd_valid"] and row["pd_stable_20"] and row["pd_stable_50"]
        assert row["pd_ratio_50"] > 1.0 and row["pd_unstable_mode_hz_50"] is None
        assert not row["pd_worse_than_open_loop"]


def test_a_very_soft_core_under_pzt_makes_the_20_c_pd_unstable_at_50_c_through_the_second_mode():
    # The loops are the twin's: the voltage acts the default actuation delay after each sample.
    row = study.evaluate(study.variant("stiff", {"g": 0.01}))
    # The rule works at 20 C (three times the open-loop damping on the first mode, stable) ...
    assert row["pd_valid"] and row["pd_stable_20"]
    assert row["pd_zeta1_20"] == pytest.approx(3 * row["acpcld_zeta1_20"], rel=0.02)
    # ... the core softens, f1 falls by a quarter and the second mode from 55 to 47 Hz, and
    # the loop goes unstable there.
    assert row["acpcld_f1_change_pct"] < -20.0
    assert 50.0 < row["acpcld_f2_20_hz"] < 60.0 and 40.0 < row["acpcld_f2_50_hz"] < 50.0
    assert not row["pd_stable_50"] and row["pd_worse_than_open_loop"]
    assert row["pd_unstable_mode_hz_50"] == pytest.approx(row["acpcld_f2_50_hz"], rel=1e-9)
    assert row["pd_ratio_50"] > 1.0  # the first mode itself is still more damped than open loop


def test_where_the_pd_rule_fails_at_20_c_the_50_c_test_is_not_decided():
    row = study.evaluate(study.variant("stiff", {"h2": 2e-3, "g": 0.03}))
    # Open-loop first-mode damping about 0.2: three times it is out of the rule's reach.
    assert row["acpcld_zeta1_20"] > 0.15
    # The rule either refuses the target (no stable PD of it reaches three times 0.2) or
    # gives a loop that is unstable at 20 C: either way the 50 C test is not decided.
    reason = row["pd_invalid_reason"]
    assert not row["pd_valid"] and (
        reason == "the rule's own 20 C loop is unstable"
        or (reason.startswith("PD rule refused: damping target") and "out of reach" in reason)
    ), reason
    assert not row["pd_worse_than_open_loop"]


def test_a_stiffer_constraining_layer_raises_f1_and_narrows_the_gap():
    sweep = study.Sweep("e1", "paper", {"h1": (2e-4,), "e1": (2.25e9, 20e9, 200e9)})
    rows = study.run_sweep(sweep, pd=False)
    f1 = [row["acld_f1_20_hz"] for row in rows]
    gaps = [row["gap_20_db"] for row in rows]
    assert f1[0] < f1[1] < f1[2] and f1[2] > 2.5 * f1[0]
    # Both actuators stiffen together; the stiff top layer pulls the neutral axis towards itself.
    assert gaps[0] > gaps[1] > gaps[2]
    thick = study.run_sweep(study.Sweep("h1", "paper", {"h1": (28e-6, 1e-4, 5e-4)}), pd=False)
    f1 = [row["acld_f1_20_hz"] for row in thick]
    assert f1[0] < f1[1] < f1[2]


def test_a_softer_core_moves_f1_more_between_20_and_50_c_under_a_stiff_layer_not_under_the_film():
    stiff = study.run_sweep(study.Sweep("g", "stiff", {"g": (0.1, 0.3, 1.0, 3.0)}), pd=False)
    change = [row["acpcld_f1_change_pct"] for row in stiff]
    assert all(c < 0 for c in change)
    assert change[0] < change[1] < change[2] < change[3], change  # larger drop for softer cores
    assert by_name(stiff)["stiff"]["acpcld_f1_change_pct"] == pytest.approx(-2.4, abs=0.1)
    film = study.run_sweep(study.Sweep("g", "paper", {"g": (0.1, 1.0, 3.0)}), pd=False)
    assert max(abs(row["acpcld_f1_change_pct"]) for row in film) < 1.0
    gaps = [row["gap_20_db"] for row in film]
    assert max(gaps) - min(gaps) < 0.1  # a rigid bond: the lever arms alone


def test_sweeps_parse_sort_and_refuse_with_the_reason():
    sweep = study.parse_sweep(["h2=2e-3,5e-4", "g=1"], "paper")
    assert sweep.values == {"h2": (5e-4, 2e-3), "g": (1.0,)}
    assert sweep.varied == ("h2",) and sweep.n_points == 2
    assert [point["h2"] for point in sweep.points()] == [5e-4, 2e-3]
    for specs, reason in (
        (["h3=1e-3"], "unknown parameter 'h3'"),
        (["h1"], "KEY=V1,V2"),
        (["h1=1e-4,abc"], "'abc' is not a number"),
        (["h1=-1e-4"], "must be finite and > 0"),
        (["h1=1e-4,1e-4"], "lists a value twice"),
        (["g=1", "g=2"], "given twice"),
    ):
        with pytest.raises(study.StudyError, match=reason):
            study.parse_sweep(specs)
    assert len(study.default_sweeps()) == 3
    assert sum(s.n_points for s in study.default_sweeps()) == 114


def test_a_point_the_stack_validation_refuses_is_reported_and_the_others_go_on():
    rows = study.run_sweep(study.Sweep("h2", "paper", {"h2": (0.5e-3, 0.08)}), pd=False)
    good, refused = rows
    assert good["error"] is None and good["name"] == "paper"
    assert refused["name"] == "paper[h2=80 mm]"
    assert "thickness_m" in refused["error"] and "0.08" in refused["error"]
    assert "acld_f1_20_hz" not in refused


def test_the_command_writes_the_figure_the_table_and_the_json(capsys, tmp_path):
    out_dir = tmp_path / "study"
    code, out, err = run(capsys, "--sweep", "h2=5e-4,2e-3", "g=0.3,1", "--out", str(out_dir), "--json")
    assert code == 0, err
    document = json.loads(out)
    assert [row["name"] for row in document["rows"]] == [
        "paper[G x0.3]",
        "paper",
        "paper[h2=2 mm, G x0.3]",
        "paper[h2=2 mm]",
    ]
    assert document["sweeps"][0]["varied"] == ["h2", "g"]
    assert document["criteria"]["gap_band_db"] == [14.0, 26.0]
    assert json.loads((out_dir / "study.json").read_text(encoding="utf-8"))["rows"] == document["rows"]
    table = (out_dir / "study.md").read_text(encoding="utf-8").splitlines()
    assert table[0].startswith("| sweep | variant |") and len(table) == 2 + 4
    assert "| paper | 6.624 | 0.0183 | 7.0 |" in table[3]
    assert (out_dir / "study.png").read_bytes()[:8] == PNG_MAGIC
    assert (out_dir / "study.png").stat().st_size > 30_000
    code, out, _ = run(capsys, "--sweep", "h1=28e-6,1e-4", "--no-pd")
    assert code == 0
    cells = [cell.strip() for cell in out.splitlines()[2].split("|")]
    assert cells[2] == "paper" and cells[8] == "-"  # no PD test
    assert "largest gap 7.0 dB at paper" in out and "s CPU" in out


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        (["--sweep", "h3=1"], "unknown parameter 'h3'"),
        (["--sweep", "h1=1e-4,2e-4", "e1=1e9,2e9", "h2=1e-3,2e-3"], "at most two parameters"),
        (["--sweep", "h1=1e-4", "--stack", "nonexistent"], "neither a built-in stack"),
    ],
)
def test_the_command_refuses_a_bad_sweep_with_one_line(capsys, args, reason):
    code, out, err = run(capsys, *args)
    assert code == 2 and out == ""
    assert reason in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "args", [["--study"], ["--sweep", "g=1"], ["--no-pd"], ["--study", "--out", "study"]]
)
def test_the_model_command_refuses_the_study_options_naming_the_study_command(
    capsys, tmp_path, monkeypatch, args
):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        model_cli.main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].endswith(
        "belongs to the study, which designs controllers: ros2 run acld_controller study"
    )
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_plant_package_names_no_package_above_it_in_its_entry_points():
    plant = importlib.metadata.distribution("acld_plant")
    assert all(not point.value.startswith("acld_controller") for point in plant.entry_points)
    groups = {point.group for dist in importlib.metadata.distributions() for point in dist.entry_points}
    assert "acld_plant.model_study" not in groups
    (point,) = [p for p in importlib.metadata.entry_points(group="console_scripts") if p.name == "study"]
    assert point.value == "acld_controller.study_cli:main"


def test_the_command_refuses_an_out_path_that_is_a_file(capsys, tmp_path):
    path = tmp_path / "plant.yaml"
    path.write_text("x", encoding="utf-8")
    with pytest.raises(SystemExit) as exit_info:
        main(["--sweep", "g=1", "--out", str(path)])
    assert exit_info.value.code == 2
    assert "is a file" in capsys.readouterr().err
    assert path.read_text(encoding="utf-8") == "x"


@pytest.mark.ros
def assert_equal_to_rounding(got, want, where: str) -> None:
    """Floats equal to 1e-7 relative, everything else equal, through lists and dicts (the PD
    gain sweep's rows are dicts in a list)."""
    if isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-7, abs=1e-12), where
    elif isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        for key in want:
            assert_equal_to_rounding(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_equal_to_rounding(g, w, f"{where}[{k}]")
    else:
        assert got == want, where


def test_the_study_typed_through_ros2_run_gives_the_in_process_numbers(tmp_path):
    command = [
        "ros2", "run", "acld_controller", "study", "--sweep", "h2=5e-4,2e-3", "--json",
        "--out", str(tmp_path / "study"),
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    typed = json.loads(done.stdout)
    here = study.run_study([study.parse_sweep(["h2=5e-4,2e-3"], "paper", name="sweep around paper")])
    assert [row["name"] for row in typed["rows"]] == ["paper", "paper[h2=2 mm]"]
    assert typed["sweeps"] == here["sweeps"] and typed["criteria"] == here["criteria"]
    assert [item["gap_about_20db"] for item in typed["summary"]] == [["paper[h2=2 mm]"]]
    # Equal to rounding: the command's process and this one need not sum the eigenproblems'
    # products in the same order (BLAS kernels follow the arrays' memory alignment), which moved
    # a damping ratio by 2e-9 relative in a run on a loaded machine; a sweep value not applied, or applied
    # to another layer, moves these numbers by percent.
    for got, want in zip(typed["rows"], here["rows"], strict=True):
        assert got.keys() == want.keys()
        for key, value in want.items():
            assert_equal_to_rounding(got[key], value, key)
    base = typed["rows"][0]
    assert base["gap_20_db"] == pytest.approx(7.03, abs=0.01) and base["pd_valid"]
    assert base["pd_zeta1_50"] == pytest.approx(0.0525, abs=2e-4)
    table = (tmp_path / "study" / "study.md").read_text(encoding="utf-8").splitlines()
    assert "| paper | 6.624 | 0.0183 | 7.0 |" in table[2]
    assert (tmp_path / "study" / "study.png").read_bytes()[:8] == PNG_MAGIC
