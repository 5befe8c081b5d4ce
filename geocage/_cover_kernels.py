"""Numeric kernels of :mod:`geocage.cover` (private).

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

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, linprog, milp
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


def _ranges(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    owner, rank = _ranges(n_sub - 1)
    parts.append(s_v[owner] + (rank + 1) / n_sub[owner] * seg_len[owner])
    for axis in (0, 1):
        f0, f1 = frac[:-1, axis] - 0.5, frac[1:, axis] - 0.5
        lo, hi = np.ceil(np.minimum(f0, f1)), np.floor(np.maximum(f0, f1))
        counts = np.where(f1 != f0, np.maximum(hi - lo + 1, 0), 0).astype(int)
        owner, rank = _ranges(counts)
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


def _pdist(geom: Geom, part: np.ndarray, s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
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
    u = np.maximum(_pdist(geom, cells.part, cells.s_a, st.s), _pdist(geom, cells.part, cells.s_b, st.s))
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
    d = np.minimum(_pdist(geom, cells.part, cells.s_a, pts.s), _pdist(geom, cells.part, cells.s_b, pts.s))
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


def clearance(depth_m: np.ndarray | float, radius: float) -> np.ndarray:
    """Margin kept between a station and the surface or the seabed."""
    return np.minimum(np.minimum(0.5, 0.25 * np.asarray(depth_m, float)), 0.05 * radius)


def column_depths(m: float, half: float, dlim: float, k: int, radius: float) -> np.ndarray:
    """Depths of ``k`` stations at one arc length whose chords of half ``half`` cover [0, m].

    The caller has checked ``2 k half >= m`` and ``dlim - eps >= m - half``.
    """
    if k <= 0:
        return np.zeros(0)
    eps = float(clearance(dlim, radius))
    if k == 1:
        lo, hi = max(eps, m - half), min(half, dlim - eps)
        return np.array([min(max(0.5 * m, lo), hi)])
    top = max(eps, m / (2 * k))
    bottom = min(dlim - eps, m - m / (2 * k))
    return np.linspace(top, max(bottom, top), k)


# ---------------------------------------------------------------- column DP


@dataclass(frozen=True, slots=True)
class Column:
    """Stations at one arc length ``s_c`` whose chords cover the wall over [a, b]."""

    a: float
    b: float
    s_c: float
    depths: np.ndarray


def _column_geom(line: PartLine, metric: Metric, a: float, bs: np.ndarray, radius: float) -> tuple:
    """For columns over [a, b] centred at (a+b)/2, per ``b``: centre, max depth, chord half, depth limit, ok.

    ``ok`` says the column fits in the water and can reach the surface and the
    seabed; whether k stations suffice is ``2 k half >= m``.
    """
    b_max = float(bs.max())
    s_all = line_s_unwrapped(line, a, b_max)
    s_n = s_all[(s_all > a) & (s_all <= b_max)]
    s_c = 0.5 * (a + bs)
    q_xy, q_d, q_lim = line.at(np.concatenate([[a], s_n, bs, s_c]))
    nq, nb = 1 + s_n.size, bs.size
    c_xy, c_lim = q_xy[nq + nb :], q_lim[nq + nb :]
    mask = np.concatenate([np.ones((nb, 1), bool), s_n[None, :] <= bs[:, None]], axis=1)
    m = np.maximum(np.where(mask, q_d[None, :nq], 0.0).max(axis=1), q_d[nq : nq + nb])
    if metric == "3d":
        dist = np.hypot(q_xy[None, :nq, 0] - c_xy[:, None, 0], q_xy[None, :nq, 1] - c_xy[:, None, 1])
        end_d = np.hypot(*(q_xy[nq : nq + nb] - c_xy).T)
        u = np.maximum(np.where(mask, dist, 0.0).max(axis=1), end_d)
    else:
        u = 0.5 * (bs - a)
    half = np.sqrt(np.maximum(radius * radius - u * u, 0.0))
    eps = clearance(c_lim, radius)
    ok = (u < radius) & (c_lim - eps >= m - half) & (half >= eps) & (c_lim > 0)
    return s_c, m, half, c_lim, ok


def line_s_unwrapped(line: PartLine, a: float, b: float) -> np.ndarray:
    """Node arc lengths in [a, b], unwrapped past the end of a ring."""
    if not line.closed:
        return line.s
    length = line.length
    q0, q1 = math.floor(a / length), math.floor(b / length)
    return np.concatenate([line.s[:-1] + q * length for q in range(q0, q1 + 1)] + [[(q1 + 1) * length]])


def column_reaches(
    line: PartLine, metric: Metric, a: float, k_max: int, radius: float, wmax: float, end: float
) -> list[Column | None]:
    """For k = 1..k_max, the widest column of k stations that starts at ``a`` (None if none fits).

    The end ``b`` is first found among the nodes, then refined between the
    last feasible node and the next by two rounds of 12 trial points.
    """
    lim = min(a + wmax, end)
    s_n = line_s_unwrapped(line, a, lim)
    bs = s_n[(s_n > a) & (s_n <= lim)]
    if bs.size == 0 or bs[-1] < lim - 1e-12:
        bs = np.append(bs, lim)
    ks = np.arange(1, k_max + 1)
    _, m, half, _, base = _column_geom(line, metric, a, bs, radius)
    ok = base[None, :] & (2 * ks[:, None] * half[None, :] >= m[None, :])
    has = ok.any(axis=1)
    j = np.where(has, ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1), 0)
    lo = bs[j]
    hi = np.where(j + 1 < bs.size, bs[np.minimum(j + 1, bs.size - 1)], bs[j])
    live = np.flatnonzero(has)
    for _ in range(2):
        if live.size == 0:
            break
        frac = np.linspace(0.0, 1.0, 14)[1:-1]
        trial = lo[live, None] + frac[None, :] * (hi - lo)[live, None]
        _, m_t, h_t, _, b_t = _column_geom(line, metric, a, trial.ravel(), radius)
        ok_t = (b_t & (2 * np.repeat(ks[live], frac.size) * h_t >= m_t)).reshape(trial.shape)
        any_t = ok_t.any(axis=1)
        jt = np.where(any_t, frac.size - 1 - np.argmax(ok_t[:, ::-1], axis=1), -1)
        new_lo = np.where(any_t, trial[np.arange(live.size), np.maximum(jt, 0)], lo[live])
        nxt = np.where(
            jt + 1 < frac.size, trial[np.arange(live.size), np.minimum(jt + 1, frac.size - 1)], hi[live]
        )
        hi[live] = np.where(any_t, nxt, trial[:, 0])
        lo[live] = new_lo
    out: list[Column | None] = [None] * k_max
    if live.size:
        s_c, m, half, c_lim, _ = _column_geom(line, metric, a, lo[live], radius)
        for i, kk in enumerate(live):
            z = column_depths(float(m[i]), float(half[i]), float(c_lim[i]), int(ks[kk]), radius)
            out[kk] = Column(a, float(lo[kk]), float(s_c[i]), z)
    return out


def skip_dry(line: PartLine, a: float, end: float) -> float:
    """The first arc length at or after ``a`` where the wall has height (``end`` if none)."""
    wet = (line.d[:-1] > 0) | (line.d_mid > 0) | (line.d[1:] > 0)
    s_mod, k, _ = line._cell(np.array([a]))
    k = int(k[0])
    if wet[k]:
        return a
    after = np.flatnonzero(wet[k:])
    if after.size:
        return min(a + line.s[k + after[0]] - float(s_mod[0]), end)
    before = np.flatnonzero(wet[:k]) if line.closed else np.zeros(0, int)
    if before.size:
        return min(a + line.length - float(s_mod[0]) + line.s[before[0]], end)
    return end


def dp_columns(
    line: PartLine, metric: Metric, radius: float, *, starts: int = 3
) -> tuple[list[Column], float]:
    """Fewest stations in columns covering one part: a DP over the station count.

    ``reach[n]`` is the furthest arc length up to which ``n`` stations in
    columns cover the wall from the start; a column of ``k`` stations
    extends ``reach[n - k]`` as far as it can. Extending a later start never
    reaches less far, so keeping only the furthest reach per count is exact
    for this column model. On a ring several starts are tried. Returns the
    columns and, if none fits, the arc length where the DP got stuck.
    """
    wmax = 3.0 * radius
    k_max = math.ceil(float(np.max(line.d, initial=0.0)) / radius) + 2
    s0s = np.linspace(0.0, min(2 * radius, line.length), starts, endpoint=False) if line.closed else [0.0]
    best: list[Column] | None = None
    stuck = math.nan
    for s0 in s0s:
        end = s0 + line.length if line.closed else line.length
        reach, back = [skip_dry(line, s0, end)], [None]
        grown: dict[int, list[Column | None]] = {}
        while reach[-1] < end - 1e-9:
            n = len(reach)
            pick: tuple = ("alias", n - 1)
            far = reach[-1]
            for k in range(1, min(k_max, n) + 1):
                if n - k not in grown:
                    grown[n - k] = column_reaches(line, metric, reach[n - k], k_max, radius, wmax, end)
                col = grown[n - k][k - 1]
                if col is not None and col.b > far + 1e-12:
                    far, pick = col.b, (n - k, col)
            reach.append(skip_dry(line, far, end) if far < end else end)
            back.append(pick)
            if n > k_max + 1 and reach[-1] <= reach[-k_max - 2]:
                stuck = reach[-1]
                break
        else:
            cols, n = [], len(reach) - 1
            while n > 0:
                ref, col = back[n]
                if ref == "alias":
                    n = col
                    continue
                cols.append(col)
                n = ref
            if best is None or _count(cols) < _count(best):
                best = cols
    return (best or []), (stuck if best is None else math.nan)


def _count(cols: list[Column]) -> int:
    return sum(c.depths.size for c in cols)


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
        dist = np.hypot(_pdist(geom, samples.part[i], samples.s[i], cands.s[j]), samples.z[i] - cands.z[j])
        dist = np.where(samples.part[i] == cands.part[j], dist, np.inf)
    keep = dist <= rad[j]
    data = np.ones(int(keep.sum()), bool)
    return sparse.csr_matrix((data, (i[keep], j[keep])), shape=(len(samples), len(cands)))


def solve_milp(
    a: sparse.csr_matrix, *, time_limit_s: float, node_limit: int | None = None
) -> tuple[np.ndarray, bool] | None:
    """Minimum set cover of the rows by columns with HiGHS; (chosen columns, proven optimal).

    ``node_limit`` bounds the branch and bound by work, not by the clock, so
    the answer does not depend on how busy the machine is (the time limit is
    then only a safety net).
    """
    n = a.shape[1]
    if a.shape[0] == 0:
        return np.zeros(0, int), True
    res = milp(
        c=np.ones(n),
        constraints=LinearConstraint(a.astype(float), lb=1.0, ub=np.inf),
        integrality=np.ones(n),
        bounds=Bounds(0, 1),
        options={
            "time_limit": max(time_limit_s, 0.05),
            "presolve": True,
            **({} if node_limit is None else {"node_limit": int(node_limit)}),
        },
    )
    if res.x is None:
        return None
    chosen = np.flatnonzero(res.x > 0.5)
    return chosen, bool(res.status == 0)


def solve_greedy(a: sparse.csr_matrix) -> np.ndarray:
    """Greedy set cover: repeatedly take the column that covers most uncovered rows."""
    a_csc = a.tocsc().astype(np.int32)
    a_csr = a.tocsr().astype(np.int32)
    need = np.ones(a.shape[0], bool)
    gain = np.asarray(a_csc.sum(axis=0)).ravel()
    chosen = []
    while need.any():
        j = int(np.argmax(gain))
        if gain[j] <= 0:
            break
        chosen.append(j)
        rows = a_csc.indices[a_csc.indptr[j] : a_csc.indptr[j + 1]]
        rows = rows[need[rows]]
        need[rows] = False
        gain -= np.bincount(a_csr[rows].indices, minlength=a.shape[1]).astype(gain.dtype)
    return np.asarray(chosen, int)


def lp_cover(a: sparse.csr_matrix) -> tuple[float, np.ndarray]:
    """Value and dual weights (one per row) of the covering LP min 1x s.t. Ax >= 1, x >= 0."""
    if a.shape[0] == 0:
        return 0.0, np.zeros(0)
    ones_r, ones_c = np.ones(a.shape[0]), np.ones(a.shape[1])
    res = linprog(ones_c, A_ub=-a.astype(float), b_ub=-ones_r, bounds=(0, None), method="highs-ipm")
    if res.status != 0:
        return math.inf, np.zeros(a.shape[0])
    return float(res.fun), np.maximum(-np.asarray(res.ineqlin.marginals), 0.0)


# ---------------------------------------------------------------- lower bound


@dataclass(frozen=True, slots=True, eq=False)
class Pieces:
    """Vertical pieces of wall, [z_a, z_b] at one arc length: carriers of the dual weights."""

    at: Pts
    z_a: np.ndarray
    z_b: np.ndarray

    def __len__(self) -> int:
        return int(self.z_a.size)


def _columns(pts: Pts) -> tuple[Pts, np.ndarray, np.ndarray]:
    """Distinct (part, s) columns of points: the columns, the points sorted by column, the column starts."""
    key = np.round(pts.s, 9) + pts.part * 1e9
    order = np.argsort(key, kind="stable")
    first = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0])
    cols = pts.take(order[first])
    return cols, order, np.r_[first, order.size]


def _cross(
    pairs_a: np.ndarray, pairs_b: np.ndarray, start_a: np.ndarray, start_b: np.ndarray, order_a, order_b
):
    """All (item of column a, item of column b) for each column pair."""
    na = start_a[pairs_a + 1] - start_a[pairs_a]
    nb = start_b[pairs_b + 1] - start_b[pairs_b]
    owner, rank = _ranges(na * nb)
    ia = start_a[pairs_a[owner]] + rank // nb[owner]
    ib = start_b[pairs_b[owner]] + rank % nb[owner]
    return order_a[ia], order_b[ib], owner


def piece_matrix(geom: Geom, pieces: Pieces, cands: Pts, radius: float) -> sparse.csr_matrix:
    """(piece x candidate) share of each piece inside each candidate's ball (0..1)."""
    if len(pieces) == 0 or len(cands) == 0:
        return sparse.csr_matrix((len(pieces), len(cands)))
    pc, p_order, p_start = _columns(pieces.at)
    cc, c_order, c_start = _columns(cands)
    a, b = pairs_within(geom, pc, cc, radius, use_z=False)
    if geom.metric == "3d":
        rho_col = np.hypot(*(pc.xy[a] - cc.xy[b]).T)
    else:
        rho_col = _pdist(geom, pc.part[a], pc.s[a], cc.s[b])
    i, j, owner = _cross(a, b, p_start, c_start, p_order, c_order)
    rho = rho_col[owner]
    half = np.sqrt(np.maximum(radius * radius - rho * rho, 0.0))
    ov = np.minimum(pieces.z_b[i], cands.z[j] + half) - np.maximum(pieces.z_a[i], cands.z[j] - half)
    share = np.where(rho <= radius, np.maximum(ov, 0.0), 0.0) / (pieces.z_b[i] - pieces.z_a[i])
    keep = share > 1e-12
    return sparse.csr_matrix((share[keep], (i[keep], j[keep])), shape=(len(pieces), len(cands)))


def ramps_at_breaks(group: np.ndarray, pos: np.ndarray, slope: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each group's sum of ramps ``slope[k] * max(z - pos[k], 0)``, evaluated at its own breakpoints.

    Returns (order, first, seg, val): the order that sorts the breakpoints by
    (group, pos), where each group starts in it, each sorted breakpoint's
    group rank and the group's function at each sorted breakpoint (the
    ramps that start before it). A sum of trapezoids in z is such a sum.
    """
    lo = float(pos.min())
    order = np.argsort(group * (float(pos.max()) - lo + 1.0) + (pos - lo))
    group, pos, slope = group[order], pos[order], slope[order]
    first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    seg = np.repeat(np.arange(first.size), np.diff(np.r_[first, group.size]))
    s_cum = np.cumsum(slope)
    p_cum = np.cumsum(slope * pos)
    s_prev = s_cum - slope - (s_cum[first] - slope[first])[seg]
    p_prev = p_cum - slope * pos - (p_cum[first] - slope[first] * pos[first])[seg]
    return order, first, seg, pos * s_prev - p_prev


def _max_trapezoids(cell, za, zb, half, dens, zmax, n, zmin=None):
    """Per cell, max over z in [zmin, zmax] of sum dens * |[za, zb] & [z - half, z + half]|, and the z.

    ``zmin`` is 0 by default.
    """
    best, at = np.zeros(n), np.zeros(n)
    if cell.size == 0:
        return best, at
    zmin = np.zeros(n) if zmin is None else zmin
    probes = np.arange(n)
    cc = np.concatenate([cell] * 4 + [probes, probes])
    pos = np.concatenate([za - half, za + half, zb - half, zb + half, zmin, zmax])
    slope = np.concatenate([dens, -dens, -dens, dens, np.zeros(2 * n)])
    order, first, seg, val = ramps_at_breaks(cc, pos, slope)
    cc, pos = cc[order], pos[order]
    inside = (pos >= zmin[cc] - 1e-12) & (pos <= zmax[cc] + 1e-12)
    val = np.where(inside, val, -np.inf)
    peak = np.maximum.reduceat(val, first)
    hit = np.flatnonzero(val >= peak[seg] - 1e-12)
    segs, k = np.unique(seg[hit], return_index=True)
    best[cc[first]] = np.maximum(peak, 0.0)
    at[cc[first[segs]]] = pos[hit[k]]
    return best, at


def _piece_loads(geom, cells, pieces, w, radius, zmax, exact):
    """Per cell: an upper bound of the load (``exact`` False) or the load at the mid point."""
    ic, jp = cell_pairs(geom, cells, pieces.at, radius)
    sub = cells.take(ic)
    if exact:
        mid = cell_mid(sub)
        sub = Cells(sub.part, mid.s, mid.s, mid.xy, mid.xy, sub.d_a, sub.d_b)
    rho = reach_min(geom, sub, pieces.at.take(jp))
    ok = rho <= radius
    ic, jp, rho = ic[ok], jp[ok], rho[ok]
    half = np.sqrt(np.maximum(radius * radius - rho * rho, 0.0))
    dens = w[jp] / (pieces.z_b[jp] - pieces.z_a[jp])
    return _max_trapezoids(ic, pieces.z_a[jp], pieces.z_b[jp], half, dens, zmax, cells.s_a.size)


def max_load(
    geom: Geom,
    cells: Cells,
    pieces: Pieces,
    w: np.ndarray,
    radius: float,
    depth_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    tol: float = 2e-3,
    levels: int = 20,
) -> tuple[float, Pts]:
    """Upper bound on the weight one station anywhere on the wall covers, and heavy stations found.

    The weight of piece k is spread evenly over it, so a station at depth z
    whose ball meets the piece's vertical line in a chord of half ``h``
    covers ``w_k |[z_a, z_b] & [z - h, z + h]| / (z_b - z_a)``: a trapezoid in
    z. Over a cell of station positions ``h`` is at most ``sqrt(r**2 -
    rho_min**2)``, which bounds the load; the exact load at the cell's mid
    point is achieved. Branch and bound halves cells until their bound is
    within ``tol`` of the best load found (or of 1).
    """
    sel = np.flatnonzero(w > 1e-9 * float(w.max(initial=0.0)))
    pieces = Pieces(pieces.at.take(sel), pieces.z_a[sel], pieces.z_b[sel])
    w = w[sel]
    active = cells.take(np.flatnonzero(cells.dbar > 0))
    best, ub_done = 0.0, 0.0
    heavy: list[Pts] = []
    for level in range(levels + 1):
        if active.s_a.size == 0:
            break
        ub, _ = _piece_loads(geom, active, pieces, w, radius, active.dbar, exact=False)
        done = ub <= max(best, 1.0) * (1.0 + tol)
        ub_done = max(ub_done, float(ub[done].max(initial=0.0)))
        active = active.take(np.flatnonzero(~done))
        if level == levels:
            ub_done = max(ub_done, float(ub[~done].max(initial=0.0)))
            break
        if active.s_a.size == 0:
            break
        mid = cell_mid(active)
        d_mid = np.maximum(np.nan_to_num(depth_at(mid.xy[:, 0], mid.xy[:, 1]), nan=0.0), 0.0)
        val, z_at = _piece_loads(geom, active, pieces, w, radius, d_mid, exact=True)
        best = max(best, float(val.max(initial=0.0)))
        top = np.argsort(-val)[:48]
        top = top[val[top] > 1.0 + tol]
        heavy.append(Pts(mid.part[top], mid.s[top], mid.xy[top], z_at[top]))
        active = split_cells(active, depth_at)
    empty = Pts(np.zeros(0, int), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    return max(ub_done, best), Pts.concat(heavy) if heavy else empty


def coarse_cells(cells: Cells, length: float) -> Cells:
    """Merge consecutive cells on one straight segment into cells of about ``length``.

    A merged cell takes the deepest depth at both ends, which keeps every
    bound computed over it valid (it is not monotone any more, only bounded).
    """
    n = cells.s_a.size
    if n == 0:
        return cells
    d = cells.xy_b - cells.xy_a
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.r_[
        True,
        (cells.part[1:] != cells.part[:-1])
        | (np.abs(np.diff(ang)) > 1e-9)
        | (np.abs(cells.s_a[1:] - cells.s_b[:-1]) > 1e-9),
    ]
    run = np.cumsum(turn) - 1
    start_s = cells.s_a[np.flatnonzero(turn)][run]
    block = np.floor((cells.s_a - start_s) / length + 1e-9).astype(int)
    key = np.r_[True, (run[1:] != run[:-1]) | (block[1:] != block[:-1])]
    first = np.flatnonzero(key)
    last = np.r_[first[1:] - 1, n - 1]
    dmax = np.maximum.reduceat(cells.dbar, first)
    return Cells(
        cells.part[first], cells.s_a[first], cells.s_b[last], cells.xy_a[first], cells.xy_b[last], dmax, dmax
    )
