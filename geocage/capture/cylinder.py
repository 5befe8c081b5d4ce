"""The capturing cylinder: a capture for water shallower than a capture sphere is wide.

Beyond the paper. The paper's capturing cage is a sphere of N stations (its
Assumption: the sphere matters when its diameter is below the depth). In the
shallow seas of every real region here a sphere of 16 or more vehicles is
kilometres wide in water tens of metres deep: nearly all its stations are
above the surface or in the seabed, and the few left cannot close its
band through the water column. There the right cage is a vertical
*cylinder* from the surface to the seabed around the later sighting: the N
stations on a regular N-gon of circumradius R, each at the middle of the
water column it keeps to, the surface and the seabed closing the rest.

Closed. The wall is the N-gon's vertical wall (a ring of chords 2 R sin(π/N)
long); it is proven hole-free by the wall-cover certificate of
:mod:`geocage.cover.wall` (every wall point within ``r_s`` of a station, exactly,
not at samples). Where the N-gon crosses land the wall has no height there
and the island closes the cage; a ring over unknown water is refused.

Sized. R starts at the most the sensors allow in open water of the deepest
seabed D inside the ring, ``R sin(π/N) = sqrt(r_s**2 - (D/2)**2)``, and
shrinks by 4 % until the proof holds at R and at radii down to the capture
radius (the shrink: every vehicle moves straight towards the axis at fleet
speed, holding its depth, so chords only get shorter).

Held. At closing the entity must be inside the N-gon: its reach plus the
margins at most the inradius ``R cos(π/N)`` (``enclosed_radius_m``), so the
timing of :func:`geocage.capture.sphere.check_capture_timing` applies unchanged.

Captured. When every point inside is within ``r_s`` of a station: from the
axis, at radius ``R_cap`` with ``R_cap**2 + (largest depth gap)**2 <=
r_s**2`` (the depth gap: from a station's depth to the surface or to the
deepest seabed inside), the inside of a regular N-gon being nowhere
farther from every vertex than its centre.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString

from geocage.cover import Pts, build_problem, clearance
from geocage.cover.wall import sample_wall
from geocage.errors import InfeasibleError, InputError
from geocage.terrain.read import Terrain

__all__ = ["CaptureCylinder", "PlacedCylinder", "place_cylinder"]

logger = logging.getLogger(__name__)

_SHRINK_STEP = 0.96  # R is cut by this factor until the ring is proven
_TRIES = 40
_SHRINK_CHECKS = 4  # radii proven between R and the capture radius
_RAY_SAMPLES = 24  # seabed samples along a station's path to the axis
_MIN_WATER_M = 1.0  # the least water a vehicle holds a station in along its path


@dataclass(frozen=True, slots=True, eq=False)
class CaptureCylinder:
    """A capturing cylinder, relative to its axis (the fields the sphere's timing reads).

    Attributes
    ----------
    auvs : int
        N, the stations on the N-gon.
    sensor_range_m : float
        r_s the ring was proven for.
    radius_m : float
        Circumradius R of the N-gon.
    depth_m : float
        The deepest seabed inside the ring (the sizing depth D).
    capture_radius_m : float
        Circumradius at which every point inside is within ``r_s`` of a station.
    depths_m : ndarray (n,)
        Station depths, held through the shrink (NaN where no vehicle can
        follow the shrink: land or shoal on its path).
    kept : ndarray of int
        The stations that need a vehicle; the others stand where land closes
        the ring at every radius of the shrink (then the capture radius is
        halved, as for a sphere with dropped stations).
    unit_points : ndarray (n, 3)
        (cos θ_i, sin θ_i, 0): station i is at ``centre + R * unit_points[i]``
        horizontally, at its own depth.
    points, rule : str
        "polygon" and "cylinder" (where a sphere says its point set and radius rule).
    """

    auvs: int
    sensor_range_m: float
    radius_m: float
    depth_m: float
    capture_radius_m: float
    depths_m: np.ndarray
    unit_points: np.ndarray
    kept: np.ndarray | None = None
    points: str = "polygon"
    rule: str = "cylinder"

    @property
    def enclosed_radius_m(self) -> float:
        """Inradius ``R cos(π/N)``: the largest contaminated radius held inside the N-gon."""
        return self.radius_m * math.cos(math.pi / self.auvs)

    @property
    def margin_m(self) -> float:
        """``radius_m - enclosed_radius_m``: the slack to add to the entity's reach."""
        return self.radius_m - self.enclosed_radius_m

    @property
    def shrink_axes(self) -> np.ndarray:
        """The shrink moves stations towards the axis horizontally; each keeps its depth."""
        return np.array([1.0, 1.0, 0.0])

    def trace(self, centre_xy: tuple[float, float]) -> LineString:
        """The whole N-gon around ``centre_xy`` (stations left out where land closes it included)."""
        return _ring(centre_xy, self.unit_points, self.radius_m)

    def hull_planes(self) -> np.ndarray:
        """Vertical planes of the unit N-gon, (n, 4): ``n . u + b <= 0`` inside at unit radius."""
        mid = np.arctan2(self.unit_points[:, 1], self.unit_points[:, 0]) + math.pi / self.auvs
        normal = np.column_stack([np.cos(mid), np.sin(mid), np.zeros(self.auvs)])
        return np.column_stack([normal, np.full(self.auvs, -math.cos(math.pi / self.auvs))])


@dataclass(frozen=True, slots=True, eq=False)
class PlacedCylinder:
    """A cylinder fitted into the terrain (the fields the capture planner reads of a placed sphere).

    ``stations_xyd_m`` are (x_m, y_m, depth_m) of the stations that need a
    vehicle, ``kept`` their indices and ``dropped`` the (index, reason) of
    those where land closes the ring.
    """

    centre_xyd_m: tuple[float, float, float]
    radius_m: float
    sensor_range_m: float
    kept: np.ndarray
    stations_xyd_m: np.ndarray
    dropped: tuple[tuple[int, str], ...] = ()


def _ring(centre_xy: tuple[float, float], unit: np.ndarray, radius: float) -> LineString:
    xy = np.asarray(centre_xy)[None, :] + radius * unit[:, :2]
    return LineString(np.vstack([xy, xy[:1]]))


def _deepest_inside(terrain: Terrain, centre_xy: tuple[float, float], radius: float) -> float:
    """Deepest seabed of the cells within ``radius`` (+ one cell) of the axis; NaN if any is unknown."""
    x0, y0 = centre_xy
    reach = radius + terrain.cell_size_m
    (r0, c0), (r1, c1) = terrain.rowcol(x0 - reach, y0 + reach), terrain.rowcol(x0 + reach, y0 - reach)
    rows, cols = terrain.shape
    if r0 < 0 or c0 < 0 or r1 >= rows or c1 >= cols:
        return math.nan
    block = (slice(r0, r1 + 1), slice(c0, c1 + 1))
    cols, rows = np.meshgrid(np.arange(c0, c1 + 1) + 0.5, np.arange(r0, r1 + 1) + 0.5)
    x, y = terrain.transform @ (cols, rows)
    near = np.hypot(x - x0, y - y0) <= reach
    depth = np.where(terrain.land[block], 0.0, terrain.depth_m[block])[near]
    return float(depth.max(initial=0.0)) if np.all(np.isfinite(depth)) else math.nan


def _station_depths(terrain: Terrain, centre_xy, unit: np.ndarray, r_out: float, r_in: float, r_s: float):
    """Each station's depth: the middle of the shallowest water column on its path to the axis.

    NaN for a station whose path crosses a land cell, unknown water or less
    than ``_MIN_WATER_M`` of water (the bilinear seabed is a few centimetres
    deep in a coastal land cell): no vehicle can follow the shrink there, so
    it can only be left out, where land closes the ring.
    """
    t = np.linspace(r_in, r_out, _RAY_SAMPLES)
    x = (centre_xy[0] + unit[:, 0:1] * t[None, :]).ravel()
    y = (centre_xy[1] + unit[:, 1:2] * t[None, :]).ravel()
    # the shallowest plausible seabed (a vehicle holds above it), not the entity's deepest one
    seabed = terrain.vehicle_seabed_at(x, y).reshape(len(unit), -1)
    col_f, row_f = ~terrain.transform @ (x, y)
    rows, cols = np.floor(row_f).astype(int), np.floor(col_f).astype(int)
    inside = (rows >= 0) & (rows < terrain.shape[0]) & (cols >= 0) & (cols < terrain.shape[1])
    land = np.ones(x.size, bool)
    land[inside] = terrain.land[rows[inside], cols[inside]]
    clear = np.all(np.isfinite(seabed), axis=1) & ~land.reshape(len(unit), -1).any(axis=1)
    shallowest = np.where(clear, np.nanmin(seabed, axis=1), np.nan)
    with np.errstate(invalid="ignore"):
        held = shallowest >= np.maximum(2 * clearance(np.nan_to_num(shallowest), r_s), _MIN_WATER_M)
    return np.where(held, 0.5 * shallowest, np.nan)


def _proven(
    terrain: Terrain,
    centre_xy,
    unit: np.ndarray,
    radius: float,
    depths: np.ndarray,
    r_s: float,
    keep: np.ndarray | None = None,
):
    """None if the N-gon of this radius with the stations ``keep`` (default all) has no hole, else a hole."""
    ring = _ring(centre_xy, unit, radius)
    try:
        wall = sample_wall(terrain, ring, step_m=min(r_s / 16.0, terrain.cell_size_m / 2.0))
    except InputError:
        return (float(centre_xy[0]), float(centre_xy[1]), math.nan)  # the ring crosses unknown water
    prob = build_problem(terrain, wall, "sphere", r_s, None)
    line = prob.lines[0]
    chord = 2.0 * radius * math.sin(math.pi / len(unit))
    idx = np.arange(len(unit)) if keep is None else np.asarray(keep)
    xy = np.asarray(centre_xy)[None, :] + radius * unit[idx, :2]
    st = Pts(np.zeros(idx.size, int), np.minimum(idx * chord, line.length), xy, depths[idx])
    holes = prob.certify(st)
    if len(holes) == 0:
        return None
    return (float(holes.xy[0, 0]), float(holes.xy[0, 1]), float(holes.z[0]))


def _capture_radius(depths: np.ndarray, deepest_m: float, r_s: float) -> float:
    """Circumradius at which the whole inside is within ``r_s`` of a station (NaN if none)."""
    gap = float(np.max(np.maximum(depths, deepest_m - depths)))
    return math.sqrt(r_s * r_s - gap * gap) if gap < r_s else math.nan


def _try_radius(terrain: Terrain, centre_xy, unit: np.ndarray, radius: float, deepest: float, r_s: float):
    """The cylinder of this radius if it is proven closed through its shrink, else why not (str)."""
    depths = _station_depths(terrain, centre_xy, unit, radius, 0.0, r_s)
    keep = np.flatnonzero(np.isfinite(depths))
    if keep.size < 2:
        return f"at radius {radius:.0f} m the vehicles' paths to the axis cross land or too shallow water"
    r_cap = _capture_radius(depths[keep], deepest, r_s)
    if math.isnan(r_cap):
        return f"at radius {radius:.0f} m the water column inside is too deep to sense whole"
    r_cap = min(r_cap, radius) * (1.0 if keep.size == len(unit) else 0.5)
    hole = _shrink_hole(terrain, centre_xy, unit, (radius, r_cap), depths, r_s, keep)
    if hole is not None:
        return hole
    full = keep.size == len(unit)
    for i in keep[np.argsort(depths[keep], kind="stable")]:  # stations over shoals first: land may close
        trial = keep[keep != i]
        if _shrink_hole(
            terrain, centre_xy, unit, (radius, r_cap * (0.5 if full else 1.0)), depths, r_s, trial
        ):
            continue
        keep = trial
        if full:
            r_cap, full = 0.5 * r_cap, False  # every point inside is then within 2 R of each kept station
    return CaptureCylinder(len(unit), r_s, radius, deepest, r_cap, depths, unit, kept=keep)


def _shrink_hole(terrain, centre_xy, unit, radii, depths, r_s, keep) -> str | None:
    """Why the stations ``keep`` leave a hole at some radius of the shrink (None: they never do)."""
    for r_k in np.linspace(radii[0], radii[1], _SHRINK_CHECKS + 1):
        hole = _proven(terrain, centre_xy, unit, float(r_k), depths, r_s, keep)
        if hole is not None:
            x, y, z = hole
            return f"at radius {r_k:.0f} m the ring leaks near ({x:.1f}, {y:.1f}) at depth {z:.1f} m"
    return None


def place_cylinder(
    terrain: Terrain, centre_xy: tuple[float, float], auvs: int, sensor_range_m: float
) -> tuple[CaptureCylinder, PlacedCylinder]:
    """The widest capturing cylinder of ``auvs`` stations around ``centre_xy`` that is proven closed.

    Parameters
    ----------
    terrain : Terrain
    centre_xy : (float, float)
        The later sighting (its axis), work CRS metres.
    auvs : int
        N >= 3 stations.
    sensor_range_m : float
        r_s to prove the ring for (the planner passes the range less the
        station keeping).

    Returns
    -------
    (CaptureCylinder, PlacedCylinder)

    Raises
    ------
    InputError
        Fewer than 3 stations, a range <= 0, or an axis not in water.
    InfeasibleError
        No radius gives a proven ring: the water is deeper than ``2 r_s``
        inside, or every ring crosses land or unknown water on a vehicle's
        path, or the ring leaks (the message says where).
    """
    if not (isinstance(auvs, int) and auvs >= 3):
        msg = f"a capturing cylinder needs at least 3 vehicles, got {auvs!r}"
        raise InputError(msg)
    r_s = float(sensor_range_m)
    if not r_s > 0:
        msg = f"cylinder sensor range {sensor_range_m!r} m must be > 0"
        raise InputError(msg)
    x0, y0 = (float(v) for v in centre_xy)
    seabed0 = float(terrain.depth_at(x0, y0)[0])
    if not (math.isfinite(seabed0) and seabed0 > 0):
        msg = f"cylinder axis ({x0:.1f}, {y0:.1f}) is not in water (seabed {seabed0} m)"
        raise InputError(msg)
    theta = 2.0 * math.pi * np.arange(auvs) / auvs
    unit = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(auvs)])
    sin_half = math.sin(math.pi / auvs)
    radius = r_s / sin_half
    why = "no radius tried"
    for _ in range(_TRIES):
        deepest = _deepest_inside(terrain, (x0, y0), radius)
        if math.isnan(deepest):
            why = f"the ring of radius {radius:.0f} m reaches unknown water or the map edge"
        elif deepest >= 2.0 * r_s:
            why = f"the water inside is {deepest:.1f} m deep, more than 2 r_s = {2 * r_s:.1f} m"
            break
        else:
            fit = 0.995 * math.sqrt(r_s * r_s - 0.25 * deepest * deepest) / sin_half
            if fit < radius:
                radius = fit  # the sensors' reach in water this deep
                continue
            found = _try_radius(terrain, (x0, y0), unit, radius, deepest, r_s)
            if isinstance(found, CaptureCylinder):
                k = found.kept
                xy = np.column_stack([x0 + radius * unit[k, 0], y0 + radius * unit[k, 1]])
                stations = np.column_stack([xy, found.depths_m[k]])
                dropped = tuple(
                    (int(i), "land closes the ring there") for i in np.setdiff1d(np.arange(auvs), k)
                )
                centre = (x0, y0, float(np.mean(stations[:, 2])))
                placed = PlacedCylinder(centre, radius, r_s, k, stations, dropped)
                logger.debug(
                    "capture cylinder: %d of %d stations, R %.1f m, seabed to %.1f m, capture at R %.1f m",
                    k.size, auvs, radius, deepest, found.capture_radius_m,
                )  # fmt: skip
                return found, placed
            why = found
        radius *= _SHRINK_STEP
        if radius * sin_half < 0.05 * r_s:
            break
    msg = f"no capturing cylinder of {auvs} stations around ({x0:.1f}, {y0:.1f}): {why}"
    raise InfeasibleError(msg)
