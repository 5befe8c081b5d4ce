"""Fast start: the report page's libraries (folium, matplotlib) load only when a report is written.

Each case runs the command line in a fresh interpreter (``python -m geocage``
as a user does, through ``runpy``) and prints which of those libraries were in
``sys.modules`` at the moment that matters: after ``--help``, after a
``verify``, and, for ``plan``, when the planning starts (they may load later,
when ``report.html`` is written, and the case checks that they then do, so the
probe itself is shown to see them).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("folium", "branca", "matplotlib")

_RUN = """
import json, runpy, sys
sys.argv = ["geocage", *{args!r}]
heavy = {heavy!r}
{setup}
try:
    runpy.run_module("geocage", run_name="__main__")
except SystemExit as exc:
    code = exc.code
else:
    code = 0
print(json.dumps({{"code": code, "loaded": [m for m in heavy if m in sys.modules], **seen}}))
"""

# wraps the planner's entry point to record what was loaded when planning began
_AT_PLAN_START = """
seen = {}
import geocage.plan.planner as planner
_plan = planner.plan_scenario
def plan_scenario(*a, **k):
    seen["at_plan_start"] = [m for m in heavy if m in sys.modules]
    return _plan(*a, **k)
planner.plan_scenario = plan_scenario
"""


def _run(*args: str, setup: str = "seen = {}") -> dict:
    code = _RUN.format(args=[str(a) for a in args], setup=setup, heavy=HEAVY)
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False, timeout=600
    )
    assert done.stdout.strip(), done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_help_loads_no_report_library():
    out = _run("--help")
    assert out["code"] in (0, None)
    assert out["loaded"] == []


def test_verify_loads_no_report_library(tmp_path):
    sys.path.insert(0, str(ROOT / "tests"))
    from test_verify import ring_scenario, write_plan

    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
    out = _run("verify", folder)
    assert out["code"] in (0, None)
    assert out["loaded"] == []


def test_plan_loads_the_report_page_only_to_write_it(synthetic_survey, tmp_path):
    out = _run("plan", synthetic_survey, "--out", tmp_path / "out", setup=_AT_PLAN_START)
    assert out["code"] in (0, None)
    assert out["at_plan_start"] == []
    assert (tmp_path / "out" / "report.html").is_file()
    assert "folium" in out["loaded"]  # written after the plan: the probe does see the page's imports
