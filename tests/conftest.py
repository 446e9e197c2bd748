"""Shared fixtures for the ACLD testbed suite.

Core tests import the packages straight from ``ros_ws/src``. Tests that start nodes run the
installed executables (``make test`` builds the workspace first) on a ROS domain chosen at
random for this session and locked against other sessions on the host, with discovery kept
on the local host, and every process they start is stopped by the ``launch`` fixture even
when the test fails.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(path.parent.name for path in (ROOT / "ros_ws" / "src").glob("*/package.xml"))
for _package in PACKAGES:
    _source = str(ROOT / "ros_ws" / "src" / _package)
    if _source not in sys.path:
        sys.path.insert(0, _source)


from acld_core.domains import claim_domain, domains_from_environment  # noqa: E402

# Isolation must be in place before any rclpy.init() in this process or its children.
# The claim is held (by this module) for the whole session.
_DOMAIN = claim_domain(domains_from_environment())
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN.domain)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402
from hypothesis.database import DirectoryBasedExampleDatabase  # noqa: E402
from support import Launcher, RosProbe  # noqa: E402

# Property tests draw the same examples on every run (seeded by --hypothesis-seed in
# pyproject.toml), after replaying the failing examples kept in the committed example database.
settings.register_profile(
    "acld",
    database=DirectoryBasedExampleDatabase(str(ROOT / "tests" / "hypothesis-examples")),
    print_blob=True,
)
settings.load_profile(os.environ.get("ACLD_HYPOTHESIS_PROFILE", "acld"))


def pytest_collection_modifyitems(config, items):
    """Process tests are not rerun: a test that fails one run in ten has a race to find.

    ``ACLD_TEST_RERUNS=N`` reruns failing process tests N times, for diagnosing a suspected
    race locally (the rerun count is reported); CI and ``make test`` run with none.
    """
    reruns = int(os.environ.get("ACLD_TEST_RERUNS", "0"))
    if reruns <= 0:
        return
    for item in items:
        if "launch" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.flaky(reruns=reruns, reruns_delay=1))


@pytest.fixture
def launch(tmp_path):
    """Start processes (``launch(["ros2", "run", ...], name="beam")``); all stopped at teardown."""
    launcher = Launcher(tmp_path / "logs")
    try:
        yield launcher
    finally:
        launcher.stop_all()


@pytest.fixture
def ros():
    """An rclpy context with one probe node for publishing, subscribing and calling services."""
    probe = RosProbe()
    try:
        yield probe
    finally:
        probe.close()
