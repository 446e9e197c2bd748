"""The twin's numbers the report sets beside the bags': each session's first two modes
(:func:`twin_mode_frequencies`) and the first-mode peak gap between ACLD and AC/PCLD, identified
against the twin's (:func:`first_mode_gap_db`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acld_bringup import evidence
from acld_bringup import metrics as mx
from acld_core.contract import (
    ACTIVE_TREATMENTS,
    CONTROL_VOLTAGE,
    DESIGN_TEMPERATURE_C,
    SPEAKER_FORCE,
)
from acld_core.formats import read_plant
from acld_plant.beam import beam_model, vibration_modes


@functools.lru_cache(maxsize=64)
def twin_mode_frequencies(
    stack: str, treatment: str, temperature_c: float
) -> tuple[float | None, float | None]:
    """The twin's own first two vibration modes (Hz) at a session's stack, treatment and
    temperature: the centres of every session's band powers (None where the model has no such
    mode, e.g. an unknown stack)."""
    try:
        modes = vibration_modes(beam_model(treatment=treatment, temperature_c=temperature_c, stack=stack))
    except (ValueError, OSError):
        return None, None
    frequencies = [mode.frequency_hz for mode in modes[:2]]
    frequencies += [None] * (2 - len(frequencies))
    return frequencies[0], frequencies[1]


def first_mode_gap_db(
    identified: Mapping[str, Path], era: Mapping[str, Mapping[str, Any]], stack: str
) -> dict[str, Any]:
    """``{"speaker": gap, "voltage": gap}``: :func:`first_mode_gap_path_db` of the identified
    open loop's speaker -> tip (the paper's Figure 9) and voltage -> tip responses."""
    return {
        "speaker": first_mode_gap_path_db(identified, era, stack, SPEAKER_FORCE.name),
        "voltage": first_mode_gap_path_db(identified, era, stack, CONTROL_VOLTAGE.name),
    }


def first_mode_gap_path_db(
    identified: Mapping[str, Path], era: Mapping[str, Mapping[str, Any]], stack: str, input_name: str
) -> dict[str, Any]:
    """ACLD minus AC/PCLD peak gain (dB) at the first mode of the transfer function from
    ``input_name`` to the tip: identified (with an interval) and the twin's.

    The peak of a lightly damped mode scales as 1 / zeta, so the identified gap's 95 % interval
    is taken from the two first-mode damping intervals (log half-widths in quadrature, x 20 /
    ln 10); gains' own scatter is smaller and left out.
    """
    out: dict[str, Any] = {
        "twin": _twin_peak_db("acld", stack, input_name) - _twin_peak_db("acpcld", stack, input_name)
    }
    if not {"acld", "acpcld"} <= set(identified):
        out["why"] = "an identification (era) of ACLD or AC/PCLD failed or was not run"
        return out
    peaks, halves = {}, []
    for treatment in ACTIVE_TREATMENTS:
        plant = read_plant(identified[treatment])
        f1 = twin_mode_frequencies(stack, treatment, DESIGN_TEMPERATURE_C)[0]
        modes = [
            m
            for m in (era.get(treatment) or {}).get("modes", [])
            if abs(m["frequency_hz"] / f1 - 1) <= mx.MODE_MATCH_TOLERANCE
        ]
        if not modes or not modes[0].get("damping_ratio_ci"):
            out["why"] = f"{treatment}: no identified first mode with a damping interval near {f1:.2f} Hz"
            return out
        z = evidence.Interval.from_bounds(modes[0]["damping_ratio"], *modes[0]["damping_ratio_ci"])
        if z is None:
            out["why"] = f"{treatment}: the first mode's damping interval does not hold its value"
            return out
        halves.append(z.half_width)
        frequency = np.linspace(0.8 * f1, 1.2 * f1, 400)
        column = plant.inputs.index(input_name)
        peaks[treatment] = float(20 * np.log10(np.abs(plant.frequency_response(frequency)[0, column]).max()))
    value = peaks["acld"] - peaks["acpcld"]
    out["identified"] = evidence.Interval.from_linear(
        value, 2 * evidence.DB_PER_NEPER_POWER * math.hypot(*halves)
    )
    return out


def _twin_peak_db(treatment: str, stack: str, input_name: str) -> float:
    """Peak gain (dB of the input's unit) of the twin's 20 C response from ``input_name`` to the
    tip within 0.8-1.2 x its first mode."""
    model = beam_model(treatment, DESIGN_TEMPERATURE_C, stack)
    f1 = twin_mode_frequencies(stack, treatment, DESIGN_TEMPERATURE_C)[0]
    frequency = np.linspace(0.8 * f1, 1.2 * f1, 800)
    column = model.inputs.index(input_name)
    return float(20 * np.log10(np.abs(model.frequency_response(frequency)[0, column]).max()))
