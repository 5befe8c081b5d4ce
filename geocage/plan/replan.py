"""Algorithm 1 during a run: planning from where the vehicles are now (for :mod:`geocage.simulate`).

At a later sighting of a simulated run the vehicles are wherever their
routes have taken them. The simulator asks for

* a capturing sphere centred on the sighting
  (:func:`plan_capture_in_run`: :func:`geocage.capture.planning.plan_capture_from`
  under :data:`geocage.capture.planning.RUN_CAPTURE`), else
* a containing cage smaller than the current one
  (:func:`plan_containing_in_run`: the planner's design-time search,
  :func:`geocage.plan.planner.search_containing_cage`, on a window of the
  terrain around the sighting with the vehicles as the fleet's starts).

Both come back as :class:`~geocage.model.CagePhase` in run time (seconds
after the first sighting) with fleet-wide vehicle indices.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Any

import numpy as np
from shapely.geometry import MultiLineString, Point

from geocage.cage.cut import Cage, solve_cage
from geocage.capture.planning import (
    RUN_CAPTURE,
    CapturePlan,
    cage_outline,
    cage_shape,
    plan_capture_from,
    shrink_end_xyz,
)
from geocage.errors import InfeasibleError, InputError
from geocage.model import CagePhase, Scenario, Sighting, Transit
from geocage.plan.evaluate import entity_first_region
from geocage.plan.planner import search_containing_cage
from geocage.reach.fields import assigned_transits, contaminated_mask, entity_arrival_s, fleet_arrival_s
from geocage.terrain.read import Terrain, crop_terrain

__all__ = ["cage_of", "explain_no_cage", "plan_capture_in_run", "plan_containing_in_run", "replan_window"]

logger = logging.getLogger(__name__)


def plan_capture_in_run(
    scn: Scenario, sighting: Sighting, t_sight: float, depart_s: float, vehicle_xyz_m: np.ndarray
) -> tuple[CagePhase, np.ndarray, np.ndarray, Any] | None:
    """A capturing sphere centred on the sighting, the vehicles leaving from where they are at ``depart_s``.

    Returns
    -------
    (CagePhase, centre (3,), unit-hull planes (n, 4), CaptureSphere) or None
        The reachable sphere with the largest margin whose shrink stays
        hole-free (:data:`geocage.capture.planning.RUN_CAPTURE`); else the best
        unreachable one (``reachable`` False); None if no sphere can be
        placed and timed at all.
    """

    found = plan_capture_from(
        scn, vehicle_xyz_m, sighting, sighting_s=t_sight, depart_s=depart_s, policy=RUN_CAPTURE
    )
    option = found.best
    if option is None:
        return None
    return _capture_phase(scn, found), option.centre_xyz_m, option.sphere.hull_planes(), option.sphere


def _capture_phase(scn: Scenario, found: CapturePlan) -> CagePhase:
    """The run's capturing phase of the best sphere (no routes kept if it is not assigned)."""
    cfg, option = scn.config, found.best
    sph, t_sight = option.sphere, found.sighting_s
    stations = np.asarray(option.placed.stations_xyd_m, float)
    n = len(stations)
    if option.assignment is None:  # not reachable: no routes worth keeping
        sv, etas, transits = np.arange(n), np.full(n, np.inf), ()
        close = math.inf
    else:
        sv = np.asarray(option.assignment.station_vehicle, int)
        transits, etas = assigned_transits(option.routes, sv)
        close = found.depart_s + float(option.assignment.bottleneck_eta_s)
    centre = [float(v) for v in option.centre_xyz_m]
    model_sphere, ring = cage_outline(option, time_to_capture_s=option.time_to_capture_s)
    reach_m = cfg.entity.speed_m_s * (close - t_sight) if math.isfinite(close) else sph.radius_m
    equator = MultiLineString([ring])
    return CagePhase(
        "capturing", t_sight, equator, 0.0, ring.length, stations, stations.copy(), sv, etas,
        transits, close, math.inf,
        option.timing.margin_m / cfg.entity.speed_m_s, found.reachable,
        Point(centre[0], centre[1]).buffer(max(reach_m, 1e-3)), sphere=model_sphere,
        capture_xyz_m=shrink_end_xyz(option),
        extra={
            "shape": cage_shape(option),
            "margin_m": float(option.timing.margin_m),
            "auvs": int(sph.auvs),
            "stations_in_water": n,
            "radius_m": float(sph.radius_m),
            "enclosed_radius_m": float(sph.enclosed_radius_m),
            "close_after_sighting_s": float(close - t_sight) if math.isfinite(close) else None,
            "capture_radius_m": option.capture_radius_m,
            "time_to_capture_s": option.time_to_capture_s,
        },
    )  # fmt: skip


def replan_window(
    scn: Scenario, s: Sighting, vehicle_xyz_m: np.ndarray, within_region: Any = None
) -> tuple[tuple[int, int], tuple[int, int]]:
    """Rows and columns of the terrain window a containing cage from ``s`` is searched in.

    With vehicles at most D from the sighting, a cage closes after about
    ``(D + ρ) / v_p`` and must then hold radius ``ρ = v_e (D + ρ) / v_p``; the
    window is three times that plus two sensor ranges. Its frame is an
    escape for the entity, so a cage found in it is a true cage. A smaller
    cage than the current one lies inside that cage's inside region
    ``within_region`` (which bounds the window).
    """
    cfg, terrain, veh = scn.config, scn.terrain, vehicle_xyz_m
    v_e, v_p = cfg.entity.speed_m_s, cfg.fleet.speed_m_s
    d = float(np.max(np.hypot(veh[:, 0] - s.x_m, veh[:, 1] - s.y_m)))
    rho = v_e * d / max(v_p - v_e, 0.1 * v_p)
    half = math.ceil((3.0 * rho + 2.0 * cfg.sensor.range_m) / terrain.cell_size_m) + 10
    r, c = terrain.rowcol(s.x_m, s.y_m)
    rows, cols = [r - half, r + half + 1], [c - half, c + half + 1]
    if within_region is not None:
        left, bottom, right, top = within_region.bounds
        (rt, cl), (rb, cr) = terrain.rowcol(left, top), terrain.rowcol(right, bottom)
        rows = [max(rows[0], rt - 3), min(rows[1], rb + 4)]
        cols = [max(cols[0], cl - 3), min(cols[1], cr + 4)]
    return tuple(rows), tuple(cols)


def plan_containing_in_run(
    scn: Scenario,
    s: Sighting,
    t_sight: float,
    depart_s: float,
    vehicle_xyz_m: np.ndarray,
    *,
    within_region: Any = None,
    within_volume_m3: float | None = None,
) -> tuple[CagePhase, Cage, float, Terrain] | None:
    """The smallest reachable containing cage from a later sighting, vehicles where they are now.

    Runs the planner's design-time search (:func:`geocage.plan.planner.search_containing_cage`)
    on a window of the terrain (:func:`replan_window`) with the vehicles inside it.

    Parameters
    ----------
    within_region, within_volume_m3 :
        The current cage's inside region and water volume, if a new cage
        must be smaller than it.

    Returns
    -------
    (CagePhase in run time with fleet-wide vehicle indices, Cage, inside water volume m3, window terrain)
        or None if no reachable cage (smaller than the current one) exists.
    """
    cfg, veh = scn.config, vehicle_xyz_m
    rows, cols = replan_window(scn, s, veh, within_region)
    sub = crop_terrain(scn.terrain, rows, cols)
    fleet = [v for v, p in enumerate(veh) if _in_water(sub, p)]
    if not fleet or not _in_water(sub, (s.x_m, s.y_m, 0.0)):
        return None
    seabed = float(sub.depth_m[sub.rowcol(s.x_m, s.y_m)])
    local = Sighting(s.x_m, s.y_m, min(s.depth_m, seabed), s.time, 0)
    window = Scenario(
        config=cfg,
        terrain=sub,
        sightings=(local,),
        starts_xyz_m=veh[fleet].copy(),
        deploy_s=max(0.0, depart_s - t_sight),
    )
    try:
        phase, _trace, _why = search_containing_cage(window)
    except (InfeasibleError, InputError) as exc:
        logger.info("no containing cage from the sighting at %.0f s: %s", t_sight, exc)
        return None
    if phase is None or not phase.reachable or len(phase.stations_xyz_m) == 0:
        return None
    arrival = entity_arrival_s(sub, (s.x_m, s.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread)
    cage = cage_of(window, phase, arrival)
    volume = float(np.nansum(np.where(cage.inside & sub.water, sub.depth_m, 0.0)) * sub.cell_size_m**2)
    if within_volume_m3 is not None and volume >= within_volume_m3:
        return None
    idx = np.asarray(fleet)
    transits = tuple(
        Transit(int(idx[t.auv_id - 1]) + 1, t.path_xyz_m, t.length_m, t.eta_s) for t in phase.transits
    )
    phase = replace(
        phase,
        station_vehicle=idx[np.asarray(phase.station_vehicle, int)],
        transits=transits,
        close_s=t_sight + phase.close_s,
        design_s=t_sight + phase.design_s,
    )
    return phase, cage, volume, sub


def cage_of(scn: Scenario, phase: CagePhase | None, arrival_s: np.ndarray) -> Cage | None:
    """The min cut behind a containing phase.

    Taken from ``phase.extra["cage"]``, where the planner keeps it. A phase
    without it gets the min cut around the contaminated set at its design
    time; a mismatch with the phase's wall is logged (the guarantee checks
    would then test a different cage).
    """
    if phase is None or phase.cage_type != "containing":
        return None
    cage = phase.extra.get("cage")
    if isinstance(cage, Cage):
        return cage
    mask = contaminated_mask(arrival_s, phase.design_s)
    cage = solve_cage(scn.terrain, mask, neighbourhood=scn.config.cage.neighbourhood)
    if not math.isclose(cage.length_m, phase.cage_length_m, rel_tol=1e-6, abs_tol=1e-3):
        logger.warning(
            "re-solved cage line %.1f m differs from the planned %.1f m", cage.length_m, phase.cage_length_m
        )
    return cage


def explain_no_cage(scn: Scenario, arrival_s: np.ndarray, why: str) -> str:
    """Say so when it is the fleet that is too slow: the entity outruns it to the map edge."""
    cfg = scn.config
    fleet_s = scn.deploy_s + fleet_arrival_s(scn.terrain, scn.starts_xyz_m, speed_m_s=cfg.fleet.speed_m_s)
    first = entity_first_region(scn, arrival_s, fleet_s)
    edge = scn.terrain.unknown.copy()
    edge[[0, -1], :] = True
    edge[:, [0, -1]] = True
    if not (first & edge & ~scn.terrain.land).any():
        return why
    return (
        f"{why}. The entity ({cfg.entity.speed_m_s} m/s) reaches the map edge or unknown water before any "
        f"vehicle ({cfg.fleet.speed_m_s} m/s, deploying {scn.deploy_s:.0f} s after the sighting) could stand "
        "in its way: the fleet is too slow or starts too far away; a faster fleet, closer starts or an "
        "earlier deployment would make a cage"
    )


def _in_water(terrain: Terrain, p) -> bool:
    r, c = terrain.rowcol(float(p[0]), float(p[1]))
    return terrain.contains(r, c) and bool(terrain.water[r, c])
