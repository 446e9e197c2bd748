"""Node ``acld_controller``: H-infinity or PD control of the beam at 200 Hz, swappable live.

``ros2 run acld_controller hinf`` and ``ros2 run acld_controller pd`` start the node with that
law. The node only wires: its parameters come from the table of :mod:`acld_controller.params`,
and everything it does with them and with the samples is the controller bank's
(:class:`acld_controller.bank.ControllerBank`): at start-up both laws are loaded, never
designed, from the files the package ships for the built-in beam model (``treatment``,
``stack``, ``design_temperature_c``, ``actuation_delay_s``) or from the design cache, where
``ros2 run acld_controller design --node-cache ...`` puts another combination's (a combination
with neither is refused at start with that command: :meth:`ControllerBank.for_beam`), or one
of them from ``controller_file``, so a swap never waits for a design; the laws of
``controller_files`` are
loaded beside them, and ``controller`` may name any of them or an installed plug-in
(:mod:`acld_controller.plugins`). The names it may take are written into its descriptor
(``ros2 param describe``) whenever they change.

Sample-driven: each ``/acld/tip_displacement`` sample y_k produces u_k on
``/acld/control_voltage``, stamped with y_k's stamp. Only one sample per slot of the beam's
sample grid reaches the law (:mod:`acld_controller.input_guard`: samples off the grid, for a
slot already answered or out of order are dropped and counted, a flood is reported); missing
samples are bridged from the stamps (see :mod:`acld_controller.law`).

Parameters are validated in the on-set callback (nothing changes when one is refused, and the
reason says why); an accepted set is posted to the bank in the post-set callback and applied at
the next sample boundary (the bank's ordering: a swap never falls inside a sample). The
expensive checks (a PD's closed loop, a ``controller_file``) run off the sample path, a file's
in a check process (:mod:`acld_controller.off_path`: a fresh interpreter started with the
node, never a fork of the node's threaded process; it shares nothing with the sample path,
not even the interpreter lock) that is killed after :data:`CONTROLLER_FILE_TIME_LIMIT_S`;
meanwhile the node keeps
answering samples, and a file that is not a regular file, too large, not plain YAML, of an
absurd order or too slow to check is refused with the reason, leaving the running laws as
they were.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from acld_controller.bank import Change, ControllerBank, check_controller_file, check_controller_files
from acld_controller.input_guard import ACCEPTED, OUT_OF_ORDER, InputGuard
from acld_controller.off_path import CheckWorker
from acld_controller.params import ParameterTable, controller_parameters
from acld_core.contract import (
    CONTROLLER_NODE,
    CONTROLLER_OFF,
    CONTROLLERS,
    SAMPLE_PERIOD_S,
    TIP_TOPIC,
    VOLTAGE_TOPIC,
)
from acld_core.lockstep import WAIT_SUBSCRIBERS, publisher_wait_spec, start_wait_line
from acld_ros.parameters import accept, declare, descriptor_of, guard_parameter_sets, refuse
from acld_ros.spin import SubscriptionWaiter, laser_start_ready, run_node, start_when
from acld_ros.topics import (
    SIGNAL_QOS,
    DiagnosticsPublisher,
    publisher_labels,
    signal_publisher_qos,
    stamp_to_ns,
)

#: Wall time without a tip sample after which /diagnostics reports the input as stale, s.
STALE_INPUT_S = 1.0
#: Longest wall time a check off the sample path (a controller_file read and checked, a PD's
#: closed loop) may take, s; a slower one is refused (the built-in designs' files take
#: milliseconds).
CONTROLLER_FILE_TIME_LIMIT_S = 5.0
#: Longest wall time the check process may take to start (a fresh interpreter importing the
#: checks' modules, at the node's start or after a check was killed), s.
CHECK_START_LIMIT_S = 60.0
#: Lockstep start wait (:mod:`acld_core.lockstep`, rule 2).
START_WAIT_STARTS = "subscribes to the samples"
START_WAIT = publisher_wait_spec(START_WAIT_STARTS)


class ControllerNode(Node):
    """The controller node; ``initial_law`` is the default of parameter ``controller``."""

    def __init__(self, initial_law: str = "hinf", **node_options: Any):
        super().__init__(CONTROLLER_NODE, **node_options)
        self.dt = SAMPLE_PERIOD_S
        *first, _, _ = controller_parameters(initial_law, 0.0, 0.0)
        value = declare(self, first)
        self.bank = ControllerBank.for_beam(
            str(value["treatment"]),
            str(value["stack"]),
            float(value["design_temperature_c"]),
            # A law of the files or a plug-in is installed by start_with below.
            str(value["controller"]) if value["controller"] in CONTROLLERS else CONTROLLER_OFF,
            float(value["voltage_limit_v"]),
            self.dt,
            (float(value["input_impulse_m"]), float(value["input_impulse_at_s"])),
            actuation_delay_s=float(value["actuation_delay_s"]),
        )
        specs = controller_parameters(initial_law, *self.bank.pd_gains)
        declare(self, specs[-2:])
        self.table = ParameterTable(specs, {spec.name: self.get_parameter(spec.name).value for spec in specs})
        self.bank.start_with(
            float(self.table.values["kp"]),  # type: ignore[arg-type]
            float(self.table.values["kd"]),  # type: ignore[arg-type]
            str(self.table.values["controller_file"]),
            [str(path) for path in self.table.values["controller_files"]],  # type: ignore[attr-defined]
            str(self.table.values["controller"]),
        )
        self._describe_controller()
        self._accepted: tuple[dict[str, object], Change] | None = None
        self.last_sample_wall_s: float | None = None
        self.compute_total_s = 0.0
        self.compute_max_s = 0.0
        self.compute_last_s = 0.0
        # In lockstep (sim time) the deeper writer queue keeps a slow recorder from losing samples.
        lockstep = bool(self.get_parameter("use_sim_time").value)
        self.publisher = self.create_publisher(Vector3Stamped, VOLTAGE_TOPIC, signal_publisher_qos(lockstep))
        self._out = Vector3Stamped()
        self.guard = InputGuard(self.dt)
        wait = int(declare(self, (START_WAIT,))[WAIT_SUBSCRIBERS])
        self._wait_subscribers = wait if lockstep else 0  # a wall-clock controller starts at once
        # The checks run off the sample path; samples are answered meanwhile.
        self._sample_waiter = SubscriptionWaiter(self, [])
        self.subscription = None
        if self._wait_subscribers == 0:
            self._subscribe_samples()
        else:
            self.get_logger().info(start_wait_line(self._wait_subscribers, START_WAIT_STARTS))
            start_when(self, laser_start_ready(self, self._wait_subscribers), self._subscribe_samples)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="acld_controller_checks")
        # The controller_file checks' process, importing while the node starts (at the lowest
        # CPU priority: its second of imports must not slow the start of a session), so that a
        # file set at run time is answered in milliseconds, within a caller's timeout.
        self._checks = CheckWorker()
        self._checks.start()
        self._saturations_at_last_diag = 0
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics)
        b = self.bank
        self.get_logger().info(
            f"{CONTROLLER_NODE}: law {b.controller.active}, "
            f"designs for {value['treatment']}/{value['stack']} "
            f"at {float(value['design_temperature_c']):g} C with an actuation delay of "
            f"{1e3 * b.actuation_delay_s:g} ms "
            f"(hinf {b.sources['hinf']}, pd {b.sources['pd']}"
            + "".join(
                f", {name} {source}" for name, source in b.sources.items() if name not in ("hinf", "pd")
            )
            + ") "
            f"loaded in {b.startup_s:.2f} s"
        )

    # ------------------------------------------------------------------ off the sample path
    def _check_off_path(self, function: Callable[..., Any], *args: Any) -> Any:
        """The bank's runner: its check ``function(*args)`` off the sample path (:meth:`_off_path`)."""
        if function == self.bank.check_file:
            return self._load_file_in_time(*args)
        if function == self.bank.check_files:
            return self._off_path(
                f"controller_files refused: reading and checking {', '.join(args[0])}",
                check_controller_files,
                *args,
                self.bank.dt,
                self.bank.sampled_plant,
            )
        # A check of numbers only (a PD's closed loop): in the worker thread, whose linear
        # algebra runs outside the interpreter lock, while this thread answers samples.
        future = self._worker.submit(function, *args)
        if not self._answer_samples_until(future.done, CONTROLLER_FILE_TIME_LIMIT_S):
            what = f"checking {getattr(function, '__name__', 'a change')}{args}"
            return f"{what} took longer than {CONTROLLER_FILE_TIME_LIMIT_S:g} s"
        return future.result()

    def _answer_samples_until(self, done: Callable[[], bool], limit_s: float) -> bool:
        """Answer samples (1 ms waits on the laser subscription) until ``done()``; False when
        ``limit_s`` (s) passed first."""
        deadline = time.monotonic() + limit_s
        while not done():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._sample_waiter.wait(min(remaining, 0.001))
        return True

    def _load_file_in_time(self, path: str) -> Any:
        """The validated controller file at ``path`` or the reason it is refused
        (:func:`acld_controller.bank.check_controller_file`), checked off the sample path within
        :data:`CONTROLLER_FILE_TIME_LIMIT_S`."""
        return self._off_path(
            f"controller_file refused: reading and checking {path}",
            check_controller_file,
            path,
            self.bank.dt,
            self.bank.sampled_plant,
        )

    def _off_path(self, what: str, function: Callable[..., Any], *args: Any) -> Any:
        """``function(*args)`` in the check process (:class:`acld_controller.off_path.CheckWorker`),
        answering samples while it runs; the reason of a refusal (``what`` and why) when it
        takes longer than :data:`CONTROLLER_FILE_TIME_LIMIT_S` (the process is then killed and
        a new one started) or returns nothing readable. ``function`` must be a module-level
        function and ``args`` picklable.

        The time limit counts from the check's start: a process still importing (just after
        the node's start or a kill) is waited for first, within :data:`CHECK_START_LIMIT_S`."""
        checks = self._checks
        if not self._answer_samples_until(checks.ready, CHECK_START_LIMIT_S):
            checks.restart()
            return f"{what}: the check process did not start within {CHECK_START_LIMIT_S:g} s"
        checks.submit(function, *args)
        if not self._answer_samples_until(checks.done, CONTROLLER_FILE_TIME_LIMIT_S):
            checks.restart()
            return f"{what} took longer than {CONTROLLER_FILE_TIME_LIMIT_S:g} s"
        return checks.result(what)

    # ------------------------------------------------------------------ parameters
    def _validate(self, parameters) -> SetParametersResult:
        updates = {parameter.name: parameter.value for parameter in parameters}
        reason = self.table.refusal(updates)
        if reason is None:
            change = self.bank.change_for(updates, self.table.values, runner=self._check_off_path)
            if isinstance(change, str):
                reason = change
            else:
                self._accepted = (updates, change)
                return accept()
        if reason.startswith(("controller_file", "controller refused")):
            self.get_logger().warning(reason)
        return refuse(reason)

    def _describe_controller(self) -> None:
        """Write the names ``controller`` may take (the laws loaded, the plug-ins installed)
        into its descriptor, so that ``ros2 param describe`` lists them."""
        descriptor = descriptor_of(self.table.specs["controller"])
        descriptor.additional_constraints = self.bank.choices_text()
        self.set_descriptor("controller", descriptor)

    def _apply(self, parameters) -> None:
        accepted, self._accepted = self._accepted, None
        if accepted is None:
            return
        updates, change = accepted
        self.table.commit(updates)
        self.bank.post(change)
        for name, warning in change.warnings:
            self.get_logger().warning(f"law {name}: {warning}")
        if change.laws or change.plugins or change.remove:
            self._describe_controller()
        if change.active is not None:
            self.get_logger().info(f"switch to {change.active} at the next sample (bumpless)")

    # ------------------------------------------------------------------ samples
    def _on_sample(self, msg: Vector3Stamped) -> None:
        start = time.perf_counter()
        if self.guard.admit(stamp_to_ns(msg.header.stamp), time.monotonic()) != ACCEPTED:
            return  # a forged, repeated or late sample: counted, never answered
        rejected = self.bank.rejected_samples
        result = self.bank.answer(float(msg.vector.z), stamp_to_ns(msg.header.stamp))
        if self.bank.rejected_samples == rejected:
            self.last_sample_wall_s = time.monotonic()
        if result is None:
            return
        out = self._out  # preallocated: publish() serializes it before returning
        stamp = msg.header.stamp
        out.header.stamp.sec = stamp.sec
        out.header.stamp.nanosec = stamp.nanosec
        out.header.frame_id = msg.header.frame_id
        out.vector.x = result.voltage_v
        self.publisher.publish(out)
        elapsed = time.perf_counter() - start
        self.compute_last_s = elapsed
        self.compute_total_s += elapsed
        self.compute_max_s = max(self.compute_max_s, elapsed)

    def _subscribe_samples(self) -> None:
        """The tip subscription. In lockstep with ``lockstep_wait_subscribers`` it is created
        when the other takers' subscriptions are seen (rule 2 of :mod:`acld_core.lockstep`):
        the beam, which waits for this one too, then knows the voltage writer is matched to
        every reader of the session."""
        self.subscription = self.create_subscription(Vector3Stamped, TIP_TOPIC, self._on_sample, SIGNAL_QOS)
        self._sample_waiter.add(self.subscription)

    def _diagnostics(self):
        b = self.bank
        c = b.controller
        mean_us = 1e6 * self.compute_total_s / c.samples if c.samples else 0.0
        level = DiagnosticStatus.OK
        message = f"law {c.active}"
        if c.missed or c.out_of_order:
            level = DiagnosticStatus.WARN
            message += f", {c.missed} missed, {c.out_of_order} out of order"
        if c.stopped:
            # A plug-in stopped by the watchdog: the loop runs on (at 0 V if it was active).
            level = DiagnosticStatus.ERROR
            message += f", {c.last_fault}"
        if b.warnings:
            level = max(level, DiagnosticStatus.WARN)
            message += "".join(f", law {name}: {warning}" for name, warning in b.warnings.items())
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
        flood = self.guard.window(time.monotonic())
        if flood.alarm:
            level = DiagnosticStatus.ERROR
            message += ", " + flood.text(1.0 / self.dt)
        values = {
            "input_age_s": input_age_s,
            "input_stale": input_age_s > STALE_INPUT_S,
            "active_law": c.active,
            "samples_handled": c.samples,
            "missed_samples": c.missed,
            "out_of_order_samples": c.out_of_order + self.guard.counts[OUT_OF_ORDER],
            "rejected_samples": b.rejected_samples,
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
            "hinf_source": b.sources["hinf"],
            "pd_source": b.sources["pd"],
            "laws": ", ".join(f"{name} ({source})" for name, source in b.sources.items()),
            "watchdog_stops": c.watchdog_stops,
            "stopped_laws": "; ".join(f"{name}: {reason}" for name, reason in c.stopped.items()),
            "law_warnings": "; ".join(f"{name}: {warning}" for name, warning in b.warnings.items()),
            "startup_load_s": b.startup_s,
            "input_impulses": b.impulse.applied,
            "refused_controller_files": b.refused_files,
            "changes_applied": b.applied.changes,
            "changes_pending": b.pending,
            "tip_publishers": len(sources),
            "tip_sources": ", ".join(sources),
            "input_flood": flood.alarm,
            "input_arrival_ratio": flood.ratio,
            **self.guard.diagnostic_values(),
        }
        return level, message, values

    def _tip_sources(self) -> list[str]:
        """The publishers of the tip topic, as ``namespace/node (gid tail)``."""
        return publisher_labels(self.get_publishers_info_by_topic(TIP_TOPIC))

    def close(self) -> None:
        """Release the wait set, the worker thread and the process of the checks."""
        self._sample_waiter.close()
        worker = getattr(self, "_worker", None)
        if worker is not None:
            worker.shutdown(wait=False, cancel_futures=True)
        checks = getattr(self, "_checks", None)
        if checks is not None:
            checks.stop()


def main_hinf(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_controller hinf``."""
    return run_node(lambda: ControllerNode("hinf"), args)


def main_pd(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run acld_controller pd``."""
    return run_node(lambda: ControllerNode("pd"), args)
