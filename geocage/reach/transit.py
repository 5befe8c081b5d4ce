"""The fleet's transit field: shortest grid paths from the vehicle starts, built once per plan.

A design-time search routes the same fleet to new stations at every
evaluation; the starts and the water do not change. :class:`TransitField`
runs Dijkstra (``scipy.sparse.csgraph.dijkstra``) once from each distinct
start cell on the 16-neighbour centre graph of
:func:`geocage.reach.kernels.water_graph`, keeps each start's predecessor
tree in compact form (the reached cells and, for each, the position of its
predecessor), and answers :meth:`TransitField.grid_paths` for any targets by
walking the trees back, all pairs at once. Each Dijkstra is bounded by a
distance limit: just past the farthest target asked for so far (from a
straight-line lower bound), doubled when a later request needs more, so the
memory follows the area the fleet can be routed over, not the raster.

Exactness: scipy's Dijkstra with ``limit`` settles the nodes within the limit
in the same order and with the same predecessors as without it (ties are
broken the same way: the nodes beyond the limit are never queued;
tests/test_perf_transit.py checks it against unlimited runs on a synthetic
grid and on Kattegat), so the paths are those of a whole-grid Dijkstra.

:func:`field_for` keeps one field per (water mask, start cells), alive as
long as the mask array (a weak reference, like the graph itself).
:func:`geocage.reach.fields.transit_routes` uses it whenever the fleet has at
most :data:`FIELD_MAX_STARTS` distinct start cells; with more starts (a
fleet of thousands) it runs a bounded Dijkstra from the targets instead
(:func:`target_paths`), which costs per call what the targets need.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from geocage.reach.kernels import WaterGraph

__all__ = ["FIELD_MAX_STARTS", "TransitField", "field_for", "target_paths"]

FIELD_MAX_STARTS = 64  # above this many distinct start cells, Dijkstra runs from the targets
_SLACK = 1.25  # first limit: this times the straight-line distance (cells), plus _PAD_CELLS
_PAD_CELLS = 8.0
_WALK_PAIRS = 1 << 15  # (start, target) pairs walked back at a time


def _limit_for(rc_from: np.ndarray, rc_to: np.ndarray) -> float:
    """First distance limit (cells) for Dijkstra from ``rc_from`` cells to reach every ``rc_to`` cell."""
    if rc_to.size == 0:
        return _PAD_CELLS
    far = float(np.max(np.hypot(rc_to[:, 0] - rc_from[0], rc_to[:, 1] - rc_from[1])))
    return _SLACK * far + _PAD_CELLS


class _Tree:
    """One start's bounded shortest-path tree: reached cells (sorted), predecessor positions, limit."""

    __slots__ = ("cells", "limit", "pred")

    def __init__(self, graph: WaterGraph, source: int, limit: float) -> None:
        dist, pred = csgraph.dijkstra(
            graph.graph, directed=True, indices=source, return_predecessors=True, limit=limit
        )
        cells = np.flatnonzero(np.isfinite(dist))
        del dist
        back = pred[cells]
        del pred
        pos = np.searchsorted(cells, back).astype(np.int32)
        pos[back < 0] = -1
        # node numbers fit int32 below 2**31 cells: 8 bytes a reached cell with its predecessor, not 12
        self.cells = cells.astype(np.int32 if graph.graph.shape[0] < 2**31 else np.int64)
        self.pred = pos
        self.limit = limit

    def find(self, targets: np.ndarray) -> np.ndarray:
        """Position of each target cell in the tree, -1 if not reached."""
        targets = np.asarray(targets, dtype=np.int64)
        if self.cells.dtype == np.int32:  # searched in the tree's own type (no int64 copy of the tree)
            inside = (targets >= 0) & (targets < 2**31)
            targets = np.where(inside, targets, -1).astype(np.int32)
        pos = np.searchsorted(self.cells, targets)
        pos = np.minimum(pos, self.cells.size - 1)
        return np.where(self.cells[pos] == targets, pos, -1)


class TransitField:
    """Shortest grid paths from each distinct vehicle start cell, for any targets.

    Parameters
    ----------
    graph : WaterGraph
        The centre graph of the terrain's known water (``water_graph(terrain.water)``).
    n_cols : int
        Columns of the grid (cell (r, c) is node ``r * n_cols + c``).
    start_cells : sequence of (row, col)
        The vehicles' start cells, in vehicle order (repeats allowed).

    Notes
    -----
    Built lazily: a start's tree is computed on the first request and grown
    (recomputed with a doubled limit) when a target of its water body lies
    beyond it. The planner can keep one field for a whole design-time search;
    :func:`field_for` does that for :func:`geocage.reach.fields.transit_routes`.
    """

    def __init__(self, graph: WaterGraph, n_cols: int, start_cells) -> None:
        self.graph = graph
        self.n_cols = int(n_cols)
        self.start_idx = np.array([r * n_cols + c for r, c in start_cells], dtype=np.int64)
        self.sources = np.unique(self.start_idx)
        self._trees: dict[int, _Tree] = {}

    @property
    def nbytes(self) -> int:
        """Memory held by the trees (bytes)."""
        return sum(t.cells.nbytes + t.pred.nbytes for t in self._trees.values())

    def _tree(self, source: int, targets: np.ndarray) -> _Tree:
        """The tree of ``source``, grown until it reaches every target of its water body."""
        labels = self.graph.labels
        wanted = targets[labels[targets] == labels[source]]
        rc = np.column_stack([wanted // self.n_cols, wanted % self.n_cols]).astype(float)
        need = _limit_for(np.array([source // self.n_cols, source % self.n_cols], float), rc)
        tree = self._trees.get(source)
        if tree is None or (tree.limit < need and (tree.find(wanted) < 0).any()):
            limit = need if tree is None else max(need, 2.0 * tree.limit)
            tree = _Tree(self.graph, source, limit)
        while (tree.find(wanted) < 0).any():
            tree = _Tree(self.graph, source, 2.0 * tree.limit)
        self._trees[source] = tree
        return tree

    def walk(self, source: int, ends: np.ndarray) -> list[np.ndarray | None]:
        """Cell paths from the tree of ``source`` (one of :attr:`sources`) to each of ``ends``, root first."""
        ends = np.asarray(ends, dtype=np.int64)
        tree = self._tree(int(source), ends)
        return _walk(tree.cells, tree.pred, tree.find(ends))

    def walk_from_starts(self, vehicles: np.ndarray, target: int) -> list[np.ndarray | None]:
        """Cell paths start -> ``target`` (a node) of the given vehicles (indices into the starts)."""
        vehicles = np.asarray(vehicles, dtype=np.int64)
        out: list[np.ndarray | None] = [None] * vehicles.size
        goal = np.array([target], dtype=np.int64)
        cells = self.start_idx[vehicles]
        for source in np.unique(cells).tolist():
            path = self.walk(source, goal)[0]
            for k in np.flatnonzero(cells == source).tolist():
                out[k] = path
        return out

    def grid_paths(self, target_cells) -> list[list[np.ndarray | None]]:
        """Cell-index paths ``[i][j]`` from vehicle i's start to target j (None if unreachable)."""
        t_idx = np.array([r * self.n_cols + c for r, c in target_cells], dtype=np.int64)
        paths: dict[int, list[np.ndarray | None]] = {}
        for source in self.sources.tolist():
            tree = self._tree(source, t_idx)
            paths[source] = _walk(tree.cells, tree.pred, tree.find(t_idx))
        return [paths[int(s)] for s in self.start_idx]


def _walk(cells: np.ndarray, pred: np.ndarray, ends: np.ndarray) -> list[np.ndarray | None]:
    """Cell paths from the tree's root to each end position (None for -1), all walked back at once."""
    out: list[np.ndarray | None] = [None] * ends.size
    for lo in range(0, ends.size, _WALK_PAIRS):
        block = ends[lo : lo + _WALK_PAIRS]
        live = np.flatnonzero(block >= 0)
        if live.size == 0:
            continue
        steps = [block[live]]
        cur = steps[0]
        while True:
            nxt = np.where(cur >= 0, pred[np.maximum(cur, 0)], -1)
            if (nxt < 0).all():
                break
            steps.append(nxt)
            cur = nxt
        table = np.stack(steps)  # (path length, pairs): end first, root last, -1 after the root
        lengths = (table >= 0).sum(axis=0)
        for k, j in enumerate(live.tolist()):
            out[lo + j] = cells[table[: lengths[k], k][::-1]].astype(np.int64)
    return out


def target_paths(graph: WaterGraph, n_cols: int, start_cells, target_cells) -> list[list[np.ndarray | None]]:
    """Cell-index paths ``[i][j]`` start -> target, by a bounded Dijkstra from each distinct target.

    For fleets with many starts: each target's tree reaches just past its
    farthest start of the same water body (limit doubled until it does), and
    the paths are walked back from the starts, reversed.
    """
    s_idx = np.array([r * n_cols + c for r, c in start_cells], dtype=np.int64)
    t_idx = np.array([r * n_cols + c for r, c in target_cells], dtype=np.int64)
    field = TransitField(graph, n_cols, [divmod(int(t), n_cols) for t in t_idx])
    rows: dict[int, list[np.ndarray | None]] = {}
    for target in field.sources.tolist():
        tree = field._tree(target, s_idx)
        rows[target] = _walk(tree.cells, tree.pred, tree.find(s_idx))
    out = []
    for i in range(s_idx.size):
        row = []
        for t in t_idx.tolist():
            p = rows[t][i]
            row.append(None if p is None else p[::-1])
        out.append(row)
    return out


_FIELDS_PER_GRAPH = 4  # start sets kept per water graph (a replan routes from new positions)


def field_for(graph: WaterGraph, n_cols: int, start_cells) -> TransitField:
    """The :class:`TransitField` of these start cells on this graph, built once and kept with the graph.

    The last :data:`_FIELDS_PER_GRAPH` start sets are kept (least recently used
    dropped), so a design-time search, which routes the same starts at every
    evaluation, builds each start's tree once.
    """
    key = np.array([r * n_cols + c for r, c in start_cells], dtype=np.int64).tobytes() + repr(n_cols).encode()
    fields = graph.cache.setdefault("transit_fields", {})
    found = fields.pop(key, None)
    if found is None:
        found = TransitField(graph, n_cols, start_cells)
    fields[key] = found  # most recent last
    while len(fields) > _FIELDS_PER_GRAPH:
        fields.pop(next(iter(fields)))
    return found
