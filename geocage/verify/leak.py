"""Where a leak passes a cage (private to :mod:`geocage.verify.check`).

Given a flood that joins the seeds to an exit, find the voxel where the
leaking water passes the cage's band (the trace's columns, or the capture
sphere's shell) and how: a "hole" in the cage, a "spill" (the seeds
themselves reach past the wall), or "around" (the water gets out without
passing the stations); and the exit nearest it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from shapely.geometry.base import BaseGeometry

import geocage.verify.flood as fl
from geocage.verify.grid import KIND_UNKNOWN, VoxelGrid, unknown_voxels
from geocage.verify.source import SourceGrid

__all__ = ["Leak", "locate_leak", "rasterize"]


@dataclass(frozen=True, slots=True)
class Leak:
    xyz: tuple[float, float, float]
    exit_xy: tuple[float, float]
    exit_kind: str
    voxel_count: int
    how: str  # "hole" | "spill" | "around"
    voxel: tuple[int, int, int] | None = None


def rasterize(geom_src: BaseGeometry | None, out_shape: tuple[int, int], transform) -> np.ndarray:
    """Cells a geometry (in the raster's CRS) touches."""
    from rasterio import features

    if geom_src is None or geom_src.is_empty:
        return np.zeros(out_shape, dtype=bool)
    return features.rasterize([geom_src], out_shape=out_shape, transform=transform, all_touched=True).astype(
        bool
    )


def band(grid: VoxelGrid, lines_src: BaseGeometry | None, shell) -> np.ndarray | None:
    """Voxels every path out of the cage must enter: the trace's columns, or a sphere's shell.

    ``shell`` is ``(centre_xyz, radius_m)`` of a capturing sphere, else None.
    """
    if shell is not None:
        c, radius = shell
        k, j, i = np.indices(grid.shape, sparse=True)
        x, y, _ = grid.centre_xyz(np.zeros_like(j), j, i)
        z = (k + 0.5) * grid.layer_m
        half = 0.5 * math.sqrt(2 * grid.size_m**2 + grid.layer_m**2)
        return np.abs(np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) - radius) <= half
    if lines_src is None or lines_src.is_empty:
        return None
    trace = rasterize(lines_src, grid.shape[1:], grid.src_transform)
    return np.broadcast_to(trace[None], grid.shape) if trace.any() else None


def _centres(grid: VoxelGrid, flat: np.ndarray) -> np.ndarray:
    x, y, z = grid.centre_xyz(*np.unravel_index(flat, grid.shape))
    return np.column_stack([x, y, z])


def _exits(grid: VoxelGrid, src: SourceGrid, flood: fl.Flood, mask: np.ndarray, water: np.ndarray):
    """Work x, y and is-unknown of every exit (fine column or coarse cell) joined to the leak."""
    xs, ys, kinds = [], [], []
    fine_exit = mask & (unknown_voxels(grid) | (grid.frame[None] & water))
    if fine_exit.any():
        j, i = np.nonzero(fine_exit.any(axis=0))
        x, y, _ = grid.centre_xyz(np.zeros_like(j), j, i)
        xs.append(x)
        ys.append(y)
        kinds.append(grid.kind[j, i] == KIND_UNKNOWN)
    lut = np.zeros(int(flood.coarse.max()) + 1, dtype=bool)
    lut[flood.leaking_coarse] = True
    coarse_exit = flood.coarse_exit & lut[flood.coarse]
    if coarse_exit.any():
        r, c = np.nonzero(coarse_exit)
        x, y = src.cell_centres_work(r, c)
        xs.append(np.atleast_1d(x))
        ys.append(np.atleast_1d(y))
        kinds.append(src.unknown[r, c])
    return tuple(np.concatenate(a) for a in (xs, ys, kinds))


def _where_it_passes(grid, src, the_band, stations_xyz, mask, water, seeds, open_):
    """The voxel where the leak passes the cage and how: "hole", "spill" or "around"."""
    if the_band is None:
        return None, "around"
    exits = unknown_voxels(grid) | (grid.frame[None] & water)
    inside, spill = fl.seed_side(grid, src, mask & ~the_band, exits, seeds[0], seeds[1])
    off_band = seeds[0] & open_ & ~the_band
    if spill.any() and not (off_band & ~mask).any():  # every seed gets out without the wall: a back door
        return None, "around"
    if spill.any():  # some seeds beyond the cage: the area itself reaches past the wall
        dist = ndimage.distance_transform_edt(~the_band[0])
        k, j, i = np.nonzero(spill)
        best = int(np.argmin(dist[j, i]))
        return (int(k[best]), int(j[best]), int(i[best])), "spill"
    hole = fl.crossing(mask, the_band, inside, lambda flat: _centres(grid, flat), stations_xyz)
    return hole, "hole" if hole is not None else "around"


def locate_leak(grid, src, the_band, stations_xyz, flood: fl.Flood, water, seeds, area_point, open_) -> Leak:
    """Where the leak passes (or leaves) and its nearest exit; ``open_`` the voxels the flood may cross."""
    lut = np.zeros(int(flood.labels.max()) + 1, dtype=bool)
    lut[flood.leaking_fine] = True
    mask = lut[flood.labels]
    count = int(mask.sum())
    ex, ey, unknown = _exits(grid, src, flood, mask, water)
    if count:
        voxel, how = _where_it_passes(grid, src, the_band, stations_xyz, mask, water, seeds, open_)
    else:
        voxel, how = None, "around"
    if voxel is not None:
        x, y, z = grid.centre_xyz(*(np.array(v) for v in voxel))
        where = (float(x), float(y), float(z))
        nearest = int(np.argmin((ex - where[0]) ** 2 + (ey - where[1]) ** 2))
    else:  # no hole in the cage: the water gets out another way; report where it leaves
        nearest = int(np.argmin((ex - area_point[0]) ** 2 + (ey - area_point[1]) ** 2))
        where = (float(ex[nearest]), float(ey[nearest]), 0.0)
    kind = "unknown water" if unknown[nearest] else "map edge"
    return Leak(where, (float(ex[nearest]), float(ey[nearest])), kind, count, how, voxel)
