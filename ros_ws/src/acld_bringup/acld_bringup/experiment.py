"""``ros2 run acld_bringup experiment`` (what ``make demo`` runs): the paper's study end to end.

Every session runs through the real node graph (``ros2 run acld_bringup graph``, lockstep, so
a session of a few seconds of sim time takes a few seconds of wall time), two at a time on
separate ROS domains, and is recorded to a bag under ``RESULTS/bags/``. The steps:

1. designs: ``ros2 run acld_controller design`` once per stack, treatment and law, from the
   20 C model: H-infinity and the PD rule each at its own best, then a PD designed to the
   H-infinity design's first-mode damping (``pd_eq``, the equal-damping pair the claims are
   judged on) and, for the control effort at equal damping, an AC/PCLD PD designed to the
   ACLD H-infinity design's damping; every design includes the actuation delay, every PD has
   its derivative filter at :data:`acld_bringup.protocol.PD_FILTER_RATIO` x its first mode;
2. identification (20 C, each stack and treatment): white force on the speaker and a white
   voltage on the actuator (the graph's excitation source instead of the controller), then
   ``ros2 run acld_identification era`` on each bag and an H-infinity redesign from each
   identified ACLD model (``design --plant``, the paper's route), run in closed loop;
3. closed loop, on the ``paper`` and the ``stiff`` stack: {ACLD, AC/PCLD} x {20 C, 50 C} x
   {open loop, PD at the H-infinity damping, PD at its own best, H-infinity designed at 20 C}
   x {white, sine at the first mode}, the speaker's amplitudes of each group chosen from the
   twin so that no loop of it saturates (:func:`session_amplitudes`); a run with more
   voltage samples at the limit than the tolerance runs again at half the amplitudes
   (:func:`session_step`);
4. control effort (Figure 18): as in the paper, the same one-sample impulse goes into the
   controller's input (``input_impulse_m`` of the controller node, in metres of laser reading)
   of the H-infinity loop of each treatment, and of the PD loops at equal damping, at 20 C on
   a quiet beam (no speaker, no laser noise), on both stacks; the voltages are compared;
5. a live swap: ACLD at 20 C under white noise, open loop -> PD -> H-infinity through the
   controller's parameter service while the session runs;
6. the report (``results/report.md``), computed from the bags.

``results/manifest.yaml`` lists every step with its files and wall time, and every graph run
with the size and SHA-256 of each file of its bag as the worker that ran it wrote them.

Where the steps run: a local Dask cluster (``--jobs``) or an existing one (``--scheduler``),
with ``--results`` on storage every worker shares, or with ``--return-bags`` each worker sends
its steps' files (bags, logs, designs, identified plants) back to the client, which writes them
under ``--results`` (see :mod:`acld_bringup.engine`); the ERA step is then given the bag it
identifies.
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from acld_bringup import report
from acld_bringup.cli import comma_subset, comma_temperatures
from acld_bringup.engine import Engine, EngineError
from acld_bringup.errors import ExperimentError
from acld_bringup.evidence import MATERIAL_DB
from acld_bringup.graph_plan import default_params_file, read_params_file
from acld_bringup.labels import PD_EFFORT, PD_EQUAL, SESSION_LAWS
from acld_bringup.metrics import load_session, saturation_count
from acld_bringup.metrics import session_name_for as session_name
from acld_bringup.protocol import (
    CLIPPED_FRACTION_TOLERANCE,
    PD_FILTER_RATIO,
    RERUN_AMPLITUDE_FACTOR,
    RERUN_ATTEMPTS,
    VOLTAGE_BUDGET_FRACTION,
    Amplitudes,
    choose_amplitudes,
    clipped_fraction_ok,
    mode2_change_prediction,
    model_evidence,
    spillover_white_length,
    voltage_gains,
)
from acld_bringup.your_controllers import LawOptionError, parse_law_options
from acld_controller.controller_file import read_controller
from acld_controller.design import built_in_plant, default_cache_dir
from acld_controller.design import design_key as design_cache_key
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    ACTUATION_DELAY_S,
    BEAM_NODE,
    CONTROLLER_NODE,
    CONTROLLER_OFF,
    DESIGN_TEMPERATURE_C,
    EXCITATION_NODE,
    HOT_TEMPERATURE_C,
    LAWS,
    MANIFEST,
    MANIFEST_FORMAT,
    SAMPLE_PERIOD_S,
    SAMPLE_RATE_HZ,
    SPEAKER_FORCE,
    SPEAKER_NODE,
    STACKS,
    VOLTAGE_LIMIT_V,
)
from acld_core.domains import claimed_domain
from acld_core.formats import write_manifest
from acld_core.parameters import comma_list
from acld_plant.beam import beam_model
from acld_plant.waveforms import SpeakerSignal

TEMPERATURES_C = (DESIGN_TEMPERATURE_C, HOT_TEMPERATURE_C)
#: The order the session laws (acld_bringup.labels) run in: the PD at its own best last (open
#: loop, the PD at equal damping, H-infinity, then the PD at its own best).
RUN_ORDER = (*(law for law in SESSION_LAWS if law != "pd"), "pd")
SIGNALS = ("sine", "white")
#: The graph's controller law of each session law label.
NODE_LAW = {CONTROLLER_OFF: CONTROLLER_OFF, "pd": "pd", "hinf": "hinf", PD_EQUAL: "pd", PD_EFFORT: "pd"}


@dataclass(frozen=True)
class Durations:
    """Session lengths in sim seconds.

    ``white_s`` is the white-noise window at the design temperature (20 C), where the first
    two modes' damping is judged; ``white_hot_s`` the one at the other temperatures, where the
    claims rest on the sine and the spectra only.
    """

    sine_s: float = 5.0
    white_s: float = 20.0
    white_hot_s: float = 8.0
    identification_s: float = 24.0
    effort_s: float = 3.0
    swap_s: float = 15.0

    def scaled(self, factor: float) -> Durations:
        return Durations(*(value * factor for value in asdict(self).values()))


@dataclass(frozen=True)
class Session:
    """One graph session of the experiment (see ``graph_plan.SessionOptions`` for the fields).

    ``law`` is the session's law label (``off``, ``pd``, ``pd_eq``, ``hinf``, ...); the graph
    runs :data:`NODE_LAW` of it.
    """

    name: str
    kind: str
    stack: str
    treatment: str
    temperature_c: float
    law: str | None
    signal: str
    duration_s: float
    controller_file: str = ""
    design: str = ""
    excitation_v: float = 0.0
    swaps: tuple[tuple[float, str], ...] = ()
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    changes: tuple[tuple[float, str, str, Any], ...] = ()
    windows: tuple[tuple[str, str, float, float], ...] = ()

    def views(self) -> tuple[tuple[str, str, float, float], ...]:
        """(name, speaker signal, start s, stop s) of each part of the run the report shows."""
        return self.windows or ((self.name, self.signal, 0.0, self.duration_s),)


@dataclass
class Plan:
    """What the experiment runs (built by :func:`make_plan`, pure)."""

    treatments: tuple[str, ...] = ACTIVE_TREATMENTS
    temperatures_c: tuple[float, ...] = TEMPERATURES_C
    stacks: tuple[str, ...] = STACKS
    laws: tuple[str, ...] = RUN_ORDER
    signals: tuple[str, ...] = SIGNALS
    identification: bool = True
    effort: bool = True
    swap: bool = True
    durations: Durations = field(default_factory=Durations)
    #: Standard deviation of the speaker's white force, N (the sine's peak is ``sine_amplitude_n``).
    speaker_amplitude_n: float = 0.008
    sine_amplitude_n: float = 0.004
    #: Upper -6 dB edge of the speaker's white band: 0.45 x the 200 Hz sample rate, Hz.
    white_high_hz: float = 0.45 * SAMPLE_RATE_HZ
    excitation_v: float = 40.0
    #: Figure 18: impulse into the controller's input, m of laser reading (small enough that no
    #: loop saturates: the ratio is that of the linear loops).
    effort_impulse_m: float = 2e-5
    voltage_limit_v: float = VOLTAGE_LIMIT_V
    #: Time from a sample's instant to the moment its voltage acts, s: given to the beam
    #: (``actuation_delay_s``) and to every design (``design --actuation-delay-s``).
    actuation_delay_s: float = ACTUATION_DELAY_S
    #: The PD at its own best (the PD rule's, tuned at 20 C as the paper's) runs at these
    #: temperatures: at 20 C beside the equal-damping pair, at 50 C for the paper's claim that
    #: the PD tuned at 20 C does worse than open loop there.
    own_best_temperatures_c: tuple[float, ...] = (DESIGN_TEMPERATURE_C, HOT_TEMPERATURE_C)
    #: The predicted voltage RMS of every closed-loop window stays under this fraction of the
    #: limit (:func:`acld_bringup.protocol.choose_amplitudes`).
    voltage_budget_fraction: float = VOLTAGE_BUDGET_FRACTION
    #: A closed-loop run with more of its voltage samples at the limit runs again at lower
    #: amplitudes (:func:`acld_bringup.protocol.clipped_fraction_ok`).
    clipped_fraction_tolerance: float = CLIPPED_FRACTION_TOLERANCE
    #: Stacks whose effort sessions include the H-infinity loops at their own best (the paper's
    #: Figure 18); the PD pair at equal damping runs on every stack.
    effort_own_best_stacks: tuple[str, ...] = ("paper",)
    seed: int = 1
    #: Your laws (``--law NAME=FILE``): ``(name, controller file)``, each run in every
    #: closed-loop group beside the built-in laws, at the group's amplitudes
    #: (:mod:`acld_bringup.your_controllers`).
    user_laws: tuple[tuple[str, str], ...] = ()


#: Figure 18: session time of the impulse into the controller, s (the loop is at rest before).
EFFORT_IMPULSE_AT_S = 0.5


def design_key(stack: str, treatment: str, law: str) -> str:
    return f"{stack}-{treatment}-{law}"


def white_length(plan: Plan, temperature_c: float) -> float:
    return plan.durations.white_s if temperature_c == DESIGN_TEMPERATURE_C else plan.durations.white_hot_s


def _beam(plan: Plan, **extra: Any) -> dict[str, Any]:
    return {"seed": plan.seed, "actuation_delay_s": plan.actuation_delay_s, **extra}


def _speaker(plan: Plan, seed: int, signal: str = "white") -> dict[str, Any]:
    return {
        "amplitude_n": plan.speaker_amplitude_n,
        "white_high_hz": plan.white_high_hz,
        "seed": seed,
        "signal": signal,
    }


def newtons(value: float) -> float:
    """A force for a parameter file, N, to 6 significant digits."""
    return float(f"{value:.6g}")


def closed_loop_sessions(
    plan: Plan,
    first_mode_hz: Callable[[str, str, float], float],
    amplitudes: Mapping[tuple[str, str, float], Amplitudes] | None = None,
    white_lengths: Mapping[tuple[str, str, float], float] | None = None,
) -> list[Session]:
    """The closed-loop matrix; ``first_mode_hz(stack, treatment, temperature)`` sets the sine,
    ``amplitudes[(stack, treatment, temperature)]`` the speaker's white standard deviation and
    sine peak (default the plan's nominal ones), ``white_lengths[...]`` the white window (s;
    default :func:`white_length`), the same for every law of the group.

    One graph run per stack, treatment, temperature and law: the speaker plays white noise
    first, then is switched to the sine at the first mode (and its sine amplitude) through its
    parameter service (one start-up for both signals; white first, because its response has
    decayed long before the sine's steady state is fitted over the second half of its window).
    Each signal's window is reported as a session of its own. Your laws (``plan.user_laws``)
    follow the built-in ones in every group, each from its controller file.
    """
    signals = [signal for signal in ("white", "sine") if signal in plan.signals]
    files = dict(plan.user_laws)
    sessions = []
    for stack in plan.stacks:
        for treatment in plan.treatments:
            for temperature in plan.temperatures_c:
                chosen = (amplitudes or {}).get((stack, treatment, temperature))
                white_n = chosen.white_n if chosen else plan.speaker_amplitude_n
                sine_n = chosen.sine_n if chosen else plan.sine_amplitude_n
                for law in (*plan.laws, *files):
                    if law == "pd" and temperature not in plan.own_best_temperatures_c:
                        continue
                    speaker = _speaker(plan, plan.seed, signals[0])
                    speaker["amplitude_n"] = newtons(sine_n if signals[0] == "sine" else white_n)
                    if "sine" in signals:
                        speaker["frequency_hz"] = round(first_mode_hz(stack, treatment, temperature), 3)
                    windows, changes, start = [], [], 0.0
                    for signal in signals:
                        length = (
                            plan.durations.sine_s
                            if signal == "sine"
                            else (white_lengths or {}).get(
                                (stack, treatment, temperature), white_length(plan, temperature)
                            )
                        )
                        name = session_name(stack, treatment, temperature, law, signal)
                        windows.append((name, signal, round(start, 6), round(start + length, 6)))
                        if start > 0:
                            changes.append((round(start, 6), SPEAKER_NODE, "amplitude_n", newtons(sine_n)))
                            changes.append((round(start, 6), SPEAKER_NODE, "signal", signal))
                        start += length
                    sessions.append(
                        Session(
                            name=f"{stack}-{treatment}-{temperature:.0f}C-{law}",
                            kind="closed_loop",
                            stack=stack,
                            treatment=treatment,
                            temperature_c=temperature,
                            law=law,
                            signal=signals[0],
                            duration_s=round(start, 6),
                            design=design_key(stack, treatment, law)
                            if law not in (CONTROLLER_OFF, *files)
                            else "",
                            controller_file=files.get(law, ""),
                            overrides={SPEAKER_NODE: speaker, BEAM_NODE: _beam(plan)},
                            changes=tuple(changes),
                            windows=tuple(windows),
                        )
                    )
    return sessions


def session_noise_m() -> float:
    """The laser noise every session with noise runs with (the base parameter file's beam
    ``sensor_noise_m``), m per sample; 0 when it names none."""
    template = default_params_file()
    base = read_params_file(template) if template else {}
    return float(((base.get(BEAM_NODE) or {}).get("ros__parameters") or {}).get("sensor_noise_m", 0.0))


def session_amplitudes(
    plan: Plan,
    design_file: Callable[[str], Path],
    designed: set[str],
    first_mode_hz: Callable[[str, str, float], float],
) -> dict[tuple[str, str, float], Amplitudes]:
    """The speaker's amplitudes of every closed-loop group (stack, treatment, temperature),
    from the twin's model and the group's designed laws
    (:func:`acld_bringup.protocol.choose_amplitudes`); a group with no designed law keeps the
    nominal amplitudes (it has only its open loop)."""
    noise = session_noise_m()
    band = (SpeakerSignal().white_low_hz, plan.white_high_hz)
    laws: dict[str, Any] = {}
    out = {}
    for stack in plan.stacks:
        for treatment in plan.treatments:
            for temperature in plan.temperatures_c:
                gains = {}
                for law in plan.laws:
                    key = design_key(stack, treatment, law)
                    if law == CONTROLLER_OFF or key not in designed:
                        continue
                    if law == "pd" and temperature not in plan.own_best_temperatures_c:
                        continue
                    if key not in laws:
                        laws[key] = read_controller(design_file(key)).matrices
                    try:
                        gains[law] = voltage_gains(
                            stack,
                            treatment,
                            temperature,
                            laws[key],
                            first_mode_hz(stack, treatment, temperature),
                            band,
                            plan.actuation_delay_s,
                        )
                    except ValueError:  # unstable there: its session shows it, no budget to keep
                        continue
                if gains:
                    out[(stack, treatment, temperature)] = choose_amplitudes(
                        gains,
                        noise,
                        plan.voltage_limit_v,
                        plan.speaker_amplitude_n,
                        plan.sine_amplitude_n,
                        plan.voltage_budget_fraction,
                    )
    return out


def spillover_lengths(
    plan: Plan,
    design_file: Callable[[str], Path],
    designed: set[str],
    amplitudes: Mapping[tuple[str, str, float], Amplitudes],
) -> dict[tuple[str, str, float], dict[str, Any]]:
    """The white window of each stack's spillover group (ACLD, 20 C), chosen from the twin
    (:func:`acld_bringup.protocol.spillover_white_length` of each judged loop's
    :func:`acld_bringup.protocol.mode2_change_prediction`, the equal-damping PD and
    H-infinity): ``{(stack, "acld", 20.0): {white_s, factor, binding, capped, predictions,
    nominal_s}}``; a group without both loops designed keeps the plan's length."""
    out: dict[tuple[str, str, float], dict[str, Any]] = {}
    if "white" not in plan.signals or DESIGN_TEMPERATURE_C not in plan.temperatures_c:
        return out
    noise = session_noise_m()
    band = (SpeakerSignal().white_low_hz, plan.white_high_hz)
    for stack in plan.stacks:
        key = (stack, "acld", DESIGN_TEMPERATURE_C)
        laws = [law for law in (PD_EQUAL, "hinf") if law in plan.laws]
        if "acld" not in plan.treatments or key not in amplitudes or not laws:
            continue
        if not all(design_key(stack, "acld", law) in designed for law in laws):
            continue
        nominal = white_length(plan, DESIGN_TEMPERATURE_C)
        matrices = {
            law: read_controller(design_file(design_key(stack, "acld", law))).matrices for law in laws
        }

        def predict(law: str, seconds: float, stack: str = stack, matrices: dict = matrices) -> dict:
            return mode2_change_prediction(
                stack,
                "acld",
                DESIGN_TEMPERATURE_C,
                matrices[law],
                band,
                amplitudes[(stack, "acld", DESIGN_TEMPERATURE_C)].white_n,
                noise,
                seconds,
                plan.actuation_delay_s,
            )

        try:
            out[key] = {**spillover_white_length(predict, laws, nominal, MATERIAL_DB), "nominal_s": nominal}
        except ValueError:  # an unstable loop: its session shows it, the plan's length stays
            continue
    return out


def identification_sessions(plan: Plan) -> list[Session]:
    """White force and white voltage at 20 C, each stack and treatment."""
    if not plan.identification:
        return []
    return [
        Session(
            name=session_name(stack, treatment, DESIGN_TEMPERATURE_C, "excite", "white", "ident"),
            kind="identification",
            stack=stack,
            treatment=treatment,
            temperature_c=DESIGN_TEMPERATURE_C,
            law=None,
            signal="white",
            duration_s=plan.durations.identification_s,
            excitation_v=plan.excitation_v,
            overrides={
                SPEAKER_NODE: _speaker(plan, plan.seed + 10),
                EXCITATION_NODE: {"seed": plan.seed + 20},
                BEAM_NODE: _beam(plan),
            },
        )
        for stack in plan.stacks
        for treatment in plan.treatments
    ]


def effort_laws(treatment: str, own_best: bool = True) -> tuple[tuple[str, str], ...]:
    """(session law label, design law) of the effort sessions of a treatment: H-infinity at its
    own best (when ``own_best``), and the PD at the ACLD H-infinity design's damping (for ACLD
    its ``pd_eq``)."""
    pair = ((PD_EFFORT, PD_EQUAL if treatment == "acld" else PD_EFFORT),)
    return ((("hinf", "hinf"),) if own_best else ()) + pair


def effort_sessions(plan: Plan) -> list[Session]:
    """Figure 18: the same impulse into the controller's input of each treatment's loop, on a
    quiet beam, on every stack: H-infinity at its own best and the PD pair at equal damping."""
    if not plan.effort or not set(ACTIVE_TREATMENTS) <= set(plan.treatments):
        return []
    return [
        Session(
            name=session_name(stack, treatment, DESIGN_TEMPERATURE_C, label, "impulse", "effort"),
            kind="effort",
            stack=stack,
            treatment=treatment,
            temperature_c=DESIGN_TEMPERATURE_C,
            law=label,
            signal="off",
            duration_s=plan.durations.effort_s,
            design=design_key(stack, treatment, law),
            overrides={
                CONTROLLER_NODE: {
                    "input_impulse_m": plan.effort_impulse_m,
                    "input_impulse_at_s": EFFORT_IMPULSE_AT_S,
                },
                BEAM_NODE: _beam(plan, sensor_noise_m=0.0),
            },
        )
        for stack in plan.stacks
        for treatment in ACTIVE_TREATMENTS
        for label, law in effort_laws(treatment, stack in plan.effort_own_best_stacks)
    ]


def swap_sessions(plan: Plan) -> list[Session]:
    """Open loop -> PD -> H-infinity through the parameter service, ACLD at 20 C, white noise."""
    if not plan.swap or "paper" not in plan.stacks or "acld" not in plan.treatments:
        return []
    third = plan.durations.swap_s / 3
    return [
        Session(
            name=session_name("paper", "acld", DESIGN_TEMPERATURE_C, "swap", "white", "swap"),
            kind="swap",
            stack="paper",
            treatment="acld",
            temperature_c=DESIGN_TEMPERATURE_C,
            law="off",
            signal="white",
            duration_s=plan.durations.swap_s,
            design=design_key("paper", "acld", "hinf"),
            swaps=((round(third, 3), "pd"), (round(2 * third, 3), "hinf")),
            overrides={SPEAKER_NODE: _speaker(plan, plan.seed), BEAM_NODE: _beam(plan)},
        )
    ]


def identified_sessions(plan: Plan) -> list[Session]:
    """The H-infinity controller redesigned from each identified ACLD model (the paper's route),
    in closed loop with the twin (20 C, white), on every stack."""
    if not plan.identification or "acld" not in plan.treatments:
        return []
    return [
        Session(
            name=session_name(stack, "acld", DESIGN_TEMPERATURE_C, "hinf", "white", "redesign"),
            kind="redesign",
            stack=stack,
            treatment="acld",
            temperature_c=DESIGN_TEMPERATURE_C,
            law="hinf",
            signal="white",
            duration_s=plan.durations.white_s,
            design=identified_key(stack, "acld"),
            overrides={SPEAKER_NODE: _speaker(plan, plan.seed), BEAM_NODE: _beam(plan)},
        )
        for stack in plan.stacks
    ]


def identified_key(stack: str, treatment: str) -> str:
    return f"identified-{stack}-{treatment}-hinf"


def required_designs(sessions: Sequence[Session]) -> list[tuple[str, str, str]]:
    """(stack, treatment, law) of every model-based design the sessions need, in order: the
    laws at their own best first (H-infinity, PD), then the PDs designed to a damping target.

    Every session with a controller node (open loop included: the node runs with law ``off``)
    needs both laws at their own best (the node holds both for the live swap); the equal-damping
    PD needs its treatment's H-infinity design, the effort PD the ACLD one of its stack.
    """
    keys: list[tuple[str, str, str]] = []

    def add(key: tuple[str, str, str]) -> None:
        if key not in keys:
            keys.append(key)

    for s in sessions:
        if s.law is None:
            continue
        for law in LAWS:
            add((s.stack, s.treatment, law))
        if s.law == PD_EQUAL or (s.law == PD_EFFORT and s.treatment == "acld"):
            add((s.stack, s.treatment, PD_EQUAL))
        elif s.law == PD_EFFORT:
            add((s.stack, "acld", "hinf"))
            add((s.stack, s.treatment, PD_EFFORT))
    return sorted(keys, key=lambda k: k[2] in (PD_EQUAL, PD_EFFORT))


def damping_source(stack: str, treatment: str, law: str) -> str | None:
    """The design whose 20 C first-mode damping a targeted PD is designed to (None for the laws
    at their own best)."""
    if law == PD_EQUAL:
        return design_key(stack, treatment, "hinf")
    if law == PD_EFFORT:
        return design_key(stack, "acld", "hinf")
    return None


# --------------------------------------------------------------------------------------------
# Running commands


@dataclass
class StepRecord:
    """One step's outcome for the manifest."""

    name: str
    kind: str
    wall_s: float
    status: int
    files: dict[str, str] = field(default_factory=dict)
    result: dict[str, Any] = field(default_factory=dict)
    message: str = ""


def run_command(
    command: Sequence[str], log: Path, env: dict[str, str] | None = None, timeout_s: float = 600.0
):
    """Run a command, output to ``log``; (exit status, stdout text, wall s)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    with log.open("w") as stream:
        try:
            result = subprocess.run(
                list(command),
                stdout=subprocess.PIPE,
                stderr=stream,
                text=True,
                env=env,
                timeout=timeout_s,
                check=False,
            )
        except subprocess.TimeoutExpired as err:
            stream.write(f"\ntimed out after {timeout_s} s\n")
            return -1, (err.stdout or "") if isinstance(err.stdout, str) else "", time.monotonic() - start
    stream_text = result.stdout or ""
    with log.open("a") as stream:
        stream.write("\n--- stdout ---\n" + stream_text)
    return result.returncode, stream_text, time.monotonic() - start


def last_json(text: str) -> dict[str, Any]:
    """The last JSON object printed on stdout (commands print it with ``--json``)."""
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                break
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        start = text.find("{")
        if start >= 0:
            try:
                return json.loads(text[start:])
            except json.JSONDecodeError:
                pass
    return {}


@dataclass(frozen=True)
class StepContext:
    """What every step needs, sent with it to the worker that runs it.

    Attributes
    ----------
    results : Path
        The results directory (on storage every worker sees at this path).
    voltage_limit_v : float
        The actuator limit of every session, V.
    actuation_delay_s : float
        The actuation delay every design includes, s (0: designs without delay).
    clipped_fraction_tolerance : float
        Largest fraction of a closed-loop run's voltage samples at the limit before it is run
        again at lower speaker amplitudes.
    """

    results: Path
    voltage_limit_v: float
    actuation_delay_s: float = 0.0
    clipped_fraction_tolerance: float = CLIPPED_FRACTION_TOLERANCE

    def delay_options(self) -> list[str]:
        """The designer's delay option."""
        return ["--actuation-delay-s", f"{self.actuation_delay_s:g}"]

    @property
    def bags(self) -> Path:
        return self.results / "bags"

    @property
    def designs(self) -> Path:
        return self.results / "designs"

    @property
    def logs(self) -> Path:
        return self.results / "logs"

    def design_file(self, key: str) -> Path:
        return self.designs / f"{key}.yaml"


def design_step(
    ctx: StepContext, stack: str, treatment: str, law: str, damping_target: float | None = None
) -> StepRecord:
    """Design one law for the built-in beam at 20 C (``ros2 run acld_controller design``).

    ``law`` is a design law label: ``hinf``, ``pd`` (each at its own best), or ``pd_eq`` /
    ``pd_effort``: the PD rule with ``--damping-target damping_target``. Every PD of the
    experiment has its derivative filter at :data:`acld_bringup.protocol.PD_FILTER_RATIO` x its
    target mode (``--filter-ratio``); a target no stable PD of the rule reaches is refused
    (the command's JSON names the reachable maximum).
    """
    key = design_key(stack, treatment, law)
    out = ctx.design_file(key)
    command = [
        "ros2", "run", "acld_controller", "design",
        "--treatment", treatment, "--temperature", f"{DESIGN_TEMPERATURE_C:g}", "--stack", stack,
        "--law", NODE_LAW[law], "--out", str(out), "--json",
    ]  # fmt: skip
    if law in (PD_EQUAL, PD_EFFORT):
        if damping_target is None:
            return StepRecord(
                key, "design", 0.0, 2, {}, {}, f"{law}: no damping target (its H-infinity design failed)"
            )
        command += ["--damping-target", f"{damping_target:.6g}"]
    if NODE_LAW[law] == "pd":
        command += ["--filter-ratio", f"{PD_FILTER_RATIO:g}"]
    command += ctx.delay_options()
    files = {"controller": str(out)}
    if law == "hinf" and treatment == "acld":  # the paper's Figures 10 to 13 are ACLD's
        plots = ctx.designs / f"{key}-plots"
        command += ["--plots", str(plots)]
        files["plots"] = str(plots)
    status, text, wall = run_command(command, ctx.logs / f"design-{key}.log")
    result = last_json(text)
    if NODE_LAW[law] == "pd":
        result["filter_ratio"] = PD_FILTER_RATIO
    record = StepRecord(key, "design", wall, status, files, result)
    if damping_target is not None:
        record.result["damping_target_requested"] = damping_target
    if status != 0:
        record.message = " ".join(ctx.logs.joinpath(f"design-{key}.log").read_text(errors="replace").split())[
            -400:
        ]
    if status == 0 and law == "hinf":
        # Only the design of the node's own default options goes into its cache (the PDs here
        # have the experiment's filter, not the rule's default: the node designs its own).
        try:
            record.files["cache"] = str(seed_design_cache(stack, treatment, law, out))
        except Exception as err:  # the node then designs at start-up: slower, not wrong
            record.message = f"design cache not seeded: {err}"
    return record


def design_damping(record: StepRecord) -> float | None:
    """The first-mode damping ratio of a design's 20 C closed loop (its JSON), None if failed."""
    if record.status != 0:
        return None
    modes = record.result.get("closed_loop_modes") or []
    first = modes[0] if modes else None
    return float(first["damping_ratio"]) if first else None


def redesign_step(ctx: StepContext, stack: str, treatment: str, plant: Path) -> StepRecord:
    """Design H-infinity from an identified plant file."""
    key = identified_key(stack, treatment)
    out = ctx.design_file(key)
    command = [
        "ros2", "run", "acld_controller", "design", "--plant", str(plant), "--law", "hinf",
        "--out", str(out), "--json", *ctx.delay_options(),
    ]  # fmt: skip
    status, text, wall = run_command(command, ctx.logs / f"design-{key}.log")
    files = {"controller": str(out), "plant": str(plant)}
    return StepRecord(key, "redesign", wall, status, files, last_json(text))


def era_step(ctx: StepContext, session: Session) -> StepRecord:
    """Identify the plant from an identification session's bag (``ros2 run ... era``)."""
    bag = ctx.bags / session.name
    key = f"{session.stack}-{session.treatment}"
    out = ctx.results / "identified" / f"{key}.yaml"
    plots = ctx.results / "identified" / f"{key}-plots"
    command = [
        "ros2", "run", "acld_identification", "era", str(bag), "--out", str(out),
        "--plots", str(plots), "--json",
    ]  # fmt: skip
    status, text, wall = run_command(command, ctx.logs / f"era-{key}.log")
    files = {"plant": str(out), "bag": str(bag), "plots": str(plots)}
    record = StepRecord(f"era-{key}", "era", wall, status, files, last_json(text))
    record.result.update(stack=session.stack, treatment=session.treatment)
    return record


def era_inputs(session: Session) -> tuple[str, ...]:
    """Globs (under the results directory) of what :func:`era_step` reads: the session's bag
    and the parameter file beside it (shipped to the worker when it returns its files)."""
    name = glob.escape(session.name)
    return (f"bags/{name}/**/*", f"bags/{name}.params.yaml")


def model_step(
    ctx: StepContext, stack: str, treatment: str, files: dict[str, str], temperatures_c: tuple[float, ...]
) -> StepRecord:
    """The twin-model computations of one stack and treatment (:func:`protocol.model_evidence`):
    each session loop's modes, eq 18 over 10-60 C and the stability-constrained PD."""
    key = f"{stack}-{treatment}"
    out = ctx.results / "model" / f"{key}.json"
    start = time.monotonic()
    try:
        evidence = model_evidence(stack, treatment, files, temperatures_c, ctx.actuation_delay_s)
    except Exception as err:  # reported in the manifest; the report says the claim is missing
        return StepRecord(
            f"model-{key}", "model", time.monotonic() - start, 1, {}, {}, f"{type(err).__name__}: {err}"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(evidence, indent=1), encoding="utf-8")
    return StepRecord(f"model-{key}", "model", time.monotonic() - start, 0, {"evidence": str(out)})


def any_step(ctx: StepContext, kind: str, *args: Any) -> StepRecord:
    """Run the step named ``kind`` (``session`` or ``model``): one task function for a mixed map."""
    return {"session": session_step, "model": model_step}[kind](ctx, *args)


def scaled_speaker(session: Session, factor: float) -> Session:
    """``session`` with every speaker amplitude (its start value and its changes) times
    ``factor``."""
    overrides = {node: dict(params) for node, params in session.overrides.items()}
    if "amplitude_n" in overrides.get(SPEAKER_NODE, {}):
        overrides[SPEAKER_NODE]["amplitude_n"] = newtons(overrides[SPEAKER_NODE]["amplitude_n"] * factor)
    changes = tuple(
        (
            at,
            node,
            name,
            newtons(value * factor) if (node, name) == (SPEAKER_NODE, "amplitude_n") else value,
        )
        for at, node, name, value in session.changes
    )
    return replace(session, overrides=overrides, changes=changes)


def remove_bag(bag: Path) -> None:
    """Remove a session's bag, its parameter file and its node logs (before it runs again)."""
    shutil.rmtree(bag, ignore_errors=True)
    for extra in (bag.with_name(bag.name + ".params.yaml"), bag.with_name(bag.name + ".logs")):
        if extra.is_dir():
            shutil.rmtree(extra, ignore_errors=True)
        elif extra.exists():
            extra.unlink()


def clipped_samples(bag: Path, limit_v: float) -> tuple[int, int]:
    """(voltage samples at the limit, samples) of a recorded session (0, 0 when unreadable)."""
    try:
        voltage = load_session(bag).voltage_v
    except Exception:
        return 0, 0
    return int(saturation_count(voltage, limit_v) or 0), int(voltage.size)


def session_step(ctx: StepContext, session: Session) -> StepRecord:
    """Run one session through the graph (lockstep) on a ROS domain claimed for it.

    A closed-loop run whose voltage samples at the limit exceed the tolerance
    (:func:`acld_bringup.protocol.clipped_fraction_ok`) is run again with the speaker's
    amplitudes times :data:`~acld_bringup.protocol.RERUN_AMPLITUDE_FACTOR`, at most
    :data:`~acld_bringup.protocol.RERUN_ATTEMPTS` times; the record lists every level's
    clipped samples (``clipping``) and the final ``amplitude_factor``.
    """
    factor, clipping = 1.0, []
    rerun = session.kind == "closed_loop" and "amplitude_n" in session.overrides.get(SPEAKER_NODE, {})
    for level in range(RERUN_ATTEMPTS + 1):
        record = _session_run(ctx, scaled_speaker(session, factor) if factor != 1.0 else session)
        if record.status != 0 or not rerun or record.message:
            break
        clipped, samples = clipped_samples(ctx.bags / session.name, ctx.voltage_limit_v)
        passed = clipped_fraction_ok(clipped, samples, ctx.clipped_fraction_tolerance)
        clipping.append(
            {"amplitude_factor": factor, "clipped": clipped, "samples": samples, "passed": passed}
        )
        if passed or level == RERUN_ATTEMPTS:
            break
        factor *= RERUN_AMPLITUDE_FACTOR
        remove_bag(ctx.bags / session.name)
    record.result["amplitude_factor"] = factor
    record.result["clipping"] = clipping
    if clipping and not clipping[-1]["passed"]:
        record.message = (
            f"{clipping[-1]['clipped']} of {clipping[-1]['samples']} voltage samples at the limit at "
            f"{factor:g} x the chosen amplitudes (tolerance {ctx.clipped_fraction_tolerance:g})"
        )
    return record


def _session_run(ctx: StepContext, session: Session) -> StepRecord:
    """One run of ``session`` through the graph, recorded again (up to 3 attempts) when the
    recorder missed samples."""
    bag = ctx.bags / session.name
    overrides = {node: dict(params) for node, params in session.overrides.items()}
    overrides.setdefault(BEAM_NODE, {})["voltage_limit_v"] = ctx.voltage_limit_v
    if session.law is not None:
        controller = overrides.setdefault(CONTROLLER_NODE, {})
        controller["design_temperature_c"] = DESIGN_TEMPERATURE_C
        controller["voltage_limit_v"] = ctx.voltage_limit_v
    template = default_params_file()
    base = read_params_file(template) if template else {}
    for node, params in overrides.items():
        base.setdefault(node, {}).setdefault("ros__parameters", {}).update(params)
    base_file = ctx.logs / "params" / f"{session.name}.base.yaml"
    base_file.parent.mkdir(parents=True, exist_ok=True)
    base_file.write_text(yaml.safe_dump(base, sort_keys=False))
    command = [
        "ros2", "run", "acld_bringup", "graph",
        "--treatment", session.treatment, "--temperature", f"{session.temperature_c:g}",
        "--stack", session.stack, "--signal", session.signal, "--duration", f"{session.duration_s:g}",
        "--clock", "lockstep", "--bag", str(bag), "--params-file", str(base_file),
        "--controller", NODE_LAW.get(session.law, session.law) if session.law is not None else "none",
    ]  # fmt: skip
    if session.design:
        command += ["--controller-file", str(ctx.design_file(session.design).resolve())]
    elif session.controller_file:  # a law of yours: the node starts on it, the built-in laws beside
        command += ["--controller-file", session.controller_file]
    if session.excitation_v > 0:
        command += ["--excitation", f"{session.excitation_v:g}"]
    for at, law in session.swaps:
        command += ["--swap", f"{at:g}:{law}"]
    for at, node, name, value in session.changes:
        command += ["--set", f"{at:g}:{node}:{name}:{value}"]
    log = ctx.logs / f"graph-{session.name}.log"
    with claimed_domain() as domain:
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}
        gaps = []
        for attempt in range(3):
            status, _, wall = run_command(command, log, env=env)
            # The recorder must have every step (the beam waits for its match, the writers
            # keep 10 s of samples and the graph gives it time before the writers go, but
            # a busy machine can still starve it); otherwise the session is run again.
            gap = recording_gap(bag, session.duration_s) if status == 0 else None
            complete = status == 0 and gap is None
            if gap is not None:
                gaps.append(f"attempt {attempt + 1}: {gap}")
            if status != 0 or complete or attempt == 2:
                break
            remove_bag(bag)
    record = StepRecord(
        session.name, session.kind, wall, status, {"bag": str(bag)}, {"attempts": attempt + 1, "gaps": gaps}
    )
    if bag.is_dir():
        record.result["bag_files"] = bag_digests(bag)
    if status != 0:
        record.message = log.read_text(errors="replace")[-1500:]
    elif not complete:
        record.message = "the recorder missed samples in all 3 attempts: " + "; ".join(gaps)
    return record


def bag_digests(bag: Path) -> dict[str, dict[str, Any]]:
    """``{path relative to the bag directory: {"bytes": size, "sha256": hex digest}}`` of every
    file of the bag ``bag`` (a directory), in path order."""
    digests: dict[str, dict[str, Any]] = {}
    for path in sorted(bag.rglob("*")):
        if not path.is_file():
            continue
        sha = hashlib.sha256()
        with path.open("rb") as stream:
            for chunk in iter(lambda stream=stream: stream.read(1 << 20), b""):
                sha.update(chunk)
        digests[path.relative_to(bag).as_posix()] = {"bytes": path.stat().st_size, "sha256": sha.hexdigest()}
    return digests


class Experiment:
    """Runs a :class:`Plan` into a results directory, its steps as tasks of an :class:`Engine`.

    ``jobs`` workers on a local cluster, or the workers of the Dask cluster at ``scheduler``.
    ``return_bags``: the workers send the steps' files back to the client instead of writing
    them on shared storage (None: the enclosing :func:`acld_bringup.engine.options`, default
    shared storage).
    """

    def __init__(
        self,
        plan: Plan,
        results: Path,
        jobs: int = 2,
        progress: bool = True,
        scheduler: str | None = None,
        return_bags: bool | None = None,
    ):
        self.plan = plan
        self.results = Path(results)
        self.jobs = max(1, int(jobs))
        self.scheduler = scheduler
        self.return_bags = return_bags
        self.progress = progress
        self.records: list[StepRecord] = []
        self.sessions: list[Session] = []
        self.context = StepContext(
            self.results.resolve(),
            plan.voltage_limit_v,
            plan.actuation_delay_s,
            plan.clipped_fraction_tolerance,
        )
        self._engine: Engine | None = None
        #: The speaker's amplitudes of each closed-loop group of the last run.
        self.amplitudes: dict[tuple[str, str, float], Amplitudes] = {}
        #: The spillover group's white window of each stack (:func:`spillover_lengths`).
        self.spillover: dict[tuple[str, str, float], dict[str, Any]] = {}
        #: Whether the engine of the last run returned the files to the client.
        self.returned_files = False

    def run_many(
        self,
        step: Callable[..., StepRecord],
        calls: Sequence[tuple[Any, ...]],
        label: str,
        bar,
        inputs: Sequence[Sequence[str]] | None = None,
    ) -> list[StepRecord]:
        """``step(context, *call)`` for every call on the engine; records in call order.

        ``inputs``: per call, globs of the files under the results directory it reads besides
        the designs and identified plants (see :meth:`acld_bringup.engine.Engine.map`)."""
        if self._engine is None:
            raise ExperimentError("the experiment's engine is not running (call run())")

        def done(record: StepRecord) -> None:
            if bar is not None:
                bar.set_postfix_str(f"{label}: {record.name} ({record.wall_s:.1f} s)", refresh=False)
                bar.update(1)
            if record.status != 0:
                bar_write = bar.write if bar is not None else print
                bar_write(f"[experiment] {record.kind} {record.name} failed (status {record.status})")
                if record.message:
                    bar_write(record.message)

        records = self._engine.map(step, [(self.context, *call) for call in calls], done, inputs=inputs)
        self.records.extend(records)
        return records

    def run(self, first_mode_hz: Callable[[str, str, float], float]) -> dict[str, Any]:
        from tqdm import tqdm

        start = time.monotonic()
        closed = closed_loop_sessions(self.plan, first_mode_hz)
        ident = identification_sessions(self.plan)
        special = effort_sessions(self.plan) + swap_sessions(self.plan)
        redesign = identified_sessions(self.plan)
        self.sessions = ident + closed + special + redesign
        designs = required_designs(closed + special)
        own_best = [d for d in designs if d[2] in LAWS]
        targeted = [d for d in designs if d not in own_best]
        total = (
            len(designs)
            + len(self.sessions)
            + 2 * len(ident)
            + len(self.plan.stacks) * len(self.plan.treatments)
        )
        bar = tqdm(total=total, desc="experiment", unit="step", disable=not self.progress, dynamic_ncols=True)
        try:
            with Engine(self.jobs, self.scheduler, return_files=self.return_bags) as engine:
                # The previous results go only once the engine runs (an unreachable scheduler
                # loses nothing).
                clean_results(self.results)
                self._engine = engine
                self.returned_files = engine.return_files
                first = self.run_many(design_step, own_best, "design", bar)
                dampings = {r.name: design_damping(r) for r in first}
                self.run_many(
                    design_step,
                    [(*d, dampings.get(damping_source(*d) or "")) for d in targeted],
                    "design",
                    bar,
                )
                designed = {r.name for r in self.records if r.kind == "design" and r.status == 0}
                # The disturbance of each closed-loop group, from the twin and the designs.
                self.amplitudes = session_amplitudes(
                    self.plan, self.context.design_file, designed, first_mode_hz
                )
                self.spillover = spillover_lengths(
                    self.plan, self.context.design_file, designed, self.amplitudes
                )
                closed = closed_loop_sessions(
                    self.plan,
                    first_mode_hz,
                    self.amplitudes,
                    {key: v["white_s"] for key, v in self.spillover.items()},
                )
                self.sessions = ident + closed + special + redesign
                ident_records = self.run_many(session_step, [(s,) for s in ident], "identification", bar)
                identified = [s for s, r in zip(ident, ident_records, strict=False) if r.status == 0]
                era_records = self.run_many(
                    era_step, [(s,) for s in identified], "era", bar, [era_inputs(s) for s in identified]
                )
                redesign_records = self.run_many(
                    redesign_step,
                    [
                        (r.result["stack"], r.result["treatment"], Path(r.files["plant"]))
                        for r in era_records
                        if r.status == 0 and r.result["treatment"] == "acld"
                    ],
                    "redesign",
                    bar,
                )
                ready = {r.name for r in redesign_records if r.status == 0}
                runnable = [s for s in [*closed, *special] if not s.design or s.design in designed]
                runnable += [s for s in redesign if s.design in ready]
                for s in [*closed, *special, *redesign]:
                    if s not in runnable:
                        self.records.append(
                            StepRecord(
                                s.name, s.kind, 0.0, 3, {}, {}, f"not run: its design {s.design} failed"
                            )
                        )
                        bar.update(1)
                models = [
                    (
                        "model",
                        stack,
                        treatment,
                        {
                            law: str(self.context.design_file(design_key(stack, treatment, law)))
                            for law in ("hinf", "pd", PD_EQUAL)
                            if design_key(stack, treatment, law) in designed
                        },
                        tuple(self.plan.temperatures_c),
                    )
                    for stack in self.plan.stacks
                    for treatment in self.plan.treatments
                    if design_key(stack, treatment, "hinf") in designed
                ]
                # The model computations run beside the sessions (first, as they are the longest).
                self.run_many(any_step, models + [("session", s) for s in runnable], "session", bar)
        finally:
            self._engine = None
            bar.close()
        manifest = self.manifest(time.monotonic() - start)
        write_manifest(self.results, manifest)
        return manifest

    def manifest(self, wall_s: float) -> dict[str, Any]:
        by_name = {r.name: r for r in self.records}
        return {
            "format": MANIFEST_FORMAT,
            "wall_s": round(wall_s, 3),
            "jobs": self.jobs,
            "scheduler": self.scheduler,
            "return_bags": self.returned_files,
            "plan": {
                "treatments": list(self.plan.treatments),
                "temperatures_c": list(self.plan.temperatures_c),
                "stacks": list(self.plan.stacks),
                "laws": list(self.plan.laws),
                "signals": list(self.plan.signals),
                "identification": self.plan.identification,
                "effort": self.plan.effort,
                "swap": self.plan.swap,
                "user_laws": dict(self.plan.user_laws),
                "durations_s": asdict(self.plan.durations),
                "speaker_amplitude_n": self.plan.speaker_amplitude_n,
                "sine_amplitude_n": self.plan.sine_amplitude_n,
                "white_high_hz": self.plan.white_high_hz,
                "excitation_v": self.plan.excitation_v,
                "own_best_temperatures_c": list(self.plan.own_best_temperatures_c),
                "actuation_delay_s": self.plan.actuation_delay_s,
                "voltage_limit_v": self.plan.voltage_limit_v,
                "sensor_noise_m": session_noise_m(),
                "voltage_budget_fraction": self.plan.voltage_budget_fraction,
                "clipped_fraction_tolerance": self.plan.clipped_fraction_tolerance,
                "pd_filter_ratio": PD_FILTER_RATIO,
                "amplitudes": {
                    f"{stack}-{treatment}-{temperature:.0f}C": chosen.as_dict()
                    for (stack, treatment, temperature), chosen in self.amplitudes.items()
                },
                "spillover_lengths": {
                    f"{stack}-{treatment}-{temperature:.0f}C": chosen
                    for (stack, treatment, temperature), chosen in self.spillover.items()
                },
            },
            "designs": {r.name: asdict(r) for r in self.records if r.kind in ("design", "redesign")},
            "identified": {r.name: asdict(r) for r in self.records if r.kind == "era"},
            "model": {r.name: asdict(r) for r in self.records if r.kind == "model"},
            "runs": [
                {
                    "name": s.name,
                    "bag": str(Path("bags") / s.name),
                    "duration_s": s.duration_s,
                    "status": by_name[s.name].status if s.name in by_name else None,
                    "wall_s": round(by_name[s.name].wall_s, 3) if s.name in by_name else None,
                    "attempts": by_name[s.name].result.get("attempts") if s.name in by_name else None,
                    "recording_gaps": by_name[s.name].result.get("gaps", []) if s.name in by_name else [],
                    "amplitude_factor": by_name[s.name].result.get("amplitude_factor", 1.0)
                    if s.name in by_name
                    else None,
                    "clipping": by_name[s.name].result.get("clipping", []) if s.name in by_name else [],
                    "bag_files": by_name[s.name].result.get("bag_files", {}) if s.name in by_name else {},
                    "message": by_name[s.name].message if s.name in by_name else "",
                }
                for s in self.sessions
            ],
            "sessions": [
                {
                    "name": view,
                    "run": s.name,
                    "kind": s.kind,
                    "stack": s.stack,
                    "treatment": s.treatment,
                    "temperature_c": s.temperature_c,
                    "law": s.law,
                    "node_law": NODE_LAW.get(s.law, s.law) if s.law is not None else None,
                    "signal": signal,
                    "duration_s": round(stop - start, 6),
                    "window_s": [start, stop],
                    "design": s.design,
                    "swaps": [list(swap) for swap in s.swaps],
                    "bag": str(Path("bags") / s.name),
                    "status": by_name[s.name].status if s.name in by_name else None,
                    "wall_s": round(by_name[s.name].wall_s, 3) if s.name in by_name else None,
                }
                for s in self.sessions
                for view, signal, start, stop in s.views()
            ],
        }


def recording_gap(bag: Path, duration_s: float, sample_rate_hz: float = SAMPLE_RATE_HZ) -> str | None:
    """None when a lockstep bag holds every step of its session's ``duration_s`` (each laser
    sample t_k = k dt, k = 1 .. duration_s / dt, and the sample of each input the bag holds at
    all), else what is missing (a recorder matched late, or descheduled until its transport
    dropped samples, misses some)."""
    try:
        signals = load_session(bag).first(duration_s)
    except Exception as err:
        return f"unreadable: {err}"
    steps = round(duration_s * sample_rate_hz)
    have = np.round(signals.time_s * sample_rate_hz).astype(np.int64)
    missing = np.setdiff1d(np.arange(1, steps + 1), have)
    if missing.size:
        return f"{missing.size} of {steps} laser samples missing (first: step {int(missing[0])})"
    for topic, seen in (("voltage", signals.voltage_seen), ("speaker", signals.speaker_seen)):
        if seen.any() and not seen.all():
            first = int(np.flatnonzero(~seen)[0]) + 1
            return f"{int((~seen).sum())} {topic} samples missing (first: step {first})"
    return None


def seed_design_cache(stack: str, treatment: str, law: str, controller_file: Path) -> Path:
    """Put a controller file designed by the ``design`` command where the controller node's
    design cache looks for it, so the node starts without designing.

    The command's default design and the node's built-in one are the same computation
    (``design_controller`` on ``built_in_plant`` with default options); the cache is keyed
    by :func:`acld_controller.design.design_key` of that plant.
    """
    plant = built_in_plant(treatment, DESIGN_TEMPERATURE_C, stack)
    path = default_cache_dir() / f"{law}-{design_cache_key(plant, law, None, SAMPLE_PERIOD_S)}.yaml"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(controller_file, path)
    return path


def clean_results(results: Path) -> None:
    """Remove what a previous experiment wrote (only the directories it creates)."""
    results.mkdir(parents=True, exist_ok=True)
    for name in ("bags", "designs", "identified", "logs", "figures", "model"):
        path = results / name
        if path.is_dir():
            shutil.rmtree(path)
    for name in (MANIFEST, "report.md", "report.html", "metrics.json"):
        path = results / name
        if path.exists():
            path.unlink()


def model_first_mode_hz(stack: str, treatment: str, temperature_c: float) -> float:
    """Frequency (Hz) of the peak of the model's speaker -> tip response in 3..20 Hz."""
    model = beam_model(treatment, temperature_c, stack)
    coarse = np.linspace(3.0, 20.0, 171)
    column = model.inputs.index(SPEAKER_FORCE.name)
    k = int(np.argmax(np.abs(model.frequency_response(coarse)[0, column])))
    fine = np.linspace(coarse[max(k - 1, 0)], coarse[min(k + 1, coarse.size - 1)], 81)
    return float(fine[int(np.argmax(np.abs(model.frequency_response(fine)[0, column])))])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 run acld_bringup experiment",
        description="Run the paper's experiment through the node graph (lockstep) and write the report.",
    )
    parser.add_argument("--results", default="results", help="results directory (default results)")
    parser.add_argument(
        "--study",
        choices=("temperature",),
        help="run a study instead: temperature = the 10-60 C map (its options: --study temperature -h)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="workers of the local Dask cluster: sessions at a time (default 2)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the steps on this existing Dask cluster instead (workers with the workspace installed "
        "and --results on storage they share, or --return-bags)",
    )
    parser.add_argument(
        "--return-bags",
        action="store_true",
        help="workers send each step's files (bags, logs, designs) back and the client writes them "
        "under --results (no shared storage needed)",
    )
    parser.add_argument(
        "--temperatures", default=",".join(f"{t:g}" for t in TEMPERATURES_C), help="C, comma-separated"
    )
    for option, choices in (
        ("--treatments", ACTIVE_TREATMENTS),
        ("--stacks", STACKS),
        ("--laws", RUN_ORDER),
        ("--signals", SIGNALS),
    ):
        parser.add_argument(
            option,
            type=comma_subset(choices),
            default=",".join(choices),
            help=f"comma-separated, of {', '.join(choices)} (default all)",
        )
    parser.add_argument(
        "--law",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="also run your law NAME from a controller file (YAML, .npz or .mat) in every closed-loop "
        "group, beside the built-in laws; the report compares it with them (repeatable)",
    )
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every session length (default 1)")
    parser.add_argument(
        "--actuation-delay-s",
        type=float,
        default=ACTUATION_DELAY_S,
        help=f"time from a sample to its voltage acting, s, for the beam and every design (default "
        f"{ACTUATION_DELAY_S:g}; 0: none)",
    )
    parser.add_argument("--no-identification", action="store_true")
    parser.add_argument("--no-effort", action="store_true")
    parser.add_argument("--no-swap", action="store_true")
    parser.add_argument("--no-report", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    args = build_parser().parse_args(argv)

    try:
        temperatures = comma_temperatures(args.temperatures)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.actuation_delay_s) and args.actuation_delay_s >= 0):
        print(f"error: --actuation-delay-s must be >= 0 s, got {args.actuation_delay_s}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.scale) and args.scale > 0):
        print(f"error: --scale must be positive, got {args.scale}", file=sys.stderr)
        return 2
    try:
        user_laws = parse_law_options(
            args.law,
            [(st, tr) for st in comma_list(args.stacks) for tr in comma_list(args.treatments)],
            args.actuation_delay_s,
        )
    except LawOptionError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    plan = Plan(
        treatments=comma_list(args.treatments),
        temperatures_c=temperatures,
        stacks=comma_list(args.stacks),
        laws=comma_list(args.laws),
        signals=comma_list(args.signals),
        identification=not args.no_identification,
        effort=not args.no_effort,
        swap=not args.no_swap,
        durations=Durations().scaled(args.scale),
        actuation_delay_s=args.actuation_delay_s,
        user_laws=user_laws,
    )
    if args.scheduler is None and args.jobs < 1:
        print(f"error: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    experiment = Experiment(
        plan,
        Path(args.results),
        jobs=args.jobs,
        progress=not args.no_progress,
        scheduler=args.scheduler,
        return_bags=args.return_bags,
    )
    modes: dict[tuple[str, str, float], float] = {}

    def first_mode(stack: str, treatment: str, temperature: float) -> float:
        key = (stack, treatment, temperature)
        if key not in modes:
            modes[key] = model_first_mode_hz(stack, treatment, temperature)
        return modes[key]

    try:
        manifest = experiment.run(first_mode)
    except EngineError as err:  # no scheduler, no usable worker, a task that kept losing its worker
        print(f"error: {err}", file=sys.stderr)
        return 2
    failed = [r["name"] for r in manifest["runs"] if r["status"] != 0]
    failed += [name for name, d in manifest["designs"].items() if d["status"] != 0]
    print(
        f"[experiment] {len(manifest['sessions'])} sessions in {len(manifest['runs'])} graph runs, "
        f"{manifest['wall_s']:.1f} s wall" + (f"; failed: {', '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    status = 0 if not failed else 1
    if not args.no_report:
        report_start = time.monotonic()
        report.write_report(Path(args.results))
        manifest["report_wall_s"] = round(time.monotonic() - report_start, 3)
        manifest["total_wall_s"] = round(manifest["wall_s"] + manifest["report_wall_s"], 3)
        write_manifest(Path(args.results), manifest)
        print(
            f"[experiment] report {Path(args.results) / 'report.md'} "
            f"(total {manifest['total_wall_s']:.1f} s wall)",
            file=sys.stderr,
        )
    return status


if __name__ == "__main__":
    sys.exit(main())
