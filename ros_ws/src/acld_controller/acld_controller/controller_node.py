"""Node ``acld_controller``: H-infinity or PD control of the beam at 200 Hz, swappable live.

``ros2 run acld_controller hinf`` and ``ros2 run acld_controller pd`` start the node with that
law. At start-up both laws are designed from the built-in beam model (``treatment``,
``stack``, ``design_temperature_c``; designs are cached on disk, see
:func:`acld_controller.design.cached_design`) or one of them is loaded from
``controller_file``, so a swap never waits for a design.

Sample-driven: each ``/acld/tip_displacement`` sample y_k produces u_k on
``/acld/control_voltage``, stamped with y_k's stamp. Missing and out-of-order samples are
detected from the stamps (see :mod:`acld_controller.law`).

Parameters are validated in the on-set callback (nothing changes when one is refused, and the
reason says why) and acted on in the post-set callback, between two samples. A
``controller_file`` is read and checked in a child process (forked, so it shares nothing with
the sample path, not even the interpreter lock) that is killed after
:data:`CONTROLLER_FILE_TIME_LIMIT_S`; meanwhile the node keeps answering samples, and a file
that is not a regular file, too large, not plain YAML, of an absurd order or too slow to
check is refused with the reason, leaving the running laws as they were.
"""

from __future__ import annotations

import math
import os
import pickle
import select
import signal
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from acld_controller.controller_file import ControllerFile, read_controller
from acld_controller.design import built_in_plant, cached_design
from acld_controller.errors import AcldControllerError
from acld_controller.law import Controller, InputImpulse
from acld_controller.loop import close_loop
from acld_controller.pd import PdOptions, pd_wplane
from acld_core.contract import CONTROLLERS, SAMPLE_PERIOD_S, TIP_TOPIC, TREATMENTS, VOLTAGE_TOPIC
from acld_core.linsys import tustin, zoh
from acld_plant.ros_common import (
    SIGNAL_QOS,
    DiagnosticsPublisher,
    SubscriptionWaiter,
    accept,
    finite_in_range,
    float_descriptor,
    guard_parameter_sets,
    refuse,
    run_node,
    signal_publisher_qos,
    stamp_to_ns,
    string_descriptor,
)

#: Bounds of the live gains (V/m and V s/m) and of the voltage limit (V).
GAIN_LIMIT = 1e7
VOLTAGE_LIMIT_MAX_V = 1000.0
#: Largest plausible laser reading, m: the beam is 0.3 m long; a larger value is refused
#: (counted in rejected_samples) instead of driving the laws' states towards overflow.
TIP_READING_LIMIT_M = 1.0
#: Largest test impulse on the controller's input, m (ten times the laser's useful range).
IMPULSE_LIMIT_M = 0.01
#: Ranges of the test-impulse parameters (descriptor and validation): m, and s (-1: none).
IMPULSE_RANGES = {"input_impulse_m": (-IMPULSE_LIMIT_M, IMPULSE_LIMIT_M), "input_impulse_at_s": (-1.0, 1e6)}
#: Wall time without a tip sample after which /diagnostics reports the input as stale, s.
STALE_INPUT_S = 1.0
#: Longest wall time a controller_file set may take to be read and checked, s; a slower one
#: is refused (the built-in designs' files take milliseconds).
CONTROLLER_FILE_TIME_LIMIT_S = 5.0


class ControllerNode(Node):
    """The controller node; ``initial_law`` is the default of parameter ``controller``."""

    def __init__(self, initial_law: str = "hinf"):
        super().__init__("acld_controller")
        self.dt = SAMPLE_PERIOD_S
        self.declare_parameter(
            "controller",
            initial_law,
            string_descriptor("active control law; the live swap (bumpless)", CONTROLLERS),
        )
        self.declare_parameter(
            "controller_file",
            "",
            string_descriptor(
                "controller file (acld-controller/1) replacing the built-in design of its law; "
                "empty restores the built-in designs"
            ),
        )
        self.declare_parameter(
            "treatment",
            "acld",
            string_descriptor("beam treatment of the design model", TREATMENTS, read_only=True),
        )
        self.declare_parameter(
            "stack",
            "paper",
            string_descriptor("layer stack of the design model: paper, stiff or a file", read_only=True),
        )
        self.declare_parameter(
            "design_temperature_c",
            20.0,
            float_descriptor("core temperature of the design model, C", -20.0, 100.0, read_only=True),
        )
        self.declare_parameter(
            "voltage_limit_v",
            200.0,
            float_descriptor(
                "saturation of the commanded voltage, V (anti-windup)", 0.001, VOLTAGE_LIMIT_MAX_V
            ),
        )
        self.declare_parameter(
            "input_impulse_m",
            0.0,
            float_descriptor(
                "test impulse added once to the controller's input (laser reading), m; 0: none "
                "(the paper's Figure 18 impulse into the controller)",
                *IMPULSE_RANGES["input_impulse_m"],
            ),
        )
        self.declare_parameter(
            "input_impulse_at_s",
            -1.0,
            float_descriptor(
                "session time of the test impulse, s: it is added to the first sample at or after "
                "it (session time: since the first sample answered, plus one period; sim time in "
                "lockstep); negative: none; setting it or input_impulse_m re-arms it",
                *IMPULSE_RANGES["input_impulse_at_s"],
            ),
        )
        self.impulse = InputImpulse()
        self.impulse.arm(
            float(self.get_parameter("input_impulse_m").value),
            float(self.get_parameter("input_impulse_at_s").value),
        )
        self._first_stamp_ns: int | None = None
        law = self.get_parameter("controller").value
        if law not in CONTROLLERS:
            raise ValueError(f"parameter controller must be one of {list(CONTROLLERS)}, got {law!r}")
        treatment = self.get_parameter("treatment").value
        stack = self.get_parameter("stack").value
        temperature = float(self.get_parameter("design_temperature_c").value)

        start = time.perf_counter()
        try:
            self.plant = built_in_plant(treatment, temperature, stack)
            self.sampled_plant = zoh(self.plant, self.dt)
            hinf, hinf_cached = cached_design(self.plant, "hinf", None, self.dt)
            pd, pd_cached = cached_design(self.plant, "pd", None, self.dt)
        except (AcldControllerError, ValueError) as err:
            raise ValueError(
                f"cannot design the controllers for {treatment}/{stack} at {temperature} C: {err}"
            ) from err
        self.builtin = {"hinf": hinf, "pd": pd}
        self.sources = {
            "hinf": "cache" if hinf_cached else "designed",
            "pd": "cache" if pd_cached else "designed",
        }
        self.startup_s = time.perf_counter() - start
        pd_design = pd.meta.get("design", {})
        self.tau = float(pd_design.get("tau_s", 1.0 / (PdOptions().filter_ratio * 2 * math.pi * 7.0)))
        self.pd_prewarp_hz = float(pd_design.get("target_hz", 7.0))
        self.declare_parameter(
            "kp",
            float(pd_design.get("kp", 0.0)),
            float_descriptor("PD proportional gain, V/m (default: the design rule)", -GAIN_LIMIT, GAIN_LIMIT),
        )
        self.declare_parameter(
            "kd",
            float(pd_design.get("kd", 0.0)),
            float_descriptor(
                "PD derivative gain, V s/m (filtered; default: the design rule)", -GAIN_LIMIT, GAIN_LIMIT
            ),
        )
        laws = {"hinf": hinf.matrices, "pd": pd.matrices}
        kp, kd = float(self.get_parameter("kp").value), float(self.get_parameter("kd").value)
        if (kp, kd) != (pd_design.get("kp"), pd_design.get("kd")):
            laws["pd"] = self._pd_matrices(kp, kd)
            problem = self._loop_problem(laws["pd"], f"PD with kp = {kp:g} V/m, kd = {kd:g} V s/m")
            if problem:
                raise ValueError(problem)
            self.sources["pd"] = "parameters"
        path = self.get_parameter("controller_file").value
        if path:
            loaded = self._load_file(path)
            if isinstance(loaded, str):
                raise ValueError(loaded)
            laws[loaded.law] = loaded.matrices
            self.sources[loaded.law] = f"file {path}"
        self.controller = Controller(
            laws, law, float(self.get_parameter("voltage_limit_v").value), dt=self.dt
        )
        self._pending: dict[str, object] = {}
        self.rejected_samples = 0
        self.last_sample_wall_s: float | None = None
        self.compute_total_s = 0.0
        self.compute_max_s = 0.0
        self.compute_last_s = 0.0
        # In lockstep (sim time) the deeper writer queue keeps a slow recorder from losing samples.
        lockstep = bool(self.get_parameter("use_sim_time").value)
        self.publisher = self.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(lockstep))
        self.subscription = self.create_subscription(Vector3Stamped, TIP_TOPIC, self._on_sample, SIGNAL_QOS)
        # A controller_file is checked off the sample path; samples are answered meanwhile.
        self._sample_waiter = SubscriptionWaiter(self, [self.subscription])
        self.refused_files = 0
        self._saturations_at_last_diag = 0
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics)
        self.get_logger().info(
            f"acld_controller: law {law}, designs for {treatment}/{stack} at {temperature:g} C "
            f"(hinf {self.sources['hinf']}, pd {self.sources['pd']}) ready in {self.startup_s:.2f} s"
        )

    # ------------------------------------------------------------------ helpers
    def _pd_matrices(self, kp: float, kd: float):
        return tustin(*pd_wplane(kp, kd, self.tau), self.dt, self.pd_prewarp_hz)

    def _loop_problem(self, matrices, what: str) -> str | None:
        """None when the law is stable and stabilizes the design plant, else the reason."""
        A = np.asarray(matrices[0])
        if A.size and float(np.max(np.abs(np.linalg.eigvals(A)))) >= 1.0:
            return f"{what} is itself unstable (a pole on or outside the unit circle)"
        if not close_loop(self.sampled_plant, matrices).stable:
            return f"{what} does not stabilize the design model of the beam"
        return None

    def _load_file(self, path: str) -> ControllerFile | str:
        """The validated controller file, or the reason it is refused."""
        try:
            loaded = read_controller(Path(path))
            if abs(loaded.dt - self.dt) > 1e-9:
                return f"controller_file refused: dt = {loaded.dt} s, the node runs at {self.dt} s"
            problem = self._loop_problem(loaded.matrices, f"controller_file {path}")
        except AcldControllerError as err:
            return f"controller_file refused: {err}"
        except Exception as err:  # a hostile file must never take the node down
            return f"controller_file refused: {path}: {type(err).__name__}: {' '.join(str(err).split())}"
        if problem:
            return f"controller_file refused: {problem}"
        return loaded

    def _load_file_in_time(self, path: str) -> ControllerFile | str:
        """:meth:`_load_file` in a forked child, answering samples while it runs; the reason of
        the refusal when it takes longer than :data:`CONTROLLER_FILE_TIME_LIMIT_S` (the child
        is then killed)."""
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: no ROS here, only the file and the loop check
            status = 1
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                os.close(read_end)
                payload = pickle.dumps(self._load_file(path))
                view = memoryview(payload)
                while view:
                    view = view[os.write(write_end, view) :]
                status = 0
            finally:
                os._exit(status)
        os.close(write_end)
        chunks: list[bytes] = []
        deadline = time.monotonic() + CONTROLLER_FILE_TIME_LIMIT_S
        try:
            while True:
                if select.select([read_end], [], [], 0)[0]:
                    chunk = os.read(read_end, 1 << 16)
                    if not chunk:
                        break
                    chunks.append(chunk)
                    continue
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return (
                        f"controller_file refused: reading and checking {path} took longer than "
                        f"{CONTROLLER_FILE_TIME_LIMIT_S:g} s"
                    )
                self._sample_waiter.wait(min(remaining, 0.001))
        finally:
            os.close(read_end)
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)
        try:
            result = pickle.loads(b"".join(chunks))
        except (pickle.UnpicklingError, EOFError, ValueError) as err:
            return f"controller_file refused: checking {path} failed ({type(err).__name__})"
        return result if isinstance(result, (ControllerFile, str)) else "controller_file refused"

    # ------------------------------------------------------------------ parameters
    def _validate(self, parameters) -> SetParametersResult:
        pending: dict[str, object] = {}
        kp = float(self.get_parameter("kp").value)
        kd = float(self.get_parameter("kd").value)
        gains_changed = False
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name == "controller":
                if value not in CONTROLLERS:
                    return refuse(f"controller must be one of {', '.join(CONTROLLERS)}, got {value!r}")
                pending["controller"] = value
            elif name == "controller_file":
                if not isinstance(value, str):
                    return refuse("controller_file must be a string path")
                if value:
                    loaded = self._load_file_in_time(value)
                    if isinstance(loaded, str):
                        self.refused_files += 1
                        self.get_logger().warning(loaded)
                        return refuse(loaded)
                    pending["controller_file"] = loaded
                else:
                    pending["controller_file"] = None
            elif name == "voltage_limit_v":
                reason = finite_in_range(name, value, 0.001, VOLTAGE_LIMIT_MAX_V)
                if reason:
                    return refuse(reason)
                pending["voltage_limit_v"] = float(value)
            elif name in IMPULSE_RANGES:
                reason = finite_in_range(name, value, *IMPULSE_RANGES[name])
                if reason:
                    return refuse(reason)
                impulse = pending.setdefault(
                    "impulse", {key: float(self.get_parameter(key).value) for key in IMPULSE_RANGES}
                )
                impulse[name] = float(value)
            elif name in ("kp", "kd"):
                reason = finite_in_range(name, value, -GAIN_LIMIT, GAIN_LIMIT)
                if reason:
                    return refuse(reason)
                if name == "kp":
                    kp = float(value)
                else:
                    kd = float(value)
                gains_changed = True
        if gains_changed:
            matrices = self._pd_matrices(kp, kd)
            problem = self._loop_problem(matrices, f"PD with kp = {kp:g} V/m, kd = {kd:g} V s/m")
            if problem:
                return refuse(problem)
            pending["pd"] = matrices
        self._pending = pending
        return accept()

    def _apply(self, parameters) -> None:
        pending, self._pending = self._pending, {}
        if "voltage_limit_v" in pending:
            self.controller.set_voltage_limit(pending["voltage_limit_v"])
        if "impulse" in pending:
            self.impulse.arm(pending["impulse"]["input_impulse_m"], pending["impulse"]["input_impulse_at_s"])
        if "controller_file" in pending:
            loaded = pending["controller_file"]
            if loaded is None:
                for name, controller in self.builtin.items():
                    self.controller.set_law(name, controller.matrices)
                    self.sources[name] = "cache"
            else:
                self.controller.set_law(loaded.law, loaded.matrices)
                self.sources[loaded.law] = "file"
        if "pd" in pending:
            self.controller.set_law("pd", pending["pd"])
            self.sources["pd"] = "parameters"
        if "controller" in pending and pending["controller"] != self.controller.active:
            mismatch = self.controller.switch(pending["controller"])
            self.get_logger().info(
                f"switched to {pending['controller']} (mismatch {mismatch:.4g} V, bumpless)"
            )

    # ------------------------------------------------------------------ samples
    def _on_sample(self, msg: Vector3Stamped) -> None:
        start = time.perf_counter()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        index = round(stamp_ns / (self.dt * 1e9))
        y = float(msg.vector.z)
        if not (math.isfinite(y) and abs(y) <= TIP_READING_LIMIT_M):
            self.rejected_samples += 1
            return
        self.last_sample_wall_s = time.monotonic()
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp_ns
        y += self.impulse.take((stamp_ns - self._first_stamp_ns) * 1e-9 + self.dt)
        result = self.controller.step(y, index)
        if result is None:
            return
        out = Vector3Stamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.header.frame_id
        out.vector.x = float(result.voltage_v)
        self.publisher.publish(out)
        elapsed = time.perf_counter() - start
        self.compute_last_s = elapsed
        self.compute_total_s += elapsed
        self.compute_max_s = max(self.compute_max_s, elapsed)

    def _diagnostics(self):
        c = self.controller
        mean_us = 1e6 * self.compute_total_s / c.samples if c.samples else 0.0
        level = DiagnosticStatus.OK
        message = f"law {c.active}"
        if c.missed or c.out_of_order:
            level = DiagnosticStatus.WARN
            message += f", {c.missed} missed, {c.out_of_order} out of order"
        input_age_s = (
            time.monotonic() - self.last_sample_wall_s if self.last_sample_wall_s is not None else -1.0
        )
        if input_age_s > STALE_INPUT_S:
            # The controller only ever answers samples, so with no samples it commands nothing;
            # the beam's watchdog holds its actuator at 0 V. Say so instead of looking healthy.
            level = DiagnosticStatus.WARN
            message += f", stale input: no tip sample for {input_age_s:.1f} s"
        saturated_now = c.saturations - self._saturations_at_last_diag
        self._saturations_at_last_diag = c.saturations
        if saturated_now:
            level = max(level, DiagnosticStatus.WARN)
            message += f", {saturated_now} commands saturated at +-{c.voltage_limit_v:g} V in the last period"
        sources = self._tip_sources()
        if len(sources) > 1:
            # Readings from a second publisher reach the law like the laser's own: say so. The
            # beam refuses the answers to samples that are none of its own (voltage gate).
            level = DiagnosticStatus.ERROR
            message += f", {len(sources)} publishers on {TIP_TOPIC} ({', '.join(sources)})"
        values = {
            "input_age_s": input_age_s,
            "input_stale": input_age_s > STALE_INPUT_S,
            "active_law": c.active,
            "samples_handled": c.samples,
            "missed_samples": c.missed,
            "out_of_order_samples": c.out_of_order,
            "rejected_samples": self.rejected_samples,
            "state_resets": c.resets,
            "compute_time_mean_us": mean_us,
            "compute_time_max_us": 1e6 * self.compute_max_s,
            "compute_time_last_us": 1e6 * self.compute_last_s,
            "saturation_count": c.saturations,
            "voltage_limit_v": c.voltage_limit_v,
            "switches": c.switches,
            "last_switch_mismatch_v": c.last_switch_mismatch_v,
            "bumpless_decay": c.decay,
            "last_voltage_v": c.last_voltage,
            "hinf_source": self.sources["hinf"],
            "pd_source": self.sources["pd"],
            "startup_design_s": self.startup_s,
            "input_impulses": self.impulse.applied,
            "refused_controller_files": self.refused_files,
            "tip_publishers": len(sources),
            "tip_sources": ", ".join(sources),
        }
        return level, message, values

    def _tip_sources(self) -> list[str]:
        """The publishers of the tip topic, as ``namespace/node (gid tail)``."""
        return sorted(
            f"{info.node_namespace.rstrip('/')}/{info.node_name} "
            f"({''.join(f'{b:02x}' for b in info.endpoint_gid[-8:])})"
            for info in self.get_publishers_info_by_topic(TIP_TOPIC)
        )

    def close(self) -> None:
        """Release the wait set of the controller-file checks."""
        self._sample_waiter.close()


def main_hinf(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_controller hinf``."""
    return run_node(lambda: ControllerNode("hinf"), args)


def main_pd(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_controller pd``."""
    return run_node(lambda: ControllerNode("pd"), args)
