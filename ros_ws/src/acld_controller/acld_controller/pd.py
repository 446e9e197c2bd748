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

Reach. ``ds`` only scales the two gains, so the rule's PDs lie on one ray ``(kp, kd) = ds (kp_1,
kd_1)``. When the secant steps do not end on a stable loop at the target (a target the
first-order guess overshoots, or one beyond what the ray reaches), the ray is scanned
(:func:`pd_reach`): the realized first-mode damping and the stability of the full-order sampled
loop (actuation delay included) at a geometric grid of ``ds``, the stability limit by
bisection, the highest damping on the stable part by golden section; a reachable target is then
found by bisection between grid points. An unreachable target is refused
(:class:`UnreachableDampingError`) with the highest damping a stable PD of the rule reaches and
the gain margin it keeps: never a PD of another damping in its place.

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
from acld_controller.loop import channel, check_plant, close_loop, design_delay, sampled_design_plant
from acld_core.contract import CONTROL_VOLTAGE, SAMPLE_PERIOD_S
from acld_core.linsys import (
    Matrices,
    PlantModel,
    continuous_poles,
    is_mode_pole,
    match_poles,
    modes_from_poles,
    sampled_poles_to_s,
)
from acld_core.sampling import prewarp_constant, tustin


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
    """Residues of ``C (sI - A)^-1 B`` at the poles that stand for modes (one per complex pair,
    :func:`acld_core.linsys.is_mode_pole`).

    ``A`` must be diagonalizable (distinct poles), true of lightly damped structures.
    """
    eigenvalues, right = np.linalg.eig(np.asarray(A, dtype=float))
    left = np.linalg.inv(right)
    residues = (np.asarray(C) @ right)[0] * (left @ np.asarray(B))[:, 0]
    keep = is_mode_pole(eigenvalues)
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


#: Scan of the rule's ray (:func:`pd_reach`): grid points per doubling of the shift, and the
#: doublings below and above the first-order shift of the target that the grid spans.
RAY_POINTS_PER_OCTAVE = 4
RAY_OCTAVES_BELOW = 3
RAY_OCTAVES_ABOVE = 8
#: The scan upwards stops this many octaves past the highest damping seen (stable beyond it,
#: the damping falling all along).
RAY_OCTAVES_PAST_PEAK = 1.5
#: Bisection steps on the stability limit and on a reachable target, golden-section steps on
#: the maximum; the target is reached within this relative tolerance of the damping.
RAY_BISECTIONS = 12
RAY_GOLDEN_STEPS = 12
TARGET_TOLERANCE = 1e-4


@dataclass(frozen=True)
class PdReach:
    """The stable part of the rule's ray ``(kp, kd) = ds (kp_1, kd_1)`` on the sampled plant.

    Attributes
    ----------
    damping : float
        Highest realized first-mode damping ratio of a PD of the rule whose loop with the
        full-order sampled plant (actuation delay included) is stable.
    shift : float
        The rule's shift ``ds`` (rad/s) of that PD.
    kp, kd : float
        Its gains, V/m and V s/m.
    stability_limit : float
        Smallest shift found (rad/s) at which the loop is unstable; inf when none up to the
        end of the scan.
    open_loop_damping : float
        The target mode's open-loop damping ratio.
    """

    damping: float
    shift: float
    kp: float
    kd: float
    stability_limit: float
    open_loop_damping: float

    @property
    def gain_margin(self) -> float:
        """Factor by which both gains of the best PD may grow before the loop is unstable
        (inf: no limit found)."""
        return self.stability_limit / self.shift if self.shift > 0 else math.inf

    def as_dict(self) -> dict[str, float]:
        return {**asdict(self), "gain_margin": self.gain_margin}


class UnreachableDampingError(DesignError):
    """No stable PD of the rule reaches the damping target.

    Attributes
    ----------
    target : float
        The first-mode damping ratio asked for.
    reach : PdReach
        What the rule's stable PDs do reach.
    best : PdDesign
        The PD at the highest damping reached (stable), for a caller that wants it explicitly.
    """

    def __init__(self, message: str, target: float, reach: PdReach, best: PdDesign) -> None:
        super().__init__(message)
        self.target = target
        self.reach = reach
        self.best = best

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON of the refusal: ``refused``, ``damping_target``, ``reachable_damping``,
        the best PD's gains, shift and gain margin."""
        return {
            "law": "pd",
            "refused": str(self),
            "damping_target": self.target,
            "reachable_damping": self.reach.damping,
            "reachable_kp": self.reach.kp,
            "reachable_kd": self.reach.kd,
            "reachable_gain_margin": self.reach.gain_margin,
            "open_loop_damping": self.reach.open_loop_damping,
            "target_hz": self.best.target_hz,
            "tau_s": self.best.tau,
        }


@dataclass(frozen=True)
class _Ray:
    """The rule's PDs ``K(p_1) = -shift / R_1`` on the sampled plant ``plant_d``."""

    plant_d: PlantModel
    reference_s: np.ndarray
    s_target: complex
    residue: complex
    derivative: complex  # p_1 / (tau p_1 + 1)
    tau: float
    dt: float
    target_hz: float

    def gains(self, shift: float) -> tuple[float, float]:
        kappa = -shift / self.residue  # K(p1) asked for
        # K(p1) = -(kp + kd H): kd from the imaginary part, kp from the real part.
        kd = float((-kappa).imag / self.derivative.imag)
        kp = float((-kappa).real - kd * self.derivative.real)
        return kp, kd

    def law(self, shift: float) -> Matrices:
        return tustin(*pd_wplane(*self.gains(shift), self.tau), self.dt, self.target_hz)

    def evaluate(self, shift: float) -> tuple[float, bool]:
        """(realized first-mode damping ratio, loop stable) of the PD at ``shift`` (rad/s)."""
        z = np.linalg.eigvals(close_loop(self.plant_d, self.law(shift)).A)
        poles = sampled_poles_to_s(z, self.dt, self.reference_s)
        pole = poles[match_poles(np.array([self.s_target]), poles)[0]]
        stable = bool(z.size == 0 or float(np.max(np.abs(z))) - 1.0 < -1e-12)
        return float(-pole.real / abs(pole)), stable


def _ray_points(ray: _Ray, guess: float, goal: float) -> tuple[list[tuple[float, float]], float]:
    """Stable points ``(shift, damping)`` of the ray in increasing shift, and the stability
    limit (inf when none): a geometric grid around ``guess`` upwards until the first unstable
    point, the damping reaching ``goal``, the end of the grid, or the damping falling for
    RAY_OCTAVES_PAST_PEAK octaves; then the limit by bisection (its stable points kept)."""
    step = 2.0 ** (1.0 / RAY_POINTS_PER_OCTAVE)
    shift = guess / 2.0**RAY_OCTAVES_BELOW
    points: list[tuple[float, float]] = []
    limit = math.inf
    best = -math.inf
    past_peak = 0
    for _ in range((RAY_OCTAVES_BELOW + RAY_OCTAVES_ABOVE) * RAY_POINTS_PER_OCTAVE + 1):
        zeta, stable = ray.evaluate(shift)
        if not stable:
            limit = shift
            break
        points.append((shift, zeta))
        if zeta >= goal:
            return points, limit
        past_peak = 0 if zeta > best else past_peak + 1
        best = max(best, zeta)
        if past_peak >= RAY_OCTAVES_PAST_PEAK * RAY_POINTS_PER_OCTAVE:
            return points, limit
        shift *= step
    if math.isfinite(limit):
        low = points[-1][0] if points else 0.0
        for _ in range(RAY_BISECTIONS):
            middle = 0.5 * (low + limit)
            zeta, stable = ray.evaluate(middle)
            if stable:
                low = middle
                points.append((middle, zeta))
            else:
                limit = middle
    return points, limit


def _peak(ray: _Ray, points: list[tuple[float, float]]) -> tuple[float, float]:
    """(shift, damping) of the highest damping on the stable points, refined by golden section
    when it lies between two of them."""
    i = max(range(len(points)), key=lambda k: points[k][1])
    if i == 0 or i == len(points) - 1:
        return points[i]
    a, b = points[i - 1][0], points[i + 1][0]
    best = points[i]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    zc, zd = ray.evaluate(c), ray.evaluate(d)
    for _ in range(RAY_GOLDEN_STEPS):
        for shift, (zeta, stable) in ((c, zc), (d, zd)):
            if stable and zeta > best[1]:
                best = (shift, zeta)
        if zc[0] >= zd[0]:
            b, d, zd = d, c, zc
            c = b - ratio * (b - a)
            zc = ray.evaluate(c)
        else:
            a, c, zc = c, d, zd
            d = a + ratio * (b - a)
            zd = ray.evaluate(d)
    return best


def _reach_target(
    ray: _Ray, points: list[tuple[float, float]], goal: float, zeta_open: float
) -> float | None:
    """The smallest shift whose damping is ``goal`` within TARGET_TOLERANCE: bisection between
    the two stable points around the first crossing (the open loop, shift 0, before the
    first); None when no point reaches ``goal``.

    Raises
    ------
    DesignError
        The damping jumps across ``goal`` between two gains (no PD of the rule realizes it).
    """
    for (s0, z0), (s1, z1) in zip([(0.0, zeta_open), *points], points, strict=False):
        if z1 < goal:
            continue
        if abs(z1 - goal) < TARGET_TOLERANCE * goal:
            return s1
        low, high = (s0, z0), (s1, z1)
        for _ in range(4 * RAY_BISECTIONS):
            middle = 0.5 * (low[0] + high[0])
            zeta, stable = ray.evaluate(middle)
            if stable and abs(zeta - goal) < TARGET_TOLERANCE * goal:
                return middle
            if stable and zeta < goal:
                low = (middle, zeta)
            else:
                high = (middle, zeta if stable else math.nan)
        raise DesignError(
            f"the realized first-mode damping jumps from {low[1]:.4g} to {high[1]:.4g} across the target "
            f"{goal:.4g} between shifts {low[0]:.6g} and {high[0]:.6g} rad/s: no PD of the rule realizes it"
        )
    return None


def _rule_ray(
    plant: PlantModel, options: PdOptions, dt: float, actuation_delay_s: float | None
) -> tuple[_Ray, float, complex]:
    """The rule's ray for ``plant`` (its target mode, residue, filter), the target mode's
    open-loop damping ratio and its w-plane pole ``p_1`` (rad/s)."""
    target_hz = options.target_hz or target_mode_hz(plant)
    A, B, C, _D = wplane_plant(plant, dt, target_hz, actuation_delay_s)
    iv = channel(plant, CONTROL_VOLTAGE.name)
    modal = modal_residues(A, B[:, [iv]], C)
    w_target = 2 * math.pi * target_hz
    i1 = int(np.argmin(np.abs(np.abs(modal.poles) - w_target)))
    p1, R1 = modal.poles[i1], modal.residues[i1]
    tau = 1.0 / (options.filter_ratio * w_target)
    plant_d = sampled_design_plant(plant, dt, actuation_delay_s)
    reference_s = continuous_poles(plant.A, 0.0 if plant.is_continuous else dt)
    s_target = reference_s[match_poles(np.array([complex(-0.0, w_target)]), reference_s)[0]]
    zeta_open = float(-s_target.real / abs(s_target))
    ray = _Ray(plant_d, reference_s, s_target, R1, p1 / (tau * p1 + 1.0), tau, dt, float(target_hz))
    return ray, zeta_open, p1


def _design(ray: _Ray, kp: float, kd: float, zeta_goal: float, options: PdOptions) -> PdDesign:
    wplane = pd_wplane(kp, kd, ray.tau)
    return PdDesign(
        kp=kp,
        kd=kd,
        tau=ray.tau,
        controller=tustin(*wplane, ray.dt, ray.target_hz),
        wplane=wplane,
        target_hz=ray.target_hz,
        damping_target=float(zeta_goal),
        dt=ray.dt,
        options=replace(options, target_hz=ray.target_hz),
    )


def _check_residue(ray: _Ray) -> None:
    if abs(ray.residue) < 1e-300:
        raise DesignError(
            f"the actuator does not reach the target mode at {ray.target_hz:.4g} Hz (residue 0)"
        )


def _reach(ray: _Ray, points: list[tuple[float, float]], limit: float, zeta_open: float) -> PdReach:
    if not points:  # unstable from the first grid point on: the open loop is the best
        return PdReach(zeta_open, 0.0, 0.0, 0.0, limit, zeta_open)
    shift, zeta = _peak(ray, points)
    kp, kd = ray.gains(shift)
    return PdReach(float(zeta), float(shift), kp, kd, float(limit), zeta_open)


def pd_reach(
    plant: PlantModel,
    options: PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> PdReach:
    """The highest first-mode damping a stable PD of the rule reaches on ``plant``.

    The rule's PDs lie on one ray of gains; this scans it (the grid of RAY_POINTS_PER_OCTAVE
    points per doubling of the shift, from the first-order shift of the options' target /
    2**RAY_OCTAVES_BELOW up to the first unstable loop, x 2**RAY_OCTAVES_ABOVE, or
    RAY_OCTAVES_PAST_PEAK octaves past the highest damping), locates the stability limit by
    bisection and the maximum by golden section. Stability and damping are those of the
    full-order sampled loop with the actuation delay (``actuation_delay_s``, default
    :func:`~acld_controller.loop.design_delay`). Hand-set gains (``kp``/``kd``) are ignored.
    """
    check_plant(plant)
    options = options or PdOptions()
    ray, zeta_open, p1 = _rule_ray(plant, options, dt, actuation_delay_s)
    _check_residue(ray)
    goal = (
        options.damping_target if options.damping_target is not None else options.damping_factor * zeta_open
    )
    guess = max(goal - zeta_open, zeta_open) * abs(p1)
    points, limit = _ray_points(ray, guess, math.inf)
    return _reach(ray, points, limit, zeta_open)


def _search_ray(
    ray: _Ray, guess: float, goal: float, zeta_open: float, options: PdOptions, delay: float
) -> float:
    """The shift reaching ``goal`` on the stable part of the ray (:func:`_ray_points`);
    UnreachableDampingError with the reach when no stable PD of the rule reaches it."""
    if goal <= zeta_open:
        raise DesignError(
            f"the damping target {goal:.4g} is not above the open-loop damping {zeta_open:.4g} of the "
            f"{ray.target_hz:.4g} Hz mode and the rule's secant steps did not reach it"
        )
    points, limit = _ray_points(ray, guess, goal)
    shift = _reach_target(ray, points, goal, zeta_open)
    if shift is not None:
        return shift
    reach = _reach(ray, points, limit, zeta_open)
    if not math.isfinite(reach.gain_margin):
        margin = "no gain along the rule makes the loop unstable"
    elif reach.gain_margin < 1.01:
        margin = f"at the stability limit: gain margin x{reach.gain_margin:.5f}"
    else:
        margin = f"gain margin x{reach.gain_margin:.3g}"
    message = (
        f"damping target {goal:.4g} is out of reach: no stable PD of the rule (derivative filter at "
        f"{options.filter_ratio:g} x {ray.target_hz:.4g} Hz) reaches it on this plant with a {delay:g} s "
        f"actuation delay; the highest first-mode damping one reaches is {reach.damping:.4f} (open loop "
        f"{zeta_open:.4f}; kp {reach.kp:.4g} V/m, kd {reach.kd:.4g} V s/m; {margin})"
    )
    best = _design(ray, reach.kp, reach.kd, reach.damping, replace(options, damping_target=reach.damping))
    raise UnreachableDampingError(message, goal, reach, best)


def design_pd(
    plant: PlantModel,
    options: PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> PdDesign:
    """Tune the filtered PD law for the first mode of ``plant`` by the modal-placement rule.

    Secant steps on the rule's shift first; when they do not end on a stable loop at the
    target, the ray of the rule's gains is searched (:func:`pd_reach`'s scan, then bisection
    to the target).

    Parameters
    ----------
    plant : PlantModel
        Continuous or discrete (``dt``) beam model, inputs speaker_force (N), control_voltage (V).
    options : PdOptions, optional
    dt : float
        Sample period, s.
    actuation_delay_s : float, optional
        Time from a sample's instant to the moment its voltage acts, s; default
        :func:`~acld_controller.loop.design_delay`. The residues, the damping target's search
        and the realized loop all include it.

    Raises
    ------
    UnreachableDampingError
        No stable PD of the rule reaches the damping target; it names the highest damping one
        reaches and the gain margin that PD keeps.
    DesignError
        No target mode, a vanishing residue at the target (the actuator cannot move it), or
        bad options.
    """
    check_plant(plant)
    options = options or PdOptions()
    ray, zeta_open, p1 = _rule_ray(plant, options, dt, actuation_delay_s)
    zeta_goal = (
        options.damping_target if options.damping_target is not None else options.damping_factor * zeta_open
    )
    if options.kp is not None and options.kd is not None:
        return _design(ray, float(options.kp), float(options.kd), zeta_goal, options)
    _check_residue(ray)
    guess = (zeta_goal - zeta_open) * abs(p1)
    shift = guess
    previous: tuple[float, float] | None = None
    landed = False
    for _ in range(options.secant_steps):
        zeta, stable = ray.evaluate(shift)
        error = zeta - zeta_goal
        if abs(error) < TARGET_TOLERANCE * zeta_goal:
            landed = stable
            break
        if previous is None or previous[1] == error:
            new_shift = shift * (zeta_goal - zeta_open) / max(zeta - zeta_open, 1e-9)
        else:
            new_shift = shift - error * (shift - previous[0]) / (error - previous[1])
        previous = (shift, error)
        shift = new_shift
    if not landed:
        delay = design_delay(plant, actuation_delay_s)
        shift = _search_ray(ray, guess, zeta_goal, zeta_open, options, delay)
    kp, kd = ray.gains(shift)
    return _design(ray, kp, kd, zeta_goal, options)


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
    open_s = continuous_poles(plant.A, 0.0 if plant.is_continuous else dt)
    loop = close_loop(sampled_design_plant(plant, dt, actuation_delay_s), tustin(*wplane_law, dt, prewarp_hz))
    closed_s = sampled_poles_to_s(loop.poles, dt, open_s)
    open_modes = [s for s in open_s if is_mode_pole(s) and abs(s) / (2 * math.pi) < 0.5 / dt]
    open_modes.sort(key=abs)
    matched = match_poles(np.array(open_modes), closed_s)
    c = prewarp_constant(dt, prewarp_hz)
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
        s_new = complex(sampled_poles_to_s(z_new, dt, [s_open]))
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
    "PdReach",
    "UnreachableDampingError",
    "design_pd",
    "modal_residues",
    "modes_from_poles",
    "options_from_mapping",
    "pd_reach",
    "pd_response",
    "pd_wplane",
    "spillover",
]
