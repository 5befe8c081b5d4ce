"""Max-flow kernels for :mod:`geocage.cut`: problem reduction and three back ends.

The grid graph is reduced before any solver sees it: every source cell is
merged into one terminal S, every sink cell into T, and only the non-land
cells of the water bodies that hold a source remain as inner vertices. Edges
between an inner vertex and a terminal become terminal capacities (summed);
edges S–T are a constant every cut pays.

Back ends (all exact; measured in bench/bench_cut.py):

``ortools``
    OR-tools ``SimpleMaxFlow`` (push-relabel with global relabelling), int64
    capacities. The fastest on these graphs, 3–6× faster than
    Boykov–Kolmogorov with the 16-neighbourhood, whose long augmenting paths
    (sources in the middle, sinks on the frame) are its worst case.
``pymaxflow``
    PyMaxflow's Boykov–Kolmogorov, float capacities.
``scipy``
    ``scipy.sparse.csgraph.maximum_flow`` (Dinic), int32 capacities; 10–50×
    slower, kept as a fallback without optional dependencies.

Integer back ends scale capacities by ``s`` and round. For any cut K the
rounded cost differs from the true one by at most ``|K| / (2 s)``, so the cut
they return costs at most ``(|K*| + |K_opt|) / (2 s)`` more than the true
minimum; :func:`solve_reduced` returns ``s`` so the caller can state the
bound (scipy keeps 2**28 for the source capacity, OR-tools 2**50).
Capacities above twice the source capacity are clipped there: such an edge
is never in a minimal cut (the cut around the sources is cheaper), so the
clip changes nothing.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import numpy as np

BACKENDS = ("auto", "ortools", "pymaxflow", "scipy")


@dataclass(frozen=True, slots=True)
class Reduced:
    """A max-flow problem on inner vertices 0..m-1 plus terminals S = m, T = m + 1."""

    m: int
    tail: np.ndarray
    head: np.ndarray
    capacity_m2: np.ndarray
    source_m2: np.ndarray
    sink_m2: np.ndarray
    direct_m2: float
    cells: np.ndarray  # flat cell index of each inner vertex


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
        Cells kept as inner vertices (neither source nor sink). Every other
        cell that is not a source is treated as a sink.
    """
    n = source.size
    m = int(inner.sum())
    code = np.full(n, m + 1, dtype=np.int32)  # sink by default
    code[source] = m
    cells = np.flatnonzero(inner)
    code[cells] = np.arange(m, dtype=np.int32)
    a, b = code[tail], code[head]
    keep = (a < m) & (b < m)
    term_s = ((a == m) & (b < m)) | ((b == m) & (a < m))
    term_t = ((a == m + 1) & (b < m)) | ((b == m + 1) & (a < m))
    other = np.minimum(a, b)
    source_m2 = np.bincount(other[term_s], weights=capacity_m2[term_s], minlength=m)
    sink_m2 = np.bincount(other[term_t], weights=capacity_m2[term_t], minlength=m)
    direct = float(capacity_m2[((a == m) & (b == m + 1)) | ((a == m + 1) & (b == m))].sum())
    return Reduced(m, a[keep], b[keep], capacity_m2[keep], source_m2, sink_m2, direct, cells)


def available_backend(name: str) -> str:
    """Resolve ``auto`` to the best installed back end."""
    if name != "auto":
        return name
    for candidate, module in (("ortools", "ortools"), ("pymaxflow", "maxflow")):
        if importlib.util.find_spec(module) is not None:
            return candidate
    return "scipy"


def solve_reduced(problem: Reduced, backend: str) -> tuple[np.ndarray, float, float]:
    """Solve a reduced problem.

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
        return np.zeros(problem.m, dtype=bool), 0.0, float("inf")
    if backend == "pymaxflow":
        return _solve_pymaxflow(problem)
    if backend == "ortools":
        return _solve_ortools(problem)
    return _solve_scipy(problem)


def _scaled(problem: Reduced, total_int: float, dtype) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Scale factor and rounded capacities (n-links, source and sink t-links)."""
    source_total = float(problem.source_m2.sum())
    scale = total_int / source_total
    limit = 2.0 * total_int

    def q(values: np.ndarray) -> np.ndarray:
        return np.minimum(np.rint(values * scale), limit).astype(dtype)

    return scale, q(problem.capacity_m2), q(problem.source_m2), q(problem.sink_m2)


def _arcs(problem: Reduced, cap, src, snk):
    """Directed arcs (both directions of every n-link, then t-links)."""
    m = problem.m
    s_nodes = np.flatnonzero(src > 0).astype(np.int32)
    t_nodes = np.flatnonzero(snk > 0).astype(np.int32)
    tails = np.concatenate([problem.tail, problem.head, np.full(s_nodes.size, m, np.int32), t_nodes])
    heads = np.concatenate([problem.head, problem.tail, s_nodes, np.full(t_nodes.size, m + 1, np.int32)])
    caps = np.concatenate([cap, cap, src[s_nodes], snk[t_nodes]])
    return tails, heads, caps


def _solve_ortools(problem: Reduced) -> tuple[np.ndarray, float, float]:
    from ortools.graph.python import max_flow

    scale, cap, src, snk = _scaled(problem, 2.0**50, np.int64)
    tails, heads, caps = _arcs(problem, cap, src, snk)
    solver = max_flow.SimpleMaxFlow()
    solver.add_arcs_with_capacity(tails, heads, caps)
    del tails, heads, caps
    status = solver.solve(problem.m, problem.m + 1)
    if status != solver.OPTIMAL:  # pragma: no cover - overflow is excluded by the scaling
        msg = f"OR-tools max flow ended with status {status}"
        raise RuntimeError(msg)
    side = np.zeros(problem.m + 2, dtype=bool)
    side[np.asarray(solver.get_source_side_min_cut(), dtype=np.int64)] = True
    return side[: problem.m], solver.optimal_flow() / scale, scale


def _solve_pymaxflow(problem: Reduced) -> tuple[np.ndarray, float, float]:
    import maxflow

    graph = maxflow.GraphFloat(problem.m, problem.tail.size)
    nodes = graph.add_grid_nodes((problem.m,))
    graph.add_edges(problem.tail, problem.head, problem.capacity_m2, problem.capacity_m2)
    graph.add_grid_tedges(nodes, problem.source_m2, problem.sink_m2)
    flow = graph.maxflow()
    return ~graph.get_grid_segments(nodes), float(flow), float("inf")


def _solve_scipy(problem: Reduced) -> tuple[np.ndarray, float, float]:
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    scale, cap, src, snk = _scaled(problem, 2.0**28, np.int32)
    tails, heads, caps = _arcs(problem, cap, src, snk)
    size = problem.m + 2
    matrix = sp.csr_array((caps, (tails, heads)), shape=(size, size))
    matrix.sum_duplicates()
    result = maximum_flow(matrix, problem.m, problem.m + 1, method="dinic")
    residual = (matrix - result.flow).tocsr()
    residual.data = (residual.data > 0).astype(np.int8)
    residual.eliminate_zeros()
    reached = breadth_first_order(residual, problem.m, directed=True, return_predecessors=False)
    side = np.zeros(size, dtype=bool)
    side[reached] = True
    return side[: problem.m], result.flow_value / scale, scale
