"""Figures of the beam model (matplotlib; used by the ``model`` command and the report).

Not part of the numerical core: this module imports matplotlib (Agg backend, files only).

* :func:`modulus_figure`: the paper's Figure 6, storage modulus and loss factor of the core
  versus frequency at several temperatures, with the GHM/ADF fit the beam model uses.
* :func:`bode_figure`: the paper's Figure 7, tip displacement per speaker newton and per
  control volt, magnitude and phase, for several treatments and temperatures.
* :func:`authority_figure`: first-mode actuator authority (dB re 1 m/V) of ACLD and AC/PCLD
  versus core temperature.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from acld_core.contract import CONTROL_VOLTAGE, SPEAKER_FORCE
from acld_core.linsys import PlantModel
from acld_plant.viscoelastic import (
    FractionalZener,
    complex_shear_modulus,
    fit_adf,
)


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write (120 dpi) and close a figure; the folder is made when missing."""
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def modulus_figure(
    path: str | Path,
    temperatures_c: Sequence[float] = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0),
    material: FractionalZener | None = None,
    frequency_range_hz: tuple[float, float] = (1.0, 1000.0),
    show_fit: bool = True,
) -> Path:
    """Write the core's shear storage modulus (Pa) and loss factor versus frequency (Hz).

    Parameters
    ----------
    path : str or Path
        Output image (PNG, PDF, SVG by suffix).
    temperatures_c : sequence of float
        Temperatures, C.
    material : FractionalZener, optional
        Defaults to DYAD-606.
    frequency_range_hz : (float, float)
        Horizontal axis, Hz.
    show_fit : bool
        Overlay the ADF series fitted over 1-200 Hz (dashed).

    Returns
    -------
    Path
    """
    path = Path(path)
    freq = np.logspace(np.log10(frequency_range_hz[0]), np.log10(frequency_range_hz[1]), 300)
    fig, (ax_g, ax_eta) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 7.0))
    for temperature in temperatures_c:
        modulus = complex_shear_modulus(freq, temperature, material)
        (line,) = ax_g.loglog(freq, modulus.real, label=f"{temperature:g} C")
        ax_eta.semilogx(freq, modulus.imag / modulus.real, color=line.get_color())
        if show_fit:
            fit = fit_adf(temperature, material)
            band = np.logspace(0, np.log10(200.0), 60)
            fitted = fit.modulus_at(band)
            ax_g.loglog(band, fitted.real, "--", color=line.get_color(), linewidth=1)
            ax_eta.semilogx(band, fitted.imag / fitted.real, "--", color=line.get_color(), linewidth=1)
    name = "DYAD-606" if material is None else material.name
    ax_g.set_ylabel("shear storage modulus G' (Pa)")
    ax_g.set_title(f"{name} complex shear modulus" + (" (dashed: ADF fit, 1-200 Hz)" if show_fit else ""))
    ax_g.legend(ncol=3, fontsize="small")
    ax_g.grid(True, which="both", alpha=0.3)
    ax_eta.set_ylabel("loss factor G''/G'")
    ax_eta.set_xlabel("frequency (Hz)")
    ax_eta.grid(True, which="both", alpha=0.3)
    return _save(fig, path)


def bode_figure(
    path: str | Path,
    models: Sequence[PlantModel],
    labels: Sequence[str],
    frequency_range_hz: tuple[float, float] = (1.0, 200.0),
) -> Path:
    """Write magnitude (dB re 1 m per unit input) and phase (deg) from both inputs to the tip.

    Parameters
    ----------
    path : str or Path
        Output image.
    models : sequence of PlantModel
        Continuous or discrete models with inputs (speaker_force, control_voltage).
    labels : sequence of str
        One legend entry per model.
    frequency_range_hz : (float, float)
        Horizontal axis, Hz.

    Returns
    -------
    Path
    """
    if len(models) != len(labels):
        raise ValueError(f"{len(models)} models but {len(labels)} labels")
    path = Path(path)
    freq = np.logspace(np.log10(frequency_range_hz[0]), np.log10(frequency_range_hz[1]), 400)
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11.0, 7.0))
    units = {SPEAKER_FORCE.name: "m/N", CONTROL_VOLTAGE.name: "m/V"}
    for model, label in zip(models, labels, strict=True):
        response = model.frequency_response(freq)
        for column, name in enumerate(model.inputs[:2]):
            h = response[0, column, :]
            with np.errstate(divide="ignore"):
                magnitude = 20 * np.log10(np.abs(h))
            axes[0, column].semilogx(freq, magnitude, label=label)
            axes[1, column].semilogx(freq, np.degrees(np.unwrap(np.angle(h))), label=label)
            axes[0, column].set_title(f"tip displacement / {name}")
            axes[0, column].set_ylabel(f"magnitude (dB re 1 {units.get(name, '')})")
            axes[1, column].set_ylabel("phase (deg)")
            axes[1, column].set_xlabel("frequency (Hz)")
    for ax in axes.flat:
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize="small")
    return _save(fig, path)


def authority_figure(
    path: str | Path,
    temperatures_c: Sequence[float],
    series: dict[str, Sequence[float]],
    title: str = "first-mode actuator authority",
) -> Path:
    """Write first-mode gain from the control voltage (dB re 1 m/V) versus temperature (C).

    Parameters
    ----------
    path : str or Path
        Output image.
    temperatures_c : sequence of float
        Temperatures, C.
    series : dict of str to sequence of float
        Label -> gain in dB, one value per temperature.
    title : str
        Figure title.
    """
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    for label, values in series.items():
        ax.plot(temperatures_c, values, "o-", label=label)
    ax.set_xlabel("core temperature (C)")
    ax.set_ylabel("peak |tip / voltage| near mode 1 (dB re 1 m/V)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, path)
