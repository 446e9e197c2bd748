"""The beam in feedback with a voltage law, and the sampled design path every law follows.

The controller runs at 200 Hz against a beam that holds each voltage over the sample period
(zero-order hold). All designs of this package are therefore made on the *sampled* plant:

1. a continuous plant is discretized exactly with a zero-order hold (what the beam does);
   a discrete plant (an ERA fit, dt = 0.005 s) is used as it is;
2. the discrete plant is mapped to the w-plane by the inverse Tustin transform prewarped at
   the target mode, ``s = c (z - 1) / (z + 1)`` with ``c = w_t / tan(w_t dt / 2)``;
3. the controller is designed there in continuous time and mapped back with the same Tustin
   transform.

The maps themselves (:func:`~acld_core.sampling.zoh`, :func:`~acld_core.sampling.zoh_delayed`,
:func:`~acld_core.sampling.tustin`, :func:`~acld_core.sampling.inverse_tustin`) live in
:mod:`acld_core.sampling`.

Actuation delay. The voltage that answers sample k acts ``actuation_delay_s`` after the sample
instant (the computation and the hop to the beam; the beam's ``actuation_delay_s``), so step 1
samples a continuous plant with the control voltage delayed by it
(:func:`sampled_design_plant`, the modified z-transform: one more state, the previous
voltage). Every design, check and margin of this package uses that plant;
:func:`design_delay` gives the default, :data:`~acld_core.contract.ACTUATION_DELAY_S` for a
continuous model and 0 for a discrete (identified) one, whose data already hold the beam's
delay. A delay of 0 is the plain ZOH, bit for bit.

The bilinear map sends the imaginary axis onto the unit circle and the left half-plane into the
unit disk, so stability and every H-infinity norm are preserved *exactly*: the discrete loop
(ZOH plant, Tustin controller) is the w-plane loop, frequency-warped, with the frequency exact
at the target mode. This is why the design needs no separate discretization error analysis and
why a continuous model and an ERA model go through the same path.

Conventions: state-space tuples ``(A, B, C, D)`` of float arrays; frequencies in Hz at the
public boundary, rad/s inside; a *voltage law* ``K`` maps tip displacement (m) to control
voltage (V) with positive feedback, ``v = K y`` (the paper's F is ``-K``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acld_controller.errors import DesignError
from acld_core.contract import ACTUATION_DELAY_S, CONTROL_VOLTAGE, SAMPLE_PERIOD_S, SPEAKER_FORCE
from acld_core.linsys import Matrices, PlantModel, frequency_response, normalize_abcd
from acld_core.sampling import zoh, zoh_delayed


def channel(plant: PlantModel, name: str) -> int:
    """Index of input ``name`` in ``plant.inputs``; DesignError when absent."""
    if name not in plant.inputs:
        raise DesignError(f"plant has inputs {list(plant.inputs)}, it lacks {name!r}")
    return plant.inputs.index(name)


def check_plant(plant: PlantModel) -> None:
    """Check that ``plant`` has the beam's signals (speaker_force, control_voltage -> one output)."""
    if not isinstance(plant, PlantModel):
        raise DesignError(f"plant must be a PlantModel, got {type(plant).__name__}")
    channel(plant, SPEAKER_FORCE.name)
    channel(plant, CONTROL_VOLTAGE.name)
    if len(plant.outputs) != 1:
        raise DesignError(f"plant must have one output (tip_displacement), got {list(plant.outputs)}")


def design_delay(plant: PlantModel, actuation_delay_s: float | None = None) -> float:
    """The actuation delay a design of ``plant`` assumes, s: ``actuation_delay_s`` when given,
    else :data:`~acld_core.contract.ACTUATION_DELAY_S` for a continuous model and 0 for a
    discrete one (identified from data that already hold the beam's delay)."""
    if actuation_delay_s is None:
        return ACTUATION_DELAY_S if plant.is_continuous else 0.0
    if isinstance(actuation_delay_s, bool) or not (
        isinstance(actuation_delay_s, (int, float))
        and math.isfinite(actuation_delay_s)
        and actuation_delay_s >= 0
    ):
        raise DesignError(f"actuation_delay_s must be a delay in s, >= 0, got {actuation_delay_s!r}")
    return float(actuation_delay_s)


_SAMPLED_MEMO: list[tuple[PlantModel, float, float, PlantModel]] = []


def sampled_design_plant(
    plant: PlantModel, dt: float = SAMPLE_PERIOD_S, actuation_delay_s: float | None = None
) -> PlantModel:
    """The plant a law at period ``dt`` (s) meets: ZOH with the control voltage acting
    :func:`design_delay` (s) after each sample instant (one more state when it is not 0).

    Raises
    ------
    DesignError
        A delay beyond one period, or a fractional delay of a discrete plant.
    """
    delay = design_delay(plant, actuation_delay_s)
    if delay == 0.0:
        return zoh(plant, dt)
    for cached, cached_dt, cached_delay, sampled in _SAMPLED_MEMO:
        if cached is plant and cached_dt == dt and cached_delay == delay:
            return sampled
    try:
        sampled = zoh_delayed(plant, dt, delay, (CONTROL_VOLTAGE.name,))
    except ValueError as err:
        raise DesignError(
            f"cannot sample the design plant with an actuation delay of {delay} s: {err}"
        ) from err
    _SAMPLED_MEMO.insert(0, (plant, dt, delay, sampled))
    del _SAMPLED_MEMO[8:]
    return sampled


@dataclass(frozen=True)
class Loop:
    """A closed loop of the beam and a voltage law ``v = K (y + r)``.

    Inputs ``[speaker_force (N), controller_input (m)]``, outputs ``[tip_displacement (m),
    control_voltage (V)]``; ``dt`` 0 for continuous time. ``r`` is an additive signal at the
    controller's input (the paper's 1 mV impulse "into the controller" of Figure 18, there in
    metres of equivalent displacement).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles (s-plane for dt = 0, z-plane otherwise)."""
        return np.linalg.eigvals(self.A)

    @property
    def spectral_abscissa(self) -> float:
        """max Re(s) (continuous) or max |z| - 1 (discrete): negative means stable."""
        poles = self.poles
        if poles.size == 0:
            return -math.inf
        if self.dt > 0:
            return float(np.max(np.abs(poles)) - 1.0)
        return float(np.max(poles.real))

    @property
    def stable(self) -> bool:
        """True when every closed-loop pole is strictly stable."""
        return self.spectral_abscissa < -1e-12

    def frequency_response(self, frequency_hz) -> np.ndarray:
        """Complex response, shape (2, 2, frequencies)."""
        return frequency_response(self.A, self.B, self.C, self.D, frequency_hz, self.dt)


def close_loop(plant: PlantModel, K: Matrices, dt: float | None = None) -> Loop:
    """Close ``plant`` (continuous or discrete) with the voltage law ``K = (Ak, Bk, Ck, Dk)``.

    ``K`` must be in the same time domain as ``plant`` (``dt`` defaults to ``plant.dt``).
    The algebraic loop through ``Dk`` and the plant's feedthrough is solved exactly.
    """
    check_plant(plant)
    Ak, Bk, Ck, Dk = normalize_abcd(*K)
    if Bk.shape[1] != 1 or Ck.shape[0] != 1:
        raise DesignError(f"K must be single-input single-output, got B {Bk.shape}, C {Ck.shape}")
    i_d = channel(plant, SPEAKER_FORCE.name)
    i_v = channel(plant, CONTROL_VOLTAGE.name)
    A, C = plant.A, plant.C
    B1, B2 = plant.B[:, [i_d]], plant.B[:, [i_v]]
    D1, D2 = plant.D[:, [i_d]], plant.D[:, [i_v]]
    gain = 1.0 - float(Dk[0, 0] * D2[0, 0])
    if abs(gain) < 1e-12:
        raise DesignError("the loop is algebraically singular (1 - Dk D2 = 0)")
    e = 1.0 / gain
    n, nk = A.shape[0], Ak.shape[0]
    # v = e (Ck xk + Dk C x + Dk D1 d + Dk r);  y = C x + D1 d + D2 v.
    Vx = e * Dk @ C
    Vk = e * Ck
    Vd = e * Dk @ D1
    Vr = e * Dk
    Acl = np.block([[A + B2 @ Vx, B2 @ Vk], [Bk @ (C + D2 @ Vx), Ak + Bk @ D2 @ Vk]])
    Bcl = np.block([[B1 + B2 @ Vd, B2 @ Vr], [Bk @ (D1 + D2 @ Vd), Bk @ (np.eye(1) + D2 @ Vr)]])
    Ccl = np.block([[C + D2 @ Vx, D2 @ Vk], [Vx, Vk]])
    Dcl = np.block([[D1 + D2 @ Vd, D2 @ Vr], [Vd, Vr]])
    del n, nk
    return Loop(Acl, Bcl, Ccl, Dcl, plant.dt if dt is None else dt)
