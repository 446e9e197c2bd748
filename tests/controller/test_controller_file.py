"""Controller files (acld-controller/1): round trip, refusals with reasons."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from acld_controller.controller_file import (
    CONTROLLER_FORMAT,
    ControllerFile,
    read_controller,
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
