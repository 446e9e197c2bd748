"""Identification against seeded synthetic truth: bags that carry it, every mode found, intervals
that cover it, the order from the stabilization diagram, closed-loop data refused."""

from __future__ import annotations

import dataclasses
import json
import subprocess

import numpy as np
import pytest

from acld_identification import era, preprocessing, refine, stabilization, synthetic, uncertainty
from acld_identification.errors import IdentificationError
from acld_identification.identify import identify

#: Three modes: a close pair (5 % apart) and a lightly damped high mode whose envelope falls
#: to 1/e within about 20 samples of 5 ms (85 Hz, 1.9 %: 1 / (zeta w) = 0.1 s ... 20 samples).
PAIR_CASE = synthetic.Case(
    "pair-and-high",
    seed=31,
    modes=(
        synthetic.TruthMode(12.0, 0.010, 8.0),
        synthetic.TruthMode(12.6, 0.015, 5.0),
        synthetic.TruthMode(85.0, 0.019, 6.0),
    ),
    seconds=90.0,
)


def _signals(case, u, y):
    stamps = np.arange(1, y.shape[1] + 1, dtype=np.int64) * round(case.dt * 1e9)
    series = {"tip_displacement": (stamps, y[0])}
    series.update({name: (stamps, u[i]) for i, name in enumerate(case.inputs)})
    return preprocessing.align(series, inputs=case.inputs)


def _nearest(modes, frequency):
    return min(modes, key=lambda m: abs(m.frequency_hz - frequency))


@pytest.mark.parametrize("writer", ["acld", "rosbags"])
def test_synthetic_bags_carry_their_truth_and_their_samples(tmp_path, writer):
    case = synthetic.Case("short", 3, (synthetic.TruthMode(7.0, 0.02, 5.0),), seconds=5.0)
    u, y = synthetic.simulate_case(case)
    path = synthetic.write_bag(tmp_path / "bag", case, u, y, writer=writer)
    assert synthetic.read_truth(path) == case
    data, _ = preprocessing.signals_from_bag(path)
    # The reader detrends each segment: compare with the detrended truth, to round-off.
    from scipy.signal import detrend

    assert len(data.y) == 1 and data.samples == case.samples
    assert np.allclose(data.y[0], detrend(y, axis=1), rtol=0, atol=1e-12 * np.abs(y).max())
    assert np.allclose(data.u[0], detrend(u, axis=1), rtol=0, atol=1e-12 * np.abs(u).max())


def test_per_mode_snr_is_the_mode_rms_over_the_noise_rms():
    case = synthetic.Case("snr", 4, (synthetic.TruthMode(5.0, 0.05, 4.0),), seconds=400.0, noise_rms=1.0)
    u, y = synthetic.simulate_case(case)
    # y = mode + unit noise: var(y) = snr^2 + 1, within the sampling error of 80,000 samples of a
    # mode correlated over 1 / (zeta w) = 0.64 s (about 600 independent stretches: ~6 % on var).
    assert np.var(y) == pytest.approx(4.0**2 + 1.0, rel=0.2)


def test_subspace_finds_the_close_pair_and_the_fast_decaying_high_mode():
    u, y = synthetic.simulate_case(PAIR_CASE)
    result = identify(_signals(PAIR_CASE, u, y), method="subspace")
    assert result.order_selection["rule"] == "stabilization"
    assert len(result.model.modes) == 3
    for truth, mode, bounds, orders in zip(
        PAIR_CASE.modes, result.model.modes, result.intervals, result.stable_orders, strict=True
    ):
        assert abs(mode.frequency_hz - truth.frequency_hz) < 0.005 * truth.frequency_hz
        # Damping within 4 jackknife half-widths of the truth (the interval is a 95 % one).
        low, high = bounds[1]
        assert low < mode.damping_ratio < high
        half = max(mode.damping_ratio - low, high - mode.damping_ratio)
        assert abs(mode.damping_ratio - truth.damping_ratio) < 4 * half
        assert len(orders) >= 6  # stable across orders: never removed
    assert result.fit_percent[0] > 70.0


def test_okid_era_finds_every_mode_of_clean_data_and_keeps_only_stable_ones():
    # OKID's ARX observer needs a long memory for output noise alone: at SNR 5-8 it is biased
    # (the subspace method is not, above); at 20 times the SNR it resolves the pair.
    case = dataclasses.replace(
        PAIR_CASE, modes=tuple(dataclasses.replace(m, snr=20 * m.snr) for m in PAIR_CASE.modes)
    )
    u, y = synthetic.simulate_case(case)
    result = identify(_signals(case, u, y), method="okid-era", intervals=False)
    for truth in case.modes:
        mode = _nearest(result.model.modes, truth.frequency_hz)
        assert abs(mode.frequency_hz - truth.frequency_hz) < 0.005 * truth.frequency_hz
    assert all(len(orders) >= 6 for orders in result.stable_orders)
    removed = [m for m in result.realization.modes if m.spurious]
    reasons = (stabilization.NOT_STABLE, uncertainty.NOT_REPRODUCED, refine.NOT_SIGNIFICANT)
    assert removed and all(any(reason in m.flags for reason in reasons) for m in removed)


def test_a_mode_stable_across_orders_is_kept_whatever_its_emac():
    u, y = synthetic.simulate_case(PAIR_CASE)
    data = _signals(PAIR_CASE, u, y)
    result = identify(data, method="subspace", intervals=False)
    chains = stabilization.stable_modes(result.diagram, PAIR_CASE.dt)
    # Give every mode of the chosen realization a failing EMAC: the stable ones stay unflagged.
    failing = [dataclasses.replace(m, emac=0.0, flags=("EMAC 0.00 < 0.3",)) for m in result.realization.modes]
    modes, stable_orders = stabilization.classify(failing, chains, result.order_selection["order"])
    kept = [m for m in modes if not m.spurious]
    assert len(kept) >= 3
    for truth in PAIR_CASE.modes:
        assert any(abs(m.frequency_hz - truth.frequency_hz) < 0.005 * truth.frequency_hz for m in kept)
    assert all(orders for m, orders in zip(modes, stable_orders, strict=True) if not m.spurious)


def test_intervals_cover_the_truth_about_95_percent_of_the_time():
    # 20 seeded cases of two modes (40 s, SNR 2-20): 80 intervals on frequency and damping.
    covered, total = 0, 0
    for seed in range(20):
        case = synthetic.random_case(100 + seed, n_modes=2, seconds=40.0, snr_range=(2.0, 20.0))
        u, y = synthetic.simulate_case(case)
        result = identify(_signals(case, u, y), method="subspace")
        assert result.order_selection["refinement"]["applied"]
        for truth in case.modes:
            index = int(np.argmin([abs(m.frequency_hz - truth.frequency_hz) for m in result.model.modes]))
            mode, bounds = result.model.modes[index], result.intervals[index]
            total += 2
            if abs(mode.frequency_hz - truth.frequency_hz) > 0.05 * truth.frequency_hz:
                continue  # a missed mode counts as two intervals that miss
            covered += int(bounds[0, 0] <= truth.frequency_hz <= bounds[0, 1])
            covered += int(bounds[1, 0] <= truth.damping_ratio <= bounds[1, 1])
    # At a true coverage of 95 % the count is binomial (80, 0.95): mean 76, sd 1.95. The band
    # 70-79 (87.5-98.8 %) fails for intervals that are too narrow and for intervals so wide
    # that all 80 cover (the probability of 80 of 80 at 95 % is 1.7 %).
    assert total == 80
    assert 70 <= covered <= 79, f"{covered} of {total} intervals cover the truth"


def test_closed_loop_voltage_without_excitation_is_refused():
    case = synthetic.Case(
        "closed",
        5,
        (synthetic.TruthMode(6.6, 0.018, 10.0), synthetic.TruthMode(46.8, 0.027, 5.0)),
        seconds=30.0,
        input_rms=(0.1, 0.0),
        feedback_pd=(0.0, 20.0),
    )
    u, y = synthetic.simulate_case(case)
    data = _signals(case, u, y)
    for method in ("okid-era", "subspace", "auto"):
        with pytest.raises(IdentificationError, match="closed-loop data"):
            identify(data, method=method)


def test_closed_loop_with_a_test_signal_refuses_only_the_subspace_method():
    case = synthetic.Case(
        "closed-excited",
        6,
        (synthetic.TruthMode(6.6, 0.018, 10.0), synthetic.TruthMode(46.8, 0.027, 5.0)),
        seconds=60.0,
        input_rms=(0.1, 0.02),
        feedback_pd=(0.0, 20.0),
    )
    u, y = synthetic.simulate_case(case)
    data = _signals(case, u, y)
    with pytest.raises(IdentificationError, match="biased in closed loop"):
        identify(data, method="subspace")
    result = identify(data, method="auto", intervals=False)
    assert result.method == "okid-era" and result.closed_loop.closed
    assert np.all(np.abs(np.linalg.eigvals(result.model.A)) < 1)


def test_too_little_data_for_the_subspace_horizon_says_how_much_is_needed():
    from acld_identification import subspace

    rng = np.random.default_rng(1)
    with pytest.raises(IdentificationError, match="samples are needed"):
        subspace.factor(rng.normal(size=(2, 300)), rng.normal(size=(1, 300)), horizon=40)


def test_too_little_data_for_okid_says_how_much_is_needed():
    from acld_identification import okid

    rng = np.random.default_rng(3)
    # Observer order 10 with 2 inputs and 1 output: 2 + 10 x 3 = 32 unknowns, 64 rows, 74 samples.
    with pytest.raises(IdentificationError, match="at least 74 samples are needed, 50 given"):
        okid.okid(rng.normal(size=(2, 50)), rng.normal(size=(1, 50)), 10, observer_order=10)


def test_open_loop_twin_session_gives_modes_1_and_2_within_the_targets():
    import scipy.signal

    from acld_plant.beam import beam_model

    # The demo's identification excitation (white 0.004 N and 40 V), laser noise 20 um, 300 s:
    # the length the session-length sweep of the benchmark finds sufficient on the paper stack.
    model = beam_model("acld", 20.0)
    dt = 0.005
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), dt)
    rng = np.random.default_rng(8)
    n, warm = 60_000, 4000
    u = np.vstack([rng.normal(size=n + warm) * 0.004, rng.normal(size=n + warm) * 40.0])
    y = era.simulate(Ad, Bd, Cd, Dd, u)[:, warm:] + 20e-6 * rng.normal(size=(1, n))
    case = synthetic.Case("twin", 0, (), seconds=n * dt)
    result = identify(_signals(case, u[:, warm:], y), method="auto")
    for truth in model.modes()[:2]:
        mode = _nearest(result.model.modes, truth.frequency_hz)
        assert abs(mode.frequency_hz - truth.frequency_hz) < 0.005 * truth.frequency_hz
        assert abs(mode.damping_ratio - truth.damping_ratio) < 0.05 * truth.damping_ratio


def test_hankel_gram_equals_the_product_of_the_stacked_hankel_matrix():
    from acld_identification import subspace

    w = np.random.default_rng(2).normal(size=(3, 200))
    s, m = 6, 2
    spec = subspace._layout(s, m, 1)
    Z = np.array([[w[c, t + lag] for t in range(s, 200 - s + 1)] for c, lag in spec])
    G = subspace.hankel_gram(w, s, m, s, 200 - s + 1)
    assert np.allclose(G, Z @ Z.T, rtol=1e-12, atol=1e-10)


def test_era_command_json_has_the_method_intervals_and_contract_keys(tmp_path):
    u, y = synthetic.simulate_case(PAIR_CASE)
    bag = synthetic.write_bag(tmp_path / "pair", PAIR_CASE, u, y, writer="rosbags")
    plots = tmp_path / "figures"
    done = subprocess.run(
        [
            "ros2",
            "run",
            "acld_identification",
            "era",
            str(bag),
            "--json",
            "--out",
            str(tmp_path / "p.yaml"),
            "--plots",
            str(plots),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    output = json.loads(done.stdout)
    assert (plots / "stabilization.png").stat().st_size > 10_000
    assert output["method"] in ("okid-era", "subspace")
    assert output["order_selection"]["rule"] == "stabilization"
    for key in ("order", "singular_values", "fit_percent"):
        assert key in output
    assert len(output["modes"]) == 3
    for truth, mode in zip(PAIR_CASE.modes, output["modes"], strict=True):
        assert set(mode) >= {"frequency_hz", "damping_ratio", "emac", "mpc"}
        assert abs(mode["frequency_hz"] - truth.frequency_hz) < 0.005 * truth.frequency_hz
        low, high = mode["frequency_hz_ci"]
        assert low < mode["frequency_hz"] < high
        low, high = mode["damping_ratio_ci"]
        assert low < mode["damping_ratio"] < high
        assert len(mode["stable_orders"]) >= 6


def test_era_command_refuses_a_closed_loop_bag_with_a_nonzero_exit(tmp_path):
    case = synthetic.Case(
        "closed",
        5,
        (synthetic.TruthMode(6.6, 0.018, 10.0), synthetic.TruthMode(46.8, 0.027, 5.0)),
        seconds=30.0,
        input_rms=(0.1, 0.0),
        feedback_pd=(0.0, 20.0),
    )
    u, y = synthetic.simulate_case(case)
    bag = synthetic.write_bag(tmp_path / "closed", case, u, y)
    out = tmp_path / "plant.yaml"
    done = subprocess.run(
        ["ros2", "run", "acld_identification", "era", str(bag), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2
    assert "closed-loop data" in done.stderr
    assert not out.exists()


def test_model_plant_lists_model_modes_against_identified_ones(tmp_path):
    u, y = synthetic.simulate_case(PAIR_CASE)
    bag = synthetic.write_bag(tmp_path / "pair", PAIR_CASE, u, y)
    command = [
        "ros2",
        "run",
        "acld_identification",
        "era",
        str(bag),
        "--method",
        "subspace",
        "--no-intervals",
    ]
    first = subprocess.run(
        [*command, "--out", str(tmp_path / "p.yaml")], capture_output=True, text=True, timeout=300
    )
    assert first.returncode == 0, first.stderr
    # The identified plant as the model: every one of its modes is listed, errors at round-off
    # of the plant file's continuous-to-discrete round trip.
    again = subprocess.run(
        [*command, "--json", "--model-plant", str(tmp_path / "p.yaml")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stderr
    output = json.loads(again.stdout)
    listed = output["model_modes"]
    # Without intervals no mode is checked against the data blocks: the list may hold more than
    # the three true modes, but exactly the plant's.
    assert len(listed) == len(output["modes"]) >= 3
    for entry in listed:
        assert abs(entry["frequency_error"]) < 1e-6 and abs(entry["damping_error"]) < 1e-4


def test_jackknife_of_leave_one_out_means_is_the_standard_error_of_the_mean():
    # For the mean, the delete-one jackknife variance equals s^2 / K exactly (Efron and Stein).
    from scipy.stats import t as student_t

    x = np.random.default_rng(5).normal(10.0, 0.3, size=10)
    leave_one_out = np.array([(x.sum() - xi) / (x.size - 1) for xi in x])
    replicates = np.stack([leave_one_out, np.full(10, 0.02)], axis=1)[:, None, :]
    bounds = uncertainty.jackknife_intervals(np.array([[x.mean(), 0.02]]), replicates)
    half = student_t.ppf(0.975, 9) * x.std(ddof=1) / np.sqrt(10)
    assert bounds[0, 0] == pytest.approx([x.mean() - half, x.mean() + half], rel=1e-12)
    assert bounds[0, 1] == pytest.approx([0.02, 0.02], rel=1e-12)  # no spread, no width


def test_a_wandering_pole_is_not_a_stable_mode_and_a_steady_one_is():
    def mode(f, z):
        return era.grade_mode(
            np.exp((-z + 1j * np.sqrt(1 - z * z)) * 2 * np.pi * f * 0.005), 0.005, 1.0, 1.0, [[1.0]]
        )

    diagram = []
    for k, order in enumerate(range(2, 22, 2)):
        steady = mode(10.0 * (1 + 0.001 * (-1) ** k), 0.02)  # 0.2 % jitter: continues
        wandering = mode(30.0 * (1 + 0.03 * k), 0.05)  # 3 % per order: never continues
        diagram.append((order, [steady, wandering]))
    chains = stabilization.stable_modes(diagram, 0.005)
    assert len(chains) == 1
    assert chains[0].frequency_hz == pytest.approx(10.0, rel=0.002)
    assert chains[0].orders == tuple(range(2, 22, 2))
    assert stabilization.select_order(diagram, chains) == 2
