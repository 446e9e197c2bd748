"""H-infinity damping design of the paper (eqs 13 to 17), with automatic weight selection.

The plant G = [G1 G2] (speaker force N, control voltage V -> tip displacement m) is augmented as
in the paper's Figure 5 and eq 14::

    [z1]   [W1 G1  W1 | -W1 G2]   [w_d]
    [z2] = [ 0     0  |  W2   ]   [w_n]
    [z3]   [ 0     0  |  W3 G2]   [---]
    [--]   [-----------------]    [u2 ]
    [y2]   [ G1    I  | -G2   ]

with u1a = w_d the speaker disturbance, u1b = w_n the fictitious sensor input, u2 the
controller output and y2 the measurement; the voltage on the piezo layer is ``v = -u2``, so
the paper's controller F (``u2 = F y2``) is the negative of the voltage law ``K`` stored in a
controller file (``v = K y``). The closed loop from w_d to y2 is the paper's eq 15,
S = G1 / (1 + F G2).

Signals are normalized before synthesis so that weights have plain meanings: the disturbance
input is scaled by ``disturbance_n`` (the speaker force the loop must handle, N), the
measurement by ``noise_m`` (the sensor accuracy, m; the laser is accurate to about 20 um),
so the identity from u1b in eq 14 is one noise level. Then

- ``W1`` (on the normalized tip displacement) is a second-order band-pass peaking at the
  target mode with gain ``w1_gain``: the larger it is, the smaller the resonant peak of
  S the controller must reach, hence the more damping;
- ``W2^-1`` (allowed voltage, V) is a third-order band-pass: ``w2_voltage_v`` over the band
  around the target mode, ``w2_dc_floor`` times that at low frequency (first-order corner at
  ``w2_low_ratio`` x target) and ``w2_hf_floor`` times that at high frequency (second-order
  corner at ``w2_high_ratio`` x target), so the controller rolls off on both sides and
  leaves the higher modes alone;
- ``W3`` (optional, on the plant output without the sensor input), a first-order
  high-pass of gain ``w3_gain`` at ``w3_corner_hz``; omitted by default as in the paper.

Automatic weight selection (``w1_gain=None``): gamma grows monotonically with the W1 gain, so
the gain is bracketed by doubling and then bisected (in log scale) until the achieved gamma
is within ``gamma_tolerance`` below ``gamma_target`` (1): the design asks for as much damping
as the plant, the voltage allowance W2 and the sensor noise allow. Every weight can instead
be fixed from a design file (:func:`weights_from_mapping`).

The synthesis is python-control ``hinfsyn`` (SLICOT SB10AD: two Riccati equations with gamma
iteration, Doyle et al. 1989). It runs in the w-plane of the sampled plant (see
:mod:`acld_controller.sampling`), so the discrete controller obtained by the Tustin map has
exactly the designed closed-loop norm. The full-order controller is then reduced to
``reduced_order`` (2) states by balancing-free square-root balanced truncation (SLICOT AB09AD
with JOB='N', the numerically robust form of the Safonov-Chiang Schur method), its stability
with the full-order plant is checked, and the closed-loop norm with the reduced controller is
reported next to gamma.

References
----------
Doyle, Glover, Khargonekar, Francis, "State-space solutions to standard H2 and H-infinity
control problems", IEEE TAC 34(8), 1989. Safonov and Chiang, "A Schur method for balanced
model reduction", ACC 1988. Varga, "Balancing-free square-root algorithm for computing
singular perturbation approximations", CDC 1991.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from acld_controller.errors import DesignError, SynthesisError
from acld_controller.loop import channel, check_plant, close_loop, design_delay, sampled_design_plant
from acld_core import slicot
from acld_core.contract import CONTROL_VOLTAGE, SAMPLE_PERIOD_S, SPEAKER_FORCE, VOLTAGE_LIMIT_V
from acld_core.linsys import Matrices, PlantModel, frequency_response, normalize_abcd
from acld_core.reduction import balanced_truncation, hinf_norm, modal_truncation, sweep_norm
from acld_core.sampling import inverse_tustin, tustin

#: A controller meets its H-infinity level gamma when the closed-loop norm computed
#: independently of SB10AD (a frequency sweep, or AB13DD) is at most ``gamma (1 +
#: LEVEL_RTOL)``: the two computations agree with SB10AD's level to about this relative
#: accuracy, and a design is only refused when its norm exceeds the level by more.
LEVEL_RTOL = 1e-3


@dataclass(frozen=True)
class HinfWeights:
    """Weights and scalings of the H-infinity design (SI units; see the module docstring).

    Attributes
    ----------
    target_hz : float or None
        Target mode frequency in Hz; None picks the first lightly damped mode of the plant.
    w1_gain : float or None
        Peak gain of W1 (dimensionless, on the noise-normalized displacement); None selects
        it automatically by bisection until gamma reaches ``gamma_target``.
    w1_damping : float
        Damping ratio of the W1 band-pass (its relative width), dimensionless.
    w2_voltage_v : float
        Voltage allowed over the target band per unit normalized disturbance, V; default the
        actuator's voltage limit (``VOLTAGE_LIMIT_V`` of the contract).
    w2_low_ratio, w2_high_ratio : float
        Corners of W2^-1 relative to the target frequency (low first order, high second order).
    w2_dc_floor, w2_hf_floor : float
        W2^-1 at DC and at high frequency relative to ``w2_voltage_v``.
    w3_gain : float or None
        High-frequency gain of the optional W3 (on the normalized plant output); None omits W3.
    w3_corner_hz : float
        Corner of W3, Hz.
    disturbance_n : float or None
        Speaker force that one unit of u1a stands for, N. None sets it from the plant's
        authority: ``authority_fraction`` times the force whose resonant response at the
        target equals that of ``w2_voltage_v`` on the actuator,
        ``w2_voltage_v |G2(j w_t)| / |G1(j w_t)|``. This makes the defaults independent of
        how strong the actuator is (the stiff stack has about 70 times the paper's authority).
    authority_fraction : float
        See ``disturbance_n``; 1 designs for the disturbance whose resonant response the
        full allowed voltage could just cancel.
    noise_m : float
        Sensor noise that one unit of u1b stands for, m.
    gamma_target : float
        Gamma the automatic selection aims at (1 means all weighted specifications are met).
    gamma_tolerance : float
        Relative tolerance of the automatic selection on gamma.
    design_order : int or None
        Order of the (balanced-truncated) plant used for the synthesis; None keeps every state
        whose Hankel singular value exceeds ``1e-7`` of the largest.
    reduced_order : int
        Order of the realized controller.
    """

    target_hz: float | None = None
    w1_gain: float | None = None
    w1_damping: float = 0.5
    w2_voltage_v: float = VOLTAGE_LIMIT_V
    w2_low_ratio: float = 0.25
    w2_high_ratio: float = 2.0
    w2_dc_floor: float = 0.01
    w2_hf_floor: float = 0.001
    w3_gain: float | None = None
    w3_corner_hz: float = 30.0
    disturbance_n: float | None = None
    authority_fraction: float = 1.0
    noise_m: float = 2e-5
    gamma_target: float = 1.0
    gamma_tolerance: float = 0.02
    design_order: int | None = None
    reduced_order: int = 2

    def __post_init__(self) -> None:
        positive = {
            "w1_damping": self.w1_damping,
            "w2_voltage_v": self.w2_voltage_v,
            "w2_low_ratio": self.w2_low_ratio,
            "w2_high_ratio": self.w2_high_ratio,
            "w2_dc_floor": self.w2_dc_floor,
            "w2_hf_floor": self.w2_hf_floor,
            "w3_corner_hz": self.w3_corner_hz,
            "authority_fraction": self.authority_fraction,
            "noise_m": self.noise_m,
            "gamma_target": self.gamma_target,
            "gamma_tolerance": self.gamma_tolerance,
        }
        for optional in ("target_hz", "w1_gain", "w3_gain", "disturbance_n"):
            if getattr(self, optional) is not None:
                positive[optional] = getattr(self, optional)
        for name, value in positive.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DesignError(f"{name} must be a finite number, got {value!r}")
            if value <= 0:
                raise DesignError(f"{name} must be > 0, got {value!r}")
        if not self.w2_low_ratio < 1 < self.w2_high_ratio:
            raise DesignError(
                f"need w2_low_ratio < 1 < w2_high_ratio, got {self.w2_low_ratio}, {self.w2_high_ratio}"
            )
        if self.w2_dc_floor >= 1 or self.w2_hf_floor >= 1:
            raise DesignError("w2_dc_floor and w2_hf_floor must be < 1 (W2^-1 is a band-pass)")
        if self.design_order is not None and (isinstance(self.design_order, bool) or self.design_order < 2):
            raise DesignError(f"design_order must be an integer >= 2 or None, got {self.design_order!r}")
        if isinstance(self.reduced_order, bool) or not isinstance(self.reduced_order, int):
            raise DesignError(f"reduced_order must be an integer, got {self.reduced_order!r}")
        if self.reduced_order < 1:
            raise DesignError(f"reduced_order must be >= 1, got {self.reduced_order}")

    def as_dict(self) -> dict[str, Any]:
        """Plain mapping (for design files and controller metadata)."""
        return asdict(self)


def weights_from_mapping(mapping: Mapping[str, Any] | None) -> HinfWeights:
    """HinfWeights from a design-file mapping; unknown keys are an error naming them."""
    mapping = dict(mapping or {})
    known = {f.name for f in fields(HinfWeights)}
    unknown = sorted(set(mapping) - known)
    if unknown:
        raise DesignError(f"unknown H-infinity weight keys {unknown}; known: {sorted(known)}")
    return HinfWeights(**mapping)


# --------------------------------------------------------------------------- weights


def _tf_to_ss(num, den) -> Matrices:
    """Proper SISO transfer function (coefficients, highest power first) to controllable form."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if den[0] == 0:
        raise DesignError("transfer function denominator has a zero leading coefficient")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    if num.size > n + 1:
        raise DesignError("transfer function is improper")
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = num[0]
    remainder = num[1:] - d * den[1:]
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    C = remainder.reshape(1, n)
    return A, B, C, np.array([[d]])


def w1_weight(weights: HinfWeights, target_hz: float, gain: float) -> Matrices:
    """W1(s) = gain 2 z w s / (s^2 + 2 z w s + w^2), w the target (rad/s); peak ``gain``."""
    w = 2 * math.pi * target_hz
    z = weights.w1_damping
    return _tf_to_ss([gain * 2 * z * w, 0.0], [1.0, 2 * z * w, w * w])


def w2_inverse_tf(weights: HinfWeights, target_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of W2^-1(s) (V per unit), the third-order band-pass."""
    w = 2 * math.pi * target_hz
    wl = weights.w2_low_ratio * w
    wh = weights.w2_high_ratio * w
    e = weights.w2_dc_floor
    h = weights.w2_hf_floor
    m = 1.0 / math.sqrt(h)
    # Low side: (s + e wl) / (s + wl): e at DC, 1 above wl.
    low_num = np.array([1.0, e * wl])
    low_den = np.array([1.0, wl])
    # High side: h (s^2 + sqrt2 m wh s + m^2 wh^2) / (s^2 + sqrt2 wh s + wh^2): 1 below wh, h above m wh.
    high_num = h * np.array([1.0, math.sqrt(2) * m * wh, (m * wh) ** 2])
    high_den = np.array([1.0, math.sqrt(2) * wh, wh * wh])
    num = weights.w2_voltage_v * np.polymul(low_num, high_num)
    den = np.polymul(low_den, high_den)
    return num, den


def w2_weight(weights: HinfWeights, target_hz: float) -> Matrices:
    """W2(s) (1/V): the inverse of :func:`w2_inverse_tf`, biproper and stable."""
    num, den = w2_inverse_tf(weights, target_hz)
    return _tf_to_ss(den, num)


def w3_weight(weights: HinfWeights) -> Matrices | None:
    """W3(s) = g (s + wc / 100) / (s + wc), or None when omitted."""
    if weights.w3_gain is None:
        return None
    wc = 2 * math.pi * weights.w3_corner_hz
    return _tf_to_ss([weights.w3_gain, weights.w3_gain * wc / 100], [1.0, wc])


def weight_responses(weights: HinfWeights, target_hz: float, gain: float, frequency_hz) -> dict:
    """|W1^-1| and |W2^-1| over ``frequency_hz`` (Figure 10); W1 in noise units, W2^-1 in V."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    w1 = frequency_response(*w1_weight(weights, target_hz, gain), f)[0, 0]
    num, den = w2_inverse_tf(weights, target_hz)
    s = 2j * math.pi * f
    w2inv = np.polyval(num, s) / np.polyval(den, s)
    return {"w1_inverse": 1.0 / np.abs(w1), "w2_inverse": np.abs(w2inv)}


# --------------------------------------------------------------------------- plant handling


def target_mode_hz(plant: PlantModel, max_damping: float = 0.3, min_hz: float = 0.5) -> float:
    """Frequency (Hz) of the first lightly damped mode of ``plant`` (the design target)."""
    for mode in plant.modes():
        if mode.frequency_hz >= min_hz and mode.damping_ratio < max_damping:
            return mode.frequency_hz
    raise DesignError(
        f"plant has no mode above {min_hz} Hz with damping below {max_damping}: no target; "
        "set target_hz in the design file"
    )


#: Plant poles above this multiple of the Nyquist frequency are residualized before sampling.
RESIDUALIZE_ABOVE_NYQUIST = 20.0


def wplane_plant(
    plant: PlantModel, dt: float, prewarp_hz: float, actuation_delay_s: float | None = None
) -> Matrices:
    """The sampled plant (ZOH for a continuous plant, the control voltage acting
    ``actuation_delay_s`` after each sample: :func:`~acld_controller.loop.sampled_design_plant`)
    mapped to the w-plane at ``prewarp_hz``.

    A continuous plant is first modal-truncated at 20 times the Nyquist frequency with its
    static gain kept (:func:`~acld_controller.sampling.modal_truncation`): poles that fast
    settle within a few microseconds, far inside one sample, and only their static gain is
    seen by a 200 Hz loop.
    """
    delay = design_delay(plant, actuation_delay_s)
    if plant.is_continuous:
        reduced = modal_truncation(plant.A, plant.B, plant.C, plant.D, RESIDUALIZE_ABOVE_NYQUIST * 0.5 / dt)
        plant = PlantModel(*reduced, dt=0.0, inputs=plant.inputs, outputs=plant.outputs, meta=plant.meta)
    sampled = sampled_design_plant(plant, dt, delay)
    return inverse_tustin(sampled.A, sampled.B, sampled.C, sampled.D, dt, prewarp_hz)


# --------------------------------------------------------------------------- augmented plant


@dataclass(frozen=True)
class AugmentedPlant:
    """The generalized plant of eqs 16-17 (w-plane), inputs [w_d, w_n, u2], outputs [z..., y2].

    ``n_z`` performance outputs (2, or 3 with W3); one measurement and one control.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    n_z: int


def augment(
    G: Matrices, weights: HinfWeights, target_hz: float, w1_gain: float, dt: float = 0.0
) -> AugmentedPlant:
    """Build eqs 16-17 from the normalized plant ``G`` with inputs [w_d, u2-voltage] (noise units).

    ``G`` maps [normalized disturbance, voltage (V)] to the noise-normalized displacement.
    With ``dt > 0`` ``G`` is discrete and the weights are mapped to the z-plane by the same
    Tustin transform (prewarped at ``target_hz``) that maps the controller, so the discrete
    augmented plant is the exact image of the w-plane one (the interconnection formulas are
    the same in both domains).
    """
    Ag, Bg, Cg, Dg = normalize_abcd(*G)
    Bg1, Bg2 = Bg[:, [0]], Bg[:, [1]]
    Dg1, Dg2 = Dg[:, [0]], Dg[:, [1]]
    A1, B1, C1, D1 = w1_weight(weights, target_hz, w1_gain)
    A2, B2, C2, D2 = w2_weight(weights, target_hz)
    W3 = w3_weight(weights)
    if dt > 0:
        A1, B1, C1, D1 = tustin(A1, B1, C1, D1, dt, target_hz)
        A2, B2, C2, D2 = tustin(A2, B2, C2, D2, dt, target_hz)
        W3 = tustin(*W3, dt, target_hz) if W3 is not None else None
    A3, B3, C3, D3 = W3 if W3 is not None else (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((0, 0)), None)
    ng, n1, n2, n3 = Ag.shape[0], A1.shape[0], A2.shape[0], A3.shape[0]
    n = ng + n1 + n2 + n3
    i1, i2, i3 = ng, ng + n1, ng + n1 + n2
    A = np.zeros((n, n))
    B = np.zeros((n, 3))
    A[:ng, :ng] = Ag
    A[i1:i2, :ng] = B1 @ Cg
    A[i1:i2, i1:i2] = A1
    A[i2:i3, i2:i3] = A2
    B[:ng, [0]] = Bg1
    B[:ng, [2]] = -Bg2
    B[i1:i2, [0]] = B1 @ Dg1
    B[i1:i2, [1]] = B1
    B[i1:i2, [2]] = -B1 @ Dg2
    B[i2:i3, [2]] = B2
    rows_C = []
    rows_D = []
    # z1 = W1 y2
    c = np.zeros((1, n))
    c[:, :ng] = D1 @ Cg
    c[:, i1:i2] = C1
    rows_C.append(c)
    rows_D.append(np.hstack([D1 @ Dg1, D1, -D1 @ Dg2]))
    # z2 = W2 u2
    c = np.zeros((1, n))
    c[:, i2:i3] = C2
    rows_C.append(c)
    rows_D.append(np.hstack([np.zeros((1, 2)), D2]))
    if n3:
        # z3 = W3 (plant output without the sensor input)
        A[i3:, :ng] = B3 @ Cg
        A[i3:, i3:] = A3
        B[i3:, [0]] = B3 @ Dg1
        B[i3:, [2]] = -B3 @ Dg2
        c = np.zeros((1, n))
        c[:, :ng] = D3 @ Cg
        c[:, i3:] = C3
        rows_C.append(c)
        rows_D.append(np.hstack([D3 @ Dg1, np.zeros((1, 1)), -D3 @ Dg2]))
    # y2 = G1 w_d + w_n - G2 u2
    c = np.zeros((1, n))
    c[:, :ng] = Cg
    rows_C.append(c)
    rows_D.append(np.hstack([Dg1, np.ones((1, 1)), -Dg2]))
    return AugmentedPlant(A, B, np.vstack(rows_C), np.vstack(rows_D), len(rows_C) - 1)


def lft(P: AugmentedPlant, F: Matrices) -> Matrices:
    """Lower LFT: the closed loop T_zw of ``P`` with ``u2 = F y2`` (D22 handled exactly)."""
    Ak, Bk, Ck, Dk = normalize_abcd(*F)
    nz = P.n_z
    A, B, C, D = P.A, P.B, P.C, P.D
    B1, B2 = B[:, :2], B[:, 2:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :2], D[:nz, 2:], D[nz:, :2], D[nz:, 2:]
    e = np.linalg.inv(np.eye(1) - D22 @ Dk)  # (I - D22 Dk)^-1, acting on y2
    # y2 = e (C2 x + D22 Ck xk + D21 w);  u2 = Ck xk + Dk y2
    Yx, Yk, Yw = e @ C2, e @ D22 @ Ck, e @ D21
    Ux, Uk, Uw = Dk @ Yx, Ck + Dk @ Yk, Dk @ Yw
    Acl = np.block([[A + B2 @ Ux, B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
    Bcl = np.vstack([B1 + B2 @ Uw, Bk @ Yw])
    Ccl = np.hstack([C1 + D12 @ Ux, D12 @ Uk])
    Dcl = D11 + D12 @ Uw
    return Acl, Bcl, Ccl, Dcl


# --------------------------------------------------------------------------- synthesis


@dataclass(frozen=True)
class Synthesis:
    """One synthesis: the controller F (u2 = F y2, noise units) at the level ``gamma``.

    Attributes
    ----------
    F : tuple of ndarray
        Controller matrices, order = order of the augmented plant.
    gamma : float
        The level the suboptimal controller was computed for: ||T_zw|| < gamma.
    gamma_optimal : float
        The estimated optimal level (bisection on feasibility, relative accuracy ``gamma_rtol``).
    norm : float
        ||T_zw|| of the closed loop with F, computed independently (SLICOT AB13DD).
    rcond : tuple of float
        SB10AD's reciprocal condition numbers (control, measurement, X and Y Riccati).
    w1_gain : float
        The W1 gain of the augmented plant.
    """

    F: Matrices
    gamma: float
    gamma_optimal: float
    norm: float
    rcond: tuple[float, ...]
    w1_gain: float


def suboptimal_controller(
    P: AugmentedPlant, gamma: float, verify: bool = True
) -> tuple[Matrices, tuple[float, ...]] | None:
    """The central controller with ||T_zw|| < ``gamma``, or None when ``gamma`` is infeasible.

    With ``verify`` a controller whose closed loop is unstable or exceeds ``gamma`` on a
    frequency sweep counts as infeasible too: near the optimum SB10AD was seen to return such
    controllers without an error (the final design is checked with AB13DD as well).

    Calls SLICOT SB10AD (two Riccati equations, Doyle et al. 1989) in its suboptimal mode
    (JOB=4) at the given level; python-control's ``hinfsyn`` calls the same routine but starts
    its own gamma iteration at 1e100 and scans, which is slow and was seen to report levels the
    returned controller does not meet, so the gamma iteration is done here by bisection on
    feasibility and every result is checked with an independent norm computation.
    """
    found = slicot.hinf_controller(P.A, P.B, P.C, P.D, n_controls=1, n_measurements=1, gamma=gamma)
    if found is None:
        return None
    Ak, Bk, Ck, Dk = found.A, found.B, found.C, found.D
    rcond = found.rcond
    F = normalize_abcd(Ak, Bk, Ck, Dk)
    if verify:
        # SB10AD can accept a level close to the optimum with ill-conditioned Riccati
        # solutions whose controller does not even stabilize: such a level counts as infeasible.
        if not sweep_norm(*lft(P, F)) <= gamma * (1.0 + LEVEL_RTOL):
            return None
    return F, rcond


def optimal_gamma(P: AugmentedPlant, rtol: float = 1e-3, upper: float = 1.0) -> float:
    """Smallest feasible level (relative accuracy ``rtol``) by doubling then bisection."""
    high = upper
    for _ in range(60):
        if suboptimal_controller(P, high) is not None:
            break
        high *= 2.0
    else:
        raise SynthesisError("no feasible H-infinity level below 2^60: check the plant and weights")
    low = high / 2.0
    for _ in range(60):
        if suboptimal_controller(P, low) is None:
            break
        high, low = low, low / 2.0
        if low < 1e-12:
            return high
    while high / low > 1.0 + rtol:
        mid = math.sqrt(low * high)
        if suboptimal_controller(P, mid) is None:
            low = mid
        else:
            high = mid
    return high


def synthesize(
    G: Matrices,
    weights: HinfWeights,
    target_hz: float,
    w1_gain: float,
    suboptimality: float = 0.02,
    gamma_rtol: float = 1e-3,
) -> Synthesis:
    """Solve the H-infinity problem for one W1 gain; controller at ``gamma_opt (1 + suboptimality)``.

    A slightly suboptimal level avoids the very fast, badly conditioned controller poles of the
    optimum without giving away performance.
    """
    P = augment(G, weights, target_hz, w1_gain)
    gamma_opt = optimal_gamma(P, rtol=gamma_rtol)
    gamma = gamma_opt * (1.0 + suboptimality)
    for _ in range(8):
        found = suboptimal_controller(P, gamma)
        if found is not None:
            F, rcond = found
            norm = hinf_norm(*lft(P, F))
            if norm <= gamma * (1.0 + LEVEL_RTOL):
                return Synthesis(F, float(gamma), float(gamma_opt), float(norm), rcond, float(w1_gain))
        gamma *= 1.0 + suboptimality
    raise SynthesisError(f"SB10AD found no controller meeting its level above the optimum {gamma_opt:.6g}")


def select_w1_gain(
    G: Matrices, weights: HinfWeights, target_hz: float, suboptimality: float = 0.02, max_iterations: int = 60
) -> tuple[Synthesis, list[tuple[float, bool]]]:
    """Automatic W1 selection: the largest W1 gain whose controller meets ``gamma_target``.

    Feasibility of the level ``gamma_target / (1 + suboptimality)`` is monotone in the W1 gain
    (a larger W1 only makes the weighted norm larger), so the gain is bracketed by doubling or
    halving from 1 and then bisected in log scale to the relative width ``gamma_tolerance``.
    Returns the synthesis at the accepted gain and the history ``[(w1_gain, feasible), ...]``.
    """
    level = weights.gamma_target / (1.0 + suboptimality)
    history: list[tuple[float, bool]] = []

    def feasible(gain: float) -> bool:
        ok = suboptimal_controller(augment(G, weights, target_hz, gain), level) is not None
        history.append((gain, ok))
        return ok

    gain = 1.0
    if feasible(gain):
        low = gain
        for _ in range(max_iterations):
            gain *= 2.0
            if not feasible(gain):
                break
            low = gain
        else:
            raise SynthesisError("W1 gain grows without bound: the weights do not constrain the design")
        high = gain
    else:
        high = gain
        for _ in range(max_iterations):
            gain /= 2.0
            if feasible(gain):
                break
            high = gain
        else:
            raise SynthesisError(
                f"no W1 gain meets gamma = {weights.gamma_target}: loosen W2 or the noise level"
            )
        low = gain
    while high / low > 1.0 + weights.gamma_tolerance:
        mid = math.sqrt(low * high)
        if feasible(mid):
            low = mid
        else:
            high = mid
    return synthesize(G, weights, target_hz, low, suboptimality), history


# --------------------------------------------------------------------------- the design


@dataclass(frozen=True)
class HinfDesign:
    """Result of :func:`design_hinf`. Voltage laws map tip displacement (m) to voltage (V).

    Attributes
    ----------
    controller : tuple of ndarray
        The realized discrete voltage law (A, B, C, D), order ``reduced_order``, period ``dt``.
    full_wplane, reduced_wplane : tuple of ndarray
        Full-order and reduced voltage laws in the w-plane.
    gamma : float
        The H-infinity level of the full-order controller: ||T_zw|| < gamma on the design plant.
    gamma_optimal : float
        The estimated optimal level for the selected weights.
    gamma_reduced : float
        ||T_zw|| with the reduced controller (inf if unstable), on the design plant.
    gamma_full_plant : float
        ||T_zw|| with the full-order controller, on the design plant.
    reduced_stabilizes : bool
        The realized (reduced, discrete) controller stabilizes the full-order sampled plant.
    truncation_bound : float
        Twice the discarded Hankel singular values of the design plant over the largest: the
        relative H-infinity distance between the design plant and the full-order one.
    weights : HinfWeights
        The weights used, ``w1_gain`` and ``target_hz`` filled in.
    history : list of (float, bool)
        The automatic selection's (W1 gain, feasible) sequence (empty for a hand-set gain).
    """

    controller: Matrices
    full_wplane: Matrices
    reduced_wplane: Matrices
    gamma: float
    gamma_optimal: float
    gamma_reduced: float
    gamma_full_plant: float
    reduced_stabilizes: bool
    weights: HinfWeights
    dt: float
    prewarp_hz: float
    plant_order: int
    design_plant_order: int
    rcond: tuple[float, ...]
    truncation_bound: float = 0.0
    history: list[tuple[float, bool]] = field(default_factory=list)

    @property
    def full_order(self) -> int:
        return self.full_wplane[0].shape[0]

    @property
    def reduced_order(self) -> int:
        return self.controller[0].shape[0]


def authority_disturbance(plant: PlantModel, weights: HinfWeights, target_hz: float) -> float:
    """``authority_fraction * w2_voltage_v |G2(j w_t)| / |G1(j w_t)|``, N (see HinfWeights)."""
    response = plant.frequency_response(np.array([target_hz]))[0, :, 0]
    g1 = abs(response[channel(plant, SPEAKER_FORCE.name)])
    g2 = abs(response[channel(plant, CONTROL_VOLTAGE.name)])
    if not (g1 > 0 and g2 > 0):
        raise DesignError(f"plant has no response at the target {target_hz:.4g} Hz from speaker or actuator")
    return float(weights.authority_fraction * weights.w2_voltage_v * g2 / g1)


def normalized_plant(Gw: Matrices, plant: PlantModel, weights: HinfWeights) -> Matrices:
    """Reorder to [speaker, voltage] and scale: inputs (disturbance units, V) -> noise units."""
    A, B, C, D = Gw
    order = [channel(plant, SPEAKER_FORCE.name), channel(plant, CONTROL_VOLTAGE.name)]
    scale_in = np.array([weights.disturbance_n, 1.0])
    Bn = B[:, order] * scale_in
    Dn = D[:, order] * scale_in / weights.noise_m
    return A, Bn, C / weights.noise_m, Dn


def voltage_law(F: Matrices, noise_m: float) -> Matrices:
    """The paper's F (u2 = F y2, y2 in noise units) as the voltage law v = K y, y in m."""
    A, B, C, D = F
    return A, -B / noise_m, C, -D / noise_m


def paper_controller(K: Matrices, noise_m: float) -> Matrices:
    """Inverse of :func:`voltage_law`."""
    A, B, C, D = K
    return A, -B * noise_m, C, -D * noise_m


def design_hinf(
    plant: PlantModel,
    weights: HinfWeights | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> HinfDesign:
    """Design the paper's H-infinity damping controller for ``plant`` and realize it at ``dt``.

    Parameters
    ----------
    plant : PlantModel
        Continuous (dt = 0) or discrete (dt equal to ``dt``) model with inputs speaker_force
        (N) and control_voltage (V) and output tip_displacement (m).
    weights : HinfWeights, optional
        Weights and scalings; defaults select W1 automatically.
    dt : float
        Controller sample period, s.
    actuation_delay_s : float, optional
        Time from a sample's instant to the moment its voltage acts, s (0 <= d <= dt); default
        :func:`~acld_controller.loop.design_delay`. The design plant, the synthesis and the
        stability check all include it.

    Returns
    -------
    HinfDesign

    Raises
    ------
    DesignError
        Plant without the beam's signals, bad weights, discrete plant with another period.
    SynthesisError
        SLICOT failed, or no W1 gain reaches the target gamma.
    """
    check_plant(plant)
    weights = weights or HinfWeights()
    target_hz = weights.target_hz or target_mode_hz(plant)
    if target_hz >= 0.5 / dt:
        raise DesignError(f"target mode {target_hz:.4g} Hz is not below the Nyquist frequency {0.5 / dt} Hz")
    if weights.disturbance_n is None:
        weights = replace(weights, disturbance_n=authority_disturbance(plant, weights, target_hz))
    Gw = wplane_plant(plant, dt, target_hz, actuation_delay_s)
    Gn, hsv = balanced_truncation(
        *normalized_plant(Gw, plant, weights), order=weights.design_order, balanced=True
    )
    if weights.w1_gain is None:
        syn, history = select_w1_gain(Gn, weights, target_hz)
    else:
        syn, history = synthesize(Gn, weights, target_hz, weights.w1_gain), []
    if not math.isfinite(syn.norm) or syn.norm > syn.gamma * (1.0 + LEVEL_RTOL):
        raise SynthesisError(
            f"SB10AD controller reaches ||T_zw|| = {syn.norm:.6g} above its level {syn.gamma:.6g}"
        )
    used = replace(weights, target_hz=float(target_hz), w1_gain=syn.w1_gain)
    F_red, _ = balanced_truncation(*syn.F, order=weights.reduced_order)
    # Norms with the full- and the reduced-order controller, on the design plant: its balanced
    # truncation keeps Hankel singular values down to 1e-7 of the largest, so its norms are
    # those of the full-order sampled plant within twice the discarded tail (reported).
    P = augment(Gn, used, target_hz, syn.w1_gain)
    gamma_full_plant = hinf_norm(*lft(P, syn.F))
    gamma_reduced = hinf_norm(*lft(P, F_red))
    # Stability of the realized (reduced, discrete) controller on the full-order sampled plant.
    K_red = voltage_law(F_red, weights.noise_m)
    controller = tustin(*K_red, dt, target_hz)
    reduced_stabilizes = close_loop(sampled_design_plant(plant, dt, actuation_delay_s), controller).stable
    K_full = voltage_law(syn.F, weights.noise_m)
    return HinfDesign(
        controller=controller,
        full_wplane=K_full,
        reduced_wplane=K_red,
        gamma=syn.gamma,
        gamma_optimal=syn.gamma_optimal,
        gamma_reduced=gamma_reduced,
        gamma_full_plant=gamma_full_plant,
        reduced_stabilizes=bool(reduced_stabilizes),
        truncation_bound=float(2 * np.sum(hsv[Gn[0].shape[0] :]) / hsv[0]) if hsv.size else 0.0,
        weights=used,
        dt=dt,
        prewarp_hz=float(target_hz),
        plant_order=plant.n_states,
        design_plant_order=Gn[0].shape[0],
        rcond=syn.rcond,
        history=history,
    )
