"""Set cover of the cage wall: sensor stations that leave no hole in the wall.

The wall of a containing cage is the vertical surface from the sea surface
down to the seabed under every cage line, nothing over land (paper,
Algorithm 2, lines 6-7). A station covers the wall points within the
sensor range r of it (the paper's Assumption: a disc of radius r_s on the
wall). :func:`cover_wall` places few stations so that *every* wall point,
not only sample points, is covered, proves it, and bounds how far the count
can be from optimal.

Coverage claim. Unroll a part of the line by arc length s; a wall point is
(P(s), z) with 0 <= z <= D(s). Vehicles drift up to the station keeping δ
from where they hold, so a point counts as covered only if the sensor covers
it after any such drift. A sphere station at (P(s_i), z_i) covers it when
``u_i(s)**2 + (z - z_i)**2 <= (r - δ)**2`` with u_i the horizontal distance
|P(s) - P(s_i)| (exactly the ball). A cone (apex at its vehicle, axis
horizontal towards the station, base a disc of radius r at the cone height
h) covers it when the ball of radius δ around it lies in the cone. Its
vehicle holds h - δ off the wall less how far the wall bends away from it
over the disc, so the wall stays in front of the base; stations are placed
for the disc the cone then covers on the wall (arc length, radius r less
what the wall's bend and δ cost) and the exact cones are proven at the end,
with a station added at any hole (:func:`cone_repair`). Sphere and cone are
the models ``geocage verify`` checks in 3-D.

Proof. :func:`sample_wall` puts nodes at every vertex, every crossing of a
line through cell centres (the bilinear seabed changes formula there) and
every interior maximum of the quadratic between nodes, so over a cell
between two nodes the line is straight and the seabed is nowhere deeper
than its deeper end. On a straight cell u_i(s) is convex, so it is largest
at a cell end; the depth chord ``z_i +- sqrt(r**2 - u_max**2)`` is covered
over the whole cell. If the chords of all stations cover [0, max depth], the
cell's whole wall is covered. A cell that fails is tested exactly at its mid
point (a hole there is real) and otherwise halved (14 times at most).
Stations are placed for a range 1e-4 shorter than r, so tangencies leave
slack and the proof closes at r.

Stations. A dynamic program over the station count places columns of
stations (same s, several depths) as wide as they can be (exact for that
model); small walls are then solved as one MILP over a candidate grid
(HiGHS), long ones improved by re-solving windows exactly (LNS). Holes the
proof finds in a MILP's answer are added as rows until none is left.

Lower bound. Weak duality: weights y >= 0 on wall pieces such that no
station anywhere on the wall covers more than 1 give ``n >= sum(y)`` for
every cover of n stations. The weights come from the covering LP solved in
windows along the wall; they are made feasible for stations at any position
by dividing either all of them by the most weight one station can cover or
each by the most weight a station reaching it can cover (both bounded by
branch and bound, see :mod:`geocage.cover.bound`).
"""

from __future__ import annotations

import logging
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from pyproj import CRS
from shapely.geometry import LinearRing, LineString, MultiLineString
from shapely.geometry.base import BaseGeometry

import geocage.cover.kernels as ck
from geocage.cover.cone import cone_model, fit_band
from geocage.cover.problem import build_problem
from geocage.cover.profile import WallProfile
from geocage.cover.solve import bound_count, place, sweep_bands
from geocage.errors import InfeasibleError, InputError
from geocage.terrain.read import Terrain

__all__ = ["SHAPES", "WallCover", "WallProfile", "cover_wall", "sample_wall"]

logger = logging.getLogger(__name__)

SHAPES = ("sphere", "cone")
METHODS = ("auto", "milp", "dp", "greedy")
_SAFETY = 4.0  # the placement stops at this many time limits even if the work limits are not reached


@dataclass(frozen=True, slots=True, eq=False)
class WallCover:
    """Stations covering a cage wall, with a lower bound on any cover's size.

    Attributes
    ----------
    stations_xyz_m : ndarray, shape (n, 3)
        Disc centres (x_m, y_m, depth_m) on the wall, in water.
    vehicle_xyz_m : ndarray, shape (n, 3)
        Where each vehicle holds: the station for a sphere; for a cone, off
        the wall along the wall's normal at the station's depth, up to
        ``cone_height_m - station_keeping_m`` away (less where the wall bends
        away from it), looking at the station.
    station_part : ndarray of int, shape (n,)
        Index of the part (LineString) of the cage lines each station stands on.
    station_s_m : ndarray, shape (n,)
        Arc length of each station along its part.
    sensor_range_m : float
        The sensor's range r (a sphere's radius, a cone's base radius).
    shape : str
        "sphere" or "cone".
    cone_height_m : float or None
        The cone's height (vehicle to base); the vehicle holds closer.
    station_keeping_m : float
        The drift every covered wall point stays covered under.
    station_count : int
    lower_bound : float
        No set of stations on the wall, anywhere in the water, covers it with
        fewer (weak duality, see the module docstring, rounded up to a whole
        number of stations); NaN if not computed.
    gap : float
        ``station_count / lower_bound - 1`` (0 when both are 0, NaN without
        a bound).
    method : str
        How the stations were found: "milp" (proven optimal among the
        candidates), "milp-timeout", "dp" (columns), "stagger" (staggered
        columns), either with "+lns" (improved by local search), "greedy".
    wall : tuple of WallProfile
        The wall samples used.
    crs : pyproj.CRS
        Work CRS of every coordinate.
    """

    stations_xyz_m: np.ndarray
    vehicle_xyz_m: np.ndarray
    station_part: np.ndarray
    station_s_m: np.ndarray
    sensor_range_m: float
    shape: str
    cone_height_m: float | None
    station_keeping_m: float
    station_count: int
    lower_bound: float
    gap: float
    method: str
    wall: tuple[WallProfile, ...]
    crs: CRS

    def __post_init__(self) -> None:
        n = self.station_count
        for name in ("stations_xyz_m", "vehicle_xyz_m"):
            if getattr(self, name).shape != (n, 3):
                msg = f"WallCover.{name} must have shape ({n}, 3), got {getattr(self, name).shape}"
                raise InputError(msg)

    @property
    def wall_area_m2(self) -> float:
        """Total wall area."""
        return sum(p.area_m2 for p in self.wall)

    @property
    def disc_centres_xyz_m(self) -> np.ndarray:
        """Where each sensor disc is centred: the station (sphere), or ``cone_height_m``
        from the vehicle through the station (cone: just behind the wall)."""
        if self.shape != "cone" or self.station_count == 0:
            return self.stations_xyz_m.copy()
        axis = self.stations_xyz_m - self.vehicle_xyz_m
        axis /= np.linalg.norm(axis, axis=1)[:, None]
        return self.vehicle_xyz_m + self.cone_height_m * axis


# ---------------------------------------------------------------- the wall


def _line_parts(cage_lines: BaseGeometry) -> list[tuple[int, np.ndarray]]:
    """(index, vertices) of every part with a length, repeated vertices dropped."""
    if isinstance(cage_lines, LineString | LinearRing):
        parts = [cage_lines]
    elif isinstance(cage_lines, MultiLineString):
        parts = list(cage_lines.geoms)
    else:
        msg = f"cage lines must be a (Multi)LineString, got {cage_lines.geom_type}"
        raise InputError(msg)
    out = []
    for index, part in enumerate(parts):
        xy = np.asarray(part.coords, float).reshape(-1, 2 if not part.has_z else 3)[:, :2]
        keep = np.r_[True, np.hypot(*np.diff(xy, axis=0).T) > 1e-9]
        if keep.sum() >= 2:
            out.append((index, xy[keep]))
    return out


def _seabed(terrain: Terrain, xy: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Nodes at arc lengths ``s`` along the polyline ``xy``, their depths, the mid points and theirs."""
    seg_s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    nodes = np.column_stack([np.interp(s, seg_s, xy[:, 0]), np.interp(s, seg_s, xy[:, 1])])
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    both = terrain.depth_at(np.r_[nodes[:, 0], mids[:, 0]], np.r_[nodes[:, 1], mids[:, 1]])
    return nodes, both[: s.size], mids, both[s.size :]


def sample_wall(terrain: Terrain, cage_lines: BaseGeometry, *, step_m: float) -> tuple[WallProfile, ...]:
    """Sample the wall under each part of the cage lines: arc length s and seabed depth D(s).

    Nodes sit at the vertices, at every crossing of a line through cell
    centres (where the bilinear seabed changes formula) and at most
    ``step_m`` apart; then at every interior maximum of the quadratic between
    two nodes, so that the seabed is monotone or convex between nodes and
    nowhere deeper than the deeper node.

    Parameters
    ----------
    terrain : Terrain
        Seabed from :meth:`Terrain.depth_at` (bilinear; land 0).
    cage_lines : shapely LineString, LinearRing or MultiLineString
        Surface trace of the wall in the terrain's work CRS. A part whose
        first and last points coincide is a ring.
    step_m : float
        Largest arc-length step between nodes.

    Returns
    -------
    tuple of WallProfile

    Raises
    ------
    InputError
        If a line leaves the grid or crosses water of unknown depth.
    """
    if not step_m > 0:
        msg = f"wall sampling step_m = {step_m}; must be > 0"
        raise InputError(msg)
    inv = ~terrain.transform
    profiles = []
    for index, xy in _line_parts(cage_lines):
        s = ck.line_nodes(xy, np.column_stack(inv @ (xy[:, 0], xy[:, 1])), step_m)
        nodes, d, mids, d_mid = _seabed(terrain, xy, s)
        t = ck.parabola_peaks(d[:-1], d_mid, d[1:])
        new = np.flatnonzero(~np.isnan(t))
        if new.size:
            s = np.sort(np.r_[s, s[new] + t[new] * np.diff(s)[new]])
            nodes, d, mids, d_mid = _seabed(terrain, xy, s)
        bad = np.flatnonzero(np.isnan(np.r_[d, d_mid]))
        if bad.size:
            x, y = np.r_[nodes, mids][bad[0]]
            msg = (
                f"cage line part {index} passes ({x:.1f}, {y:.1f}), outside {terrain.source} or over "
                "water of unknown depth; a wall cannot rest there: cut the cage inside the survey"
            )
            raise InputError(msg)
        closed = bool(np.allclose(xy[0], xy[-1]))
        profiles.append(WallProfile(index, closed, s, nodes, np.maximum(d, 0.0), np.maximum(d_mid, 0.0)))
    return tuple(profiles)


# ---------------------------------------------------------------- public entry


def _check_args(
    shape: str, range_m: float, cone_height_m: float | None, max_stations: int | None, method: str
) -> None:
    if shape not in SHAPES:
        msg = f"sensor shape = {shape!r} is not allowed; use one of {', '.join(SHAPES)}"
        raise InputError(msg)
    if method not in METHODS:
        msg = f"cover method = {method!r} is not allowed; use one of {', '.join(METHODS)}"
        raise InputError(msg)
    if not (isinstance(range_m, int | float) and math.isfinite(range_m) and range_m > 0):
        msg = f"sensor range_m = {range_m!r}; must be a positive number of metres"
        raise InputError(msg)
    if shape == "cone" and not (
        isinstance(cone_height_m, int | float) and math.isfinite(cone_height_m) and cone_height_m > 0
    ):
        msg = f"sensor cone_height_m = {cone_height_m!r}; a cone needs a positive height in metres"
        raise InputError(msg)
    if max_stations is not None and not (isinstance(max_stations, int) and max_stations >= 0):
        msg = f"max_stations = {max_stations!r}; must be a whole number >= 0"
        raise InputError(msg)


def _check_surface(wall: tuple[WallProfile, ...], radius: float, max_stations: int | None) -> None:
    """Fail fast when the wall's trace at the sea surface alone needs far more stations than the fleet.

    A station covers at most ``2 r`` of the surface trace (arc length; about
    that for a sphere on a gently curved line), so the wet trace of length L
    needs about L / 2r of them before any placement is tried.
    """
    if max_stations is None:
        return
    wet = sum(float(np.sum(np.diff(p.s_m)[(p.depth_m[:-1] > 0) | (p.depth_m[1:] > 0)])) for p in wall)
    need = math.floor(wet / (2.0 * radius))
    if need > 4 * max_stations:  # hopeless: else the placement runs and the error carries the proven bound
        msg = (
            f"the wall needs at least about {need} stations (its {wet:,.0f} m at the sea surface, one per "
            f"{2 * radius:.1f} m); the fleet has {max_stations}: add vehicles, use a longer sensor range "
            "or a shorter cage"
        )
        raise InfeasibleError(msg)


def _check_fleet(count: int, bound: float, max_stations: int | None) -> None:
    if max_stations is None or count <= max_stations:
        return
    proof = ""
    if not math.isnan(bound):
        proof = f" (no cover has fewer than {math.ceil(bound - 1e-6)}: lower bound {bound:.1f})"
    msg = (
        f"the wall needs {count} stations{proof}; the fleet has {max_stations}: add vehicles, use a "
        "longer sensor range or a shorter cage"
    )
    raise InfeasibleError(msg)


def cover_wall(
    terrain: Terrain,
    cage_lines: BaseGeometry,
    *,
    shape: str = "sphere",
    range_m: float,
    cone_height_m: float | None = None,
    station_keeping_m: float = 0.0,
    max_stations: int | None = None,
    method: str = "auto",
    time_limit_s: float = 3.0,
    compute_bound: bool = True,
    min_water_m: float = 0.0,
) -> WallCover:
    """Place sensor stations so that every point of the cage wall is within range.

    Parameters
    ----------
    terrain : Terrain
        The seabed (work CRS, metres).
    cage_lines : shapely (Multi)LineString
        Surface trace of the containing wall in the work CRS.
    shape : {"sphere", "cone"}
        Sensor model. A sphere covers the wall points within ``range_m`` (3-D
        distance) of the station. A cone (apex at the vehicle, base a disc of
        radius ``range_m`` at ``cone_height_m``) covers the points inside it;
        its vehicle holds close enough that the base lies behind the wall.
        Both models are proven exactly in 3-D, the same models as
        ``geocage verify`` checks.
    range_m : float
        Sensor range r, metres (> 0).
    cone_height_m : float, optional
        Cone only: the cone's height h (vehicle to disc), metres. The
        vehicle holds a little closer to the wall than h (its standoff: h
        less the station keeping and at least 5 % of h) so that its disc lies
        behind the wall however the vehicle drifts or the wall bends.
    station_keeping_m : float
        How far a vehicle may drift from where it holds, metres (>= 0). A
        wall point counts as covered only if the sensor still covers it after
        any such drift: a sphere covers within ``range_m - station_keeping_m``;
        a cone covers p if the ball of this radius around p lies in the cone.
    max_stations : int, optional
        Fleet size; more stations needed raises :class:`InfeasibleError`.
    method : {"auto", "milp", "dp", "greedy"}
        "dp": columns of stations by dynamic programming, plain and
        staggered (whichever needs fewer), then exact re-solving of windows
        (LNS); "milp": one exact MILP over a candidate
        grid (HiGHS, ``time_limit_s``); "auto": "milp" for small walls, else
        "dp"; "greedy": the textbook greedy set cover (a baseline).
    time_limit_s : float
        Time budget of the lower bound, seconds (its first round always
        runs; it is computed on a second thread while the stations are
        placed). The stations do not depend on it: the MILP and the local
        search stop at fixed work limits (branch-and-bound nodes, solver
        work), so a busy machine gives the same stations as an idle one; only
        past 4 times this budget are they cut short.
    compute_bound : bool
        Compute the lower bound (one LP round at least); False leaves
        ``lower_bound`` and ``gap`` NaN.
    min_water_m : float
        Water a holding vehicle keeps above and below it, metres (>= 0;
        config ``[missions] min_water_m``): stations sit at least this deep
        and this far above the seabed (the bound, on its own thread, keeps
        the looser default, so it stays a lower bound). Where the terrain
        carries the coastline's polygons, no station sits inside them.

    Returns
    -------
    WallCover

    Raises
    ------
    InputError
        Bad range, shape, height or lines; a cone whose vehicle would sit on
        land or in the seabed.
    InfeasibleError
        The cover needs more stations than ``max_stations``.

    Notes
    -----
    Every station is proven to leave no hole and the lower bound holds for
    stations anywhere on the wall (module docstring). Known case: over a flat
    seabed of depth D <= sqrt(3) r along a straight line of length L, one row
    at D/2 with ``n = ceil(L / (2 w))``, ``w = sqrt(r**2 - D**2 / 4)``, centred
    at ``(i - 1/2) L / n``, is optimal: a station at depth z covers surface
    length ``2 sqrt(r**2 - z**2)`` and seabed length ``2 sqrt(r**2 - (D-z)**2)``,
    whose mean is at most 2w when 2w >= r.

    Examples
    --------
    >>> import numpy as np
    >>> from shapely.geometry import LineString
    >>> from geocage.terrain.read import make_terrain
    >>> terrain = make_terrain(np.full((40, 40), 20.0), cell_size_m=5.0, origin_xy_m=(500_000.0, 6_000_200.0))
    >>> line = LineString([(500_020, 6_000_100), (500_180, 6_000_100)])
    >>> cover = cover_wall(terrain, line, range_m=25.0, method="dp", compute_bound=False)
    >>> cover.station_count  # ceil(160 / (2 sqrt(25**2 - 10**2)))
    4
    """
    _check_args(shape, range_m, cone_height_m, max_stations, method)
    if not (isinstance(time_limit_s, int | float) and time_limit_s >= 0):
        msg = f"time_limit_s = {time_limit_s!r}; must be a number of seconds >= 0"
        raise InputError(msg)
    if not (isinstance(min_water_m, int | float) and 0 <= min_water_m < math.inf):
        msg = f"min_water_m = {min_water_m!r}; must be a finite number of metres >= 0"
        raise InputError(msg)
    token = ck.MIN_WATER_M.set(float(min_water_m))
    try:
        return _cover_wall(
            terrain, cage_lines, shape, range_m, cone_height_m, station_keeping_m, max_stations, method,
            time_limit_s, compute_bound,
        )  # fmt: skip
    finally:
        ck.MIN_WATER_M.reset(token)


def _cover_wall(
    terrain, cage_lines, shape, range_m, cone_height_m, station_keeping_m, max_stations, method,
    time_limit_s, compute_bound,
) -> WallCover:  # fmt: skip
    """:func:`cover_wall` after its checks, with the station clearance set."""
    started = time.monotonic()
    cone = cone_model(shape, float(range_m), cone_height_m, station_keeping_m)
    r = float(range_m) - float(station_keeping_m) if cone is None else cone.radius_m
    step = min(r / 16.0, terrain.cell_size_m / 2.0)
    wall = sample_wall(terrain, cage_lines, step_m=step)
    if cone is not None:
        cone = fit_band(cone, wall)
        r = cone.radius_m
    _check_surface(wall, r, max_stations)
    prob = build_problem(terrain, wall, shape, r, cone)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="geocage-bound")
    try:
        bounding = (
            pool.submit(bound_count, terrain, wall, shape, prob, cone, started + time_limit_s)
            if compute_bound
            else None
        )
        search_end = started + _SAFETY * time_limit_s
        placed = place(prob, method, search_end, max_stations)
        st, used, vehicles = (
            placed
            if cone is None
            else sweep_bands(terrain, wall, cone, method, search_end, placed, max_stations)
        )
        bound = math.nan if bounding is None else bounding.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    if not len(st):
        bound = 0.0
    count = len(st)
    _check_fleet(count, bound, max_stations)
    gap = count / bound - 1.0 if bound > 0 else (math.nan if math.isnan(bound) else 0.0)
    logger.debug(
        "cover: %d stations (%s) on %.0f m of wall, %.0f m2; lower bound %.1f, gap %.1f%%, %.1f s",
        count,
        used,
        sum(p.length_m for p in wall),
        sum(p.area_m2 for p in wall),
        bound,
        100 * gap,
        time.monotonic() - started,
    )
    return WallCover(
        stations_xyz_m=np.column_stack([st.xy, st.z]),
        vehicle_xyz_m=vehicles,
        station_part=np.array([wall[i].part_index for i in st.part], int),
        station_s_m=st.s.copy(),
        sensor_range_m=float(range_m),
        shape=shape,
        cone_height_m=cone_height_m if shape == "cone" else None,
        station_keeping_m=float(station_keeping_m),
        station_count=count,
        lower_bound=bound,
        gap=gap,
        method=used,
        wall=wall,
        crs=terrain.crs,
    )
