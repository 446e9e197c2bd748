"""``ros2 bag info``'s text of a bag (:func:`format_info`), in rosbag2's layout."""

from __future__ import annotations

import datetime
import io

from acld_bag.recording_gaps import GAPS_KEY, MISSING_KEY, TIME_KEY, gaps_from_custom_data
from acld_bag.records import BagInfo


def _info_time(ns: int) -> str:
    """A time point as rosbag2's info prints it: local date and time, then seconds.nanoseconds.

    Integer arithmetic throughout, so the nanoseconds are exact.
    """
    seconds, nanoseconds = divmod(int(ns), 1_000_000_000)
    moment = datetime.datetime.fromtimestamp(seconds).astimezone()
    date = f"{moment:%b} {moment.day:2d} {moment:%Y}"
    return f"{date} {moment:%H:%M:%S}.{nanoseconds:09d} ({seconds}.{nanoseconds:09d})"


def _info_size(n: int) -> str:
    """A byte count as rosbag2's info prints it (B without decimals, then KiB ... TiB)."""
    size, index = float(n), 0
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    while size >= 1024 and index < 4:
        size /= 1024
        index += 1
    return f"{size:.0f} B" if index == 0 else f"{size:.1f} {units[index]}"


def format_info(info: BagInfo) -> str:
    """The bag as ``ros2 bag info`` prints it (rosbag2's layout, times in local time).

    After rosbag2's lines, the testbed adds ``Custom data:`` when the bag has some, ``Gaps:``
    when its recorder found samples missing on the sample grid
    (:mod:`acld_bag.recording_gaps`), and ``Status: NOT FINALIZED`` for the readable
    prefix of a recording that was not finalized. Start and end of a lockstep recording are
    marked as simulated time.
    """
    pad = " " * 19
    files = [p.name for p in (info.storage_files or (info.storage_file,))]
    seconds, nanoseconds = divmod(info.duration_ns, 1_000_000_000)
    out = io.StringIO()
    out.write("\n")
    out.write("Files:             " + f"\n{pad}".join(files) + "\n")
    out.write(f"Bag size:          {_info_size(info.size_bytes)}\n")
    out.write("Storage id:        mcap\n")
    out.write(f"ROS Distro:        {info.ros_distro or 'unknown'}\n")
    out.write(f"Duration:          {seconds}.{nanoseconds:09d}s\n")
    simulated = (
        " (simulated time: the beam's lockstep clock)" if info.custom_data.get(TIME_KEY) == "sim" else ""
    )
    out.write(f"Start:             {_info_time(info.start_ns)}{simulated}\n")
    out.write(f"End:               {_info_time(info.start_ns + info.duration_ns)}{simulated}\n")
    out.write(f"Messages:          {info.message_count}\n")
    lines = [
        f"Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | Serialization Format: cdr"
        for t in info.topics
    ]
    out.write("Topic information: " + f"\n{pad}".join(lines) + "\n")
    out.write("Service:           0\n")
    out.write("Service information: \n")
    shown = {k: v for k, v in info.custom_data.items() if k != GAPS_KEY}
    if shown:
        out.write("Custom data:       " + ", ".join(f"{k}={v}" for k, v in shown.items()) + "\n")
    gaps = gaps_from_custom_data(info.custom_data)
    if gaps:
        listed = [gap.describe() for gap in gaps]
        total = info.custom_data.get(MISSING_KEY, str(sum(g.missing for g in gaps)))
        out.write(f"Gaps:              {total} samples missing: " + f"\n{pad}".join(listed) + "\n")
    if not info.finalized:
        out.write(f"Status:            NOT FINALIZED: {info.problem}; counts are of the readable prefix\n")
    return out.getvalue()
