"""``acld_player``: replay a bag onto its topics (what ``ros2 bag play`` runs).

With the recorded timing (log times) scaled by ``rate``, optionally publishing /clock at a
fixed rate from the playback time (rosbag2's ``--clock HZ``), or in lockstep: as fast as the
graph allows, messages published back to back and acknowledged by the subscribers (reliable
QoS) in blocks of ACK_EVERY, /clock published from the recorded stamps before each message. A
missing, foreign, empty or truncated bag is refused at start with what could be read
(``allow_truncated`` plays the readable prefix of a cut recording). A topic whose message type
is not installed here is skipped with a warning (the others are played); a gap between two
recorded messages longer than ``max_gap_s`` is reported and skipped instead of waited through.
What to play and when is decided by :mod:`acld_identification.playback` (no rclpy); this node
wires it to parameters, publishers, /clock and the cooperative step of
:func:`acld_ros.spin.spin_nodes` (it plays in the executor's thread, alone or in a container).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

import acld_bag as bag
from acld_bag.errors import TruncatedBagError
from acld_core.contract import CLOCK_TOPIC, PLAYER_NODE
from acld_identification.playback import (
    ACK_EVERY,
    PLAYER_PARAMETERS,
    PlaybackClock,
    PlayOptions,
    rate_problem,
    start_problem,
)
from acld_identification.recorder_node import message_class
from acld_ros.parameters import accept, declare, guard_parameter_sets, refuse
from acld_ros.spin import run_node
from acld_ros.topics import ns_to_stamp

#: Longest wait for subscribers to be matched before playing, s.
DISCOVERY_TIMEOUT_S = 10.0
#: The graph's subscriber counts must stay unchanged this long before playing, s.
DISCOVERY_SETTLE_S = 0.5
#: Period of the progress line, s.
PROGRESS_PERIOD_S = 0.2
#: Longest sleep before a message is due, s: how soon a live change of ``rate`` applies.
WAIT_TURN_S = 0.05
#: Longest blocking wait for the subscribers' acknowledgements before the executor's next
#: turn, ns.
ACK_WAIT_NS = 1_000_000


def _qos(profiles) -> QoSProfile:
    first = profiles[0] if profiles else {}
    return QoSProfile(
        depth=max(int(first.get("depth", 10) or 10), 2 * ACK_EVERY),
        history=HistoryPolicy.KEEP_LAST,
        reliability=(
            ReliabilityPolicy.BEST_EFFORT
            if first.get("reliability") == "best_effort"
            else ReliabilityPolicy.RELIABLE
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if first.get("durability") == "transient_local"
            else DurabilityPolicy.VOLATILE
        ),
    )


class PlayerNode(Node):
    """Publishes a bag's messages; ends when the bag is played (never with ``loop``).

    The ROS parameters ``bag``, ``rate``, ``lockstep`` and ``clock_hz`` are the node form
    (``ros2 run acld_identification play --ros-args -p bag:=BAG``); ``options`` (from
    ``ros2 bag play``) gives them their values otherwise.
    """

    def __init__(self, bag_path: str | None = None, options: PlayOptions | None = None, **node_options: Any):
        super().__init__(PLAYER_NODE, **node_options)
        options = options or PlayOptions()
        start = {"bag": bag_path or "", "rate": float(options.rate), "lockstep": bool(options.lockstep)}
        start["clock_hz"] = float(options.clock_hz)
        # A value out of its range (rate, clock_hz) is one line naming the node, not a traceback.
        values = declare(self, (replace(spec, default=start[spec.name]) for spec in PLAYER_PARAMETERS))
        path = Path(str(values["bag"]))
        self._rate = float(values["rate"])  # type: ignore[arg-type]
        self._lockstep = bool(values["lockstep"])
        clock_hz = float(values["clock_hz"])  # type: ignore[arg-type]
        reason = start_problem(self._rate, clock_hz, self._lockstep)
        if reason:
            raise ValueError(reason)
        self.options = options = replace(options, rate=self._rate, clock_hz=clock_hz, lockstep=self._lockstep)
        #: Bag time of the pass being played (None between passes); not ``_clock``, which is
        #: the rclpy Node's own clock (parameter events are stamped with it).
        self._playback: PlaybackClock | None = None
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        info = bag.read_info(path)  # raises for missing, foreign or empty bags
        if info.message_count == 0:
            raise bag.EmptyBagError(f"bag {path} holds no messages")
        if not info.finalized and not options.allow_truncated:
            raise TruncatedBagError(
                f"bag {path} is truncated ({info.problem}); readable prefix: {bag.describe_prefix(info)}; "
                "play it anyway with --allow-truncated",
                readable=info,
            )
        self.info = info
        self._path = path
        self._pubs = {}
        #: Topics not played because their message type is not installed here.
        self.skipped_topics: list[str] = []
        for topic in info.topics:
            if topic.message_count == 0 or not options.plays(topic.name):
                continue
            try:
                message_type = message_class(topic.type)
            except (ImportError, AttributeError, ValueError, bag.BagError):
                self.skipped_topics.append(topic.name)
                print(
                    f"play: warning: skipping {topic.name} ({topic.message_count} messages): its type "
                    f"{topic.type or '(none)'} is not installed here",
                    file=sys.stderr,
                )
                continue
            self._pubs[topic.name] = self.create_publisher(
                message_type, topic.name, _qos(topic.offered_qos_profiles)
            )
        if not self._pubs:
            raise bag.EmptyBagError(f"bag {path} has no messages on the topics selected for playing")
        self._clock_publisher = None
        if clock_hz > 0 or (self._lockstep and CLOCK_TOPIC not in self._pubs):
            self._clock_publisher = self.create_publisher(Clock, CLOCK_TOPIC, 10)
        self.published = 0
        self.skipped_gaps = 0
        self._next_clock = 0.0
        self._next_progress = 0.0
        self._status = "R"
        self._playing: Iterator[float] | None = None

    def _on_set(self, parameters):
        for parameter in parameters:
            if parameter.name == "rate":
                reason = rate_problem(parameter.value)
                if reason:
                    return refuse(reason)
        return accept()

    def _post_set(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name == "rate":
                self._rate = float(parameter.value)
                if self._playback is not None:
                    self._playback.set_rate(self._rate, time.monotonic_ns())

    # ----------------------------------------------------------------------------------------

    # The playback is a generator that yields how long (s) the executor may spin before it
    # goes on: the node's cooperative step (:meth:`step`) advances it, so the player shares
    # its thread with the executor's other nodes and never blocks them.

    def step(self) -> float | None:
        """The cooperative step (:data:`acld_ros.spin.Step`): play on; None once played."""
        if self._playing is None:
            self._playing = self._play()
        try:
            return next(self._playing)
        except StopIteration:
            return None

    def _wait_for_discovery(self) -> Iterator[float]:
        """Until every subscriber the graph lists is matched and the counts are stable for
        DISCOVERY_SETTLE_S (at most DISCOVERY_TIMEOUT_S)."""
        start = time.monotonic()
        last, stable_since = None, start
        while time.monotonic() - start < DISCOVERY_TIMEOUT_S:
            yield 0.05
            counts = tuple(
                (publisher.get_subscription_count(), self.count_subscribers(topic))
                for topic, publisher in self._pubs.items()
            )
            if counts != last:
                last, stable_since = counts, time.monotonic()
            matched = all(have >= listed for have, listed in counts)
            if matched and time.monotonic() - stable_since >= DISCOVERY_SETTLE_S:
                return

    def _sleep(self, seconds: float, bag_now=None) -> Iterator[float]:
        """Let the executor spin for ``seconds`` (parameter services, /clock, progress line)."""
        deadline = time.monotonic() + seconds
        while True:
            self._tick(bag_now)
            left = deadline - time.monotonic()
            if left <= 0:
                return
            yield min(left, 0.02 if self._clock_publisher else 0.05)

    def _acked(self, publishers, timeout_s: float | None) -> Iterator[float]:
        """Until every subscriber acknowledged what ``publishers`` sent (at most ``timeout_s``,
        None: no limit), in short blocking waits with an executor turn between two."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        for publisher in publishers:
            while not publisher.wait_for_all_acked(Duration(nanoseconds=ACK_WAIT_NS)):
                if deadline is not None and time.monotonic() >= deadline:
                    return
                yield 0.0

    def _tick(self, bag_now) -> None:
        """/clock at clock_hz and the progress line, from the playback time ``bag_now()`` (ns)."""
        if bag_now is None:
            return
        now = time.monotonic()
        if self.options.clock_hz > 0 and now >= self._next_clock:
            self._next_clock = max(self._next_clock + 1.0 / self.options.clock_hz, now)
            self._publish_clock(bag_now())
        if self.options.progress and now >= self._next_progress:
            self._next_progress = now + PROGRESS_PERIOD_S
            self._print_progress(bag_now())

    def _publish_clock(self, stamp_ns: int) -> None:
        self._clock_publisher.publish(Clock(clock=ns_to_stamp(int(stamp_ns))))

    def _print_progress(self, stamp_ns: int) -> None:
        """rosbag2's progress line: bag time, time into the bag / its duration, status."""
        elapsed = (stamp_ns - self.info.start_ns) / 1e9
        print(
            f" Bag Time {stamp_ns / 1e9:13.6f}  Duration {elapsed:.6f}/{self.info.duration_ns / 1e9:.6f} "
            f"[{self._status}] \r",
            end="",
            flush=True,
        )

    def _play(self) -> Iterator[float]:
        yield from self._wait_for_discovery()
        options = self.options
        first_ns, _ = options.window(self.info.start_ns)
        while True:
            if options.delay_s > 0:
                self._status = "D"
                yield from self._sleep(options.delay_s, lambda: first_ns)
                self._status = "R"
            yield from self._play_once(first_ns)
            if not options.loop:
                break
        timeout_ms = options.wait_for_all_acked_ms
        yield from self._acked(
            self._pubs.values(), None if timeout_ms == 0 else (timeout_ms if timeout_ms > 0 else 2000) * 1e-3
        )
        if options.progress:
            print()
        print(f"played {self.published} messages from {self._path}", file=sys.stderr)

    def _play_once(self, first_ns: int) -> Iterator[float]:
        options = self.options
        _, last_ns = options.window(self.info.start_ns)
        clock = self._playback = PlaybackClock(first_ns, self._rate, time.monotonic_ns(), options.max_gap_s)

        def bag_now() -> int:
            return clock.bag_now(time.monotonic_ns())

        reader = bag.BagReader(self._path, allow_truncated=options.allow_truncated)
        for message in reader.messages(self._pubs):
            if message.log_time_ns < first_ns:
                continue
            if last_ns is not None and message.log_time_ns > last_ns:
                break
            publisher = self._pubs[message.topic]
            if self._lockstep:
                if self._clock_publisher is not None and message.topic != CLOCK_TOPIC:
                    self._publish_clock(message.publish_time_ns)
                publisher.publish(message.data)
                if (self.published + 1) % ACK_EVERY == 0:
                    # Pace to what the graph has taken, on every topic: a writer's history
                    # holds at most 2 * ACK_EVERY messages per topic.
                    yield from self._acked(self._pubs.values(), 10.0)
                if options.progress:
                    self._tick(lambda m=message: m.log_time_ns)
            else:
                gap_ns = clock.skip_gap(message.log_time_ns, time.monotonic_ns())
                if gap_ns:
                    print(
                        f"play: skipping a gap of {gap_ns / 1e9:.3f} s in the recording before bag time "
                        f"{message.log_time_ns / 1e9:.6f} s (max gap {options.max_gap_s:g} s)",
                        file=sys.stderr,
                    )
                    self.skipped_gaps += 1
                # Sleep in short turns: a change of ``rate`` while waiting applies at once.
                wait_s = clock.wait_s(message.log_time_ns, time.monotonic_ns())
                if wait_s <= 0:
                    self._tick(bag_now)
                while wait_s > 0:
                    yield from self._sleep(min(wait_s, WAIT_TURN_S), bag_now)
                    wait_s = clock.wait_s(message.log_time_ns, time.monotonic_ns())
                publisher.publish(message.data)
            self.published += 1
        self._playback = None


def main(args: list[str] | None = None) -> int:
    """The player node with its ROS parameters (``--ros-args -p bag:=BAG -p rate:=2.0``)."""
    return run_node(PlayerNode, list(sys.argv if args is None else args))


if __name__ == "__main__":
    sys.exit(main())
