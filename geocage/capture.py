"""The capturing cage at a later sighting, on real terrain (Algorithm 1, capture branch).

At a sighting after the containing cage has closed, the vehicles are close
to the entity: the planner asks whether a capturing sphere centred on the
sighting can be closed before the entity can reach it. The sphere uses every
available vehicle (the most vehicles give the largest hole-free radius), is
fitted into the terrain (:func:`geocage.sphere.place_sphere`: stations above
the surface or in the seabed are dropped where the boundary closes the cage),
and the vehicles are assigned by bottleneck assignment from where they are at
the sighting. The cage closes in time when ``v_e (t_close - t_sighting) +
margin <= enclosed radius`` (:func:`geocage.sphere.check_capture_timing`,
margin = the sphere's own slack plus ``cage.margin_s × v_e``). Then it
shrinks radially at fleet speed until it has swept its inside.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import LineString

from geocage.assign import assign_vehicles
from geocage.errors import InfeasibleError
from geocage.model import Sphere
from geocage.reach import assigned_transits, contaminated_polygon, entity_arrival_s, transit_routes
from geocage.sphere import capture_sphere, check_capture_timing, place_sphere

if TYPE_CHECKING:
    from geocage.planner import CagePhase, Scenario

__all__ = ["plan_capture", "position_along", "vehicle_positions_at"]

logger = logging.getLogger(__name__)


def position_along(path_xyz_m: np.ndarray, travelled_m: float) -> np.ndarray:
    """The point ``travelled_m`` along a 3-D polyline (its end if past it)."""
    path = np.asarray(path_xyz_m, dtype=float)
    if len(path) == 1 or travelled_m <= 0:
        return path[0].copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if travelled_m >= cum[-1]:
        return path[-1].copy()
    k = int(np.searchsorted(cum, travelled_m, side="right") - 1)
    frac = (travelled_m - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    return path[k] + frac * (path[k + 1] - path[k])


def vehicle_positions_at(scn: Scenario, containing: CagePhase, t_s: float) -> np.ndarray:
    """Where every vehicle is ``t_s`` seconds after the first sighting.

    Assigned vehicles follow their containing-cage transit at fleet speed
    from the deployment time and then hold at their station; unassigned
    vehicles wait at their starts.
    """
    positions = np.array(scn.starts_xyz_m, dtype=float)
    travelled_m = max(0.0, t_s - scn.deploy_s) * scn.config.fleet.speed_m_s
    for transit in containing.transits:
        positions[transit.auv_id - 1] = position_along(transit.path_xyz_m, travelled_m)
    return positions


def plan_capture(scn: Scenario, containing: CagePhase, *, sighting_index: int = -1) -> CagePhase:
    """Plan the capturing sphere at a later sighting; ``reachable`` says whether it closes in time.

    Parameters
    ----------
    scn : Scenario
    containing : CagePhase
        The containing cage the vehicles are on (or travelling to).
    sighting_index : int
        Which sighting (default the last).

    Returns
    -------
    CagePhase
        ``cage_type`` "capturing"; an unreachable phase (``reachable`` False,
        the reason in ``extra["reason"]``) when the sphere cannot be placed or
        closed in time.
    """
    from geocage.planner import CagePhase

    cfg = scn.config
    s = scn.sightings[sighting_index]
    t_s = (s.time - scn.sightings[0].time).total_seconds()
    positions = vehicle_positions_at(scn, containing, t_s)
    sphere = capture_sphere(
        len(positions), cfg.sensor.planning_range_m, points=cfg.capture.points, rule=cfg.capture.rule
    )
    model = Sphere(centre_x_m=s.x_m, centre_y_m=s.y_m, centre_depth_m=s.depth_m, radius_m=sphere.radius_m)
    equator = LineString(model.equator_xy_m())
    base = {"radius_m": sphere.radius_m, "enclosed_radius_m": sphere.enclosed_radius_m, "sighting": s.index}
    try:
        placed = place_sphere(sphere, (s.x_m, s.y_m, s.depth_m), scn.terrain)
    except InfeasibleError as exc:
        logger.info("capture at sighting %d: %s", s.index, exc)
        return CagePhase.empty(
            "capturing", t_s, equator, reachable=False, margin_s=-math.inf, cage_length_m=equator.length,
            sphere=model, extra={**base, "reason": str(exc)},
        )  # fmt: skip
    stations = placed.stations_xyd_m
    routes = transit_routes(
        scn.terrain, positions, stations, speed_m_s=cfg.fleet.speed_m_s, allow_unreachable=True
    )
    assignment = assign_vehicles(routes.eta_s)
    bottleneck_s = assignment.bottleneck_eta_s
    timing = check_capture_timing(
        sphere, entity_speed_m_s=cfg.entity.speed_m_s, close_after_s=bottleneck_s,
        fleet_speed_m_s=cfg.fleet.speed_m_s, position_error_m=cfg.cage.margin_s * cfg.entity.speed_m_s,
    )  # fmt: skip
    transits, etas = assigned_transits(routes, assignment.station_vehicle)
    arrival = entity_arrival_s(scn.terrain, (s.x_m, s.y_m), speed_m_s=cfg.entity.speed_m_s)
    model = Sphere(s.x_m, s.y_m, s.depth_m, sphere.radius_m, time_to_capture_s=timing.time_to_capture_s)
    margin_s = timing.margin_m / cfg.entity.speed_m_s
    logger.info(
        "capture at sighting %d: %d of %d stations in water, R %.0f m, closes %.0f s after it, margin %.0f m",
        s.index, len(stations), sphere.auvs, sphere.radius_m, bottleneck_s, timing.margin_m,
    )  # fmt: skip
    return CagePhase(
        "capturing", t_s, equator, 4.0 * math.pi * sphere.radius_m**2, equator.length, stations, stations,
        np.asarray(assignment.station_vehicle), etas, transits, t_s + bottleneck_s,
        t_s + bottleneck_s + margin_s, margin_s, bool(timing.closes_in_time),
        contaminated_polygon(scn.terrain, arrival, bottleneck_s), sphere=model,
        extra={
            **base, "close_after_sighting_s": bottleneck_s, "margin_m": timing.margin_m,
            "time_to_capture_s": timing.time_to_capture_s, "capture_radius_m": timing.capture_radius_m,
            "stations_dropped": len(placed.dropped), "points": sphere.points, "rule": sphere.rule,
        },
    )  # fmt: skip
