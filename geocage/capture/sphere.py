"""The capturing cage: N stations on a sphere whose sensor balls leave no hole.

Pipeline (the paper's Algorithm 3, made exact): the points, their Delaunay
faces and the hole-free radius come from :mod:`geocage.capture.sphere_points`
(:func:`~geocage.capture.sphere_points.solve_thomson` or
:func:`~geocage.capture.sphere_points.optimise_covering`,
:func:`~geocage.capture.sphere_points.cage_radius`); this module builds the cage from
them (:func:`capture_sphere` does the open-water part in one call), fits the
sphere into the terrain (:func:`place_sphere`), checks it closes in time
(:func:`check_capture_timing`) and shrinks it onto the entity
(:func:`shrink_schedule`, :func:`shrink_in_terrain`). The paper's Table I is
:func:`geocage.capture.sphere_points.table1`.

Notes
-----
Stations ``p_i = R u_i`` (|u_i| = 1), sensor balls of radius ``r_s``, hull
``H`` of the stations, ``θ`` the covering radius of the u_i: the largest
angle from any direction to its nearest u_i. The notes of
:mod:`geocage.capture.sphere_points` prove that ``R sin θ <= r_s`` covers every face
of ∂H (the *exact rule*) and that the cage then holds the ball of radius
``ρ(R) = R cos θ + sqrt(r_s² - R² sin² θ)`` (the *enclosed radius*).

*Shrink.* Stations move radially, ``R(t)`` non-increasing, so ``R(t) sin θ <=
r_s`` keeps every ∂H(t) covered. The entity's gauge ``λ(t) = |e(t)|_H1 /
R(t)`` (H1 the unit hull) is continuous; to get out it must reach λ = 1,
i.e. stand on ∂H(t), inside a ball: whatever its speed, it is sensed. H(t)
lies inside the balls once ``R <= r_s``: along any ray from the centre the
squared distance to the station covering the ray's exit point is convex in
the distance from the centre, so it is at most max(R², r_s²). The centre,
at distance R from every station, is the last point covered; the capture
radius is ``r_s`` and the time to capture ``(R0 - r_s) / v_fleet``.

References: Özkahraman & Ögren, Underwater Caging and Capture for
Autonomous Underwater Vehicles (Algorithm 3, Table I); Wales & Ulker 2006
(Thomson minima); Tarnai & Gáspár 1991 (spherical coverings).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

import geocage.capture.sphere_kernels as _k
from geocage.capture.sphere_points import (
    RULES,
    _check_count,
    _frozen,
    best_points,
    cage_radius,
    coulomb_energy,
    covering_radius_deg,
    delaunay_edge_lengths,
    enclosed_radius,
    sphere_faces,
    unit_points_for,
)
from geocage.errors import InfeasibleError, InputError
from geocage.terrain.read import Terrain

__all__ = [
    "CaptureSphere",
    "CaptureTiming",
    "PlacedSphere",
    "ShrinkSchedule",
    "TerrainShrink",
    "capture_sphere",
    "check_capture_timing",
    "place_sphere",
    "shrink_in_terrain",
    "shrink_schedule",
]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------- capture sphere


@dataclass(frozen=True, slots=True, eq=False)
class CaptureSphere:
    """A capturing cage in open water, relative to its centre.

    Attributes
    ----------
    auvs : int
    sensor_range_m : float
        r_s.
    points, rule : str
        Point set (:data:`~geocage.capture.sphere_points.POINT_SETS`) and radius rule
        (:data:`~geocage.capture.sphere_points.RULES`).
    radius_m : float
        Station radius R.
    energy : float
        Coulomb energy of ``unit_points``.
    max_edge_unit : float
        Longest Delaunay edge on the unit sphere.
    covering_radius_deg : float
        θ, the largest face circumradius (degrees).
    unit_points : ndarray (n, 3)
    stations_m : ndarray (n, 3)
        ``radius_m * unit_points``: x east, y north, z **up**, metres from
        the centre (depth of a station = centre depth − z).
    faces : ndarray (f, 3)
        Delaunay triangles (indices into the stations, outward order).
    enclosed_radius_m : float
        Largest contaminated radius the cage holds
        (:func:`~geocage.capture.sphere_points.enclosed_radius`).
    capture_radius_m : float
        Radius at which the shrinking cage has swept its inside (``r_s``,
        or R if smaller).
    """

    auvs: int
    sensor_range_m: float
    points: str
    rule: str
    radius_m: float
    energy: float
    max_edge_unit: float
    covering_radius_deg: float
    unit_points: np.ndarray
    stations_m: np.ndarray
    faces: np.ndarray
    enclosed_radius_m: float
    capture_radius_m: float

    def __post_init__(self) -> None:
        shape = (self.auvs, 3)
        if self.unit_points.shape != shape or self.stations_m.shape != shape:
            msg = f"capture sphere of {self.auvs} AUVs needs ({self.auvs}, 3) points"
            raise InputError(msg)
        if not (self.radius_m > 0 and self.sensor_range_m > 0):
            msg = f"capture sphere radius {self.radius_m} m and range {self.sensor_range_m} m must be > 0"
            raise InputError(msg)

    @property
    def margin_m(self) -> float:
        """``radius_m − enclosed_radius_m``: the slack to add to the entity's reach."""
        return self.radius_m - self.enclosed_radius_m

    @property
    def shrink_axes(self) -> np.ndarray:
        """The shrink moves stations straight towards the centre, in depth too."""
        return np.ones(3)

    def hull_planes(self) -> np.ndarray:
        """Faces of the unit points' convex hull, (f, 4): ``n . u + b <= 0`` inside at unit radius."""
        from scipy.spatial import ConvexHull

        return ConvexHull(np.asarray(self.unit_points)).equations

    def to_dict(self) -> dict[str, object]:
        """The JSON object of ``geocage sphere --json`` (CONTRACT.md)."""
        return {
            "auvs": self.auvs,
            "sensor_range_m": self.sensor_range_m,
            "points": self.points,
            "rule": self.rule,
            "radius_m": self.radius_m,
            "energy": self.energy,
            "max_edge_unit": self.max_edge_unit,
            "covering_radius_deg": self.covering_radius_deg,
            "enclosed_radius_m": self.enclosed_radius_m,
            "capture_radius_m": self.capture_radius_m,
            "stations": self.stations_m.tolist(),
        }


def capture_sphere(
    auv_count: int, sensor_range_m: float, *, points: str = "auto", rule: str = "exact", seed: int = 0
) -> CaptureSphere:
    """Stations of a hole-free spherical cage of ``auv_count`` vehicles in open water.

    Parameters
    ----------
    auv_count : int
        N >= 4 (fewer points cannot surround the centre).
    sensor_range_m : float
        r_s > 0, radius of each sensor ball.
    points : {"auto", "thomson", "covering", "damped"}
        ``"auto"`` (default): Thomson or covering, whichever gives the larger
        hole-free radius for this N (:func:`~geocage.capture.sphere_points.best_points`;
        the result's ``points`` names the one chosen). Else the Thomson
        minimum, the minimal covering radius, or one run of the paper's
        damped simulation.
    rule : {"exact", "paper", "enclose"}
        See :func:`geocage.capture.sphere_points.cage_radius`.
    seed : int
        Seed of random starts (N > 100, or ``points="damped"``).

    Raises
    ------
    InputError
        N < 4, r_s <= 0, unknown point set or rule.

    Examples
    --------
    >>> round(capture_sphere(6, 1.0).radius_m, 6)
    1.224745
    """
    n = _check_count(auv_count, 4, "AUV count")
    real = isinstance(sensor_range_m, (int, float)) and not isinstance(sensor_range_m, bool)
    if not (real and math.isfinite(sensor_range_m) and sensor_range_m > 0):
        msg = f"sensor range {sensor_range_m!r} m: give a positive number of metres"
        raise InputError(msg)
    if rule not in RULES:
        msg = f"radius rule {rule!r}; use one of {RULES}"
        raise InputError(msg)
    if points == "auto":  # name the set chosen, so outputs say which one the cage uses
        points, chosen = best_points(n, seed=seed)
    else:
        chosen = unit_points_for(n, points, seed=seed)
    u = np.asarray(chosen, dtype=float)
    faces = sphere_faces(u)
    radius = cage_radius(u, sensor_range_m, rule=rule, faces=faces)
    theta_deg = covering_radius_deg(u, faces)
    sphere = CaptureSphere(
        auvs=n,
        sensor_range_m=float(sensor_range_m),
        points=points,
        rule=rule,
        radius_m=radius,
        energy=coulomb_energy(u),
        max_edge_unit=float(delaunay_edge_lengths(u, faces).max()),
        covering_radius_deg=theta_deg,
        unit_points=_frozen(u),
        stations_m=_frozen(radius * u),
        faces=_frozen(faces),
        enclosed_radius_m=enclosed_radius(radius, sensor_range_m, theta_deg),
        capture_radius_m=min(radius, float(sensor_range_m)),
    )
    logger.debug(
        "capture sphere: %d AUVs, r_s %.1f m, %s points, %s rule -> R %.1f m (holds %.1f m, θ %.2f°)",
        n, sensor_range_m, points, rule, radius, sphere.enclosed_radius_m, theta_deg,
    )  # fmt: skip
    return sphere


# --------------------------------------------------------------------------- timing and shrink


@dataclass(frozen=True, slots=True)
class CaptureTiming:
    """Whether the sphere closes before the entity can reach its holes.

    ``contaminated_radius_m = entity_speed_m_s * close_after_s``; the cage
    closes in time when ``contaminated_radius_m + position_error_m <=
    enclosed_radius_m``, i.e. ``v_e Δt + margin <= R`` with ``margin =
    sphere.margin_m + position_error_m``. ``margin_m`` is what is left over
    (negative: too late).
    """

    contaminated_radius_m: float
    enclosed_radius_m: float
    radius_m: float
    margin_m: float
    closes_in_time: bool
    capture_radius_m: float
    time_to_capture_s: float


def check_capture_timing(
    sphere: CaptureSphere,
    *,
    entity_speed_m_s: float,
    close_after_s: float,
    fleet_speed_m_s: float,
    position_error_m: float = 0.0,
) -> CaptureTiming:
    """Check the cage holds the contaminated ball when it closes, and time the shrink.

    Parameters
    ----------
    sphere : CaptureSphere
    entity_speed_m_s : float
        Entity's top speed.
    close_after_s : float
        ``t_close − t_sighting``: the last vehicle's arrival after the sighting.
    fleet_speed_m_s : float
        Radial shrink speed of the vehicles.
    position_error_m : float
        Extra slack for station-keeping and sighting error.
    """
    for name, value in (("entity speed", entity_speed_m_s), ("fleet speed", fleet_speed_m_s)):
        if not value > 0:
            msg = f"{name} {value} m/s must be > 0"
            raise InputError(msg)
    if close_after_s < 0 or position_error_m < 0:
        msg = f"close_after_s {close_after_s} and position_error_m {position_error_m} must be >= 0"
        raise InputError(msg)
    reach = entity_speed_m_s * close_after_s
    margin = sphere.enclosed_radius_m - reach - position_error_m
    ttc = max(sphere.radius_m - sphere.capture_radius_m, 0.0) / fleet_speed_m_s
    return CaptureTiming(
        reach, sphere.enclosed_radius_m, sphere.radius_m, margin, margin >= 0, sphere.capture_radius_m, ttc
    )


@dataclass(frozen=True, slots=True, eq=False)
class ShrinkSchedule:
    """Radius against time after the cage closes; ``positions_m(t)`` gives the stations."""

    times_s: np.ndarray
    radii_m: np.ndarray
    capture_radius_m: float
    time_to_capture_s: float
    unit_points: np.ndarray

    def radius_at(self, t_s: float) -> float:
        """Station radius (m) ``t_s`` seconds after closing (constant after capture)."""
        return float(np.interp(t_s, self.times_s, self.radii_m))

    def positions_m(self, t_s: float) -> np.ndarray:
        """Station positions (n, 3), metres from the centre, z up, at ``t_s``."""
        return self.radius_at(t_s) * self.unit_points


def shrink_schedule(
    sphere: CaptureSphere, *, fleet_speed_m_s: float, step_s: float | None = None
) -> ShrinkSchedule:
    """Shrink the sphere radially at fleet speed from ``radius_m`` to the capture radius.

    ``R(t) = R0 − v t`` keeps ``R sin θ <= r_s`` (holes only close as R falls),
    every vehicle moves radially at exactly ``v``, and the entity stays inside
    the shrinking hull unseen or is sensed (module notes). Capture at
    ``R = r_s``, after ``(R0 − r_s) / v``.
    """
    if not fleet_speed_m_s > 0:
        msg = f"fleet speed {fleet_speed_m_s} m/s must be > 0"
        raise InputError(msg)
    r0, r_cap = sphere.radius_m, sphere.capture_radius_m
    ttc = max(r0 - r_cap, 0.0) / fleet_speed_m_s
    count = 2 if step_s is None or ttc == 0 else max(2, math.ceil(ttc / step_s) + 1)
    times = np.linspace(0.0, ttc, count)
    radii = np.maximum(r0 - fleet_speed_m_s * times, r_cap)
    return ShrinkSchedule(_frozen(times), _frozen(radii), r_cap, ttc, sphere.unit_points)


# --------------------------------------------------------------------------- terrain


@dataclass(frozen=True, slots=True, eq=False)
class PlacedSphere:
    """A capture sphere fitted into the terrain: only stations in water are kept.

    ``stations_xyd_m`` are (x_m, y_m, depth_m) in the terrain's work CRS of
    the kept stations, ``kept`` their indices in the sphere's points and
    ``dropped`` the (index, reason) of the others, which the surface, the
    seabed and the land replace.
    """

    centre_xyd_m: tuple[float, float, float]
    radius_m: float
    sensor_range_m: float
    kept: np.ndarray
    stations_xyd_m: np.ndarray
    dropped: tuple[tuple[int, str], ...]
    samples_checked: int
    spacing_m: float


def place_sphere(
    sphere: CaptureSphere,
    centre_xyd_m: tuple[float, float, float],
    terrain: Terrain,
    *,
    radius_m: float | None = None,
    spacing_m: float | None = None,
) -> PlacedSphere:
    """Fit ``sphere`` around ``centre_xyd_m`` (x_m, y_m, depth_m): keep the stations in water.

    A station is in water when ``0 < depth < terrain.depth_at(x, y)``. The
    others are dropped, which is safe only where the surface, seabed and land
    close the cage: the entity moves in water, so only the water part of the
    hull's surface must lie within r_s of a kept station. A face whose three
    vertices are kept is covered exactly (module notes); every other face is
    sampled on a barycentric grid and each node that could be within the
    sampling bound δ of water (depth > −δ and above seabed + δ (1 + slope),
    the seabed's bilinear slope bounded from the grid) must lie within
    ``r_s − δ`` of a kept station, so every water point of the face is within
    ``r_s``. Unknown cells and points off the grid count as water.

    Parameters
    ----------
    radius_m : float, optional
        Station radius (default ``sphere.radius_m``; at most the exact radius),
        e.g. a radius of the shrink schedule.
    spacing_m : float, optional
        Sample spacing (default ``min(r_s / 20, cell size / 2)``, coarser if a
        face would need more than 400 subdivisions).

    Raises
    ------
    InputError
        The centre is not in water, or ``radius_m`` leaves holes.
    InfeasibleError
        A station that is not in water is needed to close the cage.
    """
    x0, y0, d0 = (float(v) for v in centre_xyd_m)
    seabed0 = float(terrain.depth_at(x0, y0)[0])
    if not (d0 > 0 and (math.isnan(seabed0) or d0 < seabed0)):
        msg = (
            f"sphere centre ({x0:.1f}, {y0:.1f}) at depth {d0:.1f} m is not in water (seabed {seabed0:.1f} m)"
        )
        raise InputError(msg)
    r_s = sphere.sensor_range_m
    radius = sphere.radius_m if radius_m is None else float(radius_m)
    theta = math.radians(sphere.covering_radius_deg)
    if not radius > 0 or radius * math.sin(theta) > r_s * (1 + 1e-12):
        msg = f"radius {radius} m leaves holes; use at most {r_s / math.sin(theta):.3f} m"
        raise InputError(msg)
    rel = radius * np.asarray(sphere.unit_points)
    xyd = np.column_stack([x0 + rel[:, 0], y0 + rel[:, 1], d0 - rel[:, 2]])
    wet, reasons = _k.station_water(terrain, xyd)
    open_faces = sphere.faces[~wet[sphere.faces].all(axis=1)]
    spacing = spacing_m or min(r_s / 20.0, terrain.cell_size_m / 2.0)
    if open_faces.size:
        spacing = max(spacing, 1.1 * radius * sphere.max_edge_unit / 400.0)
        nodes, _, bound = _k.face_samples(rel[open_faces], spacing)
        slope = _k.slope_near(terrain, x0, y0, radius + spacing)
        nx, ny, nd = x0 + nodes[:, 0], y0 + nodes[:, 1], d0 - nodes[:, 2]
        seabed = terrain.depth_at(nx, ny)
        with np.errstate(invalid="ignore"):
            needed = (nd > -bound) & ~(nd >= seabed + bound * (1.0 + slope))
        gap = np.full(len(nodes), -np.inf)
        if wet.any() and needed.any():
            dist = np.linalg.norm(nodes[needed, None, :] - rel[None, wet, :], axis=2).min(axis=1)
            gap[needed] = dist - (r_s - bound[needed])
        elif needed.any():
            gap[needed] = np.inf
        if (gap > 0).any():
            _k.raise_leak(nodes[gap > 0], rel, wet, reasons, (x0, y0, d0), r_s)
        checked = int(needed.sum())
    else:
        checked = 0
    kept = np.flatnonzero(wet)
    dropped = tuple((int(i), reasons[i]) for i in np.flatnonzero(~wet))
    logger.debug(
        "capture sphere in terrain: R %.1f m, %d of %d stations in water, %d hull samples checked",
        radius, kept.size, len(wet), checked,
    )  # fmt: skip
    return PlacedSphere(
        (x0, y0, d0), radius, r_s, _frozen(kept), _frozen(xyd[kept]), dropped, checked, spacing
    )


@dataclass(frozen=True, slots=True, eq=False)
class TerrainShrink:
    """The shrink checked in the terrain at decreasing radii.

    ``in_water[k, i]`` tells whether station i is in water at ``radii_m[k]``
    (there its vehicle must hold the station); ``join_radius_m[i]`` is the
    largest checked radius at which it is (NaN: never), where a vehicle whose
    station starts out of water waits to join.
    """

    radii_m: np.ndarray
    in_water: np.ndarray
    join_radius_m: np.ndarray
    capture_radius_m: float


def shrink_in_terrain(
    sphere: CaptureSphere,
    centre_xyd_m: tuple[float, float, float],
    terrain: Terrain,
    *,
    radius_step_m: float | None = None,
    spacing_m: float | None = None,
) -> TerrainShrink:
    """Check the radial shrink from ``sphere.radius_m`` to the capture radius in the terrain.

    Runs :func:`place_sphere` at radii ``radius_step_m`` apart (default
    r_s / 10) and raises its InfeasibleError, naming the radius, at the first
    that leaks. A check at sampled radii: between two of them a thin seabed
    feature could open a gap, and a vehicle whose ray crosses the seabed must
    go round; both are left to the planner.
    """
    r0, r_cap = sphere.radius_m, sphere.capture_radius_m
    step = radius_step_m or sphere.sensor_range_m / 10.0
    radii = np.linspace(r0, r_cap, max(2, math.ceil((r0 - r_cap) / step) + 1))
    wet = np.zeros((len(radii), sphere.auvs), dtype=bool)
    for k, radius in enumerate(radii):
        try:
            placed = place_sphere(sphere, centre_xyd_m, terrain, radius_m=float(radius), spacing_m=spacing_m)
        except InfeasibleError as exc:
            msg = f"shrinking to radius {radius:.1f} m: {exc}"
            raise InfeasibleError(msg) from exc
        wet[k, placed.kept] = True
    first = np.where(wet.any(axis=0), radii[np.argmax(wet, axis=0)], np.nan)
    return TerrainShrink(_frozen(radii), _frozen(wet), _frozen(first), r_cap)
