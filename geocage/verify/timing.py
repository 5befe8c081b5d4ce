"""Time in the independent check (private to :mod:`geocage.verify.check`): spread and transits.

* :func:`entity_arrival_s` -- a lower bound of when the entity could first be
  in each *source* cell, through water and unknown water, from a sighting.
  Its level set at a cage's closing time is the contaminated set verify seeds
  the flood with (never smaller than the truth).
* :func:`transit_length_m` and :func:`land_crossing` -- a transit's length
  from its own geometry, and where it crosses land of the source raster.

The spread bound is the corner-lattice argument (16 moves on cell corners,
a move an edge where its segment lies in water): a shortest path in water
between corners is a polyline bending at corners, each straight piece has a
lattice path at most ``F`` times as long, with ``F = 1 / cos(theta / 2)``
for the widest angle ``theta`` between neighbouring moves *in metres* (a
lon/lat raster has oblong cells; its metric is bounded below by the flat one
of the raster's smallest east-west and north-south cell sides). Hence
``d(p, q) >= D / F - diag``. The straight line to the nearest point of a
cell is a lower bound too; the field is the larger. Only a window around the
sighting that the entity could cover by the horizon is searched (a path no
longer than ``L`` stays within ``L`` of its start); outside it the straight
line is the bound.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from geocage.verify.source import SourceGrid

__all__ = ["entity_arrival_s", "land_crossing", "lattice_factor", "transit_length_m"]

# (d_row, d_col, clauses): a move from corner (i, j) (the north-west corner of
# cell (i, j)); each clause lists cells of which one must be passable.
_MOVES = (
    (0, 1, (((-1, 0), (0, 0)),)),
    (1, 0, (((0, -1), (0, 0)),)),
    (1, 1, (((0, 0),),)),
    (1, -1, (((0, -1),),)),
    (1, 2, (((0, 0),), ((0, 1),))),
    (1, -2, (((0, -1),), ((0, -2),))),
    (2, 1, (((0, 0),), ((1, 0),))),
    (2, -1, (((0, -1),), ((1, -1),))),
)


def lattice_factor(dx_m: float, dy_m: float) -> float:
    """Worst ratio of a lattice path to the straight line on cells of ``dx_m`` x ``dy_m``."""
    dirs = [(dx_m, 0.0), (2 * dx_m, dy_m), (dx_m, dy_m), (dx_m, 2 * dy_m), (0.0, dy_m)]
    angles = [math.atan2(y, x) for x, y in dirs]
    widest = max(b - a for a, b in itertools.pairwise(angles))
    return 1.0 / math.cos(widest / 2.0)


def _graph(passable: np.ndarray, dx_m: float, dy_m: float) -> sparse.csr_array:
    rows, cols = passable.shape
    p = np.pad(passable, 2, constant_values=False)
    shape = (rows + 1, cols + 1)
    ids = np.arange(shape[0] * shape[1]).reshape(shape)
    tails, heads, weights = [], [], []
    for dr, dc, clauses in _MOVES:
        ok = np.ones(shape, dtype=bool)
        for clause in clauses:
            any_cell = np.zeros(shape, dtype=bool)
            for a, b in clause:
                any_cell |= p[2 + a : 2 + a + shape[0], 2 + b : 2 + b + shape[1]]
            ok &= any_cell
        i, j = np.nonzero(ok)
        ti, tj = i + dr, j + dc
        keep = (ti >= 0) & (ti < shape[0]) & (tj >= 0) & (tj < shape[1])
        tails.append(ids[i[keep], j[keep]])
        heads.append(ids[ti[keep], tj[keep]])
        weights.append(np.full(int(keep.sum()), math.hypot(dr * dy_m, dc * dx_m)))
    t, h, w = (np.concatenate(a) for a in (tails, heads, weights))
    n = shape[0] * shape[1]
    return sparse.coo_array((w, (t, h)), shape=(n, n)).tocsr()


def entity_arrival_s(src: SourceGrid, sighting_rc: tuple[float, float], speed_m_s: float, horizon_s: float):
    """Lower bound of the entity's arrival (s after the sighting) in every source cell.

    Parameters
    ----------
    src : SourceGrid
    sighting_rc : (row, col)
        Fractional cell position of the sighting.
    speed_m_s : float
        The entity's top speed.
    horizon_s : float
        The latest time of interest; beyond the distance it allows, the
        straight-line bound is used.

    Returns
    -------
    ndarray (rows, cols)
        ``inf`` on land.
    """
    dx, dy = src.cell_dx_m, src.cell_dy_m
    rows, cols = src.shape
    r, c = sighting_rc
    rr = np.arange(rows, dtype=float)
    cc = np.arange(cols, dtype=float)
    dr = np.maximum(np.maximum(rr - r, r - (rr + 1.0)), 0.0) * dy
    dcol = np.maximum(np.maximum(cc - c, c - (cc + 1.0)), 0.0) * dx
    straight = np.hypot(dr[:, None], dcol[None, :])
    passable = src.water | src.unknown
    factor = lattice_factor(dx, dy)
    diag = math.hypot(dx, dy)
    reach_m = factor * (speed_m_s * max(horizon_s, 0.0) + diag) + 2 * diag
    r0 = max(math.floor(r - reach_m / dy) - 1, 0)
    r1 = min(math.ceil(r + reach_m / dy) + 2, rows)
    c0 = max(math.floor(c - reach_m / dx) - 1, 0)
    c1 = min(math.ceil(c + reach_m / dx) + 2, cols)
    window = np.pad(passable[r0:r1, c0:c1], 1, constant_values=True)  # the sea goes on past it
    graph = _graph(window, dx, dy)
    n_cols = window.shape[1] + 1
    sr, sc = math.floor(r) - r0 + 1, math.floor(c) - c0 + 1
    sources = [(sr + i) * n_cols + (sc + j) for i in (0, 1) for j in (0, 1)]
    dist = csgraph.dijkstra(graph, directed=False, indices=sources, min_only=True)
    corners = dist.reshape(window.shape[0] + 1, n_cols)
    nearest = np.minimum(
        np.minimum(corners[:-1, :-1], corners[:-1, 1:]), np.minimum(corners[1:, :-1], corners[1:, 1:])
    )[1:-1, 1:-1]
    bound = straight.copy()
    bound[r0:r1, c0:c1] = np.maximum(bound[r0:r1, c0:c1], np.maximum(nearest / factor - diag, 0.0))
    return np.where(passable, bound / speed_m_s, np.inf)


def transit_length_m(path_xyz_m: np.ndarray) -> float:
    """3-D length of a polyline in the work CRS (m)."""
    path = np.asarray(path_xyz_m, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def land_crossing(src: SourceGrid, path_xyz_m: np.ndarray) -> tuple[float, float] | None:
    """The first point (work x, y) where a transit runs through a land cell of the source, or None.

    Points are sampled every quarter of the smallest cell side; a point on a
    cell's side or corner counts as in water if any cell it touches is water.
    """
    path = np.asarray(path_xyz_m, dtype=float)[:, :2]
    step = 0.25 * min(src.cell_dx_m, src.cell_dy_m)
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / step))
        t = np.arange(1, n + 1)[:, None] / n
        pts.append(a + t * (b - a))
    xy = np.concatenate(pts)
    row, col = src.work_to_rc(xy[:, 0], xy[:, 1])
    rows, cols = src.shape
    blocked = np.ones(len(xy), dtype=bool)
    eps = 1e-6
    for drow in (-eps, eps):
        for dcol in (-eps, eps):
            r = np.floor(row + drow).astype(int)
            c = np.floor(col + dcol).astype(int)
            inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            land = np.zeros(len(xy), dtype=bool)
            land[inside] = src.land[r[inside], c[inside]]
            blocked &= land
    if not blocked.any():
        return None
    k = int(np.flatnonzero(blocked)[0])
    return float(xy[k, 0]), float(xy[k, 1])
