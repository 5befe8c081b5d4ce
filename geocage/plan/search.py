"""The design-time search of the containing cage, and fleet sizing (private to :mod:`geocage.plan`).

:func:`run_search` is the search of :func:`geocage.plan.planner.search_containing_cage`
(why it is built this way: the module notes of :mod:`geocage.plan.planner`);
:func:`geocage.plan.sizing.size_fleet` runs the same search as if every vehicle
start were a base with as many vehicles as needed (``per_base``).

Both evaluate design times through one :class:`_Cache`: the entity and fleet
arrival fields and the entity-first region are computed once; a min cut is
solved once per distinct (source mask, outside mask) and a cage is covered,
routed and timed once per distinct cut (its inside mask), whatever design
time asked for it.
"""

from __future__ import annotations

import bisect
import copy
import dataclasses
import hashlib
import logging
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from geocage.cage.cut import Cage, Cut, UncoverableError, cut_value_m2, solve_cut, trace_cut
from geocage.errors import InfeasibleError
from geocage.plan.evaluate import (
    cover_cage,
    earliest_manned_s,
    entity_first_region,
    evaluate_containing,
    reach_square_cells,
    station_reach_m,
    wall_arrival_s,
)
from geocage.reach.fields import contaminated_mask, entity_arrival_s, fleet_arrival_s

if TYPE_CHECKING:
    from collections.abc import Callable

    from geocage.cover.wall import WallCover
    from geocage.model import CagePhase, Scenario
    from geocage.terrain.read import Terrain

__all__ = ["SearchCache", "SearchResult", "run_search", "station_area_bound_m2"]

logger = logging.getLogger(__name__)

SCAN_FACTOR = 1.6  # the geometric scan's ratio of consecutive design times
SCAN_STEPS = 16  # at most this many scan points before the first reachable cage, and as many after
_LINE_SLACK = 0.97
SIZING_FACTOR = 10  # fleet sizing covers walls of up to this many times the fleet's vehicles
SIZING_RESOLUTION = 0.05  # and narrows its bracket to this share of the design time (advice, not a plan)
# A search that finds no reachable cage tries again with cages designed as for a slower fleet
# (design paces): its walls stay closer, and a fleet that is faster than a design's pace closes
# that design's cage sooner. Tried only after a near miss (the closest cage would close with a
# fleet at most NEAR_MISS times as fast), first success wins.
DESIGN_PACES = (1.05, 1.15, 1.35)
NEAR_MISS = 1.5
BAND_LABELLINGS = 24  # the most labellings a band of design cuts may take to prove none closes in time
_TAU_SLACK_S = 1e-3  # a pair is called bad at a closing time only this clearly (float rounding)
# the two cells of every horizontal, then every vertical, 4-neighbour pair of a grid
_PAIRS = (
    ((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
    ((slice(0, -1), slice(None)), (slice(1, None), slice(None))),
)


def station_area_bound_m2(range_m: float, depth_max_m: float) -> float:
    """Most wall area one station can cover: ``min(pi r D, 4 r**2)``.

    A station on a wall covers the wall inside its ball of radius r. On a
    wall that bends no more sharply than a circle, the line inside the ball
    is at most ``pi r`` long (a circle of radius r/2 through the station) and
    the wall there at most ``D`` deep (the deepest water on the map), and the
    area inside the ball at most ``4 r**2`` (the same circle: 4/pi times the
    flat disc). A min-cut wall is straight in open water and wraps convex
    obstacles, so this holds for the walls the search compares.
    """
    return float(min(math.pi * range_m * depth_max_m, 4.0 * range_m**2))


@dataclass(slots=True)
class _Eval:
    """One design time: its cut (or why none), and the cage's phase (or why none)."""

    design_s: float
    status: str  # "reachable", "late", "fleet" (too few vehicles), "skipped" (cannot beat the best), "edge"
    phase: CagePhase | None = None
    note: str = ""
    wall_area_m2: float = math.nan

    @property
    def reachable(self) -> bool:
        return self.status == "reachable"

    @property
    def count(self) -> int:
        return len(self.phase.stations_xyz_m) if self.phase is not None else -1


class _Uncoverable(str):
    """Why a design time has no cage: every wall crosses water no station can cover (a later one may not)."""


def _key(*masks: np.ndarray) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for m in masks:
        h.update(np.packbits(m).tobytes())
    return h.digest()


def _around(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The box of ``mask``'s cells and every cell next to them (rows, cols), None if it has none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return (
        slice(max(rows[0] - 1, 0), min(rows[-1] + 2, mask.shape[0])),
        slice(max(cols[0] - 1, 0), min(cols[-1] + 2, mask.shape[1])),
    )


def _pairwise_apart(points: np.ndarray, apart_sq: float) -> np.ndarray:
    """The (k, 2) points taken in order that lie over ``sqrt(apart_sq)`` from every one taken before."""
    picked: list[np.ndarray] = []
    for p in points:
        if not picked or float(np.min(np.sum((np.asarray(picked) - p) ** 2, axis=1))) > apart_sq:
            picked.append(p)
    return np.asarray(picked, dtype=float).reshape(-1, 2)


def _blocked_at_every_closing_time(
    open_: np.ndarray,
    start: np.ndarray,
    target: np.ndarray,
    pairs: list[tuple[np.ndarray, np.ndarray]],
    budget: int,
) -> int | None:
    """Labellings that prove a bad path from ``start`` to ``target`` at every closing time, or None.

    ``pairs``: the (lo, hi) bounds of the horizontal then the vertical
    4-neighbour pairs of cells (:meth:`_Cache.band_never_in_time`); a pair
    of open cells is *bad* at closing time tau if ``lo > tau`` or
    ``hi < tau`` (or ``lo`` is never). For an interval ``[a, b]`` of tau,
    pairs with ``lo > b`` or ``hi < a`` are bad throughout it, so one
    labelling (cells at even, pairs at odd offsets of a doubled grid,
    4-connected) proves the whole interval when they join ``start`` to
    ``target``. The rays below every finite ``lo`` and above every finite
    ``hi`` take one each; the interval between is halved (geometrically)
    until each part is proven, giving up at a single tau with no bad path
    (something may close then) or after ``budget`` labellings.
    """
    rows, cols = open_.shape
    grid = np.zeros((2 * rows - 1, 2 * cols - 1), dtype=bool)
    grid[::2, ::2] = open_
    joint = [open_[a] & open_[b] for a, b in _PAIRS]
    count = 0

    slots = ((slice(0, None, 2), slice(1, None, 2)), (slice(1, None, 2), slice(0, None, 2)))  # h, v pairs

    def proven(a: float, b: float) -> bool:
        nonlocal count
        count += 1
        for slot, (lo, hi), ok in zip(slots, pairs, joint, strict=True):
            grid[slot] = ok & ((lo > b + _TAU_SLACK_S) | (hi < a - _TAU_SLACK_S) | np.isinf(lo))
        labels, _ = ndimage.label(grid)
        cells = labels[::2, ::2]
        ids = np.unique(cells[start])
        return bool(np.isin(cells[target], ids[ids > 0]).any())

    lows = [lo[ok & np.isfinite(lo)] for (lo, _), ok in zip(pairs, joint, strict=True)]
    highs = [hi[ok & np.isfinite(hi)] for (_, hi), ok in zip(pairs, joint, strict=True)]
    t_lo = min((float(x.min()) for x in lows if x.size), default=math.inf)
    t_hi = max((float(x.max()) for x in highs if x.size), default=-math.inf)
    if not math.isfinite(t_lo) or not math.isfinite(t_hi):
        return None
    below, above = t_lo - 2 * _TAU_SLACK_S, max(t_hi, t_lo) + 2 * _TAU_SLACK_S
    if not proven(-math.inf, below) or not proven(above, math.inf):
        return None
    todo = [(below, above)]
    while todo:
        a, b = todo.pop(0)
        if proven(a, b):
            continue
        mid = math.sqrt(a * b) if a > 0.0 else 0.5 * (a + b)
        if count + 1 >= budget or not a < mid < b or not proven(mid, mid):
            return None
        todo += [(a, mid), (mid, b)]
    return count


class _Cache:
    """Arrival fields, min cuts and evaluated cages of one scenario, shared by its searches."""

    def __init__(
        self, scn: Scenario, *, arrival_s: np.ndarray | None = None, fleet_s: np.ndarray | None = None
    ) -> None:
        """``arrival_s`` / ``fleet_s``: the entity's and the fleet's arrival fields (s after the sighting,
        deployment included) when the caller has them already (the sweep shares the fleet's across
        candidates); computed from ``scn`` otherwise."""
        cfg, s0 = scn.config, scn.sightings[0]
        self.scn = scn
        if arrival_s is None:
            arrival_s = entity_arrival_s(
                scn.terrain, (s0.x_m, s0.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread
            )
        self.arrival = arrival_s
        if fleet_s is None:
            fleet_s = scn.deploy_s + fleet_arrival_s(
                scn.terrain, scn.starts_xyz_m, speed_m_s=cfg.fleet.speed_m_s
            )
        self.fleet_s = fleet_s
        self.manned_s = earliest_manned_s(scn, self.fleet_s)
        self.first = entity_first_region(scn, self.arrival, self.fleet_s, self.manned_s)
        # the fleet field the cages are designed for (:meth:`paced`); every bound and time uses the real one
        self.pace = 1.0
        self.design_fleet_s = self.fleet_s
        self._arrival_near_s: np.ndarray | None = None
        self._wet_core: np.ndarray | None = None
        # what is derived once per kept cut or cage (they live in cuts / traced): (what, id) -> value
        self._once: dict[tuple[str, int], Any] = {}
        self._design_at: dict[float, Cut | str] = {}  # design_untraced by design time
        # design times never cut: why none of the band of cuts around each can be the answer
        self.late_by_band: dict[float, tuple[float, float]] = {}  # (band): none closes in time
        self.long_by_band: dict[float, tuple[float, float, float]] = {}  # (band, stations): too many
        water = scn.terrain.water
        depth = scn.terrain.depth_m[water & np.isfinite(scn.terrain.depth_m)]
        depth_max_m = float(depth.max()) if depth.size else 0.0
        self.station_area_m2 = station_area_bound_m2(cfg.sensor.range_m, depth_max_m)
        # the bilinear seabed anywhere in a cell is at most the deepest of its 3 x 3 cell centres
        wet = np.where(water & np.isfinite(scn.terrain.depth_m), scn.terrain.depth_m, 0.0)
        self.depth_around_m = ndimage.maximum_filter(np.maximum(wet, 0.0), size=3, mode="nearest")
        self.barred = self._unholdable(scn, self.depth_around_m)
        self.cuts: dict[bytes, Cut | str] = {}
        self.traced: dict[bytes, Cage] = {}  # the cages of the cuts a search looked at closer, by inside
        # per family of nested cuts (b"A": design, b"L": shortest line): solved design times, sorted,
        # and each one's inside
        self._nested_times: dict[bytes, list[float]] = {b"A": [], b"L": []}
        self._nested_at: dict[bytes, dict[float, np.ndarray]] = {b"A": {}, b"L": {}}
        self.phases: dict[tuple, CagePhase | str] = {}
        self.walls: dict[bytes, tuple[WallCover | None, int | None, str]] = {}
        self._length_terrain: Terrain | None = None
        self.max_flows = 0
        self.covers = 0

    @staticmethod
    def _unholdable(scn: Scenario, depth_around_m: np.ndarray) -> np.ndarray | None:
        """Water where no station within the sensor's reach can hold: no wall through it has a cover.

        A station holds ``missions.min_water_m`` of water above and below it
        (:func:`geocage.cover.kernels.clearance`), so it needs at least twice
        that; it covers wall points within its reach (along the wall or in
        3-D, never farther than in a straight line). Where the deepest seabed
        within reach of any point of a cell (a maximum over the square of
        half-width reach + sqrt(2) cells of the 3 x 3 maxima) is shallower,
        no wall point there can be covered. The design cuts avoid such
        water (``barred`` of :func:`~geocage.cage.cut.solve_cage`): without
        it the least wall often runs through a shoal and no cage is found at
        that design time although a coverable wall exists. None if no cell is.
        """
        need_m = 2.0 * scn.config.missions.min_water_m
        if need_m <= 0.0:
            return None
        half = reach_square_cells(scn)
        deepest_m = ndimage.maximum_filter(depth_around_m, size=2 * half + 1, mode="nearest")
        barred = scn.terrain.water & (deepest_m < need_m)
        return barred if barred.any() else None

    def could_close_in_time(self, cage: Cage) -> bool:
        """False if no manning of ``cage`` can close before the entity reaches its wall (before covering it).

        Every wall point p has a vehicle within ``reach`` of it when the cage
        closes (its station's ball covers p: ``reach = r``; a cone's vehicle
        stands off at most ``sqrt(r**2 + h**2)``), and no route is shorter
        than the straight line, so the cage closes no earlier than
        ``deploy + max_p (min_i |p - start_i| - reach) / v_p``, nor than the
        latest over p of :func:`~geocage.plan.evaluate.earliest_manned_s`
        (the through-water bound: a wall behind land the fleet must go round).
        The entity's earliest arrival at the wall is the planner's own figure.
        """
        if cage.closed_basin or cage.lines.is_empty:
            return True
        cfg = self.scn.config
        xy, rr, cc = self._samples(cage)
        starts = self.scn.starts_xyz_m[:, :2]
        near_m = np.min(
            np.hypot(xy[:, None, 0] - starts[None, :, 0], xy[:, None, 1] - starts[None, :, 1]), axis=1
        )
        reach_m = station_reach_m(self.scn)
        close_s = self.scn.deploy_s + max(0.0, float(near_m.max()) - reach_m) / cfg.fleet.speed_m_s
        close_s = max(close_s, float(self.manned_s[rr, cc].max()))
        return self._wall_arrival_s(cage) - close_s >= cfg.cage.margin_s

    def _samples(self, cage: Cage) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The wall's line points a quarter cell apart and their cells (rows, cols), once per cage."""
        key = ("samples", id(cage))
        if key not in self._once:
            terrain = self.scn.terrain
            xy = shapely.get_coordinates(shapely.segmentize(cage.lines, terrain.cell_size_m / 4))
            col, row = ~terrain.transform @ (xy[:, 0], xy[:, 1])
            rr = np.clip(np.floor(row).astype(int), 0, terrain.shape[0] - 1)
            cc = np.clip(np.floor(col).astype(int), 0, terrain.shape[1] - 1)
            self._once[key] = (xy, rr, cc)
        return self._once[key]

    def _wall_arrival_s(self, cage: Cage) -> float:
        """:func:`~geocage.plan.evaluate.wall_arrival_s` of the cage's lines, once per cage."""
        key = ("arrival", id(cage))
        if key not in self._once:
            self._once[key] = wall_arrival_s(self.scn.terrain, self.arrival, cage.lines)
        return self._once[key]

    def stations_lower_bound(self, cage: Cage) -> float:
        """A cheap lower bound on the stations of ``cage``'s wall, before covering it.

        The wall needs at least its area over the most one station covers
        (:func:`station_area_bound_m2` at the deepest seabed along this wall),
        at least its wet surface length over ``pi r`` (the most line a ball
        of radius r holds on a wall bending no more sharply than a circle),
        and at least as many stations as it has wet points pairwise more than
        twice the sensor's reach apart (:meth:`packing_count`): the strongest
        of the three on the long, gently bent walls of open water.
        """
        if cage.closed_basin or cage.lines.is_empty:
            return 0.0
        r = self.scn.config.sensor.range_m
        xy, rr, cc = self._samples(cage)
        depth_m = float(self.depth_around_m[rr, cc].max()) if len(xy) else 0.0
        per_station = station_area_bound_m2(r, depth_m)
        by_area = float(cage.wall_area_m2) / per_station if per_station > 0 else 0.0
        return max(by_area, float(cage.length_m) / (math.pi * r), float(self.packing_count(cage)))

    def packing_count(self, cage: Cage) -> int:
        """How many points :meth:`packed_points` finds: a lower bound on the wall's stations."""
        return len(self.packed_points(cage))

    def packed_points(self, cage: Cage) -> np.ndarray:
        """Wet points of the wall pairwise more than twice the sensor's reach apart, picked along its lines.

        A station covers only wall points within its reach of it (in 3-D or
        along the wall, never nearer than in a straight line over the
        surface), so no station covers two such points and every cover has
        at least as many stations. Points of the lines a quarter cell apart
        where the seabed is wet, taken greedily in order; (k, 2) in the work CRS.
        """
        if cage.closed_basin or cage.lines.is_empty:
            return np.zeros((0, 2))
        key = ("packed", id(cage))
        if key in self._once:
            return self._once[key]
        xy, _, _ = self._samples(cage)
        wet = np.nan_to_num(self.scn.terrain.depth_at(xy[:, 0], xy[:, 1]), nan=0.0) > 0.0
        self._once[key] = found = _pairwise_apart(xy[wet], (2.0 * station_reach_m(self.scn)) ** 2)
        return found

    def enough_vehicles_in_time(self, cage: Cage) -> bool:
        """False if the fleet has too few vehicles that could be at the wall in time, before covering it.

        Each point of :meth:`packed_points` needs its own station, and each
        station its own vehicle (one vehicle per station), manned no earlier
        than the straight line from that vehicle's start less the reach. So
        the cage closes in time only if the points can be matched to distinct
        vehicles that each reach their point that way by the wall's arrival
        less the margin (a maximum bipartite matching): walls that are late
        only because the nearest base runs out of vehicles.
        """
        points = self.packed_points(cage)
        if len(points) == 0:
            return True
        cfg, scn = self.scn.config, self.scn
        by_s = self._wall_arrival_s(cage) - cfg.cage.margin_s - scn.deploy_s
        starts = scn.starts_xyz_m[:, :2]
        far_m = np.hypot(points[:, None, 0] - starts[None, :, 0], points[:, None, 1] - starts[None, :, 1])
        can = np.maximum(far_m - station_reach_m(scn), 0.0) / cfg.fleet.speed_m_s <= by_s
        if not can.any(axis=1).all():
            return False
        match = csgraph.maximum_bipartite_matching(sparse.csr_matrix(can), perm_type="column")
        return bool((match >= 0).all())

    def _band_ends(self, t_lo: float, t_hi: float) -> tuple[Cut, Cut] | None:
        """The design cuts at two design times with no design cut solved between them, else None.

        Only then does every design time between get exactly this bracket
        (:meth:`_nested`); closed basins and refusals bracket nothing.
        """
        ends = self.design_untraced(t_lo), self.design_untraced(t_hi)
        if not all(isinstance(c, Cut) and not c.closed_basin for c in ends):
            return None
        times = self._nested_times[b"A"]
        if bisect.bisect_right(times, t_lo) != bisect.bisect_left(times, t_hi):
            return None
        return ends

    def band_never_in_time(self, t_lo: float, t_hi: float) -> bool:
        """True if no design time strictly between two solved ones has a cut that closes in time by its cells.

        A cut at t between them holds ``S(t_lo) & S(t_hi)`` and lies within
        ``S(t_hi)`` (:meth:`_nested`, when no design cut was solved between
        them). :meth:`could_close_by_cells` passes a cut only if some closing
        time tau has, on every open 4-neighbour pair it separates,
        ``lo <= tau <= hi`` with ``lo`` the smaller
        :func:`~geocage.plan.evaluate.earliest_manned_s` of the two cells and
        ``hi`` the larger :attr:`arrival_near_s` less the margin. A path of
        pairs failing that at tau from the held cells to the cells outside
        ``S(t_hi)`` is separated by every such cut, so if one exists at every
        tau (:func:`_blocked_at_every_closing_time`, over the band's window)
        none of them closes in time: the search skips them without a cut.
        """
        ends = self._band_ends(t_lo, t_hi)
        if ends is None:
            return False
        lower, upper = ends
        held = lower.inside & upper.inside
        band = upper.inside & ~held
        if not band.any():  # every cut between is this one
            return not self.could_close_by_cells(upper)
        window = _around(band)  # the band and every cell next to it
        open_ = ~self.scn.terrain.land[window]
        manned_s, near_s = self.manned_s[window], self.arrival_near_s[window]
        margin_s = self.scn.config.cage.margin_s
        pairs = [
            (np.minimum(manned_s[a], manned_s[b]), np.maximum(near_s[a], near_s[b]) - margin_s)
            for a, b in _PAIRS
        ]
        start, target = open_ & held[window], open_ & ~upper.inside[window]
        if not start.any() or not target.any():
            return False
        return _blocked_at_every_closing_time(open_, start, target, pairs, BAND_LABELLINGS) is not None

    def band_too_long(self, t_lo: float, t_hi: float, count: int) -> float | None:
        """A lower bound on the stations of every cut strictly between two solved ones if over ``count``.

        Such a cut holds ``S(t_lo) & S(t_hi)`` and lies within ``S(t_hi)``
        (as in :meth:`band_never_in_time`), so its wet line is at least the
        shortest line between the two (a min cut of the band over a 1 m deep
        sea), which one station spans at most ``pi r`` of (the rule of
        :meth:`_Search._beyond`). Tried only where both ends' own lines
        already need more than ``count`` (their graph values: no trace).
        """
        ends = self._band_ends(t_lo, t_hi)
        if ends is None:
            return None
        lower, upper = ends
        per_m = math.pi * self.scn.config.sensor.range_m
        if min(self.wet_length_m(lower), self.wet_length_m(upper)) * _LINE_SLACK / per_m <= count:
            return None
        water = self.scn.terrain.water
        held = lower.inside & upper.inside
        found = self._solve(self.length_terrain, held, water & ~upper.inside)
        if not isinstance(found, Cut):
            return None
        need = _LINE_SLACK * float(found.cut_value_m2) / per_m
        return need if need > count else None

    def paced(self, pace: float) -> _Cache:
        """This cache with its cages designed as for a fleet ``pace`` times slower (same scenario).

        A design time's cut keeps out the water the fleet cannot reach by
        then, and the entity-first region in: with a faster fleet both give
        way and the wall may move out to where it is too long or too far to
        close in time, while the wall designed for a slower fleet would still
        close (sooner, with this one). So the design is not monotone in the
        fleet's speed; designing at a slower pace recovers those walls. Only
        the design fields change: every cage is still covered, routed and
        timed with the real fleet, every bound that skips a wall uses the real
        fleet, and the cuts, covers and phases found so far are shared (they
        are keyed by what they are, not by design time).
        """
        other = copy.copy(self)
        scn = self.scn
        fleet = scn.config.fleet
        slow = replace(
            scn, config=replace(scn.config, fleet=replace(fleet, speed_m_s=fleet.speed_m_s / pace))
        )
        other.pace = pace
        other.design_fleet_s = scn.deploy_s + (self.fleet_s - scn.deploy_s) * pace
        other.first = entity_first_region(slow, self.arrival, other.design_fleet_s)
        other._design_at = {}
        other.late_by_band, other.long_by_band = {}, {}
        other._nested_times = {b"A": [], b"L": []}
        other._nested_at = {b"A": {}, b"L": {}}
        return other

    def sources(self, t: float) -> np.ndarray:
        """The cut's sources at design time t: the contaminated set and the entity-first region."""
        return contaminated_mask(self.arrival, t) | self.first

    def design_cut(self, t: float) -> Cage | str:
        """The cage designed for t (:meth:`design_untraced`, its wall traced once), or why there is none."""
        found = self.design_untraced(t)
        if not isinstance(found, Cut):
            return found
        key = _key(found.inside)
        if key not in self.traced:
            self.traced[key] = trace_cut(self.scn.terrain, found)
        return self.traced[key]

    def design_untraced(self, t: float) -> Cut | str:
        """The cut designed for t: sources as above, the water no vehicle reaches by t outside.

        The design cuts are nested: as t grows the sources only grow and the
        outside only shrinks, so the least source side of a minimum cut only
        grows (Gallo, Grigoriadis & Tarjan 1989, parametric max flow). With
        ``S(a)`` and ``S(b)`` the cuts solved at the nearest design times
        ``a < t < b``, the cut at t holds ``S(a) & S(b)`` and lies within
        ``S(b)``: both join the terminals (:meth:`_nested`) and only the band
        between them is solved. The band's least min cut is the whole
        problem's (the back end returns the least source side), so the cage
        is the same at a fraction of the max flow; only where two cuts tie
        within the back end's integer rounding (about 1e-9 of the wall) may
        it be the other one, of the same value. The dense pass solves its
        grid in bisection order so that every band is narrow.
        """
        if t in self._design_at:  # the search asks for one design time several times
            return self._design_at[t]
        water = self.scn.terrain.water
        sources = self.sources(t)
        outside = water & (self.design_fleet_s > t) & ~sources
        key = b"A" + _key(sources, outside)
        if key not in self.cuts:
            lower, upper = self._nested(t, b"A")
            if lower is not None:
                sources = sources | lower
            if upper is not None:
                outside = outside | (water & ~upper)
            self.cuts[key] = self._solve(self.scn.terrain, sources, outside, barred=self.barred)
        self._design_at[t] = self._keep_nested(t, b"A", self.cuts[key])
        return self._design_at[t]

    def shortest_line_cut(self, t: float) -> Cut | str:
        """The cut of least wet length around the sources at t (over a 1 m sea), the map frame its sink.

        Nested in t like the design cuts (the sources grow, the sink stays),
        so it is solved between the ones solved around it (:meth:`_nested`).
        """
        sources = self.sources(t)
        key = b"L" + _key(sources)
        if key not in self.cuts:
            lower, upper = self._nested(t, b"L")
            outside = None if upper is None else self.scn.terrain.water & ~upper
            if lower is not None:
                sources = sources | lower
            self.cuts[key] = self._solve(self.length_terrain, sources, outside)
        return self._keep_nested(t, b"L", self.cuts[key])

    def _keep_nested(self, t: float, family: bytes, found: Cut | str) -> Cut | str:
        at = self._nested_at[family]
        if isinstance(found, Cut) and t not in at:
            bisect.insort(self._nested_times[family], t)
            at[t] = found.inside
        return found

    def _nested(self, t: float, family: bytes) -> tuple[np.ndarray | None, np.ndarray | None]:
        """What a least min cut at t holds and where it lies, from the solved design cuts around t.

        For design times ``a < b`` with least min cuts ``S(a)``, ``S(b)``,
        ``S(a) & S(b)`` is a min cut at ``a`` (submodularity), so every t in
        between has one holding it inside ``S(b)``.
        """
        times, at = self._nested_times[family], self._nested_at[family]
        i = bisect.bisect_left(times, t)
        below = at[times[i - 1]] if i > 0 else None
        above = at[times[i]] if i < len(times) else None
        if below is not None and above is not None:
            below = below & above
        return below, above

    def _solve(
        self,
        terrain: Terrain,
        sources: np.ndarray,
        outside: np.ndarray | None,
        barred: np.ndarray | None = None,
    ) -> Cut | str:
        """One min cut (a max flow), or why there is none (:class:`_Uncoverable`: only barred walls)."""
        self.max_flows += 1
        nbhd = self.scn.config.cage.neighbourhood
        try:
            return solve_cut(terrain, sources, neighbourhood=nbhd, outside=outside, barred=barred)
        except UncoverableError as exc:
            return _Uncoverable(exc)
        except InfeasibleError as exc:
            return str(exc)

    @property
    def length_terrain(self) -> Terrain:
        """The terrain over a 1 m deep sea: its cuts measure wet length (m), not wall area (made once)."""
        if self._length_terrain is None:
            terrain = self.scn.terrain
            depth_m = np.where(terrain.water, 1.0, terrain.depth_m)
            self._length_terrain = dataclasses.replace(terrain, depth_m=depth_m)
        return self._length_terrain

    def could_close_by_cells(self, cut: Cut) -> bool:
        """False if no manning of ``cut``'s wall can close in time, judged from its cells before tracing it.

        The traced line separates the centres of every two 4-neighbour cells
        the cut separates, so it has a point q in one of them: the cage
        closes no earlier than the larger over such pairs of the smaller
        :func:`~geocage.plan.evaluate.earliest_manned_s` of the two, and the
        entity reaches the line no later than at its sample point nearest
        some q (a quarter cell apart: in q's cell or a neighbour), so no
        later than the smaller over pairs of the larger 3 x 3 maximum of the
        arrival field (land counts as never: no sample point there is the
        one). The test of :meth:`could_close_in_time`, coarser and without
        the line: the search skips such a wall without tracing it.
        """
        if cut.closed_basin:
            return True
        key = ("by_cells", id(cut))
        if key in self._once:
            return self._once[key]
        window = _around(cut.inside)  # every cell next to an inside one
        if window is None:
            return True
        inside, open_ = cut.inside[window], ~self.scn.terrain.land[window]
        near_s, manned_s = self.arrival_near_s[window], self.manned_s[window]
        latest, earliest = -math.inf, math.inf
        for a, b in _PAIRS:
            cross = open_[a] & open_[b] & (inside[a] != inside[b])
            if cross.any():
                latest = max(latest, float(np.minimum(manned_s[a], manned_s[b])[cross].max()))
                earliest = min(earliest, float(np.maximum(near_s[a], near_s[b])[cross].min()))
        self._once[key] = verdict = earliest - latest >= self.scn.config.cage.margin_s
        return verdict

    def packing_by_cells(self, cut: Cut) -> int:
        """A lower bound on the stations of ``cut``'s wall from its cells, before tracing it.

        The traced line crosses the segment between the centres of every two
        4-neighbour cells the cut separates (:meth:`could_close_by_cells`),
        so it has a point within half a cell of that segment's midpoint.
        Where all nine cell centres around both cells have seabed below the
        surface, that point is wet (the seabed is bilinear between centres).
        Midpoints of such pairs picked greedily (by angle round the inside)
        more than twice the reach plus a cell apart give line points more
        than twice the reach apart: each needs its own station
        (:meth:`packed_points`).
        """
        if cut.closed_basin:
            return 0
        key = ("packing_by_cells", id(cut))
        if key in self._once:
            return self._once[key]
        terrain = self.scn.terrain
        window = _around(cut.inside)
        if window is None:
            return 0
        r0, c0 = window[0].start, window[1].start
        inside, core = cut.inside[window], self.wet_core[window]
        mids = []
        for (a, b), step in zip(_PAIRS, ((0.5, 1.0), (1.0, 0.5)), strict=True):
            rr, cc = np.nonzero(core[a] & core[b] & (inside[a] != inside[b]))
            mids.append(np.column_stack([r0 + rr + step[0], c0 + cc + step[1]]))  # (row, col) of the midpoint
        pts = np.concatenate(mids)
        found = 0
        if len(pts):
            centre = np.argwhere(inside).mean(axis=0) + np.array([r0 + 0.5, c0 + 0.5])
            pts = pts[np.argsort(np.arctan2(pts[:, 0] - centre[0], pts[:, 1] - centre[1]))]
            apart = (2.0 * station_reach_m(self.scn) / terrain.cell_size_m + 1.0) ** 2  # in cells
            found = len(_pairwise_apart(pts, apart))
        self._once[key] = found
        return found

    @property
    def wet_core(self) -> np.ndarray:
        """Cells whose 3 x 3 cell centres all have seabed below the surface (made once)."""
        if self._wet_core is None:
            terrain = self.scn.terrain
            seabed = np.where(terrain.land, 0.0, np.nan_to_num(terrain.depth_m, nan=-np.inf))
            seabed = np.where(terrain.unknown, -np.inf, seabed)
            self._wet_core = ndimage.minimum_filter(seabed, size=3, mode="nearest") > 0.0
        return self._wet_core

    @property
    def arrival_near_s(self) -> np.ndarray:
        """The 3 x 3 maximum of the entity's arrival field, land as never (made once)."""
        if self._arrival_near_s is None:
            arrival = np.nan_to_num(self.arrival, nan=np.inf, posinf=np.inf)
            arrival = np.where(self.scn.terrain.land, np.inf, arrival)
            self._arrival_near_s = ndimage.maximum_filter(arrival, size=3, mode="nearest")
        return self._arrival_near_s

    def wet_length_m(self, cage: Cage | Cut) -> float:
        """The graph value of ``cage``'s inside over a 1 m deep sea: its wet line, as the cut measures it."""
        if cage.closed_basin:
            return 0.0
        key = ("wet_length", id(cage))
        if key not in self._once:  # the dense pass asks for a band end's several times
            nbhd = self.scn.config.cage.neighbourhood
            self._once[key] = cut_value_m2(self.length_terrain, cage.inside, neighbourhood=nbhd)
        return self._once[key]

    def phase(self, t: float, cage: Cage, limit: int | None, per_base: bool) -> CagePhase | str:
        """The covered, routed and timed cage (or why it cannot be), once per distinct cut.

        ``limit`` caps the stations of a cover still to be computed (a cover
        needing more fails fast); a cover already known is reused whatever
        the limit, and one that failed is tried again only with a higher limit.
        """
        ck = _key(cage.inside)
        cover = self._cover(ck, cage, limit)
        if isinstance(cover, str):
            return cover
        if cover is not None and limit is not None and cover.station_count > limit:
            return f"the wall needs {cover.station_count} stations, more than {limit}"
        key = (ck, per_base)
        if key not in self.phases:
            try:
                self.phases[key] = evaluate_containing(
                    self.scn, self.arrival, t, cage, cover=cover, per_base=per_base
                )
            except InfeasibleError as exc:
                self.phases[key] = str(exc)
        found = self.phases[key]
        return found if isinstance(found, str) or found.design_s == t else replace(found, design_s=t)

    def bounded(self, phase: CagePhase, per_base: bool) -> CagePhase:
        """``phase`` with its cover's lower bound (the candidates are covered without it)."""
        cage = phase.extra.get("cage")
        if cage is None or cage.closed_basin or cage.lines.is_empty or math.isfinite(phase.auv_lower_bound):
            return phase
        self.covers += 1
        cover = cover_cage(self.scn, cage, max_stations=None)
        if cover.station_count != len(phase.stations_xyz_m):  # the placement stopped at its time limit
            logger.info(
                "cover with its bound: %d stations, %d before", cover.station_count, len(phase.stations_xyz_m)
            )
            return phase
        return evaluate_containing(
            self.scn, self.arrival, phase.design_s, cage, cover=cover, per_base=per_base
        )

    def _cover(self, ck: bytes, cage: Cage, limit: int | None) -> WallCover | str:
        known = self.walls.get(ck)
        if known is not None:
            cover, failed_at, msg = known
            if cover is not None or (limit is not None and limit <= failed_at):
                return cover if cover is not None else msg
        if cage.closed_basin or cage.lines.is_empty:
            return None  # nothing to cover: evaluate_containing makes the empty phase
        self.covers += 1
        try:
            cover = cover_cage(self.scn, cage, max_stations=limit, compute_bound=False)
        except InfeasibleError as exc:
            msg = str(exc)
            fleet = len(self.scn.starts_xyz_m)
            if limit not in (None, fleet) and msg.startswith("the wall needs"):  # a cap, not the fleet's size
                msg = f"{msg.split(';')[0]}, more than {limit}"
            self.walls[ck] = (None, limit, msg)
            return msg
        self.walls[ck] = (cover, None, "")
        return cover


@dataclass(slots=True)
class SearchResult:
    """What :func:`run_search` found, and how.

    Attributes
    ----------
    best : CagePhase or None
        The reachable cage with the fewest AUVs (the smaller wall on a tie);
        else the unreachable candidate with the largest margin; else None.
    trace : list of dict
        Every evaluated design time with its figures (``summary.json``'s ``search``).
    why : str
        Why the search stopped (``search_stop``).
    bracket_s : (float, float) or None
        The last unreachable design time before the first reachable one, and
        that one, after narrowing (``search_bracket``); None if none was reachable.
    resolution_s : float
        The width the bracket was narrowed to (``search_resolution_s``).
    grid : (float, float, float, int)
        The dense pass's grid: first design time, where it stopped, the
        ratio of consecutive design times less one, and how many it walked.
    """

    best: CagePhase | None
    trace: list[dict[str, Any]]
    why: str
    bracket_s: tuple[float, float] | None = None
    resolution_s: float = math.nan
    evals: list[_Eval] = field(default_factory=list)
    max_flows: int = 0
    covers: int = 0
    grid: tuple[float, float, float, int] = (math.nan, math.nan, math.nan, 0)


def resolution_s(scn: Scenario, t: float, fraction: float = 0.01) -> float:
    """The bracket's target width at design time t: 1 % of t (``fraction``; fleet sizing takes 5 %).

    Not one cell of entity travel (``cell / v_e``): the cut changes whenever
    ``t`` passes the arrival time of any cell on the contaminated set's edge
    or of the manned water's, far more often than one cell's travel. On the
    Firth of Lorn with 100 m spheres the bracket (732, 768) s at that width
    (40 s) missed a 15-AUV cage at 749 s (16 at 768 s). Design times whose
    masks are the same as an evaluated one's cost nothing (cached).
    """
    return fraction * t


class _Search:
    """One search over design times (see the module notes of :mod:`geocage.plan.planner`)."""

    def __init__(
        self,
        cache: _Cache,
        *,
        per_base: bool = False,
        bound: bool = False,
        on_evaluated: Callable[[dict[str, Any]], None] | None = None,
        dense: bool = True,
    ) -> None:
        """``dense`` False leaves out step 4, the dense pass (``bench/bench_search.py`` measures it)."""
        self.cache, self.scn, self.per_base, self.on_evaluated = cache, cache.scn, per_base, on_evaluated
        self.bound, self.dense = bound, dense
        self.fraction = SIZING_RESOLUTION if per_base else 0.01
        n = len(self.scn.starts_xyz_m)
        # covers are computed up to this many stations, so fleet sizing can reuse them
        self.max_stations: int | None = SIZING_FACTOR * n
        self.evals: list[_Eval] = []
        self.trace: list[dict[str, Any]] = []
        self.best: _Eval | None = None
        self.grid: tuple[float, float, float, int] = (math.nan, math.nan, math.nan, 0)

    def _better(self, e: _Eval) -> bool:
        if not e.reachable:
            return False
        if self.best is None:
            return True
        return (e.count, e.phase.wall_area_m2) < (self.best.count, self.best.phase.wall_area_m2)

    def evaluate(self, t: float, *, beat: bool = False, fewer: bool = False) -> _Eval:
        """Design, cover and time the cage at ``t``.

        With ``beat``, skip a wall that cannot beat the best (by its station
        lower bound or its closing time) before covering it; ``fewer`` asks
        for strictly fewer stations than the best (or, with no best yet, at
        most the fleet's vehicles), as the dense pass does.
        """
        cache = self.cache
        cap = self._target(fewer) if beat else None  # the most stations worth covering
        if cap is not None and t in cache.late_by_band:
            a, b = cache.late_by_band[t]
            note = f"no wall designed between {a:.0f} s and {b:.0f} s can close in time (by its cells)"
            return self._done(_Eval(t, "skipped", note=note))
        if cap is not None and t in cache.long_by_band and cache.long_by_band[t][2] > cap:
            a, b, need = cache.long_by_band[t]
            note = f"every wall designed between {a:.0f} s and {b:.0f} s needs over {need:.1f} stations"
            return self._done(_Eval(t, "skipped", note=note))
        if cap is not None:
            cut = cache.design_untraced(t)
            if isinstance(cut, Cut) and not cache.could_close_by_cells(cut):
                note = "the wall is too far from the starts to close in time (by its cells)"
                return self._done(_Eval(t, "skipped", note=note))
            if isinstance(cut, Cut) and (need := cache.packing_by_cells(cut)) > cap:
                note = f"the wall needs at least {need} stations (by its cells)"
                return self._done(_Eval(t, "skipped", note=note))
        cage = cache.design_cut(t)
        if isinstance(cage, _Uncoverable):  # not the map edge: later design times may wall elsewhere
            return self._done(_Eval(t, "fleet", note=str(cage)))
        if isinstance(cage, str):
            return self._done(_Eval(t, "edge", note=cage))
        area = float(cage.wall_area_m2)
        limit = self.max_stations
        if cap is not None:
            need = cache.stations_lower_bound(cage)
            if need > cap:
                why = f"the best has {self.best.count}" if self.best is not None else f"the fleet has {cap}"
                note = f"the wall ({area:,.0f} m2) needs over {need:.1f} stations; {why}"
                return self._done(_Eval(t, "skipped", note=note, wall_area_m2=area))
            if not cache.could_close_in_time(cage):
                note = f"the wall ({area:,.0f} m2) is too far from the starts to close in time"
                return self._done(_Eval(t, "skipped", note=note, wall_area_m2=area))
            if not self.per_base and not cache.enough_vehicles_in_time(cage):  # per base: no limit
                note = f"the wall ({area:,.0f} m2) needs more vehicles in time than the starts near it hold"
                return self._done(_Eval(t, "skipped", note=note, wall_area_m2=area))
            limit = cap if limit is None else min(limit, cap)
        phase = cache.phase(t, cage, limit, self.per_base)
        if isinstance(phase, str):
            if cap is not None and self.best is not None and phase.startswith("the wall needs"):
                phase = f"{phase}; the best has {self.best.count}"
            return self._done(_Eval(t, "fleet", note=phase, wall_area_m2=area))
        return self._done(_Eval(t, "reachable" if phase.reachable else "late", phase, wall_area_m2=area))

    def _target(self, fewer: bool) -> int:
        """The most stations a wall may need to be worth covering.

        Strictly fewer than the best with ``fewer``, as many without; while
        there is no best, the fleet's vehicles (fleet sizing: its cap).
        """
        if self.best is not None:
            return self.best.count - 1 if fewer else self.best.count
        return self.max_stations if self.per_base else len(self.scn.starts_xyz_m)

    def _done(self, e: _Eval) -> _Eval:
        self.evals.append(e)
        if e.phase is None:
            entry = {"design_s": e.design_s, "feasible": False, "note": e.note}
            if math.isfinite(e.wall_area_m2):
                entry["wall_area_m2"] = e.wall_area_m2
            logger.debug("design time %.0f s: %s", e.design_s, e.note)  # the summary's trace has them all
        else:
            p = e.phase
            entry = {
                "design_s": e.design_s, "feasible": e.reachable, "wall_area_m2": p.wall_area_m2,
                "stations": len(p.stations_xyz_m), "close_s": p.close_s, "margin_s": p.margin_s,
            }  # fmt: skip
            logger.debug(
                "design time %.0f s: wall %.0f m2, %d stations, closes at %.0f s, margin %.0f s",
                e.design_s, p.wall_area_m2, len(p.stations_xyz_m), p.close_s, p.margin_s,
            )  # fmt: skip
        if self.cache.pace != 1.0:
            entry["design_pace"] = self.cache.pace  # designed as for a fleet this many times slower
        self.trace.append(entry)
        if self.on_evaluated is not None:
            self.on_evaluated(entry)
        if self._better(e):
            self.best = e
        return e

    def run(self) -> SearchResult:
        scn = self.scn
        t0 = t = max(scn.deploy_s, 60.0)
        lo: float | None = scn.deploy_s if scn.deploy_s < t else None
        first: _Eval | None = None
        last_s = t * SCAN_FACTOR ** (SCAN_STEPS - 1)
        why = f"no reachable cage in {SCAN_STEPS} design times up to {last_s:.0f} s"
        for _ in range(SCAN_STEPS):  # 1. geometric scan up to the first reachable cage
            e = self.evaluate(t)
            if e.status == "edge":
                why = e.note
                break
            if e.reachable:
                first = e
                break
            if e.status == "fleet" or (e.status == "late" and not self.per_base):
                stop = self._beyond(t, self._target(fewer=True))  # no later cage the fleet could man?
                if stop is not None:
                    why = stop
                    break
            lo, t = t, t * SCAN_FACTOR
        end_s = t
        if first is not None:
            hi = first.design_s  # 2. narrow the bracket (lo unreachable, hi reachable)
            while lo is not None and hi - lo > resolution_s(scn, hi, self.fraction):
                mid = 0.5 * (lo + hi)
                if self.evaluate(mid).reachable:
                    hi = mid
                else:
                    lo = mid
            why, end_s = self._later(first.design_s)  # 3. a cheaper far wall later
        if self.dense:
            self._dense(t0, end_s)  # 4. every design time on the resolution's grid up to the stop
        return self._result(why, self._bracket())

    def _dense(self, t0: float, end_s: float) -> None:
        """Evaluate every design time ``t0 (1 + f)**k`` below ``end_s`` that could beat the best.

        Reachability is not monotone in ``T`` (walls through water too
        shallow for a station, or needing one more vehicle than the fleet
        has, sit between reachable ones), so no bisection can promise the
        fewest AUVs: on the Medes Islands with 40 m cones the scan and
        bisection found 15 AUVs where a grid 1 % apart finds 6. This pass
        walks that grid (``f``: the resolution, 1 %; fleet sizing 5 %) from
        the first design time to where the search stopped, which is sound:
        at and after ``end_s`` no cage can beat the best (``_beyond``) or
        none exists (the contaminated set reaches the map edge). A design
        time is covered only if its wall's station lower bound is below the
        best count (the fleet's vehicles while there is none) and it could
        close in time (:meth:`_Cache.could_close_in_time`); its cut alone
        is cheap, and a repeated cut is neither solved nor covered twice.
        """
        times, t = [], t0
        while t < end_s:
            times.append(t)
            t *= 1.0 + self.fraction
        self._settle(times)
        for t in times:
            self.evaluate(t, beat=True, fewer=True)
        self.grid = (t0, end_s, self.fraction, len(times))

    def _settle(self, times: list[float]) -> None:
        """Cut the grid's design times halving ranges (each cut's band is narrow), skipping proven bands.

        Between two cut design times with no cut solved between them, when
        :meth:`_Cache.band_never_in_time` proves that no cut of the band
        closes in time, or :meth:`_Cache.band_too_long` that every one needs
        more stations than the cap (the fleet's vehicles or one fewer than
        the best so far, which only falls), the design times inside are
        marked with that band and never cut (:meth:`evaluate` skips them);
        otherwise the middle one is cut and both halves follow.
        """
        cache = self.cache
        if not times:
            return
        cap = self._target(fewer=True)  # only falls as the best improves
        cache.design_untraced(times[0])
        cache.design_untraced(times[-1])
        ranges = [(0, len(times) - 1)]
        while ranges:
            i, j = ranges.pop()
            if j - i < 2:
                continue
            if j - i > 2 and cache.band_never_in_time(times[i], times[j]):
                for k in range(i + 1, j):
                    cache.late_by_band[times[k]] = (times[i], times[j])
                continue
            if j - i > 4 and (need := cache.band_too_long(times[i], times[j], cap)) is not None:
                for k in range(i + 1, j):
                    cache.long_by_band[times[k]] = (times[i], times[j], need)
                continue
            mid = (i + j) // 2
            cache.design_untraced(times[mid])
            ranges += [(mid, j), (i, mid)]

    def _bracket(self) -> tuple[float, float] | None:
        """The first reachable design time evaluated, and the last one before it without a reachable cage."""
        reach = [e.design_s for e in self.evals if e.reachable]
        if not reach:
            return None
        hi = min(reach)
        before = [e.design_s for e in self.evals if e.design_s < hi]
        return (max(before) if before else hi, hi)

    def _beyond(self, t: float, count: int) -> str | None:
        """Why no cage designed at ``t`` or later can have at most ``count`` stations, else None.

        Every such cage separates ``C(t)`` and the entity-first region from
        the map frame, so its wet surface line is at least the shortest line
        that does (a min cut over a 1 m deep sea; it only grows with t), and
        one station spans at most ``pi r`` of it (:func:`station_area_bound_m2`).

        That shortest line is a min cut over the whole water body (the map
        frame is its sink), the costliest cut of a plan on a large raster, so
        it is solved only when it could stop the search: the design cage at
        ``t`` holds ``C(t)`` and the entity-first region and none of the
        frame, so its own wet length bounds the shortest line from above, and
        when that already fits ``count`` stations the shortest one does too.
        """
        per_m = math.pi * self.scn.config.sensor.range_m
        # the cut's lines are measured within ~2 % of its graph value (geocage.cage.cut): keep 3 %
        design = self.cache.design_untraced(t)
        if isinstance(design, Cut) and _LINE_SLACK * self.cache.wet_length_m(design) / per_m <= count:
            return None
        free = self.cache.shortest_line_cut(t)
        if isinstance(free, str):
            return f"stopped at {t:.0f} s: {free}"
        wet_m = _LINE_SLACK * float(free.cut_value_m2)
        if wet_m / per_m <= count:
            return None
        return (
            f"stopped at {t:.0f} s: every cage from then on has at least {wet_m:,.0f} m of wall at the "
            f"surface (the shortest line around the contaminated set alone, which only grows), more than "
            f"{count} stations can span at {per_m:,.0f} m each"
        )

    def _later(self, t_first: float) -> tuple[str, float]:
        """Scan on past the first reachable cage until no later cage can have fewer stations: why, when."""
        prev, t = t_first, t_first * SCAN_FACTOR
        for _ in range(SCAN_STEPS):
            stop = self._beyond(t, self.best.count)
            if stop is not None:
                return stop, t
            e = self.evaluate(t, beat=True)
            if e.status == "edge":
                return f"stopped at {t:.0f} s: {e.note}", t
            if e is self.best:  # a cheaper far wall: look for it earlier, between the scan points
                lo, hi = prev, t
                while hi - lo > resolution_s(self.scn, hi, self.fraction):
                    mid = 0.5 * (lo + hi)
                    if self.evaluate(mid, beat=True) is self.best:
                        hi = mid
                    else:
                        lo = mid
            prev, t = t, t * SCAN_FACTOR
        return f"stopped after {SCAN_STEPS} design times past the first reachable cage", t

    def _result(self, why: str, bracket: tuple[float, float] | None = None) -> SearchResult:
        best = self.best.phase if self.best is not None else None
        if best is None:
            late = [e.phase for e in self.evals if e.status == "late"]
            best = max(late, key=lambda p: p.margin_s) if late else None
        if best is not None and self.bound:
            best = self.cache.bounded(best, self.per_base)
        res = resolution_s(self.scn, bracket[1], self.fraction) if bracket else math.nan
        work = (self.cache.max_flows, self.cache.covers)
        return SearchResult(best, self.trace, why, bracket, res, self.evals, *work, self.grid)


def run_search(
    scn: Scenario,
    *,
    on_evaluated: Callable[[dict[str, Any]], None] | None = None,
    cache: _Cache | None = None,
    bound: bool = True,
) -> SearchResult:
    """The reachable containing cage with the fewest AUVs (see :mod:`geocage.plan.planner`).

    ``bound``: give the chosen cage its cover's lower bound (``auv_lower_bound``;
    one more cover), as the summary reports it; the candidates never get it.
    """
    cache = cache or _Cache(scn)
    found = _Search(cache, bound=bound, on_evaluated=on_evaluated).run()
    if not _near_miss(found, scn):
        return found
    tried = [found]
    for pace in DESIGN_PACES:
        again = _Search(cache.paced(pace), bound=bound, on_evaluated=on_evaluated).run()
        tried.append(again)
        if again.best is not None and again.best.reachable:
            logger.info("cages designed as for a fleet %.2f times slower: one closes in time", pace)
            why = f"{again.why} (cages designed for a fleet {pace:g} times slower; at its own: {found.why})"
            return _all_tried(again, tried, cache, why)
    paces = ", ".join(f"{p:g}" for p in DESIGN_PACES)
    return _all_tried(found, tried, cache, f"{found.why} (also designed for a fleet {paces} times slower)")


def _all_tried(chosen: SearchResult, tried: list[SearchResult], cache: _Cache, why: str) -> SearchResult:
    """``chosen`` with the trace, evaluations and work of every search tried (each paced cache counts
    on from the first one's counts when it was made)."""
    extra = tried[1:]
    return replace(
        chosen,
        trace=[entry for r in tried for entry in r.trace],
        why=why,
        evals=[e for r in tried for e in r.evals],
        max_flows=cache.max_flows + sum(r.max_flows - cache.max_flows for r in extra),
        covers=cache.covers + sum(r.covers - cache.covers for r in extra),
    )


def _near_miss(found: SearchResult, scn: Scenario) -> bool:
    """No reachable cage, and the closest one would close with a fleet at most NEAR_MISS times as fast."""
    best = found.best
    if best is None or best.reachable or not math.isfinite(best.margin_s):
        return False
    travel_s = best.close_s - scn.deploy_s  # what a faster fleet shortens
    spare_s = travel_s + best.margin_s - scn.config.cage.margin_s  # the most the travel may take
    return travel_s > 0 and spare_s > travel_s / NEAR_MISS


SearchCache = _Cache  # the public name: callers that run many searches share fields through it
