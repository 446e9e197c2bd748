"""The issue's targets on the beam model, and the design command.

Targets (ACLD, paper stack, 20 C): the H-infinity design at least doubles the first-mode
damping, no other mode below the Nyquist frequency loses damping (within 1 %, reported), and
the voltage for a sinusoidal speaker force of the design disturbance stays inside 200 V.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from controller_plants import modal_plant

from acld_controller.controller_file import read_controller
from acld_controller.design import (
    PACKAGED_DESIGNS,
    built_in_plant,
    cached_design,
    design_controller,
    design_key,
    loop_modes,
)
from acld_controller.design_cli import main
from acld_controller.loop import close_loop, design_delay, sampled_design_plant
from acld_core.contract import ACTUATION_DELAY_S
from acld_core.formats import write_plant
from acld_core.linsys import frequency_response
from acld_core.sampling import zoh

DT = 0.005


@pytest.fixture(scope="module")
def acld():
    plant = built_in_plant("acld", 20.0, "paper")
    return plant, design_controller(plant, "hinf"), design_controller(plant, "pd")


def test_hinf_at_least_doubles_first_mode_damping_without_taking_it_from_other_modes(acld):
    plant, hinf, _ = acld
    summary = hinf.summary
    assert summary["stable"] and summary["reduced_stabilizes"]
    open_modes, closed_modes = summary["open_loop_modes"], summary["closed_loop_modes"]
    first_open, first_closed = open_modes[0]["damping_ratio"], closed_modes[0]["damping_ratio"]
    assert first_closed >= 2.0 * first_open
    for o, c in zip(open_modes[1:], closed_modes[1:], strict=True):
        if o["frequency_hz"] < 0.5 / DT:
            assert c["damping_ratio"] >= 0.99 * o["damping_ratio"], (o, c)
    assert summary["gamma"] <= 1.0 + 1e-3  # the W1 selection's bisection width
    assert summary["reduced_order"] == 2 and summary["full_order"] > 2


def test_voltage_stays_inside_its_limit_for_the_design_disturbance(acld):
    plant, hinf, _ = acld
    disturbance = hinf.summary["weights"]["disturbance_n"]
    loop = close_loop(sampled_design_plant(plant, DT), hinf.controller.matrices)
    f = np.concatenate([np.logspace(-1, math.log10(99.0), 3000), np.linspace(5.0, 9.0, 2000)])
    volts_per_newton = np.abs(loop.frequency_response(f)[1, 0])
    assert disturbance * np.max(volts_per_newton) <= 200.0


def test_pd_reaches_its_damping_target_on_the_beam(acld):
    _, _, pd = acld
    summary = pd.summary
    assert summary["closed_loop_modes"][0]["damping_ratio"] == pytest.approx(
        summary["damping_target"], rel=0.02
    )


def test_design_command_from_an_identified_discrete_plant(tmp_path, capsys):
    """An ERA fit arrives as a dt = 0.005 plant file: design, JSON keys, plots, controller file."""
    plant_path = write_plant(tmp_path / "plant.yaml", zoh(modal_plant(), DT))
    out = tmp_path / "controller.yaml"
    code = main(
        [
            "--plant",
            str(plant_path),
            "--law",
            "hinf",
            "--out",
            str(out),
            "--plots",
            str(tmp_path / "figs"),
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("law", "gamma", "full_order", "reduced_order", "open_loop_modes", "closed_loop_modes"):
        assert key in result
    assert result["law"] == "hinf" and result["reduced_order"] == 2 and 0 < result["gamma"] <= 1
    assert result["open_loop_modes"][0]["frequency_hz"] == pytest.approx(7.0, rel=1e-6)
    controller = read_controller(out)
    assert controller.law == "hinf" and controller.dt == DT and controller.order == 2
    assert close_loop(zoh(modal_plant(), DT), controller.matrices).stable
    figures = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert figures == [
        "figure10_weights.png",
        "figure11_controllers.png",
        "figure12_damping.png",
        "figure13_uncertainty.png",
    ]
    for name in figures:
        assert (tmp_path / "figs" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_design_command_refuses_bad_input_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "controller.yaml"
    assert main(["--plant", str(tmp_path / "absent.yaml"), "--out", str(out)]) == 2
    assert "cannot read plant file" in capsys.readouterr().err
    bad = tmp_path / "design.yaml"
    bad.write_text("hinf: {w1gain: 3}\n")
    assert (
        main(
            [
                "--plant",
                str(write_plant(tmp_path / "p.yaml", modal_plant())),
                "--design-file",
                str(bad),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "unknown H-infinity weight keys" in capsys.readouterr().err
    assert not out.exists()


def test_hand_tuned_weights_from_a_design_file(tmp_path, capsys):
    design_file = tmp_path / "design.yaml"
    design_file.write_text("hinf:\n  w1_gain: 0.01\n  disturbance_n: 0.005\npd:\n  damping_factor: 2.0\n")
    plant_path = write_plant(tmp_path / "p.yaml", modal_plant())
    out = tmp_path / "c.yaml"
    assert (
        main(["--plant", str(plant_path), "--design-file", str(design_file), "--out", str(out), "--json"])
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["weights"]["w1_gain"] == 0.01 and result["w1_selection"] == []
    assert (
        main(
            [
                "--plant",
                str(plant_path),
                "--design-file",
                str(design_file),
                "--law",
                "pd",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["closed_loop_modes"][0]["damping_ratio"] == pytest.approx(2 * 0.02, rel=0.01)


def test_loop_modes_report_the_mode_the_tip_shows(acld):
    plant, hinf, _ = acld
    open_modes, closed_modes = loop_modes(plant, hinf.controller.matrices)
    assert [m.frequency_hz for m in open_modes] == pytest.approx(
        [m["frequency_hz"] for m in hinf.summary["open_loop_modes"]]
    )
    assert all(c is not None for c in closed_modes)


@pytest.mark.ros
def test_a_pd_designed_to_the_hinf_first_mode_damping_reaches_it_through_the_command(design_cache, tmp_path):
    """The comparison at equal damping: ``design --law pd --damping-target`` (as typed), to
    the damping of the H-infinity design the node runs (the shipped one: no synthesis here)."""
    import subprocess

    plant = built_in_plant("acld", 20.0, "paper")
    hinf, _ = cached_design(plant, "hinf", None, DT, design_cache)
    zeta = loop_modes(plant, hinf.matrices)[1][0].damping_ratio
    out = tmp_path / "pd-equal.yaml"
    command = [
        "ros2", "run", "acld_controller", "design", "--treatment", "acld", "--temperature", "20",
        "--law", "pd", "--damping-target", repr(zeta), "--out", str(out), "--json",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout[done.stdout.index("{") :])
    assert summary["damping_target"] == pytest.approx(zeta, rel=1e-6)
    assert summary["closed_loop_modes"][0]["damping_ratio"] == pytest.approx(zeta, rel=0.02)
    assert read_controller(out).law == "pd"
    refused = subprocess.run(
        [*command[:9], "hinf", "--damping-target", "0.05", "--out", str(tmp_path / "x.yaml")],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert refused.returncode == 2 and "use it with --law pd" in refused.stderr
    assert not (tmp_path / "x.yaml").exists()


@pytest.mark.ros
def test_the_design_command_writes_the_best_pd_of_its_gain_sweep(tmp_path):
    """``design --law pd --damping-sweep 2,6,10 --filter-ratio 3`` on the AC/PCLD beam (as
    the README types it): x10 keeps less than the gain margin of 2, so x6, which attenuates the
    first-mode sine more than x2, is written; bad sweeps are refused with status 2."""
    import subprocess

    out = tmp_path / "pd-best.yaml"
    command = [
        "ros2", "run", "acld_controller", "design", "--treatment", "acpcld", "--law", "pd",
        "--filter-ratio", "3", "--out", str(out), "--json", "--damping-sweep",
    ]  # fmt: skip
    done = subprocess.run([*command, "2,6,10"], capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout[done.stdout.index("{") :])
    sweep = summary["sweep"]
    assert [row["factor"] for row in sweep["rows"]] == [2.0, 6.0, 10.0]
    two, six, ten = sweep["rows"]
    assert two["rated"] and six["rated"] and not ten["rated"]
    assert ten["gain_margin"] < sweep["min_gain_margin"] == 2.0 <= six["gain_margin"] < two["gain_margin"]
    assert six["attenuation_db"] > two["attenuation_db"] + 6.0  # x3 the damping: about +9.5 dB
    assert sweep["best_factor"] == 6.0
    open_zeta = summary["open_loop_modes"][0]["damping_ratio"]
    assert summary["damping_target"] == pytest.approx(6.0 * open_zeta, rel=1e-9)
    assert summary["closed_loop_modes"][0]["damping_ratio"] == pytest.approx(six["zeta1"], rel=1e-9)
    assert summary["options"]["filter_ratio"] == 3.0 and read_controller(out).law == "pd"
    for bad, why in (("0.5,2", "must be finite and > 1"), ("2,x", "comma-separated numbers")):
        refused = subprocess.run(
            [*command[:-2], "--out", str(tmp_path / "x.yaml"), "--damping-sweep", bad],
            capture_output=True, text=True, timeout=300, check=False,
        )  # fmt: skip
        assert refused.returncode == 2 and why in refused.stderr, refused.stderr
    assert not (tmp_path / "x.yaml").exists()


def test_designs_include_the_actuation_delay_and_record_it(acld):
    """The default design plant is the beam whose voltage acts ACTUATION_DELAY_S after each
    sample: one more state (the previous voltage), and the delay in the controller's meta."""
    plant, hinf, pd = acld
    for design in (hinf, pd):
        assert design.summary["actuation_delay_s"] == ACTUATION_DELAY_S
        assert design.controller.meta["design"]["actuation_delay_s"] == ACTUATION_DELAY_S
    sampled = sampled_design_plant(plant, DT)
    assert sampled.n_states == plant.n_states + 1 and sampled.meta["input_delay_s"] == ACTUATION_DELAY_S
    # The closed-loop modes are those of the delayed loop: here the delay costs the PD some of
    # its second-mode damping, which the loop without delay does not show.
    with_delay = pd.summary["closed_loop_modes"][1]["damping_ratio"]
    without = loop_modes(plant, pd.controller.matrices, DT, actuation_delay_s=0.0)[1][1].damping_ratio
    assert with_delay < without


@pytest.mark.parametrize("law", ["pd", "hinf"])
def test_no_delay_gives_the_designs_made_before_the_delay_existed(law):
    """``actuation_delay_s = 0``: the key of the design shipped with the package (made before the
    delay existed, on another machine) and its matrices, to the rounding of that machine (the
    plant's last bits move the PD's secant iteration by 6e-9 relative; a delay, or any design
    change, moves them by percent)."""
    plant = built_in_plant("acld", 20.0, "paper")
    shipped = read_controller(PACKAGED_DESIGNS / f"{law}-{design_key(plant, law, None, DT)}.yaml")
    assert design_key(plant, law, None, DT, 0.0) == design_key(plant, law, None, DT)
    assert "actuation_delay_s" not in shipped.meta["design"]
    fresh = design_controller(plant, law, actuation_delay_s=0.0)
    assert fresh.summary["actuation_delay_s"] == 0.0
    # The law's response, not its matrices: a realization is only defined up to the signs of
    # its states (the H-infinity reduction returns another sign of one state here).
    f = np.logspace(-1, math.log10(0.45 / DT), 200)
    ours = frequency_response(*fresh.controller.matrices, f, dt=DT)
    theirs = frequency_response(*shipped.matrices, f, dt=DT)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6 * np.max(np.abs(theirs)))


def test_the_design_key_ignores_the_last_bits_of_the_plant_and_sees_a_real_change():
    plant = built_in_plant("acld", 20.0, "paper")
    key = design_key(plant, "pd", None, DT)
    rng = np.random.default_rng(3)
    jittered = replace(plant, A=plant.A * (1 + 1e-14 * rng.standard_normal(plant.A.shape)))
    assert design_key(jittered, "pd", None, DT) == key  # another machine's rounding
    assert design_key(built_in_plant("acld", 20.5, "paper"), "pd", None, DT) != key
    assert design_key(plant, "pd", None, DT, 0.002) != key and design_key(plant, "hinf", None, DT) != key


def test_design_command_takes_the_delay_and_refuses_one_beyond_a_period(tmp_path, capsys):
    plant_path = tmp_path / "modal.yaml"
    write_plant(plant_path, modal_plant())
    out = tmp_path / "pd.yaml"
    args = ["--plant", str(plant_path), "--law", "pd", "--out", str(out), "--json"]
    assert main([*args, "--actuation-delay-s", "0.001"]) == 0
    assert json.loads(capsys.readouterr().out)["actuation_delay_s"] == 0.001
    assert read_controller(out).meta["design"]["actuation_delay_s"] == 0.001
    out.unlink()
    assert main([*args, "--actuation-delay-s", "0.006"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("design: ") and "delay_s must lie in [0, dt]" in err and "\n" not in err
    assert not out.exists()


def test_node_cache_finds_the_shipped_designs_and_takes_no_option_of_one_file(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("ACLD_CACHE_DIR", str(tmp_path))
    assert main(["--node-cache", "--treatment", "acpcld", "--stack", "stiff", "--json"]) == 0
    made = json.loads(capsys.readouterr().out)
    assert [(row["law"], row["source"]) for row in made["node_cache"]] == [
        ("hinf", "shipped"),
        ("pd", "shipped"),
    ]
    stiff = built_in_plant("acpcld", 20.0, "stiff")
    for row in made["node_cache"]:
        key = design_key(stiff, row["law"], None, DT, ACTUATION_DELAY_S)
        assert row["path"] == str(PACKAGED_DESIGNS / f"{row['law']}-{key}.yaml")
    assert made["cache_dir"] == str(tmp_path) and list(tmp_path.iterdir()) == []  # nothing designed
    assert main(["--node-cache", "--law", "pd", "--damping-target", "0.1"]) == 2
    assert capsys.readouterr().err.strip() == (
        "design: --node-cache makes the node's default designs of both laws: not with --damping-target, --law"
    )
    with pytest.raises(SystemExit):
        main(["--node-cache", "--out", str(tmp_path / "c.yaml")])  # one or the other
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("law", ["pd", "hinf"])
def test_the_shipped_default_designs_are_what_the_design_code_makes_now(law, tmp_path):
    """The node's default model (acld, paper, 20 C, the contract's delay) loads a shipped file:
    designing it again gives the same law, so the file cannot go stale; no design is cached."""
    plant = built_in_plant("acld", 20.0, "paper")
    delay = design_delay(plant, None)
    name = f"{law}-{design_key(plant, law, None, DT, delay)}.yaml"
    shipped = read_controller(PACKAGED_DESIGNS / name)
    loaded, from_file = cached_design(plant, law, None, DT, tmp_path)
    assert from_file and list(tmp_path.iterdir()) == []
    np.testing.assert_array_equal(loaded.matrices[0], shipped.matrices[0])
    fresh = design_controller(plant, law, actuation_delay_s=delay)
    f = np.logspace(-1, math.log10(0.45 / DT), 200)
    ours = frequency_response(*fresh.controller.matrices, f, dt=DT)
    theirs = frequency_response(*shipped.matrices, f, dt=DT)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6 * np.max(np.abs(theirs)))


def test_a_design_runs_on_one_blas_thread_whatever_the_caller_set(monkeypatch):
    """The shipped designs are the bits of a one-thread BLAS: the design pins it (and restores
    the caller's setting), so a design does not change with the thread count."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import acld_controller.design as design_module

    seen: list[int] = []
    close = design_module.close_loop

    def recording(*args, **kwargs):
        seen.extend(lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas")
        return close(*args, **kwargs)

    monkeypatch.setattr(design_module, "close_loop", recording)
    with threadpool_limits(limits=2, user_api="blas"):
        before = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
        design_module.design_controller(modal_plant(), "pd")
        after = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert seen and set(seen) == {1}
    assert after == before
