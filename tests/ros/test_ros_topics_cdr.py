"""The CDR readers of acld_ros.topics against rclpy's own serialization, both byte orders.

The beam and the speaker take their sample-path inputs raw and read them with these, so every
number must be the one rclpy's deserialization gives, bit for bit.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pytestmark = pytest.mark.ros

pytest.importorskip("rclpy")

from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from acld_ros.topics import CdrError, cdr_time_ns, cdr_vector3_stamped, stamp_to_ns  # noqa: E402


def _vector3_stamped(sec: int, nanosec: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    msg = Vector3Stamped()
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
    return serialize_message(msg)


def _big_endian_vector3_stamped(sec: int, nanosec: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """The same message as a big-endian writer sends it (rclpy writes little endian only)."""
    name = frame_id.encode() + b"\0"
    body = struct.pack(">iII", sec, nanosec, len(name)) + name
    body += b"\0" * (-len(body) % 8)
    return b"\x00\x00\x00\x00" + body + struct.pack(">ddd", x, y, z)


FRAME_IDS = ["", "a", "ab", "abc", "laser", "tip_frame_0123456"]


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_vector3_stamped_matches_deserialization(frame_id: str) -> None:
    rng = np.random.default_rng(13)
    for _ in range(50):
        sec = int(rng.integers(-(2**31), 2**31))
        nanosec = int(rng.integers(0, 10**9))
        x, y, z = (float(v) for v in rng.normal(scale=1e3, size=3))
        data = _vector3_stamped(sec, nanosec, frame_id, x, y, z)
        reference = deserialize_message(data, Vector3Stamped)
        stamp_ns, rx, ry, rz = cdr_vector3_stamped(data)
        assert stamp_ns == stamp_to_ns(reference.header.stamp)
        assert (rx, ry, rz) == (reference.vector.x, reference.vector.y, reference.vector.z)
        assert (rx, ry, rz) == (x, y, z)


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_vector3_stamped_big_endian(frame_id: str) -> None:
    data = _big_endian_vector3_stamped(7, 123456789, frame_id, -1.5, 0.25, 3e-9)
    assert cdr_vector3_stamped(data) == (7_123_456_789, -1.5, 0.25, 3e-9)


def test_vector3_stamped_special_values_pass_through() -> None:
    """NaN and infinities reach the beam's guards unchanged (it refuses and counts them)."""
    stamp_ns, x, y, z = cdr_vector3_stamped(_vector3_stamped(1, 2, "", math.nan, math.inf, -math.inf))
    assert stamp_ns == 1_000_000_002
    assert math.isnan(x) and y == math.inf and z == -math.inf


def test_clock_matches_deserialization() -> None:
    for sec, nanosec in [(0, 0), (0, 5_000_000), (12, 999_999_999), (2**31 - 1, 1)]:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nanosec
        data = serialize_message(msg)
        assert cdr_time_ns(data) == stamp_to_ns(deserialize_message(data, Clock).clock)
    assert cdr_time_ns(b"\x00\x00\x00\x00" + struct.pack(">iI", 3, 4)) == 3_000_000_004


def test_short_data_is_refused() -> None:
    data = _vector3_stamped(1, 2, "frame", 1.0, 2.0, 3.0)
    for length in (0, 8, 15, len(data) - 1):
        with pytest.raises(CdrError):
            cdr_vector3_stamped(data[:length])
    with pytest.raises(CdrError):
        cdr_time_ns(b"\x00\x01\x00\x00\x01\x00")
