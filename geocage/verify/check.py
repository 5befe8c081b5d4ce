"""Independent re-check of a written plan: does the cage really close?

:func:`verify_plan` reads only what ``geocage plan`` wrote (``plan.geojson``
and ``summary.json``) and the terrain files named in ``summary.json``, whose
checksums must still match. It shares no code with the placement stages
(grid, cut, cover, sphere, planner): it rebuilds the water volume in 3-D from
the terrain, removes what the stations' sensors cover, and floods the water
from the contaminated area. The cage is closed iff the flood cannot reach
the map edge or unknown water.

Reading the plan (files, checksums, the sensors and areas in the work CRS)
is in :mod:`geocage.verify.read`; this module holds the check itself: the
voxel window, the flood, where a leak passes the cage, and the report.

The model (details and the argument in :mod:`geocage.verify.voxels`):

* Near the stations (a window of whole terrain cells around every sensor's
  reach, plus a margin) the water is voxelised finer than the sensor range:
  voxels are water if any part of them can be water, covered only if they lie
  wholly inside one sensor, and open voxels join through shared faces.
* Outside the window no sensor reaches, so the check is 2-D: every water or
  unknown cell is passable at every depth; the two parts join across the
  window's border faces.

Both simplifications err one way: the check may report a leak that is not
there (a gap thinner than the voxels), never a closed cage that leaks. To
tell the two apart, a leak is re-checked optimistically (a voxel that meets
any sensor counts as covered): if that closes, the result is ``unresolved``
— the cage closes only within the voxel size; refine ``voxel_size_m`` or
give the stations more overlap.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import Transformer
from scipy import ndimage
from shapely.geometry.base import BaseGeometry

import geocage.verify.voxels as vk
from geocage.errors import InputError
from geocage.terrain.read import Terrain
from geocage.verify.read import PlanGeometry, Sensor, parse_plan, read_json, read_plan_terrain

__all__ = ["AREA_TOLERANCE_M", "DEFAULT_MAX_VOXELS", "VOXELS_PER_RANGE", "VerifyResult", "verify_plan"]

logger = logging.getLogger(__name__)

VOXELS_PER_RANGE = 4
"""Default horizontal voxel size is at most the smallest sensor range (or cone height) / this."""
DEFAULT_MAX_VOXELS = 25_000_000
"""Largest fine window (voxels): about 40 bytes each at the peak, so about 1 GB."""
AREA_TOLERANCE_M = 0.2
"""plan.geojson stores 1e-6 degree (about 0.1 m): an area that ends on a voxel side
may poke that far past it; overlaps thinner than this do not make a voxel a seed."""


@dataclass(frozen=True, slots=True)
class VerifyResult:
    """Outcome of :func:`verify_plan`.

    Attributes
    ----------
    closed : bool
        True if no undetected water path joins the contaminated area to the
        map edge or unknown water.
    message : str
        One line for the user.
    leak_lon, leak_lat, leak_depth_m : float or None
        Where the leaking water passes the cage (the leaking voxel nearest the
        cage trace, or the capture sphere); None if closed.
    checked_voxels : int
        Water voxels of the fine window.
    voxel_size_m : float
        Horizontal voxel side (m); layers are as thick.
    station_count : int
        Stations checked (those of the plan's cage type).
    status : str
        "closed", "leak" (also leaks when every voxel touching a sensor counts
        as covered: a real gap) or "unresolved" (closes only within the voxel
        size).
    cage_type : str
        "containing" or "capturing".
    leak_voxel_count : int
        Fine voxels joined to both the contaminated area and an exit.
    exit_lon, exit_lat : float or None
        The exit nearest the leak.
    exit_kind : str or None
        "map edge" or "unknown water".
    leak_kind : str or None
        "hole" (a gap in the cage), "spill" (the contaminated area itself
        reaches past the wall, where no sensor covers it) or "around" (the
        water gets out without passing the stations).
    nearest_auv_id : int or None
        The station nearest the leak.
    seconds : float
        Time the check took.
    """

    closed: bool
    message: str
    leak_lon: float | None
    leak_lat: float | None
    leak_depth_m: float | None
    checked_voxels: int
    voxel_size_m: float
    station_count: int
    status: str = "closed"
    cage_type: str = "containing"
    leak_voxel_count: int = 0
    exit_lon: float | None = None
    exit_lat: float | None = None
    exit_kind: str | None = None
    leak_kind: str | None = None
    nearest_auv_id: int | None = None
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every field."""
        return asdict(self)


# ---------------------------------------------------------------- voxel window


def _sensor_box(s: Sensor) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (x, y, depth) of a sensor's volume."""
    station = np.asarray(s.station_xyz)
    if s.apex_xyz is None:
        return station - s.range_m, station + s.range_m
    apex = np.asarray(s.apex_xyz)
    base = apex + (s.height_m or 0.0) * (station - apex) / np.linalg.norm(station - apex)
    return np.minimum(apex, base - s.range_m), np.maximum(apex, base + s.range_m)


def _window_cells(terrain: Terrain, sensors: tuple[Sensor, ...]) -> tuple[int, int, int, int]:
    """Terrain cells around every sensor's reach plus a margin (half-open, clipped to the grid)."""
    boxes = [_sensor_box(s) for s in sensors]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    margin = max(2.0 * terrain.cell_size_m, max(s.range_m for s in sensors))
    inv = ~terrain.transform
    cols_f, rows_f = zip(
        *(inv @ (x, y) for x in (lo[0] - margin, hi[0] + margin) for y in (lo[1] - margin, hi[1] + margin)),
        strict=True,
    )
    rows, cols = terrain.shape
    r0 = min(max(math.floor(min(rows_f)), 0), rows - 1)
    c0 = min(max(math.floor(min(cols_f)), 0), cols - 1)
    r1 = max(min(math.ceil(max(rows_f)), rows), r0 + 1)
    c1 = max(min(math.ceil(max(cols_f)), cols), c0 + 1)
    return r0, r1, c0, c1


def _voxel_count(terrain: Terrain, cells: tuple[int, int, int, int], sub: int) -> int:
    """Voxels of the fine window with ``sub`` voxels per cell side."""
    r0, r1, c0, c1 = cells
    deepest = vk.max_depth_estimate_m(terrain, cells)
    return (sub * (r1 - r0)) * (sub * (c1 - c0)) * max(1, math.ceil(deepest * sub / terrain.cell_size_m))


def _choose_sub(
    terrain: Terrain,
    cells: tuple[int, int, int, int],
    sensors: tuple[Sensor, ...],
    voxel_size_m: float | None,
    max_voxels: int,
) -> int:
    """Voxels per cell side: finer than the sensors, within the voxel budget."""
    cell = terrain.cell_size_m
    scales = [s.range_m for s in sensors] + [s.height_m for s in sensors if s.height_m]
    target = min(scales) / VOXELS_PER_RANGE if voxel_size_m is None else float(voxel_size_m)
    if not target > 0:
        msg = f"voxel_size_m = {voxel_size_m} must be > 0"
        raise InputError(msg)
    sub = max(1, math.ceil(cell / min(target, cell) - 1e-9))
    count = _voxel_count(terrain, cells, sub)
    if count > max_voxels and voxel_size_m is not None:
        msg = (
            f"voxel_size_m = {voxel_size_m} needs {count:,} voxels (limit {max_voxels:,}); "
            "give a larger voxel size or a larger max_voxels"
        )
        raise InputError(msg)
    wanted = sub
    while sub > 1 and _voxel_count(terrain, cells, sub) > max_voxels:
        sub -= 1
    if sub != wanted:
        logger.warning(
            "verify: voxels of %.1f m would need %s voxels; using %.1f m (a coarser, more cautious check)",
            cell / wanted,
            f"{count:,}",
            cell / sub,
        )
    return sub


def _sensed(grid: vk.VoxelGrid, sensors: tuple[Sensor, ...], *, optimistic: bool) -> np.ndarray:
    """Voxels wholly inside a sensor (or, if optimistic, meeting one)."""
    out = np.zeros(grid.shape, dtype=bool)
    for s in sensors:
        if s.apex_xyz is None:
            (vk.touch_sphere if optimistic else vk.cover_sphere)(grid, out, s.station_xyz, s.range_m)
        else:
            mark = vk.touch_cone if optimistic else vk.cover_cone
            mark(grid, out, s.apex_xyz, s.station_xyz, s.range_m, s.height_m)
    return out


def _rasterize(geom: BaseGeometry, out_shape: tuple[int, int], transform) -> np.ndarray:
    from rasterio import features

    if geom is None or geom.is_empty:
        return np.zeros(out_shape, dtype=bool)
    return features.rasterize([geom], out_shape=out_shape, transform=transform, all_touched=True).astype(bool)


def _seeds(grid: vk.VoxelGrid, terrain: Terrain, plan: PlanGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Fine and coarse seed masks: water under the contaminated area (capturing: near the sighting).

    A voxel column is a seed if the area's interior overlaps it; one the area
    only touches along its side is not (the touching points belong to the
    neighbour, which is a seed or covered). The area is shrunk by
    :data:`AREA_TOLERANCE_M` so that rasterising with ``all_touched`` gives
    that despite the rounding of plan.geojson's coordinates.
    """
    area = plan.area.buffer(-AREA_TOLERANCE_M)
    area = plan.area if area.is_empty else area
    columns = _rasterize(area, grid.shape[1:], grid.transform)
    fine = columns[None] & ((grid.kind != vk.KIND_SOLID)[None])
    fine = np.broadcast_to(fine, grid.shape).copy()
    if plan.sphere:
        import shapely

        cx, cy, cz = plan.sighting_xyz
        ring = np.asarray(shapely.get_coordinates(plan.area.boundary))
        reach = float(np.max(np.hypot(ring[:, 0] - cx, ring[:, 1] - cy))) if ring.size else 0.0
        k, j, i = np.indices(grid.shape, sparse=True)
        x, y, z = grid.centre_xyz(k, j, i)
        half = 0.5 * math.sqrt(2 * grid.size_m**2 + grid.layer_m**2)
        fine &= (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 <= (reach + half) ** 2
    coarse = _rasterize(area, terrain.shape, terrain.transform) & ~terrain.land
    return fine, coarse


# ---------------------------------------------------------------- flood and report


@dataclass(frozen=True, slots=True)
class _Leak:
    xyz: tuple[float, float, float]
    exit_xy: tuple[float, float]
    exit_kind: str
    voxel_count: int
    how: str  # "hole" | "spill" | "around"


def _flood(grid, terrain, water, sensed, seeds) -> vk.Flood:
    unknown = vk.unknown_voxels(grid)
    open_ = (water & ~sensed) | unknown
    exits = unknown | (grid.frame[None] & water)
    return vk.flood(grid, terrain, open_, exits, seeds[0], seeds[1])


def _band(grid: vk.VoxelGrid, plan: PlanGeometry) -> np.ndarray | None:
    """Voxels every path out of the cage must enter: the trace's columns, or the sphere's shell."""
    if plan.sphere:
        c = np.asarray(plan.sighting_xyz)
        radius = float(np.median([np.linalg.norm(np.subtract(s.station_xyz, c)) for s in plan.sensors]))
        k, j, i = np.indices(grid.shape, sparse=True)
        x = grid.x0_m + (i + 0.5) * grid.size_m
        y = grid.y0_m - (j + 0.5) * grid.size_m
        z = (k + 0.5) * grid.layer_m
        half = 0.5 * math.sqrt(2 * grid.size_m**2 + grid.layer_m**2)
        return np.abs(np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) - radius) <= half
    if plan.cage_lines is None or plan.cage_lines.is_empty:
        return None
    trace = _rasterize(plan.cage_lines, grid.shape[1:], grid.transform)
    return np.broadcast_to(trace[None], grid.shape) if trace.any() else None


def _centres(grid: vk.VoxelGrid, flat: np.ndarray) -> np.ndarray:
    x, y, z = grid.centre_xyz(*np.unravel_index(flat, grid.shape))
    return np.column_stack([x, y, z])


def _exits(grid, terrain, flood: vk.Flood, mask: np.ndarray, water: np.ndarray):
    """x, y and is-unknown of every exit (fine column or coarse cell) joined to the leak."""
    xs, ys, kinds = [], [], []
    fine_exit = mask & (vk.unknown_voxels(grid) | (grid.frame[None] & water))
    if fine_exit.any():
        j, i = np.nonzero(fine_exit.any(axis=0))
        x, y, _ = grid.centre_xyz(np.zeros_like(j), j, i)
        xs.append(x)
        ys.append(y)
        kinds.append(grid.kind[j, i] == vk.KIND_UNKNOWN)
    lut = np.zeros(int(flood.coarse.max()) + 1, dtype=bool)
    lut[flood.leaking_coarse] = True
    coarse_exit = flood.coarse_exit & lut[flood.coarse]
    if coarse_exit.any():
        r, c = np.nonzero(coarse_exit)
        x, y = terrain.transform @ (c + 0.5, r + 0.5)
        xs.append(np.asarray(x))
        ys.append(np.asarray(y))
        kinds.append(terrain.unknown[r, c])
    return tuple(np.concatenate(a) for a in (xs, ys, kinds))


def _where_it_passes(grid, terrain, plan, mask, water, seeds) -> tuple[tuple[int, int, int] | None, str]:
    """The voxel where the leak passes the cage and how: "hole", "spill" or "around"."""
    band = _band(grid, plan)
    if band is None:
        return None, "around"
    exits = vk.unknown_voxels(grid) | (grid.frame[None] & water)
    inside, spill = vk.seed_side(grid, terrain, mask & ~band, exits, seeds[0], seeds[1])
    if spill.any():  # seeds beyond the cage: the area itself reaches past the wall
        dist = ndimage.distance_transform_edt(~band[0])
        k, j, i = np.nonzero(spill)
        best = int(np.argmin(dist[j, i]))
        return (int(k[best]), int(j[best]), int(i[best])), "spill"
    stations = np.array([s.station_xyz for s in plan.sensors])
    hole = vk.crossing(mask, band, inside, lambda flat: _centres(grid, flat), stations)
    return hole, "hole" if hole is not None else "around"


def _locate_leak(grid, terrain, plan: PlanGeometry, flood: vk.Flood, water, seeds) -> _Leak:
    lut = np.zeros(int(flood.labels.max()) + 1, dtype=bool)
    lut[flood.leaking_fine] = True
    mask = lut[flood.labels]
    count = int(mask.sum())
    ex, ey, unknown = _exits(grid, terrain, flood, mask, water)
    voxel, how = _where_it_passes(grid, terrain, plan, mask, water, seeds) if count else (None, "around")
    if voxel is not None:
        x, y, z = grid.centre_xyz(*(np.array(v) for v in voxel))
        where = (float(x), float(y), float(z))
        nearest = int(np.argmin((ex - where[0]) ** 2 + (ey - where[1]) ** 2))
    else:  # no hole in the cage: the water gets out another way; report where it leaves
        centre = plan.area.representative_point()
        nearest = int(np.argmin((ex - centre.x) ** 2 + (ey - centre.y) ** 2))
        where = (float(ex[nearest]), float(ey[nearest]), 0.0)
    kind = "unknown water" if unknown[nearest] else "map edge"
    return _Leak(where, (float(ex[nearest]), float(ey[nearest])), kind, count, how)


def _nearest_station(plan: PlanGeometry, xy: tuple[float, float]) -> tuple[Sensor, float]:
    d = [math.hypot(s.station_xyz[0] - xy[0], s.station_xyz[1] - xy[1]) for s in plan.sensors]
    best = int(np.argmin(d))
    return plan.sensors[best], d[best]


def verify_plan(
    plan_dir: str | Path,
    *,
    voxel_size_m: float | None = None,
    max_voxels: int = DEFAULT_MAX_VOXELS,
    refine: bool = True,
) -> VerifyResult:
    """Re-check that a written plan's cage closes, from its files and terrain alone.

    Parameters
    ----------
    plan_dir : path
        A folder written by ``geocage plan`` (``plan.geojson``, ``summary.json``).
    voxel_size_m : float, optional
        Horizontal voxel side (m; rounded down to a whole fraction of the
        terrain cell). Default: the smallest sensor range or cone height
        divided by :data:`VOXELS_PER_RANGE`, at most one cell.
    max_voxels : int
        Largest fine window. A default voxel size is coarsened to fit (with a
        warning); an explicit one that does not fit is an error.
    refine : bool
        If the check is unresolved (it closes only within the voxel size),
        halve the voxels and check again while the window fits in
        ``max_voxels``.

    Returns
    -------
    VerifyResult
        ``closed`` is True only if the check proves the cage closed.

    Raises
    ------
    InputError
        A missing or unreadable file, a plan without stations or contaminated
        area, a terrain file missing or changed since the plan was written.
    """
    started = time.perf_counter()
    folder = Path(plan_dir)
    if not folder.is_dir():
        msg = f"plan folder {folder} does not exist; give a folder written by geocage plan --out"
        raise InputError(msg)
    fix = "give a folder written by geocage plan --out (or re-run it)"
    summary = read_json(folder / "summary.json", fix)
    doc = read_json(folder / "plan.geojson", fix)
    if not isinstance(summary, dict):
        msg = f"{folder / 'summary.json'} is not a JSON object; re-run geocage plan"
        raise InputError(msg)
    terrain = read_plan_terrain(summary, folder / "summary.json")
    plan = parse_plan(doc, summary, terrain, folder / "plan.geojson")
    cells = _window_cells(terrain, plan.sensors)
    sub = _choose_sub(terrain, cells, plan.sensors, voxel_size_m, max_voxels)
    while True:
        grid, checked, status, leak = _check(terrain, plan, cells, sub, folder)
        finer = 2 * sub
        if status != "unresolved" or not refine or _voxel_count(terrain, cells, finer) > max_voxels:
            break
        logger.info("verify: unresolved at %.1f m voxels; refining to %.1f m", grid.size_m, grid.size_m / 2)
        sub = finer
    return _result(plan, grid, checked, status, leak, terrain, time.perf_counter() - started)


def _check(terrain: Terrain, plan: PlanGeometry, cells, sub: int, folder: Path):
    """One pass at ``sub`` voxels per cell: (grid, water voxels, status, leak or None)."""
    grid = vk.build_grid(terrain, cells, sub)
    water = vk.water_voxels(grid)
    seeds = _seeds(grid, terrain, plan)
    if not seeds[0].any() and not (seeds[1] & ~_inside(terrain, cells)).any():
        msg = f"{folder / 'plan.geojson'}: the contaminated area covers no water of {terrain.source}"
        raise InputError(msg)
    flood = _flood(grid, terrain, water, _sensed(grid, plan.sensors, optimistic=False), seeds)
    if not (flood.leaking_fine.size or flood.leaking_coarse.size):
        return grid, int(water.sum()), "closed", None
    leak = _locate_leak(grid, terrain, plan, flood, water, seeds)
    del flood
    optimistic = _flood(grid, terrain, water, _sensed(grid, plan.sensors, optimistic=True), seeds)
    real = optimistic.leaking_fine.size or optimistic.leaking_coarse.size
    return grid, int(water.sum()), "leak" if real else "unresolved", leak


def _inside(terrain: Terrain, cells: tuple[int, int, int, int]) -> np.ndarray:
    r0, r1, c0, c1 = cells
    mask = np.zeros(terrain.shape, dtype=bool)
    mask[r0:r1, c0:c1] = True
    return mask


def _leak_message(cage: str, status: str, leak: _Leak, lonlat, exit_lonlat, station, dist_m, size_m) -> str:
    near = (
        f"near ({lonlat[0]:.5f}, {lonlat[1]:.5f}) at {leak.xyz[2]:.1f} m depth, {dist_m:.0f} m from the "
        f"station of auv {station.auv_id}"
    )
    out = f"{leak.exit_kind} at ({exit_lonlat[0]:.5f}, {exit_lonlat[1]:.5f})"
    what = {
        "hole": f"has a gap {near}",
        "spill": f"does not hold the contaminated area, which reaches past the wall {near}",
        "around": f"is bypassed: the contaminated area reaches {out} without passing the stations",
    }[leak.how]
    if status == "leak":
        return (
            f"LEAK: {cage} {what}; undetected water joins the contaminated area to {out} "
            f"({leak.voxel_count:,} leaking voxels of {size_m:.1f} m)"
        )
    return (
        f"UNRESOLVED: {cage} closes only within the voxel size ({size_m:.1f} m): at that size it "
        f"{what}; re-check with a smaller voxel size or give the stations more overlap"
    )


def _result(plan, grid, checked: int, status: str, leak: _Leak | None, terrain, seconds: float):
    n, size = len(plan.sensors), grid.size_m
    common = {
        "checked_voxels": checked,
        "voxel_size_m": size,
        "station_count": n,
        "status": status,
        "cage_type": plan.cage_type,
        "seconds": round(seconds, 3),
    }
    logger.info(
        "verify: %s cage of %d stations: %s (%d water voxels of %.1f m x %.1f m, %d layers, %.1f s)",
        *(plan.cage_type, n, status, checked, size, grid.layer_m, grid.layers, seconds),
    )
    cage = f"the {plan.cage_type} cage of {n} stations"
    if leak is None:
        message = (
            f"closed: {cage} separates the contaminated area from the map edge and unknown water "
            f"({checked:,} water voxels of {size:.1f} m checked)"
        )
        return VerifyResult(True, message, None, None, None, **common)
    to_lonlat = Transformer.from_crs(terrain.crs, "EPSG:4326", always_xy=True)
    lon, lat = (float(v) for v in to_lonlat.transform(leak.xyz[0], leak.xyz[1]))
    exit_lon, exit_lat = (float(v) for v in to_lonlat.transform(*leak.exit_xy))
    station, dist = _nearest_station(plan, leak.xyz[:2])
    message = _leak_message(cage, status, leak, (lon, lat), (exit_lon, exit_lat), station, dist, size)
    return VerifyResult(
        False,
        message,
        lon,
        lat,
        float(leak.xyz[2]),
        **common,
        leak_voxel_count=leak.voxel_count,
        exit_lon=exit_lon,
        exit_lat=exit_lat,
        exit_kind=leak.exit_kind,
        leak_kind=leak.how,
        nearest_auv_id=station.auv_id,
    )
