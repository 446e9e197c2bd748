"""The ``ros2`` command: hands over to the real ros2cli wherever it is importable, else parses
the command line and runs the verb (one module per verb family)."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import signal
import sys
from collections.abc import Sequence

from acld_ros2cli import bag, interface, node, param, run, service, topic
from acld_ros2cli.command import CommandError

VERBS = {
    "run": "Run a package specific executable",
    "pkg": "Various package related sub-commands (list, executables, prefix)",
    "node": "Various node related sub-commands (list, info)",
    "topic": "Various topic related sub-commands (list, echo, hz, info, type, pub)",
    "service": "Various service related sub-commands (list, type, call)",
    "param": "Various param related sub-commands (list, get, set, dump, load, describe)",
    "interface": "Show information about ROS interfaces (list, show)",
    "bag": "Various rosbag related sub-commands (record, play, info, reindex)",
    "security": "Whether the middleware supports DDS-Security (check); sros2 verbs explain why not",
}


def cmd_security(args: argparse.Namespace) -> int:
    from acld_bringup.security import security_main

    return int(security_main(list(args.security_args)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2",
        description=(
            "ros2 is an extensible command-line tool for ROS 2. This is the ACLD testbed's "
            "fallback for installations without ros2cli; it provides the verbs listed below "
            "with the same command lines as the real tool."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Commands:\n"
        + "\n".join(f"  {verb:<9}{text}" for verb, text in VERBS.items())
        + "\n\n  Call `ros2 <command> -h` for more detailed usage.",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="Call `ros2 <command> -h` for more detailed usage.")

    run.add_run_arguments(verbs, VERBS["run"])
    run.add_pkg_arguments(verbs, VERBS["pkg"])
    node.add_arguments(verbs, VERBS["node"])
    topic.add_arguments(verbs, VERBS["topic"])
    service.add_arguments(verbs, VERBS["service"])
    param.add_arguments(verbs, VERBS["param"])
    interface.add_arguments(verbs, VERBS["interface"])
    bag.add_arguments(verbs, VERBS["bag"])
    security = verbs.add_parser("security", help=VERBS["security"], add_help=False)
    security.add_argument("security_args", nargs=argparse.REMAINDER)
    return parser


HANDLERS = {
    "security": cmd_security,
    "run": run.cmd_run,
    "pkg": run.cmd_pkg,
    "node": node.cmd_node,
    "topic": topic.cmd_topic,
    "service": service.cmd_service,
    "param": param.cmd_param,
    "interface": interface.cmd_interface,
    "bag": bag.cmd_bag,
}


def real_ros2cli_available() -> bool:
    return importlib.util.find_spec("ros2cli") is not None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if real_ros2cli_available() and os.environ.get("ACLD_FORCE_FALLBACK_ROS2") != "1":
        from ros2cli.cli import main as real_main

        sys.argv = ["ros2", *argv]
        return int(real_main() or 0)
    if argv[:1] != ["run"] and hasattr(signal, "SIGPIPE"):
        # `ros2 pkg list | head` should end quietly, as the real tool does.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    parser = build_parser()
    if argv[:1] == ["run"]:
        # Everything after PKG EXE belongs to the executable, --ros-args included.
        args = _parse_run(parser, argv)
    else:
        args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    try:
        return HANDLERS[args.verb](args)
    except CommandError as err:
        print(str(err), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _parse_run(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    options, rest = [], argv[1:]
    while rest and rest[0].startswith("-") and rest[0] not in ("--",):
        option = rest.pop(0)
        if option in ("-h", "--help"):
            parser.parse_args(["run", "-h"])
        options.append(option)
        if option == "--prefix" and rest:
            options.append(rest.pop(0))
    if len(rest) < 2:
        parser.parse_args(["run", *options, *rest])  # prints the usage error and exits 2
    namespace = parser.parse_args(["run", *options, rest[0], rest[1]])
    namespace.argv = rest[2:]
    return namespace


if __name__ == "__main__":
    sys.exit(main())
