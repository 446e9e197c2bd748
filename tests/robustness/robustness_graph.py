"""Helpers of the fault and bad-input tests: start nodes, watch topics and diagnostics, parameters.

Everything runs on loopback in the session's random ROS domain (tests/conftest.py). Receive
times are taken on the probe's monotonic clock, so that checks never depend on the stamps
that a test is deliberately corrupting.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from acld_core.linsys import PlantModel
from acld_plant.simulator import BeamSimulator
from acld_ros.topics import ns_to_stamp

TIP = "/acld/tip_displacement"
VOLTAGE = "/acld/control_voltage"
SPEAKER = "/acld/speaker"
APPLIED = "/acld/applied_voltage"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
DT_NS = 5_000_000
FS = 200.0
#: Modes of the synthetic two-mode beam: (Hz, damping ratio); the first is the paper's treated beam.
MODES = ((6.76, 0.022), (47.0, 0.05))

EXECUTABLES = {
    "beam": ("acld_plant", "beam", "acld_beam"),
    "speaker": ("acld_plant", "speaker", "acld_speaker"),
    "hinf": ("acld_controller", "hinf", "acld_controller"),
    "pd": ("acld_controller", "pd", "acld_controller"),
    "record": ("acld_identification", "record", "acld_recorder"),
    "play": ("acld_identification", "play", "acld_player"),
    "identifier": ("acld_identification", "identifier", "acld_identification"),
}


def start(launch, executable: str, name: str | None = None, **params):
    """``ros2 run PKG EXE --ros-args -p k:=v ...`` through the ``launch`` fixture."""
    package, exe, _ = EXECUTABLES[executable]
    args = ["ros2", "run", package, exe, "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return launch(args, name=name or executable)


def vector(stamp_ns: int, x: float = 0.0, z: float = 0.0) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.vector.x = float(x)
    msg.vector.z = float(z)
    return msg


#: The probe's own subscriptions keep up to 1,000 samples, so that a busy probe loses nothing.
PROBE_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


class Timed:
    """Messages of one topic with the probe's monotonic receive time: ``items`` of (t, msg)."""

    def __init__(self, ros, msg_type, topic: str, qos=PROBE_QOS):
        self.items: list[tuple[float, object]] = []
        ros.node.create_subscription(msg_type, topic, lambda m: self.items.append((time.monotonic(), m)), qos)

    def __len__(self) -> int:
        return len(self.items)

    def since(self, t: float) -> list:
        return [m for when, m in self.items if when >= t]


def statuses(diagnostics: list, node: str) -> list[tuple[int, str, dict[str, str]]]:
    """Every (level, message, values) that ``node`` published on /diagnostics, oldest first."""
    found = []
    for array in diagnostics:
        for status in array.status:
            if status.name == node:
                level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                found.append((level, status.message, {kv.key: kv.value for kv in status.values}))
    return found


def latest(diagnostics: list, node: str) -> tuple[int, str, dict[str, str]] | None:
    found = statuses(diagnostics, node)
    return found[-1] if found else None


def wait_status(ros, diagnostics: list, node: str, predicate: Callable[[tuple], bool], timeout_s: float):
    """Spin until the node's newest status satisfies ``predicate``; return that status (or None)."""

    def check():
        status = latest(diagnostics, node)
        return status if status is not None and predicate(status) else None

    return ros.spin_until(check, timeout_s)


def diagnostics_collector(ros) -> list:
    return ros.collect(DiagnosticArray, DIAGNOSTICS)


# --------------------------------------------------------------------------------------------
# Parameters over the parameter services

KINDS = {
    ParameterType.PARAMETER_BOOL: "bool_value",
    ParameterType.PARAMETER_INTEGER: "integer_value",
    ParameterType.PARAMETER_DOUBLE: "double_value",
    ParameterType.PARAMETER_STRING: "string_value",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte_array_value",
    ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
    ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
}


def to_value(kind: int, value) -> ParameterValue:
    message = ParameterValue(type=kind)
    if kind in KINDS:
        field = KINDS[kind]
        if kind == ParameterType.PARAMETER_BYTE_ARRAY:
            value = [bytes([b]) for b in value]
        setattr(message, field, value)
    return message


def from_value(message: ParameterValue) -> tuple[int, object]:
    kind = message.type
    if kind not in KINDS:
        return kind, None
    value = getattr(message, KINDS[kind])
    if kind == ParameterType.PARAMETER_BYTE_ARRAY:
        value = [b[0] if isinstance(b, bytes) else int(b) for b in value]
    elif kind >= ParameterType.PARAMETER_BYTE_ARRAY:
        value = list(value)
    return kind, value


def same_value(a: tuple[int, object], b: tuple[int, object]) -> bool:
    """Equal parameter values, NaN equal to NaN (a NaN that was accepted must read back NaN)."""
    if a[0] != b[0]:
        return False
    x, y = a[1], b[1]
    if isinstance(x, float) and isinstance(y, float):
        return (math.isnan(x) and math.isnan(y)) or x == y
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(same_value((a[0], p), (a[0], q)) for p, q in zip(x, y, strict=True))
    return x == y


@dataclass
class SetOutcome:
    successful: bool
    reason: str
    requested_at: float
    answered_at: float


class Params:
    """list / describe / get / set of one node's parameters through its services."""

    def __init__(self, ros, node: str, timeout_s: float = 15.0):
        self.ros = ros
        self.node = node
        self.timeout_s = timeout_s
        make = ros.node.create_client
        self._list = make(ListParameters, f"/{node}/list_parameters")
        self._describe = make(DescribeParameters, f"/{node}/describe_parameters")
        self._get = make(GetParameters, f"/{node}/get_parameters")
        self._set = make(SetParameters, f"/{node}/set_parameters")

    def names(self) -> list[str]:
        return sorted(self.ros.call(self._list, ListParameters.Request(), self.timeout_s).result.names)

    def describe(self, names: list[str]) -> dict[str, object]:
        response = self.ros.call(self._describe, DescribeParameters.Request(names=names), self.timeout_s)
        if len(response.descriptors) != len(names):  # a name it cannot describe: none returned
            return {}
        return dict(zip(names, response.descriptors, strict=True))

    def get(self, names: list[str]) -> dict[str, tuple[int, object]]:
        response = self.ros.call(self._get, GetParameters.Request(names=names), self.timeout_s)
        return {name: from_value(value) for name, value in zip(names, response.values, strict=True)}

    def set(self, name: str, kind: int, value) -> SetOutcome:
        request = SetParameters.Request(parameters=[Parameter(name=name, value=to_value(kind, value))])
        requested = time.monotonic()
        # Sent exactly once: the nodes count the sets they refuse.
        empty = SetParameters.Request(parameters=[])
        response = self.ros.call_once(self._set, request, empty, self.timeout_s)
        result = response.results[0]
        return SetOutcome(bool(result.successful), str(result.reason), requested, time.monotonic())


def choices(descriptor) -> list[str]:
    """Allowed strings listed by ``string_descriptor`` in ``additional_constraints``."""
    text = descriptor.additional_constraints or ""
    if not text.startswith("one of:"):
        return []
    return [c.strip() for c in text[len("one of:") :].split(",") if c.strip()]


class Limits:
    """A limit parameter over time: the values in force, with when each change was asked/answered.

    ``bound(t, margin)`` is the largest value that may have been in force within ``margin`` s
    of probe time ``t`` (a change counts from its request, the old value until its answer).
    """

    def __init__(self, initial: float):
        self.changes: list[tuple[float, float, float]] = [(-math.inf, -math.inf, float(initial))]

    def accepted(self, value: float, outcome: SetOutcome) -> None:
        self.changes.append((outcome.requested_at, outcome.answered_at, float(value)))

    def bound(self, t: float, margin: float, until_t: float | None = None) -> float:
        """The largest value in force at any probe time in ``[t, until_t]`` (default ``[t, t]``),
        widened by ``margin`` s on each side."""
        end = t if until_t is None else until_t
        allowed = []
        for index, (requested, _, value) in enumerate(self.changes):
            # in force from its request until the answer of the next change
            until = self.changes[index + 1][1] if index + 1 < len(self.changes) else math.inf
            if requested - margin <= end and t <= until + margin:
                allowed.append(value)
        return max(allowed)


# --------------------------------------------------------------------------------------------
# A simulated session of a two-mode beam (identifiable data)


def two_mode_plant() -> PlantModel:
    """Continuous modal model, inputs (N, V), output tip displacement (m): about 1 mm/N static."""
    blocks, b_rows, c_cols = [], [], []
    for frequency_hz, zeta in MODES:
        w = 2 * math.pi * frequency_hz
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]]))
        b_rows.append(np.array([[0.0, 0.0], [w**2 * 1e-3, w**2 * 2e-6]]))
        c_cols.append(np.array([[1.0, 0.0]]))
    n = 2 * len(MODES)
    A = np.zeros((n, n))
    for i, block in enumerate(blocks):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = block
    return PlantModel(A=A, B=np.vstack(b_rows), C=np.hstack(c_cols), D=np.zeros((1, 2)))


def simulated_signals(seconds: float, seed: int = 7) -> dict[str, np.ndarray]:
    """Per topic: values of each sample k = 1..N (N = seconds * FS), lockstep stamps k dt."""
    count = round(seconds * FS)
    rng = np.random.default_rng(seed)
    force = rng.normal(0.0, 0.05, count)
    voltage = rng.normal(0.0, 20.0, count)
    simulator = BeamSimulator(two_mode_plant(), sensor_noise_m=1e-7, seed=seed, start_time_s=1 / FS)
    tip = simulator.run(force, voltage)
    return {TIP: tip, VOLTAGE: voltage, SPEAKER: force}
