"""Containing cage: the minimum cut of the wall-area grid graph, traced as lines.

Özkahraman & Ögren, "Finding Non-Shrinkable Cages" (Algorithm 2): a vertical
wall from the surface to the seabed around the contaminated set, of least
area, resting on islands and coasts for free. On the grid graph of
:mod:`geocage.cage.grid` the sources are the contaminated cells and the sinks are
the non-land cells of the map frame and every unknown cell; the minimum s–t
cut is the cage. Its source side is ``Cage.inside``.

Max-flow back end
-----------------
Measured on the same graphs (bench/bench_cut.py, CPU seconds, 2 shared
cores; synthetic seabed with islands, contaminated disc in the middle, frame
as sink). The OR-tools column is the whole :func:`min_cut` with it (the
first call in a process; 2000 x 2000 with the 16-neighbourhood: the whole
streamed ``solve_cage`` with ``backend="ortools"``):

============  =====  =========  ========  =========  =========
grid          nbhd   edges      OR-tools  PyMaxflow  scipy
============  =====  =========  ========  =========  =========
500 x 500     16     1.9 M      0.65 s    2.9 s      -
1000 x 1000   16     7.7 M      3.7 s     19 s       ~80 s
1000 x 1000   4      1.9 M      1.1 s     1.8 s      ~200 s
2000 x 2000   4      7.8 M      7.2 s     6.6 s      -
2000 x 2000   16     31 M       23 s      102 s      -
Kattegat      16     2.2 M      0.9 s     2.8–5.7 s  8–14 s
============  =====  =========  ========  =========  =========

OR-tools' push-relabel ``SimpleMaxFlow`` is the fastest exact solver here:
4–5× faster than PyMaxflow's Boykov–Kolmogorov with the 16-neighbourhood
(BK's worst case: one source blob in the middle, sinks on a distant frame,
long augmenting paths), about as fast with the 4-neighbourhood, and 10–80×
faster than ``scipy.sparse.csgraph.maximum_flow`` (Dinic), once it gets its
arcs sorted by tail and its vertices numbered in breadth-first order from
the sinks (:mod:`geocage.cage.maxflow`; 1.5–2× faster than in row-major
order). But it needs about 130 bytes per edge (two arcs per undirected edge,
each with a reverse arc, plus its input copy): 4.1 GB peak at 2000 x 2000
with the 16-neighbourhood, against 2.1 GB for BK. So ``backend="auto"``
takes OR-tools while its estimate stays under half the machine's memory (at
least 3 GB; :func:`~geocage.cage.maxflow.ortools_budget_bytes`), else
PyMaxflow, else scipy. (A fixed 3 GB sent a 4000 x 4000 4-neighbourhood cut
to PyMaxflow, 1.85x slower than OR-tools: 188 s against 102 s.) A hand-written
kernel was not needed.

OR-tools and scipy need integer capacities: they are scaled so the source
capacity is 2**50 (2**28 for scipy's int32) and rounded; the returned cut then
costs at most ``(|K*| + |K_opt|) / (2 s)`` more than the true minimum, which
:func:`min_cut` states as ``rounding_bound_m2`` (3.6e-4 m², 1e-9 of the wall,
with OR-tools on Kattegat; a loose 0.6 % worst case with scipy).
``cut_value_m2`` is always the float sum of the capacities of the returned cut
edges. When several cuts tie, OR-tools and scipy return the smallest source
side, PyMaxflow may return a larger one of the same value.

Problem reduction (exact): land carries no edges and is left out of the
problem (:func:`min_cut` drops every cell without an edge); cells of water
bodies that hold no source are dropped; sources and sinks are merged into two
terminals; the edges are streamed into the solver one family at a time and
never held twice. No radius bound is used: a wall on land costs nothing, so
the optimal cage may rest on an island far away, and no cheap exact bound on
where the wall can be was found (a restricted solve plus a certificate costs a
second full max flow).

Tried and measured at 500 x 500 (16-neighbourhood), not kept: merging a vertex
into T (or S) when its capacity there is at least the sum of its others fires
on about 100 of 240 000 vertices (corners and bays); one arc of capacity 2c
per edge, with the linear rest as terminal arcs, halves the arcs but gives
every vertex a terminal arc and OR-tools takes 2.5× longer; a restricted
solve near the sources certified by a flow outside, or dropping the far
edges of some families and checking that the cut crosses none, costs as much
as the whole solve; handing OR-tools the residual of a good flow saves
nothing (push-relabel time does not shrink with the flow left); PyMaxflow
stays at 2.6 s with any vertex numbering.

Cage lines
----------
The cut is a set of graph edges; users need a line. The inside indicator is
smoothed with a Gaussian of one cell and contoured at 0.5 between cell
centres (contourpy, matplotlib's contouring). Before contouring, every
non-land cell is clamped to its side of the cut (≥ 0.55 inside, ≤ 0.45
outside), so the line separates exactly the cell centres the cut separates;
land cells join the side of their nearest water (a tie sits just above 0.5),
so the line crosses land where the cut does; and where a side is only one
cell thick the blur is faded out (it would pull the line onto the cell
centre), so a one-cell feature keeps a wall of about its size. The parts over
land (the cell squares of ``terrain.land``) and outside the frame are dropped;
what is left ends on land. ``length_m`` and ``wall_area_m2`` are measured on
these output lines (``∫ depth ds`` with the bilinear seabed of
:meth:`Terrain.depth_at`), not on the graph: a disc of radius 15 cells on a
flat seabed gives a wall 1.9 % over 2πrD with the default 16-neighbourhood
(cut value 1.0 %), 0.9 % with 8 (cut 0.7 %), and 0.9 % with 4 whose cut value
is 27 % over (4/π, the L1 length).
"""

from __future__ import annotations

import hashlib
import logging
import weakref
from dataclasses import dataclass, field

import numpy as np
from affine import Affine
from pyproj import CRS
from scipy import ndimage
from shapely.geometry import MultiLineString, MultiPolygon, Polygon

from geocage.cage.grid import (
    UNKNOWN_CLEARANCE_CELLS,
    GridGraph,
    Window,
    family_lengths_m,
    iter_crossing_capacities,
    iter_edge_grids,
    problem_window,
    sink_mask,
)
from geocage.cage.lines import _filled_region, measure_wall, trace_cage
from geocage.cage.maxflow import (
    BACKENDS,
    Reduced,
    Reducer,
    available_backend,
    crossing_edges,
    inner_edge_count,
    mark_blocks,
    reduce_problem,
    solve_reduced,
)
from geocage.errors import InfeasibleError, InputError
from geocage.terrain.read import Terrain

__all__ = [
    "Cage",
    "Cut",
    "GraphCut",
    "UncoverableError",
    "cut_value_m2",
    "measure_wall",
    "min_cut",
    "solve_cage",
    "solve_cut",
    "trace_cage",
    "trace_cut",
]

logger = logging.getLogger(__name__)

DEFAULT_NEIGHBOURHOOD = 16


@dataclass(frozen=True, slots=True, eq=False)
class GraphCut:
    """A minimum s–t cut of a grid graph.

    Attributes
    ----------
    inside : ndarray of bool, grid shape
        Source side: the sources and every cell the cut encloses with them.
    cut_edges : ndarray of int
        Indices into the graph's edge arrays of the edges the cut crosses.
    cut_value_m2 : float
        Sum of the capacities of ``cut_edges`` (m²).
    flow_m2 : float
        The max-flow value the back end found (m²); equals ``cut_value_m2``
        up to ``rounding_bound_m2`` and float error.
    rounding_bound_m2 : float
        How much more than the true minimum cut the returned cut can cost
        because of the back end's integer rounding (0 for float back ends).
    backend : str
    """

    inside: np.ndarray
    cut_edges: np.ndarray
    cut_value_m2: float
    flow_m2: float
    rounding_bound_m2: float
    backend: str


@dataclass(frozen=True, slots=True, eq=False)
class Cage:
    """The containing cage: a vertical wall around the contaminated set.

    Attributes
    ----------
    inside : ndarray of bool, grid shape
        Cells on the entity side of the cut.
    lines : shapely MultiLineString
        Surface trace of the wall through water, work CRS (m). Empty for a
        closed basin.
    region : shapely Polygon or MultiPolygon
        The smoothed inside region whose boundary, less land, is ``lines``.
        It holds the centre of every inside cell and of no other water cell
        (the line runs between cell centres, so it may clip a corner of a
        contaminated cell at the edge of the set).
    wall_area_m2 : float
        ``∫ depth ds`` along ``lines`` (surface to seabed).
    length_m : float
        Length of ``lines``.
    cut_value_m2 : float
        Value of the minimum cut on the grid graph.
    neighbourhood : int
        4, 8 or 16.
    crs : pyproj.CRS
        Work CRS of ``lines`` and ``region``.
    transform : affine.Affine
        Grid of ``inside`` (the terrain's).
    closed_basin : bool
        True if no escape is reachable through water: the shore is the cage.
    backend : str
        Max-flow back end used ("" for a closed basin).
    """

    inside: np.ndarray
    lines: MultiLineString
    region: Polygon | MultiPolygon
    wall_area_m2: float
    length_m: float
    cut_value_m2: float
    neighbourhood: int
    crs: CRS
    transform: Affine
    closed_basin: bool = False
    backend: str = ""

    def __post_init__(self) -> None:
        if self.wall_area_m2 < 0 or self.length_m < 0 or self.cut_value_m2 < 0:
            msg = "cage: wall area, length and cut value must be >= 0"
            raise InputError(msg)
        if self.inside.dtype != bool or self.inside.ndim != 2:
            msg = "cage: inside must be a 2-D bool mask"
            raise InputError(msg)


def min_cut(
    graph: GridGraph, source: np.ndarray, *, inner: np.ndarray | None = None, backend: str = "auto"
) -> GraphCut:
    """Minimum cut between ``source`` cells and the graph's sinks.

    Parameters
    ----------
    graph : GridGraph
    source : ndarray of bool, grid shape
        Source cells; must not overlap ``graph.sink``.
    inner : ndarray of bool, grid shape, optional
        Cells kept as inner vertices; every other non-source cell joins the
        sink. Default: every cell with an edge that is neither source nor
        sink (a cell without edges is on no path, so leaving it out of the
        problem changes no cut; it is outside).
    backend : {"auto", "ortools", "pymaxflow", "scipy"}

    Returns
    -------
    GraphCut

    Raises
    ------
    InputError
        Unknown back end, or sources on sinks.
    """
    _check_backend(backend)
    src = np.asarray(source, dtype=bool).ravel()
    if np.any(src & graph.sink.ravel()):
        msg = "min cut: source cells overlap the sinks"
        raise InputError(msg)
    keep = _touched(graph) if inner is None else np.asarray(inner, bool).ravel()
    keep = keep & ~graph.sink.ravel()
    problem = reduce_problem(graph.tail, graph.head, graph.capacity_m2, src, keep)
    inside, flow_m2, scale, name = _solve(problem, src, backend)
    cut_edges = crossing_edges(inside, graph.tail, graph.head)
    value = float(graph.capacity_m2[cut_edges].sum())
    return GraphCut(
        inside=inside.reshape(graph.shape),
        cut_edges=cut_edges,
        cut_value_m2=value,
        flow_m2=flow_m2,
        rounding_bound_m2=_rounding_bound(value, cut_edges.size, problem, scale),
        backend=name,
    )


def _touched(graph: GridGraph) -> np.ndarray:
    """Flat mask of the cells that have an edge: the others (land) are left out of the problem."""
    touched = np.zeros(graph.node_count, dtype=bool)
    mark_blocks(touched, graph.tail)
    mark_blocks(touched, graph.head)
    return touched


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        msg = f"max-flow backend {backend!r} is not known; use one of {', '.join(BACKENDS)}"
        raise InputError(msg)


def _solve(problem: Reduced, source: np.ndarray, backend: str) -> tuple[np.ndarray, float, float, str]:
    """Flat inside mask, flow (m², with the S–T constant), scale and back end of a reduced problem."""
    name = available_backend(backend, inner_edge_count(problem))
    side, flow_m2, scale = solve_reduced(problem, name)
    inside = source.copy()
    inside[problem.cells[side]] = True
    return inside, flow_m2 + problem.direct_m2, scale, name


def _rounding_bound(value: float, cut_count: int, problem: Reduced, scale: float) -> float:
    """(|K*| + |K_opt|) / (2 s), with |K_opt| <= min(all edges, c_opt / c_min) and c_opt <= value."""
    if not np.isfinite(scale) or cut_count == 0:
        return 0.0
    k_opt = min(float(problem.edge_count), value / problem.min_capacity_m2)
    return (cut_count + k_opt) / (2.0 * scale)


def _cut_terrain(
    terrain: Terrain,
    source: np.ndarray,
    inner: np.ndarray,
    neighbourhood: int,
    backend: str,
    barred: np.ndarray | None = None,
) -> tuple[np.ndarray, float, float, str]:
    """Min cut streamed from the terrain, never holding the whole graph (large grids).

    The problem is solved on :func:`~geocage.cage.grid.problem_window` of the
    sources and inner cells: every cell outside it is a sink, so no edge
    outside it can be cut and the windowed cut is the cut of the whole raster
    (the same max-flow problem, the same terminals and capacities; only the
    sink-sink edges the reduction drops anyway are never built). Time and
    memory follow the cells a design time can touch, not the raster.

    Returns the inside mask, the cut value (m²), the rounding bound (m²) and the back end.
    """
    active = source | inner
    window = problem_window(active, neighbourhood)
    r0, r1, c0, c1 = window
    src = np.ascontiguousarray(source[r0:r1, c0:c1]).ravel()
    reducer = Reducer(src, inner[r0:r1, c0:c1].ravel() & ~src, (r1 - r0, c1 - c0))
    offsets, _ = family_lengths_m(neighbourhood, terrain.cell_size_m)
    big_m2 = _barred_capacity_m2(terrain, window, neighbourhood) if barred is not None else 0.0
    for k, tail, head, capacity in iter_edge_grids(terrain, neighbourhood=neighbourhood, window=window):
        if barred is not None:
            inside_box = _all_barred(barred[r0:r1, c0:c1], *(int(o) for o in offsets[k]))[tail]
            capacity[inside_box & (capacity > 0)] = big_m2
        reducer.add_grid(tail, head, capacity)
    problem = reducer.problem
    del reducer
    inside_w, flow_m2, scale, name = _solve(problem, src, backend)
    if barred is not None and flow_m2 >= 0.5 * big_m2:
        msg = (
            "every wall around the contaminated set at this design time crosses water where no station "
            "can hold within the sensor's reach (too shallow everywhere near it)"
        )
        raise UncoverableError(msg)
    value, count = _crossing_value(terrain, inside_w, window, neighbourhood)
    bound = _rounding_bound(value, count, problem, scale)
    inside = np.zeros(terrain.shape, dtype=bool)
    inside[r0:r1, c0:c1] = inside_w.reshape(r1 - r0, c1 - c0)
    return inside, value, bound, name


class UncoverableError(InfeasibleError):
    """Every cut crosses a barred edge: each wall would run through water no station can cover."""


def _barred_capacity_m2(terrain: Terrain, window: Window, neighbourhood: int) -> float:
    """A capacity above every cut of the window that crosses no barred edge (the sum of all its edges)."""
    r0, r1, c0, c1 = window
    _, lengths = family_lengths_m(neighbourhood, terrain.cell_size_m)
    depth = np.nan_to_num(terrain.depth_m[r0:r1, c0:c1], nan=0.0)
    deepest_m = max(float(depth.max(initial=0.0)), 1.0)
    return 2.0 * (r1 - r0) * (c1 - c0) * len(lengths) * float(lengths.max()) * deepest_m


def _all_barred(barred: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """Per tail cell: every cell of the box from it to the head (dr rows down, dc columns over) is barred.

    The box holds every cell the edge's segment crosses, so a wall that the
    cut puts across such an edge has a point in barred water (the traced line
    separates the edge's two cell centres, so it crosses the segment).
    """
    rows, cols = barred.shape
    pad = np.zeros((rows + 2, cols + 4), dtype=bool)
    pad[:rows, 2 : cols + 2] = barred
    out = barred.copy()
    step = 1 if dc >= 0 else -1
    for i in range(dr + 1):
        for j in range(0, dc + step, step):
            out &= pad[i : i + rows, 2 + j : 2 + j + cols]
    return out


def _crossing_value(
    terrain: Terrain, inside_w: np.ndarray, window: Window, neighbourhood: int
) -> tuple[float, int]:
    """Sum of the capacities (m²) and count of the edges of ``window`` with one end in ``inside_w`` (flat)."""
    r0, r1, c0, c1 = window
    inside = inside_w.reshape(r1 - r0, c1 - c0)
    value, count = 0.0, 0
    for capacity in iter_crossing_capacities(terrain, inside, neighbourhood=neighbourhood, window=window):
        crossing = capacity[capacity > 0]
        value += float(crossing.sum())
        count += crossing.size
    return value, count


def cut_value_m2(
    terrain: Terrain, inside: np.ndarray, *, neighbourhood: int = DEFAULT_NEIGHBOURHOOD
) -> float:
    """What a cut whose source side is ``inside`` costs on the terrain's grid graph (m²).

    The sum of the capacities of the edges with one end in ``inside``: for
    any mask holding a cut's sources and none of its sinks, an upper bound
    on that cut's minimum (the design-time search bounds the shortest line
    around the contaminated set by a cage it already has). Only the window
    around ``inside`` is built (:func:`~geocage.cage.grid.problem_window`).
    """
    inside = np.asarray(inside, dtype=bool)
    window = problem_window(inside, neighbourhood)
    if window is None:
        return 0.0
    r0, r1, c0, c1 = window
    inside_w = np.ascontiguousarray(inside[r0:r1, c0:c1]).ravel()
    return _crossing_value(terrain, inside_w, window, neighbourhood)[0]


@dataclass(slots=True, eq=False)
class _TerrainMasks:
    """What every cut on one terrain shares: its sinks and the labels of its water bodies."""

    digest: bytes
    sinks: np.ndarray
    labels: np.ndarray
    basins: dict[bytes, np.ndarray] = field(default_factory=dict)

    def basins_of(self, source: np.ndarray) -> np.ndarray:
        """The water bodies holding a source cell (a search asks for the same few again and again)."""
        held = np.unique(self.labels[source])
        key = held.tobytes()
        if key not in self.basins:
            if len(self.basins) >= _BASINS_KEPT:
                self.basins.pop(next(iter(self.basins)))
            basins = np.isin(self.labels, held)
            basins.flags.writeable = False  # shared by every cut of these water bodies
            self.basins[key] = basins
        return self.basins[key]


_BASINS_KEPT = 4
_MASKS: dict[int, tuple[weakref.ref, _TerrainMasks]] = {}


def terrain_masks(terrain: Terrain) -> _TerrainMasks:
    """The sink mask (:func:`~geocage.cage.grid.sink_mask`) and water-body labels of a terrain, once.

    A design-time search cuts the same terrain many times; both are whole-raster
    computations (a dilation and a labelling), so they are kept as long as the
    terrain's land mask lives (a weak reference to it) and recomputed if its land or
    unknown cells change (a digest of their bits is checked on every use).
    """
    bits = np.packbits(terrain.land).tobytes() + np.packbits(terrain.unknown).tobytes()
    digest = hashlib.blake2b(bits + repr(terrain.shape).encode(), digest_size=16).digest()
    key = id(terrain.land)
    entry = _MASKS.get(key)
    if entry is not None and entry[0]() is terrain.land and entry[1].digest == digest:
        return entry[1]
    labels, _ = ndimage.label(~terrain.land)
    built = _TerrainMasks(digest, sink_mask(terrain), labels)
    _MASKS[key] = (weakref.ref(terrain.land, lambda _ref, key=key: _MASKS.pop(key, None)), built)
    return built


def solve_cage(
    terrain: Terrain,
    contaminated: np.ndarray,
    *,
    neighbourhood: int = DEFAULT_NEIGHBOURHOOD,
    backend: str = "auto",
    outside: np.ndarray | None = None,
    barred: np.ndarray | None = None,
) -> Cage:
    """Find the containing cage of least wall area around a contaminated set.

    Parameters
    ----------
    terrain : Terrain
    contaminated : ndarray of bool, shape ``terrain.shape``
        Water cells where the entity may be when the cage closes.
    neighbourhood : {4, 8, 16}
        16 (default) and 8 use Cauchy–Crofton weights (Euclidean wall
        length); 4 is the paper's graph (L1 lengths, up to 41 % long).
    backend : {"auto", "ortools", "pymaxflow", "scipy"}
        Max-flow solver; see the module notes.
    outside : ndarray of bool, optional
        More water cells that must stay outside the cage, besides the
        frame and unknown water: the planner passes the cells no vehicle
        can reach in time, so the wall stands where the fleet can man it.
    barred : ndarray of bool, optional
        Water cells no wall may run through (the planner passes the water
        where no station within the sensor's reach could hold: such a wall
        has no cover). An edge whose segment crosses only barred cells costs
        more than every other cut, so the cut avoids them when any wall does;
        when none does, :class:`UncoverableError`.

    Returns
    -------
    Cage
        With ``closed_basin=True``, empty lines and zero wall if the
        contaminated water reaches no escape (map frame or unknown water).

    Raises
    ------
    InputError
        Empty mask, wrong shape, contaminated cells on land, unknown
        neighbourhood or back end.
    InfeasibleError
        The contaminated set already touches the map frame or unknown water.

    Notes
    -----
    Algorithm 2 of Özkahraman & Ögren on the graph of
    :func:`geocage.cage.grid.build_grid_graph`, streamed family by family.
    """
    cut = solve_cut(
        terrain, contaminated, neighbourhood=neighbourhood, backend=backend, outside=outside, barred=barred
    )
    return trace_cut(terrain, cut)


@dataclass(frozen=True, slots=True, eq=False)
class Cut:
    """A containing cage's minimum cut before its wall is traced (:func:`solve_cut`).

    ``inside``, ``cut_value_m2``, ``neighbourhood``, ``closed_basin`` and
    ``backend`` as in :class:`Cage`; :func:`trace_cut` makes the cage. The
    design-time search keeps cuts and traces only those it covers or times.
    """

    inside: np.ndarray
    cut_value_m2: float
    neighbourhood: int
    closed_basin: bool = False
    backend: str = ""


def solve_cut(
    terrain: Terrain,
    contaminated: np.ndarray,
    *,
    neighbourhood: int = DEFAULT_NEIGHBOURHOOD,
    backend: str = "auto",
    outside: np.ndarray | None = None,
    barred: np.ndarray | None = None,
) -> Cut:
    """The minimum cut of :func:`solve_cage` (same arguments and errors), without tracing its wall."""
    family_lengths_m(neighbourhood, terrain.cell_size_m)  # validates the neighbourhood
    _check_backend(backend)
    source = _check_contaminated(terrain, contaminated)
    masks = terrain_masks(terrain)
    sinks = masks.sinks
    if outside is not None:
        if np.any(source & outside):
            msg = f"{int((source & outside).sum())} contaminated cells are in the given outside cells"
            raise InfeasibleError(msg)
        sinks = sinks | (np.asarray(outside, bool) & ~terrain.land)
    _check_feasible(terrain, source, sinks)
    basins = masks.basins_of(source)
    if not np.any(basins & sinks):
        return Cut(basins.copy(), 0.0, neighbourhood, closed_basin=True)
    inside, value, bound, name = _cut_terrain(
        terrain, source, basins & ~sinks, neighbourhood, backend, barred=barred
    )
    logger.debug(
        "cut (%d-neighbourhood, %s): %d cells inside, %.4g m2 (rounding <= %.2g m2)",
        neighbourhood, name, int(inside.sum()), value, bound,
    )  # fmt: skip
    return Cut(inside, value, neighbourhood, backend=name)


def trace_cut(terrain: Terrain, cut: Cut) -> Cage:
    """The cage of ``cut``: its wall traced as lines (:func:`trace_cage`) and measured."""
    if cut.closed_basin:
        return _closed_basin(terrain, cut.inside, cut.neighbourhood)
    region, lines = trace_cage(terrain, cut.inside)
    area_m2, length_m = measure_wall(terrain, lines)
    logger.debug("cage: wall %.4g m2 over %.1f m of line", area_m2, length_m)
    return Cage(
        inside=cut.inside,
        lines=lines,
        region=region,
        wall_area_m2=area_m2,
        length_m=length_m,
        cut_value_m2=cut.cut_value_m2,
        neighbourhood=cut.neighbourhood,
        crs=terrain.crs,
        transform=terrain.transform,
        backend=cut.backend,
    )


def _check_contaminated(terrain: Terrain, contaminated: np.ndarray) -> np.ndarray:
    mask = np.asarray(contaminated)
    if mask.shape != terrain.shape:
        msg = (
            f"contaminated mask has shape {mask.shape}, the terrain {terrain.shape}; pass a mask of the grid"
        )
        raise InputError(msg)
    mask = mask.astype(bool)
    if not mask.any():
        msg = "contaminated mask is empty; it must hold at least the sighting's cell"
        raise InputError(msg)
    on_land = int(np.count_nonzero(mask & terrain.land))
    if on_land:
        msg = f"contaminated mask has {on_land} land cells in {terrain.source}; pass mask & terrain.water"
        raise InputError(msg)
    return mask


def _check_feasible(terrain: Terrain, source: np.ndarray, sinks: np.ndarray) -> None:
    """Raise if the contaminated set already touches an escape."""
    touching = source & sinks
    if not touching.any():
        return
    edges = [
        name
        for name, edge in (
            ("north", source[0, :]),
            ("south", source[-1, :]),
            ("west", source[:, 0]),
            ("east", source[:, -1]),
        )
        if edge.any()
    ]
    where = [f"{' and '.join(edges)} edge{'s' if len(edges) > 1 else ''} of the map"] if edges else []
    if np.any(source & terrain.unknown):
        where.append("unknown water (cells with no data)")
    elif np.any(touching & ~terrain.unknown) and not edges:
        clearance_m = UNKNOWN_CLEARANCE_CELLS * terrain.cell_size_m
        where.append(
            f"band of {clearance_m:.0f} m along unknown water (cells with no data) where no wall can stand"
        )
    msg = (
        f"the contaminated set already reaches the {' and '.join(where)}: 0 m away "
        f"({int(touching.sum())} cells) in {terrain.source}, so no wall can contain it; "
        "use a larger raster around the sighting or deploy earlier"
    )
    raise InfeasibleError(msg)


def _closed_basin(terrain: Terrain, basins: np.ndarray, neighbourhood: int) -> Cage:
    logger.debug(
        "cage: the contaminated water (%d cells) reaches no escape; the shore is the cage, no wall",
        int(basins.sum()),
    )
    return Cage(
        inside=basins,
        lines=MultiLineString(),
        region=_filled_region(terrain, basins.astype(float)),
        wall_area_m2=0.0,
        length_m=0.0,
        cut_value_m2=0.0,
        neighbourhood=neighbourhood,
        crs=terrain.crs,
        transform=terrain.transform,
        closed_basin=True,
    )
