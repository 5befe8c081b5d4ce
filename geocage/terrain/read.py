"""Terrain: bathymetry and coastline in, one metric grid out.

Every later stage works on a :class:`Terrain`: a north-up grid in a projected
metric CRS with square cells, carrying depth (positive down), the water mask
and the cells whose content is unknown (nodata outside a survey mask). The
sign convention of the source raster is resolved here, once, and nowhere else.

Grid conventions (the same as rasterio's): ``depth_m[row, col]``, row 0 is the
northern edge, ``transform @ (col, row)`` is the north-west corner of a cell
and ``transform @ (col + 0.5, row + 0.5)`` its centre.

The private steps of :func:`read_terrain` (value sign, cell classification,
coastline, reprojection) are in :mod:`geocage.terrain.convert`.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from affine import Affine
from pyproj import CRS

from geocage.errors import CRSError, InputError
from geocage.terrain.convert import (
    _LAND,
    _UNKNOWN,
    _WATER,
    _check_choice,
    _classify,
    _decide_values,
    _source_crs_and_window,
    _to_work_grid,
)
from geocage.terrain.warp import lonlat_extent

__all__ = [
    "Terrain",
    "crop_terrain",
    "make_terrain",
    "outside_hint",
    "read_terrain",
    "sha256_coastline",
    "sha256_file",
    "work_crs_for",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """A metric, north-up bathymetry grid with land and unknown-water masks.

    Attributes
    ----------
    depth_m : ndarray of float64, shape (rows, cols)
        Water depth in metres, positive down. 0.0 on land, NaN where unknown.
    water : ndarray of bool
        True where the cell is known water (``depth_m > 0`` or a water cell of
        depth 0 in the source, which keeps a tiny positive depth).
    land : ndarray of bool
        True on land (nodata inside the coastline, elevation >= 0, or inside a
        coastline polygon).
    unknown : ndarray of bool
        True where the source has no data and the cell is not land, for
        example outside a survey mask. The entity may escape through such a
        cell and no wall may rest on it.
    transform : affine.Affine
        Grid to work-CRS coordinates; square cells, north up.
    crs : pyproj.CRS
        The projected metric work CRS.
    cell_size_m : float
        Side of a cell in metres.
    source : str
        Where the terrain came from (file names), for messages and summaries.
    checksums : dict
        SHA-256 of the input files by role ("bathymetry", "coastline").
    conflicts : dict
        Where raster and coastline disagree, from :func:`read_terrain` (zero
        areas without a coastline; empty for :func:`make_terrain`): ``nodata_water_km2`` (raster nodata
        outside the coastline's land), ``land_over_water_km2`` (valid water
        cells under the coastline's land, burned in as land) and
        ``nodata_water_places`` / ``land_over_water_places``: up to five
        ``{"lon", "lat", "area_km2"}`` of the largest patches.
    lonlat_bounds : (west, south, east, north) or None
        The source raster's frame in degrees (WGS 84), for messages.
    land_polygons : shapely geometry or None
        The coastline's land polygons in the work CRS (None without a
        coastline): stations and transits are kept out of them, not only out
        of the land cells (a coarse cell hides a shore that cuts it).
    shallow_m : ndarray of float64 or None
        The shallowest source water depth in each work cell (None: the cell
        depth itself, a grid that is not resampled). ``depth_m`` is the
        deepest, the entity's conservative model (no invented shallows);
        a vehicle holds or passes above this one (:meth:`shallow_at`).
    """

    depth_m: np.ndarray
    water: np.ndarray
    land: np.ndarray
    unknown: np.ndarray
    transform: Affine
    crs: CRS
    cell_size_m: float
    source: str = "terrain"
    checksums: dict[str, str] = field(default_factory=dict)
    conflicts: dict = field(default_factory=dict)
    lonlat_bounds: tuple[float, float, float, float] | None = None
    land_polygons: object | None = None
    shallow_m: np.ndarray | None = None
    _seabed_m: np.ndarray = field(init=False, repr=False)
    _shallow_seabed_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        shape = self.depth_m.shape
        if self.depth_m.ndim != 2:
            msg = f"{self.source}: depth grid must be 2-D, got shape {shape}"
            raise InputError(msg)
        for name in ("water", "land", "unknown"):
            arr = getattr(self, name)
            if arr.shape != shape or arr.dtype != bool:
                msg = f"{self.source}: mask {name!r} must be bool of shape {shape}"
                raise InputError(msg)
        if np.any(self.water & self.land) or np.any(self.water & self.unknown):
            msg = f"{self.source}: water, land and unknown masks overlap"
            raise InputError(msg)
        if not self.crs.is_projected:
            msg = f"{self.source}: work CRS {self.crs.to_string()} is not projected"
            raise CRSError(msg)
        if self.cell_size_m <= 0:
            msg = f"{self.source}: cell size {self.cell_size_m} m must be positive"
            raise InputError(msg)
        seabed = np.where(self.unknown, np.nan, np.where(self.land, 0.0, self.depth_m))
        seabed.flags.writeable = False
        object.__setattr__(self, "_seabed_m", seabed)
        # the water cells' shallowest depth; land and unknown cells hold no seabed a vehicle could be over
        # (the bilinear seabed shoals towards land, and the coastline's polygons keep vehicles off it)
        shallow = np.where(self.water, seabed, np.nan)
        if self.shallow_m is not None:
            if self.shallow_m.shape != shape:
                msg = f"{self.source}: shallow_m must have the depth grid's shape {shape}"
                raise InputError(msg)
            shallow = np.where(self.water, np.fmin(self.shallow_m, seabed), np.nan)
        shallow.flags.writeable = False
        object.__setattr__(self, "_shallow_seabed_m", shallow)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (rows, cols)."""
        return self.depth_m.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) in the work CRS, metres."""
        rows, cols = self.shape
        left, top = self.transform @ (0, 0)
        right, bottom = self.transform @ (cols, rows)
        return (min(left, right), min(bottom, top), max(left, right), max(bottom, top))

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (x_m, y_m) arrays of every cell centre, each of grid shape."""
        rows, cols = self.shape
        c, r = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        x, y = self.transform @ (c, r)
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

    def rowcol(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Return the (row, col) of the cell containing point (x_m, y_m).

        The result may lie outside the grid; check with :meth:`contains`.
        """
        col, row = ~self.transform @ (x_m, y_m)
        return int(np.floor(row)), int(np.floor(col))

    def contains(self, row: int, col: int) -> bool:
        """True if (row, col) is inside the grid."""
        rows, cols = self.shape
        return 0 <= row < rows and 0 <= col < cols

    def depth_at(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Bilinear depth (m, positive down) at points in the work CRS.

        Land counts as depth 0 and unknown as NaN; outside the grid is NaN.
        Bilinear interpolation between cell centres gives a continuous seabed
        for wall areas and station depths.
        """
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        y = np.atleast_1d(np.asarray(y_m, dtype=float))
        col, row = ~self.transform @ (x, y)
        fc = np.asarray(col, dtype=float) - 0.5
        fr = np.asarray(row, dtype=float) - 0.5
        rows, cols = self.shape
        grid = self._seabed_m
        c0 = np.clip(np.floor(fc).astype(int), 0, cols - 1)
        r0 = np.clip(np.floor(fr).astype(int), 0, rows - 1)
        c1 = np.clip(c0 + 1, 0, cols - 1)
        r1 = np.clip(r0 + 1, 0, rows - 1)
        tc = np.clip(fc - c0, 0.0, 1.0)
        tr = np.clip(fr - r0, 0.0, 1.0)
        top = _lerp(grid[r0, c0], grid[r0, c1], tc)
        bottom = _lerp(grid[r1, c0], grid[r1, c1], tc)
        out = _lerp(top, bottom, tr)
        outside = (fc < -0.5) | (fr < -0.5) | (fc > cols - 0.5) | (fr > rows - 0.5)
        out[outside] = np.nan
        return out

    def shallow_at(
        self, x_m: np.ndarray | float, y_m: np.ndarray | float, *, reach_cells: float = 1.0
    ) -> np.ndarray:
        """The shallowest plausible seabed (m, positive down) at points: where a vehicle must stay above.

        The least :attr:`shallow_m` of the water cells whose centre lies
        within ``reach_cells`` cells of the point along both axes. With the
        default 1 these are the cells the bilinear seabed
        (:meth:`depth_at`) draws on (both sides' on a line between centres),
        so no source water those cells hold is shallower than the result.
        Land and unknown cells do not count (the bilinear seabed shoals to
        land; the coastline's polygons keep vehicles off it); a point with no
        water cell near, or outside the grid, is NaN.

        A grid that was not resampled (``shallow_m`` None) is its own source:
        there the result is the least depth of the water cells within
        ``reach_cells - 1`` of the point (the cell holding it, by default).
        A vehicle's seabed is this or the bilinear seabed, whichever is less.
        """
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        y = np.atleast_1d(np.asarray(y_m, dtype=float))
        col, row = ~self.transform @ (x, y)
        fc = np.asarray(col, dtype=float) - 0.5
        fr = np.asarray(row, dtype=float) - 0.5
        if self.shallow_m is None:
            # cells within reach - 1 of the point are those whose centre lies within reach - 1/2
            return self._shallowest_near(fr, fc, max(float(reach_cells) - 0.5, 0.5 - 1e-9))
        return self._shallowest_near(fr, fc, float(reach_cells))

    def vehicle_seabed_at(
        self, x_m: np.ndarray | float, y_m: np.ndarray | float, *, reach_cells: float = 1.0
    ) -> np.ndarray:
        """The seabed a vehicle at points must stay above: the shallowest plausible one (m).

        The bilinear seabed (:meth:`depth_at`, the deepest source depth per
        cell: the entity's model) and :meth:`shallow_at` (``reach_cells``),
        whichever is less; the entity's escape keeps the deepest.
        """
        return np.fmin(self.depth_at(x_m, y_m), self.shallow_at(x_m, y_m, reach_cells=reach_cells))

    def _shallowest_near(self, fr: np.ndarray, fc: np.ndarray, reach_cells: float) -> np.ndarray:
        """Least shallow seabed of the cells whose centre is within ``reach_cells`` of (fr, fc)."""
        rows, cols = self.shape
        grid = self._shallow_seabed_m
        eps = 1e-9
        r_lo = np.clip(np.ceil(fr - reach_cells - eps).astype(int), 0, rows - 1)
        r_hi = np.clip(np.floor(fr + reach_cells + eps).astype(int), 0, rows - 1)
        c_lo = np.clip(np.ceil(fc - reach_cells - eps).astype(int), 0, cols - 1)
        c_hi = np.clip(np.floor(fc + reach_cells + eps).astype(int), 0, cols - 1)
        out = np.full(fr.shape, np.inf)
        span = math.ceil(2 * reach_cells + 2 * eps) + 1
        for dr in range(span):
            for dc in range(span):
                r, c = r_lo + dr, c_lo + dc
                ok = (r <= r_hi) & (c <= c_hi)
                v = grid[np.minimum(r, rows - 1), np.minimum(c, cols - 1)]
                out = np.where(ok, np.fmin(out, v), out)
        outside = (fc < -0.5) | (fr < -0.5) | (fc > cols - 0.5) | (fr > rows - 0.5)
        return np.where(outside | np.isinf(out), np.nan, out)


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation that ignores an end with zero weight (so NaN there does not leak)."""
    with np.errstate(invalid="ignore"):
        mixed = a * (1.0 - t) + b * t
    return np.where(t <= 0.0, a, np.where(t >= 1.0, b, mixed))


def make_terrain(
    depth_m: np.ndarray,
    *,
    cell_size_m: float = 1.0,
    origin_xy_m: tuple[float, float] = (500_000.0, 6_000_000.0),
    crs: CRS | str | int = 32632,
    unknown: np.ndarray | None = None,
    source: str = "synthetic",
) -> Terrain:
    """Build a :class:`Terrain` from a depth array (tests, samples, synthetic grids).

    Parameters
    ----------
    depth_m : array_like, shape (rows, cols)
        Depth in metres, positive down; cells <= 0 are land, NaN is unknown
        (unless ``unknown`` is given).
    cell_size_m : float
        Cell side in metres.
    origin_xy_m : (x, y)
        Work-CRS coordinates of the north-west corner of the grid.
    crs : pyproj.CRS, str or int
        A projected metric CRS (default EPSG:32632).
    unknown : ndarray of bool, optional
        Cells with no data that are not land.
    source : str
        Name used in messages.
    """
    depth = np.asarray(depth_m, dtype=float).copy()
    unk = np.isnan(depth) if unknown is None else np.asarray(unknown, bool) | np.isnan(depth)
    land = ~unk & (depth <= 0)
    water = ~unk & ~land
    depth[land] = 0.0
    depth[unk] = np.nan
    x0, y0 = origin_xy_m
    transform = Affine(cell_size_m, 0.0, x0, 0.0, -cell_size_m, y0)
    return Terrain(
        depth_m=depth,
        water=water,
        land=land,
        unknown=unk,
        transform=transform,
        crs=CRS.from_user_input(crs),
        cell_size_m=float(cell_size_m),
        source=source,
    )


# --------------------------------------------------------------------------
# Reading real terrain
# --------------------------------------------------------------------------

VALUES_CHOICES = ("auto", "elevation", "depth")
NODATA_CHOICES = ("auto", "land", "unknown", "coastline")


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of one file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_SHAPEFILE_PARTS = (".shp", ".shx", ".dbf", ".prj", ".cpg")


def sha256_coastline(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a coastline file, with a shapefile's sidecars.

    Parameters
    ----------
    path : path-like
        The coastline file ``terrain.coastline`` names.

    Returns
    -------
    str
        For a ``.shp`` (any case): SHA-256 over, for each of ``.shp``, ``.shx``,
        ``.dbf``, ``.prj``, ``.cpg`` in that order whose file exists beside it
        (same stem; the lower-case suffix tried first, then the upper-case
        one), ``suffix.encode()`` + ``len(data)`` as 8 little-endian bytes +
        ``data``. Any other file: :func:`sha256_file`.

    Notes
    -----
    A changed ``.prj`` moves every land polygon, so it has to change the
    digest ``summary.json`` records; ``geocage verify`` computes the same
    digest on its own.
    """
    path = Path(path)
    if path.suffix.lower() != ".shp":
        return sha256_file(path)
    digest = hashlib.sha256()
    for suffix in _SHAPEFILE_PARTS:
        for candidate in (path.with_suffix(suffix), path.with_suffix(suffix.upper())):
            if candidate.is_file():
                data = candidate.read_bytes()
                digest.update(suffix.encode() + len(data).to_bytes(8, "little") + data)
                break
    return digest.hexdigest()


def work_crs_for(lon_deg: float, lat_deg: float) -> CRS:
    """The UTM zone of a point, or UPS beyond 84N / 80S (WGS 84)."""
    if lat_deg > 84.0:
        return CRS.from_epsg(32661)
    if lat_deg < -80.0:
        return CRS.from_epsg(32761)
    zone = int(np.floor((lon_deg + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat_deg >= 0 else 32700) + zone)


def read_terrain(
    bathymetry: str | os.PathLike[str],
    coastline: str | os.PathLike[str] | None = None,
    *,
    values: str = "auto",
    nodata: str = "auto",
    work_crs: CRS | str | int | None = None,
    window_lonlat: tuple[float, float, float, float] | None = None,
) -> Terrain:
    """Read a bathymetry raster (and optional coastline) into a metric :class:`Terrain`.

    Parameters
    ----------
    bathymetry : path
        Any raster GDAL reads (GeoTIFF, BAG, netCDF, ...), band 1. A raster
        that is not a north-up square grid in the work CRS (lon/lat, rotated
        or sheared, oblong cells) is converted so that it only errs towards
        water (:mod:`geocage.terrain.warp`): a work cell is water where any
        source water overlaps it, at the deepest depth there, and land only
        where all of it is source land. One spanning more than 18 degrees of
        longitude is refused.
    coastline : path, optional
        Land polygons or coastline lines in any CRS and any format GDAL/OGR
        reads (shapefile, GeoPackage, GeoJSON). Burned in as land (cells
        whose centre it covers). Open lines, as in extracts clipped at the
        frame, are closed against the raster frame with land on their right
        (:mod:`geocage.terrain.coast`). Where it and the raster disagree is
        measured in :attr:`Terrain.conflicts`.
    values : {"auto", "elevation", "depth"}
        What the raster stores. "elevation": metres positive up (negative
        below sea level). "depth": metres positive down. "auto" decides from
        the band description / metadata, else from the value range (any
        negative value means elevation), and logs the decision.
    nodata : {"auto", "land", "unknown", "coastline"}
        What a nodata cell means. "land": always land. "unknown": water of
        unknown depth (the entity may escape through it, no wall rests on it).
        "coastline": land where the coastline covers or touches the cell,
        else unknown (a survey mask, as in the Firth of Lorn); nodata
        pockets that do not reach the map frame are land (rocks missing
        from the coastline: no escape leads through them). "auto": with a
        coastline, land where the coastline covers or touches the cell and
        unknown water where it does not (the coastline calls it water, so
        no wall rests on it); without one, "land". Under "land" with a
        coastline, nodata the coastline calls water stays land and is
        logged as a warning with its area.
    work_crs : CRS, optional
        Projected metric CRS to compute in. Default: the raster's own CRS if
        projected in metres, else the UTM zone of the raster's centre (UPS
        beyond 84N / 80S).
    window_lonlat : (west, south, east, north), optional
        Read only this part of the raster (degrees, WGS 84).

    Returns
    -------
    Terrain

    Raises
    ------
    InputError
        Missing or unreadable file, no water, an empty coastline or one far
        from the raster, a raster too wide for one work grid, a bad option
        value.
    CRSError
        The raster has no CRS, or ``work_crs`` is not projected in metres.
    """
    import rasterio
    from rasterio.errors import RasterioError

    path = Path(bathymetry)
    _check_choice("terrain.values", values, VALUES_CHOICES)
    _check_choice("terrain.nodata", nodata, NODATA_CHOICES)
    if not path.is_file():
        msg = f"bathymetry file {path} does not exist; check terrain.bathymetry"
        raise InputError(msg)
    try:
        with rasterio.open(path) as ds:
            src_crs, window = _source_crs_and_window(ds, path, window_lonlat)
            band = ds.read(1, window=window, masked=True).astype("float64")
            src_transform = ds.window_transform(window) if window is not None else ds.transform
            hints = " ".join(
                filter(None, [*(ds.descriptions or ()), *ds.tags().values(), *ds.tags(1).values()])
            )
            units = " ".join(u for u in (ds.units or ()) if u)
    except RasterioError as exc:
        msg = f"cannot read bathymetry {path}: {exc}; give a raster GDAL can open (GeoTIFF, BAG, netCDF)"
        raise InputError(msg) from exc
    raw = band.filled(np.nan)
    raw[~np.isfinite(raw)] = np.nan
    kind = _decide_values(values, raw, f"{hints} {units}", path)
    depth = -raw if kind == "elevation" else raw
    codes, conflicts = _classify(depth, src_transform, src_crs, coastline, nodata, path)
    target = _work_crs(work_crs, src_crs, src_transform, depth.shape, path)
    extent = lonlat_extent(src_transform, depth.shape, src_crs)
    depth, shallow, codes, transform, cell = _to_work_grid(depth, codes, src_transform, src_crs, target, path)
    water = codes == _WATER
    if not water.any():
        msg = f"{path} has no water cells (depth > 0); check terrain.values ({kind}) and the coastline"
        raise InputError(msg)
    land = codes == _LAND
    unknown = codes == _UNKNOWN
    depth = np.where(water, depth, np.where(land, 0.0, np.nan))
    checksums = {"bathymetry": sha256_file(path)}
    if coastline is not None:
        checksums["coastline"] = sha256_coastline(coastline)
    source = path.name if coastline is None else f"{path.name} + {Path(coastline).name}"
    logger.info(
        "terrain %s: %d x %d cells of %.1f m in %s; %d water, %d land, %d unknown",
        source,
        depth.shape[1],
        depth.shape[0],
        cell,
        target.to_string(),
        int(water.sum()),
        int(land.sum()),
        int(unknown.sum()),
    )
    return Terrain(
        depth_m=depth,
        water=water,
        land=land,
        unknown=unknown,
        transform=transform,
        crs=target,
        cell_size_m=cell,
        source=source,
        checksums=checksums,
        conflicts=conflicts,
        lonlat_bounds=extent,
        land_polygons=None if coastline is None else _land_polygons(coastline, target),
        shallow_m=shallow,
    )


def outside_hint(terrain: Terrain, x_m: float, y_m: float) -> str:
    """Words for a message about a point outside the raster: its lon/lat extent, and a swap if that fits.

    Returns ``""`` when the terrain does not know its source extent (a
    synthetic grid). A point whose lon and lat, swapped, fall inside the
    extent gets "lon and lat look swapped".
    """
    if terrain.lonlat_bounds is None:
        return ""
    from pyproj import Transformer

    west, south, east, north = terrain.lonlat_bounds
    lon, lat = Transformer.from_crs(terrain.crs, 4326, always_xy=True).transform(x_m, y_m)
    text = f" (its extent is lon {west:.5f} to {east:.5f}, lat {south:.5f} to {north:.5f})"
    if west <= lat <= east and south <= lon <= north:
        text += f"; lon and lat look swapped: try lon = {lat:.5f}, lat = {lon:.5f}"
    return text


def _land_polygons(coastline, crs: CRS):
    """The coastline's land (polygons, and closed lines polygonized) in the work CRS, as one geometry."""
    import geopandas as gpd
    import shapely

    geoms = gpd.read_file(coastline).to_crs(crs).geometry
    geoms = [g for g in geoms if g is not None and not g.is_empty]
    lines = [g for g in geoms if g.geom_type in ("LineString", "MultiLineString", "LinearRing")]
    polys = [g for g in geoms if g.geom_type in ("Polygon", "MultiPolygon")]
    polys += list(shapely.get_parts(shapely.polygonize(lines))) if lines else []
    land = shapely.union_all(shapely.make_valid(np.array(polys, dtype=object))) if polys else None
    if land is not None:
        shapely.prepare(land)
    return land


def _work_crs(work_crs, src_crs: CRS, transform, shape, path: Path) -> CRS:
    if work_crs is not None:
        target = CRS.from_user_input(work_crs)
        if not target.is_projected or target.axis_info[0].unit_name not in ("metre", "meter"):
            msg = f"work CRS {target.to_string()} must be projected in metres; use a UTM zone"
            raise CRSError(msg)
        return target
    if src_crs.is_projected and src_crs.axis_info[0].unit_name in ("metre", "meter"):
        return src_crs
    if not src_crs.is_geographic:
        msg = f"{path} CRS {src_crs.to_string()} is neither geographic nor metric; reproject it"
        raise CRSError(msg)
    from pyproj import Transformer

    rows, cols = shape
    x, y = transform @ (cols / 2, rows / 2)
    lon, lat = Transformer.from_crs(src_crs, 4326, always_xy=True).transform(x, y)
    return work_crs_for(lon, lat)


def crop_terrain(terrain: Terrain, rows: tuple[int, int], cols: tuple[int, int]) -> Terrain:
    """The window ``rows[0]:rows[1], cols[0]:cols[1]`` of a terrain (clipped to the grid)."""
    r0, r1 = max(0, rows[0]), min(terrain.shape[0], rows[1])
    c0, c1 = max(0, cols[0]), min(terrain.shape[1], cols[1])
    win = (slice(r0, r1), slice(c0, c1))
    return Terrain(
        depth_m=terrain.depth_m[win],
        water=terrain.water[win],
        land=terrain.land[win],
        unknown=terrain.unknown[win],
        transform=terrain.transform @ Affine.translation(c0, r0),
        crs=terrain.crs,
        cell_size_m=terrain.cell_size_m,
        source=f"{terrain.source} [rows {r0}:{r1}, cols {c0}:{c1}]",
        checksums=terrain.checksums,
        conflicts=terrain.conflicts,
        lonlat_bounds=terrain.lonlat_bounds,
        shallow_m=None if terrain.shallow_m is None else terrain.shallow_m[win],
    )
