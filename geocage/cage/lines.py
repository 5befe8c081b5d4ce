"""Cage lines for :mod:`geocage.cage.cut` (private): the smoothed trace of a cut and its wall area.

:func:`trace_cage` turns the source side of a cut (a cell mask) into the
surface line of the wall, and :func:`measure_wall` integrates the seabed
along it; both are re-exported from :mod:`geocage.cage.cut`, whose module notes
("Cage lines") say how the line is drawn and measured. They are separate
from the max-flow part of :mod:`geocage.cage.cut` because they only need the
inside mask and the terrain (contouring, shapely, rasterio), not the graph.
"""

from __future__ import annotations

import itertools

import numpy as np
import shapely
from affine import Affine
from scipy import ndimage
from shapely.geometry import MultiLineString, MultiPolygon, Polygon, box, shape

from geocage.cage.maxflow import LINE_CLAMP, line_field
from geocage.terrain.read import Terrain

__all__ = ["measure_wall", "trace_cage"]


def _to_world(terrain: Terrain, points: np.ndarray, origin: tuple[int, int]) -> np.ndarray:
    """Padded-window (col, row) index coordinates to work-CRS (x, y)."""
    col = points[:, 0] - 0.5 + origin[0]  # pad of one cell; cell centre at index + 0.5
    row = points[:, 1] - 0.5 + origin[1]
    t = terrain.transform
    return np.column_stack([t.a * col + t.b * row + t.c, t.d * col + t.e * row + t.f])


def _filled_region(
    terrain: Terrain, field: np.ndarray, origin: tuple[int, int] = (0, 0)
) -> Polygon | MultiPolygon:
    """Polygon of ``field >= 0.5`` (a window at (col, row) ``origin``), with a zero pad."""
    import contourpy

    padded = np.pad(field, 1, constant_values=0.0)
    gen = contourpy.contour_generator(z=padded, fill_type="OuterOffset")
    points, offsets = gen.filled(0.5, max(2.0, float(padded.max()) + 1.0))
    polygons = []
    for pts, offs in zip(points, offsets, strict=True):
        rings = [_to_world(terrain, pts[a:b], origin) for a, b in itertools.pairwise(offs)]
        polygons.append(Polygon(rings[0], rings[1:]))
    region = shapely.union_all(polygons) if polygons else Polygon()
    return region if isinstance(region, Polygon | MultiPolygon) else MultiPolygon()


def _land_near(terrain: Terrain, bounds: tuple[float, float, float, float]):
    """Land polygons (cell squares) of the cells that meet ``bounds`` (work CRS)."""
    from rasterio.features import shapes

    inv = ~terrain.transform
    cols, rows = inv @ (np.array(bounds[0::2]), np.array(bounds[1::2]))
    r0, r1 = max(int(np.floor(rows.min())) - 1, 0), min(int(np.ceil(rows.max())) + 1, terrain.shape[0])
    c0, c1 = max(int(np.floor(cols.min())) - 1, 0), min(int(np.ceil(cols.max())) + 1, terrain.shape[1])
    land = terrain.land[r0:r1, c0:c1]
    if not land.any():
        return Polygon()
    transform = terrain.transform @ Affine.translation(c0, r0)
    geoms = [
        shape(geom)
        for geom, _ in shapes(land.astype(np.uint8), mask=land, connectivity=8, transform=transform)
    ]
    return shapely.union_all(geoms)


def trace_cage(terrain: Terrain, inside: np.ndarray) -> tuple[Polygon | MultiPolygon, MultiLineString]:
    """Smooth surface trace of the wall around an inside region.

    Parameters
    ----------
    terrain : Terrain
    inside : ndarray of bool, grid shape
        The source side of a cut (non-land cells).

    Returns
    -------
    region : Polygon or MultiPolygon
        Smoothed inside region (work CRS), containing every inside cell
        centre and no other non-land cell centre.
    lines : MultiLineString
        The boundary of ``region`` over water and inside the frame.
    """
    if not inside.any():
        return Polygon(), MultiLineString()
    rows, cols = np.nonzero(inside)
    margin = 6  # > 4 sigma of the blur: the window does not change the line
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, terrain.shape[0])
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, terrain.shape[1])
    field = line_field(terrain.land[r0:r1, c0:c1], inside[r0:r1, c0:c1])
    # A window side inside the map is outside the cut (only land can be on the inside side there,
    # 6 cells from any inside cell), so rings close over land; on the frame the zero pad does it.
    rim = np.zeros(field.shape, bool)
    rim[0, :] |= r0 > 0
    rim[-1, :] |= r1 < terrain.shape[0]
    rim[:, 0] |= c0 > 0
    rim[:, -1] |= c1 < terrain.shape[1]
    field[rim] = np.minimum(field[rim], 0.5 - LINE_CLAMP)
    region = _filled_region(terrain, field, (int(c0), int(r0)))
    frame = box(*terrain.bounds)
    lines = shapely.intersection(region.boundary, frame)
    if lines.is_empty:
        return region, MultiLineString()
    land = _land_near(terrain, lines.bounds)
    if not land.is_empty:
        lines = shapely.difference(lines, land)
    lines = shapely.line_merge(lines) if not lines.is_empty else lines
    parts = [g for g in shapely.get_parts(lines) if isinstance(g, shapely.LineString) and g.length > 0]
    return region, MultiLineString(parts)


def measure_wall(terrain: Terrain, lines: MultiLineString) -> tuple[float, float]:
    """Wall area (``∫ depth ds``, m²) and length (m) along cage lines.

    The lines are densified to a quarter cell and the bilinear seabed
    (:meth:`Terrain.depth_at`, 0 on land) is integrated with the trapezoid
    rule. Next to unknown cells, where the seabed is not known, the nearest
    known water depth stands in.
    """
    if lines.is_empty:
        return 0.0, 0.0
    parts = list(shapely.get_parts(shapely.segmentize(lines, terrain.cell_size_m / 4.0)))
    coords = [shapely.get_coordinates(part) for part in parts]
    xy = np.concatenate(coords)
    depth = terrain.depth_at(xy[:, 0], xy[:, 1])
    if np.isnan(depth).any():
        depth = np.where(np.isnan(depth), _nearest_depth(terrain, xy), depth)
    total, start = 0.0, 0
    for part_xy in coords:
        d = depth[start : start + len(part_xy)]
        start += len(part_xy)
        seg = np.hypot(np.diff(part_xy[:, 0]), np.diff(part_xy[:, 1]))
        total += float(np.sum(seg * 0.5 * (d[1:] + d[:-1])))
    return total, float(lines.length)


def _nearest_depth(terrain: Terrain, xy: np.ndarray) -> np.ndarray:
    """Depth of the nearest known cell (water or land) to each point."""
    known = ~terrain.unknown
    if not known.any():
        return np.zeros(len(xy))
    idx = ndimage.distance_transform_edt(~known, return_distances=False, return_indices=True)
    col, row = ~terrain.transform @ (xy[:, 0], xy[:, 1])
    r = np.clip(np.floor(row).astype(int), 0, terrain.shape[0] - 1)
    c = np.clip(np.floor(col).astype(int), 0, terrain.shape[1] - 1)
    filled = np.where(terrain.land, 0.0, np.nan_to_num(terrain.depth_m, nan=0.0))
    return filled[idx[0][r, c], idx[1][r, c]]
