"""Process and ROS helpers for the tests (imported by conftest.py and by test modules)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


def wait_for(predicate: Callable[[], Any], timeout_s: float, interval_s: float = 0.05) -> Any:
    """Poll ``predicate`` until it returns a truthy value or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            return value
        time.sleep(interval_s)


class Process:
    """A child process in its own process group, its output captured to a log file."""

    def __init__(
        self,
        args: list[str],
        log_path: Path,
        env: Mapping[str, str | None] | None = None,
        cwd: Path | None = None,
    ):
        """``env`` is added to this process's environment; a value of None removes the variable.
        ``cwd``: the working directory (relative paths in ``args`` are typed from there)."""
        self.args = list(args)
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = log_path.open("wb")
        self.popen = subprocess.Popen(
            self.args,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={k: v for k, v in {**os.environ, **(env or {})}.items() if v is not None},
            cwd=cwd,
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the whole process group (ros2 run and the node it started)."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, signum)
            except ProcessLookupError:
                pass

    def wait(self, timeout_s: float) -> int | None:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        for signum, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if not self.alive():
                break
            self.signal(signum)
            self.wait(wait_s)
        # Reap anything left in the group (a grandchild that ignored its parent's exit).
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._log.close()
        return self.popen.returncode


class Launcher:
    """Starts processes for one test and stops every one of them at the end."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.processes: list[Process] = []

    def __call__(
        self,
        args: list[str],
        name: str | None = None,
        env: Mapping[str, str | None] | None = None,
        cwd: Path | None = None,
    ) -> Process:
        name = name or Path(args[0]).name
        process = Process(args, self.log_dir / f"{len(self.processes):02d}-{name}.log", env, cwd)
        self.processes.append(process)
        return process

    def stop_all(self) -> None:
        for process in reversed(self.processes):
            process.stop()

    def logs(self) -> str:
        return "\n".join(f"--- {p.args} ---\n{p.output()}" for p in self.processes)


class RosProbe:
    """One rclpy context and node for a test: publish, subscribe, call services, spin."""

    def __init__(self, name: str = "acld_test_probe"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, duration_s: float) -> None:
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))

    def spin_until(self, predicate: Callable[[], Any], timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value or time.monotonic() > deadline:
                return value
            self.executor.spin_once(timeout_sec=0.05)

    def node_names(self) -> set[str]:
        """Fully qualified names of the nodes in the probe's graph (its own included)."""
        return {
            f"{namespace.rstrip('/')}/{name}" for name, namespace in self.node.get_node_names_and_namespaces()
        }

    def collect(self, msg_type, topic: str, qos: int = 10) -> list:
        """Subscribe to ``topic`` and return the list the messages are appended to."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def call(self, client, request, timeout_s: float = 10.0):
        """Call an (idempotent) service as the testbed does: an unanswered request is sent
        again (Fast DDS can lose the first answer of a fresh client, see acld_core.retry)."""
        from acld_ros.services import call_until_answered

        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f"service {client.srv_name} not available after {timeout_s} s")
        response = call_until_answered(client, request, self.spin_until, timeout_s)
        if response is None:
            raise TimeoutError(f"service {client.srv_name} did not answer in {timeout_s} s")
        return response

    def call_once(self, client, request, open_request, timeout_s: float = 10.0):
        """Call a service that counts its calls (a parameter set) exactly once: the fresh client
        is opened with ``open_request``, a call without effect (acld_ros.services.call_once)."""
        from acld_ros.services import call_once

        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f"service {client.srv_name} not available after {timeout_s} s")
        response = call_once(
            lambda: client.call_async(request),
            lambda: client.call_async(open_request),
            (client, client.srv_name),
            self.spin_until,
            timeout_s,
            withdraw=client.remove_pending_request,
        )
        if response is None:
            raise TimeoutError(f"service {client.srv_name} did not answer in {timeout_s} s")
        return response

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


#: A talker process (see :func:`start_talker`): argv = node name, period in s, then TOPIC=TYPE pairs
#: with TYPE ``vector`` (geometry_msgs/Vector3Stamped) or ``string`` (std_msgs/String).
TALKER_SCRIPT = """
import sys
import rclpy
from geometry_msgs.msg import Vector3Stamped
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
publishers = []
for pair in sys.argv[3:]:
    topic, kind = pair.split("=")
    message_type = Vector3Stamped if kind == "vector" else String
    publishers.append((kind, node.create_publisher(message_type, topic, 100)))
count = 0
def tick():
    global count
    count += 1
    for kind, publisher in publishers:
        if kind == "vector":
            message = Vector3Stamped()
            message.header.stamp.sec = count
            message.header.frame_id = "tip"
            message.vector.z = 0.5 * count
        else:
            message = String(data=str(count))
        publisher.publish(message)
node.create_timer(float(sys.argv[2]), tick)
print("up", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def start_talker(
    launch, directory: Path, node_name: str, topics: Mapping[str, str], period_s: float
) -> Process:
    """Start a talker process with the test's ``launch`` fixture and return it once it is up
    (at most 20 s): ``start_talker(launch, tmp_path, "acld_talker", {"/acld/x": "vector"}, 0.02)``.

    Each tick (every ``period_s``, s) it publishes on every topic of ``topics`` (name ->
    ``vector`` or ``string``): a Vector3Stamped with header.stamp.sec = the tick count,
    frame_id "tip" and vector.z = 0.5 * count, or a String of the count.
    """
    script = directory / "talker.py"
    script.write_text(TALKER_SCRIPT)
    pairs = [f"{topic}={kind}" for topic, kind in topics.items()]
    process = launch([sys.executable, str(script), node_name, str(period_s), *pairs], name=node_name)
    assert wait_for(lambda: "up" in process.output(), 20.0), process.output()
    return process


def readable_tips(path: Path) -> int:
    """Laser samples in the readable prefix of a recording being written: those in its closed
    chunks (the recorder closes a chunk each 1 s); 0 before the first chunk closes."""
    import acld_bag as bag
    from acld_core.contract import TIP_TOPIC

    try:
        topic = bag.read_info(path).topic(TIP_TOPIC)
    except OSError:
        return 0
    return 0 if topic is None else topic.message_count
