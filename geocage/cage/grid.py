"""Grid graph: a Terrain as a graph whose cut cost is the area of a vertical wall.

Every cell is a vertex. Two cells are joined by an edge whose capacity is the
area of the vertical wall (surface to seabed) that stands for the edge when a
cut crosses it, so that the capacity of a cut approximates
``∫ depth ds`` along the wall's surface trace (Özkahraman & Ögren, section
"Finding Non-Shrinkable Cages", Algorithm 2).

Three neighbourhoods:

``4``
    The paper's graph: the four side neighbours, capacity = edge length ×
    mean depth of its two ends (= the area of the wall under the shared cell
    side). Cut lengths are L1 lengths: a wall at 45° is charged √2 too much,
    a circle 4/π (27 %) too much.
``8`` and ``16``
    Cauchy–Crofton weights (Boykov & Kolmogorov 2003, "Computing geodesics
    and minimal surfaces via graph cuts"): the edge family k with vector
    ``e_k`` gets the length weight ``w_k = δ² Δφ_k / (2 |e_k|)``, where δ is
    the cell size and Δφ_k the angle the family covers on the half circle
    (half the gap to each neighbouring direction). A cut of the graph then
    costs the Euclidean length of the curve it stands for: exact on average
    over directions, and for a straight wall between −5.2 % and +2.6 % (8)
    or −1.5 % and +1.3 % (16) depending on its direction (tests/test_grid.py);
    the capacity is ``w_k`` × mean depth of the two ends.

Land and unknown water (deliberate choices)
-------------------------------------------
* Land has depth 0, so a wall rests on land for free. The paper's formula
  would give a water–land edge the cost ``|e| d / 2``; we give every edge
  with a land end zero capacity instead, and leave it out. Otherwise a land
  cell between two water bodies passes flow from one to the other: a
  one-cell spit (three cells with the 16-neighbourhood) would "leak", a
  closed basin would need a wall along its shore, and the wall would hug
  coasts that already are barriers. The entity cannot cross land, so land
  carries no flow.
* A long edge (diagonal, or a knight's move of the 16-neighbourhood) whose
  straight segment runs over a land cell also has zero capacity: the wall can
  stand on that land for free. For a diagonal the segment only touches the
  two side cells at their common corner, so it is dropped only if both are
  land. Hence two cells are joined by a positive edge only if they are also
  joined by a 4-connected path through non-land cells: the graph's
  connectivity is the 4-connectivity of water.
* Unknown cells (``terrain.unknown``) are sinks: the entity escapes through
  them. An edge from water to an unknown cell takes the water end's depth;
  edges between two unknown cells are left out.
* Every non-land cell on the map frame is a sink as well (the entity leaves
  the map there).

Zero-capacity edges are never stored.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from geocage.errors import InputError
from geocage.terrain.read import Terrain

__all__ = [
    "NEIGHBOURHOODS",
    "GridGraph",
    "build_grid_graph",
    "family_lengths_m",
    "iter_crossing_capacities",
    "iter_edge_grids",
    "iter_grid_edges",
    "problem_window",
    "sink_mask",
    "to_networkx",
]

logger = logging.getLogger(__name__)

NEIGHBOURHOODS = (4, 8, 16)

# (drow, dcol) of one direction per undirected edge family; the reverse
# direction is the same edge. Families are added in this order.
_FAMILIES: dict[int, tuple[tuple[int, int], ...]] = {
    4: ((0, 1), (1, 0)),
    8: ((0, 1), (1, 0), (1, 1), (1, -1)),
    16: ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)),
}


@dataclass(frozen=True, slots=True, eq=False)
class GridGraph:
    """Undirected grid graph of a terrain, one entry per edge.

    Attributes
    ----------
    shape : (rows, cols)
        Grid shape; cell (r, c) is vertex ``r * cols + c``.
    cell_size_m : float
        Cell side δ in metres.
    neighbourhood : int
        4, 8 or 16.
    offsets : ndarray of int, shape (K, 2)
        (drow, dcol) from tail to head of each edge family.
    family_length_m : ndarray of float, shape (K,)
        Wall length (m) that one cut edge of each family stands for: δ for the
        4-neighbourhood, the Cauchy–Crofton weight otherwise.
    tail, head : ndarray of int32 (int64 on grids over 2**31 cells)
        Vertex indices of the two ends of each edge (``head = tail + offset``).
    family : ndarray of int8
        Edge family of each edge (row of ``offsets``).
    capacity_m2 : ndarray of float64
        Wall area (m²) charged when the cut crosses the edge:
        ``family_length_m[family]`` × mean depth of the two ends. Always > 0.
    sink : ndarray of bool, shape (rows, cols)
        Cells through which the entity escapes: unknown cells and non-land
        cells on the map frame.
    """

    shape: tuple[int, int]
    cell_size_m: float
    neighbourhood: int
    offsets: np.ndarray
    family_length_m: np.ndarray
    tail: np.ndarray
    head: np.ndarray
    family: np.ndarray
    capacity_m2: np.ndarray
    sink: np.ndarray

    def __post_init__(self) -> None:
        n = self.tail.shape[0]
        for name in ("head", "family", "capacity_m2"):
            if getattr(self, name).shape != (n,):
                msg = f"grid graph: edge array {name!r} must have shape ({n},)"
                raise InputError(msg)
        if self.sink.shape != self.shape:
            msg = f"grid graph: sink mask must have shape {self.shape}"
            raise InputError(msg)

    @property
    def node_count(self) -> int:
        """Number of vertices (cells)."""
        return self.shape[0] * self.shape[1]

    @property
    def edge_count(self) -> int:
        """Number of (undirected) edges."""
        return int(self.tail.shape[0])

    @property
    def length_m(self) -> np.ndarray:
        """Wall length (m) each edge stands for when cut (computed on access)."""
        return self.family_length_m[self.family]

    @property
    def edge_length_m(self) -> np.ndarray:
        """Euclidean length (m) of each edge between cell centres."""
        step = np.hypot(self.offsets[:, 0], self.offsets[:, 1]) * self.cell_size_m
        return step[self.family]


def family_lengths_m(neighbourhood: int, cell_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and per-family wall lengths of a neighbourhood.

    Parameters
    ----------
    neighbourhood : {4, 8, 16}
    cell_size_m : float
        Cell side δ.

    Returns
    -------
    offsets : ndarray of int, shape (K, 2)
    length_m : ndarray of float, shape (K,)
        δ for the 4-neighbourhood (the paper's wall face); the Cauchy–Crofton
        weight ``δ² Δφ_k / (2 |e_k|)`` for 8 and 16.

    Raises
    ------
    InputError
        Unknown neighbourhood.
    """
    if neighbourhood not in NEIGHBOURHOODS:
        msg = f"neighbourhood {neighbourhood!r} is not supported; use one of 4, 8, 16"
        raise InputError(msg)
    offsets = np.array(_FAMILIES[neighbourhood], dtype=np.int64)
    delta = float(cell_size_m)
    if neighbourhood == 4:
        return offsets, np.full(len(offsets), delta)
    angles = np.mod(np.arctan2(offsets[:, 0], offsets[:, 1]), math.pi)
    order = np.argsort(angles)
    sorted_angles = angles[order]
    gaps = np.diff(np.concatenate([sorted_angles, [sorted_angles[0] + math.pi]]))
    # Each direction covers half the gap on either side.
    covered = np.empty_like(angles)
    covered[order] = 0.5 * (gaps + np.roll(gaps, 1))
    norm = np.hypot(offsets[:, 0], offsets[:, 1]) * delta
    return offsets, delta**2 * covered / (2.0 * norm)


UNKNOWN_CLEARANCE_CELLS = 2


def sink_mask(terrain: Terrain) -> np.ndarray:
    """Cells the entity escapes through: unknown cells and non-land frame cells.

    Water within :data:`UNKNOWN_CLEARANCE_CELLS` cells (8-connected) of
    unknown water counts as escape too, so a wall never stands where its
    bilinear seabed would reach into cells of unknown depth: every point
    between an inside cell and its outside neighbour then has a known seabed.
    """
    from scipy import ndimage

    sink = terrain.unknown.copy()
    if sink.any():
        near = ndimage.binary_dilation(
            sink, structure=np.ones((3, 3), dtype=bool), iterations=UNKNOWN_CLEARANCE_CELLS
        )
        sink |= near & ~terrain.land
    frame = np.zeros(terrain.shape, dtype=bool)
    frame[0, :] = frame[-1, :] = frame[:, 0] = frame[:, -1] = True
    sink |= frame & ~terrain.land
    return sink


def _slices(n: int, d: int) -> tuple[slice, slice]:
    """Tail and head slices along one axis for a step d."""
    if d >= 0:
        return slice(0, n - d), slice(d, n)
    return slice(-d, n), slice(0, n + d)


def _dropped(
    land: np.ndarray, dr: int, dc: int, at: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Edges of family (dr, dc) that carry nothing: an end on land, or the segment running over land.

    Tail-shaped over the whole grid, or, with ``at`` (row and column arrays of
    tail cells), for those edges only.
    """
    if at is None:
        rows, cols = land.shape
        rs, _ = _slices(rows, dr)
        cs, _ = _slices(cols, dc)
        r0, c0 = rs.start, cs.start
        nr, nc = rs.stop - rs.start, cs.stop - cs.start

        def cell(rr: int, cc: int) -> np.ndarray:
            return land[r0 + rr : r0 + rr + nr, c0 + cc : c0 + cc + nc]

    else:
        tr, tc = at

        def cell(rr: int, cc: int) -> np.ndarray:
            return land[tr + rr, tc + cc]

    drop = cell(0, 0) | cell(dr, dc)
    sc = 1 if dc > 0 else -1
    if abs(dr) + abs(dc) <= 1:
        return drop
    if abs(dr) == 1 and abs(dc) == 1:  # diagonal: both side cells must be land
        return drop | (cell(0, dc) & cell(dr, 0))
    if abs(dc) == 2:  # (1, ±2): crosses (0, ±1) and (1, ±1)
        return drop | cell(0, sc) | cell(1, sc)
    return drop | cell(1, 0) | cell(1, dc)  # (2, ±1): crosses (1, 0) and (1, ±1)


Window = tuple[int, int, int, int]  # (row0, row1, col0, col1): rows row0..row1-1, cols col0..col1-1


def iter_grid_edges(
    terrain: Terrain, *, neighbourhood: int = 16, window: Window | None = None
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """Yield the edges of the grid graph one family at a time.

    The same edges as :func:`build_grid_graph`, without holding them all:
    :mod:`geocage.cage.cut` streams them into the max-flow solver on large grids.

    Parameters
    ----------
    terrain : Terrain
    neighbourhood : {4, 8, 16}
    window : (row0, row1, col0, col1), optional
        Only the edges with both ends in these rows and columns, numbered in
        the window (cell (r, c) of the terrain is ``(r - row0) * (col1 - col0)
        + c - col0``). They are exactly the terrain's edges between those
        cells, with the same capacities: every cell an edge's segment crosses
        lies between its two ends. Memory and time follow the window, not
        the raster.

    Yields
    ------
    family : int
        Row of the family in the offsets of :func:`family_lengths_m`.
    tail, head : ndarray of int32 (int64 on grids over 2**31 cells)
        Flat cell indices (of the terrain, or of the window).
    capacity_m2 : ndarray of float64
        Wall area (m²) charged when a cut crosses the edge; always > 0.
    """
    grids = iter_edge_grids(terrain, neighbourhood=neighbourhood, window=window)
    rows, cols = _window_shape(terrain, window)
    n = rows * cols
    index = np.arange(n, dtype=np.int32 if n < 2**31 - 1 else np.int64).reshape(rows, cols)
    for k, tail, head, capacity in grids:
        keep = capacity > 0
        yield k, index[tail][keep], index[head][keep], capacity[keep]


def _window_shape(terrain: Terrain, window: Window | None) -> tuple[int, int]:
    """Rows and columns of ``window`` (the whole terrain if None), checked to lie inside the grid."""
    r0, r1, c0, c1 = (0, terrain.shape[0], 0, terrain.shape[1]) if window is None else window
    if not (0 <= r0 <= r1 <= terrain.shape[0] and 0 <= c0 <= c1 <= terrain.shape[1]):
        msg = f"grid window {window} is not inside the grid {terrain.shape}"
        raise InputError(msg)
    return r1 - r0, c1 - c0


def iter_edge_grids(
    terrain: Terrain, *, neighbourhood: int = 16, window: Window | None = None
) -> Iterator[tuple[int, tuple[slice, slice], tuple[slice, slice], np.ndarray]]:
    """Yield the edges of the grid graph one family at a time, as grids.

    The edges of :func:`iter_grid_edges` without their cell numbers: for one
    family, the window's cells ``[tail]`` are the tails and ``[head]`` the
    heads of a grid of candidate edges, and ``capacity_m2`` (tail-shaped)
    holds each edge's capacity, 0 where there is no edge. A cut works on the
    grids by slicing (its vertex codes, its inside mask) instead of gathering
    by cell numbers: no edge-sized index arrays.

    Yields
    ------
    family : int
    tail, head : (row slice, column slice) into the window
    capacity_m2 : ndarray of float64, shape of the tail slice
    """
    offsets, lengths = family_lengths_m(neighbourhood, terrain.cell_size_m)
    _window_shape(terrain, window)
    r0, r1, c0, c1 = (0, terrain.shape[0], 0, terrain.shape[1]) if window is None else window
    land = terrain.land[r0:r1, c0:c1]
    unknown = terrain.unknown[r0:r1, c0:c1]
    depth = np.where(land | unknown, 0.0, np.nan_to_num(terrain.depth_m[r0:r1, c0:c1], nan=0.0))
    rows, cols = land.shape
    for k, (dr, dc) in enumerate(offsets):
        rt, rh = _slices(rows, int(dr))
        ct, ch = _slices(cols, int(dc))
        ends = depth[rt, ct], depth[rh, ch], unknown[rt, ct], unknown[rh, ch]
        yield k, (rt, ct), (rh, ch), _capacity_m2(*ends, _dropped(land, int(dr), int(dc)), lengths[k])


def _capacity_m2(
    da: np.ndarray, db: np.ndarray, ua: np.ndarray, ub: np.ndarray, drop: np.ndarray, length_m: float
) -> np.ndarray:
    """Edge capacities from their ends' depths (0 on land) and unknown flags; 0 where ``drop``."""
    # An unknown end takes the other end's depth; unknown-unknown stays 0.
    mean = np.where(ua, db, np.where(ub, da, 0.5 * (da + db)))
    mean[drop] = 0.0
    mean *= length_m
    return mean


def iter_crossing_capacities(
    terrain: Terrain, inside: np.ndarray, *, neighbourhood: int, window: Window
) -> Iterator[np.ndarray]:
    """The capacities (m², 0 for no edge) of the edges with one end in ``inside``, family by family.

    The edges of :func:`iter_edge_grids` that a cut with source side
    ``inside`` (window-shaped) crosses, worked out only where the two ends
    differ: a cut's value is read from its few crossing edges, not from
    every edge of the window.
    """
    offsets, lengths = family_lengths_m(neighbourhood, terrain.cell_size_m)
    r0, r1, c0, c1 = window
    land = terrain.land[r0:r1, c0:c1]
    unknown = terrain.unknown[r0:r1, c0:c1]
    depth_m = terrain.depth_m[r0:r1, c0:c1]
    rows, cols = land.shape
    for k, (dr, dc) in enumerate(offsets):
        rt, rh = _slices(rows, int(dr))
        ct, ch = _slices(cols, int(dc))
        i, j = np.nonzero(inside[rt, ct] != inside[rh, ch])
        ta, tb = i + rt.start, j + ct.start
        ha, hb = ta + int(dr), tb + int(dc)
        drop = _dropped(land, int(dr), int(dc), at=(ta, tb))  # only at the crossing edges
        ua, ub = unknown[ta, tb], unknown[ha, hb]
        da = np.where(drop | ua, 0.0, np.nan_to_num(depth_m[ta, tb], nan=0.0))
        db = np.where(drop | ub, 0.0, np.nan_to_num(depth_m[ha, hb], nan=0.0))
        yield _capacity_m2(da, db, ua, ub, drop, lengths[k])


def problem_window(active: np.ndarray, neighbourhood: int) -> Window | None:
    """The smallest window holding every edge that touches an ``active`` cell.

    ``active`` marks the cells that are not sinks of a cut (sources and inner
    cells); an edge between two other cells joins two sinks and cannot be
    cut, so a cut computed on this window (the bounding box of ``active``
    grown by the longest edge offset, 1 or 2 cells, clipped to the grid) is
    the cut of the whole raster: every cell outside it is a sink. None if
    nothing is active.
    """
    rows = np.flatnonzero(active.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(active[rows[0] : rows[-1] + 1].any(axis=0))
    pad = 1 if neighbourhood in (4, 8) else 2
    n_rows, n_cols = active.shape
    return (
        max(int(rows[0]) - pad, 0),
        min(int(rows[-1]) + pad + 1, n_rows),
        max(int(cols[0]) - pad, 0),
        min(int(cols[-1]) + pad + 1, n_cols),
    )


def build_grid_graph(terrain: Terrain, *, neighbourhood: int = 16) -> GridGraph:
    """Build the wall-area grid graph of a terrain.

    Parameters
    ----------
    terrain : Terrain
    neighbourhood : {4, 8, 16}
        4 is the paper's graph (wall area of the shared cell side); 8 and 16
        use Cauchy–Crofton weights so the cut cost approximates the Euclidean
        ``∫ depth ds`` of the wall.

    Returns
    -------
    GridGraph
        Edges of positive capacity only (see the module notes on land).

    Raises
    ------
    InputError
        Unknown neighbourhood.
    """
    offsets, lengths = family_lengths_m(neighbourhood, terrain.cell_size_m)
    parts = [
        (tail, head, np.full(tail.shape, k, np.int8), capacity)
        for k, tail, head, capacity in iter_grid_edges(terrain, neighbourhood=neighbourhood)
    ]
    tail, head, family, capacity = (np.concatenate(p) for p in zip(*parts, strict=True))
    del parts
    rows, cols = terrain.shape
    logger.debug(
        "grid graph: %d x %d cells, %d-neighbourhood, %d edges", rows, cols, neighbourhood, tail.size
    )
    return GridGraph(
        shape=(rows, cols),
        cell_size_m=float(terrain.cell_size_m),
        neighbourhood=neighbourhood,
        offsets=offsets,
        family_length_m=lengths,
        tail=tail,
        head=head,
        family=family,
        capacity_m2=capacity,
        sink=sink_mask(terrain),
    )


def to_networkx(graph: GridGraph, mask: np.ndarray | None = None):
    """An undirected networkx view of a grid graph, for inspection.

    Parameters
    ----------
    graph : GridGraph
    mask : ndarray of bool, shape ``graph.shape``, optional
        Keep only edges with both ends in the mask (a region of interest).

    Returns
    -------
    networkx.Graph
        Nodes are (row, col) with attribute ``sink``; edges carry
        ``capacity`` (m²), ``length_m`` and ``family``.

    Raises
    ------
    InputError
        ``mask`` has the wrong shape.
    """
    import networkx as nx

    cols = graph.shape[1]
    keep = np.ones(graph.edge_count, dtype=bool)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != graph.shape:
            msg = f"to_networkx: mask shape {mask.shape} differs from the grid {graph.shape}"
            raise InputError(msg)
        flat = mask.ravel()
        keep = flat[graph.tail] & flat[graph.head]
    g = nx.Graph()
    sink = graph.sink.ravel()
    lengths = graph.length_m
    for t, h, c, ln, f in zip(
        graph.tail[keep].tolist(),
        graph.head[keep].tolist(),
        graph.capacity_m2[keep].tolist(),
        lengths[keep].tolist(),
        graph.family[keep].tolist(),
        strict=True,
    ):
        for v in (t, h):
            if divmod(v, cols) not in g:
                g.add_node(divmod(v, cols), sink=bool(sink[v]))
        g.add_edge(divmod(t, cols), divmod(h, cols), capacity=c, length_m=ln, family=f)
    return g
