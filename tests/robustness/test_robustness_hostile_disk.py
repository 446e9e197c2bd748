"""The recorder on a full disk (issue 16): it stops, keeps what is on disk, and says so once.

A tmpfs of 192 KiB stands for the full disk (mounting one needs root; the test is skipped
otherwise). The recorder records a beam excited by white speaker force until a write fails;
it must then exit with code 1 and one line naming the cause, and the bag must stay readable
up to its last complete chunk (the reader never sees more than the recorder wrote, plus
the message whose write failed).
"""

from __future__ import annotations

import re
import subprocess

import pytest
from robustness_graph import start

import acld_bag as bag


@pytest.fixture
def small_disk(tmp_path):
    mount_point = tmp_path / "disk"
    mount_point.mkdir()
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=192k,mode=0700", "tmpfs", str(mount_point)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if result.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {result.stderr.strip()}")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "-l", str(mount_point)], capture_output=True, timeout=30)


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_recorder_on_a_full_disk_stops_keeps_what_is_written_and_exits_with_one_line(launch, small_disk):
    start(launch, "speaker", signal="white", amplitude_n=0.01, seed=3)
    start(launch, "beam", seed=3)
    output = small_disk / "session"
    recorder = start(launch, "record", output=str(output))
    code = recorder.wait(180.0)
    assert code == 1, f"recorder exit code {code}:\n{launch.logs()}"
    text = recorder.output()
    assert "Traceback" not in text, text
    errors = [line for line in text.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, text
    line = errors[0]
    assert line.startswith("error: recording to ") and "No space left on device" in line, line
    stopped_at = int(re.search(r"stopped at message (\d+), whose write failed", line).group(1))
    reader = bag.BagReader(output, allow_truncated=True)
    readable = sum(1 for _ in reader.messages())
    # The message whose write failed is the last one that can be in the bag (its chunk may
    # have fitted): never more are readable than the line says.
    assert 0 < readable <= stopped_at, (readable, stopped_at, line)
    assert f"readable: {readable} messages" in line or f"finalized ({readable} messages" in line, line
