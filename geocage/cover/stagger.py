"""Staggered columns for the wall cover: two neighbouring columns share the wall between them.

The column DP (:func:`geocage.cover.columns.dp_columns`) gives every column
its own stretch of wall, which is optimal for one row but not for a deep
wall. There a hexagon-like lattice needs fewer stations: rows at depths
``y_1 < ... < y_K``, alternate columns holding the odd and the even rows,
half a spacing apart. On a flat seabed 100 m deep with r = 25 m, three such
rows 43.3 m apart cover the wall with 3 stations per 43.3 m, where columns
need 4 (a quarter fewer; on the brief's strip about a tenth).

Model. Columns stand at arc lengths ``s_1 < s_2 < ...``; a column is a
*type* (K rows, all of them or the odd or the even ones, spread evenly or
hexagonally over the local depth: :data:`_SPREADS`) placed at ``s``.
Unrolled, a station at ``(s_c, z_c)`` reaches ``h(z) = sqrt(r**2 - (z - z_c)**2)`` along the wall
at depth z. Two neighbouring columns a and b, ``L`` apart, cover the slab
between them if at every depth z down to the deepest seabed of the slab
``[0, L]`` lies in ``[0, h_a(z)] U [L - h_b(z), L]``. The nearest station
of a point between them is in one of the two columns in a lattice, so the
condition is exact there and sufficient in general; arc length is never
shorter than the chord, so it is safe for spheres, and it is the cone
model's own metric. The depths are taken in cells of ``r / 24``, each with
the least reach over the cell (exact: ``h`` is concave between its
breakpoints). Where a cell's whole stretch is needed the condition is
``h_a + h_b >= L``, and the least of that sum is taken exactly (at the cell's
edges and both columns' breakpoints), not as the sum of the two least reaches:
at the lattice's triple point one reach falls to zero as the other rises, and
the sum of the least reaches lost 1.5 % of the gap there (a station in 66 on
a flat 60 m wall). Column a's reach is its *envelope*: the furthest past it
that it or any column before it covers at that depth. On a sloping seabed the
bottom station before a reaches past a's top-only column near the seabed,
which a zigzag down a slope needs (its gap is 12 % wider).

Search. A DP over the station count keeps, for every count and column type,
the furthest column position reached with everything before it covered
(as :func:`dp_columns` does for single columns). Each step extends every
live state by every plausible type as far as it goes (the gap is the fixed
point of the slab condition; where it fails at the columns' own positions,
the widest of a few shrink factors that holds, refined by bisection towards
the next wider one). Dry stretches
split a part into wet segments, solved one by one, each with bare ends. The
result is proven by the certificate like any other placement and used when
it needs fewer stations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geocage.cover.columns import DepthWall as _Wall
from geocage.cover.columns import line_s_unwrapped
from geocage.cover.kernels import PartLine, clearance

_BIG = 1e9  # "no reach": a depth the column does not reach at all
_BEHIND = 3.0  # a state this many radii behind the furthest state of its count is dropped
_SHRINK = (0.97, 0.93, 0.87, 0.75)
_REACH_FIELDS = ("z", "inner", "edge", "env_inner", "env_edge")
_BISECT = 3  # bisection steps between a shrink factor that holds and the next wider one


_SPREADS = ((0.0, 0), (1.0, 0), (1.0, 1), (1.0, 2), (0.9, 0))
"""Types of a column of K > 1 rows, as (spread, kind).

Spread 0 spaces the K rows evenly over the depth; spread f > 0 places them
as the hexagonal lattice does, the end rows ``f c`` from the surface and
the seabed (``c`` the lattice's own offset) and the rest evenly between.
Kind 0 is all K rows, 1 the odd and 2 the even ones. The full column with
its end rows a tenth nearer the surface and seabed (0.9) bridges two
regimes of rows: it took the brief's strip from 51 stations to 50 (and 101
to 100 over 2000 m), for a quarter more DP time; 0.8 and 1.25 did as well,
0.6, 0.7 and staggered halves at 0.8 did not.
"""


@dataclass(frozen=True, slots=True)
class _Types:
    """Column types: K rows, which of them (0 all, 1 odd, 2 even) and their spread (:data:`_SPREADS`)."""

    rows: np.ndarray
    kind: np.ndarray
    spread: np.ndarray
    count: np.ndarray

    @staticmethod
    def upto(k_max: int) -> _Types:
        rows, kind, spread = [], [], []
        for k in range(1, k_max + 1):
            for sp, kd in _SPREADS if k > 1 else ((0.0, 0),):
                rows.append(k)
                kind.append(kd)
                spread.append(sp)
        r, kd = np.array(rows), np.array(kind)
        count = np.where(kd == 0, r, np.where(kd == 1, (r + 1) // 2, r // 2))
        return _Types(r, kd, np.array(spread), count)


def _depths(types: _Types, t: np.ndarray, d: np.ndarray, dl: np.ndarray, radius: float) -> np.ndarray:
    """Station depths of columns of types ``t`` over seabed ``d`` (limit ``dl``), NaN-padded, sorted."""
    k_max = int(types.rows.max())
    k = types.rows[t][:, None].astype(float)
    j = np.arange(k_max)[None, :]
    even = (j + 0.5) * d[:, None] / k
    spread = types.spread[t][:, None]
    c = spread * np.clip((d[:, None] - (k - 1) * radius) / (k + 1), 0.0, d[:, None] / (2 * k))
    hexed = c + j * (d[:, None] - 2 * c) / np.maximum(k - 1, 1)
    y = np.where(spread > 0, hexed, even)
    kind = types.kind[t][:, None]
    pick = (j < k) & ((kind == 0) | ((kind == 1) & (j % 2 == 0)) | ((kind == 2) & (j % 2 == 1)))
    eps = clearance(dl, radius)[:, None]
    y = np.clip(y, eps, np.maximum(dl[:, None] - eps, eps))
    y[~pick | (dl[:, None] <= 2 * eps)] = np.nan
    return np.sort(y, axis=1)


def _reach(z_st: np.ndarray, z: np.ndarray, radius: float) -> np.ndarray:
    """Reach along the wall of each column (rows of ``z_st``, NaN last) at depths ``z`` (same rows).

    -BIG where no station of the column reaches that depth.
    """
    q = np.full(np.broadcast_shapes((z_st.shape[0], 1), z.shape), -1.0)
    far = np.where(np.isnan(z_st), 1e6, z_st)  # an empty slot is far from every depth
    for j in range(int(np.count_nonzero(~np.isnan(z_st), axis=1).max(initial=0))):
        np.maximum(q, radius * radius - (z - far[:, j : j + 1]) ** 2, out=q)
    return np.where(q >= 0, np.sqrt(np.maximum(q, 0.0)), -_BIG)


@dataclass(frozen=True, slots=True, eq=False)
class _Reach:
    """Columns' reach over the depth cells: ``inner[k]`` is the least over cell k but its
    lower edge, ``edge[k]`` the reach at depth ``k dz`` (so a cell's least is the min of the two);
    ``z`` the stations' depths (NaN-padded). ``env_inner`` and ``env_edge`` are the same for
    the envelope of the column and every column before it in the DP: how far past the
    column the wall is covered at each depth (on a sloping seabed the station before
    reaches past its neighbour near the seabed)."""

    z: np.ndarray
    inner: np.ndarray
    edge: np.ndarray
    env_inner: np.ndarray
    env_edge: np.ndarray

    def take(self, idx: np.ndarray) -> _Reach:
        return _Reach(*(getattr(self, f)[idx] for f in _REACH_FIELDS))

    def behind(self, a: _Reach, gap: np.ndarray) -> _Reach:
        """These columns with the envelope of the columns ``a`` (one row each) ``gap`` before them."""
        g = gap[:, None]
        return _Reach(
            self.z,
            self.inner,
            self.edge,
            np.maximum(self.inner, a.env_inner - g),
            np.maximum(self.edge, a.env_edge - g),
        )

    def over(self, wall: _Wall, deepest: np.ndarray) -> np.ndarray:
        """Least reach per cell, the last cell only down to ``deepest`` (the slab's seabed)."""
        cells = np.minimum(self.inner, self.edge[:, 1:])
        k = np.clip(np.ceil(deepest / wall.dz).astype(int) - 1, 0, wall.n_cells - 1)
        rows = np.arange(k.size)
        at = _reach(self.z, deepest[:, None], wall.radius)[:, 0]
        at = np.where(np.isnan(self.z).all(axis=1), 0.0, at)  # a bare end reaches 0
        cells[rows, k] = np.minimum(self.inner[rows, k], at)
        return cells


def _cell_reach(z_st: np.ndarray, wall: _Wall) -> _Reach:
    """Reach of each column over the depth cells (exact: ends and breakpoints of each cell)."""
    n, nk = z_st.shape[0], wall.n_cells
    edges = np.broadcast_to(np.arange(nk + 1) * wall.dz, (n, nk + 1))
    h_e = _reach(z_st, edges, wall.radius)
    inner = h_e[:, :-1].copy()
    mids = 0.5 * (z_st[:, 1:] + z_st[:, :-1])
    if mids.shape[1]:
        h_m = _reach(z_st, np.nan_to_num(mids, nan=-1.0), wall.radius)
        cell = np.floor(np.nan_to_num(mids, nan=-1.0) / wall.dz).astype(int)
        ok = ~np.isnan(mids) & (cell >= 0) & (cell < nk)
        rows = np.broadcast_to(np.arange(n)[:, None], mids.shape)
        np.minimum.at(inner, (rows[ok], cell[ok]), h_m[ok])
    return _Reach(z_st, inner, h_e, inner, h_e)


def _bare(wall: _Wall, width: int) -> _Reach:
    """A segment's bare end: reaches 0 (it covers only its own point, where the wall has no height)."""
    inner, edge = np.zeros((1, wall.n_cells)), np.zeros((1, wall.n_cells + 1))
    return _Reach(np.full((1, width), np.nan), inner, edge, inner, edge)


def _pair_gap(wall: _Wall, a: _Reach, s_a: np.ndarray, b: _Reach, s_b: np.ndarray) -> np.ndarray:
    """Widest gap at which the columns a at ``s_a`` and b at ``s_b`` cover the slab between them."""
    deep = wall.deepest(s_a, s_b)
    lo, hi = wall.spans(s_a, s_b)
    gap = s_b - s_a
    h_a = np.maximum(a.over(wall, deep), np.minimum(a.env_inner, a.env_edge[:, 1:]))
    bound = _slab_bound(h_a, b.over(wall, deep), lo, hi, gap)
    full = (lo <= 1e-9) & (hi >= gap[:, None] - 1e-9)
    if full.any():
        bound = np.where(full, np.maximum(bound, _sum_min(wall, a, b, deep)), bound)
    return bound.min(axis=1)


def _slab_bound(
    h_a: np.ndarray, h_b: np.ndarray, lo: np.ndarray, hi: np.ndarray, gap: np.ndarray
) -> np.ndarray:
    """Per depth cell, the widest gap L at which columns a and b cover its needed stretch [lo, hi].

    At a depth cell, a covers [0, h_a] and b covers [L - h_b, L] (``h_a``,
    ``h_b``: their least reach over the cell): the stretch is covered if
    ``h_a >= hi`` or ``L <= h_b + max(h_a, lo)``. Where the stretch runs to b
    (the trial gap ``gap``), a alone also covers it for L <= h_a.
    """
    bound = h_b + np.maximum(h_a, lo)
    bound = np.where(hi >= gap[:, None] - 1e-9, np.maximum(bound, h_a), bound)
    return np.where(h_a >= hi, np.inf, bound)


def _breaks(z_st: np.ndarray, radius: float) -> np.ndarray:
    """Depths where a column's reach changes formula: z_j -+ r, mid points between stations (NaN-padded)."""
    mids = 0.5 * (z_st[:, 1:] + z_st[:, :-1])
    return np.concatenate([z_st - radius, z_st + radius, mids], axis=1)


def _sum_min(wall: _Wall, a: _Reach, b: _Reach, deep: np.ndarray) -> np.ndarray:
    """Per depth cell (down to ``deep``), the least of ``max(h_a, 0) + max(h_b, 0)`` over the cell, exactly.

    Where a cell's whole stretch is needed (from a to b), it is covered iff
    this sum is at least the gap. Each clipped reach is 0 or one station's
    ``sqrt(r**2 - (z - z_j)**2)`` between the breakpoints of :func:`_breaks`,
    so the sum is concave between the breakpoints of both columns and its
    least over a cell is at a cell edge or one of them. The least reach of
    each column alone (:meth:`_Reach.over`) is looser where one reach falls
    as the other rises: at a station's reach limit ``z_j - r``, the hexagonal
    lattice's triple point.
    """
    n, nk, dz = deep.size, wall.n_cells, wall.dz
    g_edge = np.maximum(a.edge, 0.0) + np.maximum(b.edge, 0.0)  # (pairs, cells + 1)
    below = np.arange(1, nk + 1)[None, :] * dz > deep[:, None] + 1e-12
    out = np.minimum(g_edge[:, :-1], np.where(below, np.inf, g_edge[:, 1:]))
    zq = np.concatenate([_breaks(a.z, wall.radius), _breaks(b.z, wall.radius), deep[:, None]], axis=1)
    ok = ~np.isnan(zq) & (zq >= 0.0) & (zq <= deep[:, None])
    zq = np.where(ok, zq, 0.0)
    g = np.maximum(_reach(a.z, zq, wall.radius), 0.0) + np.maximum(_reach(b.z, zq, wall.radius), 0.0)
    cell = np.clip(np.floor(zq / dz).astype(int), 0, nk - 1)
    rows = np.broadcast_to(np.arange(n)[:, None], zq.shape)
    np.minimum.at(out, (rows[ok], cell[ok]), g[ok])
    return out


@dataclass(slots=True)
class _State:
    """The furthest column of one type reached with one station count."""

    s: float
    reach: _Reach  # one row
    parent: tuple | None  # (count, type) of the column before; None at the bare start
    depths: np.ndarray


def _extend(wall: _Wall, types: _Types, states: list[_State], end: float) -> list[tuple]:
    """Every state extended by every plausible type as far as the pair holds.

    Returns (state index, type, position, reach row) for each extension that fits.
    """
    r = wall.radius
    pair_st, pair_t = [], []
    for i, st in enumerate(states):
        _, ahead, _ = wall.line.at(np.minimum(st.s + np.array([0.0, r, 2 * r]), end))
        deep = float(ahead.max())
        k_lo, k_hi = max(1, math.ceil(deep / (2 * r) - 1e-9)), math.ceil(deep / r) + 1
        ok = np.flatnonzero((types.rows >= k_lo) & (types.rows <= k_hi))
        pair_st.append(np.full(ok.size, i))
        pair_t.append(ok)
    pi, pt = np.concatenate(pair_st), np.concatenate(pair_t)
    trial = _Trial(
        wall, types, _stack([states[i].reach for i in pi]), np.array([states[i].s for i in pi]), pt, end
    )
    idx, s_b, b = _widest(trial, trial.fixed_gap())
    b = b.behind(trial.a.take(idx), s_b - trial.s_a[idx])
    return [(int(pi[k]), int(pt[k]), float(s_b[n]), b.take(np.array([n]))) for n, k in enumerate(idx)]


@dataclass(frozen=True, slots=True, eq=False)
class _Trial:
    """Extensions on trial: columns ``a`` (one row each) at ``s_a``, each followed by one of type ``t``."""

    wall: _Wall
    types: _Types
    a: _Reach
    s_a: np.ndarray
    t: np.ndarray
    end: float

    def fixed_gap(self) -> np.ndarray:
        """The gap's fixed point (the next column's depths follow the seabed where it stands)."""
        r = self.wall.radius
        gap = np.full(self.s_a.size, r)
        for _ in range(2):
            s_b = np.minimum(self.s_a + gap, self.end)
            b, _ = _columns_at(self.wall, self.types, self.t, s_b)
            gap = np.clip(_pair_gap(self.wall, self.a, self.s_a, b, s_b), 0.0, 2 * r)
        return gap

    def fits(self, idx: np.ndarray, width: np.ndarray) -> tuple[np.ndarray, np.ndarray, _Reach]:
        """Does extension ``idx`` hold at gap ``width``? With the next column's position and reach."""
        s_a = self.s_a[idx]
        s_b = np.minimum(s_a + width, self.end)
        b, valid = _columns_at(self.wall, self.types, self.t[idx], s_b)
        fit = _pair_gap(self.wall, self.a.take(idx), s_a, b, s_b) >= s_b - s_a - 1e-9
        return valid & fit & (s_b > s_a + 0.05 * self.wall.radius), s_b, b


def _widest(trial: _Trial, gap: np.ndarray) -> tuple[np.ndarray, np.ndarray, _Reach]:
    """The extensions that hold (index, next position, next reach), each about as wide as it can be.

    An extension is tried at its fixed-point gap; where that fails at the
    columns' own positions, at the widest of the ``_SHRINK`` factors that
    holds, refined by bisection towards the next wider factor.
    """
    todo = np.flatnonzero(gap > 0.05 * trial.wall.radius)
    good, s_b, b = trial.fits(todo, gap[todo])
    done = [(todo[good], s_b[good], b.take(np.flatnonzero(good)))]
    todo = todo[~good]
    if todo.size == 0:
        return done[0]
    factors = np.array(_SHRINK)
    trial_rows = np.repeat(todo, factors.size)
    ok, s_t, b_t = trial.fits(trial_rows, gap[trial_rows] * np.tile(factors, todo.size))
    ok = ok.reshape(todo.size, factors.size)
    found = np.flatnonzero(ok.any(axis=1))
    first = np.argmax(ok, axis=1)[found]
    todo = todo[found]
    lo, hi = factors[first], np.r_[1.0, factors][first]
    row = found * factors.size + first
    best_s, best_b = s_t[row], b_t.take(row)
    for _ in range(_BISECT):
        mid = 0.5 * (lo + hi)
        ok, s_m, b_m = trial.fits(todo, gap[todo] * mid)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        best_s, best_b = np.where(ok, s_m, best_s), _choose(ok, b_m, best_b)
    done.append((todo, best_s, best_b))
    return (
        np.concatenate([d[0] for d in done]),
        np.concatenate([d[1] for d in done]),
        _stack([d[2] for d in done]),
    )


def _choose(mask: np.ndarray, a: _Reach, b: _Reach) -> _Reach:
    """Row-wise a where ``mask``, else b."""
    pick = mask[:, None]
    return _Reach(*(np.where(pick, getattr(a, f), getattr(b, f)) for f in _REACH_FIELDS))


def _stack(items: list[_Reach]) -> _Reach:
    return _Reach(*(np.concatenate([getattr(x, f) for x in items]) for f in _REACH_FIELDS))


def _columns_at(wall: _Wall, types: _Types, t: np.ndarray, s: np.ndarray) -> tuple[_Reach, np.ndarray]:
    """Reach and validity (in water, all its stations) of columns of types ``t`` at ``s``."""
    _, d, dl = wall.line.at(s)
    z = _depths(types, t, d, dl, wall.radius)
    valid = np.count_nonzero(~np.isnan(z), axis=1) == types.count[t]
    return _cell_reach(z, wall), valid


def _segment(line: PartLine, radius: float, lo: float, hi: float) -> list[tuple[float, np.ndarray]] | None:
    """Fewest stations in staggered columns over the wet segment [lo, hi] with bare ends; None if stuck."""
    wall = _Wall.of(line, radius, lo, hi)
    types = _Types.upto(math.ceil(wall.n_cells * wall.dz / radius) + 2)
    counts: dict[int, dict[int, _State]] = {
        0: {-1: _State(lo, _bare(wall, int(types.rows.max())), None, np.zeros(0))}
    }
    furthest = np.full(types.rows.size + 1, -np.inf)  # per type (the last slot: the bare start)
    n = 0
    while n <= max(counts):
        layer = counts.get(n, {})
        front = max((st.s for st in layer.values()), default=-np.inf)
        live = {
            t: st for t, st in layer.items() if st.s > furthest[t] + 1e-9 and st.s >= front - _BEHIND * radius
        }
        for t, st in live.items():
            furthest[t] = max(furthest[t], st.s)
        done = [t for t, st in live.items() if _covers_to(wall, st, hi)]
        if done:
            return _backtrack(counts, n, done[0])
        keys = list(live)
        if keys:
            for i, t, s_b, reach in _extend(wall, types, [live[k] for k in keys], hi):
                slot = counts.setdefault(n + int(types.count[t]), {})
                if t not in slot or s_b > slot[t].s:
                    z = reach.z[0]
                    slot[t] = _State(s_b, reach, (n, keys[i]), z[~np.isnan(z)])
        n += 1
    return None


def _covers_to(wall: _Wall, st: _State, hi: float) -> bool:
    """Does the state's column alone cover the wall from its position to the segment's end?"""
    if hi - st.s > 2 * wall.radius:
        return False
    gap = _pair_gap(wall, st.reach, np.array([st.s]), _bare(wall, st.reach.z.shape[1]), np.array([hi]))
    return bool(gap[0] >= hi - st.s - 1e-9)


def _backtrack(counts: dict, n: int, t: int) -> list[tuple[float, np.ndarray]]:
    cols = []
    key: tuple | None = (n, t)
    while key is not None and key[1] != -1:
        st = counts[key[0]][key[1]]
        cols.append((st.s, st.depths))
        key = st.parent
    return cols[::-1]


def wet_segments(line: PartLine, lo: float, hi: float) -> list[tuple[float, float]]:
    """Maximal stretches of [lo, hi] (unwrapped on a ring) where the wall has height."""
    s = line_s_unwrapped(line, lo, hi)
    s = np.unique(np.r_[lo, s[(s > lo) & (s < hi)], hi])
    mid = 0.5 * (s[:-1] + s[1:])
    _, d_a, _ = line.at(s[:-1])
    _, d_m, _ = line.at(mid)
    _, d_b, _ = line.at(s[1:])
    wet = (d_a > 0) | (d_m > 0) | (d_b > 0)
    edges = np.flatnonzero(np.diff(np.r_[0, wet.astype(int), 0]))
    return [(float(s[a]), float(s[b])) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def dp_stagger(line: PartLine, radius: float, *, starts: int = 3) -> list[tuple[float, np.ndarray]] | None:
    """Staggered columns (arc length, depths) covering one part; None if a segment gets stuck.

    On a ring without dry ground several starting points are tried (the ring is cut there).
    """
    if line.closed:
        segs = wet_segments(line, 0.0, line.length)
        if segs != [(0.0, line.length)]:  # dry ground: cut the ring where it starts
            lo = segs[0][1] if segs else 0.0
            trials = [wet_segments(line, lo, lo + line.length)]
        else:
            s0s = np.linspace(0.0, min(2 * radius, line.length), starts, endpoint=False)
            trials = [[(float(a), float(a) + line.length)] for a in s0s]
    else:
        trials = [wet_segments(line, 0.0, line.length)]
    best = None
    for segs in trials:
        cols: list[tuple[float, np.ndarray]] = []
        for lo, hi in segs:
            got = _segment(line, radius, lo, hi)
            if got is None:
                cols = None
                break
            cols += got
        if cols is not None and (best is None or _total(cols) < _total(best)):
            best = cols
    return best


def _total(cols: list[tuple[float, np.ndarray]]) -> int:
    return sum(z.size for _, z in cols)
