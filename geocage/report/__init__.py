"""The HTML map report of a plan."""

from __future__ import annotations

from geocage.report.outputs import (
    PLAN_FILE_NAMES,
    check_outputs_free,
    write_plan_files,
)
from geocage.report.page import (
    depth_profile_figure,
    report_html,
    write_report,
)

__all__ = [
    "PLAN_FILE_NAMES",
    "check_outputs_free",
    "depth_profile_figure",
    "report_html",
    "write_plan_files",
    "write_report",
]
