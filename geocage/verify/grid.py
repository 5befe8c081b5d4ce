"""The voxel water model of :mod:`geocage.verify.check` (private), on the source raster's cells.

The fine grid is a window of whole *source* cells (the raster at its own
resolution and CRS, :class:`~geocage.verify.source.SourceGrid`), each split
into ``sub x sub`` voxel columns, stacked in layers of ``layer_m`` from the
surface down. Arrays are indexed ``[layer, row, col]``; row 0 is the northern
edge of the window, layer 0 touches the sea surface. Each column's four
corners are known in the metric work CRS (``corner_x_m``, ``corner_y_m``):
sensors and distances are measured there, so a lon/lat raster is never
resampled; the station geometry is what gets projected.

The model, and why every choice is conservative (never "closed" when a path
exists):

* Horizontally the source masks are the truth: a land cell is a solid
  column, an unknown cell is open water of unknown depth (an exit at every
  depth, whatever covers it), a water cell is water. Voxels are aligned with
  cells, so a voxel lies in exactly one cell.
* The seabed under a water voxel column is the larger of the cell's depth
  and the largest bilinear depth over the column's footprint; a water cell
  beside unknown water or on the map frame gets the full depth of the window.
  A voxel is water if its top lies above that seabed.
* A voxel is covered only if the part of it that can hold water lies wholly
  inside one sensor. Sensors are convex, so a box lies inside one iff its
  eight corners do (for a lon/lat raster the column's footprint is the
  quadrilateral of its projected corners; over a voxel its sides bend by far
  less than the 1 mm tolerance).
* Open voxels (water, not covered) are joined through shared faces
  (6-connectivity): a continuous undetected path passes from voxel to voxel
  through points that are neither sensed nor solid, so the voxels around each
  such point are all open.

The flood over the open voxels is in :mod:`geocage.verify.flood`, the sensors
in :mod:`geocage.verify.sensors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from affine import Affine
from scipy import ndimage, sparse

from geocage.verify.source import SourceGrid

KIND_SOLID, KIND_WATER, KIND_UNKNOWN = 0, 1, 2
TOLERANCE_M = 1e-3
"""Slack on sensor sizes for rounding of the plan's coordinates (1 mm)."""


@dataclass(frozen=True, slots=True, eq=False)
class VoxelGrid:
    """The fine voxel window: geometry, per-column seabed and kind.

    Attributes
    ----------
    cells : (row0, row1, col0, col1)
        The window in source cells (half-open).
    sub : int
        Voxel columns per cell side.
    size_m, layer_m : float
        Largest horizontal voxel side (m) and layer thickness (m, the smallest side).
    layers : int
        Number of layers (the deepest seabed of the window, rounded up).
    src_transform : Affine
        Voxel-column indices to raster-CRS coordinates.
    corner_x_m, corner_y_m : ndarray (ny + 1, nx + 1)
        Work-CRS coordinates of the voxel columns' corners.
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
    src_transform: Affine
    corner_x_m: np.ndarray
    corner_y_m: np.ndarray
    depth_m: np.ndarray
    kind: np.ndarray
    frame: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """(layers, rows, cols) of the voxel arrays."""
        return (self.layers, *self.depth_m.shape)

    def centre_xyz(self, k: np.ndarray, j: np.ndarray, i: np.ndarray) -> tuple[np.ndarray, ...]:
        """Work-CRS x, y and depth of voxel centres; depth is mid-water of the voxel."""
        j, i = np.asarray(j), np.asarray(i)
        cx, cy = self.corner_x_m, self.corner_y_m
        x = 0.25 * (cx[j, i] + cx[j + 1, i] + cx[j, i + 1] + cx[j + 1, i + 1])
        y = 0.25 * (cy[j, i] + cy[j + 1, i] + cy[j, i + 1] + cy[j + 1, i + 1])
        top = np.asarray(k) * self.layer_m
        bottom = np.minimum(top + self.layer_m, np.nan_to_num(self.depth_m[j, i], nan=np.inf))
        return x, y, 0.5 * (top + bottom)

    def work_to_ji(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of work-CRS points in the voxel-column grid."""
        from pyproj import Transformer

        tf = Transformer.from_crs(self._work_crs, self._src_crs, always_xy=True)
        sx, sy = tf.transform(np.asarray(x_m, float), np.asarray(y_m, float))
        col, row = ~self.src_transform @ (np.asarray(sx), np.asarray(sy))
        return np.asarray(row, float), np.asarray(col, float)

    _src_crs: object = None
    _work_crs: object = None


def max_depth_estimate_m(src: SourceGrid, cells: tuple[int, int, int, int]) -> float:
    """Deepest cell of the window and its one-cell halo (m), 0 if all land."""
    r0, r1, c0, c1 = cells
    block = src.depth_m[max(r0 - 1, 0) : r1 + 1, max(c0 - 1, 0) : c1 + 1]
    finite = block[np.isfinite(block)]
    return float(finite.max()) if finite.size else 0.0


def voxel_sides_m(src: SourceGrid, sub: int) -> tuple[float, float]:
    """(largest, smallest) horizontal voxel side in metres (upper bound, lower bound)."""
    hi = max(src.cell_dx_m, src.cell_dy_m) * (1.0 if src.crs.is_projected else 1.05)
    return hi / sub, min(src.cell_dx_m, src.cell_dy_m) / sub


def build_grid(src: SourceGrid, cells: tuple[int, int, int, int], sub: int) -> VoxelGrid:
    """The voxel window over source ``cells`` with ``sub`` voxels per cell side."""
    r0, r1, c0, c1 = cells
    rows, cols = src.shape
    rep = np.ones((sub, sub), dtype=np.uint8)
    kind_cells = np.full((r1 - r0, c1 - c0), KIND_SOLID, dtype=np.uint8)
    kind_cells[src.water[r0:r1, c0:c1]] = KIND_WATER
    kind_cells[src.unknown[r0:r1, c0:c1]] = KIND_UNKNOWN
    kind = np.kron(kind_cells, rep)
    cell_depth = np.kron(np.nan_to_num(src.depth_m[r0:r1, c0:c1], nan=0.0), rep.astype(float))
    depth = np.maximum(cell_depth, _bilinear_max(src, cells, sub))
    depth[kind != KIND_WATER] = 0.0
    deepest = float(depth.max()) if depth.size else 0.0
    border = ndimage.binary_dilation(src.unknown, structure=np.ones((3, 3), bool))
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    full = np.kron(border[r0:r1, c0:c1] & src.water[r0:r1, c0:c1], rep).astype(bool)
    deepest = max(deepest, max_depth_estimate_m(src, cells))
    depth[full] = deepest
    depth[kind == KIND_UNKNOWN] = np.nan
    frame = np.zeros(depth.shape, dtype=bool)
    frame[0, :] |= r0 == 0
    frame[-1, :] |= r1 == rows
    frame[:, 0] |= c0 == 0
    frame[:, -1] |= c1 == cols
    size, layer = voxel_sides_m(src, sub)
    layers = max(1, math.ceil(deepest / layer - 1e-9))
    vt = src.transform @ Affine.translation(c0, r0) @ Affine.scale(1.0 / sub)
    ny, nx = depth.shape
    jj, ii = np.meshgrid(np.arange(ny + 1), np.arange(nx + 1), indexing="ij")
    sx, sy = vt @ (ii.astype(float), jj.astype(float))
    if src.crs.equals(src.work_crs):
        wx, wy = np.asarray(sx, float), np.asarray(sy, float)
    else:
        wx, wy = src.to_work().transform(np.asarray(sx, float), np.asarray(sy, float))
        wx, wy = np.asarray(wx), np.asarray(wy)
    return VoxelGrid(cells, sub, size, layer, layers, vt, wx, wy, depth, kind, frame, src.crs, src.work_crs)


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

    Bilinear between cell centres, clamped at the grid edge (the planner's seabed model).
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


def _bilinear_max(src: SourceGrid, cells: tuple[int, int, int, int], sub: int) -> np.ndarray:
    """Largest bilinear depth over each voxel column's footprint (m).

    The bilinear surface is bilinear within each square between four cell
    centres, so its maximum over a rectangle is reached at a corner of the
    rectangle cut by the centre lines: evaluating on the tensor grid of voxel
    edges and centre lines is exact. Land and unknown count as depth 0 here
    (unknown is handled by the caller).
    """
    r0, r1, c0, c1 = cells
    rows, cols = src.shape
    g = np.where(src.water, src.depth_m, 0.0)
    h0, h1, w0, w1 = max(r0 - 1, 0), min(r1 + 1, rows), max(c0 - 1, 0), min(c1 + 1, cols)
    g = g[h0:h1, w0:w1]
    xs, xf, xl = _eval_points(c0, c1, sub)
    ys, yf, yl = _eval_points(r0, r1, sub)
    wx = _weights(xs, cols, w0, w1 - w0)
    wy = _weights(ys, rows, h0, h1 - h0)
    values = np.asarray(wx @ np.asarray(wy @ g).T).T  # (len(ys), len(xs))
    values = _interval_max(values, xf, xl, axis=1)
    return _interval_max(values, yf, yl, axis=0)


# ---------------------------------------------------------------- water


def water_voxels(grid: VoxelGrid) -> np.ndarray:
    """Known-water voxels: water columns whose seabed lies below the voxel's top."""
    top = (np.arange(grid.layers) * grid.layer_m)[:, None, None]
    return (grid.kind == KIND_WATER)[None] & (top < grid.depth_m[None])


def unknown_voxels(grid: VoxelGrid) -> np.ndarray:
    """Voxels of unknown-water columns (every layer)."""
    return np.broadcast_to((grid.kind == KIND_UNKNOWN)[None], grid.shape)
