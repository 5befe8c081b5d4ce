"""Grid graphs and line-of-sight kernels for :mod:`geocage.reach.fields`.

Two 16-neighbour graphs are built here, both as symmetric
``scipy.sparse.csr_array`` with edge weights in cells (multiply by the cell
size for metres):

* the *corner lattice* (nodes at cell corners) used for the entity's arrival
  field: a move is an edge when its straight segment lies in the union of the
  closed passable cells (see :func:`geocage.reach.fields.entity_arrival_s` for why
  this gives a provable lower bound);
* the *centre graph* (nodes at cell centres) used for vehicle transit: a move
  is an edge when its segment touches no cell that is not known water, not
  even at a corner; :func:`water_graph` keeps it (and its connected
  components) per water mask, so a plan builds it once.

Coordinates in this module are fractional (row, col) grid units: the cell
``(r, c)`` is the square ``[r, r + 1] x [c, c + 1]`` and its centre is
``(r + 0.5, c + 0.5)``.
"""

from __future__ import annotations

import hashlib
import math
import weakref

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

# Worst ratio of the shortest 16-neighbour path to the straight line: the
# widest angle between neighbouring moves is atan(1/2) (between (1, 0) and
# (2, 1)), and a path made of two moves of directions u, v that span the angle
# theta is at most 1 / cos(theta / 2) times the straight line.
GRID_FACTOR_16 = 1.0 / math.cos(math.atan(0.5) / 2.0)

# (d_row, d_col, clauses) for the corner lattice. The node (i, j) is the
# north-west corner of cell (i, j). Each clause is a tuple of cell offsets of
# which at least one must be passable; all clauses must hold. A move along a
# cell edge needs one of the two cells beside it; a diagonal or knight move
# needs every cell whose interior it crosses.
_CORNER_MOVES: tuple[tuple[int, int, tuple[tuple[tuple[int, int], ...], ...]], ...] = (
    (0, 1, (((-1, 0), (0, 0)),)),
    (1, 0, (((0, -1), (0, 0)),)),
    (1, 1, (((0, 0),),)),
    (1, -1, (((0, -1),),)),
    (1, 2, (((0, 0),), ((0, 1),))),
    (1, -2, (((0, -1),), ((0, -2),))),
    (2, 1, (((0, 0),), ((1, 0),))),
    (2, -1, (((0, -1),), ((1, -1),))),
)

# (d_row, d_col, cells) for the centre graph: every cell the closed segment
# between the two centres touches (including cells met only at a corner).
_CENTRE_MOVES: tuple[tuple[int, int, tuple[tuple[int, int], ...]], ...] = (
    (0, 1, ((0, 0), (0, 1))),
    (1, 0, ((0, 0), (1, 0))),
    (1, 1, ((0, 0), (0, 1), (1, 0), (1, 1))),
    (1, -1, ((0, 0), (0, -1), (1, 0), (1, -1))),
    (1, 2, ((0, 0), (0, 1), (1, 1), (1, 2))),
    (1, -2, ((0, 0), (0, -1), (1, -1), (1, -2))),
    (2, 1, ((0, 0), (1, 0), (1, 1), (2, 1))),
    (2, -1, ((0, 0), (1, 0), (1, -1), (2, -1))),
)

_PAD = 2
_ASSEMBLE_BLOCK = 1 << 18  # nodes per block when the CSR arrays are written


def _shifted(padded: np.ndarray, d_row: int, d_col: int, shape: tuple[int, int]) -> np.ndarray:
    """``mask[i + d_row, j + d_col]`` over a node grid of ``shape`` (False outside)."""
    r0, c0 = _PAD + d_row, _PAD + d_col
    return padded[r0 : r0 + shape[0], c0 : c0 + shape[1]]


def _assemble(node_shape: tuple[int, int], edges: list[tuple[int, int, np.ndarray]]) -> sparse.csr_array:
    """Symmetric CSR graph from per-move boolean masks of valid source nodes.

    The CSR arrays are written directly (rows in node order, columns sorted),
    which is several times faster than going through COO for millions of
    edges.
    """
    n_rows, n_cols = node_shape
    slots = []  # (flat offset, weight, valid mask over nodes)
    for d_row, d_col, ok in edges:
        fwd = ok.copy()
        # the far end must be a node too
        if d_row > 0:
            fwd[n_rows - d_row :, :] = False
        if d_col > 0:
            fwd[:, n_cols - d_col :] = False
        elif d_col < 0:
            fwd[:, :-d_col] = False
        # the reverse move is valid at v when the forward one is at v - (d_row, d_col)
        rev = np.zeros_like(fwd)
        rev[d_row:, max(d_col, 0) : n_cols + min(d_col, 0)] = fwd[
            : n_rows - d_row, max(-d_col, 0) : n_cols - max(d_col, 0)
        ]
        weight = math.hypot(d_row, d_col)
        slots.append((d_row * n_cols + d_col, weight, fwd.ravel()))
        slots.append((-(d_row * n_cols + d_col), weight, rev.ravel()))
    slots.sort(key=lambda s: s[0])
    n = n_rows * n_cols
    offsets = np.array([s[0] for s in slots], dtype=np.int64)
    weights = np.array([s[1] for s in slots])
    masks = [s[2] for s in slots]
    del slots
    counts = np.zeros(n, dtype=np.int32)
    for mask in masks:
        counts += mask
    itype = np.int32 if int(counts.sum(dtype=np.int64)) < 2**31 else np.int64
    indptr = np.zeros(n + 1, dtype=itype)
    np.cumsum(counts, out=indptr[1:])
    del counts
    indices = np.empty(int(indptr[-1]), dtype=itype)
    data = np.empty(int(indptr[-1]), dtype=np.float64)
    # a block of nodes at a time: the (nodes, slots) table and np.nonzero of it (two int64
    # arrays of every edge) are never made for the whole graph
    for lo in range(0, n, _ASSEMBLE_BLOCK):
        hi = min(lo + _ASSEMBLE_BLOCK, n)
        node, slot = np.nonzero(np.stack([m[lo:hi] for m in masks], axis=1))
        indices[indptr[lo] : indptr[hi]] = node + lo + offsets[slot]
        data[indptr[lo] : indptr[hi]] = weights[slot]
    return sparse.csr_array((data, indices, indptr), shape=(n, n))


def corner_lattice_graph(passable: np.ndarray) -> sparse.csr_array:
    """16-neighbour graph on the ``(rows + 1) x (cols + 1)`` cell corners of ``passable``.

    An edge joins two corners when the straight segment between them lies in
    the union of the closed passable cells (weights in cell units).
    """
    rows, cols = passable.shape
    padded = np.pad(passable, _PAD, constant_values=False)
    node_shape = (rows + 1, cols + 1)
    edges = []
    for d_row, d_col, clauses in _CORNER_MOVES:
        ok = np.ones(node_shape, dtype=bool)
        for clause in clauses:
            any_cell = np.zeros(node_shape, dtype=bool)
            for a, b in clause:
                any_cell |= _shifted(padded, a, b, node_shape)
            ok &= any_cell
        edges.append((d_row, d_col, ok))
    return _assemble(node_shape, edges)


def centre_graph(water: np.ndarray) -> sparse.csr_array:
    """16-neighbour graph on the cell centres of ``water`` (weights in cell units).

    An edge joins two water cells when every cell the segment between their
    centres touches, corners included, is water.
    """
    padded = np.pad(water, _PAD, constant_values=False)
    shape = water.shape
    edges = []
    for d_row, d_col, cells in _CENTRE_MOVES:
        ok = np.ones(shape, dtype=bool)
        for a, b in cells:
            ok &= _shifted(padded, a, b, shape)
        edges.append((d_row, d_col, ok))
    return _assemble(shape, edges)


GRAPH_KEEP_BYTES = 256e6  # a water graph larger than this is released when only its derivative is used


class WaterGraph:
    """The centre graph of one water mask and, once asked for, its connected components.

    ``build`` (optional) makes the graph again: with it the graph can be
    released (:meth:`release`: its arrays dropped, labels and cache kept) and is
    rebuilt, identically, on the next use of :attr:`graph`. A plan over a
    raster of millions of cells holds a graph of about a gigabyte; the
    planner releases it once no route needs it (memory follows the problem).
    """

    __slots__ = ("__weakref__", "_build", "_graph", "_labels", "cache", "digest")

    def __init__(self, digest: bytes, graph: sparse.csr_array | None, *, build=None) -> None:
        if graph is None and build is None:
            msg = "a WaterGraph needs its graph or a way to build it"
            raise ValueError(msg)
        self.digest = digest
        self._graph = graph
        self._build = build
        self._labels: np.ndarray | None = None
        self.cache: dict = {}  # results that live as long as the graph

    @property
    def graph(self) -> sparse.csr_array:
        """The CSR graph (rebuilt if it was released)."""
        if self._graph is None:
            self._graph = self._build()
        return self._graph

    @property
    def held(self) -> bool:
        """True while the graph's arrays are in memory."""
        return self._graph is not None

    @property
    def nbytes(self) -> int:
        """Memory of the graph's arrays (0 when released)."""
        g = self._graph
        return 0 if g is None else int(g.data.nbytes + g.indices.nbytes + g.indptr.nbytes)

    @property
    def release_ok(self) -> bool:
        """True if the graph can be released (it has a builder)."""
        return self._build is not None

    def release(self) -> bool:
        """Drop the graph's arrays if they can be rebuilt (True if dropped); labels and cache stay."""
        if self._build is None or self._graph is None:
            return False
        self._graph = None
        return True

    @property
    def labels(self) -> np.ndarray:
        """Component label of every node (equal labels: a path joins them; the numbers mean nothing else).

        The graph is symmetric, so its strong components are its components;
        scipy finds those (Tarjan) on the graph itself, where ``directed=False``
        first makes a transposed copy (0.9 GB at 9.6 M cells).
        """
        if self._labels is None:
            _, self._labels = csgraph.connected_components(self.graph, directed=True, connection="strong")
        return self._labels


_GRAPHS: dict[int, tuple[weakref.ref, WaterGraph]] = {}


def water_graph(water: np.ndarray) -> WaterGraph:
    """The 16-neighbour centre graph of ``water``, built once per mask.

    A design-time search routes the fleet on the same terrain many times
    (:func:`geocage.reach.fields.transit_routes`, :func:`geocage.reach.fields.fleet_arrival_s`);
    the graph is kept as long as the mask array lives (a weak reference to
    it, so a terrain's graph goes with the terrain) and rebuilt if the mask
    was changed in place (a digest of its bits is checked on every use).
    It can be released (:meth:`WaterGraph.release`, :func:`forget_water_graph`)
    and is then rebuilt from the mask when next used.
    """
    bits = np.packbits(water).tobytes() + repr(water.shape).encode()
    digest = hashlib.blake2b(bits, digest_size=16).digest()
    key = id(water)
    entry = _GRAPHS.get(key)
    if entry is not None and entry[0]() is water and entry[1].digest == digest:
        return entry[1]
    ref = weakref.ref(water, lambda _ref, key=key: _GRAPHS.pop(key, None))
    built = WaterGraph(digest, centre_graph(water), build=lambda: centre_graph(ref()))
    _GRAPHS[key] = (ref, built)
    return built


def forget_water_graph(water: np.ndarray) -> bool:
    """Drop the kept graph of ``water`` and everything kept with it (True if there was one).

    For a caller that knows no route on this mask follows (the planner, once
    its last transit is routed): the graph, its derived graphs and transit
    fields in its cache go now rather than with the terrain. A later routing
    builds them again.
    """
    entry = _GRAPHS.get(id(water))
    if entry is None or entry[0]() is not water:
        return False
    del _GRAPHS[id(water)]
    # a transit field refers back to its graph: clear the caches so the graphs go now, not at
    # the next cyclic garbage collection (which a plan may not reach before the report)
    found = entry[1]
    for value in list(found.cache.values()):
        for item in value if isinstance(value, tuple) else (value,):
            if isinstance(item, WaterGraph):
                item.cache.clear()
    found.cache.clear()
    return True


LATTICE_CACHE_BYTES = 256e6  # the corner lattice is kept for the next field if it is no larger
_LATTICES: dict[bytes, sparse.csr_array] = {}


def lattice_graph(passable: np.ndarray) -> sparse.csr_array:
    """:func:`corner_lattice_graph` of ``passable``, kept for the next call on the same mask.

    A plan computes the entity's arrival field from two sightings on the same
    terrain (the search, then the capture); the lattice depends on the mask
    only. The last graph is kept (keyed by a digest of the mask's bits) if it
    holds at most :data:`LATTICE_CACHE_BYTES`; a larger one (a raster of
    millions of cells) is rebuilt rather than held through the whole search.
    """
    bits = np.packbits(passable).tobytes() + repr(passable.shape).encode()
    digest = hashlib.blake2b(bits, digest_size=16).digest()
    found = _LATTICES.get(digest)
    if found is not None:
        return found
    graph = corner_lattice_graph(passable)
    _LATTICES.clear()
    if graph.data.nbytes + graph.indices.nbytes + graph.indptr.nbytes <= LATTICE_CACHE_BYTES:
        _LATTICES[digest] = graph
    return graph


def segment_clear(water: np.ndarray, a_rc: np.ndarray, b_rc: np.ndarray, eps: float = 1e-9) -> bool:
    """True if the closed segment a-b (fractional row, col) touches only water cells.

    Every cell the segment meets is found exactly: between two consecutive
    crossings of grid lines the segment stays in one cell, and at a crossing
    it touches the cells of a tiny box around the crossing point (two cells
    on an edge, four at a corner). Points outside the grid are not water.
    """
    a = np.asarray(a_rc, dtype=float)
    b = np.asarray(b_rc, dtype=float)
    d = b - a
    ts = [np.array([0.0, 1.0])]
    for k in range(2):
        if d[k] != 0.0:
            lo, hi = sorted((a[k], b[k]))
            lines = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=float)
            ts.append((lines - a[k]) / d[k])
    t = np.concatenate(ts)
    t = t[(t >= 0.0) & (t <= 1.0)]
    pts = a[None, :] + t[:, None] * d[None, :]
    box = np.array([[-eps, -eps], [-eps, eps], [eps, -eps], [eps, eps]])
    cells = np.floor(pts[:, None, :] + box[None, :, :]).astype(np.int64).reshape(-1, 2)
    rows, cols = water.shape
    r, c = cells[:, 0], cells[:, 1]
    if r.min() < 0 or c.min() < 0 or r.max() >= rows or c.max() >= cols:
        return False
    return bool(water[r, c].all())


def simplify_path(water: np.ndarray, path_rc: np.ndarray, also_clear=None) -> np.ndarray:
    """Shorten a polyline by keeping straight segments that touch only water.

    Greedy string pulling: from each kept vertex, jump to the farthest later
    vertex in direct line of sight, found by doubling then bisection (line of
    sight along a grid path is nearly monotone; every kept segment is checked
    exactly with :func:`segment_clear`, so the result is always valid).
    ``also_clear(a_rc, b_rc)``, if given, must hold too for a shortcut (the
    coastline polygons: a water cell may hold a shore); a step between
    consecutive vertices is always kept.
    """
    clear = segment_clear
    if also_clear is not None:

        def clear(w: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
            return segment_clear(w, a, b) and also_clear(a, b)

    n = len(path_rc)
    keep = [0]
    i = 0
    while i < n - 1:
        if clear(water, path_rc[i], path_rc[-1]):
            keep.append(n - 1)
            break
        step = 1  # i -> i + step is clear, i -> n - 1 is not
        while i + 2 * step < n - 1 and clear(water, path_rc[i], path_rc[i + 2 * step]):
            step *= 2
        lo, hi = i + step, min(i + 2 * step, n - 1)  # lo clear, hi blocked
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if clear(water, path_rc[i], path_rc[mid]):
                lo = mid
            else:
                hi = mid
        keep.append(lo)
        i = lo
    return path_rc[keep]


def walk_predecessors(pred: list[int], node: int) -> np.ndarray:
    """Nodes from ``node`` back to the Dijkstra source (source last)."""
    chain = [node]
    while pred[node] >= 0:
        node = pred[node]
        chain.append(node)
    return np.array(chain, dtype=np.int64)


def densify(xy: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points at most ``step_m`` apart along a polyline, and which are its vertices."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    n_sub = np.maximum(1, np.ceil(seg / step_m).astype(int))
    k = np.repeat(np.arange(len(seg)), n_sub)
    first = np.cumsum(n_sub) - n_sub
    f = (np.arange(k.size) - first[k] + 1) / n_sub[k]
    dense = np.vstack([xy[:1], xy[k] + f[:, None] * (xy[k + 1] - xy[k])])
    vertex = np.concatenate([[True], f == 1.0])
    return dense, vertex
