"""The HTML map report of a plan."""

from __future__ import annotations

from geocage.report.page import (
    depth_profile_figure,
    report_html,
    write_report,
)

__all__ = [
    "depth_profile_figure",
    "report_html",
    "write_report",
]
