"""Sections added to the report's Markdown by the modules that make them (no rclpy here)."""

from __future__ import annotations

from collections.abc import Sequence


def insert_section(markdown: str, section: Sequence[str], before: str = "## Results") -> str:
    """``markdown`` with the lines of ``section`` before its heading ``before`` (at the end
    when it has none)."""
    if not section:
        return markdown
    text = "\n".join(section) + "\n"
    marker = f"\n{before}\n"
    at = markdown.find(marker)
    return markdown + "\n" + text if at < 0 else markdown[: at + 1] + text + markdown[at + 1 :]
