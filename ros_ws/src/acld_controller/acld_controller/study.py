"""What would it take: the layer properties at which the model shows the paper's observations.

The paper's own stack (Table 2: a 28 um PVDF film on 0.5 mm of DYAD-606) reproduces neither
its 20 dB between the ACLD and the AC/PCLD actuator at the first mode nor its PD loop that
does worse than open loop at 50 C (see ``docs/model.md``). This module sweeps four properties
of the treatment around a base stack and evaluates, at every point, the quantities those two
observations rest on:

``h1``
    constraining layer thickness, m;
``e1``
    constraining layer Young's modulus, Pa;
``h2``
    core thickness, m;
``g``
    core modulus factor (dimensionless): the core material's rubbery and glassy shear moduli
    are both multiplied by it, so the loss factor curve, the Arrhenius shift and the loss
    peak's position stay those of the material and ``|G*|`` scales by ``g`` everywhere.

The AC/PCLD bottom actuator follows the constraining layer (same thickness and modulus) when
``h1`` or ``e1`` change, as in both shipped stacks, whose ACLD and AC/PCLD actuators are the
same layer: the gap between the two beams then measures where the actuator sits, not a
stronger actuator on one of them. Densities, piezo constants, the base beam and the rig stay
those of the base stack.

Every point is a named variant of the base stack (``paper[h1=200 um, E1=61 GPa]``), built
through the stack validation of :func:`acld_plant.stack.stack_from_document` from the base
stack's document with the swept values replaced (:func:`variant_document`): the same
document written to a file and passed as ``model --stack FILE`` gives the same model, bit for
bit. A point whose values are the base stack's own is the base stack itself. Nothing is
written, and the base stack is never changed.

Per point (:func:`evaluate`): the ACLD and AC/PCLD beams at 20 and 50 C (first two modes,
first-mode gain from the voltage at 20 C, shear-lag length), and the paper's PD test: the PD
rule of ``acld_controller.pd`` (modal placement, three times the open-loop first-mode damping)
designed on the AC/PCLD beam at 20 C and closed, sampled at 200 Hz, around the AC/PCLD beam at
50 C. The two verdicts:

* ``gap_about_20db``: ACLD minus AC/PCLD first-mode gain from the voltage at 20 C within
  :data:`GAP_BAND_DB` (the band the experiment report applies to the same claim);
* ``pd_worse_than_open_loop``: at 50 C the 20 C PD loop is unstable or its first-mode damping
  is below the open-loop damping (the paper's Figure 17 finding on AC/PCLD). It is only
  decided where the rule worked at 20 C (``pd_valid``; see :func:`_pd_test`).

The study needs the beam model (:mod:`acld_plant`) and the controller design (this
package), so it lives here, in the package that builds on both; its command is
``ros2 run acld_controller study`` (:mod:`acld_controller.study_cli`: the table, the figure and
the progress bar). No rclpy and no matplotlib here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acld_controller.design import loop_modes, structural_modes
from acld_controller.loop import close_loop, sampled_design_plant
from acld_controller.pd import design_pd
from acld_controller.pd_sweep import MIN_GAIN_MARGIN, PD_SWEEP_FACTORS, pd_gain_sweep, sine_attenuation_db
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    CONTROL_VOLTAGE,
    DESIGN_TEMPERATURE_C,
    HOT_TEMPERATURE_C,
    SAMPLE_PERIOD_S,
)
from acld_core.linsys import PlantModel
from acld_plant.beam import beam_model, first_mode_gain_db, shear_lag_length, vibration_modes
from acld_plant.errors import ModelError
from acld_plant.stack import STACK_FORMAT, Layer, Stack, load_stack, stack_from_document
from acld_plant.viscoelastic import MATERIALS

#: The two temperatures of the paper's experiments, C.
LOW_TEMPERATURE_C = DESIGN_TEMPERATURE_C
HIGH_TEMPERATURE_C = HOT_TEMPERATURE_C
#: The paper's gap between ACLD and AC/PCLD at the first mode (Figure 9), dB.
PAPER_GAP_DB = 20.0
#: What counts as "about 20 dB": the band the experiment report uses for the same claim, dB.
GAP_BAND_DB = (14.0, 26.0)
#: Swept parameters: name -> (meaning, unit).
PARAMETERS: dict[str, tuple[str, str]] = {
    "h1": ("constraining layer thickness", "m"),
    "e1": ("constraining layer Young's modulus", "Pa"),
    "h2": ("core thickness", "m"),
    "g": ("core shear modulus factor", "1"),
}
#: Largest number of points of one sweep (a full grid of 4 x 25 points is 625).
MAX_POINTS = 2000


class StudyError(ModelError):
    """A sweep specification is malformed or a swept value is out of range."""


@dataclass(frozen=True)
class Sweep:
    """A grid of variants of one base stack: every combination of the listed values.

    Attributes
    ----------
    name : str
        Label of the sweep (figure panel titles, table headings).
    stack : str, Path or Stack
        The base stack (``paper``, ``stiff`` or a stack file).
    values : mapping of str to tuple of float
        Values of the swept parameters (keys among :data:`PARAMETERS`, SI units); a parameter
        not listed stays at the base stack's value.
    """

    name: str
    stack: str | Path | Stack
    values: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        values = {}
        for key, raw in dict(self.values).items():
            if key not in PARAMETERS:
                raise StudyError(f"sweep {self.name!r}: unknown parameter {key!r}; known: {list(PARAMETERS)}")
            try:
                numbers = tuple(float(v) for v in raw)
            except (TypeError, ValueError) as err:
                raise StudyError(f"sweep {self.name!r}: {key} values must be numbers, got {raw!r}") from err
            if not numbers:
                raise StudyError(f"sweep {self.name!r}: {key} has no values")
            for v in numbers:
                if not (math.isfinite(v) and v > 0):
                    raise StudyError(f"sweep {self.name!r}: {key} must be finite and > 0, got {v!r}")
            if len(set(numbers)) != len(numbers):
                raise StudyError(f"sweep {self.name!r}: {key} lists a value twice: {list(numbers)}")
            values[key] = tuple(sorted(numbers))
        if self.n_points_of(values) > MAX_POINTS:
            raise StudyError(
                f"sweep {self.name!r} has {self.n_points_of(values)} points; at most {MAX_POINTS}"
            )
        object.__setattr__(self, "values", values)

    @staticmethod
    def n_points_of(values: Mapping[str, Sequence[float]]) -> int:
        return math.prod(len(v) for v in values.values())

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return self.n_points_of(self.values)

    @property
    def varied(self) -> tuple[str, ...]:
        """The parameters with more than one value, in :data:`PARAMETERS` order."""
        return tuple(key for key in PARAMETERS if len(self.values.get(key, ())) > 1)

    def points(self) -> list[dict[str, float]]:
        """The grid's parameter sets (only the listed parameters), last parameter fastest."""
        keys = [key for key in PARAMETERS if key in self.values]
        grid: list[dict[str, float]] = [{}]
        for key in keys:
            grid = [{**point, key: value} for point in grid for value in self.values[key]]
        return grid


#: Values of the default study, SI. The constraining layer from the paper's 28 um PVDF film
#: (2.25 GPa) to a 1 mm plate of steel-like stiffness (200 GPa; PZT-5A is 61 GPa); the core
#: from a tenth to eight times Table 2's 0.5 mm and from 1/100 to 3 times DYAD-606's modulus.
DEFAULT_H1_M = (28e-6, 56e-6, 100e-6, 200e-6, 500e-6, 1e-3)
DEFAULT_E1_PA = (2.25e9, 7e9, 20e9, 61e9, 200e9)
DEFAULT_H2_M = (0.05e-3, 0.125e-3, 0.25e-3, 0.5e-3, 1e-3, 2e-3, 4e-3)
DEFAULT_G = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)


def default_sweeps() -> list[Sweep]:
    """The default study: three maps through the shipped stacks (114 points).

    1. ``constraining layer``: h1 x e1 on the paper stack (Table 2's core);
    2. ``core, paper``: h2 x g under the paper's PVDF film;
    3. ``core, stiff``: h2 x g under the stiff stack's 0.2 mm PZT-5A layer.
    """
    return [
        Sweep("constraining layer (paper core)", "paper", {"h1": DEFAULT_H1_M, "e1": DEFAULT_E1_PA}),
        Sweep("core (paper PVDF film)", "paper", {"h2": DEFAULT_H2_M, "g": DEFAULT_G}),
        Sweep("core (stiff PZT layer)", "stiff", {"h2": DEFAULT_H2_M, "g": DEFAULT_G}),
    ]


def parse_sweep(specs: Sequence[str], stack: str | Path | Stack = "paper", name: str = "sweep") -> Sweep:
    """A :class:`Sweep` from command-line items ``KEY=V1,V2,...`` (SI units).

    Examples: ``h1=28e-6,2e-4 e1=2.25e9,61e9``; ``g=0.1,1,10``.

    Raises
    ------
    StudyError
        An item without ``=``, an unknown key, a key given twice, a value that is not a
        positive number.
    """
    values: dict[str, tuple[float, ...]] = {}
    for spec in specs:
        key, sep, text = spec.partition("=")
        key = key.strip().lower()
        if not sep or not key or not text.strip():
            raise StudyError(
                f"sweep item {spec!r} must look like KEY=V1,V2 with KEY one of {list(PARAMETERS)}"
            )
        if key in values:
            raise StudyError(f"sweep parameter {key!r} given twice")
        items = [item.strip() for item in text.split(",")]
        numbers = []
        for item in items:
            try:
                numbers.append(float(item))
            except ValueError as err:
                raise StudyError(f"sweep item {spec!r}: {item!r} is not a number") from err
        values[key] = tuple(numbers)
    return Sweep(name, stack, values)


# --------------------------------------------------------------------------------------------
# Variants
# --------------------------------------------------------------------------------------------


def base_values(stack: Stack) -> dict[str, float]:
    """The four swept quantities of ``stack`` (``g`` is 1 by definition)."""
    if stack.core is None or stack.constraining is None:
        raise StudyError(f"stack {stack.name!r} has no core and constraining layer to vary")
    return {
        "h1": stack.constraining.thickness_m,
        "e1": stack.constraining.youngs_modulus_pa,
        "h2": stack.core.thickness_m,
        "g": 1.0,
    }


def _layer_document(layer: Layer | None) -> dict[str, Any] | None:
    if layer is None:
        return None
    return {
        "material": layer.material,
        "thickness_m": layer.thickness_m,
        "density_kg_m3": layer.density_kg_m3,
        "youngs_modulus_pa": layer.youngs_modulus_pa,
        "d31_m_per_v": layer.d31_m_per_v,
    }


def stack_document(stack: Stack) -> dict[str, Any]:
    """The ``acld-stack/1`` document (plain data, SI) that :func:`stack_from_document` reads as ``stack``."""
    core = stack.core
    core_doc = None
    if core is not None:
        material = core.material
        if MATERIALS.get(material.name) == material:
            material_doc: str | dict[str, Any] = material.name
        else:
            material_doc = {
                "name": material.name,
                "source": material.source,
                "rubbery_shear_modulus_pa": material.rubbery_shear_modulus_pa,
                "glassy_shear_modulus_pa": material.glassy_shear_modulus_pa,
                "fractional_order": material.fractional_order,
                "relaxation_time_s": material.relaxation_time_s,
                "reference_temperature_c": material.reference_temperature_c,
                "activation_energy_j_mol": material.activation_energy_j_mol,
            }
        core_doc = {
            "material": material_doc,
            "thickness_m": core.thickness_m,
            "density_kg_m3": core.density_kg_m3,
            "poisson_ratio": core.poisson_ratio,
        }
    rig = stack.rig
    return {
        "format": STACK_FORMAT,
        "name": stack.name,
        "description": stack.description,
        "length_m": stack.length_m,
        "width_m": stack.width_m,
        "base": _layer_document(stack.base),
        "core": core_doc,
        "constraining": _layer_document(stack.constraining),
        "sensor": _layer_document(stack.sensor),
        "bottom_actuator": _layer_document(stack.bottom_actuator),
        "rig": {
            "bare_first_mode_hz": rig.bare_first_mode_hz,
            "bare_damping_ratio": rig.bare_damping_ratio,
            "speaker_position_m": rig.speaker_position_m,
            "speaker_force_limit_n": rig.speaker_force_limit_n,
        },
    }


#: How a swept parameter is named in a variant's name and on a figure's axis.
_SYMBOLS = {"h1": "h1", "e1": "E1", "h2": "h2", "g": "G"}


def value_text(key: str, value: float, digits: int = 4) -> str:
    """A swept value in its display unit: ``200 um``, ``1 mm``, ``61 GPa``, ``x0.3``.

    Parameters
    ----------
    key
        One of :data:`PARAMETERS`.
    value
        The value in SI units (m, Pa; the core factor is dimensionless).
    digits
        Significant digits.
    """
    if key in ("h1", "h2"):
        return f"{value * 1e6:.{digits}g} um" if value < 1e-4 else f"{value * 1e3:.{digits}g} mm"
    if key == "e1":
        return f"{value / 1e9:.{digits}g} GPa"
    return f"x{value:.{digits}g}"


def axis_name(key: str) -> str:
    """A figure axis' name for a swept parameter, e.g. ``h2 core thickness``."""
    return f"{_SYMBOLS[key]} {PARAMETERS[key][0]}"


def _variant_item(key: str, value: float) -> str:
    # The core factor reads as a multiplier ("G x0.3"), the layers as values ("h2=2 mm").
    separator = " " if key == "g" else "="
    return f"{_SYMBOLS[key]}{separator}{value_text(key, value)}"


def variant_name(base: Stack, values: Mapping[str, float]) -> str:
    """``base`` name with the values that differ from it, e.g. ``paper[h1=200 um, E1=61 GPa]``."""
    own = base_values(base)
    changed = [
        _variant_item(key, values[key]) for key in PARAMETERS if key in values and values[key] != own[key]
    ]
    return f"{base.name}[{', '.join(changed)}]" if changed else base.name


def variant_document(base: Stack, values: Mapping[str, float]) -> dict[str, Any]:
    """The stack document of ``base`` with the swept ``values`` in place (see the module docstring)."""
    unknown = sorted(set(values) - set(PARAMETERS))
    if unknown:
        raise StudyError(f"unknown parameters {unknown}; known: {list(PARAMETERS)}")
    own = base_values(base)
    document = stack_document(base)
    document["name"] = variant_name(base, values)
    for key in ("h1", "e1"):
        if key in values and values[key] != own[key]:
            field_name = "thickness_m" if key == "h1" else "youngs_modulus_pa"
            document["constraining"][field_name] = float(values[key])
            if document["bottom_actuator"] is not None:
                document["bottom_actuator"][field_name] = float(values[key])
    if "h2" in values and values["h2"] != own["h2"]:
        document["core"]["thickness_m"] = float(values["h2"])
    if "g" in values and values["g"] != 1.0:
        material = base.core.material  # type: ignore[union-attr]
        factor = float(values["g"])
        document["core"]["material"] = {
            "name": f"{material.name} x{factor:g}",
            "source": f"{material.name} with both shear moduli multiplied by {factor!r}",
            "rubbery_shear_modulus_pa": material.rubbery_shear_modulus_pa * factor,
            "glassy_shear_modulus_pa": material.glassy_shear_modulus_pa * factor,
            "fractional_order": material.fractional_order,
            "relaxation_time_s": material.relaxation_time_s,
            "reference_temperature_c": material.reference_temperature_c,
            "activation_energy_j_mol": material.activation_energy_j_mol,
        }
    return document


def variant(base: str | Path | Stack, values: Mapping[str, float]) -> Stack:
    """The stack of one study point: ``base`` itself when ``values`` are its own, else a variant.

    Raises
    ------
    StackError
        A value the stack validation refuses (the message names the key and the value).
    """
    stack = load_stack(base)
    own = base_values(stack)
    if all(values[key] == own[key] for key in values):
        return stack
    return stack_from_document(variant_document(stack, values), f"study variant of {stack.name}")


# --------------------------------------------------------------------------------------------
# Evaluation of one point
# --------------------------------------------------------------------------------------------


#: The PD rule "worked" at 20 C when its loop realizes the asked-for first-mode damping within
#: this relative tolerance (the rule's own tolerance is 2 %).
PD_RULE_TOLERANCE = 0.05


def _instability(poles: np.ndarray, open_loop: PlantModel, dt: float) -> tuple[float | None, float | None]:
    """Where a sampled loop is unstable: (pole frequency, nearest open-loop mode), Hz.

    The pole frequency is that of the largest pole outside the unit circle on the principal
    branch (0 to the Nyquist frequency); the mode is the structural mode of ``open_loop``
    (``acld_controller.design.structural_modes``: below 500 Hz, damping below 0.5) whose
    sampled pole is nearest to it in the z-plane (a mode above the Nyquist frequency is
    seen through its alias). (None, None) for a stable loop.
    """
    worst = complex(poles[np.argmax(np.abs(poles))])
    if abs(worst) < 1.0:
        return None, None
    pole_hz = abs(math.atan2(worst.imag, worst.real)) / (2 * math.pi * dt)
    modes = structural_modes(open_loop)
    if not modes:
        return pole_hz, None
    sampled = [
        np.exp(
            complex(-m.damping_ratio, math.sqrt(1.0 - m.damping_ratio**2)) * 2 * math.pi * m.frequency_hz * dt
        )
        for m in modes
    ]
    nearest = int(np.argmin([min(abs(worst - z), abs(worst - z.conjugate())) for z in sampled]))
    return pole_hz, modes[nearest].frequency_hz


def _pd_test(stack: Stack, n_elements: int, core_model: str) -> dict[str, Any]:
    """The paper's PD test on AC/PCLD: designed at 20 C, closed around the beam at 50 C.

    The test only counts (``pd_valid``) when the rule worked at 20 C: it targeted the first
    mode, its 20 C loop is stable and realizes the damping asked for within
    :data:`PD_RULE_TOLERANCE`. Where the open-loop damping is already high (three times it
    is out of reach) or the first mode is damped beyond ``target_mode_hz``'s 0.3 (the rule
    then targets mode 2), a 50 C failure would say nothing about temperature.
    """
    dt = SAMPLE_PERIOD_S
    design_plant = beam_model("acpcld", LOW_TEMPERATURE_C, stack, n_elements, core_model=core_model)
    beam = beam_model("acpcld", HIGH_TEMPERATURE_C, stack, n_elements, core_model=core_model)
    f1 = vibration_modes(design_plant)[0].frequency_hz
    result: dict[str, Any] = {"pd_valid": False, "pd_invalid_reason": None, "pd_worse_than_open_loop": False}
    try:
        with np.errstate(all="ignore"):
            design = design_pd(design_plant, dt=dt)
    except ValueError as err:  # DesignError: the actuator cannot reach the mode
        result["pd_invalid_reason"] = f"PD rule refused: {err}"
        return result
    K = design.controller
    loop_20 = close_loop(sampled_design_plant(design_plant, dt), K)
    _, closed_20 = loop_modes(design_plant, K, dt)
    realized_20 = None if closed_20[0] is None else closed_20[0].damping_ratio
    loop_50 = close_loop(sampled_design_plant(beam, dt), K)
    open_50, closed_50 = loop_modes(beam, K, dt)
    open_zeta = open_50[0].damping_ratio
    closed_zeta = None if closed_50[0] is None else closed_50[0].damping_ratio
    result.update(
        {
            "pd_target_hz": design.target_hz,
            "pd_kp_v_per_m": design.kp,
            "pd_kd_v_s_per_m": design.kd,
            "pd_zeta1_20_target": design.damping_target,
            "pd_zeta1_20": realized_20,
            "pd_stable_20": bool(loop_20.stable),
            "pd_zeta1_50": closed_zeta,
            "pd_open_zeta1_50": open_zeta,
            "pd_ratio_50": None if closed_zeta is None else closed_zeta / open_zeta,
            "pd_stable_50": bool(loop_50.stable),
        }
    )
    result["pd_unstable_pole_hz_50"], result["pd_unstable_mode_hz_50"] = _instability(loop_50.poles, beam, dt)
    if abs(design.target_hz - f1) > 0.01 * f1:
        result["pd_invalid_reason"] = (
            f"the rule targets {design.target_hz:.4g} Hz, not the first mode at {f1:.4g} Hz "
            "(first-mode damping above 0.3)"
        )
    elif not loop_20.stable:
        result["pd_invalid_reason"] = "the rule's own 20 C loop is unstable"
    elif (
        realized_20 is None
        or abs(realized_20 - design.damping_target) > PD_RULE_TOLERANCE * design.damping_target
    ):
        result["pd_invalid_reason"] = (
            f"the rule asked for first-mode damping {design.damping_target:.3g} at 20 C and got "
            f"{'none' if realized_20 is None else format(realized_20, '.3g')}"
        )
    else:
        result["pd_valid"] = True
        result["pd_worse_than_open_loop"] = bool(
            (not loop_50.stable) or closed_zeta is None or closed_zeta < open_zeta
        )
    result.update(_best_pd_test(design_plant, beam, dt))
    return result


def _best_pd_test(design_plant: PlantModel, beam: PlantModel, dt: float) -> dict[str, Any]:
    """The paper's PD test with the best PD of the gain sweep
    (:func:`acld_controller.pd_sweep.pd_gain_sweep`: by the sine attenuation at the first mode
    at 20 C, among the PDs that keep its gain margin) instead of the rule's: ``pd_best_...``
    keys and ``pd_best_worse_than_open_loop`` (its 50 C loop unstable, or quieter than open
    loop by less than 0 dB at the 50 C first mode)."""
    sweep = pd_gain_sweep(design_plant, dt=dt)
    out: dict[str, Any] = {
        "pd_sweep": [row.as_dict() for row in sweep.rows],
        "pd_best_factor": None,
        "pd_best_worse_than_open_loop": None,
    }
    if sweep.best is None or sweep.design is None or sweep.design.pd is None:
        return out
    best = sweep.design.pd
    f1_50 = vibration_modes(beam)[0].frequency_hz
    attenuation_50 = sine_attenuation_db(beam, best.controller, f1_50, dt)
    out.update(
        {
            "pd_best_factor": sweep.rows[sweep.best].factor,
            "pd_best_attenuation_20_db": sweep.rows[sweep.best].attenuation_db,
            "pd_best_attenuation_50_db": attenuation_50,
            "pd_best_worse_than_open_loop": bool(attenuation_50 is None or attenuation_50 < 0),
        }
    )
    return out


def evaluate(
    stack: str | Path | Stack, n_elements: int = 5, core_model: str = "adf", pd: bool = True
) -> dict[str, Any]:
    """The study's quantities for one stack (see the module docstring).

    Returns
    -------
    dict
        ``stack`` (name); per treatment T in (acld, acpcld) and temperature in (20, 50):
        ``T_f1_20_hz``, ``T_zeta1_20``, ``T_f2_20_hz``, ``T_zeta2_20`` (and ``_50``), the
        first-mode gains from the voltage at 20 C ``T_gain_20_db`` (dB re 1 m/V, as
        ``model --json`` reports ``voltage_gain_db``), ``gap_20_db`` (ACLD minus AC/PCLD),
        ``T_f1_change_pct`` (100 (f1(50) / f1(20) - 1)), ``T_zeta1_ratio`` (zeta1(50) /
        zeta1(20)), ``shear_lag_20_m`` / ``shear_lag_50_m`` (at the ACLD beam's f1), the
        verdict ``gap_about_20db`` and, with ``pd``, the keys of the PD test (``pd_...``,
        ``pd_worse_than_open_loop``).
    """
    loaded = load_stack(stack)
    row: dict[str, Any] = {"stack": loaded.name}
    for treatment in ACTIVE_TREATMENTS:
        for temperature in (LOW_TEMPERATURE_C, HIGH_TEMPERATURE_C):
            model = beam_model(treatment, temperature, loaded, n_elements, core_model=core_model)
            modes = vibration_modes(model)
            tag = f"{treatment}_%s_{temperature:g}"
            row[tag % "f1" + "_hz"] = modes[0].frequency_hz
            row[tag % "zeta1"] = modes[0].damping_ratio
            row[tag % "f2" + "_hz"] = modes[1].frequency_hz if len(modes) > 1 else None
            row[tag % "zeta2"] = modes[1].damping_ratio if len(modes) > 1 else None
            if temperature == LOW_TEMPERATURE_C:
                row[f"{treatment}_gain_20_db"] = first_mode_gain_db(model, CONTROL_VOLTAGE.name)[0]
            if treatment == "acld":
                row[f"shear_lag_{temperature:g}_m"] = shear_lag_length(
                    loaded, temperature, modes[0].frequency_hz
                )
        f1_20, f1_50 = row[f"{treatment}_f1_20_hz"], row[f"{treatment}_f1_50_hz"]
        row[f"{treatment}_f1_change_pct"] = 100.0 * (f1_50 / f1_20 - 1.0)
        row[f"{treatment}_zeta1_ratio"] = row[f"{treatment}_zeta1_50"] / row[f"{treatment}_zeta1_20"]
    row["gap_20_db"] = row["acld_gain_20_db"] - row["acpcld_gain_20_db"]
    row["gap_about_20db"] = bool(GAP_BAND_DB[0] <= row["gap_20_db"] <= GAP_BAND_DB[1])
    if pd:
        row.update(_pd_test(loaded, n_elements, core_model))
    return row


# --------------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------------


def run_sweep(
    sweep: Sweep,
    n_elements: int = 5,
    core_model: str = "adf",
    pd: bool = True,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate every point of ``sweep``; one row per point, in :meth:`Sweep.points` order.

    Each row holds ``sweep``, ``name`` (the variant's name), ``h1_m``, ``e1_pa``, ``h2_m``,
    ``g`` (the point's values, the base stack's where not swept) and the keys of
    :func:`evaluate`. A point the model refuses (a value outside the stack's limits, a core
    fit that fails) keeps its values and gets ``error`` (the reason) instead of the results;
    the other points go on.
    """
    base = load_stack(sweep.stack)
    own = base_values(base)
    rows = []
    for point in sweep.points():
        values = {**own, **point}
        name = variant_name(base, values)
        if progress is not None:
            progress(name)
        row: dict[str, Any] = {
            "sweep": sweep.name,
            "base_stack": base.name,
            "name": name,
            "h1_m": values["h1"],
            "e1_pa": values["e1"],
            "h2_m": values["h2"],
            "g": values["g"],
        }
        try:
            row.update(evaluate(variant(base, values), n_elements, core_model, pd))
            row["error"] = None
        except ValueError as err:  # StackError, ModelError, DesignError: a refused point
            row["error"] = str(err)
        rows.append(row)
    return rows


def run_study(
    sweeps: Iterable[Sweep] | None = None,
    n_elements: int = 5,
    core_model: str = "adf",
    pd: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run ``sweeps`` (default :func:`default_sweeps`) and summarize where the verdicts hold.

    Returns
    -------
    dict
        ``sweeps`` (per sweep: ``name``, ``base_stack``, ``values``, ``varied``, ``n_points``),
        ``criteria`` (temperatures, the gap band, the PD rule), ``n_elements``, ``core_model``,
        ``rows`` (all points, see :func:`run_sweep`) and ``summary`` (per sweep: the largest
        gap and its point, the smallest PD ratio at 50 C and its point, the points meeting
        each verdict).
    """
    sweeps = default_sweeps() if sweeps is None else list(sweeps)
    rows: list[dict[str, Any]] = []
    described = []
    summary = []
    for sweep in sweeps:
        sweep_rows = run_sweep(sweep, n_elements, core_model, pd, progress)
        rows.extend(sweep_rows)
        described.append(
            {
                "name": sweep.name,
                "base_stack": load_stack(sweep.stack).name,
                "values": {key: list(value) for key, value in sweep.values.items()},
                "varied": list(sweep.varied),
                "n_points": sweep.n_points,
            }
        )
        summary.append(_summarize(sweep.name, sweep_rows, pd))
    return {
        "criteria": {
            "temperatures_c": [LOW_TEMPERATURE_C, HIGH_TEMPERATURE_C],
            "paper_gap_db": PAPER_GAP_DB,
            "gap_band_db": list(GAP_BAND_DB),
            "pd_rule": "acld_controller.pd.design_pd on acpcld at 20 C (3 x open-loop zeta1), "
            "sampled loop at 200 Hz around acpcld at 50 C"
            if pd
            else None,
            "pd_sweep": "the PD rule at "
            + ", ".join(f"{f:g}" for f in PD_SWEEP_FACTORS)
            + " x the open-loop zeta1 on acpcld at 20 C, the best by the sine attenuation at the "
            f"first mode (the paper's Figure 15 measure) among those keeping a gain margin of "
            f"x{MIN_GAIN_MARGIN:g}, run at 50 C: worse than open loop when its "
            "50 C sine attenuation is below 0 dB or its loop unstable"
            if pd
            else None,
            "bottom_actuator": "follows the constraining layer (thickness, modulus)",
        },
        "n_elements": n_elements,
        "core_model": core_model,
        "sweeps": described,
        "summary": summary,
        "rows": rows,
    }


def _summarize(name: str, rows: list[dict[str, Any]], pd: bool) -> dict[str, Any]:
    good = [r for r in rows if r.get("error") is None]
    result: dict[str, Any] = {"sweep": name, "n_points": len(rows), "n_refused": len(rows) - len(good)}
    if not good:
        return result
    widest = max(good, key=lambda r: r["gap_20_db"])
    result["largest_gap"] = {"name": widest["name"], "gap_20_db": widest["gap_20_db"]}
    result["gap_about_20db"] = [r["name"] for r in good if r["gap_about_20db"]]
    largest_shift = min(good, key=lambda r: r["acpcld_f1_change_pct"])
    result["largest_f1_drop"] = {
        "name": largest_shift["name"],
        "acpcld_f1_change_pct": largest_shift["acpcld_f1_change_pct"],
        "acpcld_zeta1_ratio": largest_shift["acpcld_zeta1_ratio"],
    }
    if pd:
        valid = [r for r in good if r["pd_valid"]]
        result["pd_rule_failed"] = [r["name"] for r in good if not r["pd_valid"]]
        rated = [r for r in valid if r["pd_stable_50"] and r["pd_ratio_50"] is not None]
        if rated:
            weakest = min(rated, key=lambda r: r["pd_ratio_50"])
            result["weakest_pd_at_50"] = {"name": weakest["name"], "pd_ratio_50": weakest["pd_ratio_50"]}
        result["pd_worse_than_open_loop"] = [r["name"] for r in valid if r["pd_worse_than_open_loop"]]
        result["pd_best_worse_than_open_loop"] = [
            r["name"] for r in good if r.get("pd_best_worse_than_open_loop")
        ]
    return result


__all__ = [
    "GAP_BAND_DB",
    "HIGH_TEMPERATURE_C",
    "LOW_TEMPERATURE_C",
    "PARAMETERS",
    "StudyError",
    "Sweep",
    "axis_name",
    "base_values",
    "default_sweeps",
    "evaluate",
    "parse_sweep",
    "pd_gain_sweep",
    "run_study",
    "run_sweep",
    "sine_attenuation_db",
    "stack_document",
    "value_text",
    "variant",
    "variant_document",
    "variant_name",
]
