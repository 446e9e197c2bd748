"""``experiment --law lqg=lqg.npz`` through the real graph, a short subset run: the report's
"Your controllers" rows for the LQG hold the numbers of its own bag (its voltage RMS is the
one computed from the recorded voltages of its window), paired against H-infinity and the PD
of the same group; the claims of the paper do not name it."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from your_laws import lqg_design

from acld_bringup.evidence import Interval
from acld_bringup.metrics import SessionMetrics, load_session, paired_response_db
from acld_controller.controller_file import save

pytestmark = pytest.mark.ros

#: The subset: one group (paper stack, ACLD, 20 C), white noise only, 0.3 x the session lengths.
SUBSET = [
    "--stacks", "paper", "--treatments", "acld", "--temperatures", "20", "--laws", "off,hinf,pd",
    "--signals", "white", "--no-identification", "--no-effort", "--no-swap", "--scale", "0.3",
    "--no-progress",
]  # fmt: skip


def _metrics(row: dict) -> SessionMetrics:
    fields = {k: Interval(**v) if isinstance(v, dict) and "log" in v else v for k, v in row.items()}
    return SessionMetrics(**fields)


@pytest.mark.timeout(1200)
def test_a_subset_experiment_reports_your_law_from_its_bag(tmp_path, design_cache, monkeypatch):
    monkeypatch.setenv("ACLD_CACHE_DIR", str(design_cache))
    save(lqg_design(), tmp_path / "lqg.npz", prewarp_hz=6.6)
    results = tmp_path / "results"
    done = subprocess.run(
        [
            "ros2",
            "run",
            "acld_bringup",
            "experiment",
            "--results",
            str(results),
            "--law",
            "lqg=lqg.npz",
            *SUBSET,
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=1100,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-4000:]
    manifest = yaml.safe_load((results / "manifest.yaml").read_text())
    assert manifest["plan"]["user_laws"] == {"lqg": str(tmp_path / "lqg.npz")}
    entry = next(s for s in manifest["sessions"] if s["law"] == "lqg")
    assert entry["name"] == "paper-acld-20C-lqg-white" and entry["node_law"] == "lqg"
    params = (results / f"{entry['bag']}.params.yaml").read_text()
    assert "controller: lqg" in params and str(tmp_path / "lqg.npz") in params

    # The numbers come from the bag: the voltage RMS of the recorded window, recomputed here.
    window = load_session(results / entry["bag"]).window(*entry["window_s"])
    volts_rms = float(np.sqrt(np.mean(window.voltage_v**2)))
    assert volts_rms > 1.0  # the law acted
    rows = {r["name"]: r for r in json.loads((results / "metrics.json").read_text())}
    mine = rows["paper-acld-20C-lqg-white"]
    assert mine["voltage_rms_v"] == pytest.approx(volts_rms, rel=1e-12)
    assert mine["samples"] == window.time_s.size
    report = (results / "report.md").read_text()
    section = report[report.index("## Your controllers") : report.index("## Results")]
    line = next(x for x in section.splitlines() if x.startswith("| paper-acld-20C-lqg-white |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1] == "lqg" and cells[7] == f"{volts_rms:.3g}"
    lqg, hinf, pd = (_metrics(rows[f"paper-acld-20C-{law}-white"]) for law in ("lqg", "hinf", "pd"))
    for cell, reference in ((cells[9], hinf), (cells[10], pd)):
        paired = paired_response_db(lqg, reference, "first_band")
        assert paired is not None and math.isfinite(paired.value)
        assert cell.startswith(f"{paired.value:+.1f} ["), (cell, paired)
    assert mine["peak_reduction_db"] is not None and mine["first_mode_damping"] is not None
    assert "| paper-acld-20C-hinf-white |" in section and "| paper-acld-20C-pd-white |" in section
    figure = results / "figures" / "your-controllers-paper-acld-20C.png"
    assert figure.is_file() and figure.stat().st_size > 10_000 and Path("figures") / figure.name
    claims = report[: report.index("## Your controllers")]
    assert "lqg" not in claims  # the paper's claims stay on the paper's laws
