"""The source terrain as verify reads it: the raster at its own resolution and CRS, and the coastline.

``geocage verify`` must see what the user's data says, not what the planner's
conversion made of it, so a fault in that conversion (a channel closed by
resampling, a coast moved by half a cell) shows up as a leak. This module is
verify's own reading, sharing no code with :mod:`geocage.terrain`: it reads
band 1 of the raster with rasterio, decides whether it stores elevation or
depth, classifies every *source* cell as water, land or unknown under the
plan's ``terrain.values`` and ``terrain.nodata`` options, and burns the
coastline polygons (read with pyogrio, reprojected with pyproj) into the
source grid. Nothing is resampled: a source water cell stays water.

The option meanings follow the planner's documentation (``read_terrain``):

* ``values``: "elevation" (positive up), "depth" (positive down) or "auto"
  (metadata, else any negative value means elevation).
* ``nodata``: "land"; "unknown" (water of unknown depth: an escape route, no
  wall rests on it); "coastline" (land where the coastline covers or touches
  the cell, else unknown; pockets of unknown that do not reach the frame are
  land). "auto" with a coastline: land where the coastline covers or touches
  the cell, unknown water where it does not (the coastline calls it water),
  pockets included; without one, "land".
* A raster water cell whose centre lies inside a coastline polygon is land
  (the user's coastline says so).

:class:`SourceGrid` is the type the voxel model and the flood both use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from affine import Affine
from pyproj import CRS, Geod, Transformer

from geocage.errors import InputError

__all__ = ["SourceGrid", "read_source", "scale_factors", "utm_of_raster"]

_AUTO_HINTS_ELEVATION = ("elev", "height", "topo")


@dataclass(frozen=True, slots=True, eq=False)
class SourceGrid:
    """The source raster's cells, classified, in the raster's own CRS.

    Attributes
    ----------
    depth_m : ndarray (rows, cols)
        Depth, positive down; 0 on land, NaN where unknown.
    water, land, unknown : ndarray of bool
        Exactly one is true per cell.
    transform : Affine
        Cell indices to raster-CRS coordinates (north up).
    crs : pyproj.CRS
        The raster's CRS (may be geographic).
    work_crs : pyproj.CRS
        The metric CRS sensors, transits and distances are measured in.
    cell_dx_m, cell_dy_m : float
        A lower bound of a cell's east-west and north-south sides in metres
        over the whole raster (exact for a projected raster).
    source : str
        File names, for messages.
    """

    depth_m: np.ndarray
    water: np.ndarray
    land: np.ndarray
    unknown: np.ndarray
    transform: Affine
    crs: CRS
    work_crs: CRS
    cell_dx_m: float
    cell_dy_m: float
    source: str

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth_m.shape  # type: ignore[return-value]

    @property
    def cell_max_m(self) -> float:
        """An upper bound of a cell's diagonal in metres (for tolerances)."""
        return 1.01 * math.hypot(self.cell_dx_m, self.cell_dy_m) * (1.0 if self.crs.is_projected else 1.05)

    def to_work(self) -> Transformer:
        return Transformer.from_crs(self.crs, self.work_crs, always_xy=True)

    def from_work(self) -> Transformer:
        return Transformer.from_crs(self.work_crs, self.crs, always_xy=True)

    def work_to_rc(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of work-CRS points."""
        sx, sy = self.from_work().transform(np.asarray(x_m, float), np.asarray(y_m, float))
        col, row = ~self.transform @ (np.asarray(sx), np.asarray(sy))
        return np.asarray(row, float), np.asarray(col, float)

    def cell_centres_work(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y = self.transform @ (np.asarray(cols) + 0.5, np.asarray(rows) + 0.5)
        wx, wy = self.to_work().transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(wx), np.asarray(wy)


def _fail(what: str, fix: str) -> InputError:
    return InputError(f"{what}; {fix}")


def read_source(
    bathymetry: Path, coastline: Path | None, *, values: str, nodata: str, work_crs: CRS
) -> SourceGrid:
    """Read and classify the source raster (and coastline) without resampling."""
    import rasterio
    from rasterio.errors import RasterioError

    try:
        with rasterio.open(bathymetry) as ds:
            if ds.crs is None:
                raise _fail(
                    f"{bathymetry} has no CRS", "assign one (gdal_edit.py -a_srs) and re-run geocage plan"
                )
            crs = CRS.from_user_input(ds.crs.to_wkt())
            transform = ds.transform
            band = ds.read(1, masked=True).astype("float64")
            hints = " ".join(
                filter(None, [*(ds.descriptions or ()), *ds.tags().values(), *ds.tags(1).values()])
            )
            hints += " " + " ".join(u for u in (ds.units or ()) if u)
    except RasterioError as exc:
        raise _fail(f"cannot read bathymetry {bathymetry}: {exc}", "restore the file") from exc
    if transform.b != 0 or transform.d != 0 or transform.a <= 0 or transform.e >= 0:
        raise _fail(
            f"{bathymetry} is not a north-up grid (transform {tuple(transform)[:6]})",
            "warp it north-up (gdalwarp) and re-run geocage plan",
        )
    raw = band.filled(np.nan)
    raw[~np.isfinite(raw)] = np.nan
    depth = -raw if _values(values, raw, hints, bathymetry) == "elevation" else raw
    nod = np.isnan(depth)
    water = ~nod & (depth > 0)
    land = ~nod & ~water
    unknown = np.zeros_like(water)
    mode = nodata if nodata != "auto" else ("auto" if coastline is not None else "land")
    if coastline is not None:
        inside, touched = _burn_coastline(coastline, depth.shape, transform, crs, bathymetry)
        land |= inside & water
        water &= ~inside
    else:
        touched = np.zeros_like(water)
    if mode == "land":
        land |= nod
    elif mode == "unknown":
        unknown |= nod
    else:  # "coastline" or "auto" with a coastline
        land |= nod & touched
        unknown |= nod & ~touched
        if mode == "coastline":
            _enclosed_to_land(land, unknown)
    depth = np.where(water, depth, np.where(land, 0.0, np.nan))
    dx, dy = _cell_sides_m(crs, transform, depth.shape)
    name = bathymetry.name if coastline is None else f"{bathymetry.name} + {coastline.name}"
    return SourceGrid(depth, water, land, unknown, transform, crs, work_crs, dx, dy, name)


def _values(values: str, raw: np.ndarray, hints: str, path: Path) -> str:
    if values in ("elevation", "depth"):
        return values
    finite = raw[np.isfinite(raw)]
    if finite.size == 0:
        raise _fail(f"{path} holds only nodata", "give a raster with depths")
    text = hints.lower()
    if any(h in text for h in _AUTO_HINTS_ELEVATION):
        return "elevation"
    if "depth" in text:
        return "depth"
    return "elevation" if finite.min() < 0 else "depth"


def _enclosed_to_land(land: np.ndarray, unknown: np.ndarray) -> None:
    """Unknown pockets that do not reach the frame are land (in place), as the planner documents."""
    from scipy import ndimage

    labels, count = ndimage.label(unknown, structure=np.ones((3, 3), dtype=bool))
    if count == 0:
        return
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    enclosed = ~np.isin(labels, edge) & (labels > 0)
    land |= enclosed
    unknown &= ~enclosed


def scale_factors(crs: CRS, lon, lat) -> np.ndarray:
    """Smallest and largest point scale (projected length / ground length) of a projected CRS at points.

    Returns an array (2,): (min, max) over the points and both directions; (1, 1) if geographic.
    """
    from pyproj import Proj

    if not crs.is_projected:
        return np.array([1.0, 1.0])
    f = Proj(crs).get_factors(np.atleast_1d(lon), np.atleast_1d(lat))
    k = np.concatenate([np.atleast_1d(f.meridional_scale), np.atleast_1d(f.parallel_scale)])
    k = k[np.isfinite(k)]
    return np.array([k.min(), k.max()]) if k.size else np.array([1.0, 1.0])


def _cell_sides_m(crs: CRS, transform: Affine, shape: tuple[int, int]) -> tuple[float, float]:
    """Lower bounds of the cells' sides in ground metres (geodesic at the raster's extreme latitudes;
    a projected raster's sides divided by its largest point scale over the raster)."""
    rows, cols = shape
    if crs.is_projected:
        unit = crs.axis_info[0].unit_conversion_factor
        xs, ys = transform @ (np.array([0, cols, 0, cols, cols / 2]), np.array([0, 0, rows, rows, rows / 2]))
        lon, lat = Transformer.from_crs(crs, 4326, always_xy=True).transform(xs, ys)
        k_max = max(1.0, float(scale_factors(crs, lon, lat)[1]))
        return abs(transform.a) * unit / k_max, abs(transform.e) * unit / k_max
    to_ll = Transformer.from_crs(crs, 4326, always_xy=True)
    geod = Geod(ellps="WGS84")
    dx, dy = math.inf, math.inf
    for r in (0, rows // 2, rows):
        x0, y0 = transform @ (0, r)
        x1, y1 = transform @ (1, r)
        x2, y2 = transform @ (0, min(r + 1, rows + 1))
        lon0, lat0 = to_ll.transform(x0, y0)
        lon1, lat1 = to_ll.transform(x1, y1)
        lon2, lat2 = to_ll.transform(x2, y2)
        dx = min(dx, geod.inv(lon0, lat0, lon1, lat1)[2])
        dy = min(dy, geod.inv(lon0, lat0, lon2, lat2)[2])
    return 0.999 * dx, 0.999 * dy


def _read_polygons(path: Path):
    """Polygons (and polygonized closed lines) of a vector file, with their CRS."""
    import pyogrio
    import shapely

    try:
        meta, _, geoms, _ = pyogrio.raw.read(path, read_geometry=True)
    except Exception as exc:  # pyogrio raises several unrelated types
        raise _fail(
            f"cannot read coastline {path}: {exc}", "restore the file or re-run geocage plan"
        ) from exc
    if not meta.get("crs"):
        raise _fail(f"coastline {path} has no CRS", "add a .prj and re-run geocage plan")
    shapes = [g for g in shapely.from_wkb(geoms) if g is not None and not g.is_empty]
    polys = [g for g in shapes if g.geom_type in ("Polygon", "MultiPolygon")]
    lines = [g for g in shapes if g.geom_type in ("LineString", "MultiLineString", "LinearRing")]
    if lines:
        polys.extend(shapely.get_parts(shapely.polygonize(lines)))
    return polys, CRS.from_user_input(meta["crs"])


def _burn_coastline(coastline: Path, shape, transform: Affine, crs: CRS, raster: Path):
    """(centre-inside, touched) masks of the coastline's land on the source grid."""
    import shapely
    from rasterio import features

    polys, ccrs = _read_polygons(coastline)
    if not ccrs.equals(crs):
        tf = Transformer.from_crs(ccrs, crs, always_xy=True)
        polys = [
            shapely.transform(p, lambda xy: np.column_stack(tf.transform(xy[:, 0], xy[:, 1]))) for p in polys
        ]
    rows, cols = shape
    left, top = transform @ (0, 0)
    right, bottom = transform @ (cols, rows)
    frame = shapely.box(min(left, right), min(top, bottom), max(left, right), max(top, bottom))
    polys = [p for p in polys if p.is_valid and p.intersects(frame)] + [
        p.buffer(0) for p in polys if not p.is_valid and p.buffer(0).intersects(frame)
    ]
    if not polys:
        return np.zeros(shape, bool), np.zeros(shape, bool)
    inside = features.rasterize(polys, out_shape=shape, transform=transform).astype(bool)
    touched = features.rasterize(polys, out_shape=shape, transform=transform, all_touched=True).astype(bool)
    return inside, touched


def utm_of_raster(bathymetry: Path) -> CRS:
    """The metric CRS to work in when the plan names none: the raster's own if projected, else the UTM zone
    (UPS beyond 84N / 80S) of its centre."""
    import rasterio

    with rasterio.open(bathymetry) as ds:
        crs = CRS.from_user_input(ds.crs.to_wkt()) if ds.crs is not None else None
        rows, cols = ds.height, ds.width
        x, y = ds.transform @ (cols / 2, rows / 2)
    if crs is None:
        raise _fail(f"{bathymetry} has no CRS", "assign one and re-run geocage plan")
    if crs.is_projected and crs.axis_info[0].unit_name in ("metre", "meter"):
        return crs
    lon, lat = Transformer.from_crs(crs, 4326, always_xy=True).transform(x, y)
    if lat > 84.0:
        return CRS.from_epsg(32661)
    if lat < -80.0:
        return CRS.from_epsg(32761)
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)
