"""``ros2 run`` and ``ros2 pkg``: packages and executables from the ament index.

``run`` starts the executable in its own process group tied to this process, forwards
SIGINT, SIGTERM and SIGHUP to it once, and hands it the terminal's foreground."""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_packages_with_prefixes,
)

from acld_bringup.parent_death import tie_to_parent
from acld_ros2cli.command import CommandError


def package_prefix(package: str) -> str:
    try:
        return get_package_prefix(package)
    except PackageNotFoundError as err:
        raise CommandError(f"Package '{package}' not found") from err
    except OSError as err:  # AMENT_PREFIX_PATH unset
        raise CommandError(f"{err}; did you 'source ./activate'?") from err


def executable_paths(package: str) -> list[str]:
    """Every executable file below ``<prefix>/lib/<package>``, as ros2pkg finds them."""
    base = os.path.join(package_prefix(package), "lib", package)
    paths = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for filename in filenames:
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return sorted(paths)


def resolve_executable(package: str, executable: str) -> str:
    """The one executable named ``executable`` of ``package`` (ros2run's rules and messages)."""
    matches = [path for path in executable_paths(package) if os.path.basename(path) == executable]
    if not matches:
        raise CommandError("No executable found")
    if len(matches) > 1:
        raise CommandError("Multiple executables found:\n" + "\n".join(f"- {path}" for path in matches))
    return matches[0]


def cmd_run(args: argparse.Namespace) -> int:
    path = resolve_executable(args.package_name, args.executable_name)
    command = [path, *args.argv]
    if args.prefix:
        command = shlex.split(args.prefix) + command
    parent = os.getpid()

    def own_group_tied_to_parent() -> None:
        # In the child, before exec (this process has no threads): its own process group, so
        # every signal reaches it exactly once, through this process; and death with this
        # process, so no node outlives a killed `ros2 run`.
        os.setpgid(0, 0)
        tie_to_parent(parent, signal.SIGKILL)

    child = subprocess.Popen(command, preexec_fn=own_group_tied_to_parent)
    terminal = _hand_terminal_to(child.pid)

    # SIGINT, SIGTERM and SIGHUP sent to this process (kill PID, or killpg of its group by a
    # supervisor) go on to the child's group once. On a terminal, Ctrl-C goes straight to the
    # child's group, which holds the foreground while it runs, as in a shell's job control.
    def forward(signum, _frame):
        if child.poll() is None:
            try:
                os.killpg(child.pid, signum)
            except ProcessLookupError:
                pass

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, forward)
    try:
        while True:
            try:
                code = child.wait()
                break
            except KeyboardInterrupt:
                continue
    finally:
        if terminal is not None:
            _take_terminal_back(terminal)
    return 128 - code if code < 0 else code


def _hand_terminal_to(pgid: int) -> int | None:
    """Make ``pgid`` the foreground group of our terminal; the terminal fd, or None."""
    try:
        fd = sys.stdin.fileno()
        if not os.isatty(fd) or os.tcgetpgrp(fd) != os.getpgrp():
            return None
        previous = signal.signal(signal.SIGTTOU, signal.SIG_IGN)
        try:
            os.tcsetpgrp(fd, pgid)
        finally:
            signal.signal(signal.SIGTTOU, previous)
        return fd
    except (OSError, ValueError):
        return None


def _take_terminal_back(fd: int) -> None:
    previous = signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    try:
        os.tcsetpgrp(fd, os.getpgrp())
    except OSError:
        pass
    finally:
        signal.signal(signal.SIGTTOU, previous)


def cmd_pkg(args: argparse.Namespace) -> int:
    if args.pkg_verb == "list":
        try:
            packages = get_packages_with_prefixes()
        except OSError as err:
            raise CommandError(f"{err}; did you 'source ./activate'?") from err
        for name in sorted(packages):
            print(name)
    elif args.pkg_verb == "prefix":
        print(package_prefix(args.package_name))
    elif args.pkg_verb == "executables":
        packages = [args.package_name] if args.package_name else sorted(get_packages_with_prefixes())
        for package in packages:
            for path in executable_paths(package):
                print(path if args.full_path else f"{package} {os.path.basename(path)}")
    return 0


def add_run_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 run``'s options."""
    run = verbs.add_parser("run", help=text)
    run.add_argument("--prefix", help="Prefix command, which should go before the executable")
    run.add_argument("package_name", help="Name of the ROS package")
    run.add_argument("executable_name", help="Name of the executable")
    run.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments to the executable")


def add_pkg_arguments(verbs: argparse._SubParsersAction, text: str) -> None:
    """``ros2 pkg``'s verbs."""
    pkg = verbs.add_parser("pkg", help=text).add_subparsers(dest="pkg_verb", required=True)
    pkg.add_parser("list", help="Output a list of available packages")
    prefix = pkg.add_parser("prefix", help="Output the prefix path of a package")
    prefix.add_argument("package_name")
    exe = pkg.add_parser("executables", help="Output a list of package specific executables")
    exe.add_argument("package_name", nargs="?")
    exe.add_argument("--full-path", action="store_true", help="Output the full path of each executable")
