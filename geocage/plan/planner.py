"""The cage-and-capture decision at a sighting (the paper's Algorithm 1).

At the first sighting the planner looks for the *smallest containing cage the
fleet can close in time*; at a later sighting it checks whether a capturing
sphere is reachable and, if so, switches to it.

Smallest reachable containing cage
-----------------------------------
A cage must enclose where the entity can be when the cage closes, and when
it closes depends on the cage. The planner searches over the *design time*
``T`` (seconds after the sighting): the contaminated set ``C(T)`` is every
cell the entity can reach by ``T``; the min cut around ``C(T)`` is the wall;
set cover gives its stations; the bottleneck assignment gives the closing
time ``t_close(T)`` (deployment plus the latest arrival). The cage holds if
the entity cannot reach any point of the wall before it closes:
``margin(T) = min over the wall of arrival(x) - t_close(T) >= cage.margin_s``.

Two restrictions keep the cut on walls the fleet can man:

- the *entity-first region* (:func:`entity_first_region`), the cells around
  the sighting the entity reaches before any vehicle could, joins the
  sources: no wall can stand there, so every holding cage encloses it;
- the cells no vehicle can reach by ``T`` join the sinks (they must stay
  outside), so the wall stands where some vehicle can be by the design
  time. Without it the min cut happily closes a narrow strait 100 km away.

With both, the wall area is no longer monotone in ``T`` (more of the map
becomes manned as ``T`` grows, so a cheaper far wall may appear). The
search therefore scans ``T`` geometrically from the deployment time until
the contaminated set reaches the map edge, keeps scanning a few steps past
the first reachable cage, returns the reachable cage with the smallest
wall, and, when that is the first one found, bisects back towards the last
unreachable design time for an earlier, smaller one. It is a search, not a
proof: it finds the best of the cages it evaluates (all listed in
``summary.json`` under ``search``).

The exportable plan of the phases and its ``summary.json`` figures are
built in :mod:`geocage.plan.summary`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from pyproj import Transformer

from geocage.cage.cut import Cage, solve_cage
from geocage.config import ScenarioConfig
from geocage.cover.wall import WallCover, cover_wall
from geocage.errors import InfeasibleError, InputError
from geocage.fleet.assign import Assignment, assign_vehicles
from geocage.model import CagePhase, Plan, Scenario, Sighting
from geocage.plan.summary import assemble_plan
from geocage.plan.summary import phase_plan as phase_plan
from geocage.reach.fields import (
    assigned_transits,
    contaminated_mask,
    contaminated_polygon,
    entity_arrival_s,
    fleet_arrival_s,
    transit_routes,
)
from geocage.terrain.read import Terrain, read_terrain

__all__ = [
    "CagePhase",
    "PlanResult",
    "Scenario",
    "plan_scenario",
    "prepare_scenario",
    "search_containing_cage",
]

logger = logging.getLogger(__name__)

_SCAN_FACTOR = 1.6
_SCAN_STEPS = 16
_STEPS_PAST_FIRST = 2
_BISECT_STEPS = 4


@dataclass(frozen=True, slots=True, eq=False)
class PlanResult:
    """What :func:`plan_scenario` returns: the plan, its terrain and figures for the report."""

    plan: Plan
    terrain: Terrain
    figures: dict[str, bytes]
    phases: tuple[CagePhase, ...]


def prepare_scenario(cfg: ScenarioConfig) -> Scenario:
    """Read the terrain and put sightings and vehicle starts into the work CRS.

    Raises
    ------
    InputError
        A sighting or start on land, in unknown water or outside the raster.
    """
    t = cfg.terrain
    terrain = read_terrain(t.bathymetry, t.coastline, values=t.values, nodata=t.nodata, work_crs=t.work_crs)
    to_work = Transformer.from_crs(4326, terrain.crs, always_xy=True)
    sightings = []
    for i, s in enumerate(cfg.entity.sightings):
        x, y = to_work.transform(s.lon, s.lat)
        _check_in_water(terrain, x, y, s.depth_m, f"sighting {i} ({s.lon:.5f}, {s.lat:.5f})", cfg)
        sightings.append(Sighting(x_m=x, y_m=y, depth_m=s.depth_m, time=s.time, index=i))
    starts = []
    for i, p in enumerate(cfg.fleet.starts):
        x, y = to_work.transform(p.lon, p.lat)
        _check_in_water(terrain, x, y, p.depth_m, f"fleet.starts[{i}] ({p.lon:.5f}, {p.lat:.5f})", cfg)
        starts.append((x, y, p.depth_m))
    deploy_s = (cfg.fleet.deploy_time - sightings[0].time).total_seconds()
    if deploy_s < 0:
        logger.info("fleet deploys %.0f s before the first sighting; planning from the sighting", -deploy_s)
    return Scenario(cfg, terrain, tuple(sightings), np.asarray(starts, dtype=float), max(0.0, deploy_s))


def _check_in_water(
    terrain: Terrain, x: float, y: float, depth_m: float, what: str, cfg: ScenarioConfig
) -> None:
    row, col = terrain.rowcol(x, y)
    name = cfg.terrain.bathymetry.name
    if not terrain.contains(row, col):
        msg = f"{what} lies outside {name}; give a point inside the raster"
        raise InputError(msg)
    if not terrain.water[row, col]:
        where = "on land" if terrain.land[row, col] else "in unknown water (no data)"
        msg = f"{what} lies {where} in {name}; give a point in water"
        raise InputError(msg)
    seabed = float(terrain.depth_m[row, col])
    if depth_m > seabed:
        msg = (
            f"{what} depth_m = {depth_m} is below the seabed ({seabed:.1f} m) in {name}; give a smaller depth"
        )
        raise InputError(msg)


def _wall_arrival_s(terrain: Terrain, arrival_s: np.ndarray, lines: Any) -> float:
    """Earliest time the entity can reach any point of the cage lines (nearest-cell lower bound)."""
    if lines is None or lines.is_empty:
        return math.inf
    xy = shapely.get_coordinates(shapely.segmentize(lines, terrain.cell_size_m / 4))
    col, row = ~terrain.transform @ (xy[:, 0], xy[:, 1])
    r = np.clip(np.floor(row).astype(int), 0, terrain.shape[0] - 1)
    c = np.clip(np.floor(col).astype(int), 0, terrain.shape[1] - 1)
    return float(np.min(arrival_s[r, c]))


def entity_first_region(scn: Scenario, arrival_s: np.ndarray, fleet_s: np.ndarray) -> np.ndarray:
    """Cells the entity can reach before any vehicle, connected to the sighting.

    A wall point needs a vehicle there before the entity, so no wall can
    cross a cell the entity reaches first. If such cells form a connected
    region around the sighting, every cage must enclose all of it: the min
    cut takes it as part of its source set, which keeps the cut away from
    walls the fleet could never man in time.
    """
    from scipy import ndimage

    first = np.isfinite(arrival_s) & (arrival_s < fleet_s)
    labels, _ = ndimage.label(first, structure=np.ones((3, 3), dtype=bool))
    s0 = scn.sightings[0]
    label = labels[scn.terrain.rowcol(s0.x_m, s0.y_m)]
    region = labels == label if label else np.zeros_like(first)
    logger.info("entity-first region around the sighting: %d cells", int(region.sum()))
    return region


def evaluate_containing(scn: Scenario, arrival_s: np.ndarray, design_s: float, cage: Cage) -> CagePhase:
    """Cover, assign and time the containing cage ``cage`` designed for ``design_s``.

    Raises
    ------
    InfeasibleError
        The fleet is too small for the wall or cannot reach a station.
    """
    cfg = scn.config
    terrain = scn.terrain
    if cage.closed_basin or cage.lines.is_empty:
        return CagePhase.empty(
            "containing", design_s, cage.lines, reachable=True, close_s=scn.deploy_s,
            contaminated=contaminated_polygon(terrain, arrival_s, design_s), auv_lower_bound=0.0,
            extra={"closed_basin": True, "cage": cage},
        )  # fmt: skip
    cover: WallCover = cover_wall(
        terrain, cage.lines, shape=cfg.sensor.shape, range_m=cfg.sensor.range_m,
        cone_height_m=cfg.sensor.cone_height_m, station_keeping_m=cfg.sensor.keeping_m,
        max_stations=len(cfg.fleet.starts),
    )  # fmt: skip
    routes = transit_routes(
        terrain,
        scn.starts_xyz_m,
        cover.vehicle_xyz_m,
        speed_m_s=cfg.fleet.speed_m_s,
        allow_unreachable=True,
        snap_targets=True,
    )
    assignment: Assignment = assign_vehicles(routes.eta_s)
    close_s = scn.deploy_s + assignment.bottleneck_eta_s
    wall_arrival = _wall_arrival_s(terrain, arrival_s, cage.lines)
    margin = wall_arrival - close_s
    reachable = bool(margin >= cfg.cage.margin_s)
    # where the entity may be at closing; a holding cage keeps it inside the wall's region
    polygon = contaminated_polygon(terrain, arrival_s, close_s)
    if reachable:
        polygon = polygon.intersection(cage.region)
    transits, etas = assigned_transits(routes, assignment.station_vehicle)
    return CagePhase(
        cage_type="containing", design_s=design_s, cage_lines=cage.lines,
        wall_area_m2=float(cage.wall_area_m2), cage_length_m=float(cage.length_m),
        stations_xyz_m=np.asarray(cover.disc_centres_xyz_m),
        vehicle_xyz_m=np.asarray(cover.vehicle_xyz_m), station_vehicle=np.asarray(assignment.station_vehicle),
        etas_s=etas, transits=transits, close_s=close_s, wall_arrival_s=wall_arrival, margin_s=margin,
        reachable=reachable, contaminated=polygon, auv_lower_bound=float(cover.lower_bound),
        extra={"cover_gap": float(cover.gap), "cover_method": cover.method, "cage": cage},
    )  # fmt: skip


def search_containing_cage(
    scn: Scenario, *, on_evaluated: Callable[[dict[str, Any]], None] | None = None
) -> tuple[CagePhase | None, list[dict[str, Any]], str]:
    """Find the smallest containing cage the fleet can close in time (see the module notes).

    Returns
    -------
    best : CagePhase or None
        The reachable cage with the smallest wall, else the unreachable
        candidate with the largest margin (``reachable`` False), else None.
    trace : list of dict
        Every evaluated design time with its figures, for the summary.
    why : str
        Why the search stopped (for messages).

    ``on_evaluated`` (optional) is called with each trace entry as it is
    made, e.g. to drive a progress bar.
    """
    cfg = scn.config
    s0 = scn.sightings[0]
    arrival = entity_arrival_s(
        scn.terrain, (s0.x_m, s0.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread
    )
    fleet_s = scn.deploy_s + fleet_arrival_s(scn.terrain, scn.starts_xyz_m, speed_m_s=cfg.fleet.speed_m_s)
    search = _Search(scn, arrival, entity_first_region(scn, arrival, fleet_s), fleet_s, on_evaluated)
    t = max(scn.deploy_s, 60.0)
    found: list[CagePhase] = []
    for _ in range(_SCAN_STEPS):
        phase = search.evaluate(t)
        if phase is not None and phase.reachable:
            found.append(phase)
        if search.stopped or len(found) > _STEPS_PAST_FIRST:
            break
        t *= _SCAN_FACTOR
    if not found:
        return search.best_bad, search.trace, search.why
    best = min(found, key=lambda p: p.wall_area_m2)
    if best is found[0]:
        best = search.bisect(best)
    return best, search.trace, "found"


class _Search:
    """Evaluations of design times for :func:`search_containing_cage`."""

    def __init__(
        self,
        scn: Scenario,
        arrival: np.ndarray,
        dominance: np.ndarray,
        fleet_s: np.ndarray,
        on_evaluated: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.scn, self.arrival, self.dominance, self.fleet_s = scn, arrival, dominance, fleet_s
        self.on_evaluated = on_evaluated
        self.trace: list[dict[str, Any]] = []
        self.best_bad: CagePhase | None = None
        self.last_bad: float | None = None
        self.stopped = False
        self.why = "scan finished without a reachable cage"

    def evaluate(self, t: float) -> CagePhase | None:
        sources = contaminated_mask(self.arrival, t) | self.dominance
        unmanned = self.scn.terrain.water & (self.fleet_s > t) & ~sources
        try:
            cage = solve_cage(
                self.scn.terrain, sources, neighbourhood=self.scn.config.cage.neighbourhood, outside=unmanned
            )
        except InfeasibleError as exc:
            self._note(t, str(exc))
            self.stopped, self.why = True, str(exc)
            return None
        try:
            phase = evaluate_containing(self.scn, self.arrival, t, cage)
        except InfeasibleError as exc:
            self._note(t, str(exc), wall_area_m2=float(cage.wall_area_m2))
            self.last_bad = t
            return None
        self._record(t, phase)
        if not phase.reachable:
            self.last_bad = t
            if self.best_bad is None or phase.margin_s > self.best_bad.margin_s:
                self.best_bad = phase
        return phase

    def bisect(self, found: CagePhase) -> CagePhase:
        """Move ``found`` to an earlier reachable design time after the last unreachable one."""
        lo = self.last_bad
        for _ in range(_BISECT_STEPS if lo is not None else 0):
            mid = 0.5 * (lo + found.design_s)
            phase = self.evaluate(mid)
            if phase is not None and phase.reachable:
                if phase.wall_area_m2 <= found.wall_area_m2:
                    found = phase
            else:
                lo = mid
        return found

    def _note(self, t: float, text: str, **extra: float) -> None:
        self._append({"design_s": t, "feasible": False, "note": text, **extra})
        logger.info("design time %.0f s: %s", t, text)

    def _append(self, entry: dict[str, Any]) -> None:
        self.trace.append(entry)
        if self.on_evaluated is not None:
            self.on_evaluated(entry)

    def _record(self, t: float, phase: CagePhase) -> None:
        self._append({
            "design_s": t, "feasible": phase.reachable, "wall_area_m2": phase.wall_area_m2,
            "stations": len(phase.stations_xyz_m), "close_s": phase.close_s, "margin_s": phase.margin_s,
        })  # fmt: skip
        logger.info(
            "design time %.0f s: wall %.0f m2, %d stations, closes at %.0f s, margin %.0f s",
            t, phase.wall_area_m2, len(phase.stations_xyz_m), phase.close_s, phase.margin_s,
        )  # fmt: skip


def plan_scenario(
    cfg: ScenarioConfig, *, on_evaluated: Callable[[dict[str, Any]], None] | None = None
) -> PlanResult:
    """The whole pipeline for one scenario: Algorithm 1 at each configured sighting.

    At sighting 0 the smallest reachable containing cage; at the last later
    sighting, a capturing sphere if the fleet can close it in time
    (:func:`geocage.capture.planning.plan_capture`), else the containing cage stays.

    Raises
    ------
    InputError
        Bad positions or inputs.
    InfeasibleError
        No containing cage exists on this map at all (the contaminated set
        reaches the edge before any cage can be designed).
    """
    from geocage.capture.planning import plan_capture

    scn = prepare_scenario(cfg)
    containing, trace, why = search_containing_cage(scn, on_evaluated=on_evaluated)
    if containing is None:
        last = next((e for e in reversed(trace) if e.get("note") and e["note"] != why), None)
        msg = f"no containing cage can be designed: {why}"
        if last is not None:  # what the last other design time lacked, e.g. a longer sensor range
            msg += f"; before that, at design time {last['design_s']:.0f} s: {last['note']}"
        raise InfeasibleError(msg)
    phases = [containing]
    decision = "contain" if containing.reachable else "wait"
    if len(scn.sightings) > 1 and containing.reachable:
        capture = plan_capture(scn, containing)
        phases.append(capture)
        if capture.reachable:
            decision = "capture"
    plan = assemble_plan(scn, phases, trace, decision, why)
    return PlanResult(plan=plan, terrain=scn.terrain, figures={}, phases=tuple(phases))
