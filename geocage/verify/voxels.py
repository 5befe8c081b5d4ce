"""Numeric kernels of :mod:`geocage.verify.check` (private): the voxel water model.

The fine grid is a window of whole terrain cells, each split into ``sub x sub``
voxel columns of side ``size_m``, stacked in layers of ``layer_m`` from the
surface down. Arrays are indexed ``[layer, row, col]``; row 0 is the northern
edge of the window, layer 0 touches the sea surface.

The model, and why every choice is conservative (never "closed" when a path
exists):

* Horizontally the terrain masks are the truth: a land cell is a solid
  column, an unknown cell is open water of unknown depth (an exit at every
  depth, whatever covers it), a water cell is water. Voxels are aligned with
  cells, so a voxel lies in exactly one cell.
* The seabed under a water voxel column is the larger of the cell's depth
  (the cell-constant model) and the largest bilinear depth over the column's
  footprint (the model the wall and the stations are built on); a water cell
  beside unknown water or on the map frame gets the full depth of the window.
  A voxel is water if its top lies above that seabed: it holds water under
  either model.
* A voxel is covered only if the part of it that can hold water (the box
  clipped at its column's seabed) lies wholly inside one sensor. Sensors are
  convex, so a box lies inside one iff its eight corners do.
* Open voxels (water, not covered) are joined through shared faces
  (6-connectivity). This is enough: a continuous path of undetected water
  crosses from voxel ``a`` to voxel ``b`` through a point ``p`` of both; every
  voxel containing ``p`` is then neither wholly covered (``p`` is not sensed)
  nor wholly solid (``p`` is water), so the voxels around ``p`` are all open
  and join ``a`` to ``b`` face by face. Sensing volumes are closed, and so is
  land, which matches the grid graph's 4-connectivity of water.

The flood fill over the open voxels (and where a leak crosses the cage) is in
:mod:`geocage.verify.flood`; its names are re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from affine import Affine
from scipy import ndimage, sparse

from geocage.terrain.read import Terrain
from geocage.verify.flood import Flood as Flood
from geocage.verify.flood import crossing as crossing
from geocage.verify.flood import flood as flood
from geocage.verify.flood import seed_side as seed_side

KIND_SOLID, KIND_WATER, KIND_UNKNOWN = 0, 1, 2
TOLERANCE_M = 1e-3
"""Slack on sensor sizes for rounding of the plan's coordinates (1 mm)."""


@dataclass(frozen=True, slots=True, eq=False)
class VoxelGrid:
    """The fine voxel window: geometry, per-column seabed and kind.

    Attributes
    ----------
    cells : (row0, row1, col0, col1)
        The window in terrain cells (half-open).
    sub : int
        Voxel columns per cell side.
    size_m, layer_m : float
        Horizontal voxel side and layer thickness (m).
    layers : int
        Number of layers (the deepest seabed of the window, rounded up).
    x0_m, y0_m : float
        Work-CRS coordinates of the north-west corner of the window.
    depth_m : ndarray (ny, nx)
        Conservative seabed of each voxel column (0 on land, NaN if unknown).
    kind : ndarray of uint8 (ny, nx)
        KIND_SOLID, KIND_WATER or KIND_UNKNOWN per column.
    frame : ndarray of bool (ny, nx)
        Columns that touch the map frame.
    """

    cells: tuple[int, int, int, int]
    sub: int
    size_m: float
    layer_m: float
    layers: int
    x0_m: float
    y0_m: float
    depth_m: np.ndarray
    kind: np.ndarray
    frame: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """(layers, rows, cols) of the voxel arrays."""
        return (self.layers, *self.depth_m.shape)

    @property
    def transform(self) -> Affine:
        """Voxel-column grid to work-CRS coordinates (north up)."""
        return Affine(self.size_m, 0.0, self.x0_m, 0.0, -self.size_m, self.y0_m)

    def centre_xyz(self, k: np.ndarray, j: np.ndarray, i: np.ndarray) -> tuple[np.ndarray, ...]:
        """Work-CRS x, y and depth of voxel centres; depth is mid-water of the voxel."""
        x = self.x0_m + (np.asarray(i) + 0.5) * self.size_m
        y = self.y0_m - (np.asarray(j) + 0.5) * self.size_m
        top = np.asarray(k) * self.layer_m
        bottom = np.minimum(top + self.layer_m, np.nan_to_num(self.depth_m[j, i], nan=np.inf))
        return x, y, 0.5 * (top + bottom)


def max_depth_estimate_m(terrain: Terrain, cells: tuple[int, int, int, int]) -> float:
    """Deepest cell of the window and its one-cell halo (m), 0 if all land."""
    r0, r1, c0, c1 = cells
    block = terrain.depth_m[max(r0 - 1, 0) : r1 + 1, max(c0 - 1, 0) : c1 + 1]
    finite = block[np.isfinite(block)]
    return float(finite.max()) if finite.size else 0.0


def build_grid(terrain: Terrain, cells: tuple[int, int, int, int], sub: int) -> VoxelGrid:
    """The voxel window over terrain ``cells`` with ``sub`` voxels per cell side."""
    r0, r1, c0, c1 = cells
    rows, cols = terrain.shape
    size = terrain.cell_size_m / sub
    rep = np.ones((sub, sub), dtype=np.uint8)
    kind_cells = np.full((r1 - r0, c1 - c0), KIND_SOLID, dtype=np.uint8)
    kind_cells[terrain.water[r0:r1, c0:c1]] = KIND_WATER
    kind_cells[terrain.unknown[r0:r1, c0:c1]] = KIND_UNKNOWN
    kind = np.kron(kind_cells, rep)
    cell_depth = np.kron(np.nan_to_num(terrain.depth_m[r0:r1, c0:c1], nan=0.0), rep.astype(float))
    depth = np.maximum(cell_depth, _bilinear_max(terrain, cells, sub))
    depth[kind != KIND_WATER] = 0.0
    deepest = float(depth.max()) if depth.size else 0.0
    border = ndimage.binary_dilation(terrain.unknown, structure=np.ones((3, 3), bool))
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    full = np.kron(border[r0:r1, c0:c1] & terrain.water[r0:r1, c0:c1], rep).astype(bool)
    deepest = max(deepest, max_depth_estimate_m(terrain, cells))
    depth[full] = deepest
    depth[kind == KIND_UNKNOWN] = np.nan
    frame = np.zeros(depth.shape, dtype=bool)
    frame[0, :] |= r0 == 0
    frame[-1, :] |= r1 == rows
    frame[:, 0] |= c0 == 0
    frame[:, -1] |= c1 == cols
    layers = max(1, math.ceil(deepest / size - 1e-9))
    x0, y0 = terrain.transform @ (c0, r0)
    return VoxelGrid(cells, sub, size, size, layers, float(x0), float(y0), depth, kind, frame)


def _eval_points(lo: int, hi: int, sub: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points along one axis (cell units): voxel edges and cell centres in ``[lo, hi]``.

    Returns the sorted points and, per voxel, the index of its first and last point.
    """
    edges = lo + np.arange((hi - lo) * sub + 1) / sub
    centres = np.arange(lo, hi) + 0.5
    pts = np.unique(np.concatenate([edges, centres]))
    first = np.searchsorted(pts, edges[:-1] - 1e-12)
    last = np.searchsorted(pts, edges[1:] - 1e-12)
    return pts, first, last


def _weights(pts: np.ndarray, n: int, offset: int, width: int) -> sparse.csr_matrix:
    """Sparse linear-interpolation weights from cell values to points (cell units).

    Matches :meth:`Terrain.depth_at`: between cell centres, clamped at the grid edge.
    """
    f = pts - 0.5
    a = np.clip(np.floor(f).astype(int), 0, n - 1)
    b = np.clip(a + 1, 0, n - 1)
    t = np.clip(f - a, 0.0, 1.0)
    rows = np.repeat(np.arange(pts.size), 2)
    cols = np.stack([a, b], axis=1).ravel() - offset
    vals = np.stack([1.0 - t, t], axis=1).ravel()
    return sparse.csr_matrix((vals, (rows, cols)), shape=(pts.size, width))


def _interval_max(values: np.ndarray, first: np.ndarray, last: np.ndarray, axis: int) -> np.ndarray:
    """Max of ``values`` over the closed index intervals ``[first, last]`` along ``axis``."""
    head = np.maximum.reduceat(values, first, axis=axis)
    return np.maximum(head, np.take(values, last, axis=axis))


def _bilinear_max(terrain: Terrain, cells: tuple[int, int, int, int], sub: int) -> np.ndarray:
    """Largest bilinear depth over each voxel column's footprint (m).

    The bilinear surface is bilinear within each square between four cell
    centres, so its maximum over a rectangle is reached at a corner of the
    rectangle cut by the centre lines: evaluating on the tensor grid of voxel
    edges and centre lines is exact. Land and unknown count as depth 0 here
    (unknown is handled by the caller).
    """
    r0, r1, c0, c1 = cells
    rows, cols = terrain.shape
    g = np.where(terrain.water, terrain.depth_m, 0.0)
    h0, h1, w0, w1 = max(r0 - 1, 0), min(r1 + 1, rows), max(c0 - 1, 0), min(c1 + 1, cols)
    g = g[h0:h1, w0:w1]
    xs, xf, xl = _eval_points(c0, c1, sub)
    ys, yf, yl = _eval_points(r0, r1, sub)
    wx = _weights(xs, cols, w0, w1 - w0)
    wy = _weights(ys, rows, h0, h1 - h0)
    values = np.asarray(wx @ np.asarray(wy @ g).T).T  # (len(ys), len(xs))
    values = _interval_max(values, xf, xl, axis=1)
    return _interval_max(values, yf, yl, axis=0)


# ---------------------------------------------------------------- sensors


def _block(grid: VoxelGrid, lo_xyz: np.ndarray, hi_xyz: np.ndarray) -> tuple[slice, slice, slice] | None:
    """Voxel index ranges (layer, row, col) of a box in work coordinates; None if outside."""
    _, ny, nx = grid.shape
    i0 = max(math.floor((lo_xyz[0] - grid.x0_m) / grid.size_m), 0)
    i1 = min(math.ceil((hi_xyz[0] - grid.x0_m) / grid.size_m), nx)
    j0 = max(math.floor((grid.y0_m - hi_xyz[1]) / grid.size_m), 0)
    j1 = min(math.ceil((grid.y0_m - lo_xyz[1]) / grid.size_m), ny)
    k0 = max(math.floor(lo_xyz[2] / grid.layer_m), 0)
    k1 = min(math.ceil(hi_xyz[2] / grid.layer_m), grid.layers)
    if i0 >= i1 or j0 >= j1 or k0 >= k1:
        return None
    return slice(k0, k1), slice(j0, j1), slice(i0, i1)


def _block_bounds(grid: VoxelGrid, blk: tuple[slice, slice, slice]):
    """Per-axis voxel bounds of a block: x (I,2), y (J,2), z (K,J,I,2) clipped at the seabed."""
    ks, js, is_ = blk
    i = np.arange(is_.start, is_.stop)
    j = np.arange(js.start, js.stop)
    k = np.arange(ks.start, ks.stop)
    x = grid.x0_m + np.stack([i, i + 1], axis=1) * grid.size_m
    y = grid.y0_m - np.stack([j, j + 1], axis=1) * grid.size_m
    seabed = np.nan_to_num(grid.depth_m[js, is_], nan=np.inf)
    top = (k * grid.layer_m)[:, None, None]
    bottom = np.minimum(top + grid.layer_m, seabed[None])
    z = np.stack(np.broadcast_arrays(top, bottom), axis=-1)
    return x, y, z


def cover_sphere(grid: VoxelGrid, covered: np.ndarray, centre_xyz: np.ndarray, radius_m: float) -> None:
    """Mark voxels whose water part lies wholly inside a ball (in place)."""
    c = np.asarray(centre_xyz, dtype=float)
    blk = _block(grid, c - radius_m, c + radius_m)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    dx = np.abs(x - c[0]).max(axis=1)
    dy = np.abs(y - c[1]).max(axis=1)
    dz = np.abs(z - c[2]).max(axis=-1)
    inside = dz**2 + (dy**2)[None, :, None] + (dx**2)[None, None, :] <= (radius_m + TOLERANCE_M) ** 2
    covered[blk] |= inside


def touch_sphere(grid: VoxelGrid, touched: np.ndarray, centre_xyz: np.ndarray, radius_m: float) -> None:
    """Mark voxels whose water part meets a ball at all (in place; the optimistic check)."""
    c = np.asarray(centre_xyz, dtype=float)
    blk = _block(grid, c - radius_m, c + radius_m)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    dx = np.maximum(np.maximum(x[:, 0] - c[0], c[0] - x[:, 1]), 0.0)
    dy = np.maximum(np.maximum(y[:, 1] - c[1], c[1] - y[:, 0]), 0.0)
    dz = np.maximum(np.maximum(z[..., 0] - c[2], c[2] - z[..., 1]), 0.0)
    near = dz**2 + (dy**2)[None, :, None] + (dx**2)[None, None, :] <= radius_m**2
    touched[blk] |= near


def _cone_frame(apex: np.ndarray, station: np.ndarray, height_m: float, radius_m: float):
    """Axis unit vector and the cone's bounding box (apex plus base disc)."""
    axis = station - apex
    norm = float(np.linalg.norm(axis))
    u = axis / norm
    base = apex + height_m * u
    lo = np.minimum(apex, base - radius_m)
    hi = np.maximum(apex, base + radius_m)
    return u, lo, hi


def _cone_axial_radial(pts: list[np.ndarray], apex: np.ndarray, u: np.ndarray):
    """Axial coordinate t and radial distance q of points (broadcast arrays x, y, z)."""
    d = [p - a for p, a in zip(pts, apex, strict=True)]
    t = d[0] * u[0] + d[1] * u[1] + d[2] * u[2]
    q2 = np.maximum(d[0] ** 2 + d[1] ** 2 + d[2] ** 2 - t**2, 0.0)
    return t, np.sqrt(q2)


def cover_cone(
    grid: VoxelGrid,
    covered: np.ndarray,
    apex_xyz: np.ndarray,
    station_xyz: np.ndarray,
    radius_m: float,
    height_m: float,
) -> None:
    """Mark voxels whose water part lies wholly inside a cone (in place).

    The cone has its apex at the vehicle, its axis towards the station, height
    ``height_m`` and base radius ``radius_m``. It is convex, so a box is inside
    iff its eight corners are.
    """
    apex = np.asarray(apex_xyz, dtype=float)
    u, lo, hi = _cone_frame(apex, np.asarray(station_xyz, dtype=float), height_m, radius_m)
    blk = _block(grid, lo, hi)
    if blk is None:
        return
    x, y, z = _block_bounds(grid, blk)
    slope = radius_m / height_m
    inside = np.ones(z.shape[:-1], dtype=bool)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                px = x[None, None, :, a]
                py = y[None, :, None, b]
                t, q = _cone_axial_radial([px, py, z[..., c]], apex, u)
                inside &= (t >= -TOLERANCE_M) & (t <= height_m + TOLERANCE_M) & (q <= t * slope + TOLERANCE_M)
    covered[blk] |= inside


def touch_cone(
    grid: VoxelGrid,
    touched: np.ndarray,
    apex_xyz: np.ndarray,
    station_xyz: np.ndarray,
    radius_m: float,
    height_m: float,
) -> None:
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
    pts = [x.mean(axis=1)[None, None, :], y.mean(axis=1)[None, :, None], z.mean(axis=-1)]
    t, q = _cone_axial_radial(pts, apex, u)
    dist = _triangle_distance(t, q, height_m, radius_m)
    touched[blk] |= dist <= half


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


# ---------------------------------------------------------------- water


def water_voxels(grid: VoxelGrid) -> np.ndarray:
    """Known-water voxels: water columns whose seabed lies below the voxel's top."""
    top = (np.arange(grid.layers) * grid.layer_m)[:, None, None]
    return (grid.kind == KIND_WATER)[None] & (top < grid.depth_m[None])


def unknown_voxels(grid: VoxelGrid) -> np.ndarray:
    """Voxels of unknown-water columns (every layer)."""
    return np.broadcast_to((grid.kind == KIND_UNKNOWN)[None], grid.shape)
