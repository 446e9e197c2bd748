"""The experiment's plan (no ROS): which graph sessions run, in which groups, with which
laws, designs and seeds, and the speaker's amplitudes and white windows chosen from the twin.

:class:`Plan` is what the command line asks for; the ``*_sessions`` functions turn it into
:class:`Session` records and :func:`required_designs` into the designs they need. Running
them: :mod:`acld_bringup.experiment_runner`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup.evidence import MATERIAL_DB
from acld_bringup.graph_plan import default_params_file, read_params_file
from acld_bringup.labels import PD_EFFORT, PD_EQUAL, SESSION_LAWS
from acld_bringup.metrics import session_name_for as session_name
from acld_bringup.protocol import (
    CLIPPED_FRACTION_TOLERANCE,
    VOLTAGE_BUDGET_FRACTION,
    Amplitudes,
    choose_amplitudes,
    mode2_change_prediction,
    spillover_white_length,
    voltage_gains,
)
from acld_controller.controller_file import read_controller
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
    SAMPLE_RATE_HZ,
    SPEAKER_FORCE,
    SPEAKER_NODE,
    STACKS,
    VOLTAGE_LIMIT_V,
)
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
    claims rest on the sine and the spectra only. ``identification_s`` is the shortest length
    at which every seeded twin session tested identified modes 1 and 2 of both stacks within
    0.5 % / 5 % (docs/identification.md, "Session length and excitation for the twin").
    """

    sine_s: float = 5.0
    white_s: float = 20.0
    white_hot_s: float = 8.0
    identification_s: float = 180.0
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


def model_first_mode_hz(stack: str, treatment: str, temperature_c: float) -> float:
    """Frequency (Hz) of the peak of the model's speaker -> tip response in 3..20 Hz."""
    model = beam_model(treatment, temperature_c, stack)
    coarse = np.linspace(3.0, 20.0, 171)
    column = model.inputs.index(SPEAKER_FORCE.name)
    k = int(np.argmax(np.abs(model.frequency_response(coarse)[0, column])))
    fine = np.linspace(coarse[max(k - 1, 0)], coarse[min(k + 1, coarse.size - 1)], 81)
    return float(fine[int(np.argmax(np.abs(model.frequency_response(fine)[0, column])))])
