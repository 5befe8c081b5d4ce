"""Columns of stations for the wall cover (private, for :mod:`geocage.cover.wall`).

A column is a set of stations at one arc length whose depth chords cover
the wall over a stretch [a, b] of it. :func:`dp_columns` finds the fewest
stations in columns covering a part, by a dynamic program over the station
count (exact for this model); :mod:`geocage.cover.stagger` adds the
staggered patterns whose neighbouring columns share the wall between them;
its wall in depth cells (:class:`DepthWall`) is kept here, beside the
column geometry it shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geocage.cover.kernels import Metric, PartLine, clearance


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
    ok = (u < radius) & (c_lim - eps >= m - half) & (half >= eps) & (c_lim >= 2 * eps) & (c_lim > 0)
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


DEPTH_CELLS_PER_RADIUS = 24  # the staggered DP's depth cells are r / 24 high


@dataclass(slots=True)
class DepthWall:
    """One wet segment's seabed in depth cells, for the staggered DP (:mod:`geocage.cover.stagger`).

    For each cell, where the wall reaches below it.

    ``s_nodes`` are the line's nodes over the segment; the piece between two
    nodes is monotone in depth and no deeper than ``piece_m`` (its deeper
    end). ``first[k, i]`` is the first piece at or after ``i`` deeper than
    cell k's top, ``last[k, i]`` the last one at or before ``i`` (-1 if none).
    """

    line: PartLine
    radius: float
    dz: float
    n_cells: int
    s_nodes: np.ndarray
    first: np.ndarray
    last: np.ndarray
    table: list[np.ndarray]

    @staticmethod
    def of(line: PartLine, radius: float, lo: float, hi: float) -> DepthWall:
        s = line_s_unwrapped(line, lo, hi)
        s = np.unique(np.r_[lo, s[(s > lo) & (s < hi)], hi])
        _, d, _ = line.at(s)
        piece_m = np.maximum(d[:-1], d[1:])
        dz = radius / DEPTH_CELLS_PER_RADIUS
        n_cells = max(math.ceil(float(piece_m.max()) / dz), 1)
        deeper = piece_m[None, :] > (np.arange(n_cells) * dz)[:, None]
        idx = np.arange(piece_m.size)
        big = piece_m.size
        first = np.minimum.accumulate(np.where(deeper, idx, big)[:, ::-1], axis=1)[:, ::-1]
        last = np.maximum.accumulate(np.where(deeper, idx, -1), axis=1)
        table = [piece_m]
        while 2 ** len(table) <= piece_m.size:
            prev, w = table[-1], 2 ** (len(table) - 1)
            table.append(np.maximum(prev[:-w], prev[w:]))
        return DepthWall(line, radius, dz, n_cells, s, first, last, table)

    def _pieces(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_pieces = self.s_nodes.size - 1
        i = np.clip(np.searchsorted(self.s_nodes, a, side="right") - 1, 0, n_pieces - 1)
        j = np.clip(np.searchsorted(self.s_nodes, b, side="left") - 1, 0, n_pieces - 1)
        return i, np.maximum(i, j)

    def deepest(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Deepest seabed of the pieces over [a, b]."""
        i, j = self._pieces(a, b)
        level = np.floor(np.log2(j - i + 1)).astype(int)
        out = np.zeros(a.size)
        for lv in np.unique(level):
            sel = level == lv
            t = self.table[lv]
            out[sel] = np.maximum(t[i[sel]], t[j[sel] - 2**lv + 1])
        return out

    def spans(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per pair and cell, the stretch of [a, b] where the wall reaches below the cell, from a.

        Returns (lo, hi), shape (pairs, cells); lo = +inf where nothing is needed.
        """
        n_pieces = self.s_nodes.size - 1
        i, j = self._pieces(a, b)
        f = self.first[:, i].T  # (pairs, cells)
        g = self.last[:, j].T
        need = (f <= j[:, None]) & (g >= i[:, None])
        lo = np.maximum(self.s_nodes[np.minimum(f, n_pieces - 1)], a[:, None]) - a[:, None]
        hi = np.minimum(self.s_nodes[np.maximum(g, 0) + 1], b[:, None]) - a[:, None]
        return np.where(need, lo, np.inf), np.where(need, hi, -np.inf)
