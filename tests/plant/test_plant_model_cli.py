"""The ``model`` command: contract JSON, plant file, figures, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acld_core.contract import PLANT_FORMAT
from acld_core.formats import read_plant
from acld_plant.beam import beam_model
from acld_plant.model_cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *args):
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_json_has_the_contract_keys_and_the_models_modes(capsys):
    code, out, _ = run(capsys, "--treatment", "acld", "--temperature", "20", "--json")
    assert code == 0
    document = json.loads(out)
    for key in ("treatment", "temperature_c", "n_states", "modes"):
        assert key in document
    model = beam_model("acld", 20.0)
    assert document["treatment"] == "acld"
    assert document["temperature_c"] == 20.0
    assert document["n_states"] == model.n_states
    freqs = [mode["frequency_hz"] for mode in document["modes"]]
    assert freqs == sorted(freqs)
    assert freqs[0] == pytest.approx(model.modes()[0].frequency_hz)
    assert set(document["modes"][0]) == {"frequency_hz", "damping_ratio"}
    assert document["voltage_gain_db"] < 0 and document["shear_lag_length_m"] > 0


def test_out_writes_a_plant_file_that_reads_back_identically(capsys, tmp_path):
    path = tmp_path / "plant.yaml"
    code, _, _ = run(
        capsys, "--treatment", "acpcld", "--temperature", "50", "--stack", "stiff", "--out", str(path)
    )
    assert code == 0
    assert path.read_text(encoding="utf-8").startswith(f"format: {PLANT_FORMAT}")
    plant = read_plant(path)
    model = beam_model("acpcld", 50.0, "stiff")
    np.testing.assert_array_equal(plant.A, model.A)
    np.testing.assert_array_equal(plant.B, model.B)
    assert plant.dt == 0.0
    assert plant.inputs == ("speaker_force", "control_voltage")
    assert plant.meta["treatment"] == "acpcld" and plant.meta["stack"] == "stiff"
    assert plant.meta["state_slices"]["displacement"] == [0, model.meta["n_dofs"]]


def test_bode_for_two_treatments_and_two_temperatures_and_the_modulus_figure(capsys, tmp_path):
    bode = tmp_path / "fig7.png"
    modulus = tmp_path / "fig6.png"
    code, out, _ = run(
        capsys, "--treatment", "acld", "acpcld", "--temperature", "20", "50",
        "--bode", str(bode), "--modulus-plot", str(modulus), "--json",
    )  # fmt: skip
    assert code == 0
    assert [m["temperature_c"] for m in json.loads(out)["models"]] == [20.0, 50.0, 20.0, 50.0]
    for figure in (bode, modulus):
        assert figure.read_bytes()[:8] == PNG_MAGIC
        assert figure.stat().st_size > 20_000


def test_paper_comparison_and_temperature_sensitivity(capsys, tmp_path):
    code, out, _ = run(capsys, "--compare-paper", "--json")
    assert code == 0
    rows = {row["quantity"]: row for row in json.loads(out)["rows"]}
    assert rows["bare beam, mode 1 frequency (Hz)"]["predicted"] == pytest.approx(7.02, rel=1e-3)
    figure = tmp_path / "authority.png"
    code, out, _ = run(
        capsys, "--sensitivity", "--stack", "stiff", "--temperature", "20", "50",
        "--authority-plot", str(figure), "--json",
    )  # fmt: skip
    assert code == 0
    table = json.loads(out)["rows"]
    acld = {row["temperature_c"]: row for row in table if row["treatment"] == "acld"}
    assert acld[50.0]["f1_hz"] < acld[20.0]["f1_hz"]
    assert figure.read_bytes()[:8] == PNG_MAGIC


def test_refusals_exit_with_status_2_and_a_reason(capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["--temperature", "20", "50", "--out", str(tmp_path / "p.yaml")])
    assert info.value.code == 2
    assert "--out needs exactly one" in capsys.readouterr().err
    assert not (tmp_path / "p.yaml").exists()
    code, _, err = run(capsys, "--stack", "granite")
    assert code == 2 and "granite" in err
    code, _, err = run(capsys, "--temperature", "80")
    assert code == 2 and "temperature_c" in err
    with pytest.raises(SystemExit):
        main(["--treatment", "active"])
