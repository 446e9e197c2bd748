"""What a player decides, without ROS: which topics, which stretch of the bag, and when each message goes.

:class:`PlayOptions` is what ``ros2 bag play`` was asked (rosbag2's options and the testbed's);
:class:`PlaybackClock` maps the monotonic clock to bag time at the playback factor, keeps that
map continuous when the factor changes while playing, and skips a gap in the recording that is
longer than ``max_gap_s`` instead of waiting through it. ``player_node`` only wires these to
rclpy: parameters, publishers, /clock and the executor it sleeps in.

Times are integer nanoseconds (bag time is a message's log time; wall time is
``time.monotonic_ns()``); waits are returned in seconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from acld_core.contract import CLOCK_TOPIC
from acld_core.parameters import BOOL, DOUBLE, STRING, ParameterSpec

#: In lockstep, wait for the subscribers' acknowledgements after this many messages.
ACK_EVERY = 500
#: Highest playback factor and /clock rate (Hz) the player takes.
MAX_RATE = 1e6
MAX_CLOCK_HZ = 1e4
#: Default longest gap between two recorded messages that is waited through, s.
DEFAULT_MAX_GAP_S = 10.0

#: The node form's parameters (``ros2 bag play`` gives them their values from its options).
PLAYER_PARAMETERS = (
    ParameterSpec("bag", "", STRING, "bag directory to play"),
    ParameterSpec(
        "rate", 1.0, DOUBLE, "playback speed factor (1 = recorded; > 0)", 0.0, MAX_RATE, runtime=True
    ),
    ParameterSpec(
        "lockstep",
        False,
        BOOL,
        "play as fast as the subscribers acknowledge, /clock from the recorded stamps",
    ),
    ParameterSpec(
        "clock_hz",
        0.0,
        DOUBLE,
        "publish /clock at this rate from the playback time, Hz (0: off)",
        0.0,
        MAX_CLOCK_HZ,
    ),
)
PLAYER_SPECS = {spec.name: spec for spec in PLAYER_PARAMETERS}


def rate_problem(rate: object) -> str | None:
    """None for a usable playback factor, else the reason to refuse it.

    Parameters
    ----------
    rate : object
        A candidate playback factor (dimensionless, > 0, at most :data:`MAX_RATE`).

    Returns
    -------
    str or None
        One line naming the problem, or None.
    """
    reason = PLAYER_SPECS["rate"].check(rate)
    if reason is None and float(rate) <= 0:  # type: ignore[arg-type]
        reason = f"rate must be a positive factor, got {rate}"
    return reason


def start_problem(rate: float, clock_hz: float, lockstep: bool) -> str | None:
    """None when the player can start with these values, else the one line that refuses them.

    Parameters
    ----------
    rate : float
        Playback factor (dimensionless).
    clock_hz : float
        Rate of the /clock the player publishes from the playback time, Hz (0: none).
    lockstep : bool
        Whether the bag is played paced by acknowledgements.

    Returns
    -------
    str or None
        The reason, or None.
    """
    for reason in (rate_problem(rate), PLAYER_SPECS["clock_hz"].check(clock_hz)):
        if reason:
            return reason
    if lockstep and clock_hz > 0:
        return "lockstep publishes /clock from the recorded stamps; clock_hz must be 0 with it"
    return None


@dataclass(frozen=True)
class PlayOptions:
    """What ``ros2 bag play`` was asked (rosbag2's play options and the testbed's).

    Attributes
    ----------
    rate : float
        Playback speed factor (> 0); not used in lockstep.
    clock_hz : float
        Publish /clock at this rate from the playback time, Hz; 0: no /clock (the bag's own
        /clock is excluded when > 0).
    lockstep : bool
        Back to back, paced by acknowledgements, /clock from the recorded stamps.
    loop : bool
        Start again at the end, until stopped.
    topics, exclude_topics : tuple of str
        Only these topics (all when empty); never these.
    regex, exclude_regex : str
        Only topics with a match of ``regex`` (when given); none with a match of ``exclude_regex``.
    delay_s : float
        Sleep before playing (each loop), s.
    start_offset_s : float
        Start this far into the bag, s.
    playback_duration_s : float
        Stop after this much bag time, s; negative: to the end.
    wait_for_all_acked_ms : int
        At the end, wait this long for every subscriber's acknowledgement, ms (0: forever;
        negative: the default of 2 s).
    allow_truncated : bool
        Play the readable prefix of a bag that was not finalized.
    progress : bool
        Print rosbag2's progress line (``Bag Time ... Duration ...``) on stdout.
    max_gap_s : float
        A gap between two recorded messages longer than this (bag time, s) is reported and
        skipped; 0: every gap is waited through. Not used in lockstep (nothing is waited for).
    """

    rate: float = 1.0
    clock_hz: float = 0.0
    lockstep: bool = False
    loop: bool = False
    topics: tuple[str, ...] = ()
    regex: str = ""
    exclude_regex: str = ""
    exclude_topics: tuple[str, ...] = ()
    delay_s: float = 0.0
    start_offset_s: float = 0.0
    playback_duration_s: float = -1.0
    wait_for_all_acked_ms: int = -1
    allow_truncated: bool = False
    progress: bool = False
    max_gap_s: float = DEFAULT_MAX_GAP_S

    def plays(self, topic: str) -> bool:
        """True when ``topic`` is to be played."""
        if self.topics and topic not in self.topics:
            return False
        if self.regex and not re.search(self.regex, topic):
            return False
        if topic in self.exclude_topics or (self.exclude_regex and re.search(self.exclude_regex, topic)):
            return False
        return not (self.clock_hz > 0 and topic == CLOCK_TOPIC)

    def window(self, bag_start_ns: int) -> tuple[int, int | None]:
        """The stretch of bag time played: first and last log time, ns (last None: to the end).

        Parameters
        ----------
        bag_start_ns : int
            Log time of the bag's first message, ns.

        Returns
        -------
        tuple of int and int or None
            ``start_offset_s`` into the bag, and ``playback_duration_s`` after that.
        """
        first_ns = bag_start_ns + int(self.start_offset_s * 1e9)
        last_ns = first_ns + int(self.playback_duration_s * 1e9) if self.playback_duration_s >= 0 else None
        return first_ns, last_ns


class PlaybackClock:
    """Bag time from wall time at a playback factor, continuous across changes of the factor.

    Parameters
    ----------
    first_ns : int
        Bag time at ``now_ns``, ns.
    rate : float
        Playback factor (> 0): bag seconds per wall second.
    now_ns : int
        Wall time (monotonic) at which playing starts, ns.
    max_gap_s : float
        A gap between two consecutive messages longer than this, s of bag time, is skipped
        (:meth:`skip_gap`); 0: none is.
    """

    def __init__(self, first_ns: int, rate: float, now_ns: int, max_gap_s: float = DEFAULT_MAX_GAP_S):
        self.rate = float(rate)
        self.max_gap_s = float(max_gap_s)
        self._anchor_bag_ns = int(first_ns)
        self._anchor_wall_ns = int(now_ns)
        self._previous_ns: int | None = None

    def bag_now(self, now_ns: int) -> int:
        """Bag time (ns) at wall time ``now_ns`` (ns)."""
        return self._anchor_bag_ns + int((now_ns - self._anchor_wall_ns) * self.rate)

    def set_rate(self, rate: float, now_ns: int) -> None:
        """Play at ``rate`` from wall time ``now_ns`` (ns) on; bag time does not jump."""
        self._anchor_bag_ns, self._anchor_wall_ns = self.bag_now(now_ns), int(now_ns)
        self.rate = float(rate)

    def skip_gap(self, log_time_ns: int, now_ns: int) -> int:
        """Take the next message's log time (ns); when the gap before it is longer than
        ``max_gap_s``, bag time jumps to it at ``now_ns`` and the gap (ns) is returned, else 0."""
        gap_ns = 0 if self._previous_ns is None else log_time_ns - self._previous_ns
        self._previous_ns = log_time_ns
        if self.max_gap_s > 0 and gap_ns > self.max_gap_s * 1e9:
            self._anchor_bag_ns, self._anchor_wall_ns = int(log_time_ns), int(now_ns)
            return gap_ns
        return 0

    def wait_s(self, log_time_ns: int, now_ns: int) -> float:
        """Wall time until the message recorded at ``log_time_ns`` (ns) is due, s (<= 0: due)."""
        return (log_time_ns - self.bag_now(now_ns)) / self.rate / 1e9
