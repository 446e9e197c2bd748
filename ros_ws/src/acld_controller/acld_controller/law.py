"""The runtime controller: discrete laws, saturation with anti-windup, bumpless switching.

No ROS here: the node feeds one tip-displacement sample per call of :meth:`Controller.step`
and publishes what it returns.

Every available law (the built-in ``hinf`` and ``pd``, the laws of controller files, the
plug-ins) runs on every sample, active or not ("hot standby"), so each one's state always
reflects the true measurement history; ``off`` is the zero law. A linear law is a
:class:`DiscreteLaw`; a Python plug-in is wrapped in :class:`acld_controller.plugins.PluginLaw`.

Watchdog. A plug-in whose step raises, returns no finite number, leaves a non-finite state or
takes longer than the period is stopped: it is taken out of the laws (named in ``stopped``
with the reason, counted in ``watchdog_stops``); when it was the active law the controller
falls back to ``off`` at once, and that sample is answered with 0 V. The other laws go on.

Saturation and anti-windup. The voltage is clipped to ``+-voltage_limit_v``. Each law is
realized in observer form ``x+ = A x + B y + L (v_law - (C x + D y))``, where ``v_law`` is the
share of the applied (clipped) voltage attributed to the law; with no saturation the
correction is zero and the law is exactly ``(A, B, C, D)``. ``L`` places the poles of
``A - L C`` at ``antiwindup_radius`` times those of ``A`` (at most 0.5), so a saturated law's
state is pulled towards consistency with the voltage really applied instead of winding up
(the observer form of anti-windup, Astrom and Wittenmark, Computer-Controlled Systems, 1997,
section 8.5). A standby law is treated as if it alone were applied through the saturation.

Bumpless switching. When the law changes before sample k, the offset
``delta = v[k-1] - v_in[k-1]`` between the last applied voltage and the incoming law's own
output at that sample is carried over and decays geometrically,
``v[k+i] = sat(v_in[k+i] + a^(i+1) delta)``, ``a = exp(-dt / bumpless_tau_s)``. Hence the
documented bound on the voltage step at a switch::

    |v[k] - v[k-1]| <= |v_in[k] - v_in[k-1]| + (1 - a) |delta|

(the incoming law's own step plus a fraction 1 - a, 9.5 % for tau = 50 ms, of the mismatch),
and every later step adds at most ``(1 - a) a^i |delta|``. Saturation only shrinks steps.

Missing samples. The caller passes each sample's index (from its stamp); a gap of ``g``
samples advances every law ``g - 1`` times with the last measurement held (what the beam's
zero-order hold saw was the previous voltage; the laws must not fall behind in time). A gap
above ``max_gap_samples`` resets every state and the offset (the beam's watchdog has zeroed
the voltage by then). A sample not newer than the last is refused (out of order).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import place_poles

from acld_controller.errors import LawError
from acld_controller.plugins import LawFaultError, PluginLaw
from acld_core.contract import CONTROLLER_OFF, SAMPLE_PERIOD_S
from acld_core.linsys import is_real_pole

#: Largest |Im z| / max(1, |z|) of a pole that the anti-windup placement treats as real.
PLACEMENT_REAL_FRACTION = 1e-12


def _check_matrices(A, B, C, D) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    A = np.atleast_2d(np.asarray(A, dtype=float)) if np.size(A) else np.zeros((0, 0))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, 1)
    C = np.asarray(C, dtype=float).reshape(1, n)
    D = np.asarray(D, dtype=float).reshape(1, 1)
    for name, matrix in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(matrix)):
            raise LawError(f"{name} holds NaN or infinite entries")
    if n and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise LawError(
            f"the law is unstable (spectral radius {np.max(np.abs(np.linalg.eigvals(A))):.6g} >= 1); "
            "a standby law must be stable"
        )
    return A, B, C, D


def antiwindup_gain(A: np.ndarray, C: np.ndarray, radius: float = 0.5) -> np.ndarray:
    """Observer gain L (n, 1) with the poles of ``A - L C`` at ``radius`` x those of ``A``.

    Poles of A near the origin are moved to at most ``radius``; returns zeros when (C, A) is
    not observable enough for a well-conditioned placement (then saturation is plain clipping,
    harmless for a stable law).
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 1))
    poles = np.linalg.eigvals(A) * radius
    if n == 1:
        if abs(C[0, 0]) < 1e-300:
            return np.zeros((1, 1))
        return np.array([[(A[0, 0] - poles[0].real) / C[0, 0]]])
    # place_poles needs conjugate pairs and no repeated real pole: nudge repeated reals only.
    # Real here is real to round-off in the z-plane (scale max(1, |z|)), the linsys rule with a
    # tolerance tight enough that no lightly damped pair is taken for a real pole.
    real = is_real_pole(poles, fraction=PLACEMENT_REAL_FRACTION, floor=1.0)
    poles = np.array(
        [p.real * (1 + 1e-3 * i) if r else p for i, (p, r) in enumerate(zip(poles, real, strict=True))],
        dtype=complex,
    )
    if np.all(real):
        poles = poles.real
    observability = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(n)])
    if np.linalg.cond(observability) > 1e10:
        return np.zeros((n, 1))
    try:
        result = place_poles(A.T, C.T, poles)
    except (ValueError, np.linalg.LinAlgError):
        return np.zeros((n, 1))
    return np.asarray(result.gain_matrix).T.reshape(n, 1)


class DiscreteLaw:
    """One stable discrete voltage law with its state and anti-windup gain."""

    def __init__(self, A, B, C, D, antiwindup_radius: float = 0.5):
        self.A, self.B, self.C, self.D = _check_matrices(A, B, C, D)
        self.L = antiwindup_gain(self.A, self.C, antiwindup_radius)
        #: State, shape (n,).
        self.x = np.zeros(self.A.shape[0])
        self.last_output = 0.0
        # Flat copies for the per-sample arithmetic (B, C and D are not changed after this).
        self._b = self.B[:, 0].copy()
        self._c = self.C[0].copy()
        self._d = float(self.D[0, 0])

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def output(self, y: float) -> float:
        """The law's unsaturated voltage for measurement ``y`` (m) at the current state, V."""
        if not self.x.size:
            return self._d * y
        return float(self._c.dot(self.x)) + self._d * y

    def update(self, y: float, output: float, applied: float) -> None:
        """Advance the state with measurement ``y``; ``applied`` is the law's share, V."""
        self.last_output = output
        if self.x.size:
            x = self.A.dot(self.x)
            x += self._b * y
            x += self.L[:, 0] * (applied - output)
            self.x = x

    @property
    def finite(self) -> bool:
        """True while the state holds finite numbers only."""
        return bool(np.isfinite(self.x).all())

    def reset(self) -> None:
        self.x = np.zeros_like(self.x)
        self.last_output = 0.0


#: A law of the runtime: linear or a plug-in.
Law = DiscreteLaw | PluginLaw


@dataclass
class InputImpulse:
    """A one-sample test impulse on the controller's input (the paper's Figure 18 test: "an
    impulse input of 1 mVolt into the H-infinity controller").

    ``amplitude_m`` (m, in the units of the laser reading) is added to the first sample whose
    time is at or after ``at_s`` (s); ``at_s < 0`` or a zero amplitude arms nothing. Times are
    the node's session time of each sample (see the node). :meth:`arm` re-arms it.
    """

    amplitude_m: float = 0.0
    at_s: float = -1.0
    fired: bool = False
    applied: int = 0

    def arm(self, amplitude_m: float, at_s: float) -> None:
        self.amplitude_m, self.at_s, self.fired = float(amplitude_m), float(at_s), False

    def take(self, time_s: float) -> float:
        """The impulse to add to the sample at ``time_s`` (s): the amplitude once, else 0."""
        if self.fired or self.at_s < 0 or self.amplitude_m == 0.0 or time_s < self.at_s - 1e-9:
            return 0.0
        self.fired = True
        self.applied += 1
        return self.amplitude_m


@dataclass(frozen=True)
class StepResult:
    """One processed sample: the voltage to publish and what happened."""

    voltage_v: float
    saturated: bool
    missed: int
    law: str


class Controller:
    """The sample-driven controller of the node: laws, switching, saturation, gap handling.

    Parameters
    ----------
    laws : dict of str to (A, B, C, D)
        Discrete voltage laws by name (``hinf``, ``pd``, any other), all at period ``dt``;
        :meth:`set_plugin` adds Python laws.
    active : str
        Initial law: a key of ``laws`` or ``off``.
    voltage_limit_v : float
        Saturation limit, V (> 0).
    dt : float
        Sample period, s.
    bumpless_tau_s : float
        Time constant of the decaying switch offset, s (> 0).
    max_gap_samples : int
        Longest gap bridged by holding the measurement; a longer one resets the states.
    """

    def __init__(
        self,
        laws: dict[str, tuple],
        active: str,
        voltage_limit_v: float,
        dt: float = SAMPLE_PERIOD_S,
        bumpless_tau_s: float = 0.05,
        max_gap_samples: int = 200,
    ):
        if not (math.isfinite(dt) and dt > 0):
            raise LawError(f"dt must be a positive sample period in s, got {dt!r}")
        if not (math.isfinite(bumpless_tau_s) and bumpless_tau_s > 0):
            raise LawError(f"bumpless_tau_s must be a positive time in s, got {bumpless_tau_s!r}")
        self.dt = float(dt)
        self.decay = math.exp(-self.dt / bumpless_tau_s)
        self.max_gap_samples = int(max_gap_samples)
        self.laws: dict[str, Law] = {}
        #: Plug-in laws stopped by the watchdog: name -> reason.
        self.stopped: dict[str, str] = {}
        self.watchdog_stops = 0
        #: The last watchdog stop, one line ("" before any).
        self.last_fault = ""
        for name, matrices in laws.items():
            self.set_law(name, matrices)
        self.voltage_limit_v = 1.0
        self.set_voltage_limit(voltage_limit_v)
        if active != CONTROLLER_OFF and active not in self.laws:
            raise LawError(f"active law must be one of {[*self.laws, CONTROLLER_OFF]}, got {active!r}")
        self.active = active
        self.offset = 0.0
        self.last_voltage = 0.0
        self.last_index: int | None = None
        self.last_y = 0.0
        self.samples = 0
        self.missed = 0
        self.out_of_order = 0
        self.saturations = 0
        self.switches = 0
        self.resets = 0
        self.last_switch_mismatch_v = 0.0

    # ------------------------------------------------------------------ configuration
    def set_law(self, name: str, matrices: tuple) -> None:
        """Install (or replace) law ``name``; a replaced active law switches bumplessly."""
        if name == CONTROLLER_OFF:
            raise LawError("'off' is the zero law and cannot be replaced")
        self._install(name, DiscreteLaw(*matrices))

    def set_plugin(
        self, name: str, law: object, time_limit_s: float | None = None, clock: Any = time.perf_counter
    ) -> None:
        """Install (or replace) the plug-in ``law`` as ``name``, reset to rest; its steps may take
        at most ``time_limit_s`` (default: the period), s, on ``clock``."""
        if name == CONTROLLER_OFF:
            raise LawError("'off' is the zero law and cannot be replaced")
        runtime = PluginLaw(name, law, self.dt if time_limit_s is None else time_limit_s, clock)
        runtime.reset()
        self._install(name, runtime)

    def _install(self, name: str, law: Law) -> None:
        old = self.laws.get(name)
        self.laws[name] = law
        self.stopped.pop(name, None)
        if old is not None and getattr(self, "active", None) == name:
            # The new law starts from rest: carry the last voltage over as the decaying offset.
            self._begin_switch(name)

    def remove_law(self, name: str) -> None:
        """Take law ``name`` out (not the active one: switch away first)."""
        if name == self.active:
            raise LawError(f"law {name} is active: switch to another law before removing it")
        self.laws.pop(name, None)

    def _stop(self, name: str, reason: str) -> None:
        """The watchdog: take the faulty law out; the active one falls back to ``off`` (0 V)."""
        self.laws.pop(name, None)
        self.stopped[name] = reason
        self.watchdog_stops += 1
        self.last_fault = f"law {name} stopped by the watchdog: {reason}"
        if self.active == name:
            self.active = CONTROLLER_OFF
            self.offset = 0.0
            self.last_fault += "; running off (0 V)"

    def set_voltage_limit(self, voltage_limit_v: float) -> None:
        if isinstance(voltage_limit_v, bool) or not (
            isinstance(voltage_limit_v, (int, float))
            and math.isfinite(voltage_limit_v)
            and voltage_limit_v > 0
        ):
            raise LawError(f"voltage_limit_v must be a positive voltage in V, got {voltage_limit_v!r}")
        self.voltage_limit_v = float(voltage_limit_v)

    def switch(self, name: str) -> float:
        """Make ``name`` (a law or ``off``) active from the next sample; returns the mismatch, V."""
        if name != CONTROLLER_OFF and name not in self.laws:
            raise LawError(f"unknown law {name!r}; available: {[*self.laws, CONTROLLER_OFF]}")
        if name == self.active:
            return 0.0
        self.active = name
        return self._begin_switch(name)

    def _begin_switch(self, name: str) -> float:
        incoming = 0.0 if name == CONTROLLER_OFF else self.laws[name].last_output
        self.offset = self.last_voltage - incoming
        self.switches += 1
        self.last_switch_mismatch_v = self.offset
        return self.offset

    def bumpless_bound(self, incoming_step_v: float, mismatch_v: float) -> float:
        """The documented bound on the voltage step at a switch, V."""
        return abs(incoming_step_v) + (1.0 - self.decay) * abs(mismatch_v)

    # ------------------------------------------------------------------ samples
    def _advance_laws(self, y: float) -> float:
        """One sample for every law; returns the applied voltage."""
        limit = self.voltage_limit_v
        outputs: dict[str, float] = {}
        for name, law in list(self.laws.items()):
            try:
                outputs[name] = law.output(y)
            except LawFaultError as fault:
                self._stop(name, str(fault))
        own = 0.0 if self.active == CONTROLLER_OFF else outputs[self.active]
        self.offset *= self.decay
        command = own + self.offset
        voltage = min(max(command, -limit), limit)
        saturated = voltage != command
        for name, law in self.laws.items():
            if name not in outputs:
                continue
            if name == self.active:
                law.update(y, outputs[name], voltage - self.offset)
            else:
                law.update(y, outputs[name], min(max(outputs[name], -limit), limit))
        self.last_voltage = voltage
        if saturated:
            self.saturations += 1
        return voltage

    def step(self, y: float, index: int | None = None) -> StepResult | None:
        """Process sample ``index`` (from its stamp) with tip displacement ``y`` (m).

        Returns None for a sample not newer than the last one (counted in ``out_of_order``,
        no state change); otherwise the voltage to publish for this sample. Up to
        ``max_gap_samples`` missing samples are bridged by holding the last reading (counted in
        ``missed``); a longer jump of the stamps, forward or back, restarts the states on the
        new timeline (counted in ``resets``).
        """
        if not math.isfinite(y):
            raise LawError(f"tip displacement must be finite, got {y!r}")
        missed = 0
        if index is not None:
            if self.last_index is not None:
                gap = index - self.last_index
                if -self.max_gap_samples <= gap <= 0:
                    self.out_of_order += 1
                    return None
                if gap <= 0 or gap - 1 > self.max_gap_samples:
                    # A jump of the timeline by more than the longest bridged gap, either way:
                    # a restarted beam, a reset sim clock, or one bogus stamp. Refusing every
                    # later sample as "out of order" behind a stamp in 2038 would stop control
                    # for good, so the states restart on the new timeline (counted in resets).
                    self.reset()
                else:
                    missed = gap - 1
                    for _ in range(missed):
                        self._advance_laws(self.last_y)
                    self.missed += missed
            self.last_index = index
        saturations_before = self.saturations
        voltage = self._advance_laws(y)
        if not (math.isfinite(voltage) and all(law.finite for law in self.laws.values())):
            # A state overflowed (a reading near the float limit got through): restart the laws
            # rather than ever command a NaN or infinite voltage (counted in resets).
            self.reset()
            voltage = 0.0
        self.last_y = y
        self.samples += 1
        return StepResult(voltage, self.saturations > saturations_before, missed, self.active)

    def reset(self) -> None:
        """Zero every state, the offset and the last voltage (after a long gap)."""
        for law in self.laws.values():
            law.reset()
        self.offset = 0.0
        self.last_voltage = 0.0
        self.resets += 1
