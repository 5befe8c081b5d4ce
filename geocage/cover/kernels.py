"""Numeric kernels of :mod:`geocage.cover.wall` (private).

The wall over a cage line is handled in unrolled coordinates: a part of the
line (one LineString) is parametrised by arc length ``s`` and a wall point is
``(s, z)`` with ``0 <= z <= D(s)``. Its 3-D position is ``(P(s), z)``.

A station ``i`` at ``(s_i, z_i)`` covers a wall point when its *reach*
``u_i(s)`` and the depth difference satisfy ``u_i(s)**2 + (z - z_i)**2 <= r**2``.
The reach is the horizontal distance ``|P(s) - P(s_i)|`` for the ``"3d"``
metric (a ball: exact) or the arc-length distance ``|s - s_i|`` (periodic on a
ring) for the ``"wall"`` metric (the disc rolled onto the developable wall).
Both reaches are convex in ``s`` on a straight piece of line, which is what the
coverage certificate in :func:`certify` rests on.
"""

from __future__ import annotations

import contextvars
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

Metric = str  # "3d" | "wall"


@dataclass(frozen=True, slots=True, eq=False)
class Pts:
    """Points on the wall surface: part index, arc length, horizontal position, depth."""

    part: np.ndarray
    s: np.ndarray
    xy: np.ndarray
    z: np.ndarray

    def __len__(self) -> int:
        return int(self.s.size)

    def take(self, idx: np.ndarray) -> Pts:
        """The points at ``idx``."""
        return Pts(self.part[idx], self.s[idx], self.xy[idx], self.z[idx])

    @staticmethod
    def concat(items: list[Pts]) -> Pts:
        """All points of ``items`` in order."""
        return Pts(
            np.concatenate([p.part for p in items]).astype(int),
            np.concatenate([p.s for p in items]),
            np.concatenate([p.xy.reshape(-1, 2) for p in items]),
            np.concatenate([p.z for p in items]),
        )


@dataclass(frozen=True, slots=True, eq=False)
class Cells:
    """Pieces ``[s_a, s_b]`` of a part, each on one straight segment and monotone in depth.

    ``d_a`` and ``d_b`` are the seabed depths at the ends; being monotone, the
    piece is nowhere deeper than ``dbar = max(d_a, d_b)``.
    """

    part: np.ndarray
    s_a: np.ndarray
    s_b: np.ndarray
    xy_a: np.ndarray
    xy_b: np.ndarray
    d_a: np.ndarray
    d_b: np.ndarray

    @property
    def dbar(self) -> np.ndarray:
        """Largest seabed depth over each piece."""
        return np.maximum(self.d_a, self.d_b)

    def take(self, idx: np.ndarray) -> Cells:
        """The cells at ``idx``."""
        return Cells(*(getattr(self, f)[idx] for f in _CELL_FIELDS))


_CELL_FIELDS = ("part", "s_a", "s_b", "xy_a", "xy_b", "d_a", "d_b")


@dataclass(frozen=True, slots=True, eq=False)
class Geom:
    """The metric and the parts' lengths and closure (rings wrap in arc length)."""

    metric: Metric
    length: np.ndarray
    closed: np.ndarray

    def offsets(self, gap: float) -> np.ndarray:
        """Arc-length offsets that lay the parts end to end, ``gap`` apart."""
        return np.concatenate([[0.0], np.cumsum(self.length + gap)])[:-1]


# ---------------------------------------------------------------- line nodes


def ranges(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, rank) for ``counts[i]`` items per owner ``i``."""
    owner = np.repeat(np.arange(counts.size), counts)
    start = np.cumsum(counts) - counts
    return owner, np.arange(owner.size) - start[owner]


def line_nodes(vertices: np.ndarray, frac: np.ndarray, step_m: float) -> np.ndarray:
    """Arc lengths of the nodes of a polyline.

    Nodes are the vertices, every crossing of a line through cell centres (so
    the bilinear seabed is one quadratic between nodes) and uniform steps of
    at most ``step_m``. ``frac`` holds the vertices' fractional (col, row).
    """
    seg_len = np.hypot(*np.diff(vertices, axis=0).T)
    s_v = np.concatenate([[0.0], np.cumsum(seg_len)])
    parts = [s_v]
    n_sub = np.maximum(np.ceil(seg_len / step_m).astype(int), 1)
    owner, rank = ranges(n_sub - 1)
    parts.append(s_v[owner] + (rank + 1) / n_sub[owner] * seg_len[owner])
    for axis in (0, 1):
        f0, f1 = frac[:-1, axis] - 0.5, frac[1:, axis] - 0.5
        lo, hi = np.ceil(np.minimum(f0, f1)), np.floor(np.maximum(f0, f1))
        counts = np.where(f1 != f0, np.maximum(hi - lo + 1, 0), 0).astype(int)
        owner, rank = ranges(counts)
        k = lo[owner] + rank
        t = (k - f0[owner]) / (f1[owner] - f0[owner])
        parts.append(s_v[owner] + np.clip(t, 0.0, 1.0) * seg_len[owner])
    s = np.unique(np.concatenate(parts))
    keep = np.concatenate([[True], np.diff(s) > 1e-9 * max(1.0, s[-1])])
    s = s[keep]
    s[-1] = s_v[-1]
    return s


def parabola(d_a: np.ndarray, d_m: np.ndarray, d_b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The quadratic through (0, d_a), (1/2, d_m), (1, d_b), evaluated at ``t``."""
    return d_a + (4 * d_m - 3 * d_a - d_b) * t + (2 * d_a + 2 * d_b - 4 * d_m) * t * t


def parabola_peaks(d_a: np.ndarray, d_m: np.ndarray, d_b: np.ndarray) -> np.ndarray:
    """Parameter ``t`` in (0, 1) of an interior maximum of each quadratic, else NaN."""
    a2 = 2 * d_a + 2 * d_b - 4 * d_m
    b1 = 4 * d_m - 3 * d_a - d_b
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -b1 / (2 * a2)
    ok = (a2 < 0) & (t > 1e-6) & (t < 1 - 1e-6)
    return np.where(ok, t, np.nan)


# ---------------------------------------------------------------- neighbours


def _embed(geom: Geom, pts: Pts, *, use_z: bool, images: float, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """KD-tree coordinates of points and the index each row stands for.

    For the wall metric the parts are laid end to end along one axis and a
    ring's points within ``images`` of its seam also appear shifted by its length.
    """
    if geom.metric == "3d":
        coords = np.column_stack([pts.xy, pts.z]) if use_z else pts.xy
        return coords, np.arange(len(pts))
    u = pts.s + geom.offsets(gap)[pts.part]
    rows, idx = [u], [np.arange(len(pts))]
    if images > 0:
        length = geom.length[pts.part]
        ring = geom.closed[pts.part]
        for sign, near in ((1.0, pts.s < images), (-1.0, pts.s > length - images)):
            sel = np.flatnonzero(ring & near)
            rows.append(u[sel] + sign * length[sel])
            idx.append(sel)
    u_all, i_all = np.concatenate(rows), np.concatenate(idx)
    if use_z:
        return np.column_stack([u_all, pts.z[i_all]]), i_all
    return u_all[:, None], i_all


def pairs_within(geom: Geom, a: Pts, b: Pts, radius: float, *, use_z: bool = True) -> tuple:
    """Index pairs (i into a, j into b) whose distance is at most ``radius``.

    With ``use_z`` False only the horizontal reach counts.
    """
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    gap = 4.0 * radius + 1.0  # parts laid end to end this far apart never pair
    ca, ia = _embed(geom, a, use_z=use_z, images=radius, gap=gap)
    cb, _ = _embed(geom, b, use_z=use_z, images=0.0, gap=gap)
    found = cKDTree(ca).sparse_distance_matrix(cKDTree(cb), radius, output_type="ndarray")
    key = np.unique(ia[found["i"]].astype(np.int64) * len(b) + found["j"])
    return key // len(b), key % len(b)


def pdist(geom: Geom, part: np.ndarray, s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """Arc-length distance along a part, periodic on rings."""
    d = np.abs(s1 - s2)
    length = geom.length[part]
    return np.where(geom.closed[part], np.minimum(d, length - d), d)


def reach_max(geom: Geom, cells: Cells, st: Pts) -> np.ndarray:
    """Largest reach from each station to its paired cell (convexity: an end, or a ring's antipode)."""
    if geom.metric == "3d":
        da = np.hypot(*(cells.xy_a - st.xy).T)
        db = np.hypot(*(cells.xy_b - st.xy).T)
        return np.maximum(da, db)
    u = np.maximum(pdist(geom, cells.part, cells.s_a, st.s), pdist(geom, cells.part, cells.s_b, st.s))
    length = geom.length[cells.part]
    anti = np.mod(st.s + 0.5 * length, length)
    inside = geom.closed[cells.part] & (anti >= cells.s_a) & (anti <= cells.s_b)
    return np.where(inside, 0.5 * length, u)


def reach_min(geom: Geom, cells: Cells, pts: Pts) -> np.ndarray:
    """Smallest reach from each point to its paired cell."""
    if geom.metric == "3d":
        ab = cells.xy_b - cells.xy_a
        ap = pts.xy - cells.xy_a
        t = np.clip(np.sum(ab * ap, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0, 1)
        return np.hypot(*(ap - t[:, None] * ab).T)
    inside = (pts.s >= cells.s_a) & (pts.s <= cells.s_b)
    d = np.minimum(pdist(geom, cells.part, cells.s_a, pts.s), pdist(geom, cells.part, cells.s_b, pts.s))
    return np.where(inside, 0.0, d)


def cell_mid(cells: Cells) -> Pts:
    """Mid points of the cells (depth 0)."""
    return Pts(
        cells.part, 0.5 * (cells.s_a + cells.s_b), 0.5 * (cells.xy_a + cells.xy_b), np.zeros(cells.s_a.size)
    )


def cell_pairs(geom: Geom, cells: Cells, pts: Pts, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(cell, point) pairs whose horizontal reach may be within ``radius``."""
    half = 0.5 * float(np.max(cells.s_b - cells.s_a, initial=0.0))
    return pairs_within(geom, cell_mid(cells), pts, radius + half + 1e-9, use_z=False)


# ---------------------------------------------------------------- certificate


def _first_gaps(cell: np.ndarray, lo: np.ndarray, hi: np.ndarray, dbar: np.ndarray) -> np.ndarray:
    """Depth of the first hole in the union of [lo, hi] over [0, dbar] per cell, NaN if none.

    Pairs must be sorted by (cell, lo). Cells without pairs are not handled here.
    """
    n = dbar.size
    gap = np.full(n, np.nan)
    if cell.size == 0:
        return gap
    span = float(np.max(dbar, initial=0.0)) + 3.0
    hic = np.clip(hi, -1.0, dbar[cell] + 1.0) + cell * span
    reach = np.maximum.accumulate(hic) - cell * span
    first = np.r_[True, cell[1:] != cell[:-1]]
    prev = np.where(first, 0.0, np.r_[0.0, reach[:-1]])
    prev = np.maximum(prev, 0.0)
    hole = (lo > prev) & (prev < dbar[cell])
    sel = np.flatnonzero(hole)
    cells_h, at = np.unique(cell[sel], return_index=True)
    i = sel[at]
    gap[cells_h] = 0.5 * (prev[i] + np.minimum(lo[i], dbar[cells_h]))
    last = np.r_[first[1:], True]
    short = last & (reach < dbar[cell]) & np.isnan(gap[cell])
    c = cell[short]
    gap[c] = 0.5 * (np.maximum(reach[short], 0.0) + dbar[c])
    return gap


@dataclass(frozen=True, slots=True, eq=False)
class Cones:
    """Cone sensors held with a drift: what :func:`certify` checks for ``shape="cone"``.

    Station ``i``'s vehicle (the apex) is at ``apex_xy[i]`` and the station's
    depth, looking horizontally along the unit vector ``axis[i]``; the cone
    has height ``height`` and base radius ``slope * height``. A wall point p
    counts as covered only if the ball of radius ``drift`` around it lies in
    the cone, so a vehicle that drifts up to ``drift`` from where it holds
    still senses p. With t the axial coordinate of p and q its distance from
    the axis, that is ``t <= height - drift`` and ``q <= slope * t - offset``,
    ``offset = drift * sqrt(1 + slope**2)`` (distance to the slanted side).
    """

    apex_xy: np.ndarray
    axis: np.ndarray
    height: float
    slope: float
    drift: float

    @property
    def offset(self) -> float:
        """How far inside the slanted side a covered point must be."""
        return self.drift * math.sqrt(1.0 + self.slope**2)

    @property
    def reach(self) -> float:
        """Largest horizontal distance from a station to a point its cone may cover."""
        return math.hypot(self.height, self.slope * self.height)


def _cone_half(cones: Cones, sub: Cells, js: np.ndarray) -> np.ndarray:
    """Half of the depth chord each cone covers over its whole paired cell (NaN: none).

    Over a straight cell t(s) is linear and the horizontal distance w(s) from
    the axis is |linear|, so t is smallest and w largest at a cell end: the
    chord ``|z - z_i| <= sqrt((slope t_min - offset)**2 - w_max**2)`` holds
    over the whole cell if also ``t_max <= height - drift``.
    """
    apex, axis = cones.apex_xy[js], cones.axis[js]
    t, w = [], []
    for end in (sub.xy_a, sub.xy_b):
        d = end - apex
        t.append(np.sum(d * axis, axis=1))
        w.append(np.abs(d[:, 0] * axis[:, 1] - d[:, 1] * axis[:, 0]))
    big_r = cones.slope * np.minimum(*t) - cones.offset
    w_max = np.maximum(*w)
    ok = (np.maximum(*t) <= cones.height - cones.drift) & (big_r > w_max)
    return np.where(ok, np.sqrt(np.maximum(big_r * big_r - w_max * w_max, 0.0)), np.nan)


def hole_depths(
    geom: Geom,
    cells: Cells,
    st: Pts,
    radius: float,
    *,
    mid_depth: np.ndarray | None = None,
    cones: Cones | None = None,
) -> np.ndarray:
    """Depth of a point not shown covered over each cell, NaN where the cell is covered.

    A cell counts as covered only if the chords every station is sure to cover
    over the whole cell (at its largest reach) cover ``[0, dbar]``. Given
    ``mid_depth``, the exact chords at each cell's mid point must cover
    ``[0, mid_depth]`` instead: a hole found so is a real hole.
    With ``cones`` the chords are those of :class:`Cones` instead.
    """
    n = cells.s_a.size
    gap = np.where(cells.dbar > 0, 0.5 * cells.dbar, np.nan)
    ic, js = cell_pairs(geom, cells, st, radius if cones is None else cones.reach)
    sub, sts = cells.take(ic), st.take(js)
    if mid_depth is not None:
        mid = cell_mid(sub)
        d = mid_depth[ic]
        sub = Cells(sub.part, mid.s, mid.s, mid.xy, mid.xy, d, d)
        cells = Cells(cells.part, cells.s_a, cells.s_b, cells.xy_a, cells.xy_b, mid_depth, mid_depth)
        gap = np.where(cells.dbar > 0, 0.5 * cells.dbar, np.nan)
    if cones is None:
        u = reach_max(geom, sub, sts)
        half = np.where(u <= radius, np.sqrt(np.maximum(radius * radius - u * u, 0.0)), np.nan)
    else:
        half = _cone_half(cones, sub, js)
    ok = ~np.isnan(half)
    ic, half, zc = ic[ok], half[ok], sts.z[ok]
    lo, hi = zc - half, zc + half
    order = np.lexsort((lo, ic))
    has = np.zeros(n, bool)
    has[ic] = True
    gaps = _first_gaps(ic[order], lo[order], hi[order], cells.dbar)
    return np.where(has, gaps, gap)


def split_cells(cells: Cells, depth_at: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Cells:
    """Halve every cell (a half of a monotone piece is monotone)."""
    s_m = 0.5 * (cells.s_a + cells.s_b)
    xy_m = 0.5 * (cells.xy_a + cells.xy_b)
    d_m = np.maximum(np.nan_to_num(depth_at(xy_m[:, 0], xy_m[:, 1]), nan=0.0), 0.0)
    d_m = np.clip(d_m, np.minimum(cells.d_a, cells.d_b), cells.dbar)
    left = (cells.part, cells.s_a, s_m, cells.xy_a, xy_m, cells.d_a, d_m)
    right = (cells.part, s_m, cells.s_b, xy_m, cells.xy_b, d_m, cells.d_b)
    return Cells(*(np.concatenate([a, b]) for a, b in zip(left, right, strict=True)))


def certify(
    geom: Geom,
    cells: Cells,
    st: Pts,
    radius: float,
    depth_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    levels: int = 14,
    cones: Cones | None = None,
) -> Pts:
    """Points of the wall not proven covered by the stations (none: the wall is covered).

    Every wet cell must pass the whole-cell chord test of :func:`hole_depths`.
    A cell that fails it is tested exactly at its mid point (a hole there is a
    real uncovered point and is returned); otherwise it is halved, up to
    ``levels`` times, after which its mid point is returned as not proven.
    """
    found: list[Pts] = []
    active = cells.take(np.flatnonzero(cells.dbar > 0))
    for level in range(levels + 1):
        if active.s_a.size == 0:
            break
        gap = hole_depths(geom, active, st, radius, cones=cones)
        bad = np.flatnonzero(~np.isnan(gap))
        if bad.size == 0:
            break
        act = active.take(bad)
        mid = cell_mid(act)
        d_mid = np.maximum(np.nan_to_num(depth_at(mid.xy[:, 0], mid.xy[:, 1]), nan=0.0), 0.0)
        d_mid = np.clip(d_mid, np.minimum(act.d_a, act.d_b), act.dbar)
        real = hole_depths(geom, act, st, radius, mid_depth=d_mid, cones=cones)
        is_real = ~np.isnan(real)
        if level == levels:
            is_real = np.ones(bad.size, bool)
            real = np.where(np.isnan(real), gap[bad], real)
        sel = np.flatnonzero(is_real)
        found.append(Pts(mid.part[sel], mid.s[sel], mid.xy[sel], real[sel]))
        active = split_cells(act.take(np.flatnonzero(~is_real)), depth_at)
    if not found:
        return Pts(np.zeros(0, int), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    return Pts.concat(found)


# ---------------------------------------------------------------- one part's line


@dataclass(frozen=True, slots=True, eq=False)
class PartLine:
    """One part of the cage line: nodes, seabed depth at nodes and cell mid points.

    ``vlim`` is the seabed under a cone's vehicle at each node (infinite for a
    sphere); a station may sit no deeper than the seabed, nor than ``vlim`` at
    the nodes either side (the vehicle is checked exactly at the end). On a
    ring, arc lengths beyond the length wrap.
    """

    index: int
    s: np.ndarray
    xy: np.ndarray
    d: np.ndarray
    d_mid: np.ndarray
    vlim: np.ndarray
    closed: bool

    @property
    def length(self) -> float:
        """Arc length of the part."""
        return float(self.s[-1])

    def _cell(self, s_q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s_q = np.mod(s_q, self.length) if self.closed else np.clip(s_q, 0.0, self.length)
        k = np.clip(np.searchsorted(self.s, s_q, side="right") - 1, 0, self.s.size - 2)
        t = np.clip((s_q - self.s[k]) / (self.s[k + 1] - self.s[k]), 0.0, 1.0)
        return s_q, k, t

    def at(self, s_q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy, seabed depth, station depth limit) at arc lengths ``s_q``."""
        _, k, t = self._cell(np.asarray(s_q, float))
        xy = self.xy[k] + t[:, None] * (self.xy[k + 1] - self.xy[k])
        d = np.maximum(parabola(self.d[k], self.d_mid[k], self.d[k + 1], t), 0.0)
        return xy, d, np.minimum(d, np.minimum(self.vlim[k], self.vlim[k + 1]))

    def pts(self, s_q: np.ndarray, z: np.ndarray) -> Pts:
        """Wall points at arc lengths ``s_q`` (wrapped) and depths ``z``."""
        s_w, _, _ = self._cell(np.asarray(s_q, float))
        xy, _, _ = self.at(s_w)
        return Pts(np.full(s_w.size, self.index), s_w, xy, np.asarray(z, float))

    def cells(self) -> Cells:
        """The part's cells between consecutive nodes."""
        n = self.s.size - 1
        return Cells(
            np.full(n, self.index),
            self.s[:-1],
            self.s[1:],
            self.xy[:-1],
            self.xy[1:],
            self.d[:-1],
            self.d[1:],
        )


MIN_WATER_M: contextvars.ContextVar[float] = contextvars.ContextVar("geocage_cover_min_water_m", default=0.0)


def clearance(depth_m: np.ndarray | float, radius: float) -> np.ndarray:
    """Margin kept between a station and the surface or the seabed.

    At least :data:`MIN_WATER_M` (the water a holding vehicle needs above and
    below it; :func:`geocage.cover.wall.cover_wall` sets it for its call), so
    no station holds in water shallower than twice that; plus
    :data:`ROUNDING_M`, so that the missions' rounded positions keep it too.
    """
    eps = np.minimum(np.minimum(0.5, 0.25 * np.asarray(depth_m, float)), 0.05 * radius)
    water = MIN_WATER_M.get()
    return np.maximum(eps, water + ROUNDING_M if water > 0 else 0.0)


#: What the written missions' rounding may take off a kept clearance: depths to the centimetre,
#: lon/lat to 1e-6 degrees (about 0.1 m, on a seabed sloping by up to 1 in 10).
ROUNDING_M = 0.02


# ---------------------------------------------------------------- set cover


def cover_matrix(geom: Geom, samples: Pts, cands: Pts, radius: float | np.ndarray) -> sparse.csr_matrix:
    """Boolean (sample x candidate) matrix: candidate within ``radius`` (per candidate) of sample."""
    rad = np.broadcast_to(np.asarray(radius, float), (len(cands),))
    if len(cands) == 0 or len(samples) == 0:
        return sparse.csr_matrix((len(samples), len(cands)), dtype=bool)
    i, j = pairs_within(geom, samples, cands, float(rad.max()))
    if geom.metric == "3d":
        dist = np.hypot(np.hypot(*(samples.xy[i] - cands.xy[j]).T), samples.z[i] - cands.z[j])
    else:
        dist = np.hypot(pdist(geom, samples.part[i], samples.s[i], cands.s[j]), samples.z[i] - cands.z[j])
        dist = np.where(samples.part[i] == cands.part[j], dist, np.inf)
    keep = dist <= rad[j]
    data = np.ones(int(keep.sum()), bool)
    return sparse.csr_matrix((data, (i[keep], j[keep])), shape=(len(samples), len(cands)))
