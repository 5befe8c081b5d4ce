"""Coastline in: land polygons, closed lines, and open lines closed against the raster frame.

Real coastline extracts are often clipped at the frame of the area, so a
coast that runs off the map is an open line, not a ring. Open lines are
closed here with the raster frame (lines and frame boundary are noded and
polygonized, :func:`shapely.polygonize`); each face is land or water by the
side of the lines it lies on: land on the right of the line's direction, the
convention of shapefile and GSHHG rings (clockwise exteriors). The raster's
own valid cells check the choice; a face whose valid cells mostly say the
opposite is logged as a warning. Lines that end inside the frame cannot be
closed and are named in a warning with the fix.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from geocage.errors import CRSError, InputError

logger = logging.getLogger("geocage.terrain.read")


def frame_polygon(transform, shape):
    """The raster frame as a shapely polygon in the raster CRS (any affine)."""
    import shapely

    rows, cols = shape
    return shapely.Polygon(
        [transform @ (0, 0), transform @ (cols, 0), transform @ (cols, rows), transform @ (0, rows)]
    )


def burn_coastline(coastline, depth, transform, crs, raster_path: Path):
    """Rasterize the coastline's land: (centre-inside, touched) masks, or None if no land is in the frame.

    Parameters
    ----------
    coastline : path
        Land polygons or coastline lines, any CRS and format OGR reads.
    depth : ndarray
        Source depth (positive down, NaN for nodata), for the land-side check of open lines.
    transform, crs
        The source grid.
    raster_path : Path
        For messages.

    Returns
    -------
    (inside, touched) or None
        None when the coastline lies around the raster but has no land in its frame.

    Raises
    ------
    InputError
        Missing, unreadable or empty file; a coastline far from the raster.
    CRSError
        The coastline has no CRS.
    """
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
    geoms = frame.geometry
    if len(frame) == 0 or bool((geoms.isna() | geoms.is_empty).all()):
        msg = f"coastline {cpath} has no features; give land polygons of the area or remove terrain.coastline"
        raise InputError(msg)
    if frame.crs is None:
        msg = f"coastline {cpath} has no CRS; add a .prj or save it with one"
        raise CRSError(msg)
    geoms = frame.to_crs(crs.to_wkt()).geometry
    geoms = geoms[geoms.notna() & ~geoms.is_empty]
    parts = shapely.get_parts(np.asarray(geoms, dtype=object))
    polys = [g for g in parts if g.geom_type == "Polygon"]
    lines = [g for g in parts if g.geom_type in ("LineString", "LinearRing")]
    box = frame_polygon(transform, depth.shape)
    closed = [g for g in lines if g.is_closed]
    open_lines = [g for g in lines if not g.is_closed]
    if open_lines:  # pieces that join end to end (a ring cut at its start vertex) are one line
        merged = shapely.line_merge(shapely.MultiLineString(open_lines), directed=True)
        open_lines = [g for g in shapely.get_parts(merged) if not g.is_closed]
        closed.extend(g for g in shapely.get_parts(merged) if g.is_closed)
    if closed:
        polys.extend(shapely.get_parts(shapely.polygonize(closed)))
    polys = [p for p in polys if p.intersects(box)]
    if open_lines:
        polys.extend(_close_open_lines(open_lines, box, depth, transform, cpath))
    if not polys:
        extent = shapely.box(*geoms.total_bounds)
        cell = float(np.hypot(transform.a, transform.d))
        if extent.buffer(10 * cell).intersects(box):
            logger.info(
                "coastline %s has no land in the frame of %s; nothing to burn in",
                cpath.name,
                raster_path.name,
            )
            return None
        msg = (
            f"coastline {cpath} does not overlap {raster_path.name}; give a coastline of the same "
            "area (it is reprojected, any CRS works)"
        )
        raise InputError(msg)
    inside = features.rasterize(polys, out_shape=depth.shape, transform=transform).astype(bool)
    touched = features.rasterize(polys, out_shape=depth.shape, transform=transform, all_touched=True).astype(
        bool
    )
    return inside, touched


def _close_open_lines(lines, box, depth, transform, cpath: Path) -> list:
    """Land faces of the frame cut by open coastline lines (land on the right of each line)."""
    import shapely
    from rasterio import features

    cell = float(np.hypot(transform.a, transform.d))
    clipped = [g for g in shapely.get_parts(shapely.intersection(lines, box)) if g.geom_type == "LineString"]
    ring = box.exterior
    tol = 2.0 * cell
    reach, dangling = [], []
    for line in clipped:
        ends = [shapely.Point(line.coords[0]), shapely.Point(line.coords[-1])]
        if line.is_closed:
            reach.append(line)
            continue
        if all(ring.distance(p) <= tol for p in ends):
            coords = list(line.coords)
            first = ring.interpolate(ring.project(ends[0]))
            last = ring.interpolate(ring.project(ends[1]))
            reach.append(shapely.LineString([first.coords[0], *coords, last.coords[0]]))
        else:
            dangling.append(line)
    if dangling:
        far = next(p for line in dangling for p in (line.coords[0], line.coords[-1]))
        logger.warning(
            "coastline %s: %d open lines end inside the raster frame (one near x %.0f, y %.0f in the "
            "raster CRS) and cannot be closed; their land is left out. Close them into polygons "
            "(e.g. QGIS Polygonize, or clip land polygons rather than lines)",
            cpath.name, len(dangling), far[0], far[1],
        )  # fmt: skip
    if not reach:
        return []
    noded = shapely.union_all([*reach, ring])
    faces = list(shapely.get_parts(shapely.polygonize(shapely.get_parts(noded))))
    land = []
    disagree = 0
    for face in faces:
        side = _side_of(face, reach)
        if side is None:
            continue
        mask = features.rasterize([face], out_shape=depth.shape, transform=transform).astype(bool)
        valid = mask & np.isfinite(depth)
        wet = int((valid & (depth > 0)).sum())
        dry = int((valid & (depth <= 0)).sum())
        says_water = wet > max(dry, mask.sum() // 2)
        if (side and says_water) or (not side and dry > max(wet, mask.sum() // 2)):
            disagree += 1
        if side and not says_water:  # never burn as land a face the raster's own cells call water
            land.append(face)
    logger.warning(
        "coastline %s: %d open lines closed against the raster frame into %d land faces "
        "(land on the right of each line, as in shapefile/GSHHG rings)%s; give land polygons to be sure",
        cpath.name, len(reach), len(land),
        f"; {disagree} disagree with the raster (its water stays water)" if disagree else "",
    )  # fmt: skip
    return land


def _side_of(face, lines) -> bool | None:
    """True if the face lies right of the coastline lines bounding it, False if left, None if unsure."""
    import shapely

    votes = 0
    boundary = face.boundary
    probe_len = max(face.length, 1.0) * 1e-6
    for line in lines:
        shared = boundary.intersection(line)
        if shared.is_empty or shared.length <= 0:
            continue
        coords = np.asarray(line.coords)
        seg = np.diff(coords, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        mids = coords[:-1] + seg / 2
        for k in np.argsort(-lengths)[:3]:
            if lengths[k] == 0:
                continue
            mid = shapely.Point(mids[k])
            if boundary.distance(mid) > probe_len:
                continue
            d = max(lengths[k] * 1e-3, probe_len)
            right = (mids[k][0] + seg[k][1] / lengths[k] * d, mids[k][1] - seg[k][0] / lengths[k] * d)
            votes += 1 if face.contains(shapely.Point(right)) else -1
    if votes == 0:
        return None
    return votes > 0
