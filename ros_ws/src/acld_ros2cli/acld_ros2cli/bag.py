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

Also runnable as ``python -m acld_ros2cli.bag record|play|info|reindex ...``; the player and
recorder nodes are imported only by the verbs that start them (they need rclpy). The player's
options are :mod:`acld_identification.play_cli`'s, shared with ``ros2 run acld_identification
play``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

import acld_bag as bag
from acld_bag import reindex as bag_reindex
from acld_bag.errors import BagError
from acld_bag.options import (
    STORAGE_IDS,
    add_bag_arguments,
    add_topic_list,
    add_topic_regex,
    not_negative_int,
    print_error,
)
from acld_identification.play_cli import PLAY_HELP, add_play_arguments, play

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
    add_topic_list(topics, "--topics", "Topic", "Space-delimited list of topics to record.")
    parser.add_argument("-a", "--all", action="store_true", help="Record all topics (Exclude hidden topic).")
    parser.add_argument("--all-topics", action="store_true", help="Record all topics (Exclude hidden topic).")
    add_topic_regex(
        parser,
        ("-e", "--regex"),
        "Record only topics containing provided regular expression. Note: --all or "
        "--all-topics will override --regex.",
    )
    add_topic_regex(
        parser,
        ("-x", "--exclude-regex"),
        "Exclude topics containing provided regular expression. Works on top of --all, "
        "--all-topics, --topics or --regex. (-x: the Humble and Iron spelling)",
    )
    add_topic_list(
        parser,
        "--exclude-topics",
        "Topic",
        "Space-delimited list of topics not being recorded. Works on top of --all, "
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
    "play": (PLAY_HELP, add_play_arguments, play),
    "info": ("Print information about a bag to the screen", add_info_arguments, info),
    "reindex": ("Reconstruct metadata file for a bag", add_reindex_arguments, reindex),
}


def verb_parser(verb: str, prog: str | None = None) -> argparse.ArgumentParser:
    text, add_arguments, _run = VERBS[verb]
    parser = argparse.ArgumentParser(prog=prog or f"ros2 bag {verb}", description=text)
    add_arguments(parser)
    return parser


def add_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 bag``'s verbs."""
    parsers = verbs.add_parser("bag", help=text).add_subparsers(dest="bag_verb", required=True)
    for name, (verb_text, add_verb_arguments, _run) in VERBS.items():
        add_verb_arguments(parsers.add_parser(name, help=verb_text, description=verb_text))


def cmd_bag(args: argparse.Namespace) -> int:
    return int(VERBS[args.bag_verb][2](args))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in VERBS:
        print("usage: python -m acld_ros2cli.bag {record,play,info,reindex} ...", file=sys.stderr)
        return 2
    return VERBS[argv[0]][2](verb_parser(argv[0]).parse_args(argv[1:]))


if __name__ == "__main__":
    sys.exit(main())
