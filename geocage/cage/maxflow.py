"""Max-flow kernels for :mod:`geocage.cage.cut`: problem reduction and three back ends.

The grid graph is reduced before any solver sees it: every source cell is
merged into one terminal S, every sink cell into T, and only the non-land
cells of the water bodies that hold a source remain as inner vertices. Edges
between an inner vertex and a terminal become terminal capacities (summed);
edges S–T are a constant every cut pays. The reduction takes the edges in
chunks (one edge family at a time) and the solvers consume and free the
chunks as they copy them, so a 2000 x 2000 grid fits in 4 GB.

Back ends (all exact; measured in bench/bench_cut.py):

``ortools``
    OR-tools ``SimpleMaxFlow`` (push-relabel with global relabelling), int64
    capacities. The fastest on these graphs: 3–6× faster than
    Boykov–Kolmogorov with the 16-neighbourhood, whose long augmenting paths
    (sources in the middle, sinks on a distant frame) are its worst case.
    How the arcs are handed over matters as much as the solver (measured at
    500 x 500, 16-neighbourhood): sorted by tail, OR-tools builds its graph
    in half the time (0.12 s instead of 0.25 s), and with the vertices
    numbered in reverse breadth-first order from T, so that the vertices of
    one height are neighbours in memory, its push-relabel takes 0.3 s
    instead of 0.55 s (row-major numbering; a random one takes 2 s); with
    the cells of each breadth-first layer sorted it takes 10–35 % less
    again at 1000 x 1000 and on Kattegat. For a grid graph the arcs are
    laid out in a (slot, vertex) table, one slot per edge family and
    direction, which gives both orders without a sort; it is read out a
    block of vertices at a time.

    Of one ``min_cut`` at 500 x 500 (about 0.6 s of CPU when warm) OR-tools
    takes about 0.46 s (0.055 s to copy the arcs in, 0.12 s to build its
    graph, the rest push-relabel) and the preparation here about 0.15 s.
    The first call in a process used to cost up to 0.35 s more, in the
    kernel: fresh memory is dear on these machines (the first touch of the
    200 MB arc table at 1000 x 1000 takes 0.4 s of system time), so the
    preparation makes no edge-sized temporaries beyond the table (blocks
    of vertices, runs and 65536 indices at a time); the first call now
    costs about 0.05 s more than the later ones (median of 12 processes;
    OR-tools' own arrays, 20 000 more page faults), with spikes of up to
    0.3 s when the machine is busy. Tried and not kept (no gain, or
    slower): a vertex-major table (strided writes, 2–3× slower to fill);
    writing each arc straight into its final place (scattered writes, 0.14
    s instead of 0.10 s); building the table in the solver's numbering
    after the search; one table of (head, capacity) records; handing the
    arcs over in one call instead of blocks (same time); ordering each
    vertex's arcs by head; each layer sorted the other way, in Z order, or
    by angle around the sources (16 % faster at 500 x 500 only); a
    Euclidean distance order instead of the search (slower at 1000 x 1000
    and on Kattegat).
``pymaxflow``
    PyMaxflow's Boykov–Kolmogorov, float capacities.
``scipy``
    ``scipy.sparse.csgraph.maximum_flow`` (Dinic), int32 capacities; 10–50×
    slower, kept as a fallback without optional dependencies.

Integer back ends scale capacities by ``s`` and round. For any cut K the
rounded cost differs from the true one by at most ``|K| / (2 s)``, so the cut
they return costs at most ``(|K*| + |K_opt|) / (2 s)`` more than the true
minimum; :func:`solve_reduced` returns ``s`` so the caller can state the
bound (scipy scales the source capacity to 2**28 for its int32, OR-tools to
2**50). Capacities above twice the source capacity are clipped there: such
an edge is never in a minimal cut (the cut around the sources is cheaper),
so the clip changes nothing.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

BACKENDS = ("auto", "ortools", "pymaxflow", "scipy")
_CHUNK = 4_000_000
_MAX_SLOTS = 64  # arc slots per vertex of the OR-tools arc table (16-neighbourhood: 17)
_ORTOOLS_BLOCK = 1 << 14  # vertices per add_arcs_with_capacity call (arrays of ~1 MB, reused)
_GATHER_BLOCK = 1 << 16  # indices converted to intp at a time (take_blocks, mark_blocks)
LINE_SMOOTHING_CELLS = 1.0  # Gaussian sigma of the cage-line field
LINE_CLAMP = 0.05  # inside cells >= 0.5 + clamp, outside <= 0.5 - clamp
# Peak bytes per undirected inner edge, measured on 2000 x 2000 (bench/bench_cut.py): OR-tools
# stores two arcs per edge, each with a reverse arc, and keeps its input arrays.
ORTOOLS_BYTES_PER_EDGE = 130
ORTOOLS_BUDGET_BYTES = 3.0e9  # the least budget; half the machine's memory if that is more


def ortools_budget_bytes() -> float:
    """Memory OR-tools may take before ``auto`` falls back to PyMaxflow: half the RAM, at least 3 GB.

    A fixed 3 GB sent a 4000 x 4000 4-neighbourhood cut (4.2 GB estimated) to
    PyMaxflow on a 23 GB machine, 1.85x slower than OR-tools (188 s against
    102 s): PyMaxflow is never faster by more than ~10 % on these graphs, so it
    only takes over when OR-tools would not fit.
    """
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        physical = 0
    return max(ORTOOLS_BUDGET_BYTES, 0.5 * float(physical))


@dataclass(slots=True)
class Reduced:
    """A max-flow problem on inner vertices 0..m-1 plus terminals S = m, T = m + 1.

    ``chunks`` holds (tail, head, capacity_m2) arrays of inner–inner edges; a
    solver pops them as it copies them.
    """

    m: int
    cells: np.ndarray  # flat cell index of each inner vertex
    source_m2: np.ndarray
    sink_m2: np.ndarray
    direct_m2: float = 0.0
    edge_count: int = 0
    min_capacity_m2: float = float("inf")
    chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)


class Reducer:
    """Builds a :class:`Reduced` problem from edge chunks."""

    def __init__(self, source: np.ndarray, inner: np.ndarray, shape: tuple[int, int] | None = None) -> None:
        self.shape = (source.size,) if shape is None else shape  # of the cell grid (add_grid)
        self.m = int(inner.sum())
        self.code = np.full(source.size, self.m + 1, dtype=np.int32)  # sink by default
        self.code[source] = self.m
        cells = np.flatnonzero(inner)
        self.code[cells] = np.arange(self.m, dtype=np.int32)
        self.problem = Reduced(self.m, cells, np.zeros(self.m), np.zeros(self.m), chunks=[])

    def add(self, tail: np.ndarray, head: np.ndarray, capacity_m2: np.ndarray) -> None:
        """Add undirected edges (flat cell indices, capacities > 0).

        Only the few edges that touch a terminal are worked on apart (by their indices, not
        with full-size masks): fresh memory is what the first call in a process pays for.
        """
        self._add_coded(take_blocks(self.code, tail), take_blocks(self.code, head), capacity_m2)

    def add_grid(self, tail: tuple[slice, slice], head: tuple[slice, slice], capacity_m2: np.ndarray) -> None:
        """Add one family of grid edges (:func:`~geocage.cage.grid.iter_edge_grids`; capacity 0: no edge).

        The codes of the ends are slices of the code grid, not gathers. Edges
        joining two sources or two sinks are never cut and are left out, so
        the count and the least capacity (of the rounding bound) are over the
        edges a cut can cross.
        """
        code = self.code.reshape(self.shape)
        a, b = code[tail], code[head]
        m = self.m
        keep = capacity_m2 > 0
        keep &= (a < m) | (b < m) | (a != b)
        self._add_coded(a[keep], b[keep], capacity_m2[keep])

    def _add_coded(self, a: np.ndarray, b: np.ndarray, capacity_m2: np.ndarray) -> None:
        m, p = self.m, self.problem
        inner = np.less(a, m)
        inner &= b < m
        p.chunks.append((a[inner], b[inner], capacity_m2[inner]))
        outer = np.flatnonzero(~inner)
        del inner
        p.edge_count += int(capacity_m2.size)
        if capacity_m2.size:
            p.min_capacity_m2 = min(p.min_capacity_m2, float(capacity_m2.min()))
        a, b, capacity_m2 = a[outer], b[outer], capacity_m2[outer]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        for terminal, acc in ((m, p.source_m2), (m + 1, p.sink_m2)):
            sel = (lo < m) & (hi == terminal)
            acc += np.bincount(lo[sel], weights=capacity_m2[sel], minlength=m)
        p.direct_m2 += float(capacity_m2[(lo == m) & (hi == m + 1)].sum())


def take_blocks(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[index]`` for a long int32 ``index``, converted to intp a block at a time.

    numpy gathers with int32 indices half as fast as with intp ones, and ``np.take``
    converts the whole index first (a temporary twice its size).
    """
    out = np.empty(index.shape, dtype=values.dtype)
    for start in range(0, index.size, _GATHER_BLOCK):
        stop = start + _GATHER_BLOCK
        np.take(values, index[start:stop], out=out[start:stop])
    return out


def mark_blocks(mask: np.ndarray, index: np.ndarray) -> None:
    """``mask[index] = True`` for a long int32 ``index``, converted to intp a block at a time.

    numpy scatters with int32 indices half as fast as with intp ones.
    """
    for start in range(0, index.size, _GATHER_BLOCK):
        mask[index[start : start + _GATHER_BLOCK].astype(np.intp)] = True


def crossing_edges(inside: np.ndarray, tail: np.ndarray, head: np.ndarray) -> np.ndarray:
    """Indices of the edges with one end inside, a block at a time (no edge-sized masks)."""
    found = []
    for start in range(0, tail.size, _GATHER_BLOCK):
        stop = start + _GATHER_BLOCK
        found.append(np.flatnonzero(inside.take(tail[start:stop]) != inside.take(head[start:stop])) + start)
    return np.concatenate(found) if found else np.zeros(0, dtype=np.intp)


def reduce_problem(
    tail: np.ndarray, head: np.ndarray, capacity_m2: np.ndarray, source: np.ndarray, inner: np.ndarray
) -> Reduced:
    """Merge sources and sinks into terminals and keep the inner vertices only.

    Parameters
    ----------
    tail, head, capacity_m2 : ndarray
        Undirected edges of the grid graph (flat cell indices).
    source : ndarray of bool, flat
        Source cells.
    inner : ndarray of bool, flat
        Cells kept as inner vertices (not sources). Every other cell that is
        not a source is treated as a sink.
    """
    reducer = Reducer(source, inner & ~source)
    for start in range(0, max(tail.size, 1), _CHUNK):
        stop = start + _CHUNK
        reducer.add(tail[start:stop], head[start:stop], capacity_m2[start:stop])
    return reducer.problem


def available_backend(name: str, edge_count: int = 0) -> str:
    """Resolve ``auto`` to the best installed back end for a problem size.

    OR-tools is the fastest, but above :func:`ortools_budget_bytes` of estimated
    memory PyMaxflow (half the memory per edge) takes over when installed.
    """
    if name != "auto":
        return name
    has_ortools = importlib.util.find_spec("ortools") is not None
    has_bk = importlib.util.find_spec("maxflow") is not None
    if has_ortools and (edge_count * ORTOOLS_BYTES_PER_EDGE <= ortools_budget_bytes() or not has_bk):
        return "ortools"
    return "pymaxflow" if has_bk else "scipy"


def inner_edge_count(problem: Reduced) -> int:
    """Number of inner–inner edges still held in the chunks."""
    return sum(chunk[0].size for chunk in problem.chunks)


def solve_reduced(problem: Reduced, backend: str) -> tuple[np.ndarray, float, float]:
    """Solve a reduced problem, consuming its edge chunks.

    Returns
    -------
    source_side : ndarray of bool, shape (m,)
        Inner vertices on the source side of a minimum cut.
    flow_m2 : float
        Max-flow value (without the constant S–T part), in m².
    scale : float
        Capacity scale ``s`` of an integer back end (units per m²); ``inf``
        for a float back end.
    """
    if problem.m == 0 or not np.any(problem.source_m2 > 0):
        problem.chunks.clear()
        return np.zeros(problem.m, dtype=bool), 0.0, float("inf")
    if backend == "pymaxflow":
        return _solve_pymaxflow(problem)
    if backend == "ortools":
        return _solve_ortools(problem)
    return _solve_scipy(problem)


def _quantize(values: np.ndarray, scale: float, limit: float, dtype) -> np.ndarray:
    """round(values * scale), clipped at ``limit``, with one temporary."""
    out = np.multiply(values, scale)
    np.rint(out, out=out)
    np.minimum(out, limit, out=out)
    return out.astype(dtype)


def _terminal_arcs(problem: Reduced, scale: float, limit: float, dtype):
    m = problem.m
    s_nodes = np.flatnonzero(problem.source_m2 > 0).astype(np.int32)
    t_nodes = np.flatnonzero(problem.sink_m2 > 0).astype(np.int32)
    tails = np.concatenate([np.full(s_nodes.size, m, np.int32), t_nodes])
    heads = np.concatenate([s_nodes, np.full(t_nodes.size, m + 1, np.int32)])
    caps = np.concatenate(
        [
            _quantize(problem.source_m2[s_nodes], scale, limit, dtype),
            _quantize(problem.sink_m2[t_nodes], scale, limit, dtype),
        ]
    )
    return tails, heads, caps


def _solve_ortools(problem: Reduced) -> tuple[np.ndarray, float, float]:
    from ortools.graph.python import max_flow

    m = problem.m
    total = 2.0**50
    scale = total / float(problem.source_m2.sum())
    solver = max_flow.SimpleMaxFlow()
    rank = _add_ortools_arcs(solver, problem, scale, 2 * total)
    # A block with no arc into T would leave T out of OR-tools' graph, and its source side comes back
    # empty (every vertex on the sink side, a cut far above the flow): a zero arc T -> S keeps both.
    solver.add_arc_with_capacity(m + 1, m, 0)
    status = solver.solve(m, m + 1)
    if status != solver.OPTIMAL:  # pragma: no cover - overflow is excluded by the scaling
        msg = f"OR-tools max flow ended with status {status}"
        raise RuntimeError(msg)
    side = np.zeros(m + 2, dtype=bool)
    side[np.asarray(solver.get_source_side_min_cut(), dtype=np.int64)] = True
    return side[rank[:m]], solver.optimal_flow() / scale, scale


def _add_ortools_arcs(solver, problem: Reduced, scale: float, limit: float) -> np.ndarray:
    """Give OR-tools every arc of a reduced problem, sorted by tail; consumes the chunks.

    OR-tools builds its graph about twice as fast from arcs sorted by tail, and its
    push-relabel runs 20–40 % faster when the vertices are numbered in reverse breadth-first
    order from T (bench/bench_cut.py), so the vertices are renumbered so. The arcs are laid
    out in (slots, m) tables (:func:`_arc_table`) and read out in the new numbering, a
    block of vertices at a time (:func:`_ranked_blocks`). Returns ``rank``, the
    solver's number of each vertex (S and T keep m and m + 1).
    """
    m = problem.m
    runs = _slot_runs(problem.chunks)
    if runs is None:  # not a grid graph: sorted, not renumbered
        solver.add_arcs_with_capacity(*_tail_sorted_arcs(problem, scale, limit))
        return np.arange(m + 2, dtype=np.int32)
    head, cap = _arc_table(problem, runs, scale, limit)
    order = _sink_bfs_order(head[1:], np.flatnonzero(problem.sink_m2 > 0))
    rank = np.empty(m + 2, dtype=np.int32)
    rank[order] = np.arange(m, dtype=np.int32)
    rank[m:] = (m, m + 1)
    for tails, heads, caps in _ranked_blocks(head, cap, order, rank):
        solver.add_arcs_with_capacity(tails, heads, caps)
    del head, cap
    s_nodes = np.flatnonzero(problem.source_m2 > 0)
    s_nodes = s_nodes[np.argsort(rank[s_nodes])]
    solver.add_arcs_with_capacity(
        np.full(s_nodes.size, m, np.int32),
        rank[s_nodes],
        _quantize(problem.source_m2[s_nodes], scale, limit, np.int64),
    )
    return rank


def _slot_runs(chunks: list) -> list[list[slice]] | None:
    """Split each chunk's tails, then its heads, into strictly increasing runs (grid families).

    No two arcs of a run share a tail, so each run fills one slot of the vertices' arc
    tables. None if that takes more than ``_MAX_SLOTS`` slots (not a grid graph).
    """
    runs, slots = [], 1
    for tail, head, _ in chunks:
        for x in (tail, head):
            cuts = np.flatnonzero(x[1:] <= x[:-1]) + 1
            slots += cuts.size + 1
            if slots > _MAX_SLOTS:
                return None
            bounds = [0, *cuts.tolist(), x.size]
            runs.append([slice(a, b) for a, b in itertools.pairwise(bounds) if b > a])
    return runs


def _arc_table(
    problem: Reduced, runs: list[list[slice]], scale: float, limit: float
) -> tuple[np.ndarray, np.ndarray]:
    """The inner vertices' arcs as (slots, m) tables of heads and integer capacities.

    Row 0 holds the arcs to T; an empty entry is an arc of capacity 0 to T. Slot-major, so
    that each run fills its row in increasing order (a vertex-major table, written with a
    stride, takes 2–3× longer). The capacities are rounded run by run through one small
    buffer, without chunk-sized temporaries. Consumes the chunks.
    """
    m = problem.m
    slots = 1 + sum(len(r) for r in runs)
    head = np.full((slots, m), m + 1, dtype=np.int32)
    cap = np.zeros((slots, m), dtype=np.int64)
    cap[0] = _quantize(problem.sink_m2, scale, limit, np.int64)
    buf = np.empty(max((r.stop - r.start for found in runs for r in found), default=0))
    slot = 1
    for fwd, rev in zip(runs[::2], runs[1::2], strict=True):
        tail, other, capacity = problem.chunks.pop(0)
        for x, y, found in ((tail, other, fwd), (other, tail, rev)):
            for run in found:
                q = buf[: run.stop - run.start]
                np.multiply(capacity[run], scale, out=q)
                np.rint(q, out=q)
                np.minimum(q, limit, out=q)
                head[slot, x[run]] = y[run]
                cap[slot, x[run]] = q  # integral floats below 2**53: exact
                slot += 1
        del tail, other, capacity
    return head, cap


def _ranked_blocks(head: np.ndarray, cap: np.ndarray, order: np.ndarray, rank: np.ndarray):
    """Yield (tails, heads, capacities) of the table's arcs in the solver's numbering, by tail.

    A block of vertices at a time, in ``order``, leaving out empty slots: the arrays
    OR-tools copies stay small and are reused, instead of permuted copies of the whole
    tables (int32, int32, int64 and contiguous: OR-tools takes them without a copy).
    """
    m = head.shape[1]
    for start in range(0, m, _ORTOOLS_BLOCK):
        stop = min(start + _ORTOOLS_BLOCK, m)
        columns = order[start:stop]
        block_cap = np.take(cap, columns, axis=1).T  # (block, slots)
        valid = block_cap > 0  # empty slots (and edges that round to 0) carry nothing
        tails = np.repeat(np.arange(start, stop, dtype=np.int32), np.count_nonzero(valid, axis=1))
        yield tails, np.take(rank, np.take(head, columns, axis=1).T[valid]), block_cap[valid]


def _sink_bfs_order(head: np.ndarray, t_nodes: np.ndarray) -> np.ndarray:
    """Inner vertices in reverse breadth-first order from T, then those T does not reach.

    Each layer (vertices at one distance from T) is sorted, so neighbours in the grid stay
    neighbours in memory within a layer too: OR-tools' push-relabel then takes 10–35 % less
    time than with the layers in discovery order at 1000 x 1000 and on Kattegat, about 4 %
    less at 500 x 500 (16-neighbourhood). ``head`` is the head table of :func:`_arc_table`
    without its row of arcs to T; one vectorised step per layer.
    """
    m = head.shape[1]
    seen = np.zeros(m + 2, dtype=bool)
    seen[m:] = True  # S and T
    seen[t_nodes] = True
    claim = np.zeros(m, dtype=np.intp)
    layers, frontier = [t_nodes], t_nodes
    while frontier.size:
        found = head[:, frontier].ravel().astype(np.intp)  # indexes four times: intp is faster
        found = found[~seen[found]]
        where = np.arange(found.size)
        claim[found] = where  # keep one copy of each vertex: the last writer
        found = np.sort(found[claim[found] == where])
        seen[found] = True
        layers.append(found)
        frontier = found
    order = np.concatenate(layers)[::-1]
    if order.size == m:
        return order
    return np.concatenate([order, np.flatnonzero(~seen[:m])])


def _tail_sorted_arcs(problem: Reduced, scale: float, limit: float):
    """Every arc (both directions of each edge, then the terminal arcs) sorted by tail."""
    tails, heads, caps = [], [], []
    while problem.chunks:
        tail, head, capacity = problem.chunks.pop()
        cap = _quantize(capacity, scale, limit, np.int64)
        tails += [tail, head]
        heads += [head, tail]
        caps += [cap, cap]
    t_tails, t_heads, t_caps = _terminal_arcs(problem, scale, limit, np.int64)
    tail = np.concatenate([*tails, t_tails])
    order = np.argsort(tail, kind="stable")
    return tail[order], np.concatenate([*heads, t_heads])[order], np.concatenate([*caps, t_caps])[order]


def _solve_pymaxflow(problem: Reduced) -> tuple[np.ndarray, float, float]:
    import maxflow

    graph = maxflow.GraphFloat(problem.m, inner_edge_count(problem))
    nodes = graph.add_grid_nodes((problem.m,))
    while problem.chunks:
        tail, head, capacity = problem.chunks.pop()
        graph.add_edges(tail, head, capacity, capacity)
        del tail, head, capacity
    graph.add_grid_tedges(nodes, problem.source_m2, problem.sink_m2)
    flow = graph.maxflow()
    return ~graph.get_grid_segments(nodes), float(flow), float("inf")


def _solve_scipy(problem: Reduced) -> tuple[np.ndarray, float, float]:
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    total = 2.0**28
    scale = total / float(problem.source_m2.sum())
    tails, heads, caps = [], [], []
    while problem.chunks:
        tail, head, capacity = problem.chunks.pop()
        cap = _quantize(capacity, scale, 2 * total, np.int32)
        tails += [tail, head]
        heads += [head, tail]
        caps += [cap, cap]
    t_tails, t_heads, t_caps = _terminal_arcs(problem, scale, 2 * total, np.int32)
    size = problem.m + 2
    matrix = sp.csr_array(
        (
            np.concatenate([*caps, t_caps]),
            (np.concatenate([*tails, t_tails]), np.concatenate([*heads, t_heads])),
        ),
        shape=(size, size),
    )
    matrix.sum_duplicates()
    result = maximum_flow(matrix, problem.m, problem.m + 1, method="dinic")
    residual = (matrix - result.flow).tocsr()
    residual.data = (residual.data > 0).astype(np.int8)
    residual.eliminate_zeros()
    reached = breadth_first_order(residual, problem.m, directed=True, return_predecessors=False)
    side = np.zeros(size, dtype=bool)
    side[reached] = True
    return side[: problem.m], result.flow_value / scale, scale


def line_field(land: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Smoothed inside indicator whose 0.5 contour follows the cut (see the module notes)."""
    wet = ~land
    d_in = ndimage.distance_transform_edt(~(inside & wet))
    d_out = ndimage.distance_transform_edt(~(~inside & wet))
    side = np.where(wet, inside, d_in < d_out)  # land joins the side of its nearest water
    sharp = side.astype(float)
    smooth = ndimage.gaussian_filter(sharp, LINE_SMOOTHING_CELLS, mode="nearest")
    smooth = np.where(side, np.maximum(smooth, 0.5 + LINE_CLAMP), np.minimum(smooth, 0.5 - LINE_CLAMP))
    # Features one cell thin would vanish under the blur: keep them sharp. The thickness of a
    # cell's side is the largest distance to the other side within its 3 x 3 neighbourhood.
    depth_in = np.where(side, ndimage.distance_transform_edt(side), 0.0)
    depth_out = np.where(side, 0.0, ndimage.distance_transform_edt(~side))
    thickness = np.where(
        side, ndimage.grey_dilation(depth_in, size=3), ndimage.grey_dilation(depth_out, size=3)
    )
    weight = np.clip(thickness - 1.0, 0.0, 1.0)
    field = weight * smooth + (1.0 - weight) * sharp
    # Land as far from water inside as outside: just above 0.5, so the line crosses it there.
    return np.where(land & (d_in == d_out), 0.5 + LINE_CLAMP / 5, field)
