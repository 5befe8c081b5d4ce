"""Vehicle routes for :mod:`geocage.reach.fields` (private): the route table and how one route is built.

:class:`TransitRoutes` holds every vehicle's route to every target; the
steps here turn Dijkstra on the water graph of :mod:`geocage.reach.kernels`
into such a route: cell paths in memory-bounded batches
(:func:`_grid_paths`), string pulling through open water
(:func:`_horizontal_route`) and a depth profile kept off the seabed
(:func:`_depth_profiles`, :func:`seabed_clearance_m`). They are separate
from :mod:`geocage.reach.fields`, which keeps the public entry points and the
checks of their inputs (:func:`geocage.reach.fields.transit_routes` says how a
route is built) and re-exports :class:`TransitRoutes` and
:func:`seabed_clearance_m`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csgraph

import geocage.reach.kernels as kernels
from geocage.errors import InfeasibleError, InputError
from geocage.terrain.read import Terrain

__all__ = ["TransitRoutes", "off_land_graph", "seabed_clearance_m"]

_SOURCE_BYTES = 400e6  # memory for one batch of Dijkstra sources (distances + predecessors)


def seabed_clearance_m(seabed_depth_m: np.ndarray) -> np.ndarray:
    """Clearance a transit keeps above the seabed: 1.02 m, or 10 % of the depth if shallower than 10.2 m.

    The 2 cm over 1 m (``missions.min_water_m``'s default) are what the written
    missions' rounding may take off (:data:`geocage.cover.kernels.ROUNDING_M`).
    """
    return np.minimum(1.02, 0.1 * np.asarray(seabed_depth_m, dtype=float))


@dataclass(frozen=True, slots=True, eq=False)
class TransitRoutes:
    """Routes of every vehicle to every target through known water.

    Attributes
    ----------
    eta_s : ndarray of float64, shape (n_vehicles, n_targets)
        Travel time at ``speed_m_s`` along the route; ``inf`` if unreachable.
    length_m : ndarray of float64, shape (n_vehicles, n_targets)
        3-D length of the route (horizontal and depth change together).
    speed_m_s : float
        The vehicles' speed.
    paths : tuple of tuples of ndarray or None
        ``paths[i][j]`` is the (n, 3) route of vehicle i to target j; use
        :meth:`path_xyz_m`.
    exact : ndarray of bool, shape (n_vehicles, n_targets), or None
        None (the default, and what :func:`geocage.reach.fields.transit_routes`
        gives): every pair was routed. Otherwise the pairs whose ``eta_s`` is
        their route's (or inf: no route exists); for the others, which
        :func:`geocage.fleet.routing.assign_transits` proves slower than the
        assignment's bottleneck without routing them, ``eta_s`` is a lower
        bound of the ETA, ``length_m`` that bound at
        ``speed_m_s`` and the path None.
    """

    eta_s: np.ndarray
    length_m: np.ndarray
    speed_m_s: float
    paths: tuple[tuple[np.ndarray | None, ...], ...]
    exact: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.eta_s.shape != self.length_m.shape or self.eta_s.ndim != 2:
            msg = f"eta_s {self.eta_s.shape} and length_m {self.length_m.shape} must be equal 2-D shapes"
            raise InputError(msg)
        if len(self.paths) != self.eta_s.shape[0]:
            msg = f"{len(self.paths)} path rows for {self.eta_s.shape[0]} vehicles"
            raise InputError(msg)

    def path_xyz_m(self, vehicle: int, target: int) -> np.ndarray:
        """The (n, 3) vertices (x_m, y_m, depth_m) from vehicle's start to target.

        Raises
        ------
        InfeasibleError
            The vehicle cannot reach that target.
        """
        path = self.paths[vehicle][target]
        if path is None and self.exact is not None and not self.exact[vehicle, target]:
            msg = f"vehicle {vehicle} was not routed to target {target} (slower than the bottleneck)"
            raise InfeasibleError(msg)
        if path is None:
            msg = f"vehicle {vehicle} cannot reach target {target} through known water"
            raise InfeasibleError(msg)
        return path.copy()


def _grid_paths(
    graph, n_cols: int, start_cells: list[tuple[int, int]], target_cells: list[tuple[int, int]]
) -> list[list[np.ndarray | None]]:
    """Cell-index paths ``[i][j]`` start -> target (None if unreachable).

    Dijkstra runs from whichever side has fewer distinct cells, in batches
    that keep the distance and predecessor arrays within a few hundred MB.
    """
    s_idx = np.array([r * n_cols + c for r, c in start_cells], dtype=np.int64)
    t_idx = np.array([r * n_cols + c for r, c in target_cells], dtype=np.int64)
    from_targets = np.unique(t_idx).size < np.unique(s_idx).size
    src, dst = (t_idx, s_idx) if from_targets else (s_idx, t_idx)
    uniq = np.unique(src)
    batch = max(1, int(_SOURCE_BYTES // (12 * graph.shape[0])))
    found: dict[int, list[np.ndarray | None]] = {}
    for k in range(0, uniq.size, batch):
        chunk = uniq[k : k + batch]
        dist, pred = csgraph.dijkstra(graph, directed=True, indices=chunk, return_predecessors=True)
        for row, source in enumerate(chunk):
            back = pred[row].tolist()  # list indexing is much faster than numpy scalars here
            found[int(source)] = [
                kernels.walk_predecessors(back, int(d)) if np.isfinite(dist[row, d]) else None for d in dst
            ]
    out: list[list[np.ndarray | None]] = []
    for i in range(len(s_idx)):
        if from_targets:
            out.append([found[int(t_idx[j])][i] for j in range(len(t_idx))])
        else:
            out.append([None if p is None else p[::-1] for p in found[int(s_idx[i])]])
    return out


def _horizontal_route(terrain: Terrain, start_rc: np.ndarray, cells: np.ndarray, target_rc: np.ndarray):
    """(n, 2) x, y of the string-pulled grid path start -> cell centres -> target."""
    n_cols = terrain.shape[1]
    centres = np.column_stack([cells // n_cols + 0.5, cells % n_cols + 0.5])
    rc = kernels.simplify_path(
        terrain.water, np.vstack([start_rc, centres, target_rc]), also_clear=_off_land(terrain)
    )
    x, y = terrain.transform @ (rc[:, 1], rc[:, 0])
    return np.column_stack([x, y])


def _off_land(terrain: Terrain):
    """A shortcut test against the coastline's land polygons (None without them): no shortcut over land."""
    land = getattr(terrain, "land_polygons", None)
    if land is None:
        return None
    import shapely

    def clear(a_rc: np.ndarray, b_rc: np.ndarray) -> bool:
        x, y = terrain.transform @ (np.array([a_rc[1], b_rc[1]]), np.array([a_rc[0], b_rc[0]]))
        return not shapely.intersects(land, shapely.linestrings(np.column_stack([x, y])))

    return clear


def _depth_profiles(terrain: Terrain, pairs, starts: np.ndarray, targets: np.ndarray) -> list[np.ndarray]:
    """Add depths to horizontal routes: linear from start to target depth, off the seabed.

    Every route is sampled at most a quarter cell apart to find shoals
    between its vertices; the seabed of all samples is looked up in one
    call. That seabed is the shallowest plausible one: the bilinear seabed
    and the shallowest source depth of every cell whose centre lies within
    1.25 cells (:meth:`Terrain.shallow_at`), which holds the cells the
    bilinear seabed draws on anywhere up to the next sample, so the straight
    line between two samples stays above them too.
    """
    dense = [kernels.densify(xy, terrain.cell_size_m / 4.0) for _, _, xy in pairs]
    if not dense:
        return []
    every = np.vstack([d for d, _ in dense])
    seabed_all = np.nan_to_num(terrain.vehicle_seabed_at(every[:, 0], every[:, 1], reach_cells=1.25), nan=0.0)
    ceiling_all = np.maximum(seabed_all - seabed_clearance_m(seabed_all), 0.0)
    bounds = np.cumsum([0] + [len(d) for d, _ in dense])
    out = []
    for (i, j, _), (pts, vertex), lo, hi in zip(pairs, dense, bounds[:-1], bounds[1:], strict=True):
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        frac = s / s[-1] if s[-1] > 0 else np.zeros_like(s)
        z = starts[i, 2] + (targets[j, 2] - starts[i, 2]) * frac
        ceiling = ceiling_all[lo:hi]
        clipped = z > ceiling
        clipped[[0, -1]] = False  # the start and the target keep their own depths
        z = np.where(clipped, ceiling, z)
        keep = vertex | clipped | np.r_[clipped[1:], False] | np.r_[False, clipped[:-1]]
        out.append(np.column_stack([pts[keep], z[keep]]))
    return out


_HOP_CELLS = 3  # a 16-neighbour hop spans at most this many cells: edges farther from land are clear
_TEST_BLOCK = 1 << 20  # edges tested against the polygons at a time (one shapely line each)


def off_land_graph(terrain: Terrain, graph, *, in_place: bool = False):
    """``graph`` without the edges whose segment crosses the coastline's land polygons.

    A coarse water cell can hold a shore, so a hop between two water cell
    centres may cut across land the raster does not show. Only the edges
    with an end within a few cells of land are tested (shapely, vectorized,
    a block of edges at a time). Without polygons, or when they cut no
    edge, ``graph`` itself. Not kept here: the routing keeps it with the
    water graph (:func:`geocage.reach.pairs.off_land_water_graph`).

    Memory: the CSR arrays are filtered, not rebuilt through COO (which made
    every edge's tail as int64 and sorted a copy: 6.2 GB peak at Kattegat 4x,
    9.6 M cells, against 2.8 GB filtered). With ``in_place`` the kept edges
    are moved to the front of ``graph``'s own arrays, which the result then
    shares (``graph`` must not be used afterwards; the caller releases it):
    a plan never holds two graphs of the raster.
    """
    land = getattr(terrain, "land_polygons", None)
    if land is None:
        return graph
    import shapely
    from rasterio import features
    from scipy import ndimage
    from scipy import sparse as sp

    rows, cols = terrain.shape
    near = features.rasterize([land], out_shape=terrain.shape, transform=terrain.transform, all_touched=True)
    near = ndimage.binary_dilation(near.astype(bool), iterations=_HOP_CELLS).ravel()
    csr = graph if isinstance(graph, sp.csr_array) else sp.csr_array(graph)
    indptr, dst = csr.indptr, csr.indices
    tested = np.repeat(near, np.diff(indptr))  # per edge: its tail is near land ...
    tested |= near[dst]  # ... or its head is
    test = np.flatnonzero(tested)
    del tested

    def centres(flat: np.ndarray) -> np.ndarray:
        x, y = terrain.transform @ (flat % cols + 0.5, flat // cols + 0.5)
        return np.column_stack([x, y])

    cut = []  # positions (in the edge arrays) of the edges that cross land
    for lo in range(0, test.size, _TEST_BLOCK):
        block = test[lo : lo + _TEST_BLOCK]
        src = np.searchsorted(indptr, block, side="right") - 1  # the row (tail) of each edge
        segments = shapely.linestrings(np.stack([centres(src), centres(dst[block].astype(np.int64))], axis=1))
        cut.append(block[shapely.intersects(land, segments)])
        del segments
    del test
    cut = np.concatenate(cut) if cut else np.zeros(0, dtype=np.int64)
    if cut.size == 0:
        return csr
    removed = np.bincount(np.searchsorted(indptr, cut, side="right") - 1, minlength=rows * cols)
    new_indptr = indptr.copy()
    new_indptr[1:] -= np.cumsum(removed).astype(indptr.dtype)
    if not in_place:
        keep = np.ones(dst.size, dtype=bool)
        keep[cut] = False
        return sp.csr_array((csr.data[keep], dst[keep], new_indptr), shape=csr.shape)
    # compact the kept edges towards the front of graph's own arrays, a block at a time
    data, written = csr.data, 0
    for lo in range(0, dst.size, _TEST_BLOCK):
        hi = min(lo + _TEST_BLOCK, dst.size)
        keep = np.ones(hi - lo, dtype=bool)
        keep[cut[(cut >= lo) & (cut < hi)] - lo] = False
        kept_idx, kept_data = dst[lo:hi][keep], data[lo:hi][keep]
        dst[written : written + kept_idx.size] = kept_idx
        data[written : written + kept_idx.size] = kept_data
        written += kept_idx.size
    return sp.csr_array((data[:written], dst[:written], new_indptr), shape=csr.shape, copy=False)
