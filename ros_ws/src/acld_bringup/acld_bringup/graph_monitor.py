"""The session's monitor (ROS): the beam's clock and its lockstep end, node discovery, and
live changes of the controller and of parameters through the nodes' parameter services."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

from acld_core.contract import (
    APPLIED_VOLTAGE_TOPIC,
    CLOCK_TOPIC,
    CONTROLLER_NODE,
    LOCKSTEP_DONE_TOPIC,
)


class GraphMonitor:
    """An rclpy node in the supervisor: reads /clock, sees nodes appear, swaps controllers."""

    def __init__(self, lockstep: bool):
        import rclpy
        from rclpy.context import Context
        from rosgraph_msgs.msg import Clock

        from acld_ros.spin import close_executor, make_executor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node(
            f"acld_graph_{os.getpid()}", context=self.context, start_parameter_services=False
        )
        self._close_executor = close_executor
        self.executor, self.executor_name = make_executor(self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0
        self.clock_messages = 0
        #: Lockstep: stamp of the newest report of applied inputs, s (the beam's last step
        #: closed: its report stamped t_N comes after the step's inputs were applied).
        self.stepped_s = 0.0
        #: Lockstep: sim time of the beam's last step once it said so (latched), s; else None.
        self.finished_s: float | None = None
        if lockstep:
            from geometry_msgs.msg import Vector3Stamped

            from acld_ros.topics import LATCHED_QOS

            self.node.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, 10)
            self.node.create_subscription(Vector3Stamped, APPLIED_VOLTAGE_TOPIC, self._on_applied, 10)
            # A container's beam can take every step before this node is matched: the applied
            # voltages are then missed, the latched word that it is done is not.
            self.node.create_subscription(Clock, LOCKSTEP_DONE_TOPIC, self._on_done, LATCHED_QOS)
        self._lock = threading.Lock()
        self._clients: dict[str, Any] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _on_clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.clock_messages += 1

    def _on_done(self, msg) -> None:
        self.finished_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_applied(self, msg) -> None:
        self.stepped_s = max(self.stepped_s, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                with self._lock:
                    self.executor.spin_once(timeout_sec=0.02)
            except Exception:  # shutdown race
                if not self._running:
                    return
                time.sleep(0.02)

    def node_names(self) -> set[str]:
        with self._lock:
            return {name for name, _ in self.node.get_node_names_and_namespaces()}

    def set_controller(self, law: str, timeout_s: float = 2.0) -> str | None:
        """Set ``/acld_controller controller`` to ``law``; None on success, else the reason."""
        return self.set_parameter(CONTROLLER_NODE, "controller", law, timeout_s)

    def _client(self, service: str):
        """The session's one SetParameters client of ``service`` (made on first use)."""
        from rcl_interfaces.srv import SetParameters

        with self._lock:
            # One client per service for the session: a fresh client's first answer is the one
            # Fast DDS can lose (acld_core.retry), and a kept client pays discovery once.
            client = self._clients.get(service)
            if client is None:
                client = self._clients[service] = self.node.create_client(SetParameters, service)
        return client

    def parameters_ready(self, node: str) -> bool:
        """Whether ``/node``'s parameter service answers now (a node still starting has none)."""
        client = self._client(f"/{node}/set_parameters")
        with self._lock:
            return bool(client.service_is_ready())

    def set_parameter(self, node: str, name: str, value: Any, timeout_s: float = 2.0) -> str | None:
        """Set parameter ``name`` of ``/node`` through its parameter service; None or the reason."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        from acld_ros.services import call_once, sleep_until

        if isinstance(value, bool):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        elif isinstance(value, int):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        elif isinstance(value, float):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(value))
        service = f"/{node}/set_parameters"
        client = self._client(service)
        if not client.wait_for_service(timeout_sec=timeout_s):
            return f"parameter service {service} not available"
        request = SetParameters.Request(parameters=[Parameter(name=name, value=parameter_value)])
        # Sent once, so a refused set is counted once by the node (acld_ros.services.call_once).
        response = call_once(
            lambda: client.call_async(request),
            lambda: client.call_async(SetParameters.Request(parameters=[])),
            (client, client.srv_name),
            sleep_until,
            timeout_s,
            withdraw=client.remove_pending_request,
        )
        if response is None:
            return f"no answer from {service} in {timeout_s} s"
        result = response.results[0]
        return None if result.successful else (result.reason or "refused")

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self._close_executor(self.executor, self.node)
        self.node.destroy_node()
        self.context.try_shutdown()
