"""The capturing cage at a later sighting, on real terrain (Algorithm 1, capture branch).

At a sighting after the containing cage has closed, the vehicles are close
to the entity: the planner asks whether a capturing sphere centred on the
sighting can be closed before the entity can reach it. The sphere is fitted
into the terrain (:func:`geocage.capture.sphere.place_sphere`: stations above the
surface or in the seabed are dropped where the boundary closes the cage),
and the vehicles are assigned by bottleneck assignment from where they are at
the sighting. The cage closes in time when ``v_e (t_close - t_sighting) +
margin <= enclosed radius`` (:func:`geocage.capture.sphere.check_capture_timing`,
margin = the sphere's own slack plus ``cage.margin_s × v_e``). Then it
shrinks radially at fleet speed until it has swept its inside.

:func:`plan_capture_from` plans it from any vehicle positions, under a
:class:`CapturePolicy`:

* :data:`PLAN_CAPTURE` (the planner, :func:`plan_capture`): one sphere of
  every vehicle (the most vehicles give the largest hole-free radius) sized
  for the planning range, routed on the whole terrain; a fleet of more than
  :data:`~geocage.capture.options.SPHERE_MAX_AUVS` (the shipped point
  table's largest N) flies that many, the bottleneck assignment choosing
  which;
* :data:`RUN_CAPTURE` (the simulator, from the vehicles' true positions in a
  run): spheres of 4 ... fleet-size vehicles sized for the true range, timed
  on quick routes; the reachable one with the largest margin wins.

Both claim only spheres that can be flown as planned: the centre is moved
into the water column (a sighting at the surface), the shrink stays
hole-free with the stations kept in water, and the capture radius allows for
dropped stations.

Where no sphere closes in time (shallow water: the sphere is wider than the
water is deep), a capturing *cylinder* (:mod:`geocage.capture.cylinder`, beyond the
paper) is tried with the same routing, assignment and timing: a regular
N-gon of stations around the sighting, surface to seabed, proven hole-free
down to its capture radius. Sizes are tried from 4 vehicles up and the first
that closes in time is taken: the fewest vehicles (no station to spare, so
each one matters) and the smallest ring to shrink.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import LineString, Point

from geocage.capture.cylinder import CaptureCylinder
from geocage.capture.options import (
    PLAN_CAPTURE,
    RUN_CAPTURE,
    SPHERE_MAX_AUVS,
    CaptureOption,
    CapturePolicy,
    Context,
    capture_radius_m,
    sphere_centre,
)
from geocage.capture.sphere import place_sphere
from geocage.errors import InfeasibleError, InputError
from geocage.model import CagePhase, Sighting, Sphere
from geocage.reach.fields import assigned_transits, contaminated_polygon, entity_arrival_s
from geocage.reach.kernels import forget_water_graph

if TYPE_CHECKING:
    from geocage.model import Scenario
    from geocage.terrain.read import Terrain

__all__ = [
    "PLAN_CAPTURE",
    "RUN_CAPTURE",
    "CaptureOption",
    "CapturePlan",
    "CapturePolicy",
    "cage_area_m2",
    "cage_outline",
    "cage_shape",
    "capture_departure_s",
    "capture_radius_m",
    "plan_capture",
    "plan_capture_from",
    "position_along",
    "shrink_end_xyz",
    "vehicle_positions_at",
]

logger = logging.getLogger(__name__)

_SHRINK_CHECKS = 4
_CYLINDER_SIZES = (4, 6, 8, 10, 12, 16, 20, 24, 32, 48, 64)


@dataclass(frozen=True, slots=True, eq=False)
class CapturePlan:
    """What :func:`plan_capture_from` found at one sighting.

    Attributes
    ----------
    sighting : Sighting
    sighting_s, depart_s : float
        When the entity was seen and when the vehicles leave (s after the
        first sighting).
    options : tuple of CaptureOption
        Every sphere tried, in policy order (empty if the sighting has no
        water column to centre a sphere in).
    chosen : CaptureOption or None
        The reachable sphere with the largest margin (None: none is reachable).
    """

    sighting: Sighting
    sighting_s: float
    depart_s: float
    options: tuple[CaptureOption, ...]
    chosen: CaptureOption | None

    @property
    def reachable(self) -> bool:
        return self.chosen is not None

    @property
    def best(self) -> CaptureOption | None:
        """The chosen sphere, else the timed one with the largest margin, else None."""
        if self.chosen is not None:
            return self.chosen
        return next(iter(_by_margin(self.options)), None)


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


def plan_capture_from(
    scn: Scenario,
    vehicle_xyz_m: np.ndarray,
    sighting: Sighting,
    *,
    sighting_s: float,
    depart_s: float | None = None,
    policy: CapturePolicy = PLAN_CAPTURE,
) -> CapturePlan:
    """Plan a capturing sphere centred on ``sighting`` from the vehicles at ``vehicle_xyz_m``.

    Parameters
    ----------
    scn : Scenario
        The config and terrain (its sightings and starts are not used).
    vehicle_xyz_m : array_like, shape (n_vehicles, 3)
        Where the vehicles are when they leave; row i is vehicle i.
    sighting : Sighting
        Where the entity is seen (the sphere's centre).
    sighting_s : float
        When, in seconds after the first sighting.
    depart_s : float, optional
        When the vehicles leave (default ``sighting_s``); the sphere must
        close ``v_e (depart_s + bottleneck - sighting_s)`` inside its
        enclosed radius.
    policy : CapturePolicy
        Which spheres to try and how to time them (:data:`PLAN_CAPTURE`,
        :data:`RUN_CAPTURE`).

    Returns
    -------
    CapturePlan

    Raises
    ------
    InputError
        Fewer than 4 vehicles for a whole-fleet sphere.
    InfeasibleError
        With ``policy.quick_routes`` off, a station no vehicle can reach.
    """
    veh = np.asarray(vehicle_xyz_m, dtype=float)
    depart = float(sighting_s if depart_s is None else depart_s)
    centre, shift_m = sphere_centre(scn.terrain, sighting)
    options: list[CaptureOption] = []
    chosen = None
    if centre is not None:
        whole = min(len(veh), SPHERE_MAX_AUVS)  # a fleet of thousands: the largest tabled sphere
        sizes = (whole,) if policy.sizes is None else tuple(k for k in policy.sizes if k <= len(veh))
        ctx = Context(scn, veh, centre, shift_m, sighting_s, depart, policy)
        options = [ctx.evaluate(n) for n in sizes]
        chosen = _choose(scn.terrain, options, policy)
        for n in _cylinder_sizes(len(veh)) if chosen is None else ():  # shallow water: try cylinders
            option = ctx.evaluate_cylinder(n)
            if option is not None:
                options.append(option)
                if option.closes_in_time:  # the fewest vehicles that close it: the shortest shrink
                    chosen = option
                    break
    return CapturePlan(sighting, float(sighting_s), depart, tuple(options), chosen)


def _choose(terrain: Terrain, options: list[CaptureOption], policy: CapturePolicy) -> CaptureOption | None:
    """The option that closes in time with the largest margin (and, if asked, can be flown)."""
    return next(
        (
            o
            for o in _by_margin(options)
            if o.closes_in_time and (not policy.executable or _shrink_keeps_cage(terrain, o))
        ),
        None,
    )


def _cylinder_sizes(fleet: int) -> tuple[int, ...]:
    """Vehicle counts of the cylinders to try, fewest first, up to the fleet (at most SPHERE_MAX_AUVS)."""
    top = min(fleet, SPHERE_MAX_AUVS)
    return tuple(sorted({k for k in (*_CYLINDER_SIZES, top) if 3 <= k <= top}))


def _by_margin(options) -> list[CaptureOption]:
    """The timed options, largest margin first (ties keep their order)."""
    return sorted((o for o in options if o.timing is not None), key=lambda o: -o.timing.margin_m)


def _shrink_keeps_cage(terrain: Terrain, option: CaptureOption) -> bool:
    """The kept stations still close the cage at smaller radii of the shrink (a cylinder's is proven)."""
    if isinstance(option.sphere, CaptureCylinder):
        return True
    sph, placed = option.sphere, option.placed
    kept = set(placed.kept.tolist())
    centre = tuple(float(v) for v in option.centre_xyz_m)
    for radius in np.linspace(sph.radius_m, option.capture_radius_m, _SHRINK_CHECKS + 1)[1:]:
        try:
            p = place_sphere(sph, centre, terrain, radius_m=float(radius))
        except (InfeasibleError, InputError):
            return False
        if not set(p.kept.tolist()) <= kept:
            return False
    return True


def plan_capture(scn: Scenario, containing: CagePhase, *, sighting_index: int = -1) -> CagePhase:
    """Plan the capturing sphere at a later sighting; ``reachable`` says whether it closes in time.

    The vehicles start where they are on the containing cage at the
    sighting (:func:`vehicle_positions_at`); the sphere is planned by
    :func:`plan_capture_from` under :data:`PLAN_CAPTURE`.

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

    Notes
    -----
    The planner routes nothing after the capture, so once its routes are
    made the terrain's water graphs are dropped
    (:func:`geocage.reach.kernels.forget_water_graph`; a later routing
    builds them again): the entity's arrival field at this sighting, which
    builds the corner lattice, then does not hold a second raster graph.
    """
    s = scn.sightings[sighting_index]
    t_s = (s.time - scn.sightings[0].time).total_seconds()
    depart_s = capture_departure_s(scn, t_s)
    if depart_s > t_s:
        logger.info(
            "sighting %d comes %.0f s before the fleet deploys; the capture leaves at the deployment",
            s.index, depart_s - t_s,
        )  # fmt: skip
    veh = vehicle_positions_at(scn, containing, depart_s)
    found = plan_capture_from(scn, veh, s, sighting_s=t_s, depart_s=depart_s)
    # the planner's last routes are made: the water graphs go before the entity's field is computed
    forget_water_graph(scn.terrain.water)
    return _planned_phase(scn, found)


def capture_departure_s(scn: Scenario, sighting_s: float) -> float:
    """When the vehicles leave for a capture at a sighting ``sighting_s`` s after the first one.

    Not before the sighting (the sphere is centred on it) and not before the
    fleet deploys (``scn.deploy_s``, itself never before the first sighting):
    a sighting made before the deployment is captured from the deployment,
    the vehicles then still at their starts.
    """
    return max(float(sighting_s), float(scn.deploy_s))


def _planned_phase(scn: Scenario, found: CapturePlan) -> CagePhase:
    """The planner's capturing phase: the chosen cage, else the best timed one, else the first tried."""
    cfg, s, t_s = scn.config, found.sighting, found.sighting_s
    option = found.best if found.best is not None else found.options[0]
    sphere = option.sphere
    model, ring = cage_outline(option, centre_xyz_m=(s.x_m, s.y_m, s.depth_m))
    base = {
        "shape": cage_shape(option), "radius_m": sphere.radius_m,
        "enclosed_radius_m": sphere.enclosed_radius_m, "sighting": s.index,
    }  # fmt: skip
    if option.timing is None:
        return CagePhase.empty(
            "capturing", t_s, ring, reachable=False, margin_s=-math.inf, cage_length_m=ring.length,
            sphere=model, extra={**base, "reason": option.reason},
        )  # fmt: skip
    stations, timing, assignment = option.placed.stations_xyd_m, option.timing, option.assignment
    bottleneck_s = assignment.bottleneck_eta_s
    close_s = found.depart_s + bottleneck_s  # the vehicles leave at depart_s (not before the deployment)
    transits, etas = assigned_transits(option.routes, assignment.station_vehicle)
    arrival = entity_arrival_s(scn.terrain, (s.x_m, s.y_m), speed_m_s=cfg.entity.speed_m_s)
    model, _ = cage_outline(
        option, centre_xyz_m=(s.x_m, s.y_m, s.depth_m), time_to_capture_s=timing.time_to_capture_s
    )
    margin_s = timing.margin_m / cfg.entity.speed_m_s
    logger.info(
        "capture %s at sighting %d: %d of %d stations in water, R %.0f m, closes %.0f s after, margin %.0f m",
        base["shape"], s.index, len(stations), sphere.auvs, sphere.radius_m, close_s - t_s, timing.margin_m,
    )  # fmt: skip
    return CagePhase(
        "capturing", t_s, ring, cage_area_m2(option), ring.length, stations, stations,
        np.asarray(assignment.station_vehicle), etas, transits, close_s,
        close_s + margin_s, margin_s, bool(timing.closes_in_time),
        _capture_area(scn, s, arrival, close_s - t_s), sphere=model,
        capture_xyz_m=shrink_end_xyz(option),
        extra={
            **base, "close_after_sighting_s": close_s - t_s, "margin_m": timing.margin_m,
            "time_to_capture_s": timing.time_to_capture_s, "capture_radius_m": timing.capture_radius_m,
            "stations_dropped": len(option.placed.dropped), "points": sphere.points, "rule": sphere.rule,
        },
    )  # fmt: skip


def _capture_area(scn: Scenario, s: Sighting, arrival_s: np.ndarray, after_s: float):
    """Where the entity may be ``after_s`` after sighting ``s``: the cells it reaches, within straight reach.

    The cells alone over-state it by up to a work cell, which on a coarse
    grid reaches past a capturing sphere that holds the entity.
    """
    cells = contaminated_polygon(scn.terrain, arrival_s, after_s)
    reach = Point(s.x_m, s.y_m).buffer(max(scn.config.entity.speed_m_s * after_s, 1e-3), quad_segs=32)
    return cells.intersection(reach)


def cage_shape(option: CaptureOption) -> str:
    """ "cylinder" or "sphere"."""
    return "cylinder" if isinstance(option.sphere, CaptureCylinder) else "sphere"


def cage_outline(
    option: CaptureOption, *, centre_xyz_m=None, time_to_capture_s: float | None = None
) -> tuple[Sphere | None, LineString]:
    """The sphere model (None for a cylinder) and the cage's trace: the sphere's equator or the N-gon.

    ``centre_xyz_m`` (default the option's centre) and ``time_to_capture_s`` go into the model.
    """
    sph = option.sphere
    c = option.centre_xyz_m if centre_xyz_m is None else centre_xyz_m
    if isinstance(sph, CaptureCylinder):
        return None, sph.trace((float(c[0]), float(c[1])))
    model = Sphere(float(c[0]), float(c[1]), float(c[2]), sph.radius_m, time_to_capture_s=time_to_capture_s)
    return model, LineString(model.equator_xy_m())


def shrink_end_xyz(option: CaptureOption) -> np.ndarray | None:
    """Where each kept station is when the shrink reaches the capture radius, (n, 3) (x, y, depth).

    A sphere shrinks towards its centre, a cylinder towards its axis with each
    vehicle holding its depth (as the simulator moves them). None if not placed.
    """
    if option.placed is None:
        return None
    stations = np.asarray(option.placed.stations_xyd_m, dtype=float)
    centre = np.asarray(option.centre_xyz_m, dtype=float)
    scale = option.capture_radius_m / float(option.placed.radius_m)
    return centre + (1.0 + (scale - 1.0) * option.sphere.shrink_axes) * (stations - centre)


def cage_area_m2(option: CaptureOption) -> float:
    """Area of the cage's surface: the sphere's, or the N-gon's wall down to its sizing depth."""
    sph = option.sphere
    if isinstance(sph, CaptureCylinder):
        return 2.0 * sph.auvs * sph.radius_m * math.sin(math.pi / sph.auvs) * sph.depth_m
    return 4.0 * math.pi * sph.radius_m**2
