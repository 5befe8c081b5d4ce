"""The plan and summary of a planned scenario (private to :mod:`geocage.plan.planner`).

:func:`assemble_plan` turns the evaluated phases (the containing cage, and
the capturing one when the planner switches to it) into the exportable
:class:`~geocage.model.Plan`: :func:`phase_plan` for each phase with its
stations, and the ``summary.json`` figures (the inputs and their checksums,
the options, the design-time search (its bracket, resolution and stop), the capture, the fleet
speed when no cage closes in time). It is apart from :mod:`geocage.plan.planner`
so that the planner holds the decision itself: reading the scenario, the
design-time search and Algorithm 1. :class:`~geocage.model.Scenario` and
:class:`~geocage.model.CagePhase` are used here only as types, so imports
go one way.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from datetime import datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely.geometry import MultiLineString, Polygon

from geocage.model import Plan, Station
from geocage.terrain.read import sha256_file

if TYPE_CHECKING:
    from geocage.model import CagePhase, Scenario
    from geocage.plan.search import SearchResult
    from geocage.plan.sizing import FleetSizing

logger = logging.getLogger(__name__)

MARGIN_WARN_S = 60.0  # a margin under this many seconds ...
MARGIN_WARN_FRACTION = 0.05  # ... or under this share of the close time is reported

__all__ = ["assemble_plan", "phase_plan", "scenario_inputs"]


def _stations(phase: CagePhase, sensor_range_m: float) -> list[Station]:
    out = []
    for j, (x, y, d) in enumerate(phase.stations_xyz_m):
        vx, vy, vd = phase.vehicle_xyz_m[j]
        out.append(
            Station(
                auv_id=int(phase.station_vehicle[j]) + 1,
                x_m=float(x),
                y_m=float(y),
                depth_m=float(d),
                sensor_range_m=sensor_range_m,
                cage_type=phase.cage_type,
                eta_s=float(phase.etas_s[j]),
                vehicle_xyz_m=(float(vx), float(vy), float(vd)),
                capture_xyz_m=None
                if phase.capture_xyz_m is None
                else tuple(map(float, phase.capture_xyz_m[j])),
            )
        )
    return out


def phase_plan(
    scn: Scenario, phase: CagePhase, summary: dict[str, Any], earlier: tuple[Plan, ...] = ()
) -> Plan:
    """The exportable :class:`Plan` of one phase (and the phases before it)."""
    cfg = scn.config
    lines = phase.cage_lines
    if lines is None or lines.is_empty:
        lines = MultiLineString()
    elif not isinstance(lines, MultiLineString):
        lines = MultiLineString([lines])
    contaminated = phase.contaminated if phase.contaminated is not None else Polygon()
    return Plan(
        crs=scn.terrain.crs,
        cage_type=phase.cage_type,
        sightings=scn.sightings,
        contaminated_area=contaminated,
        contaminated_at_time=_at(scn.sightings[0].time, phase.close_s),
        entity_speed_m_s=cfg.entity.speed_m_s,
        cage_lines=lines,
        wall_area_m2=phase.wall_area_m2,
        cage_length_m=phase.cage_length_m,
        stations=tuple(_stations(phase, cfg.sensor.range_m)),
        transits=phase.transits,
        sphere=phase.sphere,
        summary=summary,
        earlier=earlier,
    )


def assemble_plan(
    scn: Scenario,
    phases: list[CagePhase],
    search: SearchResult,
    decision: str,
    sizing: FleetSizing | None = None,
) -> Plan:
    """The containing plan, or the capturing plan with the containing one as its earlier phase.

    ``search`` is the design-time search (:func:`geocage.plan.search.run_search`);
    ``sizing`` the fleet sizing made when no cage was reachable.
    """
    final = phases[-1] if decision == "capture" else phases[0]
    summary = _summary(scn, phases, final, search, decision, sizing)
    containing = phase_plan(scn, phases[0], summary)
    if final is phases[0]:
        return containing
    return phase_plan(scn, final, summary, earlier=(containing,))


def _at(t0: datetime, seconds: float) -> datetime:
    from datetime import timedelta

    return t0 + timedelta(seconds=float(seconds) if math.isfinite(seconds) else 0.0)


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _cage_figures(scn: Scenario, phase: CagePhase) -> dict[str, Any]:
    """The figures of one cage: its vehicles, cover bound, wall, closing time and margin.

    The summary's top level gives them for the cage decided on; a capturing
    plan gives its containing cage's under ``containing``. (A capturing
    cage's stations are its design, not a set cover: no bound or gap.)
    """
    return {
        "auv_count": len(phase.stations_xyz_m),
        "auv_lower_bound": _finite(phase.auv_lower_bound),
        "cover_gap": phase.extra.get("cover_gap"),
        "wall_area_m2": phase.wall_area_m2,
        "cage_length_m": phase.cage_length_m,
        "bottleneck_eta_s": _finite(float(np.max(phase.etas_s)) if len(phase.etas_s) else 0.0),
        "close_time": _at(scn.sightings[0].time, phase.close_s).isoformat().replace("+00:00", "Z"),
        "containment_margin_s": _finite(phase.margin_s),
        "reachable": bool(phase.reachable),
    }


def scenario_inputs(scn: Scenario) -> dict[str, Any]:
    """The inputs a plan was made from, as summary.json names them: paths, sha256 and ``--set`` overrides.

    ``geocage verify`` reads the same files back from these names and checks the checksums, so a
    plan made from an edited config or raster is caught.
    """
    cfg, t = scn.config, scn.config.terrain
    return {
        "config": {
            "path": str(cfg.path.resolve()),
            "sha256": sha256_file(cfg.path),
            "overrides": list(cfg.overrides),
        },
        "bathymetry": {"path": str(t.bathymetry), "sha256": scn.terrain.checksums.get("bathymetry")},
        "coastline": None
        if t.coastline is None
        else {"path": str(t.coastline), "sha256": scn.terrain.checksums.get("coastline")},
    }


def margin_warning(phase: CagePhase) -> str | None:
    """A warning when a reachable cage closes with little time to spare, else None.

    Under :data:`MARGIN_WARN_S` or :data:`MARGIN_WARN_FRACTION` of its close
    time (s after the sighting) a small delay of one vehicle lets the entity
    through before the wall is complete.
    """
    if not phase.reachable or not math.isfinite(phase.margin_s) or not math.isfinite(phase.close_s):
        return None
    need = max(MARGIN_WARN_S, MARGIN_WARN_FRACTION * phase.close_s)
    if phase.margin_s >= need:
        return None
    return (
        f"the cage closes only {phase.margin_s:.0f} s before the entity can reach its wall (under "
        f"{need:.0f} s: {MARGIN_WARN_S:.0f} s or {100 * MARGIN_WARN_FRACTION:.0f} % of its close time); "
        "a late vehicle lets it through: raise cage.margin_s to plan with time to spare"
    )


def _summary(
    scn: Scenario, phases, final: CagePhase, search: SearchResult, decision: str, sizing: FleetSizing | None
) -> dict[str, Any]:
    cfg = scn.config
    t = cfg.terrain
    containing = phases[0]
    inputs = scenario_inputs(scn)
    out: dict[str, Any] = {
        "scenario": cfg.name,
        "cage_type": final.cage_type,
        "decision": decision,
        "auvs_available": len(cfg.fleet.starts),
        **_cage_figures(scn, final),
        "design_time_s": containing.design_s,
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "sensor_shape": cfg.sensor.shape,
        "sensor_range_m": cfg.sensor.range_m,
        "station_keeping_m": cfg.sensor.keeping_m,
        "cone_height_m": cfg.sensor.cone_height_m,
        "neighbourhood": cfg.cage.neighbourhood,
        "spread": cfg.cage.spread,
        "work_crs": scn.terrain.crs.to_string(),
        "cell_size_m": scn.terrain.cell_size_m,
        "inputs": inputs,
        "terrain_options": {"values": t.values, "nodata": t.nodata, "work_crs": t.work_crs},
        "terrain_conflicts": dict(scn.terrain.conflicts),
        "search": search.trace,
        "search_stop": search.why,
        "search_bracket": list(search.bracket_s) if search.bracket_s is not None else None,
        "search_resolution_s": _finite(search.resolution_s),
        "search_work": {
            "design_times": len(search.trace),
            "max_flows": search.max_flows,
            "covers": search.covers,
            "grid_step": _finite(search.grid[2]),
            "grid_points": search.grid[3],
        },
    }
    warning = margin_warning(containing)
    if warning is not None:
        logger.warning("%s", warning)
        out["margin_warning"] = warning
    if final is not containing:
        out["containing"] = _cage_figures(scn, containing)
    if sizing is not None:
        out["advice"] = sizing.advice
        out["fleet_sizing"] = {k: v for k, v in dataclasses.asdict(sizing).items() if k != "advice"}
    if len(phases) > 1:
        cap = phases[1]
        out["capture"] = {
            "reachable": cap.reachable,
            "radius_m": cap.sphere.radius_m if cap.sphere else None,
            "auv_count": len(cap.stations_xyz_m),
            "margin_m": cap.extra.get("margin_m"),
            "time_to_capture_s": cap.extra.get("time_to_capture_s"),
            **{k: v for k, v in cap.extra.items() if k not in ("margin_m", "time_to_capture_s")},
        }
    return out
