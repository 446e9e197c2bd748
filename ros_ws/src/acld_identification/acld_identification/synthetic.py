"""Seeded synthetic truth for identification: modal systems, their data, and bags that carry both.

A case is a continuous modal system (tip displacement per speaker force and control voltage),

    q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i = g_i . u,     y = sum_i q_i + noise,

sampled at ``dt`` with a zero-order hold (exact: discrete poles exp(s dt)), driven by white
inputs, with white output noise. Each mode's gain is set so that its own response has the RMS
``snr_i`` times the noise RMS (per-mode signal-to-noise ratio). The truth (frequencies, damping
ratios, SNRs, seed) travels with the data: in :class:`Case`, and in every bag written here as
the rosbag2 custom_data key ``acld_identification.truth`` (JSON), read back by :func:`read_truth`.

Bags are written in the rosbag2 layout with MCAP storage, either by the project's
:class:`acld_bag.writer.BagWriter` (``writer="acld"``) or by the ``rosbags`` library's
writer (``writer="rosbags"``), on the contract topics ``/acld/tip_displacement`` (.vector.z, m),
``/acld/speaker`` (.vector.z, N) and ``/acld/control_voltage`` (.vector.x, V).

A closed loop (``feedback_pd``) adds a PD law on the measured output to the voltage,
v(k) = r(k) - kp y_m(k) - kd (y_m(k) - y_m(k-1)) / dt, as the controller node does (the sign
of kp, kd is that of the first mode's voltage gain, so that kd > 0 damps it).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.signal import lfilter

from acld_bag import BagWriter, qos_profile, read_info
from acld_core.aligned_signals import encode_vector3_stamped
from acld_core.contract import (
    CONTROL_VOLTAGE,
    PLANT_INPUTS,
    SAMPLE_PERIOD_S,
    SIGNAL_TYPE,
    SIGNALS,
    TIP_DISPLACEMENT,
)
from acld_core.sampling import zoh_matrices
from acld_identification.errors import IdentificationError

TRUTH_KEY = "acld_identification.truth"


@dataclass(frozen=True)
class TruthMode:
    """One true mode: frequency (Hz), damping ratio, and per-mode SNR (mode RMS / noise RMS)."""

    frequency_hz: float
    damping_ratio: float
    snr: float


@dataclass(frozen=True)
class Case:
    """A synthetic identification case (everything needed to regenerate its data).

    Attributes
    ----------
    name : str
    seed : int
    modes : tuple of TruthMode
    seconds : float
        Record length (s).
    dt : float
        Sample period (s).
    inputs : tuple of str
        ``speaker_force`` and optionally ``control_voltage``.
    noise_rms : float
        Output noise RMS (m).
    input_rms : tuple of float
        RMS of each white input (N, V).
    feedback_pd : tuple of float, optional
        (kp in V/m, kd in V s/m) of a PD law closing the loop on the voltage; () = open loop.
    """

    name: str
    seed: int
    modes: tuple[TruthMode, ...]
    seconds: float = 60.0
    dt: float = SAMPLE_PERIOD_S
    inputs: tuple[str, ...] = PLANT_INPUTS
    noise_rms: float = 1e-6
    input_rms: tuple[float, ...] = (0.1, 50.0)
    feedback_pd: tuple[float, ...] = field(default_factory=tuple)

    @property
    def samples(self) -> int:
        return round(self.seconds / self.dt)

    def truth(self) -> dict:
        """JSON-ready description of the case (the truth that travels with its bags)."""
        return asdict(self)


def case_from_truth(document: dict) -> Case:
    """The :class:`Case` of a :meth:`Case.truth` document."""
    fields = dict(document)
    fields["modes"] = tuple(TruthMode(**mode) for mode in fields["modes"])
    for key in ("inputs", "input_rms", "feedback_pd"):
        fields[key] = tuple(fields.get(key) or ())
    return Case(**fields)


def random_case(
    seed: int,
    n_modes: int | None = None,
    seconds: float | None = None,
    inputs: int | None = None,
    close_pair: bool | None = None,
    snr_range: tuple[float, float] = (0.5, 20.0),
    dt: float = SAMPLE_PERIOD_S,
) -> Case:
    """A case drawn from the issue's class of systems (seeded).

    1 to 6 modes between 1 Hz and 0.45 / dt, damping 0.3 % to 10 % (log-uniform), optionally a
    close pair (3-8 % apart in frequency), per-mode SNR log-uniform in ``snr_range``, 20 s to
    10 min of data (log-uniform), one or two inputs.
    """
    rng = np.random.default_rng(seed)
    n_modes = int(rng.integers(1, 7)) if n_modes is None else int(n_modes)
    if not 1 <= n_modes <= 12:
        raise IdentificationError(f"n_modes must be in 1..12, got {n_modes}")
    top = 0.45 / dt
    close_pair = bool(rng.random() < 0.4) if close_pair is None else close_pair
    close_pair = close_pair and n_modes >= 2
    while True:
        frequencies = np.sort(np.exp(rng.uniform(np.log(1.0), np.log(top / 1.09), n_modes)))
        if close_pair:
            k = int(rng.integers(0, n_modes - 1))
            frequencies[k + 1] = frequencies[k] * (1 + rng.uniform(0.03, 0.08))
            frequencies = np.sort(frequencies)
        ratios = frequencies[1:] / frequencies[:-1] - 1
        # Modes other than the designed pair at least 15 % apart (a case has one close pair).
        if np.sum(ratios < 0.15) <= (1 if close_pair else 0) and np.all(ratios > 0.025):
            break
    damping = np.exp(rng.uniform(np.log(0.003), np.log(0.10), n_modes))
    snr = np.exp(rng.uniform(np.log(snr_range[0]), np.log(snr_range[1]), n_modes))
    seconds = float(np.exp(rng.uniform(np.log(20.0), np.log(600.0)))) if seconds is None else seconds
    inputs = int(rng.integers(1, 3)) if inputs is None else int(inputs)
    names = PLANT_INPUTS[:inputs]
    modes = tuple(
        TruthMode(float(f), float(z), float(r)) for f, z, r in zip(frequencies, damping, snr, strict=True)
    )
    return Case(
        name=f"case-{seed}",
        seed=int(seed),
        modes=modes,
        seconds=round(seconds, 3),
        dt=dt,
        inputs=names,
        input_rms=(0.1, 50.0)[:inputs],
    )


def _mode_blocks(mode: TruthMode, dt: float):
    """Discrete (ZOH) state space of q'' + 2 zeta w q' + w^2 q = f, output q."""
    w = 2 * math.pi * mode.frequency_hz
    A = np.array([[0.0, 1.0], [-w * w, -2 * mode.damping_ratio * w]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    Ad, Bd = zoh_matrices(A, B, dt)
    return Ad, Bd, C


def modal_system(case: Case) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The case's discrete system (A, B, C, D) and its modal gains, shape (modes, inputs).

    Gains give each mode's response to the case's inputs the RMS ``snr x noise_rms``.
    """
    rng = np.random.default_rng([case.seed, 1])
    m = len(case.inputs)
    blocks = []
    gains = np.empty((len(case.modes), m))
    for index, mode in enumerate(case.modes):
        Ad, Bd, Cd = _mode_blocks(mode, case.dt)
        # Stationary variance of the unit-gain mode driven by unit white noise (Lyapunov).
        P = solve_discrete_lyapunov(Ad, Bd @ Bd.T)
        unit_var = float((Cd @ P @ Cd.T)[0, 0])
        direction = rng.normal(size=m)
        direction /= np.linalg.norm(direction * np.asarray(case.input_rms))
        gains[index] = direction * mode.snr * case.noise_rms / math.sqrt(unit_var)
        blocks.append((Ad, Bd, Cd))
    n = 2 * len(blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((1, n))
    for index, (Ad, Bd, Cd) in enumerate(blocks):
        sl = slice(2 * index, 2 * index + 2)
        A[sl, sl] = Ad
        B[sl] = Bd @ gains[index : index + 1]
        C[:, sl] = Cd
    return A, B, C, np.zeros((1, m)), gains


def simulate_case(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (inputs, samples) and measured output (1, samples) of a case (seeded)."""
    rng = np.random.default_rng([case.seed, 2])
    N = case.samples
    m = len(case.inputs)
    A, B, C, D, _ = modal_system(case)
    u = rng.normal(size=(m, N)) * np.asarray(case.input_rms)[:, None]
    noise = case.noise_rms * rng.normal(size=(1, N))
    slowest = min(2 * math.pi * mode.damping_ratio * mode.frequency_hz for mode in case.modes)
    warm = int(min(20 * N, 5.0 / slowest / case.dt))  # five of the slowest decay times
    warm_u = rng.normal(size=(m, warm)) * np.asarray(case.input_rms)[:, None]
    if not case.feedback_pd:
        # A warm-up of the same excitation first: the record starts in the stationary state.
        y = _forced(A, B, C, np.hstack([warm_u, u]))[:, warm:]
        return u, y + noise
    kp, kd = case.feedback_pd
    if CONTROL_VOLTAGE.name not in case.inputs:
        raise IdentificationError(f"a closed-loop case needs the {CONTROL_VOLTAGE.name} input")
    gains = modal_system(case)[4]
    sign = 1.0 if gains[0, 1] >= 0 else -1.0  # velocity feedback that damps the first mode
    kp, kd = sign * kp, sign * kd
    x = np.zeros(A.shape[0])
    y = np.empty((1, N))
    previous = 0.0
    for k in range(N):
        measured = float(C[0] @ x) + noise[0, k]
        u[1, k] = u[1, k] - kp * measured - kd * (measured - previous) / case.dt
        previous = measured
        y[0, k] = measured
        x = A @ x + B @ u[:, k]
    return u, y


def _forced(A: np.ndarray, B: np.ndarray, C: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Zero-state response (outputs, samples), mode by mode through lfilter."""
    lam, V = np.linalg.eig(A)
    drive = (np.linalg.inv(V) @ B) @ u
    z = np.empty_like(drive)
    for i, eigenvalue in enumerate(lam):
        z[i] = lfilter([0.0, 1.0], [1.0, -eigenvalue], drive[i])
    return np.real((C @ V) @ z)


def write_bag(
    path: str | os.PathLike, case: Case, u: np.ndarray, y: np.ndarray, writer: str = "acld"
) -> Path:
    """Write a case's data as a bag (rosbag2 layout, MCAP) with the truth in custom_data.

    Parameters
    ----------
    path : path
        Bag directory to create (must not exist).
    case : Case
    u : ndarray, shape (len(case.inputs), samples)
        Inputs (N, V).
    y : ndarray, shape (1, samples)
        Tip displacement (m).
    writer : {"acld", "rosbags"}
        The project's writer or the rosbags library's.

    Returns
    -------
    Path of the bag directory.
    """
    path = Path(path)
    N = y.shape[1]
    if u.shape != (len(case.inputs), N):
        raise IdentificationError(f"u must have shape ({len(case.inputs)}, {N}), got {u.shape}")
    period_ns = round(case.dt * 1e9)
    stamps = (np.arange(1, N + 1, dtype=np.int64) * period_ns + 1_000_000_000).tolist()
    channels = [(TIP_DISPLACEMENT.name, y[0])] + [(name, u[i]) for i, name in enumerate(case.inputs)]
    truth = json.dumps(case.truth())
    if writer == "acld":
        with BagWriter(path, custom_data={TRUTH_KEY: truth}) as out:
            for name, _ in channels:
                out.add_topic(SIGNALS[name].topic, SIGNAL_TYPE, [qos_profile(depth=10)])
            for k, stamp in enumerate(stamps):
                for name, values in channels:
                    vec = [0.0, 0.0, 0.0]
                    vec[SIGNALS[name].axis_index] = float(values[k])
                    out.write(SIGNALS[name].topic, encode_vector3_stamped(stamp, *vec), stamp, stamp)
        return path
    if writer == "rosbags":
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as out:
            out.set_custom_data(TRUTH_KEY, truth)
            connections = {
                name: out.add_connection(SIGNALS[name].topic, SIGNAL_TYPE, typestore=store)
                for name, _ in channels
            }
            for k, stamp in enumerate(stamps):
                for name, values in channels:
                    vec = [0.0, 0.0, 0.0]
                    vec[SIGNALS[name].axis_index] = float(values[k])
                    out.write(connections[name], stamp, encode_vector3_stamped(stamp, *vec))
        return path
    raise IdentificationError(f"writer must be 'acld' or 'rosbags', got {writer!r}")


def read_truth(path: str | os.PathLike) -> Case | None:
    """The case a bag written by :func:`write_bag` carries, or None for other bags."""
    text = read_info(path).custom_data.get(TRUTH_KEY)
    return case_from_truth(json.loads(text)) if text else None
