"""Flood fill of :mod:`geocage.verify.check` (private): which open water joins a seed to an exit.

The voxel model (:class:`~geocage.verify.grid.VoxelGrid`, the water voxels)
is in :mod:`geocage.verify.grid`, the sensors in :mod:`geocage.verify.sensors`;
this module takes the open voxels and joins them, through the fine window and
around it in 2-D over the source cells, to the seeds and the exits, then finds
where a leak crosses the cage's band. Imports go one way: grid and source
below, this module above them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse

from geocage.verify.grid import VoxelGrid
from geocage.verify.source import SourceGrid

_SIX = ndimage.generate_binary_structure(3, 1)


# ---------------------------------------------------------------- flood fill


@dataclass(frozen=True, slots=True, eq=False)
class Flood:
    """Open components of the fine window and the coarse outside, joined in one graph.

    ``labels`` holds the fine components (0 = blocked), ``coarse`` the 2-D
    components of passable cells outside the window (0 = land or inside the
    window). ``leaking_fine`` / ``leaking_coarse`` are the component labels in
    the joined components that hold both a seed and an exit (empty if closed).
    """

    labels: np.ndarray
    coarse: np.ndarray
    leaking_fine: np.ndarray
    leaking_coarse: np.ndarray
    coarse_exit: np.ndarray


def _frame_cells(shape: tuple[int, int]) -> np.ndarray:
    frame = np.zeros(shape, dtype=bool)
    frame[0, :] = frame[-1, :] = frame[:, 0] = frame[:, -1] = True
    return frame


def _border_pairs(grid: VoxelGrid, labels: np.ndarray, coarse: np.ndarray) -> np.ndarray:
    """(fine label, coarse label) pairs that touch across the window's border faces."""
    r0, r1, c0, c1 = grid.cells
    rows, cols = coarse.shape
    sub = grid.sub
    _, ny, nx = grid.shape
    i_cell = c0 + np.arange(nx) // sub
    j_cell = r0 + np.arange(ny) // sub
    faces = []
    if r0 > 0:
        faces.append((labels[:, 0, :], np.broadcast_to(coarse[r0 - 1, i_cell], (grid.layers, nx))))
    if r1 < rows:
        faces.append((labels[:, -1, :], np.broadcast_to(coarse[r1, i_cell], (grid.layers, nx))))
    if c0 > 0:
        faces.append((labels[:, :, 0], np.broadcast_to(coarse[j_cell, c0 - 1], (grid.layers, ny))))
    if c1 < cols:
        faces.append((labels[:, :, -1], np.broadcast_to(coarse[j_cell, c1], (grid.layers, ny))))
    if not faces:
        return np.zeros((0, 2), dtype=np.int64)
    fine = np.concatenate([f.ravel() for f, _ in faces]).astype(np.int64)
    out = np.concatenate([c.ravel() for _, c in faces]).astype(np.int64)
    keep = (fine > 0) & (out > 0)
    return np.unique(np.stack([fine[keep], out[keep]], axis=1), axis=0)


@dataclass(frozen=True, slots=True, eq=False)
class _Joined:
    labels: np.ndarray
    count: int
    coarse: np.ndarray
    passable: np.ndarray
    comp: np.ndarray


def _join(grid: VoxelGrid, terrain: SourceGrid, open_: np.ndarray) -> _Joined:
    """Label open voxels and passable outside cells and join them across the window's border."""
    from scipy.sparse.csgraph import connected_components

    labels, nf = ndimage.label(open_, structure=_SIX)
    r0, r1, c0, c1 = grid.cells
    passable = ~terrain.land
    passable[r0:r1, c0:c1] = False
    coarse, nc = ndimage.label(passable)
    pairs = _border_pairs(grid, labels, coarse)
    n = 1 + nf + nc  # node 0 unused; fine components 1..nf, coarse nf+1..nf+nc
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], nf + pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    return _Joined(labels, nf, coarse, passable, comp)


def _seed_nodes(j: _Joined, seed_fine: np.ndarray, seed_coarse: np.ndarray) -> np.ndarray:
    fine = np.unique(j.labels[seed_fine])
    coarse = np.unique(j.coarse[seed_coarse & j.passable])
    return np.concatenate([fine[fine > 0], j.count + coarse[coarse > 0]])


def _exits(
    j: _Joined, terrain: SourceGrid, open_: np.ndarray, exit_fine: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The exit cells outside the window (passable, on the map frame or in unknown water) and the
    exit nodes: components of open exit voxels and of those cells."""
    coarse_exit = j.passable & (terrain.unknown | _frame_cells(terrain.shape))
    exits = np.concatenate(
        [np.unique(j.labels[exit_fine & open_]), j.count + np.unique(j.coarse[coarse_exit])]
    )
    return coarse_exit, exits


def flood(
    grid: VoxelGrid,
    terrain: SourceGrid,
    open_: np.ndarray,
    exit_fine: np.ndarray,
    seed_fine: np.ndarray,
    seed_coarse: np.ndarray,
) -> Flood:
    """Join seeds and exits through open voxels (fine) and passable cells (coarse).

    Outside the window no sensor reaches, so every land-free cell is passable
    at every depth and cells join through shared sides (4-connectivity, the
    2-D form of the argument in the module notes). An open voxel on the
    window's border joins the outside cell across its face, whatever that
    cell's depth (conservative). Exits: open voxels or passable cells on the
    map frame or in unknown water.
    """
    j = _join(grid, terrain, open_)
    coarse_exit, exits = _exits(j, terrain, open_, exit_fine)
    bad = np.intersect1d(j.comp[_seed_nodes(j, seed_fine & open_, seed_coarse)], j.comp[exits])
    leaking = np.flatnonzero(np.isin(j.comp, bad))
    leaking = leaking[leaking > 0]
    return Flood(
        j.labels,
        j.coarse,
        leaking[leaking <= j.count],
        leaking[leaking > j.count] - j.count,
        coarse_exit,
    )


def seed_side(
    grid: VoxelGrid,
    terrain: SourceGrid,
    open_: np.ndarray,
    exit_fine: np.ndarray,
    seed_fine: np.ndarray,
    seed_coarse: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Open voxels joined to a seed, and the seed voxels whose component holds an exit.

    Joined through the fine window or around it in 2-D, as in :func:`flood`.
    """
    j = _join(grid, terrain, open_)
    seeds = _seed_nodes(j, seed_fine & open_, seed_coarse)
    _, exits = _exits(j, terrain, open_, exit_fine)
    side = np.zeros(j.count + 1, dtype=bool)
    spill = np.zeros(j.count + 1, dtype=bool)
    for lut, comps in ((side, j.comp[seeds]), (spill, np.intersect1d(j.comp[seeds], j.comp[exits]))):
        nodes = np.flatnonzero(np.isin(j.comp, comps))
        lut[nodes[(nodes > 0) & (nodes <= j.count)]] = True
    return side[j.labels] & open_, spill[j.labels] & seed_fine & open_


# ---------------------------------------------------------------- where a leak passes


def _band_graph(cand: np.ndarray) -> tuple[np.ndarray, sparse.csr_matrix]:
    """Flat indices of ``cand`` voxels and their face-adjacency graph."""
    shape = cand.shape
    idx = np.flatnonzero(cand)
    k, j, i = np.unravel_index(idx, shape)
    tails, heads = [], []
    for axis, coord in enumerate((k, j, i)):
        stride = int(np.prod(shape[axis + 1 :]))
        ok = coord < shape[axis] - 1
        nb = idx[ok] + stride
        pos = np.searchsorted(idx, nb)
        pos = np.minimum(pos, idx.size - 1)
        hit = idx[pos] == nb
        tails.append(np.flatnonzero(ok)[hit])
        heads.append(pos[hit])
    t, h = np.concatenate(tails), np.concatenate(heads)
    graph = sparse.coo_matrix((np.ones(t.size), (t, h)), shape=(idx.size, idx.size)).tocsr()
    return idx, graph


def crossing(
    mask: np.ndarray, band: np.ndarray, inside: np.ndarray, centres_xyz: np.ndarray, stations_xyz: np.ndarray
) -> tuple[int, int, int] | None:
    """The voxel where leaking water passes the cage's band, or None.

    ``band`` is a layer of voxels every path from inside the cage to outside
    must enter (the cage trace's columns, or a shell around the capture
    sphere); ``inside`` the leaking voxels off the band on the seeds' side.
    Candidates are the band voxels on a shortest path through leaking band
    voxels from the inside to the far side; of those the answer is the one
    farthest from every station — the hole, not a seam where both sides run
    along the band next to a sensor. ``centres_xyz(flat_index)`` gives voxel
    centres.
    """
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    outside = mask & ~band & ~inside
    cand = mask & band
    if not inside.any() or not outside.any() or not cand.any():
        return None
    near_in = cand & ndimage.binary_dilation(inside, structure=_SIX)
    near_out = cand & ndimage.binary_dilation(outside, structure=_SIX)
    if not near_in.any() or not near_out.any():
        return None
    idx, graph = _band_graph(cand)
    d_in = dijkstra(
        graph, directed=False, indices=np.searchsorted(idx, np.flatnonzero(near_in)), min_only=True
    )
    d_out = dijkstra(
        graph, directed=False, indices=np.searchsorted(idx, np.flatnonzero(near_out)), min_only=True
    )
    through = d_in + d_out
    if not np.isfinite(through).any():
        return None
    best = np.flatnonzero(through == through.min())
    gap, _ = cKDTree(stations_xyz).query(centres_xyz(idx[best]))
    k, j, i = np.unravel_index(idx[best[int(np.argmax(gap))]], mask.shape)
    return int(k), int(j), int(i)
