"""The capturing cage at a later sighting, on real terrain (Algorithm 1, capture branch).

At a sighting after the containing cage has closed, the vehicles are close
to the entity: the planner asks whether a capturing sphere centred on the
sighting can be closed before the entity can reach it. The sphere is fitted
into the terrain (:func:`geocage.sphere.place_sphere`: stations above the
surface or in the seabed are dropped where the boundary closes the cage),
and the vehicles are assigned by bottleneck assignment from where they are at
the sighting. The cage closes in time when ``v_e (t_close - t_sighting) +
margin <= enclosed radius`` (:func:`geocage.sphere.check_capture_timing`,
margin = the sphere's own slack plus ``cage.margin_s × v_e``). Then it
shrinks radially at fleet speed until it has swept its inside.

:func:`plan_capture_from` plans it from any vehicle positions, under a
:class:`CapturePolicy`:

* :data:`PLAN_CAPTURE` (the planner, :func:`plan_capture`): one sphere of
  every vehicle (the most vehicles give the largest hole-free radius) sized
  for the planning range, routed on the whole terrain;
* :data:`RUN_CAPTURE` (the simulator, from the vehicles' true positions in a
  run): spheres of 4 ... fleet-size vehicles sized for the true range, timed
  on quick routes; the reachable one with the largest margin wins.

Both claim only spheres that can be flown as planned: the centre is moved
into the water column (a sighting at the surface), the shrink stays
hole-free with the stations kept in water, and the capture radius allows for
dropped stations.

Where no sphere closes in time (shallow water: the sphere is wider than the
water is deep), a capturing *cylinder* (:mod:`geocage.cylinder`, beyond the
paper) is tried with the same routing, assignment and timing: a regular
N-gon of stations around the sighting, surface to seabed, proven hole-free
down to its capture radius. Sizes are tried from 4 vehicles up and the first
that closes in time is taken: the fewest vehicles (no station to spare, so
each one matters) and the smallest ring to shrink.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import LineString

from geocage._reach_kernels import segment_clear
from geocage._simulate_kernels import crop_terrain
from geocage.assign import Assignment, assign_vehicles
from geocage.cylinder import CaptureCylinder, PlacedCylinder, place_cylinder
from geocage.errors import InfeasibleError, InputError
from geocage.model import Sighting, Sphere
from geocage.reach import (
    TransitRoutes,
    assigned_transits,
    contaminated_polygon,
    entity_arrival_s,
    transit_routes,
)
from geocage.sphere import (
    CaptureSphere,
    CaptureTiming,
    PlacedSphere,
    capture_sphere,
    check_capture_timing,
    place_sphere,
)

if TYPE_CHECKING:
    from geocage.planner import CagePhase, Scenario
    from geocage.terrain import Terrain

__all__ = [
    "PLAN_CAPTURE",
    "RUN_CAPTURE",
    "CaptureOption",
    "CapturePlan",
    "CapturePolicy",
    "cage_area_m2",
    "cage_outline",
    "cage_shape",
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
_WINDOW_PAD = 10  # cells around the vehicles and stations for quick routes


@dataclass(frozen=True, slots=True)
class CapturePolicy:
    """How :func:`plan_capture_from` looks for a capturing sphere.

    Attributes
    ----------
    sizes : tuple of int or None
        Vehicle counts of the spheres to try (those up to the fleet size);
        None: one sphere of every vehicle.
    planning_range : bool
        Size the spheres for ``sensor.planning_range_m`` (True) or for the
        true ``sensor.range_m``.
    quick_routes : bool
        Time each sphere first on straight lines that ignore land (a lower
        bound: if even that is late, no route helps), then on straight lines
        through known water, then on routes in a window around the vehicles
        and stations; a sphere whose stations cannot all be assigned is
        skipped. False: routes on the whole terrain, and an unassignable
        sphere raises InfeasibleError.
    executable : bool
        Keep only spheres that can be flown as planned: the kept
        stations must still close the cage at smaller radii of the shrink,
        and the shrink ends at :func:`capture_radius_m`.
    """

    sizes: tuple[int, ...] | None = None
    planning_range: bool = True
    quick_routes: bool = False
    executable: bool = False


PLAN_CAPTURE = CapturePolicy(executable=True)  # claim only captures that can be flown as planned
RUN_CAPTURE = CapturePolicy(
    sizes=(4, 5, 6, 8, 10, 12, 14, 16, 20, 24, 32, 48, 64),
    planning_range=False,
    quick_routes=True,
    executable=True,
)


@dataclass(frozen=True, slots=True, eq=False)
class CaptureOption:
    """One capturing sphere evaluated from given vehicle positions.

    Attributes
    ----------
    sphere : CaptureSphere or CaptureCylinder
        The open-water design (a cylinder: already fitted into the terrain).
    centre_xyz_m : ndarray, shape (3,)
        Its centre (x_m, y_m, depth_m).
    placed : PlacedSphere or None
        Fitted into the terrain; None if it cannot be (``reason`` says why).
    timing : CaptureTiming or None
        Whether it closes in time (None: not placed, or not assignable).
    routes : TransitRoutes or None
        The routes the assignment was made on (None: only the straight-line
        lower bound was timed, and it is already late).
    assignment : Assignment or None
    capture_radius_m, time_to_capture_s : float
        Where the shrink ends and how long it takes.
    reason : str
        Why it was not placed or not assigned ("" otherwise).
    """

    sphere: CaptureSphere | CaptureCylinder
    centre_xyz_m: np.ndarray
    placed: PlacedSphere | PlacedCylinder | None
    timing: CaptureTiming | None = None
    routes: TransitRoutes | None = None
    assignment: Assignment | None = None
    capture_radius_m: float = math.nan
    time_to_capture_s: float = math.nan
    reason: str = ""

    @property
    def closes_in_time(self) -> bool:
        """Assigned and timed, and the cage closes before the entity can reach a hole."""
        return self.assignment is not None and self.timing is not None and bool(self.timing.closes_in_time)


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


def capture_radius_m(sphere: CaptureSphere, placed: PlacedSphere) -> float:
    """Radius at which the shrinking sphere has sensed all of its inside.

    With every station in water that is ``sphere.capture_radius_m`` (r_s: the
    hull then lies in the union of the balls). When stations were dropped
    (above the surface, in the seabed or on land) that argument needs the
    dropped balls too, and a water point near them can be slightly beyond r_s
    from every kept station (seen on Kattegat: the centre 2.5 m above the
    stations' plane at R = r_s). Then the shrink goes on to r_s / 2, where
    every point of the hull is within 2 R <= r_s of each kept station.
    """
    if len(placed.kept) == sphere.auvs:
        return float(sphere.capture_radius_m)
    return min(float(sphere.capture_radius_m), 0.5 * float(sphere.sensor_range_m))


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
    centre, shift_m = _sphere_centre(scn.terrain, sighting)
    options: list[CaptureOption] = []
    chosen = None
    if centre is not None:
        sizes = (len(veh),) if policy.sizes is None else tuple(k for k in policy.sizes if k <= len(veh))
        ctx = _Context(scn, veh, centre, shift_m, sighting_s, depart, policy)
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
    """Vehicle counts of the cylinders to try, fewest first, up to the fleet."""
    return tuple(sorted({k for k in (*_CYLINDER_SIZES, fleet) if 3 <= k <= fleet}))


def _by_margin(options) -> list[CaptureOption]:
    """The timed options, largest margin first (ties keep their order)."""
    return sorted((o for o in options if o.timing is not None), key=lambda o: -o.timing.margin_m)


@functools.lru_cache(maxsize=64)
def _sphere(n: int, sensor_range_m: float, points: str, rule: str) -> CaptureSphere:
    return capture_sphere(n, sensor_range_m, points=points, rule=rule)


def _sphere_centre(terrain: Terrain, s: Sighting) -> tuple[tuple[float, float, float] | None, float]:
    """Centre of a sphere at a sighting, and how far it moved.

    The depth moves just inside the water column (a sighting at the surface,
    or at the bilinear seabed under it); None where the seabed leaves none.
    The move joins the position error of the timing.
    """
    seabed = float(terrain.depth_at(s.x_m, s.y_m)[0])
    if not (math.isfinite(seabed) and seabed > 0):
        return None, 0.0
    eps = min(0.5, seabed / 4.0)
    depth = min(max(s.depth_m, eps), seabed - eps)
    return (s.x_m, s.y_m, depth), abs(depth - s.depth_m)


@dataclass(frozen=True, slots=True, eq=False)
class _Context:
    """One call of :func:`plan_capture_from`: what every sphere size shares."""

    scn: Scenario
    veh: np.ndarray
    centre: tuple[float, float, float]
    shift_m: float
    sighting_s: float
    depart_s: float
    policy: CapturePolicy

    def evaluate(self, n: int) -> CaptureOption:
        """Place, route, assign and time the sphere of ``n`` vehicles."""
        cfg, policy = self.scn.config, self.policy
        range_m = cfg.sensor.planning_range_m if policy.planning_range else cfg.sensor.range_m
        sph = _sphere(n, range_m, cfg.capture.points, cfg.capture.rule)
        centre = np.asarray(self.centre, dtype=float)
        caught = (InfeasibleError, InputError) if policy.executable else InfeasibleError
        try:
            placed = place_sphere(sph, self.centre, self.scn.terrain)
        except caught as exc:
            logger.info("capture sphere of %d at (%.0f, %.0f): %s", n, centre[0], centre[1], exc)
            return CaptureOption(sph, centre, None, reason=str(exc))
        targets = np.asarray(placed.stations_xyd_m, dtype=float)
        cap_r = capture_radius_m(sph, placed) if policy.executable else float(sph.capture_radius_m)
        ttc = max(sph.radius_m - cap_r, 0.0) / cfg.fleet.speed_m_s
        option = CaptureOption(sph, centre, placed, capture_radius_m=cap_r, time_to_capture_s=ttc)
        if not 0 < len(targets) <= len(self.veh):
            return replace(option, reason=f"{len(targets)} stations in water for {len(self.veh)} vehicles")
        return self._route(option, targets)

    def evaluate_cylinder(self, n: int) -> CaptureOption | None:
        """Place, route, assign and time the capturing cylinder of ``n`` vehicles (None: none fits)."""
        cfg, policy = self.scn.config, self.policy
        range_m = cfg.sensor.planning_range_m if policy.planning_range else cfg.sensor.range_m
        try:
            cyl, placed = place_cylinder(self.scn.terrain, self.centre[:2], n, range_m)
        except (InfeasibleError, InputError) as exc:
            logger.info("capture cylinder of %d: %s", n, exc)
            return None
        centre = np.asarray(placed.centre_xyd_m, dtype=float)  # the axis, at the stations' mean depth
        ttc = max(cyl.radius_m - cyl.capture_radius_m, 0.0) / cfg.fleet.speed_m_s
        option = CaptureOption(
            cyl, centre, placed, capture_radius_m=cyl.capture_radius_m, time_to_capture_s=ttc
        )
        try:
            return self._route(option, np.asarray(placed.stations_xyd_m, dtype=float))
        except InfeasibleError as exc:  # a station no vehicle can reach: the next size may do
            return replace(option, reason=str(exc))

    def _route(self, option: CaptureOption, targets: np.ndarray) -> CaptureOption:
        """Route, assign and time an option's stations (quick routes if the policy says so).

        Raises InfeasibleError, on routes over the whole terrain, if a station is unreachable.
        """
        if self.policy.quick_routes:
            return self._quick(option, targets)
        routes = transit_routes(
            self.scn.terrain,
            self.veh,
            targets,
            speed_m_s=self.scn.config.fleet.speed_m_s,
            allow_unreachable=True,
        )
        assignment = assign_vehicles(routes.eta_s)
        return replace(
            option, timing=self._timing(option.sphere, assignment), routes=routes, assignment=assignment
        )

    def _timing(self, sph: CaptureSphere | CaptureCylinder, assignment: Assignment) -> CaptureTiming:
        cfg = self.scn.config
        return check_capture_timing(
            sph,
            entity_speed_m_s=cfg.entity.speed_m_s,
            close_after_s=self.depart_s - self.sighting_s + assignment.bottleneck_eta_s,
            fleet_speed_m_s=cfg.fleet.speed_m_s,
            position_error_m=self.shift_m + cfg.cage.margin_s * cfg.entity.speed_m_s,
        )

    def _quick(self, option: CaptureOption, targets: np.ndarray) -> CaptureOption:
        """Straight-line bound, then straight lines through known water, then windowed routes."""
        v_p = self.scn.config.fleet.speed_m_s
        bound_eta = np.linalg.norm(self.veh[:, None, :] - targets[None, :, :], axis=2) / v_p
        try:
            bound = self._timing(option.sphere, assign_vehicles(bound_eta))
        except InfeasibleError as exc:
            return replace(option, reason=str(exc))
        option = replace(option, timing=bound)
        if not bound.closes_in_time:
            return option
        for route_all in (self._straight_routes, self._window_routes):  # the window only if needed
            routes = route_all(targets)
            try:
                assignment = assign_vehicles(routes.eta_s)
            except InfeasibleError:
                continue
            option = replace(
                option, timing=self._timing(option.sphere, assignment), routes=routes, assignment=assignment
            )
            if option.timing.closes_in_time:
                break
        return option

    def _straight_routes(self, targets: np.ndarray) -> TransitRoutes:
        """Straight transits where the segment touches only known water (else eta inf)."""
        terrain, v_p = self.scn.terrain, self.scn.config.fleet.speed_m_s
        eta = np.full((len(self.veh), len(targets)), np.inf)
        paths: list[list[np.ndarray | None]] = [[None] * len(targets) for _ in self.veh]
        for v, p in enumerate(self.veh):
            for j, q in enumerate(targets):
                if _clear_known(terrain, p, q):
                    eta[v, j] = float(np.linalg.norm(q - p)) / v_p
                    paths[v][j] = np.vstack([p, q])
        return _timed_routes(eta, paths, v_p)

    def _window_routes(self, targets: np.ndarray) -> TransitRoutes:
        """Routes through known water on a window around the vehicles and the stations."""
        terrain, v_p = self.scn.terrain, self.scn.config.fleet.speed_m_s
        pts = np.vstack([self.veh, targets])
        (r0, c0), (r1, c1) = (
            terrain.rowcol(pts[:, 0].min(), pts[:, 1].max()),
            terrain.rowcol(pts[:, 0].max(), pts[:, 1].min()),
        )
        pad = _WINDOW_PAD
        sub = crop_terrain(terrain, (r0 - pad, r1 + pad + 1), (c0 - pad, c1 + pad + 1))
        try:
            routes = transit_routes(sub, self.veh, targets, speed_m_s=v_p, allow_unreachable=True)
        except (InputError, InfeasibleError):
            none = [[None] * len(targets) for _ in self.veh]
            return _timed_routes(np.full((len(self.veh), len(targets)), np.inf), none, v_p)
        return _timed_routes(routes.eta_s, [list(row) for row in routes.paths], v_p)


def _timed_routes(eta: np.ndarray, paths: list[list[np.ndarray | None]], speed_m_s: float) -> TransitRoutes:
    """Routes whose lengths are their ETAs at fleet speed (how the simulator times transits)."""
    return TransitRoutes(eta, eta * speed_m_s, speed_m_s, tuple(tuple(row) for row in paths))


def _clear_known(terrain: Terrain, a: np.ndarray, b: np.ndarray) -> bool:
    """True if the horizontal segment a-b touches only known water cells."""
    x0, y0, cell = float(terrain.transform.c), float(terrain.transform.f), float(terrain.cell_size_m)
    return segment_clear(
        terrain.water,
        np.array([(y0 - a[1]) / cell, (a[0] - x0) / cell]),
        np.array([(y0 - b[1]) / cell, (b[0] - x0) / cell]),
    )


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
    """
    s = scn.sightings[sighting_index]
    t_s = (s.time - scn.sightings[0].time).total_seconds()
    found = plan_capture_from(scn, vehicle_positions_at(scn, containing, t_s), s, sighting_s=t_s)
    return _planned_phase(scn, found)


def _planned_phase(scn: Scenario, found: CapturePlan) -> CagePhase:
    """The planner's capturing phase: the chosen cage, else the best timed one, else the first tried."""
    from geocage.planner import CagePhase

    cfg, s, t_s = scn.config, found.sighting, found.sighting_s
    option = found.best if found.best is not None else found.options[0]
    sphere = option.sphere
    model, ring = cage_outline(option)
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
    transits, etas = assigned_transits(option.routes, assignment.station_vehicle)
    arrival = entity_arrival_s(scn.terrain, (s.x_m, s.y_m), speed_m_s=cfg.entity.speed_m_s)
    if model is not None:
        model = Sphere(s.x_m, s.y_m, s.depth_m, sphere.radius_m, time_to_capture_s=timing.time_to_capture_s)
    margin_s = timing.margin_m / cfg.entity.speed_m_s
    logger.info(
        "capture %s at sighting %d: %d of %d stations in water, R %.0f m, closes %.0f s after, margin %.0f m",
        base["shape"], s.index, len(stations), sphere.auvs, sphere.radius_m, bottleneck_s, timing.margin_m,
    )  # fmt: skip
    return CagePhase(
        "capturing", t_s, ring, cage_area_m2(option), ring.length, stations, stations,
        np.asarray(assignment.station_vehicle), etas, transits, t_s + bottleneck_s,
        t_s + bottleneck_s + margin_s, margin_s, bool(timing.closes_in_time),
        contaminated_polygon(scn.terrain, arrival, bottleneck_s), sphere=model,
        capture_xyz_m=shrink_end_xyz(option),
        extra={
            **base, "close_after_sighting_s": bottleneck_s, "margin_m": timing.margin_m,
            "time_to_capture_s": timing.time_to_capture_s, "capture_radius_m": timing.capture_radius_m,
            "stations_dropped": len(option.placed.dropped), "points": sphere.points, "rule": sphere.rule,
        },
    )  # fmt: skip


def cage_shape(option: CaptureOption) -> str:
    """ "cylinder" or "sphere"."""
    return "cylinder" if isinstance(option.sphere, CaptureCylinder) else "sphere"


def cage_outline(option: CaptureOption) -> tuple[Sphere | None, LineString]:
    """The sphere model (None for a cylinder) and the cage's trace: the sphere's equator or the N-gon."""
    sph = option.sphere
    c = option.centre_xyz_m
    if isinstance(sph, CaptureCylinder):
        xy = np.asarray(option.placed.stations_xyd_m)[:, :2]
        return None, LineString(np.vstack([xy, xy[:1]]))
    model = Sphere(
        centre_x_m=float(c[0]), centre_y_m=float(c[1]), centre_depth_m=float(c[2]), radius_m=sph.radius_m
    )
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
    axes = np.array([1.0, 1.0, 0.0]) if isinstance(option.sphere, CaptureCylinder) else np.ones(3)
    scale = option.capture_radius_m / float(option.placed.radius_m)
    return centre + (1.0 + (scale - 1.0) * axes) * (stations - centre)


def cage_area_m2(option: CaptureOption) -> float:
    """Area of the cage's surface: the sphere's, or the N-gon's wall down to its sizing depth."""
    sph = option.sphere
    if isinstance(sph, CaptureCylinder):
        return 2.0 * sph.auvs * sph.radius_m * math.sin(math.pi / sph.auvs) * sph.depth_m
    return 4.0 * math.pi * sph.radius_m**2
