"""PD control of the first mode with a filtered derivative, and why it spills over.

The law (voltage v in V, tip displacement y in m, positive feedback ``v = K y``) is::

    K(s) = -(kp + kd s / (tau s + 1)),      tau = 1 / (filter_ratio * w_t)

designed in the w-plane of the sampled plant (see :mod:`acld_controller.sampling`) and realized
at 200 Hz by the Tustin map prewarped at the target mode w_t.

Tuning rule (modal placement of the target pole). With the plant's modal expansion
``G2(s) = sum_i R_i / (s - p_i)`` (voltage to tip), closing the loop moves pole i, to first
order, by ``dp_i = R_i K(p_i)``. The rule asks the target pole p_1 to move straight left by
``ds = (zeta_target - zeta_1) w_1``: ``K(j w_1) = -ds / R_1``, a pure damping increase with no
frequency shift. That complex value fixes the two real gains (kp sets the real part, kd the
imaginary part through the filtered derivative). Because the first-order shift is only exact
for small changes, ``ds`` is then corrected by secant steps on the sampled closed loop until
the realized first-mode damping equals the target.

Spillover. The same formula at the second mode, ``dp_2 = R_2 K(p_2)``, shows what the law does
there: the derivative's gain grows with frequency while its phase lead is eaten by the filter
and by the half-sample delay of the zero-order hold, and the residue R_2 of a tip sensor and a
distributed piezo actuator (non-collocated) need not have the sign of R_1. When ``Re(dp_2) > 0``
the second mode loses damping, the paper's observation ("the second mode becomes less damped
using the PD controller"). :func:`spillover` returns the prediction next to the realized loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from acld_controller.errors import DesignError
from acld_controller.hinf import target_mode_hz, wplane_plant
from acld_controller.loop import channel, check_plant, close_loop, sampled_design_plant
from acld_core.contract import CONTROL_VOLTAGE, SAMPLE_PERIOD_S
from acld_core.linsys import (
    Matrices,
    PlantModel,
    match_poles,
    modes_from_poles,
    sampled_poles_to_s,
    tustin,
)


@dataclass(frozen=True)
class PdOptions:
    """Options of the PD rule (SI units).

    Attributes
    ----------
    target_hz : float or None
        Target mode, Hz; None picks the first lightly damped plant mode.
    damping_factor : float
        Target first-mode damping as a multiple of the open-loop damping (used when
        ``damping_target`` is None).
    damping_target : float or None
        Absolute target damping ratio of the first mode.
    filter_ratio : float
        Derivative filter corner over the target frequency (tau = 1 / (ratio w_t)).
    kp, kd : float or None
        Hand-set gains (V/m and V s/m); both given bypasses the rule.
    secant_steps : int
        Corrections of the first-order rule on the sampled loop.
    """

    target_hz: float | None = None
    damping_factor: float = 3.0
    damping_target: float | None = None
    filter_ratio: float = 10.0
    kp: float | None = None
    kd: float | None = None
    secant_steps: int = 6

    def __post_init__(self) -> None:
        for name in ("damping_factor", "filter_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"{name} must be a positive number, got {value!r}")
        if self.damping_target is not None and not 0 < self.damping_target < 1:
            raise DesignError(f"damping_target must be in (0, 1), got {self.damping_target!r}")
        if self.target_hz is not None and not (math.isfinite(self.target_hz) and self.target_hz > 0):
            raise DesignError(f"target_hz must be a positive frequency in Hz, got {self.target_hz!r}")
        if (self.kp is None) != (self.kd is None):
            raise DesignError("give both kp and kd, or neither (then the rule sets them)")
        for name in ("kp", "kd"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise DesignError(f"{name} must be finite, got {value!r}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def options_from_mapping(mapping: Mapping[str, Any] | None) -> PdOptions:
    """PdOptions from a design-file mapping; unknown keys are an error naming them."""
    mapping = dict(mapping or {})
    known = {f.name for f in fields(PdOptions)}
    unknown = sorted(set(mapping) - known)
    if unknown:
        raise DesignError(f"unknown PD option keys {unknown}; known: {sorted(known)}")
    return PdOptions(**mapping)


def pd_wplane(kp: float, kd: float, tau: float) -> Matrices:
    """State space of ``K(s) = -(kp + kd s / (tau s + 1))`` (one state), V per m."""
    if not (math.isfinite(tau) and tau > 0):
        raise DesignError(f"tau must be a positive time constant in s, got {tau!r}")
    A = np.array([[-1.0 / tau]])
    B = np.array([[1.0]])
    C = np.array([[kd / tau**2]])
    D = np.array([[-(kp + kd / tau)]])
    return A, B, C, D


def pd_response(kp: float, kd: float, tau: float, s: complex) -> complex:
    """K(s) of the PD law at the complex point ``s`` (rad/s)."""
    return -(kp + kd * s / (tau * s + 1.0))


@dataclass(frozen=True)
class ModalResidues:
    """Poles ``p_i`` (rad/s, upper half-plane) and residues ``R_i`` (m/V/s) of voltage -> tip."""

    poles: np.ndarray
    residues: np.ndarray


def modal_residues(A, B, C) -> ModalResidues:
    """Residues of ``C (sI - A)^-1 B`` at the complex poles with positive imaginary part.

    ``A`` must be diagonalizable (distinct poles), true of lightly damped structures.
    """
    eigenvalues, right = np.linalg.eig(np.asarray(A, dtype=float))
    left = np.linalg.inv(right)
    residues = (np.asarray(C) @ right)[0] * (left @ np.asarray(B))[:, 0]
    keep = eigenvalues.imag > 0
    order = np.argsort(np.abs(eigenvalues[keep]))
    return ModalResidues(eigenvalues[keep][order], residues[keep][order])


@dataclass(frozen=True)
class PdDesign:
    """Result of :func:`design_pd`: gains, the realized discrete law and the modal story.

    Attributes
    ----------
    kp, kd, tau : float
        Proportional gain (V/m), derivative gain (V s/m), filter time constant (s).
    controller : tuple of ndarray
        The realized discrete voltage law (one state), period ``dt``.
    wplane : tuple of ndarray
        The law in the w-plane.
    target_hz, damping_target : float
        The target mode and the first-mode damping asked for.
    """

    kp: float
    kd: float
    tau: float
    controller: Matrices
    wplane: Matrices
    target_hz: float
    damping_target: float
    dt: float
    options: PdOptions


def _first_mode_damping(
    plant_d: PlantModel, K: Matrices, reference_s: np.ndarray, target_s: complex
) -> float:
    loop = close_loop(plant_d, K)
    poles = sampled_poles_to_s(loop.poles, plant_d.dt, reference_s)
    idx = match_poles(np.array([target_s]), poles)[0]
    pole = poles[idx]
    return float(-pole.real / abs(pole))


def design_pd(
    plant: PlantModel,
    options: PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> PdDesign:
    """Tune the filtered PD law for the first mode of ``plant`` by the modal-placement rule.

    Parameters
    ----------
    plant : PlantModel
        Continuous or discrete (``dt``) beam model, inputs speaker_force (N), control_voltage (V).
    options : PdOptions, optional
    dt : float
        Sample period, s.
    actuation_delay_s : float, optional
        Time from a sample's instant to the moment its voltage acts, s; default
        :func:`~acld_controller.loop.design_delay`. The residues, the damping target's secant
        search and the realized loop all include it.

    Raises
    ------
    DesignError
        No target mode, a vanishing residue at the target (the actuator cannot move it), or
        bad options.
    """
    check_plant(plant)
    options = options or PdOptions()
    target_hz = options.target_hz or target_mode_hz(plant)
    A, B, C, _D = wplane_plant(plant, dt, target_hz, actuation_delay_s)
    iv = channel(plant, CONTROL_VOLTAGE.name)
    modal = modal_residues(A, B[:, [iv]], C)
    w_target = 2 * math.pi * target_hz
    i1 = int(np.argmin(np.abs(np.abs(modal.poles) - w_target)))
    p1, R1 = modal.poles[i1], modal.residues[i1]
    tau = 1.0 / (options.filter_ratio * w_target)
    plant_d = sampled_design_plant(plant, dt, actuation_delay_s)
    reference_s = (
        np.linalg.eigvals(plant.A)
        if plant.is_continuous
        else sampled_poles_to_s(np.linalg.eigvals(plant.A), dt)
    )
    s_target = reference_s[match_poles(np.array([complex(-0.0, w_target)]), reference_s)[0]]
    zeta_open = float(-s_target.real / abs(s_target))
    zeta_goal = (
        options.damping_target if options.damping_target is not None else options.damping_factor * zeta_open
    )
    if options.kp is not None and options.kd is not None:
        kp, kd = float(options.kp), float(options.kd)
    else:
        if abs(R1) < 1e-300:
            raise DesignError(
                f"the actuator does not reach the target mode at {target_hz:.4g} Hz (residue 0)"
            )
        H = p1 / (tau * p1 + 1.0)

        def gains(shift: float) -> tuple[float, float]:
            kappa = -shift / R1  # K(p1) asked for
            # K(p1) = -(kp + kd H): kd from the imaginary part, kp from the real part.
            kd_ = float((-kappa).imag / H.imag)
            kp_ = float((-kappa).real - kd_ * H.real)
            return kp_, kd_

        def realized(shift: float) -> float:
            kp_, kd_ = gains(shift)
            return _first_mode_damping(
                plant_d, tustin(*pd_wplane(kp_, kd_, tau), dt, target_hz), reference_s, s_target
            )

        wn = abs(p1)
        shift = (zeta_goal - zeta_open) * wn
        previous: tuple[float, float] | None = None
        for _ in range(options.secant_steps):
            zeta = realized(shift)
            error = zeta - zeta_goal
            if abs(error) < 1e-4 * zeta_goal:
                break
            if previous is None or previous[1] == error:
                new_shift = shift * (zeta_goal - zeta_open) / max(zeta - zeta_open, 1e-9)
            else:
                new_shift = shift - error * (shift - previous[0]) / (error - previous[1])
            previous = (shift, error)
            shift = new_shift
        kp, kd = gains(shift)
    wplane = pd_wplane(kp, kd, tau)
    return PdDesign(
        kp=kp,
        kd=kd,
        tau=tau,
        controller=tustin(*wplane, dt, target_hz),
        wplane=wplane,
        target_hz=float(target_hz),
        damping_target=float(zeta_goal),
        dt=dt,
        options=replace(options, target_hz=float(target_hz)),
    )


@dataclass(frozen=True)
class ModeShift:
    """One plant mode under a law: open loop, first-order prediction, realized (sampled loop)."""

    frequency_hz: float
    open_loop_damping: float
    predicted_damping: float
    closed_loop_frequency_hz: float
    closed_loop_damping: float

    @property
    def loses_damping(self) -> bool:
        return self.closed_loop_damping < self.open_loop_damping


def spillover(
    plant: PlantModel,
    wplane_law: Matrices,
    prewarp_hz: float,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> list[ModeShift]:
    """Per plant mode below the Nyquist frequency: damping open loop, predicted and realized.

    The prediction is the first-order shift ``dp_i = R_i K(p_i)`` in the w-plane (where the law
    was designed); the realized value comes from the sampled closed loop (ZOH plant, Tustin
    law), with each pole mapped back on its alias branch.
    """
    check_plant(plant)
    A, B, C, _D = wplane_plant(plant, dt, prewarp_hz, actuation_delay_s)
    iv = channel(plant, CONTROL_VOLTAGE.name)
    modal = modal_residues(A, B[:, [iv]], C)
    open_s = (
        np.linalg.eigvals(plant.A)
        if plant.is_continuous
        else sampled_poles_to_s(np.linalg.eigvals(plant.A), dt)
    )
    loop = close_loop(sampled_design_plant(plant, dt, actuation_delay_s), tustin(*wplane_law, dt, prewarp_hz))
    closed_s = sampled_poles_to_s(loop.poles, dt, open_s)
    open_modes = [s for s in open_s if s.imag > 0 and abs(s) / (2 * math.pi) < 0.5 / dt]
    open_modes.sort(key=abs)
    matched = match_poles(np.array(open_modes), closed_s)
    c = 2 * math.pi * prewarp_hz / math.tan(math.pi * prewarp_hz * dt)
    shifts = []
    for s_open, j in zip(open_modes, matched, strict=True):
        # The w-plane image of this pole and its residue.
        w_image = c * np.tanh(s_open * dt / 2)
        k = int(np.argmin(np.abs(modal.poles - w_image)))
        p, R = modal.poles[k], modal.residues[k]
        K_p = _eval(wplane_law, p)
        p_new = p + R * K_p
        # Back to the s-plane exactly: z = (c + w) / (c - w), s = ln z / dt on the open pole's branch.
        z_new = (c + p_new) / (c - p_new)
        s_new = np.log(z_new) / dt
        s_new += 1j * round((s_open.imag - s_new.imag) * dt / (2 * math.pi)) * 2 * math.pi / dt
        zeta_open = float(-s_open.real / abs(s_open))
        s_cl = closed_s[j]
        shifts.append(
            ModeShift(
                frequency_hz=float(abs(s_open) / (2 * math.pi)),
                open_loop_damping=zeta_open,
                predicted_damping=float(-s_new.real / abs(s_new)),
                closed_loop_frequency_hz=float(abs(s_cl) / (2 * math.pi)),
                closed_loop_damping=float(-s_cl.real / abs(s_cl)),
            )
        )
    return shifts


def _eval(law: Matrices, s: complex) -> complex:
    A, B, C, D = law
    n = A.shape[0]
    return complex((C @ np.linalg.solve(s * np.eye(n) - A, B) + D)[0, 0])


__all__ = [
    "ModalResidues",
    "ModeShift",
    "PdDesign",
    "PdOptions",
    "design_pd",
    "modal_residues",
    "modes_from_poles",
    "options_from_mapping",
    "pd_response",
    "pd_wplane",
    "spillover",
]
