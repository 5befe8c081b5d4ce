"""The HTML map report of a plan.

The names are imported on first use: the page and the map load folium and
matplotlib (about 2 s), which a command that writes no report never needs.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "PLAN_FILE_NAMES": "geocage.report.outputs",
    "check_outputs_free": "geocage.report.outputs",
    "write_plan_files": "geocage.report.outputs",
    "depth_profile_figure": "geocage.report.page",
    "report_html": "geocage.report.page",
    "write_report": "geocage.report.page",
}

__all__ = [
    "PLAN_FILE_NAMES",
    "check_outputs_free",
    "depth_profile_figure",
    "report_html",
    "write_plan_files",
    "write_report",
]


def __getattr__(name: str) -> Any:
    """Import a public name from its module when it is first asked for."""
    home = _HOMES.get(name)
    if home is None:
        msg = f"module {__name__!r} has no attribute {name!r}"
        raise AttributeError(msg)
    return getattr(importlib.import_module(home), name)


def __dir__() -> list[str]:
    return sorted(__all__)
