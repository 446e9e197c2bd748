"""Discrete-time simulator of a continuous beam model: zero-order hold, laser noise, input guards.

Owns :class:`BeamSimulator` (no ROS): any continuous :class:`~acld_core.linsys.PlantModel`
with inputs ``(speaker_force [N], control_voltage [V])`` and output ``tip_displacement [m]``,
sampled at ``sample_rate_hz`` and integrated exactly (ZOH over ``internal_rate_hz`` steps,
:func:`acld_plant.sample_hold.period_matrices`); laser noise (m) is a pure function of
``(seed, k)``. Guards: a non-finite input is refused and counted, an out-of-range one clamped,
and a watchdog holds 0 V when commands stop. Which voltages reach it is
:mod:`acld_plant.voltage_gate`; the rules in full are in docs/model.md (Running the beam).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from acld_core.contract import (
    INTERNAL_RATE_HZ,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    SAMPLE_RATE_HZ,
    VOLTAGE_LIMIT_V,
)
from acld_core.linsys import PlantModel
from acld_plant.errors import SimulatorError
from acld_plant.sample_hold import (
    check_nonnegative,
    check_positive,
    delay_steps,
    period_matrices,
    physical_state_indices,
)
from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N
from acld_plant.waveforms import GaussianSequence

#: Default standard deviation of the laser's noise, m: the paper's sensor accuracy (20 um).
DEFAULT_SENSOR_NOISE_M = 20e-6
#: Noise stream tag of the laser, so that the sensor noise differs from a speaker signal
#: seeded with the same number.
SENSOR_NOISE_STREAM = 1

_SPEAKER, _VOLTAGE = 0, 1


@dataclass(frozen=True)
class SimulatorStats:
    """A snapshot of the simulator's counters and held inputs.

    Attributes
    ----------
    sample_index : int
        Index ``k`` of the current sample (number of ``advance`` calls so far).
    time_s : float
        Sample time ``t_k`` in s.
    refused_voltage, refused_speaker : int
        NaN or infinite commands refused, per input.
    clamped_voltage : int
        Voltage commands clamped to ``+-voltage_limit_v``.
    clamped_speaker : int
        Speaker forces clamped to ``+-speaker_force_limit_n``.
    watchdog_trips : int
        Transitions into the watchdog's 0 V state.
    watchdog_active : bool
        True while the watchdog holds the actuator at 0 V.
    applied_voltage_v : float
        Voltage applied over the last integrated sample period (after guards and watchdog), V.
    speaker_force_n : float
        Speaker force held for the next sample period, N.
    plant_changes : int
        Number of ``set_plant`` calls.
    plant_changed_at : int
        Sample index of the last ``set_plant`` (-1 if none): the new model integrates from it.
    """

    sample_index: int
    time_s: float
    refused_voltage: int
    refused_speaker: int
    clamped_voltage: int
    clamped_speaker: int
    watchdog_trips: int
    watchdog_active: bool
    applied_voltage_v: float
    speaker_force_n: float
    plant_changes: int
    plant_changed_at: int


class BeamSimulator:
    """Sampled simulation of a continuous beam model with held inputs, laser noise and guards.

    Parameters
    ----------
    model : PlantModel
        Continuous (``dt == 0``) model with inputs ``(speaker_force, control_voltage)`` in
        (N, V) and output ``(tip_displacement,)`` in m.
    sample_rate_hz : float
        Laser sample rate, Hz (default 200).
    internal_rate_hz : float
        Discretization rate, Hz (default 1000); must be an integer multiple of
        ``sample_rate_hz``.
    sensor_noise_m : float
        Standard deviation of the laser noise per sample, m (default 20e-6; 0 for none).
    voltage_limit_v : float
        Clamp of the applied voltage, V (default 200).
    watchdog_timeout_s : float
        Time without a valid voltage command after which 0 V is applied, s (default 0.1).
    seed : int
        Seed of the laser noise (non-negative).
    start_time_s : float
        Time of sample 0, s (the ``beam`` node uses ``dt`` in lockstep so that t=0 is avoided).
    speaker_force_limit_n : float
        Clamp of the speaker force, N (default the rig's, see :class:`acld_plant.stack.Rig`).
    actuation_delay_s : float
        Time from a sample's instant to the moment the voltage commanded for it acts, s
        (default 0: it acts from the sample instant). From 0 to one sample period, a whole
        number of internal steps; until then the previous voltage acts.

    Raises
    ------
    SimulatorError
        On a discrete or mis-shaped model or an out-of-range argument.
    """

    def __init__(
        self,
        model: PlantModel,
        sample_rate_hz: float = SAMPLE_RATE_HZ,
        internal_rate_hz: float = INTERNAL_RATE_HZ,
        sensor_noise_m: float = DEFAULT_SENSOR_NOISE_M,
        voltage_limit_v: float = VOLTAGE_LIMIT_V,
        watchdog_timeout_s: float = 0.1,
        seed: int = 0,
        start_time_s: float = 0.0,
        speaker_force_limit_n: float = DEFAULT_SPEAKER_FORCE_LIMIT_N,
        actuation_delay_s: float = 0.0,
    ) -> None:
        self.sample_rate_hz = check_positive("sample_rate_hz", sample_rate_hz)
        self.internal_rate_hz = check_positive("internal_rate_hz", internal_rate_hz)
        ratio = self.internal_rate_hz / self.sample_rate_hz
        substeps = round(ratio)
        if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
            raise SimulatorError(
                f"internal_rate_hz ({internal_rate_hz}) must be an integer multiple of "
                f"sample_rate_hz ({sample_rate_hz}), got ratio {ratio:.6g}"
            )
        self.substeps = int(substeps)
        self.sample_period_s = 1.0 / self.sample_rate_hz
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise SimulatorError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.start_time_s = float(start_time_s)
        if not math.isfinite(self.start_time_s):
            raise SimulatorError(f"start_time_s must be finite, got {start_time_s!r}")
        self._noise = GaussianSequence(self.seed, stream=SENSOR_NOISE_STREAM)
        self.sensor_noise_m = 0.0
        self.set_sensor_noise(sensor_noise_m)
        self.voltage_limit_v = 0.0
        self.set_voltage_limit(voltage_limit_v)
        self.set_watchdog_timeout(watchdog_timeout_s)
        self.speaker_force_limit_n = check_positive("speaker_force_limit_n", speaker_force_limit_n)
        self.delay_steps = delay_steps(actuation_delay_s, self.internal_rate_hz, self.substeps)
        self.actuation_delay_s = self.delay_steps / self.internal_rate_hz

        self._k = 0
        self._refused_voltage = 0
        self._refused_speaker = 0
        self._clamped_voltage = 0
        self._clamped_speaker = 0
        self._watchdog_trips = 0
        self._watchdog_active = False
        self._plant_changes = 0
        self._plant_changed_at = -1
        self._commanded_v = 0.0  # last valid (clamped) command
        self._last_command_k: int | None = None  # sample index of the last valid command
        self._u = np.zeros(2)  # [speaker_force N, voltage V] acting from t_k
        self._tail = np.zeros(2)  # the same acting at the end of the period (after changes)
        self._last_step = [0, 0]  # per input: internal step of its last change this period
        self._changes: list[tuple[int, int, float]] = []  # (input, step, change) at steps > 0
        self._last_applied_v = 0.0
        self._model: PlantModel | None = None
        self._install(model)
        self._x = np.zeros(model.n_states)
        self._x_next = np.empty_like(self._x)
        self._gu = np.empty_like(self._x)
        self._acc = np.zeros_like(self._x)  # sum of S_j[:, input] * change, steps j > 0
        self._begun = False  # Phi x of the current sample not computed yet
        self._noise_k = -1  # sample whose laser noise is in _noise_value
        self._noise_value = 0.0

    # ----------------------------------------------------------------- model and matrices
    def _install(self, model: PlantModel) -> None:
        if not isinstance(model, PlantModel):
            raise SimulatorError(f"model must be a PlantModel, got {type(model).__name__}")
        if not model.is_continuous:
            raise SimulatorError(f"model must be continuous (dt == 0), got dt = {model.dt} s")
        if tuple(model.inputs) != PLANT_INPUTS:
            raise SimulatorError(f"model inputs must be {PLANT_INPUTS}, got {tuple(model.inputs)}")
        if tuple(model.outputs) != PLANT_OUTPUTS:
            raise SimulatorError(f"model outputs must be {PLANT_OUTPUTS}, got {tuple(model.outputs)}")
        Ad, Bd, Phi, Gamma, S = period_matrices(model.A, model.B, self.internal_rate_hz, self.substeps)
        # S_j per input (one contiguous column each), for the changes within a period.
        n = self.substeps
        self._S = [[np.ascontiguousarray(S[j][:, c]) for j in range(n + 1)] for c in range(Bd.shape[1])]
        self._model = model
        self._Ad, self._Bd = Ad, Bd
        self._Phi = np.ascontiguousarray(Phi)
        self._Gamma = np.ascontiguousarray(Gamma)
        self._C = np.ascontiguousarray(model.C[0])
        self._D = np.ascontiguousarray(model.D[0])
        self._has_feedthrough = bool(np.any(self._D != 0))

    @property
    def model(self) -> PlantModel:
        """The continuous model being simulated."""
        return self._model

    @property
    def internal_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """ZOH ``(Ad, Bd)`` at the internal rate, shapes (n, n) and (n, 2)."""
        return self._Ad.copy(), self._Bd.copy()

    @property
    def sample_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi, Gamma)`` of one sample period, shapes (n, n) and (n, 2)."""
        return self._Phi.copy(), self._Gamma.copy()

    def set_plant(self, model: PlantModel) -> None:
        """Replace the model (e.g. at a new temperature) and carry the physical state over.

        The model is re-discretized. When both models have the same number of states (the
        beam model keeps one state ordering across temperatures) the whole state vector is
        carried over, so displacements and velocities are continuous. Otherwise both models
        must name their physical states in ``meta``
        (:func:`~acld_plant.sample_hold.physical_state_indices`), in the same number; those
        are carried over and the new internal states start at zero.
        Held inputs, counters and the sample clock are kept.

        Raises
        ------
        SimulatorError
            When the model is unusable or the state cannot be carried over; the simulator is
            then left unchanged.
        """
        old = self._model
        if isinstance(model, PlantModel) and model.n_states == old.n_states:
            new_x = self._x.copy()
        elif isinstance(model, PlantModel):
            old_idx, new_idx = physical_state_indices(old), physical_state_indices(model)
            if old_idx is None or new_idx is None or old_idx.size != new_idx.size:
                raise SimulatorError(
                    f"cannot carry the state from {old.n_states} to {model.n_states} states: both "
                    "models must list the same number of physical states in meta['physical_states']"
                )
            new_x = np.zeros(model.n_states)
            new_x[new_idx] = self._x[old_idx]
        else:
            raise SimulatorError(f"model must be a PlantModel, got {type(model).__name__}")
        saved = dict(self.__dict__)
        try:
            self._install(model)
        except SimulatorError:
            self.__dict__.update(saved)
            raise
        self._x = new_x
        self._x_next = np.empty_like(new_x)
        self._gu = np.empty_like(new_x)
        self._acc = np.zeros_like(new_x)
        for which, step, change in self._changes:  # this period's changes, new model's S
            self._acc += self._S[which][step] * change
        self._begun = False
        self._plant_changes += 1
        self._plant_changed_at = self._k

    # ----------------------------------------------------------------- settings
    def set_sensor_noise(self, sensor_noise_m: float) -> None:
        """Set the laser noise standard deviation, m (>= 0)."""
        self.sensor_noise_m = check_nonnegative("sensor_noise_m", sensor_noise_m)

    def set_voltage_limit(self, voltage_limit_v: float) -> None:
        """Set the voltage clamp, V (> 0); the held command is re-clamped (not counted).

        The re-clamped voltage acts from the last change of the current period on (from its
        start when it had none).
        """
        self.voltage_limit_v = check_positive("voltage_limit_v", voltage_limit_v)
        if hasattr(self, "_u"):
            limit = self.voltage_limit_v
            self._commanded_v = min(max(self._commanded_v, -limit), limit)
            held = float(self._tail[_VOLTAGE])
            clamped = min(max(held, -limit), limit)
            if clamped != held:
                self._change(_VOLTAGE, self._last_step[_VOLTAGE], clamped)

    def set_watchdog_timeout(self, watchdog_timeout_s: float) -> None:
        """Set the watchdog timeout, s (> 0); rounded up to whole samples."""
        self.watchdog_timeout_s = check_positive("watchdog_timeout_s", watchdog_timeout_s)
        self.watchdog_samples = max(1, math.ceil(self.watchdog_timeout_s * self.sample_rate_hz - 1e-9))

    # ----------------------------------------------------------------- inputs
    def command_voltage(self, voltage_v: float, act_step: int | None = None) -> bool:
        """Command the actuator voltage (V) for the current sample period.

        It acts from internal step ``act_step`` of the period (``t_k + act_step h``; default
        :attr:`delay_steps`, i.e. ``t_k + actuation_delay_s``) to the next change; before, the
        previous voltage acts. ``act_step`` is at least the step of the period's last change
        and at most :attr:`substeps` (from ``t_{k+1}`` on). Returns True when the command was
        accepted (possibly clamped), False when refused (not a finite number). See the module
        docstring for the guard rules.
        """
        try:
            value = float(voltage_v)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            self._refused_voltage += 1
            return False
        limit = self.voltage_limit_v
        if value > limit or value < -limit:
            self._clamped_voltage += 1
            value = limit if value > 0 else -limit
        self._commanded_v = value
        self._last_command_k = self._k
        self._watchdog_active = False
        self._change(_VOLTAGE, self.delay_steps if act_step is None else act_step, value)
        return True

    def apply_speaker_force(self, force_n: float, act_step: int = 0) -> bool:
        """Set the speaker force (N) from internal step ``act_step`` of the current period on
        (default 0: from ``t_k``, as :meth:`command_voltage`); False if refused."""
        try:
            value = float(force_n)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            self._refused_speaker += 1
            return False
        if abs(value) > self.speaker_force_limit_n:
            # A finite but absurd force (1e308 N) would overflow the state to inf and then NaN
            # for good; no speaker pushes harder than the limit.
            self._clamped_speaker += 1
            value = math.copysign(self.speaker_force_limit_n, value)
        self._change(_SPEAKER, act_step, value)
        return True

    def hold_zero_voltage(self) -> None:
        """Put the actuator at 0 V now and hold it there until the next accepted command
        (the voltage gate's hold while several sources publish); the watchdog is unaffected."""
        self._commanded_v = 0.0
        self._change(_VOLTAGE, self._last_step[_VOLTAGE], 0.0)

    def _watchdog(self) -> None:
        """Trip when no valid command came for the window: 0 V from this period's switch step."""
        if self._last_command_k is None or self._watchdog_active:
            return
        if self._k - self._last_command_k >= self.watchdog_samples:
            self._watchdog_active = True
            self._watchdog_trips += 1
            self._change(_VOLTAGE, self.delay_steps, 0.0)

    def _change(self, which: int, step: int, value: float) -> None:
        """Input ``which`` takes ``value`` from internal step ``step`` of the current period.

        Steps are kept in order per input (a step before the input's last change is taken as
        that change's step) and at most :attr:`substeps`. A change at step 0 sets the input
        for the whole period; a later one adds its share ``S_step (value - before)`` to the
        period's integration, exactly (the inputs are piecewise constant on the internal steps).
        """
        last = self._last_step[which]
        step = min(max(int(step), last), self.substeps)
        self._last_step[which] = step
        if step == 0:
            self._u[which] = value
        else:
            change = value - self._tail[which]
            if change != 0.0:
                self._acc += self._S[which][step] * change
                self._changes.append((which, step, change))
        self._tail[which] = value

    # ----------------------------------------------------------------- stepping
    @property
    def sample_index(self) -> int:
        """Index ``k`` of the current sample."""
        return self._k

    @property
    def time_s(self) -> float:
        """Time of the current sample, s."""
        return self.start_time_s + self._k * self.sample_period_s

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector at the current sample, shape (n,)."""
        return self._x.copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float).ravel()
        if value.shape != self._x.shape or not np.all(np.isfinite(value)):
            raise SimulatorError(f"state must be {self._x.shape[0]} finite numbers, got shape {value.shape}")
        self._x[:] = value
        self._begun = False

    @property
    def applied_voltage_v(self) -> float:
        """Voltage applied at the end of the last sample period (after guards and watchdog), V.

        With no actuation delay and no change within the period, the voltage over the whole
        period; with a delay, the voltage commanded for the period, from ``t_k + delay`` on.
        """
        return self._last_applied_v

    @property
    def speaker_force_n(self) -> float:
        """Speaker force acting at the end of the current period (so far), N."""
        return float(self._tail[_SPEAKER])

    def tip_displacement(self) -> float:
        """Noise-free tip displacement at the current sample, m."""
        value = float(self._C.dot(self._x))
        if self._has_feedthrough:
            value += float(self._D.dot(self._u))
        return value

    def tip_velocity(self) -> float:
        """Noise-free tip velocity ``C (A x + B u)`` at the current sample, m/s (D assumed 0)."""
        model = self._model
        return float(model.C[0] @ (model.A @ self._x + model.B @ self._u))

    def measure(self) -> float:
        """Laser reading of the current sample: tip displacement plus sensor noise, m."""
        value = self.tip_displacement()
        if self.sensor_noise_m > 0:
            if self._noise_k != self._k:
                self._noise_value = self._noise.at(self._k)
                self._noise_k = self._k
            value += self.sensor_noise_m * self._noise_value
        return value

    def begin_period(self) -> None:
        """Do now what the period from ``t_k`` needs before its inputs are known.

        The free response ``Phi x_k`` and the laser noise of sample ``k + 1`` are computed, so
        that :meth:`end_period` costs one small product (``Gamma u``) and :meth:`measure` a dot
        product. A node calls it right after publishing sample ``k``; :meth:`end_period` calls it
        itself when it was not called.
        """
        np.dot(self._Phi, self._x, out=self._x_next)
        self._begun = True
        if self.sensor_noise_m > 0:
            self._noise_value = self._noise.at(self._k + 1)
            self._noise_k = self._k + 1

    def end_period(self) -> float:
        """Integrate from ``t_k`` to ``t_{k+1}``; return the voltage acting at the end, V.

        The watchdog is evaluated first, so the returned voltage is what the plant saw. With
        the inputs held over the whole period the result is bit for bit ``Phi x_k + Gamma u_k``;
        inputs changed within the period (an actuation delay, a late voltage) add
        ``S_j (u_after - u_before)`` for a change at internal step ``j``: the exact ZOH over
        the internal steps.
        """
        self._watchdog()
        self._last_applied_v = float(self._tail[_VOLTAGE])
        if not self._begun:
            np.dot(self._Phi, self._x, out=self._x_next)
        np.dot(self._Gamma, self._u, out=self._gu)
        self._x_next += self._gu
        if self._changes:
            self._x_next += self._acc
            self._acc.fill(0.0)
            self._changes.clear()
        self._x, self._x_next = self._x_next, self._x
        self._u[:] = self._tail
        self._last_step[0] = self._last_step[1] = 0
        self._k += 1
        self._begun = False
        return self._last_applied_v

    def advance(self) -> float:
        """Integrate from ``t_k`` to ``t_{k+1}`` (:meth:`end_period`); return the voltage applied, V."""
        return self.end_period()

    def stats(self) -> SimulatorStats:
        """Snapshot of the counters, the voltage last applied and the held speaker force.

        The watchdog is judged only when a sample period is integrated (a command for the
        current sample may still come), so ``watchdog_active`` describes the last period.
        """
        return SimulatorStats(
            sample_index=self._k,
            time_s=self.time_s,
            refused_voltage=self._refused_voltage,
            refused_speaker=self._refused_speaker,
            clamped_voltage=self._clamped_voltage,
            clamped_speaker=self._clamped_speaker,
            watchdog_trips=self._watchdog_trips,
            watchdog_active=self._watchdog_active,
            applied_voltage_v=self._last_applied_v,
            speaker_force_n=float(self._tail[_SPEAKER]),
            plant_changes=self._plant_changes,
            plant_changed_at=self._plant_changed_at,
        )

    def run(self, speaker_force_n: np.ndarray, control_voltage_v: np.ndarray | None = None) -> np.ndarray:
        """Open-loop run: one voltage command and one speaker force per sample.

        Parameters
        ----------
        speaker_force_n : ndarray, shape (samples,)
            Force for each sample period, N.
        control_voltage_v : ndarray, shape (samples,), optional
            Commanded voltage for each sample period, V (guards apply); none commanded if omitted.

        Returns
        -------
        ndarray, shape (samples,)
            Laser readings ``y_k`` taken before each sample period's inputs act, m.
        """
        force = np.asarray(speaker_force_n, dtype=float).ravel()
        if control_voltage_v is not None:
            voltage = np.asarray(control_voltage_v, dtype=float).ravel()
            if voltage.shape != force.shape:
                raise SimulatorError(
                    f"control_voltage_v must have shape {force.shape} like speaker_force_n, "
                    f"got {voltage.shape}"
                )
        readings = np.empty(force.size)
        for k in range(force.size):
            readings[k] = self.measure()
            self.apply_speaker_force(force[k])
            if control_voltage_v is not None:
                self.command_voltage(voltage[k])
            self.advance()
        return readings
