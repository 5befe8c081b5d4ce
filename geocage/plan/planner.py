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

- the *entity-first region* (:func:`geocage.plan.evaluate.entity_first_region`), the cells around
  the sighting the entity reaches before any vehicle could be at a station
  within sensor reach of them, joins the sources: no wall can stand there,
  so every holding cage encloses it;
- the cells no vehicle can reach by ``T`` join the sinks (they must stay
  outside), so the wall stands where some vehicle can be by the design
  time. Without it the min cut happily closes a narrow strait 100 km away.

With both, neither the wall area nor the station count is monotone in
``T``: the contaminated set grows with ``T`` (sources only grow) but the
unmanned water shrinks (more of the map becomes manned), so a cheaper far
wall may appear later, e.g. across a strait the fleet reaches late. The
search (:mod:`geocage.plan.search`) returns the reachable cage with the
*fewest AUVs*, the smaller wall breaking a tie:

1. *Scan* ``T`` geometrically (x1.6) from the deployment time (at least
   60 s) up to the first reachable cage, or until the contaminated set
   reaches the map edge (no cage at that ``T`` or later).
2. *Bracket and narrow*: the first reachable design time and the last
   unreachable one *before* it (the previous scan point, or the
   deployment) bracket where reachability sets in; bisection narrows the
   bracket to 1 % of ``T`` (:func:`geocage.plan.search.resolution_s`: not
   one cell of entity travel, as the cut changes whenever ``T`` passes the
   arrival time of any cell on the edge of the contaminated set or of the
   manned water). On a flat seabed the cage with the fewest AUVs is the
   first reachable one (the smallest circle where entity and fleet arrive
   together), so this finds it to the resolution.
3. *Later*: scan on from the first reachable cage (the scan's own
   points, bisecting back between two of them when a cheaper wall
   appears) and stop at the first ``T`` where no later cage can have fewer
   stations than the best: any cage for ``T' >= T`` separates
   ``C(T') ⊇ C(T)`` (plus the entity-first region) from the map frame, so
   its wet surface line is at least the *shortest* such line around
   ``C(T)`` alone, a min cut over a 1 m deep sea (monotone in ``T``: the
   sources only grow); a sphere or cone of range r spans at most ``pi r``
   of a line bending no more sharply than a circle (a min-cut line is
   straight in open water and wraps convex obstacles), so once that line
   over ``pi r`` exceeds the best count (with 3 % slack for the traced
   line against the graph cut) the search stops. A later candidate whose
   own line or area already needs more stations than the best is not
   covered (:meth:`geocage.plan.search._Cache.stations_lower_bound`).

4. *Dense pass*: reachability is not monotone in ``T`` (walls through
   water too shallow for a station, or needing one vehicle more than the
   fleet has, sit between reachable ones: on the Medes Islands with 40 m
   cones steps 1-3 found 15 AUVs where a grid 1 % apart finds 6), so no
   bisection alone can promise the fewest AUVs. The search then walks every
   design time ``t0 * 1.01**k`` (fleet sizing: ``1.05**k``) from the first
   one to where step 1 or 3 stopped (sound: past it no cage can beat the
   best, or none exists). Each one is cut (cheap); its wall is covered only
   if its station lower bound is below the best count (the fleet's size
   while there is none) and it could close in time, and the whole-wall
   MILP of a wall whose first cover needs more is skipped where its LP
   relaxation shows it cannot get below the best
   (:func:`geocage.cover.solve.solve_all_milp`).

So no design time on that grid has a reachable cage with fewer AUVs than
the one returned. Every evaluated design time is
in ``summary.json`` under ``search``, with ``search_bracket`` (the first
reachable design time evaluated and the last one before it),
``search_resolution_s``, ``search_stop`` (why it stopped) and the grid
under ``search_work``. The arrival
fields are computed once per search, a min cut once per distinct pair of
masks and a cover once per distinct cut; candidates are covered without
the lower bound, which only the chosen cage gets.

When no cage is reachable, :func:`geocage.plan.sizing.size_fleet` runs the
same search with as many vehicles per start as needed: the fewest AUVs
that close a cage in time (and when), or, if none would, the fleet speed
or earlier deployment that closes the one that comes closest. That is
the error (:class:`~geocage.errors.InfeasibleError`) and ``advice``. A
reachable cage with a margin under 60 s or 5 % of its close time carries
``margin_warning``.

The exportable plan of the phases and its ``summary.json`` figures are
built in :mod:`geocage.plan.summary`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pyproj import Transformer

from geocage.config import ScenarioConfig
from geocage.errors import InfeasibleError, InputError
from geocage.model import CagePhase, Plan, Scenario, Sighting
from geocage.plan.search import SearchCache, run_search
from geocage.plan.sizing import size_fleet
from geocage.plan.summary import assemble_plan
from geocage.plan.summary import phase_plan as phase_plan
from geocage.reach.kernels import forget_water_graph
from geocage.terrain.read import Terrain, outside_hint, read_terrain

__all__ = [
    "CagePhase",
    "PlanResult",
    "Scenario",
    "plan_scenario",
    "prepare_scenario",
    "search_containing_cage",
]

logger = logging.getLogger(__name__)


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
    lon = np.array([p.lon for p in cfg.fleet.starts], dtype=float)
    lat = np.array([p.lat for p in cfg.fleet.starts], dtype=float)
    xs, ys = to_work.transform(lon, lat)  # one call for the whole fleet (thousands of vehicles)
    starts = []
    for i, (p, x, y) in enumerate(
        zip(cfg.fleet.starts, np.atleast_1d(xs).tolist(), np.atleast_1d(ys).tolist(), strict=True)
    ):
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
        msg = f"{what} lies outside {name}{outside_hint(terrain, x, y)}; give a point inside the raster"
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


def search_containing_cage(
    scn: Scenario, *, on_evaluated: Callable[[dict[str, Any]], None] | None = None
) -> tuple[CagePhase | None, list[dict[str, Any]], str]:
    """Find the containing cage with the fewest AUVs the fleet can close in time (see the module notes).

    Returns
    -------
    best : CagePhase or None
        The reachable cage with the fewest AUVs (the smaller wall on a tie),
        else the unreachable candidate with the largest margin (``reachable``
        False), else None.
    trace : list of dict
        Every evaluated design time with its figures, for the summary.
    why : str
        Why the search stopped (for messages).

    ``on_evaluated`` (optional) is called with each trace entry as it is
    made, e.g. to drive a progress bar. :func:`geocage.plan.search.run_search`
    returns the bracket and resolution as well. The cage's ``auv_lower_bound``
    is NaN here (the simulator does not report it; :func:`plan_scenario` does).
    """
    found = run_search(scn, on_evaluated=on_evaluated, bound=False)  # no lower bound: runs need none
    return found.best, found.trace, found.why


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
        No containing cage the fleet can man: the message is the fleet
        sizing's advice (:func:`geocage.plan.sizing.size_fleet`), what would
        make one.
    """
    from geocage.capture.planning import plan_capture

    scn = prepare_scenario(cfg)
    cache = SearchCache(scn)
    found = run_search(scn, on_evaluated=on_evaluated, cache=cache)
    containing = found.best
    sizing = None
    if containing is None or not containing.reachable:
        sizing = size_fleet(scn, cache=cache, searched=found)
        logger.info("fleet sizing: %s", sizing.advice)
    if containing is None:
        # the advice, and what the last design time with a wall lacked (e.g. a longer sensor range): not
        # a wall skipped by its lower bound alone, nor one past the map edge (the advice says that)
        told = [e for e in found.evals if e.status == "fleet" and e.note]
        last = told[-1] if told else None
        msg = sizing.advice
        if last is not None:
            msg += f"; at design time {last.design_s:.0f} s: {last.note}"
        raise InfeasibleError(msg)
    phases = [containing]
    decision = "contain" if containing.reachable else "wait"
    if len(scn.sightings) > 1 and containing.reachable:
        capture = plan_capture(scn, containing)
        phases.append(capture)
        if capture.reachable:
            decision = "capture"
    forget_water_graph(scn.terrain.water)  # no route follows: the report draws on the plan alone
    plan = assemble_plan(scn, phases, found, decision, sizing)
    return PlanResult(plan=plan, terrain=scn.terrain, figures={}, phases=tuple(phases))
