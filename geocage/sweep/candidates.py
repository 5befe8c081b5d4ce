"""Candidate sighting positions of a sweep: a regular grid over the known water, or a file.

A sweep asks the planner's question at many places at once, so its
candidates live on a regular grid (the *sweep grid*, ``spacing_m`` a side,
north up, its north-west corner at the terrain's): that grid is the raster
``sweep.tif`` is written on. A candidate is the centre of a sweep cell whose
terrain cell is known water; cells over land or unknown water hold no
candidate (nodata in the raster).

Candidates can also come from a file in any OGR format: points are taken as
they are (in file order), polygons are filled with the sweep grid's centres
that fall inside them. A point on land, in unknown water or outside the
raster stays in the table with the reason it was skipped.
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from affine import Affine
from pyproj import CRS, Transformer

from geocage.errors import InputError
from geocage.terrain.read import Terrain

__all__ = ["Candidates", "file_candidates", "grid_candidates", "lonlat", "sweep_grid"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class Candidates:
    """Candidate sightings in the work CRS and the sweep grid they are rastered on.

    Attributes
    ----------
    id : ndarray of int64, shape (n,)
        Stable candidate ids (grid: ``row * cols + col`` of the sweep cell;
        file: the feature order, times a polygon's grid cells).
    x_m, y_m : ndarray of float64
        Positions in the work CRS ``crs``.
    row, col : ndarray of int64
        The sweep-grid cell of each candidate (-1 outside the grid).
    skip : tuple of str
        Empty for a candidate to plan, else why it is skipped ("on land", ...).
    transform : affine.Affine
        Sweep grid to work CRS (cells ``spacing_m`` a side, north up).
    shape : (rows, cols)
        Sweep grid shape.
    crs : pyproj.CRS
        The terrain's work CRS.
    spacing_m : float
        Side of a sweep cell in metres.
    source : str
        "grid" or the candidate file's name.
    """

    id: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    row: np.ndarray
    col: np.ndarray
    skip: tuple[str, ...]
    transform: Affine
    shape: tuple[int, int]
    crs: CRS
    spacing_m: float
    source: str = "grid"

    def __post_init__(self) -> None:
        n = len(self.id)
        for name in ("x_m", "y_m", "row", "col"):
            if len(getattr(self, name)) != n:
                msg = f"candidates: {name} has {len(getattr(self, name))} entries, id has {n}"
                raise InputError(msg)
        if len(self.skip) != n or len(np.unique(self.id)) != n:
            msg = "candidates: skip reasons must match the ids, and ids must be unique"
            raise InputError(msg)

    def __len__(self) -> int:
        return len(self.id)

    def digest(self) -> str:
        """SHA-256 of the positions, ids and grid: part of a sweep's identity (resume check)."""
        h = hashlib.sha256()
        for arr in (self.id, self.x_m, self.y_m, self.row, self.col):
            h.update(np.ascontiguousarray(arr).tobytes())
        h.update("|".join(self.skip).encode())
        h.update(repr((tuple(self.transform), self.shape, self.crs.to_wkt(), self.spacing_m)).encode())
        return h.hexdigest()


def sweep_grid(terrain: Terrain, spacing_m: float) -> tuple[Affine, tuple[int, int]]:
    """The sweep grid over the terrain's bounds: (transform, (rows, cols)).

    Raises
    ------
    InputError
        ``spacing_m`` not a finite positive number, or finer than the terrain's cells.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        msg = f"--spacing-m {spacing_m!r} must be a positive number of metres; give e.g. 2000"
        raise InputError(msg)
    if spacing_m < terrain.cell_size_m:
        msg = (
            f"--spacing-m {spacing_m:g} is finer than the terrain's {terrain.cell_size_m:g} m cells; "
            f"give at least {terrain.cell_size_m:g}"
        )
        raise InputError(msg)
    left, bottom, right, top = terrain.bounds
    cols = max(1, math.ceil((right - left) / spacing_m - 1e-9))
    rows = max(1, math.ceil((top - bottom) / spacing_m - 1e-9))
    return Affine(spacing_m, 0.0, left, 0.0, -spacing_m, top), (rows, cols)


def _why_skipped(terrain: Terrain, x: float, y: float) -> str:
    r, c = terrain.rowcol(x, y)
    if not terrain.contains(r, c):
        return "outside the raster"
    if terrain.water[r, c]:
        return ""
    return "on land" if terrain.land[r, c] else "in unknown water (no data)"


def grid_candidates(terrain: Terrain, *, spacing_m: float, within: object | None = None) -> Candidates:
    """Candidates at the centres of the sweep cells over known water.

    Parameters
    ----------
    terrain : Terrain
    spacing_m : float
        Side of a sweep cell, metres (at least the terrain's cell size).
    within : shapely geometry, optional
        Keep only the centres inside this area (work CRS).
    """
    import shapely

    transform, (rows, cols) = sweep_grid(terrain, spacing_m)
    cc, rr = np.meshgrid(np.arange(cols), np.arange(rows))
    x, y = transform @ (cc.ravel() + 0.5, rr.ravel() + 0.5)
    x, y = np.asarray(x, float), np.asarray(y, float)
    tc, tr = ~terrain.transform @ (x, y)
    tr, tc = np.floor(tr).astype(int), np.floor(tc).astype(int)
    inside = (tr >= 0) & (tr < terrain.shape[0]) & (tc >= 0) & (tc < terrain.shape[1])
    keep = np.zeros(x.shape, bool)
    keep[inside] = terrain.water[tr[inside], tc[inside]]
    if within is not None:
        keep &= shapely.contains_xy(within, x, y)
    ids = np.flatnonzero(keep).astype(np.int64)
    logger.info(
        "sweep grid %d x %d at %.0f m: %d candidates over known water", rows, cols, spacing_m, len(ids)
    )
    return Candidates(
        ids,
        x[keep],
        y[keep],
        rr.ravel()[keep].astype(np.int64),
        cc.ravel()[keep].astype(np.int64),
        ("",) * len(ids),
        transform,
        (rows, cols),
        terrain.crs,
        float(spacing_m),
    )


def file_candidates(terrain: Terrain, path: Path, *, spacing_m: float) -> Candidates:
    """Candidates from an OGR file: its points as given, its polygons filled with sweep-grid centres.

    Raises
    ------
    InputError
        The file cannot be read, has no CRS, or holds no point or polygon.
    """
    import geopandas as gpd
    import shapely

    path = Path(path)
    if not path.exists():
        msg = f"--points {path} does not exist; give a points or polygon file GDAL reads"
        raise InputError(msg)
    try:
        frame = gpd.read_file(path)
    except Exception as exc:  # pyogrio raises several types for unreadable files
        msg = f"--points {path} cannot be read ({exc}); give a points or polygon file GDAL reads"
        raise InputError(msg) from exc
    if frame.crs is None:
        msg = f"--points {path} has no CRS; give the file one (e.g. ogr2ogr -a_srs EPSG:4326)"
        raise InputError(msg)
    geoms = frame.to_crs(terrain.crs).geometry
    geoms = geoms[geoms.notna() & ~geoms.is_empty]
    points = [p for g in geoms if g.geom_type in ("Point", "MultiPoint") for p in getattr(g, "geoms", [g])]
    areas = [g for g in geoms if g.geom_type in ("Polygon", "MultiPolygon")]
    if not points and not areas:
        msg = f"--points {path} holds no point or polygon; give candidate points or an area of interest"
        raise InputError(msg)
    transform, shape = sweep_grid(terrain, spacing_m)
    if areas:
        grid = grid_candidates(terrain, spacing_m=spacing_m, within=shapely.union_all(areas))
        xs, ys = list(grid.x_m), list(grid.y_m)
    else:
        xs, ys = [], []
    xs += [p.x for p in points]
    ys += [p.y for p in points]
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    col, row = ~transform @ (x, y)
    row, col = np.floor(row).astype(np.int64), np.floor(col).astype(np.int64)
    out = (row < 0) | (row >= shape[0]) | (col < 0) | (col >= shape[1])
    row[out], col[out] = -1, -1
    skip = tuple(_why_skipped(terrain, float(a), float(b)) for a, b in zip(x, y, strict=True))
    logger.info("%s: %d candidates (%d skipped)", path.name, len(x), sum(1 for s in skip if s))
    return Candidates(
        np.arange(len(x), dtype=np.int64),
        x,
        y,
        row,
        col,
        skip,
        transform,
        shape,
        terrain.crs,
        float(spacing_m),
        source=path.name,
    )


def lonlat(candidates: Candidates) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) in degrees (WGS 84) of every candidate."""
    to_ll = Transformer.from_crs(candidates.crs, 4326, always_xy=True)
    lon, lat = to_ll.transform(candidates.x_m, candidates.y_m)
    return np.asarray(lon, float), np.asarray(lat, float)
