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


#: Longest wait of a probe's teardown for the nodes its test started to leave its graph, s: a
#: node stopped by a signal leaves at once, a SIGKILLed one when its participant's lease expires
#: (5 s in the testbed's Fast DDS profile, 20 s in Fast DDS's default).
PROBE_QUIET_S = 25.0


@pytest.fixture
def ros(request):
    """An rclpy context with one probe node for publishing, subscribing and calling services.

    Its teardown stops the test's processes first (if the test uses ``launch``) and waits until
    the nodes that appeared during the test have left the probe's graph, then destroys it. Fast
    DDS 2.14 can deadlock destroying a participant while it removes a remote one: the destroying
    thread (``DomainParticipant::set_listener``) waits for a discovery callback that waits for a
    lock the destroying thread holds. A process-test loop run hung so for good in the teardown
    after a SIGKILLed recorder's lease expired.
    """
    launcher = request.getfixturevalue("launch") if "launch" in request.fixturenames else None
    probe = RosProbe()
    before = probe.node_names()
    try:
        yield probe
    finally:
        if launcher is not None:
            launcher.stop_all()
        probe.spin_until(lambda: probe.node_names() <= before, PROBE_QUIET_S)
        probe.close()
