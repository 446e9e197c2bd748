"""docs/your-controller.md, typed as it is written: every line of its ``bash`` blocks and every
``python`` block (saved under the name the text gives it) run in order in a scratch directory,
and what the page says they print (the comments' answers, the tables' numbers) checked against
what they print.

Lines that would change the workspace are not typed (:data:`NOT_TYPED`, with the reason).
"""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "your-controller.md"

#: Line prefixes not typed here, with the reason.
NOT_TYPED = {
    "source ./activate": "the tests run inside the activated environment",
    "cp -r ros_ws/src/acld_law_example": "it would add a package to the workspace under test",
    "(cd ros_ws &&": "it would rebuild the workspace under test",
}
#: How long one documented command may take, s (a 10 s lockstep session takes about 25 s).
COMMAND_TIMEOUT_S = 300
#: ... and the short experiment run (designs, four sessions, the model step and the report).
EXPERIMENT_TIMEOUT_S = 1200


def steps() -> list[tuple[str, str, str]]:
    """The page's blocks in order: ``("bash", line, comment)`` per command line (continuations
    joined) and ``("python", file name, code)`` per Python block, named by the nearest
    "save as `NAME`" before it."""
    text = PAGE.read_text()
    found: list[tuple[str, str, str]] = []
    for match in re.finditer(r"```(bash|python)\n(.*?)```", text, flags=re.S):
        kind, body = match.groups()
        if kind == "python":
            names = re.findall(r"[Ss]ave (?:this )?as `([^`]+)`", text[: match.start()])
            found.append(("python", names[-1], body))
            continue
        for line in body.replace("\\\n", " ").splitlines():
            command, _, comment = line.partition(" #")
            if command.strip():
                found.append(("bash", " ".join(command.split()), comment.strip()))
    return found


def run(command: str, cwd: Path) -> subprocess.CompletedProcess:
    shell = command.startswith("for ")  # a loop: the shell runs it, as typed
    experiment = command.startswith("ros2 run acld_bringup experiment")
    return subprocess.run(
        command if shell else shlex.split(command),
        shell=shell,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=EXPERIMENT_TIMEOUT_S if experiment else COMMAND_TIMEOUT_S,
        check=False,
    )


def check_experiment(results: Path, cwd: Path) -> None:
    """The experiment's report compares lqg with the built-in laws, from lqg's own bag: its
    "Your controllers" rows hold the numbers of that bag (the voltage RMS of its window,
    recomputed here), paired against H-infinity and the PD of the same group; the claims of
    the paper do not name it."""
    import json
    import math

    import numpy as np
    import yaml

    from acld_bringup.evidence import Interval
    from acld_bringup.metrics import SessionMetrics, load_session, paired_response_db

    manifest = yaml.safe_load((results / "manifest.yaml").read_text())
    assert manifest["plan"]["user_laws"] == {"lqg": str(cwd / "lqg.npz")}
    entry = next(s for s in manifest["sessions"] if s["law"] == "lqg")
    assert entry["name"] == "paper-acld-20C-lqg-white" and entry["node_law"] == "lqg"
    params = (results / f"{entry['bag']}.params.yaml").read_text()
    assert "controller: lqg" in params and str(cwd / "lqg.npz") in params
    # The numbers come from the bag: the voltage RMS of the recorded window, recomputed here.
    window = load_session(results / entry["bag"]).window(*entry["window_s"])
    volts = float(np.sqrt(np.mean(window.voltage_v**2)))
    assert volts > 1.0  # the law acted
    metrics = {m["name"]: m for m in json.loads((results / "metrics.json").read_text())}
    mine = metrics["paper-acld-20C-lqg-white"]
    assert mine["voltage_rms_v"] == pytest.approx(volts, rel=1e-12)
    assert mine["samples"] == window.time_s.size
    assert mine["peak_reduction_db"] is not None and mine["first_mode_damping"] is not None
    report = (results / "report.md").read_text()
    section = report[report.index("## Your controllers") : report.index("## Results")]
    row = next(x for x in section.splitlines() if x.startswith("| paper-acld-20C-lqg-white |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "lqg" and cells[7] == f"{volts:.3g}", row

    def session_metrics(law: str) -> SessionMetrics:
        found = metrics[f"paper-acld-20C-{law}-white"]
        return SessionMetrics(
            **{k: Interval(**v) if isinstance(v, dict) and "log" in v else v for k, v in found.items()}
        )

    lqg, hinf, pd = (session_metrics(law) for law in ("lqg", "hinf", "pd"))
    for cell, reference in ((cells[9], hinf), (cells[10], pd)):
        paired = paired_response_db(lqg, reference, "first_band")
        assert paired is not None and math.isfinite(paired.value)
        assert cell.startswith(f"{paired.value:+.1f} ["), (cell, paired)
    assert "| paper-acld-20C-hinf-white |" in section and "| paper-acld-20C-pd-white |" in section
    figure = results / "figures" / "your-controllers-paper-acld-20C.png"
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert "## Claims outside this run's plan" in report
    assert "lqg" not in report[: report.index("## Your controllers")]  # the paper's claims: its laws


def table_rows(after: str) -> list[list[str]]:
    """The cells of the first Markdown table after the text ``after``."""
    text = PAGE.read_text()
    rows = []
    for line in text[text.index(after) :].splitlines()[1:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if not set(cells[0]) <= set("-"):
            rows.append(cells)
    return rows[1:]  # without the header


def numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+", text)]


def check_compare(out: str) -> None:
    """compare.py prints what the page's table of dampings says."""
    printed = {line.split()[0]: numbers(line) for line in out.splitlines() if line.strip()}
    for law, mode1, mode2 in table_rows("Measured (`python compare.py`"):
        name = law.split()[0]
        # Printed: f1, zeta1 open, zeta1 closed, f2, zeta2 open, zeta2 closed.
        f1, z1o, z1, _, z2o, z2 = printed[name]
        doc1, doc2 = numbers(mode1), numbers(mode2)
        assert doc1 == [z1o, z1, f1] and doc2 == [z2o, z2], (name, printed[name], mode1, mode2)


def check_rms(out: str) -> None:
    """rms.py prints the page's table of RMS values, within 2 % (the swap at 1 s lands on a
    sample that depends on the machine's timing)."""
    printed = {line.split(":")[0]: numbers(line) for line in out.splitlines() if ":" in line}
    for law, tip, volts in table_rows("Measured (`python rms.py`"):
        name = law.split()[0]
        got_tip, got_volts = printed[name]
        assert got_tip == pytest.approx(numbers(tip)[0], rel=0.02, abs=0.1), (name, out)
        assert got_volts == pytest.approx(numbers(volts)[0], rel=0.02, abs=0.1), (name, out)


def test_the_walkthrough_runs_as_typed(launch, tmp_path, design_cache, monkeypatch):
    monkeypatch.setenv("ACLD_CACHE_DIR", str(design_cache))
    typed = []
    for kind, what, body in steps():
        if kind == "python":
            (tmp_path / what).write_text(body)
            continue
        command, comment = what, body
        if any(command.startswith(prefix) for prefix in NOT_TYPED):
            continue
        typed.append(command)
        if command.startswith("ros2 run acld_controller hinf"):
            node = launch(shlex.split(command), name="controller", cwd=tmp_path)
            ready = run("ros2 param get /acld_controller controller", tmp_path)
            for _ in range(60):
                if ready.returncode == 0:
                    break
                ready = run("ros2 param get /acld_controller controller", tmp_path)
            assert ready.stdout.strip() == "String value is: lqg", ready.stderr + node.output()
            continue
        result = run(command, tmp_path)
        said = result.stdout + result.stderr
        if comment.startswith("refused: "):
            assert result.returncode == 1, said
            assert result.stderr.startswith("Setting parameter failed: " + comment[len("refused: ") :]), said
            continue
        assert result.returncode == 0, f"{command}\n{said[-3000:]}"
        if comment.startswith("Additional constraints: "):
            assert comment in result.stdout, said
        if command.startswith("ros2 param set"):
            assert result.stdout.strip() == "Set parameter successful", said
        if command.startswith("ros2 run acld_bringup graph"):
            assert "refused" not in said, said
            if "--set" in command:
                assert "controller -> lqg" in said, said
            else:  # the law from the first sample, as the session's parameter file says
                bag_name = command.split("--bag ")[1].split()[0]
                params = (tmp_path / f"{bag_name}.params.yaml").read_text()
                assert "controller: lqg" in params, params
        if command.startswith("ros2 run acld_bringup experiment"):
            check_experiment(tmp_path / command.split("--results ")[1].split()[0], tmp_path)
        if command == "python compare.py":
            check_compare(result.stdout)
        if command == "python rms.py":
            check_rms(result.stdout)
    assert "python design_lqg.py" in typed and "python rms.py" in typed and "python compare.py" in typed
    assert any(command.startswith("ros2 run acld_bringup experiment --law lqg=lqg.npz") for command in typed)
    assert (tmp_path / "lqg.npz").is_file()
