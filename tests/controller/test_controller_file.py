"""Controller files (YAML acld-controller/1, .npz, .mat): round trips, refusals with reasons."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.io
import scipy.sparse
import yaml

from acld_controller.controller_file import (
    CONTROLLER_FORMAT,
    ControllerFile,
    read_controller,
    save,
    write_controller,
)
from acld_controller.errors import ControllerFileError


def _controller():
    return ControllerFile(
        law="hinf",
        A=[[0.9, -0.2], [0.1, 0.8]],
        B=[[1.0], [0.5]],
        C=[[1e3, -2e3]],
        D=[[5.0]],
        dt=0.005,
        meta={"gamma": np.float64(0.99), "modes": np.array([1.0, 2.0])},
    )


def test_round_trip_keeps_every_number_exactly(tmp_path):
    path = write_controller(tmp_path / "c.yaml", _controller())
    document = yaml.safe_load(path.read_text())
    assert document["format"] == CONTROLLER_FORMAT and document["law"] == "hinf" and document["dt"] == 0.005
    back = read_controller(path)
    original = _controller()
    for name in "ABCD":
        assert np.array_equal(getattr(back, name), getattr(original, name))
    assert back.meta == {"gamma": 0.99, "modes": [1.0, 2.0]}
    assert back.order == 2 and back.spectral_radius < 1


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ("format: acld-statespace/1\n", "expected 'acld-controller/1'"),
        ("format: acld-controller/1\nlaw: hinf\n", "lacks keys"),
        (
            "format: acld-controller/1\nlaw: 'off'\ndt: 0.005\nA: [[0.5]]\nB: [[1]]\nC: [[1]]\nD: [[0]]\n",
            "law must not be 'off': that is the zero law",
        ),
        (
            "format: acld-controller/1\nlaw: 3x\ndt: 0.005\nA: [[0.5]]\nB: [[1]]\nC: [[1]]\nD: [[0]]\n",
            "law must be a name",
        ),
        (
            "format: acld-controller/1\nlaw: pd\ndt: 0.005\nA: [[0.5]]\nB: [[1, 2]]\nC: [[1]]\nD: [[0]]\n",
            "B must have",
        ),
        (
            "format: acld-controller/1\nlaw: pd\ndt: -1\nA: [[0.5]]\nB: [[1]]\nC: [[1]]\nD: [[0]]\n",
            "dt must be",
        ),
        ("format: acld-controller/1\nlaw: pd\ndt: 0.005\nA: [[.nan]]\nB: [[1]]\nC: [[1]]\nD: [[0]]\n", "NaN"),
        ("[unclosed\n", "not valid YAML"),
    ],
)
def test_bad_files_are_refused_naming_the_problem(tmp_path, document, message):
    path = tmp_path / "bad.yaml"
    path.write_text(document)
    with pytest.raises(ControllerFileError, match=message):
        read_controller(path)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ControllerFileError, match="cannot read controller file"):
        read_controller(tmp_path / "absent.yaml")


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".yaml"])
def test_every_format_round_trips_the_law_and_its_options(tmp_path, suffix):
    law = ControllerFile(
        law="lqg",
        A=[[-3.0, 1.0], [-40.0, -2.0]],
        B=[[0.0], [1.0]],
        C=[[1e4, 2e3]],
        D=[[0.0]],
        dt=0.0,
        meta={"designed_by": "python-control", "weights": [1.0, 2.0]},
        method="zoh",
        prewarp_hz=6.6,
        allow_unstable=True,
    )
    back = read_controller(write_controller(tmp_path / f"k{suffix}", law))
    for name in "ABCD":
        assert np.array_equal(getattr(back, name), getattr(law, name))
    assert (back.law, back.dt, back.method, back.prewarp_hz, back.allow_unstable) == (
        "lqg",
        0.0,
        "zoh",
        6.6,
        True,
    )
    assert back.meta == {"designed_by": "python-control", "weights": [1.0, 2.0]}


def test_a_matlab_export_without_a_name_takes_the_file_name(tmp_path):
    path = tmp_path / "loop_shaped.mat"
    scipy.io.savemat(path, {"A": [[0.5]], "B": [[1.0]], "C": [[2.0]], "D": [[0.0]], "Ts": 0.005})
    law = read_controller(path)
    assert (law.law, law.dt, law.order, law.method) == ("loop_shaped", 0.005, 1, "tustin")


def test_bad_array_files_are_refused_in_one_line_before_their_arrays_are_unpacked(tmp_path):
    cases = {}
    big = tmp_path / "big.npz"
    np.savez_compressed(
        big, A=np.zeros((3000, 3000)), B=np.zeros((3000, 1)), C=np.zeros((1, 3000)), D=[[0.0]], Ts=0.0
    )
    assert big.stat().st_size < 100_000  # a small file that unpacks to 72 MB
    cases[big] = "unpacks to"
    wide = tmp_path / "wide.mat"
    scipy.io.savemat(
        wide,
        {"A": np.zeros((201, 201)), "B": np.zeros((201, 1)), "C": np.zeros((1, 201)), "D": 0.0, "Ts": 0.0},
    )
    cases[wide] = "A has shape (201, 201), more than the limit of 200 per side"
    cube = tmp_path / "cube.npz"
    np.savez(cube, A=np.zeros((2, 2, 2)), B=np.zeros((2, 1)), C=np.zeros((1, 2)), D=[[0.0]], Ts=0.0)
    cases[cube] = "A has 3 dimensions"
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK\x03\x04 not really a zip")
    cases[broken] = "is not a readable numpy .npz file: BadZipFile"
    hdf5 = tmp_path / "v73.mat"
    hdf5.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64" + b" " * 90 + b"\x00" * 400)
    cases[hdf5] = "is a MATLAB 7.3 (HDF5) file: save it with -v7"
    no_period = tmp_path / "no_period.npz"
    np.savez(no_period, A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]])
    cases[no_period] = "lacks arrays ['dt (or Ts)']"
    unspecified = tmp_path / "unspecified.mat"
    scipy.io.savemat(unspecified, {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "Ts": -1.0})
    cases[unspecified] = "dt = -1 (MATLAB's unspecified sample time)"
    unnamed = tmp_path / "2nd try.mat"
    scipy.io.savemat(unnamed, {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "Ts": 0.005})
    cases[unnamed] = "its file name '2nd try' is none"
    sparse = tmp_path / "sparse.mat"
    scipy.io.savemat(
        sparse, {"A": scipy.sparse.eye(2), "B": [[1.0], [0.0]], "C": [[1.0, 0.0]], "D": [[0.0]], "Ts": 0.0}
    )
    cases[sparse] = "A is a MATLAB sparse; save full numeric matrices and strings"
    nested = tmp_path / "nested.mat"
    scipy.io.savemat(
        nested, {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "Ts": 0.0, "extra": {"x": [1.0]}}
    )
    cases[nested] = "extra is a MATLAB struct"
    text_matrix = tmp_path / "text.npz"
    np.savez(text_matrix, A=np.array([["a"]]), B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=0.0)
    cases[text_matrix] = "matrices must hold real numbers"
    for path, fragment in cases.items():
        with pytest.raises(ControllerFileError) as err:
            read_controller(path)
        message = str(err.value)
        assert fragment in message and str(path) in message and "\n" not in message, message


def test_save_refuses_what_a_controller_file_cannot_hold(tmp_path):
    with pytest.raises(ControllerFileError, match="one input .* got 2 inputs and 1 outputs"):
        save(ct.ss([[-1.0]], [[1.0, 2.0]], [[1.0]], [[0.0, 0.0]]), tmp_path / "mimo.npz")
    with pytest.raises(ControllerFileError, match=r"time base is unspecified \(dt = True\)"):
        save(ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], True), tmp_path / "k.npz")
    with pytest.raises(ControllerFileError, match="the suffix must be one of .yaml, .yml, .npz, .mat"):
        save(ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), tmp_path / "k.txt")
    assert read_controller(save(ct.tf([100.0], [1.0, 10.0]), tmp_path / "lag.yaml")).law == "lag"
