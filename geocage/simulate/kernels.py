"""Numeric kernels of :mod:`geocage.simulate.simulation` (private).

The moving parts of a simulated run, kept apart from the scenario logic:

* :class:`WaterMap` -- where the entity may be: water and unknown cells,
  never land; a one-cell ring of open sea around the grid (the sea goes on
  past the frame, as in :func:`geocage.reach.fields.entity_arrival_s`), so reaching
  the ring or unknown water is an escape. Segment tests are exact
  (:func:`geocage.reach.kernels.segment_clear`): a step never touches land,
  not even at a cell corner.
* :func:`move_entity` -- one step of the three entity models.
* :func:`next_hop_field` -- a descent field (Dijkstra from a target set on the
  16-neighbour centre graph) that the adversary follows.
* timed routes of the vehicles and point-to-segment distances for the
  detection and guarantee checks;
* the run's geometry: the entity's first heading, the exits and descent
  fields the adversary follows, where a step crosses a cage line.

Nothing here validates input or logs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import csgraph
from shapely.geometry import LineString, Point

from geocage.reach import centre_graph, segment_clear
from geocage.terrain.read import Terrain

__all__ = [
    "EntityState",
    "WaterMap",
    "exit_field",
    "exit_mask",
    "first_crossing",
    "hole_field",
    "initial_heading",
    "move_entity",
    "next_hop_field",
    "route_knots",
    "segment_point_distance",
    "track_positions",
]

TURN_SD_RAD = 0.35  # random walk: sd of the heading change per step
SPEED_MIN_FRAC = 0.4  # random walk: slowest cruising speed, share of the top speed
_TRIES = 16
_STEP_TOL_M = 1e-6  # float slack on a step: coordinates of ~1e7 m carry ~1e-9 m of rounding


class WaterMap:
    """Free space of the entity on a terrain: water and unknown cells, plus a ring of sea."""

    __slots__ = (
        "_graph",
        "_padded",
        "cell_m",
        "cols",
        "depth_m",
        "known",
        "passable",
        "rows",
        "unknown",
        "x0",
        "y0",
    )

    def __init__(self, terrain: Terrain) -> None:
        self.passable = terrain.water | terrain.unknown
        self.unknown = terrain.unknown
        self.known = terrain.water
        self._padded = np.pad(self.passable, 1, constant_values=True)
        self.depth_m = np.where(terrain.water, terrain.depth_m, np.nan)
        self.x0, self.y0 = float(terrain.transform.c), float(terrain.transform.f)
        self.cell_m = float(terrain.cell_size_m)
        self.rows, self.cols = terrain.shape
        self._graph = None

    def rc(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Fractional (row, col) of a point."""
        return (self.y0 - y_m) / self.cell_m, (x_m - self.x0) / self.cell_m

    def centre_xy(self, flat: int) -> tuple[float, float]:
        """Work-CRS centre of a cell given by its flat index."""
        r, c = divmod(int(flat), self.cols)
        return self.x0 + (c + 0.5) * self.cell_m, self.y0 - (r + 0.5) * self.cell_m

    def cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of the cell holding a point; may lie outside the grid."""
        r, c = self.rc(x_m, y_m)
        return math.floor(r), math.floor(c)

    def flat(self, x_m: float, y_m: float) -> int:
        """Flat index of the cell holding a point, -1 outside the grid."""
        r, c = self.cell(x_m, y_m)
        return r * self.cols + c if (0 <= r < self.rows and 0 <= c < self.cols) else -1

    def escaped(self, x_m: float, y_m: float) -> str | None:
        """Why a point counts as escaped ("map frame", "unknown water") or None."""
        r, c = self.cell(x_m, y_m)
        if not (0 <= r < self.rows and 0 <= c < self.cols):
            return "map frame"
        return "unknown water" if self.unknown[r, c] else None

    def seabed_m(self, x_m: float, y_m: float) -> float:
        """Depth of the cell holding a point (NaN for unknown water or outside)."""
        r, c = self.cell(x_m, y_m)
        if 0 <= r < self.rows and 0 <= c < self.cols:
            return float(self.depth_m[r, c])
        return math.nan

    def clear(self, a_xy: np.ndarray, b_xy: np.ndarray) -> bool:
        """True if the segment a-b touches no land cell (the sea ring counts as free)."""
        ra, ca = self.rc(a_xy[0], a_xy[1])
        rb, cb = self.rc(b_xy[0], b_xy[1])
        return segment_clear(self._padded, np.array([ra + 1.0, ca + 1.0]), np.array([rb + 1.0, cb + 1.0]))

    def clear_known(self, a_xy: np.ndarray, b_xy: np.ndarray) -> bool:
        """True if the segment a-b touches only known water (a vehicle's straight transit)."""
        ra, ca = self.rc(a_xy[0], a_xy[1])
        rb, cb = self.rc(b_xy[0], b_xy[1])
        return segment_clear(self.known, np.array([ra, ca]), np.array([rb, cb]))

    def graph(self):
        """The 16-neighbour centre graph of the free cells (built once)."""
        if self._graph is None:
            self._graph = centre_graph(self.passable)
        return self._graph


@dataclass(slots=True)
class EntityState:
    """The simulated entity: position (x_m, y_m, depth_m), heading and cruising speed share."""

    xyz: np.ndarray
    heading_rad: float
    speed_frac: float = 1.0


def _try_move(wm: WaterMap, st: EntityState, heading: float, dist_m: float) -> bool:
    x, y = st.xyz[0], st.xyz[1]
    nx, ny = x + dist_m * math.cos(heading), y + dist_m * math.sin(heading)
    if not wm.clear(np.array([x, y]), np.array([nx, ny])):
        return False
    st.xyz[0], st.xyz[1] = nx, ny
    st.heading_rad = heading
    return True


def _move_depth(wm: WaterMap, st: EntityState, rng: np.random.Generator, step_m: float) -> float:
    """Random vertical move kept between the surface and the seabed; returns the metres used."""
    seabed = wm.seabed_m(st.xyz[0], st.xyz[1])
    dz = float(np.clip(rng.normal(0.0, 0.1 * step_m), -0.3 * step_m, 0.3 * step_m))
    old = st.xyz[2]
    z = old + dz
    z = min(max(z, 0.0), seabed) if math.isfinite(seabed) else max(z, 0.0)
    st.xyz[2] = z
    return abs(z - old)


def _clamp_depth(wm: WaterMap, st: EntityState) -> None:
    seabed = wm.seabed_m(st.xyz[0], st.xyz[1])
    if math.isfinite(seabed):
        st.xyz[2] = min(max(st.xyz[2], 0.0), seabed)


def move_entity(
    wm: WaterMap,
    st: EntityState,
    rng: np.random.Generator,
    step_m: float,
    model: str,
    *,
    goal_heading_rad: float | None = None,
    field: np.ndarray | None = None,
) -> None:
    """Move the entity by at most ``step_m`` metres (3-D) through free water, in place.

    ``model`` is "random_walk" (correlated random walk: the heading turns by a
    normal angle each step, the cruising speed drifts between 40 % and 100 %
    of the top speed), "straight" (a straight run that reflects off land) or
    "steer" (the adversary: along ``field`` if given, else straight towards
    ``goal_heading_rad`` with reflections). Land is never entered; a step
    with no free direction leaves the entity where it is.
    """
    start = st.xyz.copy()
    vertical = _move_depth(wm, st, rng, step_m)
    horizontal = math.sqrt(max(step_m * step_m - vertical * vertical, 0.0))
    if model == "random_walk":
        st.speed_frac = float(np.clip(st.speed_frac + rng.normal(0.0, 0.1), SPEED_MIN_FRAC, 1.0))
        dist = horizontal * st.speed_frac
        heading = st.heading_rad + rng.normal(0.0, TURN_SD_RAD)
        if not _try_move(wm, st, heading, dist):
            for _ in range(_TRIES):
                if _try_move(wm, st, heading + rng.normal(0.0, math.pi / 2), dist):
                    break
    elif field is not None:
        _follow_field(wm, st, field, horizontal)
    else:
        heading = st.heading_rad if goal_heading_rad is None else goal_heading_rad
        _reflecting_move(wm, st, rng, heading, horizontal)
    _clamp_depth(wm, st)
    _limit_step(wm, st, start, step_m)


def _limit_step(wm: WaterMap, st: EntityState, start: np.ndarray, step_m: float) -> None:
    """Shorten a move whose depth had to follow a shoaling seabed so the 3-D step stays within ``step_m``.

    The move is scaled back along itself (the segment stays clear of land)
    and the depth clamped again; after a few tries the entity keeps its
    horizontal position and only changes depth, which is always valid.
    """
    for _ in range(4):
        move = st.xyz - start
        length = float(np.linalg.norm(move))
        if length <= step_m + _STEP_TOL_M:
            return
        st.xyz[:] = start + move * (step_m / length)
        _clamp_depth(wm, st)
    st.xyz[:2] = start[:2]
    st.xyz[2] = start[2] + float(np.clip(st.xyz[2] - start[2], -step_m, step_m))
    _clamp_depth(wm, st)


def _reflecting_move(
    wm: WaterMap, st: EntityState, rng: np.random.Generator, heading: float, dist: float
) -> None:
    if _try_move(wm, st, heading, dist):
        return
    for h in (math.pi - heading, -heading, heading + math.pi):
        if _try_move(wm, st, h, dist):
            return
    for _ in range(_TRIES):
        if _try_move(wm, st, rng.uniform(0.0, 2.0 * math.pi), dist):
            return


def _follow_field(wm: WaterMap, st: EntityState, field: np.ndarray, dist: float) -> None:
    """Walk ``dist`` metres down a next-hop field (stops at a target cell)."""
    for _ in range(64):
        if dist <= 1e-9:
            return
        here = wm.flat(st.xyz[0], st.xyz[1])
        if here < 0 or field[here] < 0:
            return
        pos = st.xyz[:2].copy()
        goal = np.array(wm.centre_xy(int(field[here])))
        if not wm.clear(pos, goal):
            goal = np.array(wm.centre_xy(here))
        gap = float(np.hypot(*(goal - pos)))
        if gap <= 1e-9:
            return
        take = min(dist, gap)
        st.xyz[:2] = pos + (goal - pos) * (take / gap)
        st.heading_rad = math.atan2(goal[1] - pos[1], goal[0] - pos[0])
        dist -= take


def next_hop_field(wm: WaterMap, targets: np.ndarray) -> np.ndarray:
    """Next cell (flat index) on a shortest water path to the nearest target; -1 at targets.

    Dijkstra from every target cell at once on the 16-neighbour centre graph
    (whose edges touch only free cells); the predecessor of a cell is its
    next hop towards the target set. Unreachable cells get -1 too.
    """
    sources = np.flatnonzero(np.asarray(targets, bool).ravel() & wm.passable.ravel())
    hop = np.full(wm.rows * wm.cols, -1, dtype=np.int64)
    if sources.size == 0:
        return hop
    _dist, pred, _src = csgraph.dijkstra(
        wm.graph(), directed=True, indices=sources, min_only=True, return_predecessors=True
    )
    ok = pred >= 0
    hop[ok] = pred[ok]
    return hop


def route_knots(path_xyz_m: np.ndarray, depart_s: float, speed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions of a route's vertices for a vehicle leaving at ``depart_s``."""
    path = np.asarray(path_xyz_m, dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    t = depart_s + np.concatenate([[0.0], np.cumsum(seg)]) / speed_m_s
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], path[keep]


def track_positions(knot_t: np.ndarray, knot_xyz: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Positions (len(times), 3) along a timed route; holds before the first and after the last knot."""
    return np.column_stack([np.interp(times_s, knot_t, knot_xyz[:, k]) for k in range(3)])


def segment_point_distance(p0: np.ndarray, p1: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Least 3-D distance from the segment p0-p1 to each of ``pts`` (n, 3)."""
    d = p1 - p0
    dd = float(d @ d)
    if dd <= 0.0:
        return np.linalg.norm(pts - p0, axis=1)
    s = np.clip((pts - p0) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(pts - (p0 + s[:, None] * d), axis=1)


# --------------------------------------------------------------------------- run geometry


def initial_heading(wm: WaterMap, model: str, rng: np.random.Generator, x_m: float, y_m: float) -> float:
    """Random for the random walk; towards the nearest open-sea exit (with scatter) for a straight run."""
    if model != "straight":
        return float(rng.uniform(0.0, 2.0 * math.pi))
    exits = np.flatnonzero(exit_mask(wm).ravel())
    if exits.size == 0:
        return float(rng.uniform(0.0, 2.0 * math.pi))
    r, c = np.divmod(exits, wm.cols)
    x = wm.x0 + (c + 0.5) * wm.cell_m
    y = wm.y0 - (r + 0.5) * wm.cell_m
    k = int(np.argmin(np.hypot(x - x_m, y - y_m)))
    return math.atan2(y[k] - y_m, x[k] - x_m) + float(rng.normal(0.0, 0.35))


def exit_mask(wm: WaterMap) -> np.ndarray:
    """Where the entity escapes: unknown water and the free cells of the map frame."""
    mask = wm.unknown.copy()
    frame = np.zeros_like(mask)
    frame[[0, -1], :] = True
    frame[:, [0, -1]] = True
    return mask | (frame & wm.passable)


def exit_field(wm: WaterMap, fields: dict) -> np.ndarray:
    """The descent field to the nearest exit (kept in ``fields``)."""
    if "exit" not in fields:
        fields["exit"] = next_hop_field(wm, exit_mask(wm))
    return fields["exit"]


def hole_field(wm: WaterMap, fields: dict, cell: int) -> np.ndarray:
    """The descent field to one cell (flat index), kept in ``fields``."""
    key = ("hole", cell)
    if key not in fields:
        target = np.zeros(wm.rows * wm.cols, dtype=bool)
        target[cell] = True
        fields[key] = next_hop_field(wm, target.reshape(wm.rows, wm.cols))
    return fields[key]


def first_crossing(lines, region, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, float]:
    """First point where the step p0-p1 crosses ``lines`` (else the region's boundary), and its fraction.

    The point is (x, y, depth interpolated along the step); p1 and 1.0 if the
    step crosses neither.
    """
    seg = LineString([tuple(p0[:2]), tuple(p1[:2])])
    pts = np.zeros((0, 2))
    for geom in (lines, region.boundary):
        if geom is not None and not geom.is_empty and seg.length > 0:
            pts = shapely.get_coordinates(seg.intersection(geom))
            if len(pts):
                break
    if not len(pts):
        return p1.copy(), 1.0
    along = np.array([seg.project(Point(*xy)) for xy in pts])
    k = int(np.argmin(along))
    frac = float(along[k] / seg.length)
    return np.array([pts[k, 0], pts[k, 1], p0[2] + frac * (p1[2] - p0[2])]), frac
