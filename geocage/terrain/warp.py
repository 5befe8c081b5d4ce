"""The conversion to the metric work grid that only errs towards water.

A source raster that is not already a north-up, square-celled grid in the
work CRS (a lon/lat raster, a rotated or sheared GeoTIFF, a projected raster
with oblong cells) is converted cell by cell, not by nearest neighbour:

* every source cell's footprint is mapped into the work CRS (its corners;
  the bounding box is grown by twice the measured bend of its edges, so it
  holds the true, slightly curved footprint);
* a work cell is **water** where any source water cell overlaps it (shares
  area with it: a common side or corner alone does not count), and its
  depth is the deepest source depth overlapping it, so a wall there is at
  least as tall as the real one;
* else **unknown** where an unknown source cell overlaps it or part of it
  lies beyond the source frame (off the map);
* else **land**: the whole cell is source land.

Why no water path of the source is closed (the property
tests/test_terrain_warp.py checks with hypothesis): the interiors of two
source cells that share a side, with the interior of that side, form one
open connected set, so a curve joins their centres without leaving them.
Such a curve can avoid the work grid's corner points, so it passes from one
work cell to the next only across a common side: the work cells it visits
are 4-connected, and each of them overlaps one of the two source cells. So
the work cells overlapped by a 4-connected chain of source water cells are
one 4-connected set of work water cells. The planner's grid graph
(:mod:`geocage.cage.grid`) joins 4-neighbours of non-land cells with
positive capacity in every neighbourhood (4, 8 and 16); a chain whose work
cells met only at a corner would not be a path there, and this rule never
relies on one. Chains through unknown cells (escape routes) likewise map to
4-connected water or unknown cells. A source grid that already is the work
grid maps each cell onto itself, unchanged.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from affine import Affine
from pyproj import CRS, Transformer

from geocage.errors import InputError

logger = logging.getLogger("geocage.terrain.read")

_WATER, _LAND, _UNKNOWN, _OFFMAP = 1, 2, 3, 0

#: Overlaps thinner than this (in cells) are rounding, not area.
_EPS = 1e-6

#: Widest longitude span (degrees) that one UTM work grid may hold: three zones.
MAX_LON_SPAN_DEG = 18.0


def is_north_up(transform: Affine) -> bool:
    """True if the grid has no rotation or shear terms, columns run east and rows run south."""
    return transform.b == 0.0 and transform.d == 0.0 and transform.a > 0.0 and transform.e < 0.0


def lonlat_extent(transform: Affine, shape: tuple[int, int], crs: CRS) -> tuple[float, float, float, float]:
    """(west, south, east, north) in degrees of a grid's frame (sampled along its edges)."""
    rows, cols = shape
    t = np.linspace(0.0, 1.0, 33)
    c = np.concatenate([t * cols, np.full(33, cols), t[::-1] * cols, np.zeros(33)])
    r = np.concatenate([np.zeros(33), t * rows, np.full(33, rows), t[::-1] * rows])
    x, y = transform @ (c, r)
    lon, lat = Transformer.from_crs(crs, 4326, always_xy=True).transform(np.asarray(x), np.asarray(y))
    lon, lat = np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)
    return float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max())


def check_extent(transform: Affine, shape, src_crs: CRS, target: CRS, path) -> None:
    """Refuse a raster too wide in longitude for one UTM-like work grid (e.g. a whole-world grid).

    Raises
    ------
    InputError
        The frame spans more than :data:`MAX_LON_SPAN_DEG` of longitude and
        would be reprojected into one zone.
    """
    west, south, east, north = lonlat_extent(transform, shape, src_crs)
    span = east - west
    if span > MAX_LON_SPAN_DEG:
        msg = (
            f"{path} spans {span:.0f} degrees of longitude ({west:.2f} to {east:.2f}, lat {south:.2f} to "
            f"{north:.2f}), more than {MAX_LON_SPAN_DEG:.0f} (three UTM zones) for one work grid in "
            f"{target.to_string()}; crop it to the area of the sightings (gdal_translate -projwin W N E S, "
            "or read_terrain(window_lonlat=...))"
        )
        raise InputError(msg)


def work_grid(transform: Affine, shape, src_crs: CRS, target: CRS, corners) -> tuple[Affine, int, int, float]:
    """The north-up, square-celled work grid that covers a source grid.

    North-up sources keep GDAL's default grid (``calculate_default_transform``
    at the finer of its two resolutions), as before; rotated, sheared or
    flipped (south-up) ones get cells as long as the source cell's shorter
    side, so a 100 m grid rotated by 20 degrees stays 100 m. ``corners`` is :func:`corners_in` of
    the source grid.
    """
    from rasterio.warp import calculate_default_transform

    rows, cols = shape
    if is_north_up(transform):
        left, top = transform @ (0, 0)
        right, bottom = transform @ (cols, rows)
        kw = {"left": left, "bottom": bottom, "right": right, "top": top}
        first, _, _ = calculate_default_transform(src_crs.to_wkt(), target.to_wkt(), cols, rows, **kw)
        cell = float(min(abs(first.a), abs(first.e)))
        dst, width, height = calculate_default_transform(
            src_crs.to_wkt(), target.to_wkt(), cols, rows, resolution=(cell, cell), **kw
        )
        return (*_cover_footprint(dst, int(width), int(height), corners), cell)
    xs, ys = corners
    along_cols = np.hypot(np.diff(xs, axis=1), np.diff(ys, axis=1))
    along_rows = np.hypot(np.diff(xs, axis=0), np.diff(ys, axis=0))
    cell = float(min(np.median(along_cols), np.median(along_rows)))
    x0, y1 = float(xs.min()), float(ys.max())
    width = max(1, math.ceil((float(xs.max()) - x0) / cell - 1e-9))
    height = max(1, math.ceil((y1 - float(ys.min())) / cell - 1e-9))
    return Affine(cell, 0.0, x0, 0.0, -cell, y1), width, height, cell


def _cover_footprint(dst: Affine, width: int, height: int, corners):
    """Grow GDAL's default grid by whole cells until it holds every source cell's footprint.

    GDAL sizes its grid from the extent at its own resolution and can leave
    the last source row or column outside; its water must not be dropped.
    """
    fc, fr = ~dst @ corners
    c_lo = min(0, int(np.floor(np.min(fc) - 1e-6)))
    r_lo = min(0, int(np.floor(np.min(fr) - 1e-6)))
    c_hi = max(width, int(np.ceil(np.max(fc) + 1e-6)))
    r_hi = max(height, int(np.ceil(np.max(fr) + 1e-6)))
    return dst @ Affine.translation(c_lo, r_lo), c_hi - c_lo, r_hi - r_lo


def corners_in(transform: Affine, shape, src_crs: CRS, target: CRS):
    """Work-CRS (x, y) of the source grid's cell corners, each of shape (rows + 1, cols + 1)."""
    rows, cols = shape
    c, r = np.meshgrid(np.arange(cols + 1), np.arange(rows + 1))
    x, y = transform @ (c, r)
    if src_crs != target:
        x, y = Transformer.from_crs(src_crs, target, always_xy=True).transform(np.asarray(x), np.asarray(y))
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return xs, ys


def conservative_reproject(
    depth, codes, transform: Affine, src_crs: CRS, target: CRS, dst: Affine, width, height, corners
):
    """Depth and codes on the work grid ``dst`` that only err towards water (see the module docstring).

    Parameters
    ----------
    depth : ndarray of float
        Source depth (positive down, NaN where no data).
    codes : ndarray of uint8
        Source codes: water, land or unknown.
    transform, src_crs
        The source grid (any affine, rotation and shear included).
    target, dst, width, height
        The work CRS and the north-up work grid.
    corners : (xs, ys)
        :func:`corners_in` of the source grid.

    Returns
    -------
    (out_depth, out_shallow, out_codes)
        Work-grid depth (deepest touching water, NaN elsewhere), the
        shallowest touching water (a vehicle's seabed) and codes.
    """
    xs, ys = corners
    inv = ~dst
    fc, fr = inv @ (xs, ys)
    fc, fr = np.asarray(fc, dtype=float), np.asarray(fr, dtype=float)
    bend = _edge_bend(transform, depth.shape, src_crs, target, inv)
    # the work cells whose interior meets the (grown) box: overlaps thinner than
    # _EPS cells are rounding, not area
    pad = 2.0 * bend
    col_lo, col_hi = _cell_extremes(fc)
    row_lo, row_hi = _cell_extremes(fr)
    c0 = np.floor(col_lo - pad + _EPS).astype(np.int64)
    c1 = np.maximum(np.ceil(col_hi + pad - _EPS).astype(np.int64) - 1, c0)
    r0 = np.floor(row_lo - pad + _EPS).astype(np.int64)
    r1 = np.maximum(np.ceil(row_hi + pad - _EPS).astype(np.int64) - 1, r0)
    out_depth = np.full((height, width), -np.inf)
    out_shallow = np.full((height, width), np.inf)  # the shallowest source water: a vehicle's seabed
    touched = np.zeros((4, height, width), dtype=bool)  # by any cell, water, unknown
    flat_codes = codes.ravel()
    flat_depth = np.where(np.isfinite(depth), depth, -np.inf).ravel()
    flat_shallow = np.where(np.isfinite(depth), depth, np.inf).ravel()
    c0, c1, r0, r1 = c0.ravel(), c1.ravel(), r0.ravel(), r1.ravel()
    span_c = int((c1 - c0).max()) + 1
    span_r = int((r1 - r0).max()) + 1
    for dr in range(span_r):
        for dc in range(span_c):
            rr, cc = r0 + dr, c0 + dc
            ok = (rr <= r1) & (cc <= c1) & (rr >= 0) & (cc >= 0) & (rr < height) & (cc < width)
            rr, cc, k = rr[ok], cc[ok], flat_codes[ok]
            touched[0, rr, cc] = True
            wet = k == _WATER
            touched[_WATER, rr[wet], cc[wet]] = True
            np.maximum.at(out_depth, (rr[wet], cc[wet]), flat_depth[ok][wet])
            np.minimum.at(out_shallow, (rr[wet], cc[wet]), flat_shallow[ok][wet])
            unk = k == _UNKNOWN
            touched[_UNKNOWN, rr[unk], cc[unk]] = True
    out_codes = np.full((height, width), _LAND, dtype=np.uint8)
    beyond = ~_inside_frame(dst, width, height, transform, depth.shape, src_crs, target, 8.0 * bend)
    out_codes[touched[_UNKNOWN] | ~touched[0] | beyond] = _UNKNOWN
    out_codes[touched[_WATER]] = _WATER
    out_depth = np.where(out_codes == _WATER, out_depth, np.nan)
    out_shallow = np.where((out_codes == _WATER) & np.isfinite(out_shallow), out_shallow, np.nan)
    return out_depth, out_shallow, out_codes


def _inside_frame(dst: Affine, width, height, transform: Affine, shape, src_crs, target, margin: float):
    """Work cells wholly inside the source frame (their corners inside it by ``margin`` source cells)."""
    c, r = np.meshgrid(np.arange(width + 1), np.arange(height + 1))
    x, y = dst @ (c, r)
    if src_crs != target:
        x, y = Transformer.from_crs(target, src_crs, always_xy=True).transform(np.asarray(x), np.asarray(y))
    sc, sr = ~transform @ (np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    rows, cols = shape
    lo, tol = -_EPS + margin, _EPS - margin
    ok = (sc >= lo) & (sc <= cols + tol) & (sr >= lo) & (sr <= rows + tol)
    return ok[:-1, :-1] & ok[:-1, 1:] & ok[1:, :-1] & ok[1:, 1:]


def _cell_extremes(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per source cell, min and max of a coordinate over its four corners."""
    stack = np.stack([f[:-1, :-1], f[:-1, 1:], f[1:, :-1], f[1:, 1:]])
    return stack.min(axis=0), stack.max(axis=0)


def _edge_bend(transform: Affine, shape, src_crs: CRS, target: CRS, inv: Affine, samples: int = 40) -> float:
    """Largest distance (work cells) of a source cell edge's midpoint from its chord, on a sample of cells.

    Projected, a straight source edge bends; the box of a cell's corners
    grown by twice this bend holds the whole curved cell. The bend changes
    slowly across a grid (at most three UTM zones wide, see
    :func:`check_extent`), so a ``samples`` x ``samples`` lattice of cells,
    frame rows and columns included, measures it.
    """
    if src_crs == target:
        return 0.0
    rows, cols = shape
    r = np.unique(np.linspace(0, rows - 1, samples).round().astype(int))
    c = np.unique(np.linspace(0, cols - 1, samples).round().astype(int))
    cc, rr = (a.ravel().astype(float) for a in np.meshgrid(c, r))
    # for each sampled cell: the top edge (start, mid, end) and the left edge (start, mid, end)
    pc = np.concatenate([cc, cc + 0.5, cc + 1.0, cc, cc, cc])
    pr = np.concatenate([rr, rr, rr, rr, rr + 0.5, rr + 1.0])
    x, y = transform @ (pc, pr)
    tx, ty = Transformer.from_crs(src_crs, target, always_xy=True).transform(np.asarray(x), np.asarray(y))
    fc, fr = inv @ (np.asarray(tx, dtype=float), np.asarray(ty, dtype=float))
    fc, fr = np.asarray(fc).reshape(6, -1), np.asarray(fr).reshape(6, -1)
    top = np.hypot(fc[1] - (fc[0] + fc[2]) / 2, fr[1] - (fr[0] + fr[2]) / 2)
    left = np.hypot(fc[4] - (fc[3] + fc[5]) / 2, fr[4] - (fr[3] + fr[5]) / 2)
    return float(np.nanmax(np.concatenate([top, left])))
