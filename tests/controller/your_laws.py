"""Users' laws for the controller tests (imported by the test modules; not a test file): an LQG
designed with python-control on the built-in beam, and plug-in laws that misbehave, installed
as a distribution whose entry points the controller finds.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import control as ct
import numpy as np

from acld_controller.design import built_in_plant
from acld_controller.plugins import ENTRY_POINT_GROUP

#: The misbehaving plug-ins: entry-point name -> class in module ``faulty_laws``.
FAULTY = {"raising": "Raising", "nan": "ReturnsNan", "sleeping": "Sleeping", "counting": "Counting"}
#: Sample at which a faulty plug-in fails (0-based count of its steps).
FAILS_AT_STEP = 20
#: How long the sleeping plug-in sleeps in its failing step, s (ten times the 5 ms period).
SLEEP_S = 0.05

FAULTY_MODULE = f'''
"""Plug-in laws that fail at their step {FAILS_AT_STEP} (a test fixture)."""
import math
import time


class Counting:
    """A proportional law, -1e5 V/m, counting its steps."""

    def __init__(self, dt=0.005):
        self.dt = dt
        self.steps = 0

    def reset(self):
        self.steps = 0

    def step(self, y):
        self.steps += 1
        return -1e5 * y

    def state(self):
        return [float(self.steps)]


class Raising(Counting):
    def step(self, y):
        if self.steps >= {FAILS_AT_STEP}:
            raise ZeroDivisionError("the law divided by zero")
        return super().step(y)


class ReturnsNan(Counting):
    def step(self, y):
        if self.steps >= {FAILS_AT_STEP}:
            return math.nan
        return super().step(y)


class Sleeping(Counting):
    def step(self, y):
        if self.steps >= {FAILS_AT_STEP}:
            time.sleep({SLEEP_S})
        return super().step(y)
'''


def install_faulty_plugins(root: Path) -> Path:
    """Write the module ``faulty_laws`` and a distribution ``faulty-laws`` declaring its laws in
    the entry-point group of plug-in laws under ``root``; put ``root`` on ``sys.path`` (or
    PYTHONPATH) for importlib.metadata to find them. Returns ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "faulty_laws.py").write_text(textwrap.dedent(FAULTY_MODULE))
    info = root / "faulty_laws-1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: faulty-laws\nVersion: 1.0\n")
    lines = "".join(f"{name} = faulty_laws:{cls}\n" for name, cls in FAULTY.items())
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{lines}")
    return root


def lqg_design(states: int = 6) -> ct.StateSpace:
    """A continuous LQG of the built-in beam (acld, paper stack, 20 C): the voltage-to-tip path
    reduced to ``states`` by balanced truncation, LQR on the tip (10 um against 100 V) and a
    Kalman filter for 20 um of sensor noise. Tip displacement (m) in, voltage (V) out."""
    plant = built_in_plant()
    G = ct.balred(ct.ss(plant.A, plant.B[:, [1]], plant.C, plant.D[:, [1]]), states)
    K, _, _ = ct.lqr(G, G.C.T @ G.C / 1e-5**2, np.eye(1) / 100.0**2)
    L, _, _ = ct.lqe(G.A, G.B, G.C, np.eye(1) * 1e2, np.eye(1) * (2e-5) ** 2)
    return ct.ss(G.A - G.B @ K - L @ G.C, L, -K, 0)
