"""The stations' sensing volumes on the voxel grid (private to :mod:`geocage.verify.check`).

``cover_*`` mark the voxels whose water part lies wholly inside a sensor (the
check that proves a cage closed); ``touch_*`` mark those that meet it at all
(the optimistic re-check that tells a real gap from one thinner than a
voxel). A voxel's footprint is the quadrilateral of its column's four corners
in the work CRS, its depth range clipped at the column's seabed. Sensors are
convex, so a voxel lies inside one iff its eight corners do.
"""

from __future__ import annotations

import math

import numpy as np

from geocage.verify.grid import TOLERANCE_M, VoxelGrid

__all__ = ["cover_cone", "cover_sphere", "touch_cone", "touch_sphere"]


def _block(grid: VoxelGrid, lo_xyz: np.ndarray, hi_xyz: np.ndarray) -> tuple[slice, slice, slice] | None:
    """Voxel index ranges (layer, row, col) of a box in work coordinates; None if outside."""
    _, ny, nx = grid.shape
    xs = np.linspace(lo_xyz[0], hi_xyz[0], 5)
    ys = np.linspace(lo_xyz[1], hi_xyz[1], 5)
    gx, gy = np.meshgrid(xs, ys)
    j, i = grid.work_to_ji(gx.ravel(), gy.ravel())
    i0 = max(math.floor(np.min(i)) - 1, 0)
    i1 = min(math.ceil(np.max(i)) + 1, nx)
    j0 = max(math.floor(np.min(j)) - 1, 0)
    j1 = min(math.ceil(np.max(j)) + 1, ny)
    k0 = max(math.floor(lo_xyz[2] / grid.layer_m), 0)
    k1 = min(math.ceil(hi_xyz[2] / grid.layer_m), grid.layers)
    if i0 >= i1 or j0 >= j1 or k0 >= k1:
        return None
    return slice(k0, k1), slice(j0, j1), slice(i0, i1)


def _block_bounds(grid: VoxelGrid, blk: tuple[slice, slice, slice]):
    """Corners of a block: x and y (J + 1, I + 1), z (K, J, I, 2) clipped at the seabed."""
    ks, js, is_ = blk
    x = grid.corner_x_m[js.start : js.stop + 1, is_.start : is_.stop + 1]
    y = grid.corner_y_m[js.start : js.stop + 1, is_.start : is_.stop + 1]
    k = np.arange(ks.start, ks.stop)
    seabed = np.nan_to_num(grid.depth_m[js, is_], nan=np.inf)
    top = (k * grid.layer_m)[:, None, None]
    bottom = np.minimum(top + grid.layer_m, seabed[None])
    z = np.stack(np.broadcast_arrays(top, bottom), axis=-1)
    return x, y, z


def _corners(a: np.ndarray) -> tuple[np.ndarray, ...]:
    """The four corner values of each column from a (J + 1, I + 1) corner array."""
    return a[:-1, :-1], a[:-1, 1:], a[1:, :-1], a[1:, 1:]


def cover_sphere(grid: VoxelGrid, covered: np.ndarray, centre_xyz, radius_m: float) -> None:
    """Mark voxels whose water part lies wholly inside a ball (in place)."""
    c = np.asarray(centre_xyz, dtype=float)
    blk = _block(grid, c - radius_m, c + radius_m)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    d2 = (x - c[0]) ** 2 + (y - c[1]) ** 2
    dxy2 = np.maximum.reduce(_corners(d2))
    dz = np.abs(z - c[2]).max(axis=-1)
    covered[blk] |= dz**2 + dxy2[None] <= (radius_m + TOLERANCE_M) ** 2


def touch_sphere(grid: VoxelGrid, touched: np.ndarray, centre_xyz, radius_m: float) -> None:
    """Mark voxels whose water part may meet a ball (in place; the optimistic check)."""
    c = np.asarray(centre_xyz, dtype=float)
    blk = _block(grid, c - radius_m, c + radius_m)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    xs, ys = _corners(x), _corners(y)
    x0, x1 = np.minimum.reduce(xs), np.maximum.reduce(xs)
    y0, y1 = np.minimum.reduce(ys), np.maximum.reduce(ys)
    dx = np.maximum(np.maximum(x0 - c[0], c[0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - c[1], c[1] - y1), 0.0)
    dz = np.maximum(np.maximum(z[..., 0] - c[2], c[2] - z[..., 1]), 0.0)
    touched[blk] |= dz**2 + (dx**2 + dy**2)[None] <= radius_m**2


def _cone_frame(apex: np.ndarray, station: np.ndarray, height_m: float, radius_m: float):
    """Axis unit vector and the cone's bounding box (apex plus base disc)."""
    axis = station - apex
    u = axis / float(np.linalg.norm(axis))
    base = apex + height_m * u
    return u, np.minimum(apex, base - radius_m), np.maximum(apex, base + radius_m)


def _axial_radial(px, py, pz, apex: np.ndarray, u: np.ndarray):
    """Axial coordinate t and radial distance q of points."""
    d = (px - apex[0], py - apex[1], pz - apex[2])
    t = d[0] * u[0] + d[1] * u[1] + d[2] * u[2]
    return t, np.sqrt(np.maximum(d[0] ** 2 + d[1] ** 2 + d[2] ** 2 - t**2, 0.0))


def cover_cone(grid: VoxelGrid, covered: np.ndarray, apex_xyz, station_xyz, radius_m: float, height_m: float):
    """Mark voxels whose water part lies wholly inside a cone (in place).

    The cone has its apex at the vehicle, its axis towards the station, height
    ``height_m`` and base radius ``radius_m``.
    """
    apex = np.asarray(apex_xyz, dtype=float)
    u, lo, hi = _cone_frame(apex, np.asarray(station_xyz, dtype=float), height_m, radius_m)
    blk = _block(grid, lo, hi)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    slope = radius_m / height_m
    inside = np.ones(z.shape[:-1], dtype=bool)
    for px, py in zip(_corners(x), _corners(y), strict=True):
        for c in (0, 1):
            t, q = _axial_radial(px[None], py[None], z[..., c], apex, u)
            inside &= (t >= -TOLERANCE_M) & (t <= height_m + TOLERANCE_M) & (q <= t * slope + TOLERANCE_M)
    covered[blk] |= inside


def touch_cone(grid: VoxelGrid, touched: np.ndarray, apex_xyz, station_xyz, radius_m: float, height_m: float):
    """Mark voxels that may meet a cone (in place; the optimistic check).

    A voxel whose centre lies within half its diagonal of the cone meets it.
    """
    apex = np.asarray(apex_xyz, dtype=float)
    u, lo, hi = _cone_frame(apex, np.asarray(station_xyz, dtype=float), height_m, radius_m)
    half = 0.5 * math.sqrt(2 * grid.size_m**2 + grid.layer_m**2)
    blk = _block(grid, lo - half, hi + half)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    cx = 0.25 * sum(_corners(x))
    cy = 0.25 * sum(_corners(y))
    t, q = _axial_radial(cx[None], cy[None], z.mean(axis=-1), apex, u)
    touched[blk] |= _triangle_distance(t, q, height_m, radius_m) <= half


def _segment_distance(t, q, a, b):
    """Distance from points (t, q) to the segment a-b in the plane."""
    ab = (b[0] - a[0], b[1] - a[1])
    length2 = ab[0] ** 2 + ab[1] ** 2
    s = np.clip(((t - a[0]) * ab[0] + (q - a[1]) * ab[1]) / length2, 0.0, 1.0)
    return np.hypot(t - a[0] - s * ab[0], q - a[1] - s * ab[1])


def _triangle_distance(t, q, height_m: float, radius_m: float):
    """Distance from (t, q >= 0) to the cone's half-section triangle (0,0), (H,0), (H,r)."""
    inside = (t >= 0) & (t <= height_m) & (q <= t * radius_m / height_m)
    d = np.minimum(
        _segment_distance(t, q, (0.0, 0.0), (height_m, radius_m)),
        _segment_distance(t, q, (height_m, 0.0), (height_m, radius_m)),
    )
    d = np.minimum(d, _segment_distance(t, q, (0.0, 0.0), (height_m, 0.0)))
    return np.where(inside, 0.0, d)
