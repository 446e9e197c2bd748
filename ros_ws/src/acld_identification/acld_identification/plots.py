"""Figures of the ``era`` command: frequency responses, Hankel singular values, stabilization.

Shell code (matplotlib, Agg backend); the numbers come from :mod:`acld_identification.era`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def frequency_responses(path: Path, identified, reference=None, f_max_hz: float = 100.0) -> Path:
    """Identified vs model frequency response per input (as the paper's Figure 9): magnitude, phase."""
    plt = _figure()
    frequency = np.logspace(0, np.log10(f_max_hz), 600)
    response = identified.frequency_response(frequency)
    m = response.shape[1]
    fig, axes = plt.subplots(2, m, figsize=(6 * m, 6), sharex=True, squeeze=False)
    ref = reference.frequency_response(frequency) if reference is not None else None
    for j in range(m):
        name = identified.inputs[j]
        unit = "m/N" if name == "speaker_force" else "m/V"
        axes[0, j].loglog(frequency, np.abs(response[0, j]), label="identified (ERA)")
        axes[1, j].semilogx(frequency, np.degrees(np.unwrap(np.angle(response[0, j]))))
        if ref is not None and name in reference.inputs:
            k = reference.inputs.index(name)
            axes[0, j].loglog(frequency, np.abs(ref[0, k]), "--", label="model")
            axes[1, j].semilogx(frequency, np.degrees(np.unwrap(np.angle(ref[0, k]))), "--")
        axes[0, j].set_title(f"tip displacement / {name}")
        axes[0, j].set_ylabel(f"|G| ({unit})")
        axes[1, j].set_ylabel("phase (deg)")
        axes[1, j].set_xlabel("frequency (Hz)")
        axes[0, j].legend()
        for ax in axes[:, j]:
            ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def singular_values(path: Path, values: np.ndarray, order: int) -> Path:
    """Hankel singular values (log scale) with the chosen order marked."""
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    shown = values[: min(values.size, 80)]
    ax.semilogy(np.arange(1, shown.size + 1), shown, "o-", ms=3)
    ax.axvline(order + 0.5, color="r", ls="--", label=f"order {order}")
    ax.set_xlabel("index")
    ax.set_ylabel("singular value of H(0)")
    ax.set_title("Hankel singular values")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def stabilization(path: Path, diagram, f_max_hz: float = 100.0, stable=(), order: int | None = None) -> Path:
    """Stabilization diagram: modes per model order; filled = not spurious by EMAC/MPC.

    ``stable`` (the ``order_selection["stable_modes"]`` entries) are drawn as vertical lines at
    their frequencies over their orders; ``order`` (the chosen one) as a horizontal line.
    """
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 5))
    for order_k, modes in diagram:
        good = [m.frequency_hz for m in modes if not m.spurious]
        bad = [m.frequency_hz for m in modes if m.spurious]
        ax.plot(good, [order_k] * len(good), "o", color="C0", ms=4)
        ax.plot(bad, [order_k] * len(bad), "x", color="C3", ms=4)
    for chain in stable:
        orders = chain["orders"]
        ax.plot([chain["frequency_hz"]] * 2, [min(orders), max(orders)], "-", color="C2", lw=6, alpha=0.3)
    if order is not None:
        ax.axhline(order, color="k", ls="--", lw=1, label=f"chosen order {order}")
    ax.plot([], [], "o", color="C0", label="EMAC/MPC consistent")
    ax.plot([], [], "x", color="C3", label="flagged by EMAC/MPC")
    if stable:
        ax.plot([], [], "-", color="C2", lw=6, alpha=0.3, label="stable across orders")
    ax.set_xlim(0, f_max_hz)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    ax.set_title("Stabilization diagram")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
