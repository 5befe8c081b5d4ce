"""Station loads for the wall cover's lower bound (private, for :mod:`geocage.cover.bound`).

The bound puts dual weights on vertical pieces of wall (:class:`Pieces`);
a station's *load* is the weight inside its ball. :func:`piece_matrix` gives
the loads of candidate stations (the LP's columns) and :func:`max_load` an
upper bound on the load of a station *anywhere* on the wall, by branch and
bound over cells of the wall and depth, which is what makes the bound hold
for every cover and not only for the candidates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from geocage.cover.kernels import (
    Cells,
    Geom,
    Pts,
    cell_mid,
    cell_pairs,
    pairs_within,
    pdist,
    ranges,
    reach_min,
    split_cells,
)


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
    owner, rank = ranges(na * nb)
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
        rho_col = pdist(geom, pc.part[a], pc.s[a], cc.s[b])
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
