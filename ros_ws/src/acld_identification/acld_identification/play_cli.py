"""The player's command line: ``ros2 bag play BAG`` and ``ros2 run acld_identification play
BAG`` (the same options), or the player node alone with its ROS parameters (``play --ros-args
-p bag:=BAG``). The player node is imported only by the verbs that start it (it needs rclpy)."""

from __future__ import annotations

import argparse
import os
import sys

import acld_bag as bag
from acld_bag.errors import BagError
from acld_bag.options import (
    add_bag_arguments,
    add_topic_list,
    add_topic_regex,
    not_negative_float,
    not_negative_int,
    positive_float,
    remap_rule,
)
from acld_identification.playback import DEFAULT_MAX_GAP_S, PlayOptions

#: ``ros2 bag play``'s one-line description (rosbag2's).
PLAY_HELP = "Play back ROS data from a bag"
#: rosbag2's default ``--clock`` rate when the flag is given without a value, Hz.
DEFAULT_CLOCK_HZ = 40.0


def add_play_arguments(parser: argparse.ArgumentParser) -> None:
    """rosbag2's play options that the testbed's player implements, and its extensions."""
    add_bag_arguments(parser, "Bag to open")
    parser.add_argument(
        "-r",
        "--rate",
        type=positive_float,
        default=1.0,
        help="rate at which to play back messages. Valid range > 0.0.",
    )
    add_topic_list(parser, "--topics", "topic", "Space-delimited list of topics to play.")
    add_topic_regex(parser, ("-e", "--regex"), "Play only topics matches with regular expression.")
    add_topic_regex(parser, ("-x", "--exclude-regex"), "regular expressions to exclude topics from replay.")
    add_topic_list(parser, "--exclude-topics", "topic", "Space-delimited list of topics not to play.")
    parser.add_argument(
        "-l",
        "--loop",
        action="store_true",
        help="enables loop playback when playing a bagfile: it starts back at the beginning on "
        "reaching the end and plays indefinitely.",
    )
    parser.add_argument(
        "--remap",
        "-m",
        default=[],
        nargs="+",
        type=remap_rule,
        help='list of topics to be remapped: in the form "old_topic1:=new_topic1 '
        'old_topic2:=new_topic2 etc." ',
    )
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument(
        "--clock",
        type=positive_float,
        nargs="?",
        const=DEFAULT_CLOCK_HZ,
        default=0,
        metavar="CLOCK",
        help="Publish to /clock at a specific frequency in Hz, to act as a ROS Time Source. Value "
        "must be positive. Defaults to not publishing. If specified, /clock topic in the bag "
        "file is excluded to publish.",
    )
    clock.add_argument(
        "--lockstep",
        action="store_true",
        help="(testbed) play as fast as the subscribers acknowledge: messages back to back, "
        "paced by reliable acknowledgements, /clock published from the recorded stamps before "
        "each message; --rate does not apply.",
    )
    parser.add_argument(
        "-d",
        "--delay",
        type=positive_float,
        default=None,
        help="Sleep duration before play (each loop), in seconds. Negative durations invalid.",
    )
    parser.add_argument(
        "--playback-duration",
        type=float,
        default=-1.0,
        help="Playback duration, in seconds. Negative durations mark an infinite playback. "
        "Default is %(default)d.",
    )
    parser.add_argument(
        "--start-offset",
        type=not_negative_float,
        default=0.0,
        help="Start the playback player this many seconds into the bag file.",
    )
    parser.add_argument(
        "--wait-for-all-acked",
        type=not_negative_int,
        default=-1,
        metavar="TIMEOUT",
        help="Wait until all published messages are acknowledged by all subscribers or until the "
        "timeout elapses in millisecond before play is terminated. 0 means wait forever. Note "
        "that this option is valid only if the publisher's QOS profile is RELIABLE.",
    )
    parser.add_argument(
        "--allow-truncated",
        action="store_true",
        help="(testbed) play the readable prefix of a recording that was not finalized",
    )
    parser.add_argument(
        "--progress-bar",
        action="store_true",
        help="(testbed) print the progress line even when the output is not a terminal",
    )
    parser.add_argument(
        "--max-gap",
        type=not_negative_float,
        default=None,
        metavar="S",
        help="(testbed) report and skip a gap longer than S seconds between two recorded messages "
        f"instead of waiting through it (default {DEFAULT_MAX_GAP_S:g}; 0: wait through every gap)",
    )


def play(args: argparse.Namespace) -> int:
    """Run ``ros2 bag play`` for parsed arguments (see :func:`add_play_arguments`)."""
    from acld_identification.player_node import PlayerNode
    from acld_ros.spin import run_node

    options = PlayOptions(
        rate=args.rate,
        clock_hz=float(args.clock or 0.0),
        lockstep=args.lockstep,
        loop=args.loop,
        topics=tuple(args.topics),
        regex=args.regex,
        exclude_regex=args.exclude_regex,
        exclude_topics=tuple(args.exclude_topics),
        delay_s=args.delay or 0.0,
        start_offset_s=args.start_offset,
        playback_duration_s=args.playback_duration,
        wait_for_all_acked_ms=args.wait_for_all_acked,
        allow_truncated=args.allow_truncated,
        progress=args.progress_bar or sys.stdout.isatty(),
        **({} if args.max_gap is None else {"max_gap_s": args.max_gap}),
    )
    try:
        for line in bag.type_disagreements(bag.read_info(args.bag_path)):
            print(f"[WARN] [ros2bag]: {line}", file=sys.stderr)
    except BagError:
        pass  # the player refuses such a bag itself, with its own line
    ros_args = ["ros2-bag-play"]
    if args.remap:
        ros_args += ["--ros-args", *[item for rule in args.remap for item in ("--remap", rule)]]
    return run_node(lambda: PlayerNode(args.bag_path, options=options), ros_args)


def _ros_args_only(argv: list[str]) -> bool:
    return bool(argv) and argv[0] == "--ros-args"


def play_entry(args: list[str] | None = None) -> int:
    """The ``play`` executable: ``play BAG [options]`` as ``ros2 bag play``, or the player node
    alone with its ROS parameters (``play --ros-args -p bag:=BAG -p rate:=2.0``)."""
    argv = list(sys.argv if args is None else args)
    if _ros_args_only(argv[1:]):
        from acld_identification.player_node import PlayerNode
        from acld_ros.spin import run_node

        return run_node(PlayerNode, argv)
    parser = argparse.ArgumentParser(prog=os.path.basename(argv[0]) or "play", description=PLAY_HELP)
    add_play_arguments(parser)
    return play(parser.parse_args(argv[1:]))
