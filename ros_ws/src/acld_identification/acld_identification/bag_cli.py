"""The ``ros2 bag`` verbs of the fallback ``ros2`` command: record, play, info, reindex.

The options, their defaults and their meaning are rosbag2's (Jazzy), for the subset the testbed
implements; anything else is refused as argparse refuses it (usage, one error line, exit 2)::

    ros2 bag record [-o NAME] [-s mcap] (-a | --topics T [T ...] | -e REGEX | T [T ...])
                    [--exclude-regex REGEX] [--exclude-topics T [T ...]] [--use-sim-time]
                    [-b BYTES] [-d SECONDS] [--node-name NAME] [--custom-data KEY=VALUE ...]
    ros2 bag play BAG [-r RATE] [--clock [HZ]] [-l] [--start-offset S] [--topics T [T ...]]
                  [-e REGEX] [-x REGEX] [--remap OLD:=NEW ...] [-d DELAY] [--lockstep]
    ros2 bag info BAG [-s mcap] [-t]
    ros2 bag reindex BAG [-s mcap]

Testbed extensions: ``play --lockstep`` (publish back to back, paced by the subscribers'
acknowledgements, /clock driven from the recorded stamps), ``play --allow-truncated`` (play the
readable prefix of a recording that was not finalized), ``play --progress-bar`` (the progress
line also when the output is not a terminal), ``record -x`` (the Humble and Iron spelling of
``--exclude-regex``), and ``info`` describing the readable prefix of a bag that was not finalized
(exit code 1).

Also runnable as ``python -m acld_identification.bag_cli record|play|info ...``; the player
and recorder nodes are imported only by the verbs that start them (they need rclpy).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Callable

import acld_bag as bag
from acld_bag import reindex as bag_reindex
from acld_bag.errors import BagError
from acld_identification.playback import DEFAULT_MAX_GAP_S, PlayOptions

#: Storage plugins this implementation has (rosbag2's ``-s`` choices).
STORAGE_IDS = ("mcap",)
#: rosbag2's default ``--clock`` rate when the flag is given without a value, Hz.
DEFAULT_CLOCK_HZ = 40.0


def print_error(text: str) -> str:
    """A ros2bag error line (``[ERROR] [ros2bag]: ...``)."""
    return f"[ERROR] [ros2bag]: {text}"


def number_type(kind: type, low: float, strict: bool, range_message: str) -> Callable[[str], float]:
    """An argparse type: a finite ``kind`` (int or float) above ``low`` (``strict``) or at
    least ``low``, with rosbag2's messages (``{text}`` in ``range_message`` is the input)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{text} is not the valid type ({kind.__name__})") from err
        inside = value > low if strict else value >= low
        if not inside or value == float("inf"):
            raise argparse.ArgumentTypeError(range_message.format(text=text))
        return value

    parse.__name__ = f"{'positive' if strict else 'not_negative'}_{kind.__name__}"
    return parse


#: argparse types: a float > 0 (rosbag2's rule for --rate, --clock and --delay), a float >= 0
#: (--start-offset), an int >= 0.
positive_float = number_type(float, 0.0, True, "{text} is not in the valid range (> 0.0)")
not_negative_float = number_type(float, 0.0, False, "Value {text} is less than zero.")
not_negative_int = number_type(int, 0, False, "Value {text} is less than zero.")


def existing_path(text: str) -> str:
    """argparse type: the bag path must exist (rosbag2's message)."""
    if not os.path.exists(text):
        raise argparse.ArgumentTypeError(f"Bag path '{text}' does not exist!")
    return text


def regex(text: str) -> str:
    try:
        re.compile(text)
    except re.error as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not a valid regular expression: {err}") from err
    return text


def remap_rule(text: str) -> str:
    old, sep, new = text.partition(":=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"remap rule {text!r} is not of the form old_topic:=new_topic")
    return text


# --------------------------------------------------------------------------------------------
# record


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """rosbag2's record options that the testbed's recorder implements."""
    parser.add_argument(
        "-o",
        "--output",
        help="Destination of the bagfile to create, defaults to a timestamped folder in the "
        "current directory.",
    )
    parser.add_argument(
        "-s",
        "--storage",
        default="mcap",
        choices=STORAGE_IDS,
        help="Storage identifier to be used, defaults to '%(default)s'.",
    )
    topics = parser.add_mutually_exclusive_group()
    topics.add_argument(
        "topics_positional",
        type=str,
        default=[],
        metavar="[Topic ...]",
        nargs="*",
        help="Space-delimited list of topics to record. (deprecated)",
    )
    topics.add_argument(
        "--topics",
        type=str,
        default=[],
        metavar="Topic",
        nargs="+",
        help="Space-delimited list of topics to record.",
    )
    parser.add_argument("-a", "--all", action="store_true", help="Record all topics (Exclude hidden topic).")
    parser.add_argument("--all-topics", action="store_true", help="Record all topics (Exclude hidden topic).")
    parser.add_argument(
        "-e",
        "--regex",
        default="",
        type=regex,
        help="Record only topics containing provided regular expression. Note: --all or "
        "--all-topics will override --regex.",
    )
    parser.add_argument(
        "-x",
        "--exclude-regex",
        default="",
        type=regex,
        help="Exclude topics containing provided regular expression. Works on top of --all, "
        "--all-topics, --topics or --regex. (-x: the Humble and Iron spelling)",
    )
    parser.add_argument(
        "--exclude-topics",
        type=str,
        default=[],
        metavar="Topic",
        nargs="+",
        help="Space-delimited list of topics not being recorded. Works on top of --all, "
        "--all-topics, --topics or --regex.",
    )
    parser.add_argument(
        "--include-hidden-topics",
        action="store_true",
        help="Discover and record hidden topics as well. These are topics used internally by "
        "ROS 2 implementation.",
    )
    parser.add_argument(
        "-p",
        "--polling-interval",
        type=not_negative_int,
        default=100,
        help="Time in ms to wait between querying available topics for recording.",
    )
    parser.add_argument(
        "-b",
        "--max-bag-size",
        type=not_negative_int,
        default=0,
        help="Maximum size in bytes before the bagfile will be split. Default: %(default)d, "
        "recording written in single bagfile and splitting is disabled.",
    )
    parser.add_argument(
        "-d",
        "--max-bag-duration",
        type=not_negative_int,
        default=0,
        help="Maximum duration in seconds before the bagfile will be split. Default: "
        "%(default)d, recording written in single bagfile and splitting is disabled. If both "
        "splitting by size and duration are enabled, the bag will split at whichever threshold "
        "is reached first.",
    )
    parser.add_argument(
        "--use-sim-time",
        action="store_true",
        help="Use simulation time for message timestamps by subscribing to the /clock topic. "
        "Until first /clock message is received, no messages will be written to bag.",
    )
    parser.add_argument(
        "--node-name",
        type=str,
        default="rosbag2_recorder",
        help="Specify the recorder node name. Default is %(default)s.",
    )
    parser.add_argument(
        "--custom-data",
        type=str,
        metavar="KEY=VALUE",
        nargs="*",
        help="Space-delimited list of key=value pairs. Store the custom data in metadata under "
        'the "rosbag2_bagfile_information/custom_data".',
    )


def record_problem(args: argparse.Namespace, uri: str) -> str | None:
    """rosbag2's checks of a record command line; the error line, or None."""
    if args.topics_positional:
        args.topics = args.topics_positional
    everything = args.all or args.all_topics
    if not (everything or args.topics or args.regex):
        return print_error(
            "Need to specify at least one option out of --all, --all-topics, --topics or --regex"
        )
    if args.exclude_regex and not (everything or args.regex):
        return print_error("--exclude-regex argument requires either --all, --all-topics or --regex")
    if args.exclude_topics and not (everything or args.regex):
        return print_error("--exclude-topics argument requires either --all, --all-topics or --regex")
    if args.custom_data and not all("=" in pair and pair.split("=", 1)[0] for pair in args.custom_data):
        bad = next(pair for pair in args.custom_data if "=" not in pair or not pair.split("=", 1)[0])
        return print_error(f"--custom-data {bad!r} is not of the form KEY=VALUE")
    if os.path.isdir(uri) or os.path.exists(uri):
        return print_error(f"Output folder '{uri}' already exists.")
    return None


def record(args: argparse.Namespace) -> int:
    """Run ``ros2 bag record`` for parsed arguments (see :func:`add_record_arguments`)."""
    uri = args.output or bag.default_bag_name()
    problem = record_problem(args, uri)
    if problem:
        print(problem, file=sys.stderr)
        return 1
    if args.all or args.all_topics:
        if args.topics:
            print("[WARN] [ros2bag]: --all or --all-topics will override --topics", file=sys.stderr)
        if args.regex:
            print("[WARN] [ros2bag]: --all or --all-topics will override --regex", file=sys.stderr)
    custom_data = dict(pair.split("=", 1) for pair in args.custom_data or [])
    from acld_identification.recorder_node import RecorderNode, RecordSelection
    from acld_ros.spin import run_node

    selection = RecordSelection(
        topics=tuple(args.topics),
        all_topics=bool(args.all or args.all_topics),
        regex=args.regex,
        exclude_regex=args.exclude_regex,
        exclude_topics=tuple(args.exclude_topics),
        include_hidden=args.include_hidden_topics,
        contract=False,
    )
    return run_node(
        lambda: RecorderNode(
            output=uri,
            selection=selection,
            node_name=args.node_name,
            max_bag_size=args.max_bag_size,
            max_bag_duration_s=args.max_bag_duration,
            custom_data=custom_data,
            polling_interval_s=max(args.polling_interval, 10) / 1000.0,
        ),
        ["ros2-bag-record", *(["--ros-args", "-p", "use_sim_time:=true"] if args.use_sim_time else [])],
    )


def add_bag_arguments(parser: argparse.ArgumentParser, text: str) -> None:
    """The bag path and rosbag2's ``-s/--storage`` of the verbs that open a bag."""
    parser.add_argument("bag_path", type=existing_path, help=text)
    parser.add_argument(
        "-s",
        "--storage",
        default="",
        choices=STORAGE_IDS,
        help="Storage implementation of bag. By default attempts to detect automatically - use "
        "this argument to override.",
    )


# --------------------------------------------------------------------------------------------
# play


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
    parser.add_argument(
        "--topics",
        type=str,
        default=[],
        metavar="topic",
        nargs="+",
        help="Space-delimited list of topics to play.",
    )
    parser.add_argument(
        "-e", "--regex", default="", type=regex, help="Play only topics matches with regular expression."
    )
    parser.add_argument(
        "-x",
        "--exclude-regex",
        default="",
        type=regex,
        help="regular expressions to exclude topics from replay.",
    )
    parser.add_argument(
        "--exclude-topics",
        type=str,
        default=[],
        metavar="topic",
        nargs="+",
        help="Space-delimited list of topics not to play.",
    )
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


# --------------------------------------------------------------------------------------------
# info


def add_info_arguments(parser: argparse.ArgumentParser) -> None:
    """rosbag2's info options."""
    add_bag_arguments(parser, "Bag to open")
    parser.add_argument("-t", "--topic-name", action="store_true", help="Only display topic names.")


def info(args: argparse.Namespace) -> int:
    """``ros2 bag info``: rosbag2's layout, read from the MCAP summary.

    Exit code 0 for a complete bag, 1 for one that was not finalized (its readable prefix is
    still described), 2 for an empty or foreign bag.
    """
    try:
        found = bag.read_info(args.bag_path)
    except BagError as err:
        print(f"ros2 bag info: error: {err}", file=sys.stderr)
        return 2
    if args.topic_name:
        for topic in found.topics:
            print(topic.name)
    else:
        print(bag.format_info(found))
    for line in bag.type_disagreements(found):
        print(f"ros2 bag info: warning: {line}", file=sys.stderr)
    if not found.finalized:
        # The readable prefix is shown, but a bag that was not finalized is not a success.
        print(
            f"ros2 bag info: error: bag {args.bag_path} was not finalized: {found.problem}", file=sys.stderr
        )
        return 1
    return 0


def add_reindex_arguments(parser: argparse.ArgumentParser) -> None:
    """rosbag2's reindex options."""
    add_bag_arguments(parser, "Bag to reindex")


def reindex(args: argparse.Namespace) -> int:
    """``ros2 bag reindex``: metadata.yaml and finalized storage files from what the bag holds
    (:mod:`acld_bag.reindex`). Exit code 0, or 2 with one line."""
    try:
        report = bag_reindex.reindex(args.bag_path)
    except BagError as err:
        print(f"ros2 bag reindex: error: {err}", file=sys.stderr)
        return 2
    print(report.summary())
    for name, problem in zip(report.rewritten, report.problems, strict=True):
        print(f"  {name}: {problem}")
    return 0


# --------------------------------------------------------------------------------------------
# command lines

#: verb: (help, add_arguments, run)
VERBS: dict[
    str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {
    "record": ("Record ROS data to a bag", add_record_arguments, record),
    "play": ("Play back ROS data from a bag", add_play_arguments, play),
    "info": ("Print information about a bag to the screen", add_info_arguments, info),
    "reindex": ("Reconstruct metadata file for a bag", add_reindex_arguments, reindex),
}


def verb_parser(verb: str, prog: str | None = None) -> argparse.ArgumentParser:
    text, add_arguments, _run = VERBS[verb]
    parser = argparse.ArgumentParser(prog=prog or f"ros2 bag {verb}", description=text)
    add_arguments(parser)
    return parser


def _ros_args_only(argv: list[str]) -> bool:
    return bool(argv) and argv[0] == "--ros-args"


def record_main(argv: list[str]) -> int:
    """``ros2 bag record ARGS``."""
    return record(verb_parser("record").parse_args(argv))


def play_main(argv: list[str]) -> int:
    """``ros2 bag play ARGS``."""
    return play(verb_parser("play").parse_args(argv))


def info_main(argv: list[str]) -> int:
    """``ros2 bag info ARGS``."""
    return info(verb_parser("info").parse_args(argv))


def play_entry(args: list[str] | None = None) -> int:
    """The ``play`` executable: ``play BAG [options]`` as ``ros2 bag play``, or the player node
    alone with its ROS parameters (``play --ros-args -p bag:=BAG -p rate:=2.0``)."""
    argv = list(sys.argv if args is None else args)
    if _ros_args_only(argv[1:]):
        from acld_identification.player_node import PlayerNode
        from acld_ros.spin import run_node

        return run_node(PlayerNode, argv)
    return play(verb_parser("play", prog=os.path.basename(argv[0]) or "play").parse_args(argv[1:]))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in VERBS:
        print("usage: python -m acld_identification.bag_cli {record,play,info,reindex} ...", file=sys.stderr)
        return 2
    return VERBS[argv[0]][2](verb_parser(argv[0]).parse_args(argv[1:]))


if __name__ == "__main__":
    sys.exit(main())
