"""The cage-and-capture decision at each sighting (Algorithm 1), re-planning and the summary."""

from __future__ import annotations

from geocage.plan.planner import (
    CagePhase,
    PlanResult,
    Scenario,
    plan_scenario,
    prepare_scenario,
    search_containing_cage,
)
from geocage.plan.replan import (
    cage_of,
    explain_no_cage,
    plan_capture_in_run,
    plan_containing_in_run,
    replan_window,
)
from geocage.plan.search import SearchCache, SearchResult, run_search
from geocage.plan.sizing import FleetSizing, size_fleet
from geocage.plan.summary import (
    scenario_inputs,
)

__all__ = [
    "CagePhase",
    "FleetSizing",
    "PlanResult",
    "Scenario",
    "SearchCache",
    "SearchResult",
    "cage_of",
    "explain_no_cage",
    "plan_capture_in_run",
    "plan_containing_in_run",
    "plan_scenario",
    "prepare_scenario",
    "replan_window",
    "run_search",
    "scenario_inputs",
    "search_containing_cage",
    "size_fleet",
]
