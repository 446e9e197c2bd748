"""Control-loop latency with the Foxglove live view connected, against the same loop without it.

One realtime graph (beam at 200 Hz, speaker white, H-infinity controller) with
``ros2 run acld_bringup foxglove`` running, and measuring windows of the same length in the
same run, each taken by the latency probe of the ``latency`` benchmark (``loop_probe.py
latency``: tip sample stamp to arrival of the answering voltage), alternating

* no client connected (the bridge then reads none of the loop's topics), and
* a WebSocket client connected, subscribed to every channel (the four signals, /diagnostics
  and the spectrum) and reading all it is sent, as Foxglove would,

for :data:`ROUNDS` rounds. Each client window is reported as a ratio to the no-client window of
its round. The client runs in this process, on the same two cores as the graph, as a viewer on
the lab's own machine does.

Options: ``foxglove.warmup_s`` (default 5). Default duration 60 s per kind of window (split
over the rounds).
"""

from __future__ import annotations

import json
import re
import threading
import time
from typing import Any

from graph_nodes import NodeSet, installed_module, probe_window, require, start_loop
from harness import BenchContext, BenchError, BenchSkipError, Child, ratio

TITLE = "Foxglove live view: loop latency with a connected client"
ORDER = 15
DEFAULT_DURATION_S = 60.0
#: The claim of the issue: the loop's latency is unchanged; "unchanged" is taken as p99 within this.
TARGET_P99_RATIO = 1.2
#: Rounds of (no client, client) windows, alternated so that a drift of the machine's load
#: does not fall on one side only.
ROUNDS = 2
NO_CLIENT, CLIENT = "no client", "client connected"
PORT_LINE = re.compile(r"ws://127\.0\.0\.1:(\d+)")


class Viewer:
    """A Foxglove WebSocket client subscribed to every channel, counting what it receives."""

    def __init__(self, port: int):
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10)
        self.messages = 0
        self.bytes = 0
        self.channels: dict[int, str] = {}
        self._stop = threading.Event()
        deadline = time.monotonic() + 10.0
        while len(self.channels) < 6 and time.monotonic() < deadline:
            message = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if message.get("op") == "advertise":
                self.channels.update({c["id"]: c["topic"] for c in message["channels"]})
        if not self.channels:
            raise BenchError("the bridge advertised no channel in 10 s")
        subscriptions = [{"id": i, "channelId": channel} for i, channel in enumerate(self.channels, 1)]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                message = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # closed
                return
            if isinstance(message, bytes):
                self.messages += 1
                self.bytes += len(message)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.ws.close()


def run(ctx: BenchContext) -> dict[str, Any]:
    warmup = float(ctx.options.get("foxglove.warmup_s", "5"))
    duration = ctx.duration(DEFAULT_DURATION_S, quick_s=5.0)
    names = ["beam", "speaker", "controller"]
    require(names, ctx.env)
    if installed_module("acld_bringup", "foxglove_bridge", ctx.env) is None:
        raise BenchSkipError("acld_bringup foxglove is not installed (run make build)")
    try:
        import websockets  # noqa: F401
    except ImportError as err:
        raise BenchSkipError(
            "the websockets client library is not installed (pip install -r requirements.txt)"
        ) from err
    with NodeSet(ctx) as nodes:
        start_loop(ctx, nodes, "realtime", record=False)
        bridge = Child(
            ["ros2", "run", "acld_bringup", "foxglove", "--ros-args", "-p", "port:=0"],
            ctx.env,
            ctx.work_dir / "foxglove.log",
        )
        nodes.children["foxglove"] = bridge  # metered with the others, stopped with them
        deadline = time.monotonic() + 60.0
        while not (found := PORT_LINE.search(bridge.log_tail(20000))):
            if not bridge.alive() or time.monotonic() > deadline:
                raise BenchError(f"the bridge did not start:\n{bridge.log_tail()}")
            time.sleep(0.1)
        port = int(found.group(1))
        half = duration / ROUNDS
        windows: dict[str, list[dict]] = {NO_CLIENT: [], CLIENT: []}
        cpu: dict[str, list[dict]] = {NO_CLIENT: [], CLIENT: []}
        received, channels, viewer_cpu = 0, [], []
        for round_ in range(1, ROUNDS + 1):
            ctx.log(f"foxglove: round {round_} of {ROUNDS}, the live view with no client ({half:g} s)")
            data, used = probe_window(ctx, nodes, "latency", half, warmup, f"probe-no-client-{round_}")
            windows[NO_CLIENT].append(data)
            cpu[NO_CLIENT].append(used)
            viewer = Viewer(port)
            try:
                ctx.log(f"foxglove: round {round_} of {ROUNDS}, a client on every channel ({half:g} s)")
                before, cpu_before, wall_before = viewer.messages, time.process_time(), time.monotonic()
                data, used = probe_window(ctx, nodes, "latency", half, warmup, f"probe-client-{round_}")
                received += viewer.messages - before
                wall = time.monotonic() - wall_before
                viewer_cpu.append(100.0 * (time.process_time() - cpu_before) / wall)
                channels = sorted(viewer.channels.values())
            finally:
                viewer.close()
            windows[CLIENT].append(data)
            cpu[CLIENT].append(used)
    for used, share in zip(cpu[CLIENT], viewer_cpu, strict=True):
        used["viewer"] = share
    return report(windows, cpu, received, channels, duration)


def report(windows, cpu, received, channels, duration) -> dict[str, Any]:
    ms = 1e3
    rows = []
    p99_ratios = []
    for key, label in (("p50", "p50"), ("p99", "p99"), ("p999", "p99.9"), ("max", "max")):
        a = [w.get(f"loop_{key}_s", float("nan")) for w in windows[NO_CLIENT]]
        b = [w.get(f"loop_{key}_s", float("nan")) for w in windows[CLIENT]]
        ratios = [ratio(y, x) for x, y in zip(a, b, strict=True)]
        if key == "p99":
            p99_ratios = ratios
        rows.append(
            {
                "sample to voltage": label,
                NO_CLIENT: " / ".join(f"{x * ms:.3f}" for x in a) + " ms",
                CLIENT: " / ".join(f"{y * ms:.3f}" for y in b) + " ms",
                "ratio": " / ".join(f"{r:.2f}" for r in ratios),
            }
        )
    answered = {k: sum(w["answered"] for w in v) for k, v in windows.items()}
    missed = {k: sum(w["missed"] for w in v) for k, v in windows.items()}
    samples = sum(w["samples"] for w in windows[CLIENT])
    rows.append(
        {
            "sample to voltage": "answered / missed (all rounds)",
            NO_CLIENT: f"{answered[NO_CLIENT]} / {missed[NO_CLIENT]}",
            CLIENT: f"{answered[CLIENT]} / {missed[CLIENT]}",
            "ratio": "",
        }
    )

    def mean_cpu(kind: str, name: str) -> float:
        values = [c.get(name, float("nan")) for c in cpu[kind]]
        return sum(values) / len(values)

    cpu_rows = [
        {"node": name, NO_CLIENT: f"{mean_cpu(NO_CLIENT, name):.1f}", CLIENT: f"{mean_cpu(CLIENT, name):.1f}"}
        for name in ("beam", "speaker", "controller", "foxglove", "viewer")
    ]
    targets = [
        {
            "target": f"loop p99 with a client within {TARGET_P99_RATIO} x the p99 with none, every round",
            "met": all(r <= TARGET_P99_RATIO for r in p99_ratios),
            "detail": "ratios " + " / ".join(f"{r:.2f}" for r in p99_ratios),
        },
        {
            "target": "no more samples missed with a client than without (within 0.1 % of the samples)",
            "met": missed[CLIENT] <= missed[NO_CLIENT] + 0.001 * samples,
            "detail": f"{missed[CLIENT]} missed with, {missed[NO_CLIENT]} without",
        },
    ]
    return {
        "rows": rows,
        "tables": [
            {
                "title": "The client's stream (the client windows)",
                "rows": [
                    {"quantity": "channels subscribed", "value": ", ".join(channels)},
                    {"quantity": "messages received", "value": str(received)},
                    {"quantity": "messages per second", "value": f"{received / duration:.0f}"},
                ],
            },
            {"title": "CPU, % of one core (mean of the rounds)", "rows": cpu_rows},
        ],
        "targets": targets,
        "notes": [
            f"One realtime graph (beam 200 Hz, speaker white, H-infinity controller) with ros2 run "
            f"acld_bringup foxglove; {ROUNDS} rounds in the same run, each a {duration / ROUNDS:g} s window "
            "with no client connected and then one with a WebSocket client in the benchmark process "
            "subscribed to every channel, measured by loop_probe.py latency. Figures per round "
            "(round 1 / round 2); ratios are the client window over the no-client window of its round. "
            "CPU of the viewer: the benchmark's own process, where the client reads."
        ],
        "data": {
            "windows": windows,
            "cpu": cpu,
            "client_messages": received,
            "channels": channels,
            "duration_s": duration,
            "rounds": ROUNDS,
        },
    }
