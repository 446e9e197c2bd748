"""Small plants for the controller tests (imported by the test modules; not a test file)."""

from __future__ import annotations

import math

import numpy as np

from acld_core.linsys import PlantModel


def modal_plant(
    modes=((7.0, 0.02, 1e-3, 1e-5), (47.0, 0.10, -1.5e-5, -3e-7), (130.0, 0.05, 2e-6, 1e-7)),
) -> PlantModel:
    """A continuous modal beam: per mode (Hz, damping, static speaker gain m/N, static voltage gain m/V).

    Gains near the paper's scale (1e-3 m/N, 1e-5 m/V); the second mode's residues have the
    opposite sign, as for a tip sensor and a distributed actuator.
    """
    n = 2 * len(modes)
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    C = np.zeros((1, n))
    for i, (f, z, g1, g2) in enumerate(modes):
        w = 2 * math.pi * f
        j = 2 * i
        A[j, j + 1] = 1.0
        A[j + 1, j] = -w * w
        A[j + 1, j + 1] = -2 * z * w
        B[j + 1, 0] = g1 * w * w
        B[j + 1, 1] = g2 * w * w
        C[0, j] = 1.0
    return PlantModel(A, B, C, np.zeros((1, 2)), meta={"source": "modal test plant"})
