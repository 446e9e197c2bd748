"""Identification of the beam model from a bag: signals, the era command, the targets."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message

import acld_bag as bag
from acld_core.errors import SignalError
from acld_core.formats import read_plant
from acld_identification import era, era_cli, preprocessing
from acld_identification.identify import identify
from acld_plant.beam import beam_model

DT = 0.005
SENSOR_NOISE_M = 20e-6  # the beam's default laser noise


def _beam_session(seconds=60.0, seed=0):
    """Open-loop treated beam (ACLD, 20 C), white speaker force and white voltage, laser noise."""
    model = beam_model("acld", 20.0)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), DT)
    rng = np.random.default_rng(seed)
    n = int(seconds / DT)
    u = np.vstack([rng.normal(size=n) * 0.1, rng.normal(size=n) * 50.0])
    y = era.simulate(Ad, Bd, Cd, Dd, u)[0] + SENSOR_NOISE_M * rng.normal(size=n)
    return model, u, y


def _write_session_bag(path, u, y, drop=()):
    def vector(k, axis, value):
        msg = Vector3Stamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 5_000_000, 1_000_000_000)
        setattr(msg.vector, axis, float(value))
        return serialize_message(msg)

    with bag.BagWriter(
        path, custom_data={"acld_beam.treatment": "acld", "acld_beam.temperature_c": "20"}
    ) as w:
        for topic in ("/acld/tip_displacement", "/acld/speaker", "/acld/control_voltage"):
            w.add_topic(topic, "geometry_msgs/msg/Vector3Stamped", [bag.qos_profile()])
        for k in range(1, y.size + 1):
            if k in drop:
                continue
            t = k * 5_000_000
            w.write("/acld/tip_displacement", vector(k, "z", y[k - 1]), t, t)
            w.write("/acld/speaker", vector(k, "z", u[0, k - 1]), t + 1, t)
            w.write("/acld/control_voltage", vector(k, "x", u[1, k - 1]), t + 2, t)
    return path


def _relative_errors(found, truth):
    errors = []
    for mode in truth[:2]:
        best = min(found, key=lambda m: abs(m.frequency_hz - mode.frequency_hz))
        errors.append(
            (
                abs(best.frequency_hz - mode.frequency_hz) / mode.frequency_hz,
                abs(best.damping_ratio - mode.damping_ratio) / mode.damping_ratio,
            )
        )
    return errors


def test_beam_first_two_modes_within_targets():
    model, u, y = _beam_session()
    stamps = np.arange(1, y.size + 1, dtype=np.int64) * 5_000_000
    data = preprocessing.align(
        {"tip_displacement": (stamps, y), "speaker_force": (stamps, u[0]), "control_voltage": (stamps, u[1])}
    )
    result = identify(data)
    for frequency_error, damping_error in _relative_errors(result.model.modes, model.modes()):
        assert frequency_error < 0.01
        assert damping_error < 0.10
    assert result.fit_percent[0] > 95.0


def test_era_command_writes_a_plant_file_from_a_bag(tmp_path, capsys):
    model, u, y = _beam_session(seconds=40.0, seed=1)
    path = _write_session_bag(tmp_path / "session", u, y, drop={3001, 3002})
    out = tmp_path / "plant.yaml"
    code = era_cli.main([str(path), "--out", str(out), "--json", "--plots", str(tmp_path / "figs")])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"order", "modes", "singular_values", "fit_percent"}
    assert set(result["modes"][0]) >= {"frequency_hz", "damping_ratio", "emac", "mpc"}
    assert result["segments"] == 2 and result["sampling_issue_count"] == 1  # the gap, split there
    plant = read_plant(out)
    assert plant.dt == 0.0
    assert plant.inputs == ("speaker_force", "control_voltage") and plant.outputs == ("tip_displacement",)
    for frequency_error, damping_error in _relative_errors(plant.modes(), model.modes()):
        assert frequency_error < 0.01 and damping_error < 0.10
    assert "beam model acld at 20 C" in result["reference"]
    assert {p.split("/")[-1] for p in result["plots"]} == {
        "frequency_response.png",
        "singular_values.png",
        "stabilization.png",
    }


def test_signals_refuse_non_finite_samples_in_one_line():
    stamps = np.arange(1, 2001, dtype=np.int64) * 5_000_000
    noise = np.random.default_rng(0).normal(size=2000)
    tip = noise.copy()
    tip[[800, 900]] = [np.nan, np.inf]
    series = {
        "tip_displacement": (stamps, tip),
        "speaker_force": (stamps, noise),
        "control_voltage": (stamps, noise),
    }
    with pytest.raises(SignalError) as refused:
        preprocessing.align(series, source="bag s1")
    assert str(refused.value) == (
        "tip_displacement: 2 non-finite samples (NaN or inf) in bag s1, the first stamped 4.005 s; "
        "identification needs finite data"
    )


def test_signals_refuse_missing_constant_and_short_data():
    stamps = np.arange(1, 2001, dtype=np.int64) * 5_000_000
    noise = np.random.default_rng(0).normal(size=2000)
    with pytest.raises(SignalError, match="control_voltage: no samples on /acld/control_voltage"):
        preprocessing.align({"tip_displacement": (stamps, noise), "speaker_force": (stamps, noise)})
    with pytest.raises(SignalError, match="input control_voltage is constant"):
        preprocessing.align(
            {
                "tip_displacement": (stamps, noise),
                "speaker_force": (stamps, noise),
                "control_voltage": (stamps, np.full(2000, 3.0)),
            }
        )
    with pytest.raises(SignalError, match="usable samples"):
        preprocessing.align(
            {
                "tip_displacement": (stamps[:100], noise[:100]),
                "speaker_force": (stamps[:100], noise[:100]),
                "control_voltage": (stamps[:100], noise[:100]),
            }
        )


def test_signals_report_gaps_and_jitter_where_they_happen_and_hold_inputs():
    stamps = np.arange(1, 2001, dtype=np.int64) * 5_000_000
    stamps[1000:] += 20_000_000  # 4 samples missing after index 999
    stamps[500] += 2_000_000  # 2 ms late: jitter
    rng = np.random.default_rng(1)
    speaker_stamps = stamps - 1_000_000  # speaker on its own timer, 1 ms earlier
    data = preprocessing.align(
        {
            "tip_displacement": (stamps, rng.normal(size=2000)),
            "speaker_force": (speaker_stamps, rng.normal(size=2000)),
            "control_voltage": (stamps, rng.normal(size=2000)),
        }
    )
    kinds = [(issue.kind, issue.index) for issue in data.issues]
    assert ("gap", 1000) in kinds and ("jitter", 500) in kinds
    assert len(data.y) == 2 and [seg.shape[1] for seg in data.y] == [1000, 1000]
    assert data.dt == pytest.approx(DT)
    gap = next(issue for issue in data.issues if issue.kind == "gap")
    assert gap.interval_s == pytest.approx(0.025) and "sample 1000" in str(gap)


def test_a_sample_whose_stamped_input_is_missing_is_dropped_not_held():
    stamps = np.arange(1, 2001, dtype=np.int64) * 5_000_000
    rng = np.random.default_rng(2)
    voltage = rng.normal(size=2000)
    keep = np.ones(2000, dtype=bool)
    keep[700] = False  # the answer to sample 700 never arrived
    data = preprocessing.align(
        {
            "tip_displacement": (stamps, rng.normal(size=2000)),
            "speaker_force": (stamps, rng.normal(size=2000)),
            "control_voltage": (stamps[keep], voltage[keep]),
        },
        detrend=False,
    )
    assert [(issue.kind, issue.index) for issue in data.issues] == [("missing control_voltage", 700)]
    assert [seg.shape[1] for seg in data.y] == [700, 1299]
    assert np.array_equal(data.u[0][1], voltage[:700]) and np.array_equal(data.u[1][1], voltage[701:])
