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


def _classify(depth, transform, crs, coastline, nodata: str, path: Path) -> tuple[np.ndarray, dict]:
    """Codes per source cell (water, land or unknown, before reprojection) and the sources' conflicts.

    With a coastline, nodata cells it does not touch are where raster and
    coastline disagree: "auto" makes them unknown water (no wall rests on
    them), "land" keeps them land with a warning, "coastline" makes them
    unknown unless they form a pocket away from the frame. Valid water
    cells whose centre the coastline covers are burned in as land and
    reported as well. See :func:`_conflicts` for the figures.
    """
    from geocage.terrain.coast import burn_coastline

    nod = ~np.isfinite(depth)
    codes = np.full(depth.shape, _WATER, dtype=np.uint8)
    codes[np.isfinite(depth) & (depth <= 0)] = _LAND
    if coastline is None:
        codes[nod] = _UNKNOWN if nodata == "unknown" else _LAND
        none = np.zeros(depth.shape, dtype=bool)
        return codes, _conflicts(none, none, transform, crs)
    burnt = burn_coastline(coastline, depth, transform, crs, path)
    if burnt is None:
        inside = touched = np.zeros(depth.shape, dtype=bool)
    else:
        inside, touched = burnt
    nodata_water = nod & ~touched
    land_over_water = inside & np.isfinite(depth) & (depth > 0)
    conflicts = _conflicts(nodata_water, land_over_water, transform, crs)
    codes[inside & ~nod] = _LAND
    mode = nodata
    if mode == "auto":
        if nod.any():
            logger.info(
                "nodata in %s: %.1f %% touched by the coastline (land); the other %.3f km2 are unknown "
                "water (nodata the coastline calls water); set terrain.nodata to override",
                path.name, 100 * float(touched[nod].mean()), conflicts["nodata_water_km2"],
            )  # fmt: skip
        codes[nod] = np.where(touched[nod], _LAND, _UNKNOWN)
    elif mode == "land":
        codes[nod] = _LAND
        if nodata_water.any():
            logger.warning(
                "nodata in %s: %.3f km2 of nodata lie outside the coastline's land (e.g. lon %.5f, lat %.5f) "
                "but are taken as land (terrain.nodata = \"land\"); a wall may rest there. To be safe set "
                "terrain.nodata = \"auto\" (they become unknown water) or fix the raster or the coastline",
                path.name, conflicts["nodata_water_km2"], *_first_place(conflicts["nodata_water_places"]),
            )  # fmt: skip
    elif mode == "unknown":
        codes[nod] = _UNKNOWN
    else:
        codes[nod] = np.where(touched[nod], _LAND, _UNKNOWN)
        _enclosed_unknown_to_land(codes, path)
    if land_over_water.any():
        logger.info(
            "coastline %s covers %.3f km2 of valid water cells of %s (e.g. lon %.5f, lat %.5f): land",
            Path(coastline).name, conflicts["land_over_water_km2"], path.name,
            *_first_place(conflicts["land_over_water_places"]),
        )  # fmt: skip
    return codes, conflicts


def _first_place(places: list[dict]) -> tuple[float, float]:
    return (places[0]["lon"], places[0]["lat"]) if places else (float("nan"), float("nan"))


def _conflicts(nodata_water, land_over_water, transform, crs: CRS, places: int = 5) -> dict:
    """Areas (km2) and the largest few places (lon, lat, km2) of the two kinds of conflict.

    ``nodata_water``: raster nodata outside the coastline's land (not touched
    by it). ``land_over_water``: valid water cells the coastline's land
    covers (cell centre inside).
    """
    from pyproj import Transformer
    from scipy import ndimage

    rows, cols = nodata_water.shape
    to_ll = Transformer.from_crs(crs, 4326, always_xy=True)
    det = abs(transform.a * transform.e - transform.b * transform.d)
    if crs.is_geographic:
        c, r = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        _, lat = transform @ (c, r)  # rasterio grids put longitude on x and latitude on y
        area_km2 = det * (np.pi * 6371.0088 / 180.0) ** 2 * np.cos(np.radians(np.asarray(lat)))
    else:
        area_km2 = np.full(nodata_water.shape, det / 1e6)
    out: dict = {}
    for name, mask in (("nodata_water", nodata_water), ("land_over_water", land_over_water)):
        out[f"{name}_km2"] = round(float(area_km2[mask].sum()), 4)
        labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
        found = []
        if count:
            index = np.arange(1, count + 1)
            sizes = ndimage.sum_labels(area_km2, labels, index)
            boxes = ndimage.find_objects(labels)
            for k in index[np.argsort(-sizes)][:places]:
                rs, cs = boxes[k - 1]
                rr, cc = np.nonzero(labels[rs, cs] == k)
                pick = len(rr) // 2
                col, row = cc[pick] + cs.start + 0.5, rr[pick] + rs.start + 0.5
                lon, lat = to_ll.transform(*(transform @ (col, row)))
                found.append({"lon": round(float(lon), 5), "lat": round(float(lat), 5),
                              "area_km2": round(float(sizes[k - 1]), 4)})  # fmt: skip
        out[f"{name}_places"] = found
    return out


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


def _to_work_grid(depth, codes, transform, src_crs: CRS, target: CRS, path: Path):
    """Depth, shallowest depth (None if unchanged) and codes on the work grid: as is, or converted.

    A north-up, square-celled raster in the work CRS is returned unchanged.
    Anything else (lon/lat, another projection, oblong cells, a rotated or
    sheared grid) goes through :func:`geocage.terrain.warp.conservative_reproject`:
    water wherever source water overlaps a work cell, at the deepest depth.
    """
    import geocage.terrain.warp as warp

    north_up = warp.is_north_up(transform)
    if src_crs == target and north_up and abs(abs(transform.a) - abs(transform.e)) < 1e-6 * abs(transform.a):
        return depth, None, codes, transform, float(abs(transform.a))
    if src_crs != target:
        warp.check_extent(transform, depth.shape, src_crs, target, path)
    corners = warp.corners_in(transform, depth.shape, src_crs, target)
    dst, width, height, cell = warp.work_grid(transform, depth.shape, src_crs, target, corners)
    if not north_up:
        angle = np.degrees(np.arctan2(transform.d, transform.a))
        shear = np.degrees(np.arctan2(transform.b, -transform.e)) - angle
        logger.warning(
            "%s is a rotated, sheared or flipped grid (rotation %.1f deg, shear %.1f deg); warped to a "
            "north-up grid of %.1f m cells in %s (water wherever source water overlaps a cell)",
            path.name, angle, shear, cell, target.to_string(),
        )  # fmt: skip
    out_depth, out_shallow, out_codes = warp.conservative_reproject(
        depth, codes, transform, src_crs, target, dst, width, height, corners
    )
    logger.info(
        "reprojected %s -> %s at %.1f m cells, erring towards water (a work cell is water where any source "
        "water overlaps it, at the deepest depth)", src_crs.to_string(), target.to_string(), cell,
    )  # fmt: skip
    return out_depth, out_shallow, out_codes, dst, cell
