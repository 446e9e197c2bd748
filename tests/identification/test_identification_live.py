"""The identifier node's logic in-process: samples in as CDR bytes, the plant out on request."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter

from acld_core.aligned_signals import decode_vector3_stamped, encode_vector3_stamped
from acld_core.contract import SIGNALS
from acld_core.errors import SignalError
from acld_core.formats import read_plant
from acld_identification.live import LiveIdentifier, parse_inputs

DT = 0.005
F_HZ, ZETA = 7.0, 0.02


def oscillator_response(u: np.ndarray, gain: float) -> np.ndarray:
    w = 2 * math.pi * F_HZ
    num, den, _ = cont2discrete(([gain * w * w], [1.0, 2 * ZETA * w, w * w]), DT)
    return lfilter(np.ravel(num), np.ravel(den), u)


def feed(identifier: LiveIdentifier, samples: int, seed: int = 5) -> None:
    rng = np.random.default_rng(seed)
    force, voltage = rng.standard_normal(samples), rng.standard_normal(samples)
    tip = 1e-4 * oscillator_response(force, 1.0) + 2e-6 * oscillator_response(voltage, 1.0)
    tip += 1e-7 * rng.standard_normal(samples)
    for k in range(samples):
        stamp = (k + 1) * 5_000_000
        for name, value in (
            ("speaker_force", force[k]),
            ("control_voltage", voltage[k]),
            ("tip_displacement", tip[k]),
        ):
            xyz = [0.0, 0.0, 0.0]
            xyz[SIGNALS[name].axis_index] = value
            identifier.add(name, encode_vector3_stamped(stamp, *xyz))


def test_the_encoded_sample_decodes_to_its_stamp_and_values():
    data = encode_vector3_stamped(3_000_005_000, 1.5, -2.0, 3e-5, frame_id="laser")
    assert decode_vector3_stamped(data) == (3_000_005_000, 1.5, -2.0, 3e-5)


def test_the_plant_identified_from_the_received_samples_has_the_oscillator_mode(tmp_path):
    identifier = LiveIdentifier()
    feed(identifier, 4000)
    assert identifier.counts() == {name: 4000 for name in SIGNALS}
    answer = identifier.identify(("speaker_force", "control_voltage"), None, tmp_path / "plant.yaml")
    assert answer["samples"] == 4000
    first = min(answer["modes"], key=lambda mode: abs(mode["frequency_hz"] - F_HZ))
    assert first["frequency_hz"] == pytest.approx(F_HZ, rel=0.01)
    assert first["damping_ratio"] == pytest.approx(ZETA, rel=0.25)
    plant = read_plant(answer["plant_file"])
    assert plant.inputs == ("speaker_force", "control_voltage") and plant.outputs == ("tip_displacement",)


def test_too_few_samples_say_how_many_are_needed_and_bad_inputs_are_refused(tmp_path):
    identifier = LiveIdentifier()
    feed(identifier, 100)
    with pytest.raises(SignalError, match="needed"):
        identifier.identify(("speaker_force",), None, tmp_path / "plant.yaml")
    assert not (tmp_path / "plant.yaml").exists()
    assert parse_inputs("speaker_force, control_voltage") == ("speaker_force", "control_voltage")
    assert "subset of" in parse_inputs("speaker_force,lqr")
    assert "subset of" in parse_inputs(" , ")
    with pytest.raises(SignalError):
        identifier.add("tip_displacement", b"\x00\x01")
