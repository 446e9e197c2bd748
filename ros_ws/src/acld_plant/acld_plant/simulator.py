"""Discrete-time simulator of a continuous beam model: zero-order hold, laser noise, input guards.

The simulator is the numerical heart of the ``beam`` node and has no ROS in it. It wraps ANY
continuous :class:`~acld_plant.statespace.PlantModel` with inputs
``(speaker_force [N], control_voltage [V])`` and one output ``tip_displacement [m]``.

Time is counted in samples. Sample ``k`` is taken at ``t_k = start_time_s + k * dt`` with
``dt = 1 / sample_rate_hz``. One call of :meth:`BeamSimulator.advance` integrates the plant from
``t_k`` to ``t_{k+1}`` with both inputs held (zero-order hold), exactly: the model is discretized
at the internal rate (``h = 1 / internal_rate_hz``, ``dt = n h`` with an integer ``n``) with the
exact ZOH map ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] h)``, and the ``n`` internal steps of
one sample period are composed once into ``x_{k+1} = Phi x_k + Gamma u_k``
(``Phi = Ad^n``, ``Gamma = sum_i Ad^i Bd``). With inputs held over the whole sample period that is
identical to stepping the internal rate ``n`` times, at the cost of one matrix-vector product
per sample.

The laser (the paper's sensor: 20 um accuracy over 0 to 1000 Hz) is modelled as the noise-free
tip displacement plus white Gaussian noise of standard deviation ``sensor_noise_m`` per sample.
Its 1000 Hz bandwidth lies far above the 100 Hz Nyquist frequency of the 200 Hz sampling, so
the sensor's own dynamics are neglected and its noise, aliased into the sampled band, is white.
The noise of sample ``k`` is a pure function of ``(seed, k)``: runs are reproducible and do not
depend on how often a sample is read.

Input guards (the voltage is what a controller commands; the plant never sees a bad value):

* a NaN or infinite voltage is refused and counted; the previously applied good value stays
  held (0 V if there was none), and the refused command does not feed the watchdog;
* a finite voltage beyond ``+-voltage_limit_v`` is clamped to the limit and counted; it is a
  valid command;
* watchdog: when no valid command has arrived for ``watchdog_timeout_s`` (counted in sample
  time: ``ceil(watchdog_timeout_s * sample_rate_hz)`` samples), the actuator is put at 0 V until
  a valid command arrives again; each transition into that state is one trip. Before the first
  command the actuator is at 0 V and the watchdog is not armed.
* a NaN or infinite speaker force is refused and counted; the previous force stays held.

Which voltage commands reach :meth:`BeamSimulator.command_voltage` at all is decided by a
:class:`VoltageGate`: only answers to the beam's own recent samples, from one source.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Final

import numpy as np

from acld_core import linsys
from acld_core.contract import (
    INTERNAL_RATE_HZ,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    SAMPLE_RATE_HZ,
    VOLTAGE_LIMIT_V,
)
from acld_core.linsys import PlantModel
from acld_plant.errors import SimulatorError
from acld_plant.signals import GaussianSequence
from acld_plant.stack import DEFAULT_SPEAKER_FORCE_LIMIT_N

#: Default standard deviation of the laser's noise, m: the paper's sensor accuracy (20 um).
DEFAULT_SENSOR_NOISE_M = 20e-6
#: Noise stream tag of the laser, so that the sensor noise differs from a speaker signal
#: seeded with the same number.
SENSOR_NOISE_STREAM = 1

_SPEAKER, _VOLTAGE = 0, 1

#: Parameter ``voltage_source_policy`` of the beam: what it does with more than one publisher
#: on the voltage topic (see :class:`VoltageGate`).
VOLTAGE_SOURCE_POLICIES: Final = ("any", "first", "refuse-multiple")
#: Verdicts of :meth:`VoltageGate.judge`.
ACCEPTED: Final = "accepted"
FORGED: Final = "forged"
EXPIRED: Final = "expired"
DUPLICATE: Final = "duplicate"
MULTIPLE_SOURCES: Final = "multiple_sources"


@dataclass(frozen=True)
class GateStats:
    """Counters of a :class:`VoltageGate`.

    Attributes
    ----------
    accepted : int
        Voltages passed on to the actuator.
    forged : int
        Stamps that were never a sample of this beam: off its sample grid, ahead of its newest
        sample, before its first one, or a sample it never published.
    expired : int
        Stamps of its samples older than the window, or older than the voltage last accepted.
    duplicate : int
        Second answers to the sample last accepted (refused unless the policy is ``any``).
    multiple_sources : int
        Voltages refused because more than one publisher was on the topic
        (policy ``refuse-multiple``).
    publishers : int
        Publishers on the voltage topic at the last count.
    """

    accepted: int
    forged: int
    expired: int
    duplicate: int
    multiple_sources: int
    publishers: int

    @property
    def refused_stamps(self) -> int:
        """Voltages refused for their stamp (forged, expired or duplicate)."""
        return self.forged + self.expired + self.duplicate


class VoltageGate:
    """Which voltage commands the beam applies: answers to its own recent samples, one source.

    The contract stamps a voltage with the laser sample it answers, so a voltage is applied
    only if its stamp is one of the samples the beam published within the last
    ``window_samples`` sample periods (lockstep: 1, the step being awaited; realtime: the
    watchdog window). Every other voltage is refused and counted by kind (see
    :class:`GateStats`). With policy ``first`` or ``refuse-multiple`` only the first answer to
    a sample is applied; with ``any`` a later answer to the same sample replaces it. With
    ``refuse-multiple``, while more than one publisher is on the voltage topic
    (:meth:`set_publishers`), every voltage is refused and :attr:`holding` is True: the beam
    then holds its actuator at 0 V until one publisher remains.

    Parameters
    ----------
    sample_period_ns : int
        The beam's sample period, ns (positive).
    origin_ns : int
        Stamp of sample 0, ns: every sample's stamp is ``origin_ns + k * sample_period_ns``.
    window_samples : int
        Number of newest sample periods whose samples may be answered (>= 1).
    policy : str
        One of :data:`VOLTAGE_SOURCE_POLICIES`.
    """

    def __init__(
        self, sample_period_ns: int, origin_ns: int, window_samples: int, policy: str = "refuse-multiple"
    ) -> None:
        if (
            isinstance(sample_period_ns, bool)
            or not isinstance(sample_period_ns, int)
            or sample_period_ns <= 0
        ):
            raise SimulatorError(f"sample_period_ns must be a positive integer, got {sample_period_ns!r}")
        if policy not in VOLTAGE_SOURCE_POLICIES:
            raise SimulatorError(f"policy must be one of {VOLTAGE_SOURCE_POLICIES}, got {policy!r}")
        self.sample_period_ns = sample_period_ns
        self.origin_ns = int(origin_ns)
        self.policy = policy
        self.window_samples = 1
        self.set_window(window_samples)
        self._recent: deque[int] = deque()
        self._recent_set: set[int] = set()
        self._first_ns: int | None = None
        self._last_accepted_ns: int | None = None
        self._publishers = 0
        self._counts = dict.fromkeys((ACCEPTED, FORGED, EXPIRED, DUPLICATE, MULTIPLE_SOURCES), 0)

    def set_window(self, window_samples: int) -> None:
        """Set how many newest sample periods may be answered (>= 1)."""
        if isinstance(window_samples, bool) or not isinstance(window_samples, int) or window_samples < 1:
            raise SimulatorError(f"window_samples must be an integer >= 1, got {window_samples!r}")
        self.window_samples = window_samples

    def published(self, stamp_ns: int) -> None:
        """Record a sample the beam has just published (stamps strictly increasing)."""
        stamp_ns = int(stamp_ns)
        if self._recent and stamp_ns <= self._recent[-1]:
            raise SimulatorError(f"sample stamps must increase: {stamp_ns} after {self._recent[-1]} ns")
        if self._first_ns is None:
            self._first_ns = stamp_ns
        self._recent.append(stamp_ns)
        self._recent_set.add(stamp_ns)
        oldest_allowed = stamp_ns - (self.window_samples - 1) * self.sample_period_ns
        while self._recent[0] < oldest_allowed:
            self._recent_set.discard(self._recent.popleft())

    def set_publishers(self, count: int) -> None:
        """Record how many publishers the voltage topic has now."""
        self._publishers = max(0, int(count))

    @property
    def holding(self) -> bool:
        """True while policy ``refuse-multiple`` refuses every voltage (more than one source)."""
        return self.policy == "refuse-multiple" and self._publishers > 1

    @property
    def multiple_sources(self) -> bool:
        """True while more than one publisher is on the voltage topic."""
        return self._publishers > 1

    def judge(self, stamp_ns: int) -> str:
        """The verdict on a voltage stamped ``stamp_ns``: :data:`ACCEPTED` or why not.

        Stamps are judged first, so a verdict of :data:`MULTIPLE_SOURCES` means the stamp was
        a valid answer (a lockstep beam counts the step as answered) that the policy refused.
        """
        stamp_ns = int(stamp_ns)
        verdict = self._judge_stamp(stamp_ns)
        if verdict == ACCEPTED and self.holding:
            verdict = MULTIPLE_SOURCES
        elif verdict == ACCEPTED:
            self._last_accepted_ns = stamp_ns
        self._counts[verdict] += 1
        return verdict

    def _judge_stamp(self, stamp_ns: int) -> str:
        if stamp_ns in self._recent_set:
            last = self._last_accepted_ns
            if last is not None and stamp_ns < last:
                return EXPIRED
            if last is not None and stamp_ns == last and self.policy != "any":
                return DUPLICATE
            return ACCEPTED
        on_grid = (stamp_ns - self.origin_ns) % self.sample_period_ns == 0
        if (
            on_grid
            and self._recent
            and self._first_ns is not None
            and self._first_ns <= stamp_ns < self._recent[0]
        ):
            return EXPIRED
        return FORGED

    def stats(self) -> GateStats:
        """Snapshot of the counters."""
        c = self._counts
        return GateStats(
            accepted=c[ACCEPTED],
            forged=c[FORGED],
            expired=c[EXPIRED],
            duplicate=c[DUPLICATE],
            multiple_sources=c[MULTIPLE_SOURCES],
            publishers=self._publishers,
        )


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


def physical_state_indices(model: PlantModel) -> np.ndarray | None:
    """Indices of the model's physical states (displacements and velocities), from ``meta``.

    ``meta["state_slices"]`` (the beam model's ``displacement`` and ``velocity`` ranges,
    ``[start, stop]`` each), ``meta["physical_states"]`` (a list of state indices) or
    ``meta["n_physical_states"]`` (the first n states) is honoured; None when the model does
    not say.
    """
    meta = model.meta or {}
    slices = meta.get("state_slices")
    if isinstance(slices, dict) and "displacement" in slices and "velocity" in slices:
        indices = np.concatenate([np.arange(*slices["displacement"]), np.arange(*slices["velocity"])])
    elif "physical_states" in meta:
        indices = np.asarray(meta["physical_states"], dtype=int).ravel()
    elif "n_physical_states" in meta:
        indices = np.arange(int(meta["n_physical_states"]))
    else:
        return None
    if indices.size and (indices.min() < 0 or indices.max() >= model.n_states):
        raise SimulatorError(
            f"meta physical state indices must lie in [0, {model.n_states}), got {indices.tolist()}"
        )
    return indices


def _check_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise SimulatorError(f"{name} must be a number, got {value!r}") from err
    if not (math.isfinite(value) and value > 0):
        raise SimulatorError(f"{name} must be positive and finite, got {value!r}")
    return value


def delay_steps(actuation_delay_s: float, internal_rate_hz: float, substeps: int) -> int:
    """The actuation delay in internal steps; SimulatorError unless a whole number in 0..substeps.

    Parameters
    ----------
    actuation_delay_s : float
        Delay, s: from 0 to one sample period (``substeps / internal_rate_hz``), a multiple of
        the internal step ``1 / internal_rate_hz`` (to 1e-9 of a step).
    internal_rate_hz : float
        Internal rate, Hz.
    substeps : int
        Internal steps per sample period.
    """
    delay = _check_nonnegative("actuation_delay_s", actuation_delay_s)
    steps = delay * internal_rate_hz
    whole = round(steps)
    if abs(steps - whole) > 1e-9 * max(1.0, steps):
        raise SimulatorError(
            f"actuation_delay_s ({delay:g} s) must be a multiple of the internal step "
            f"({1.0 / internal_rate_hz:g} s, 1 / internal_rate_hz)"
        )
    if whole > substeps:
        raise SimulatorError(
            f"actuation_delay_s ({delay:g} s) must be at most one sample period "
            f"({substeps / internal_rate_hz:g} s)"
        )
    return int(whole)


def _check_nonnegative(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise SimulatorError(f"{name} must be a number, got {value!r}") from err
    if not (math.isfinite(value) and value >= 0):
        raise SimulatorError(f"{name} must be non-negative and finite, got {value!r}")
    return value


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
        self.sample_rate_hz = _check_positive("sample_rate_hz", sample_rate_hz)
        self.internal_rate_hz = _check_positive("internal_rate_hz", internal_rate_hz)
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
        self.speaker_force_limit_n = _check_positive("speaker_force_limit_n", speaker_force_limit_n)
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
        Ad, Bd = linsys.zoh_matrices(model.A, model.B, 1.0 / self.internal_rate_hz)
        Phi = np.linalg.matrix_power(Ad, self.substeps)
        Gamma = np.zeros_like(Bd)
        power = np.eye(Ad.shape[0])
        for _ in range(self.substeps):
            Gamma += power @ Bd
            power = Ad @ power
        # S_j: the state at t_{k+1} per unit of input held from internal step j to the end,
        # sum_{i < n - j} Ad^i Bd (S_0 = Gamma, S_n = 0); one column per input, contiguous.
        n = self.substeps
        S = np.zeros((n + 1, *Bd.shape))
        power = np.eye(Ad.shape[0])
        for i in range(n):
            S[n - 1 - i] = S[n - i] + power @ Bd
            power = Ad @ power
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
        must name their physical states in ``meta`` (see :func:`physical_state_indices`), in
        the same number; those are carried over and the new internal states start at zero.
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
        self.sensor_noise_m = _check_nonnegative("sensor_noise_m", sensor_noise_m)

    def set_voltage_limit(self, voltage_limit_v: float) -> None:
        """Set the voltage clamp, V (> 0); the held command is re-clamped (not counted).

        The re-clamped voltage acts from the last change of the current period on (from its
        start when it had none).
        """
        self.voltage_limit_v = _check_positive("voltage_limit_v", voltage_limit_v)
        if hasattr(self, "_u"):
            limit = self.voltage_limit_v
            self._commanded_v = min(max(self._commanded_v, -limit), limit)
            held = float(self._tail[_VOLTAGE])
            clamped = min(max(held, -limit), limit)
            if clamped != held:
                self._change(_VOLTAGE, self._last_step[_VOLTAGE], clamped)

    def set_watchdog_timeout(self, watchdog_timeout_s: float) -> None:
        """Set the watchdog timeout, s (> 0); rounded up to whole samples."""
        self.watchdog_timeout_s = _check_positive("watchdog_timeout_s", watchdog_timeout_s)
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
