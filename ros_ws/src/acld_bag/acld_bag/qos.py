"""Offered QoS profiles as plain data, in the form rosbag2 (metadata version 9) stores them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import yaml

# --------------------------------------------------------------------------------------------
# QoS profiles as plain data


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize offered QoS profiles (rosbag2 v9 style dicts) as the YAML string of a channel."""
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip()


def qos_profile(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = 0,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) stores it.

    Durations of 0 ns mean "infinite", written as rosbag2 does (sec 2147483647, nsec 4294967295).
    """

    def duration(ns: int) -> dict[str, int]:
        if ns <= 0 or ns >= 2**63 - 1:
            return {"sec": 2147483647, "nsec": 4294967295}
        return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}

    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": duration(deadline_ns),
        "lifespan": duration(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": False,
    }
