"""Capture options for :mod:`geocage.capture.planning` (private): what to try, and one evaluated option.

:class:`CapturePolicy` says which capturing cages to try and how to time
them; :class:`CaptureOption` is one sphere or cylinder evaluated from given
vehicle positions. ``Context`` places, routes, assigns and times them (on
the whole terrain, or quickly: a straight-line bound, straight lines through
known water, then routes in a window). The module notes of
:mod:`geocage.capture.planning` say how options are chosen.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from geocage.capture.cylinder import CaptureCylinder, PlacedCylinder, place_cylinder
from geocage.capture.sphere import (
    CaptureSphere,
    CaptureTiming,
    PlacedSphere,
    capture_sphere,
    check_capture_timing,
    place_sphere,
)
from geocage.errors import InfeasibleError, InputError
from geocage.fleet.assign import Assignment, assign_vehicles
from geocage.fleet.routing import assign_transits
from geocage.model import Sighting
from geocage.reach import segment_clear
from geocage.reach.fields import TransitRoutes, transit_routes
from geocage.terrain.read import crop_terrain

if TYPE_CHECKING:
    from geocage.model import Scenario
    from geocage.terrain.read import Terrain

logger = logging.getLogger(__name__)

_WINDOW_PAD = 10  # cells around the vehicles and stations for quick routes

# The largest sphere (and cylinder) tried: the shipped point table's largest N
# (geocage/data/sphere_points.npz, build_point_table's n_max). Above it the point
# set is optimised afresh, O(N^2) per step (hours for N = 10,000), and such a sphere
# has a radius of tens of sensor ranges: far wider than any water is deep.
SPHERE_MAX_AUVS = 100


@dataclass(frozen=True, slots=True)
class CapturePolicy:
    """How :func:`plan_capture_from` looks for a capturing sphere.

    Attributes
    ----------
    sizes : tuple of int or None
        Vehicle counts of the spheres to try (those up to the fleet size);
        None: one sphere of every vehicle, or of :data:`SPHERE_MAX_AUVS`
        vehicles when the fleet is larger.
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


@functools.lru_cache(maxsize=64)
def _sphere(n: int, sensor_range_m: float, points: str, rule: str) -> CaptureSphere:
    return capture_sphere(n, sensor_range_m, points=points, rule=rule)


def sphere_centre(terrain: Terrain, s: Sighting) -> tuple[tuple[float, float, float] | None, float]:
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
class Context:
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
            logger.debug("capture sphere of %d at (%.0f, %.0f): %s", n, centre[0], centre[1], exc)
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
            logger.debug("capture cylinder of %d: %s", n, exc)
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
        # routes only the pairs the bottleneck can use (the same assignment as routing them all)
        routes, assignment = assign_transits(
            self.scn.terrain, self.veh, targets, speed_m_s=self.scn.config.fleet.speed_m_s
        )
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
