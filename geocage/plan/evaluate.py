"""Evaluating one containing cage: its entity-first region, cover, assignment and timing.

The pieces the design-time search (:mod:`geocage.plan.search`) and the
planner (:mod:`geocage.plan.planner`) both call, below both so that the
search need not import the planner: :func:`entity_first_region` (the cells
no wall can cross), :func:`cover_cage` (the set cover of a wall),
:func:`evaluate_containing` (cover, assign and time one cage) and
:func:`wall_arrival_s` (the entity's earliest arrival at a wall).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
import shapely
from scipy import ndimage

from geocage.cage.cut import Cage
from geocage.cover.wall import WallCover, cover_wall
from geocage.errors import InfeasibleError
from geocage.fleet.routing import assign_transits, nearest_transits
from geocage.model import CagePhase, Scenario
from geocage.reach.fields import assigned_transits, contaminated_polygon
from geocage.terrain.read import Terrain

__all__ = [
    "cover_cage",
    "earliest_manned_s",
    "entity_first_region",
    "evaluate_containing",
    "reach_square_cells",
    "station_reach_m",
    "wall_arrival_s",
]

logger = logging.getLogger(__name__)


def wall_arrival_s(terrain: Terrain, arrival_s: np.ndarray, lines: Any) -> float:
    """Earliest time the entity can reach any point of the cage lines (nearest-cell lower bound)."""
    if lines is None or lines.is_empty:
        return math.inf
    xy = shapely.get_coordinates(shapely.segmentize(lines, terrain.cell_size_m / 4))
    col, row = ~terrain.transform @ (xy[:, 0], xy[:, 1])
    r = np.clip(np.floor(row).astype(int), 0, terrain.shape[0] - 1)
    c = np.clip(np.floor(col).astype(int), 0, terrain.shape[1] - 1)
    return float(np.min(arrival_s[r, c]))


def station_reach_m(scn: Scenario) -> float:
    """Farthest a station's sensor reaches from the vehicle: its range, a cone's slant range."""
    sensor = scn.config.sensor
    cone_m = sensor.cone_height_m if sensor.shape == "cone" else 0.0
    return math.hypot(sensor.range_m, cone_m or 0.0)


def reach_square_cells(scn: Scenario) -> int:
    """Half-width (cells) of a square around a cell holding every point within the sensor's reach of it.

    A point of the cell and a point within reach of it are at most reach + a
    cell's diagonal apart in each axis (their cells' corners), and a square
    holds the disc.
    """
    return math.ceil(station_reach_m(scn) / scn.terrain.cell_size_m + math.sqrt(2.0))


def earliest_manned_s(scn: Scenario, fleet_s: np.ndarray) -> np.ndarray:
    """Per cell p: a proven lower bound on when any station within the sensor's reach of p is manned (s).

    The larger of two bounds, each below every real transit:

    * the straight line: no route is shorter than the distance from the
      nearest start, and a station within reach of a point of p's cell is at
      least that distance less the reach and half the cell's diagonal;
    * the through-water field: ``fleet_s`` is a 16-neighbour Dijkstra over
      water-cell centres; a vehicle's route (string-pulled, through water
      cells only) can be shorter, but by at most a factor of sqrt(2): each
      straight leg crosses a 4-connected chain of water cells whose
      centre-to-centre steps (its L1 length, all edges of that graph) are at
      most sqrt(2) times the leg, plus a cell's side at each end (the start
      and the station lie anywhere in their cells). So a vehicle is at a
      point of cell q no earlier than ``deploy + (fleet_s(q) - deploy - 2
      cell / v) / sqrt(2)``, and a station within reach of p lies in the
      square of half-width reach + sqrt(2) cells around p, one cell more for
      a station whose route ends in a neighbouring cell (a target snapped off
      land or out of a pocket: :func:`~geocage.reach.fields.transit_routes`).

    The first is the tighter in open water (the field's steps are up to
    2.75 % longer than a straight line there, which the bare field would
    miss), the second behind land the fleet must go round.
    """
    deploy_s, terrain = float(scn.deploy_s), scn.terrain
    cell_m, speed = terrain.cell_size_m, scn.config.fleet.speed_m_s
    reach_m = station_reach_m(scn)
    half = reach_square_cells(scn) + 1
    near_s = ndimage.minimum_filter(np.where(np.isnan(fleet_s), np.inf, fleet_s), size=2 * half + 1)
    field_s = deploy_s + np.maximum(near_s - deploy_s - 2.0 * cell_m / speed, 0.0) / math.sqrt(2.0)
    rows, cols = terrain.shape
    x_m = terrain.transform.c + (np.arange(cols) + 0.5) * terrain.transform.a
    y_m = terrain.transform.f + (np.arange(rows) + 0.5) * terrain.transform.e
    line_m = np.full(terrain.shape, np.inf)
    for sx, sy in np.unique(np.asarray(scn.starts_xyz_m, float)[:, :2], axis=0):
        np.minimum(line_m, np.hypot(x_m[None, :] - sx, y_m[:, None] - sy), out=line_m)
    line_s = deploy_s + np.maximum(line_m - reach_m - cell_m / math.sqrt(2.0), 0.0) / speed
    return np.maximum(field_s, line_s)


def entity_first_region(
    scn: Scenario, arrival_s: np.ndarray, fleet_s: np.ndarray, manned_s: np.ndarray | None = None
) -> np.ndarray:
    """Cells the entity can reach before any station that could cover them is manned, around the sighting.

    A wall point p is held by a station within the sensor's reach of it,
    manned no earlier than :func:`earliest_manned_s` at p (a proven lower
    bound over every such station and every real transit, so the region is
    never too large). Where the entity reaches p before that, no wall can
    cross p. If such cells form a connected region around the sighting,
    every cage must enclose all of it: the min cut takes it as part of its
    source set, which keeps the cut away from walls the fleet could never
    man in time.

    (It used the bare 16-neighbour field, whose steps are up to 2.75 %
    longer than the straight routes the vehicles fly: far from the starts it
    barred walls a vehicle reaches in time.) ``manned_s``: that bound when
    the caller has it already (the search keeps it).
    """
    if manned_s is None:
        manned_s = earliest_manned_s(scn, fleet_s)
    first = np.isfinite(arrival_s) & (arrival_s < manned_s)
    labels, _ = ndimage.label(first, structure=np.ones((3, 3), dtype=bool))
    s0 = scn.sightings[0]
    label = labels[scn.terrain.rowcol(s0.x_m, s0.y_m)]
    region = labels == label if label else np.zeros_like(first)
    logger.info("entity-first region around the sighting: %d cells", int(region.sum()))
    return region


def cover_cage(
    scn: Scenario, cage: Cage, *, max_stations: int | None = None, compute_bound: bool = True
) -> WallCover:
    """The set cover of ``cage``'s wall with the configured sensor.

    ``compute_bound`` False skips the lower bound (``lower_bound`` NaN): the
    stations do not depend on it (:func:`geocage.cover.wall.cover_wall`), so
    the search covers its candidates without it and bounds the chosen cage.

    Raises
    ------
    InfeasibleError
        The wall needs more than ``max_stations`` stations (None: no limit).
    """
    cfg = scn.config
    return cover_wall(
        scn.terrain, cage.lines, shape=cfg.sensor.shape, range_m=cfg.sensor.range_m,
        cone_height_m=cfg.sensor.cone_height_m, station_keeping_m=cfg.sensor.keeping_m,
        max_stations=max_stations, compute_bound=compute_bound, min_water_m=cfg.missions.min_water_m,
    )  # fmt: skip


def evaluate_containing(
    scn: Scenario,
    arrival_s: np.ndarray,
    design_s: float,
    cage: Cage,
    *,
    cover: WallCover | None = None,
    per_base: bool = False,
) -> CagePhase:
    """Cover, assign and time the containing cage ``cage`` designed for ``design_s``.

    Parameters
    ----------
    cover : WallCover, optional
        The cage's cover if already computed (:func:`cover_cage`).
    per_base : bool
        Fleet sizing: every vehicle start is a base with as many vehicles as
        needed, so each station takes the nearest start's time and the
        station count is not limited by the fleet.

    Raises
    ------
    InfeasibleError
        The fleet is too small for the wall or cannot reach a station.
    """
    cfg = scn.config
    terrain = scn.terrain
    n_fleet = len(scn.starts_xyz_m)
    if cage.closed_basin or cage.lines.is_empty:
        return CagePhase.empty(
            "containing", design_s, cage.lines, reachable=True, close_s=scn.deploy_s,
            contaminated=contaminated_polygon(terrain, arrival_s, design_s), auv_lower_bound=0.0,
            extra={"closed_basin": True, "cage": cage},
        )  # fmt: skip
    if cover is None:
        cover = cover_cage(scn, cage, max_stations=None if per_base else n_fleet)
    if not per_base and cover.station_count > n_fleet:
        bound = math.ceil(cover.lower_bound - 1e-6) if math.isfinite(cover.lower_bound) else None
        proof = f" (no cover has fewer than {bound})" if bound is not None else ""
        msg = (
            f"the wall needs {cover.station_count} stations{proof}; the fleet has {n_fleet}: add vehicles, "
            "use a longer sensor range or a shorter cage"
        )
        raise InfeasibleError(msg)
    # only the pairs that can decide the answer are routed (geocage.fleet.routing): with
    # thousands of vehicles nearly all are provably slower than the bottleneck or the nearest
    kwargs = {"speed_m_s": cfg.fleet.speed_m_s, "snap_targets": True}
    if per_base:  # each station from its nearest start (a base with as many vehicles as needed)
        routes, station_vehicle = nearest_transits(terrain, scn.starts_xyz_m, cover.vehicle_xyz_m, **kwargs)
        nearest_s = routes.eta_s[station_vehicle, np.arange(station_vehicle.size)]
        bottleneck_s = float(np.max(nearest_s, initial=0.0))
    else:
        routes, assignment = assign_transits(terrain, scn.starts_xyz_m, cover.vehicle_xyz_m, **kwargs)
        station_vehicle, bottleneck_s = assignment.station_vehicle, assignment.bottleneck_eta_s
    close_s = scn.deploy_s + bottleneck_s
    wall_arrival = wall_arrival_s(terrain, arrival_s, cage.lines)
    margin = wall_arrival - close_s
    reachable = bool(margin >= cfg.cage.margin_s)
    # where the entity may be at closing; a holding cage keeps it inside the wall's region
    polygon = contaminated_polygon(terrain, arrival_s, close_s)
    if reachable:
        polygon = polygon.intersection(cage.region)
    transits, etas = assigned_transits(routes, station_vehicle)
    return CagePhase(
        cage_type="containing", design_s=design_s, cage_lines=cage.lines,
        wall_area_m2=float(cage.wall_area_m2), cage_length_m=float(cage.length_m),
        stations_xyz_m=np.asarray(cover.disc_centres_xyz_m),
        vehicle_xyz_m=np.asarray(cover.vehicle_xyz_m), station_vehicle=np.asarray(station_vehicle),
        etas_s=etas, transits=transits, close_s=close_s, wall_arrival_s=wall_arrival, margin_s=margin,
        reachable=reachable, contaminated=polygon, auv_lower_bound=float(cover.lower_bound),
        extra={"cover_gap": float(cover.gap), "cover_method": cover.method, "cage": cage},
    )  # fmt: skip
