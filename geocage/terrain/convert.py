"""The private steps of :func:`geocage.terrain.read.read_terrain`: raster to water/land/unknown codes.

:func:`~geocage.terrain.read.read_terrain` opens the raster and assembles the
:class:`~geocage.terrain.read.Terrain`; the steps it takes on the way are here:
checking option values, the source CRS and window, deciding whether the
raster stores elevation or depth, classifying each source cell as water,
land or unknown (burning in the coastline, closing nodata pockets), and
reprojecting depth and codes to the square-celled work grid. They are
separate so that :mod:`geocage.terrain.read` stays a readable size; they import
nothing from it, so the imports go one way. Log lines keep the
``geocage.terrain.read`` logger, as before the split.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pyproj import CRS

from geocage.errors import CRSError, InputError

logger = logging.getLogger("geocage.terrain.read")

_AUTO_LAND_FRACTION = 0.95
_WATER, _LAND, _UNKNOWN, _OFFMAP = 1, 2, 3, 0


def _check_choice(key: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        msg = f"{key} = {value!r} is not allowed; use one of {', '.join(choices)}"
        raise InputError(msg)


def _source_crs_and_window(ds, path: Path, window_lonlat):
    from rasterio.warp import transform_bounds
    from rasterio.windows import Window, from_bounds

    if ds.crs is None:
        msg = f"{path} has no CRS; assign one first (e.g. gdal_edit.py -a_srs EPSG:32632 {path.name})"
        raise CRSError(msg)
    src_crs = CRS.from_user_input(ds.crs.to_wkt())
    if window_lonlat is None:
        return src_crs, None
    bounds = transform_bounds("EPSG:4326", ds.crs, *window_lonlat)
    window = from_bounds(*bounds, transform=ds.transform).round_offsets().round_lengths()
    window = window.intersection(Window(0, 0, ds.width, ds.height))
    return src_crs, window


def _decide_values(values: str, raw: np.ndarray, hints: str, path: Path) -> str:
    if values != "auto":
        return values
    text = hints.lower()
    finite = raw[np.isfinite(raw)]
    if finite.size == 0:
        msg = f"{path} holds only nodata; give a raster with depths"
        raise InputError(msg)
    if "elev" in text or "height" in text or "topo" in text:
        decided, why = "elevation", "metadata says elevation"
    elif "depth" in text:
        decided, why = "depth", "metadata says depth"
    elif finite.min() < 0:
        decided, why = "elevation", f"values go below 0 (min {finite.min():.2f})"
    else:
        decided, why = "depth", f"all values are >= 0 (min {finite.min():.2f})"
    logger.info("terrain values in %s: %s (%s); set terrain.values to override", path.name, decided, why)
    return decided


def _classify(depth, transform, crs, coastline, nodata: str, path: Path) -> np.ndarray:
    """Codes per source cell: water, land or unknown (before reprojection)."""
    nod = ~np.isfinite(depth)
    codes = np.full(depth.shape, _WATER, dtype=np.uint8)
    codes[np.isfinite(depth) & (depth <= 0)] = _LAND
    if coastline is None:
        codes[nod] = _UNKNOWN if nodata == "unknown" else _LAND
        return codes
    inside, touched = _burn_coastline(coastline, depth.shape, transform, crs, path)
    codes[inside & ~nod] = _LAND
    mode = nodata
    if mode == "auto":
        covered = float(touched[nod].mean()) if nod.any() else 1.0
        mode = "land" if covered >= _AUTO_LAND_FRACTION else "coastline"
        logger.info(
            "nodata in %s: %.1f %% covered by the coastline -> %s; set terrain.nodata to override",
            path.name,
            100 * covered,
            mode,
        )
    if mode == "land":
        codes[nod] = _LAND
    elif mode == "unknown":
        codes[nod] = _UNKNOWN
    else:
        codes[nod] = np.where(touched[nod], _LAND, _UNKNOWN)
        _enclosed_unknown_to_land(codes, path)
    return codes


def _enclosed_unknown_to_land(codes: np.ndarray, path: Path) -> None:
    """Unknown pockets that do not reach the frame are land (in place).

    A survey mask's outside is open sea that runs off the map; a pocket of
    nodata inside the surveyed water is a rock or islet missing from the
    coastline (or a hole in the data). The entity cannot leave the map
    through it, so treating it as an escape would wrongly make every cage
    near it leak.
    """
    from scipy import ndimage

    labels, count = ndimage.label(codes == _UNKNOWN, structure=np.ones((3, 3), dtype=bool))
    if count == 0:
        return
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    enclosed = ~np.isin(labels, edge) & (labels > 0)
    if enclosed.any():
        codes[enclosed] = _LAND
        logger.info(
            "nodata in %s: %d cells in %d pockets away from the frame taken as land",
            path.name, int(enclosed.sum()), len(np.unique(labels[enclosed])),
        )  # fmt: skip


def _burn_coastline(coastline, shape, transform, crs, raster_path: Path):
    """Rasterize land polygons (or closed coastline lines): (centre-inside, touched) masks."""
    import geopandas as gpd
    import shapely
    from rasterio import features

    cpath = Path(coastline)
    if not cpath.exists():
        msg = f"coastline file {cpath} does not exist; check terrain.coastline or remove it"
        raise InputError(msg)
    try:
        frame = gpd.read_file(cpath)
    except Exception as exc:  # pyogrio raises several unrelated types
        msg = f"cannot read coastline {cpath}: {exc}; give polygons in a format OGR reads"
        raise InputError(msg) from exc
    if frame.crs is None:
        msg = f"coastline {cpath} has no CRS; add a .prj or save it with one"
        raise CRSError(msg)
    geoms = frame.to_crs(crs).geometry
    geoms = geoms[~geoms.is_empty & geoms.notna()]
    polys = [g for g in geoms if g.geom_type in ("Polygon", "MultiPolygon")]
    lines = [g for g in geoms if g.geom_type in ("LineString", "MultiLineString", "LinearRing")]
    if lines:
        polys.extend(shapely.get_parts(shapely.polygonize(lines)))
    rows, cols = shape
    left, top = transform @ (0, 0)
    right, bottom = transform @ (cols, rows)
    frame_box = shapely.box(min(left, right), min(top, bottom), max(left, right), max(top, bottom))
    polys = [p for p in polys if p.intersects(frame_box)]
    if not polys:
        msg = (
            f"coastline {cpath} does not overlap {raster_path.name}; give a coastline of the same "
            "area (it is reprojected, any CRS works)"
        )
        raise InputError(msg)
    inside = features.rasterize(polys, out_shape=shape, transform=transform).astype(bool)
    touched = features.rasterize(polys, out_shape=shape, transform=transform, all_touched=True).astype(bool)
    return inside, touched


def _to_work_grid(depth, codes, transform, src_crs: CRS, target: CRS):
    """Reproject (nearest neighbour, square cells) unless already in the work CRS."""
    if src_crs == target and abs(abs(transform.a) - abs(transform.e)) < 1e-6 * abs(transform.a):
        return depth, codes, transform, float(abs(transform.a))
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    rows, cols = depth.shape
    left, top = transform @ (0, 0)
    right, bottom = transform @ (cols, rows)
    dst_transform, width, height = calculate_default_transform(
        src_crs.to_wkt(), target.to_wkt(), cols, rows, left=left, bottom=bottom, right=right, top=top
    )
    cell = float(min(abs(dst_transform.a), abs(dst_transform.e)))
    dst_transform, width, height = calculate_default_transform(
        src_crs.to_wkt(),
        target.to_wkt(),
        cols,
        rows,
        left=left,
        bottom=bottom,
        right=right,
        top=top,
        resolution=(cell, cell),
    )
    out_depth = np.full((height, width), np.nan)
    out_codes = np.full((height, width), _OFFMAP, dtype=np.uint8)
    common = {
        "src_transform": transform,
        "src_crs": src_crs.to_wkt(),
        "dst_transform": dst_transform,
        "dst_crs": target.to_wkt(),
        "resampling": Resampling.nearest,
    }
    reproject(
        np.where(np.isfinite(depth), depth, -1e9), out_depth, src_nodata=-1e9, dst_nodata=np.nan, **common
    )
    reproject(codes, out_codes, src_nodata=_OFFMAP, dst_nodata=_OFFMAP, **common)
    out_codes[out_codes == _OFFMAP] = _UNKNOWN  # beyond the source frame: off the map
    out_codes[(out_codes == _WATER) & ~(out_depth > 0)] = _UNKNOWN
    logger.info("reprojected %s -> %s at %.1f m cells", src_crs.to_string(), target.to_string(), cell)
    return out_depth, out_codes, dst_transform, cell
