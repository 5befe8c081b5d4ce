"""The voxel check of one cage (private to :mod:`geocage.verify.check`).

A phase is one cage (containing, or capturing sphere / cylinder) with its
sensors as verify recomputed them and its seeds: the contaminated set at the
cage's closing time (the entity's recomputed spread from that phase's
sighting, :func:`geocage.verify.timing.entity_arrival_s`) joined with the
plan's own contaminated area. :func:`check_phase` voxelises the source
around the sensors, floods the open water from the seeds and says whether it
reaches the map edge or unknown water; a leak is re-checked optimistically
(a voxel that meets any sensor counts as covered) to tell a real gap from one
thinner than a voxel ("unresolved"), and located (:mod:`geocage.verify.leak`).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

import geocage.verify.flood as fl
import geocage.verify.sensors as sn
from geocage.errors import InputError
from geocage.verify.grid import (
    KIND_SOLID,
    VoxelGrid,
    build_grid,
    max_depth_estimate_m,
    unknown_voxels,
    voxel_sides_m,
    water_voxels,
)
from geocage.verify.leak import Leak, band, locate_leak, rasterize
from geocage.verify.source import SourceGrid

logger = logging.getLogger("geocage.verify.check")

VOXELS_PER_RANGE = 4
"""Default horizontal voxel size is at most the smallest sensor range (or cone height) / this."""
DEFAULT_MAX_VOXELS = 25_000_000
"""Largest fine window (voxels): about 40 bytes each at the peak, so about 1 GB."""
REFINE_MEMORY_SHARE = 0.25
"""An unresolved phase may be refined into up to this share of the machine's memory (at 40 bytes a voxel)."""


def refine_max_voxels(max_voxels: int = DEFAULT_MAX_VOXELS) -> int:
    """Largest window a refinement may take: the machine's memory share, never less than ``max_voxels``.

    A cover is proven to the sensor's planning range, with no slack for a
    voxel to fall on either side of the sphere: on a wide survey the first
    passes (within ``max_voxels``) can leave it unresolved, and one more
    halving decides it (the sample at 2.4 km cells: 31.9 m voxels
    unresolved, 15.9 m closed, 3 GB and 14 s).
    """
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        physical = 0
    return int(max(max_voxels, min(REFINE_MEMORY_SHARE * physical / 40.0, 400_000_000)))


AREA_TOLERANCE_M = 0.2
"""plan.geojson stores 1e-6 degree (about 0.1 m): an area that ends on a voxel side
may poke that far past it; overlaps thinner than this do not make a voxel a seed."""


@dataclass(frozen=True, slots=True)
class Sensor:
    """A guaranteed sensing volume in the work CRS (already shrunk for station keeping)."""

    auv_id: int
    station_xyz: tuple[float, float, float]
    range_m: float
    apex_xyz: tuple[float, float, float] | None = None  # cone only
    height_m: float | None = None  # cone only


@dataclass(frozen=True, slots=True, eq=False)
class PhaseSetup:
    """What one cage is checked with.

    ``arrival_s`` is the entity's lower-bound arrival (s after the phase's
    sighting) on the source cells; ``horizon_s`` the closing time after the
    sighting; ``shell`` a capturing sphere's (centre, radius) for the 3-D
    seeds and the band, else None.
    """

    cage_type: str
    sensors: tuple[Sensor, ...]
    area: BaseGeometry | None
    lines: BaseGeometry | None
    sighting_xyz: tuple[float, float, float]
    arrival_s: np.ndarray
    horizon_s: float
    entity_speed_m_s: float
    shell: tuple[np.ndarray, float] | None


@dataclass(frozen=True, slots=True)
class PhaseOutcome:
    status: str  # closed | leak | unresolved
    checked_voxels: int
    voxel_size_m: float
    leak: Leak | None
    spill_from_spread: bool  # the leak's seeds past the wall are the recomputed spread, not the plan's area
    seconds: float


def _sensor_box(s: Sensor) -> tuple[np.ndarray, np.ndarray]:
    station = np.asarray(s.station_xyz)
    if s.apex_xyz is None:
        return station - s.range_m, station + s.range_m
    apex = np.asarray(s.apex_xyz)
    base = apex + (s.height_m or 0.0) * (station - apex) / np.linalg.norm(station - apex)
    return np.minimum(apex, base - s.range_m), np.maximum(apex, base + s.range_m)


def window_cells(src: SourceGrid, sensors: tuple[Sensor, ...]) -> tuple[int, int, int, int]:
    """Source cells around every sensor's reach plus a margin (half-open, clipped to the grid)."""
    boxes = [_sensor_box(s) for s in sensors]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    margin = max(2.0 * src.cell_max_m, max(s.range_m for s in sensors))
    xs = np.linspace(lo[0] - margin, hi[0] + margin, 9)
    ys = np.linspace(lo[1] - margin, hi[1] + margin, 9)
    gx, gy = np.meshgrid(xs, ys)
    rows_f, cols_f = src.work_to_rc(gx.ravel(), gy.ravel())
    rows, cols = src.shape
    r0 = min(max(math.floor(np.min(rows_f)), 0), rows - 1)
    c0 = min(max(math.floor(np.min(cols_f)), 0), cols - 1)
    r1 = max(min(math.ceil(np.max(rows_f)), rows), r0 + 1)
    c1 = max(min(math.ceil(np.max(cols_f)), cols), c0 + 1)
    return r0, r1, c0, c1


def voxel_count(src: SourceGrid, cells: tuple[int, int, int, int], sub: int) -> int:
    r0, r1, c0, c1 = cells
    _, layer = voxel_sides_m(src, sub)
    deepest = max_depth_estimate_m(src, cells)
    return (sub * (r1 - r0)) * (sub * (c1 - c0)) * max(1, math.ceil(deepest / layer))


def choose_sub(
    src: SourceGrid, cells, sensors: tuple[Sensor, ...], voxel_size_m: float | None, max_voxels: int
) -> int:
    """Voxels per cell side: finer than the sensors, within the voxel budget."""
    cell = max(src.cell_dx_m, src.cell_dy_m) * (1.0 if src.crs.is_projected else 1.05)
    scales = [s.range_m for s in sensors] + [s.height_m for s in sensors if s.height_m]
    target = min(scales) / VOXELS_PER_RANGE if voxel_size_m is None else float(voxel_size_m)
    if not target > 0:
        msg = f"voxel_size_m = {voxel_size_m} must be > 0"
        raise InputError(msg)
    sub = max(1, math.ceil(cell / min(target, cell) - 1e-9))
    count = voxel_count(src, cells, sub)
    if count > max_voxels and voxel_size_m is not None:
        msg = (
            f"voxel_size_m = {voxel_size_m} needs {count:,} voxels (limit {max_voxels:,}); "
            "give a larger voxel size or a larger max_voxels"
        )
        raise InputError(msg)
    wanted = sub
    while sub > 1 and voxel_count(src, cells, sub) > max_voxels:
        sub -= 1
    if sub != wanted:
        logger.warning(
            "verify: voxels of %.1f m would need %s voxels; using %.1f m (a coarser, more cautious check)",
            cell / wanted, f"{count:,}", cell / sub,
        )  # fmt: skip
    return sub


def _sensed(grid: VoxelGrid, sensors: tuple[Sensor, ...], *, optimistic: bool) -> np.ndarray:
    out = np.zeros(grid.shape, dtype=bool)
    for s in sensors:
        if s.apex_xyz is None:
            (sn.touch_sphere if optimistic else sn.cover_sphere)(grid, out, s.station_xyz, s.range_m)
        else:
            mark = sn.touch_cone if optimistic else sn.cover_cone
            mark(grid, out, s.apex_xyz, s.station_xyz, s.range_m, s.height_m)
    return out


def to_source(src: SourceGrid, geom: BaseGeometry | None) -> BaseGeometry | None:
    """A work-CRS geometry in the raster's CRS."""
    if geom is None or src.crs.equals(src.work_crs):
        return geom
    tf = src.from_work()
    return shapely.transform(geom, lambda xy: np.column_stack(tf.transform(xy[:, 0], xy[:, 1])))


@dataclass(frozen=True, slots=True, eq=False)
class _Seeds:
    fine: np.ndarray
    coarse: np.ndarray
    spread_fine: np.ndarray  # the part that is the recomputed spread (for telling a late cage)


def _seeds(grid: VoxelGrid, src: SourceGrid, ph: PhaseSetup) -> _Seeds:
    """Water under the recomputed contaminated set at closing, and under the plan's own area.

    A plan's area counts where its interior overlaps a voxel column (shrunk by
    :data:`AREA_TOLERANCE_M` for the rounding of plan.geojson). A capturing
    sphere's seeds are 3-D: the voxels within the entity's reach of the
    sighting.
    """
    r0, r1, c0, c1 = grid.cells
    spread = ph.arrival_s <= ph.horizon_s
    rep = np.ones((grid.sub, grid.sub), dtype=bool)
    spread_cols = np.kron(spread[r0:r1, c0:c1], rep)
    area = ph.area
    if area is not None and not area.is_empty:
        shrunk = area.buffer(-AREA_TOLERANCE_M)
        area = area if shrunk.is_empty else shrunk
    area_src = to_source(src, area)
    area_cols = rasterize(area_src, grid.shape[1:], grid.src_transform)
    water_cols = grid.kind != KIND_SOLID
    spread_fine = np.broadcast_to((spread_cols & water_cols)[None], grid.shape).copy()
    area_fine = np.broadcast_to((area_cols & water_cols)[None], grid.shape).copy()
    cx, cy, cz = ph.sighting_xyz
    k, j, i = np.indices(grid.shape, sparse=True)
    x, y, z = grid.centre_xyz(k, j, i)
    d = np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2)
    half = 0.5 * math.sqrt(2 * grid.size_m**2 + grid.layer_m**2)
    spread_fine &= d <= ph.entity_speed_m_s * ph.horizon_s + half  # no farther than v t in 3-D either
    if ph.shell is not None:  # a sphere's area is a disc of its 2-D trace: only the part within reach
        ring = np.asarray(shapely.get_coordinates(ph.area.boundary)) if area is not None else np.zeros((0, 2))
        reach = float(np.max(np.hypot(ring[:, 0] - cx, ring[:, 1] - cy))) if ring.size else 0.0
        area_fine &= d <= reach + half
    coarse = (spread | rasterize(area_src, src.shape, src.transform)) & ~src.land
    return _Seeds(spread_fine | area_fine, coarse, spread_fine)


def _flood(grid, src, water, sensed, seeds: _Seeds) -> fl.Flood:
    unknown = unknown_voxels(grid)
    open_ = (water & ~sensed) | unknown
    exits = unknown | (grid.frame[None] & water)
    return fl.flood(grid, src, open_, exits, seeds.fine, seeds.coarse)


def _one_pass(src: SourceGrid, ph: PhaseSetup, cells, sub: int):
    grid = build_grid(src, cells, sub)
    water = water_voxels(grid)
    seeds = _seeds(grid, src, ph)
    inside = np.zeros(src.shape, dtype=bool)
    inside[cells[0] : cells[1], cells[2] : cells[3]] = True
    if not seeds.fine.any() and not (seeds.coarse & ~inside).any():
        msg = (
            f"the {ph.cage_type} cage's contaminated set covers no water of {src.source}; re-run geocage plan"
        )
        raise InputError(msg)
    sensed = _sensed(grid, ph.sensors, optimistic=False)
    flood = _flood(grid, src, water, sensed, seeds)
    if not (flood.leaking_fine.size or flood.leaking_coarse.size):
        return grid, int(water.sum()), "closed", None, False
    lines_src = to_source(src, ph.lines)
    stations = np.array([s.station_xyz for s in ph.sensors])
    point = ph.sighting_xyz[:2]
    the_band = band(grid, lines_src, ph.shell)
    open_ = (water & ~sensed) | unknown_voxels(grid)
    leak = locate_leak(grid, src, the_band, stations, flood, water, (seeds.fine, seeds.coarse), point, open_)
    del sensed, open_
    from_spread = leak.how == "spill" and leak.voxel is not None and bool(seeds.spread_fine[leak.voxel])
    del flood
    optimistic = _flood(grid, src, water, _sensed(grid, ph.sensors, optimistic=True), seeds)
    real = optimistic.leaking_fine.size or optimistic.leaking_coarse.size
    return grid, int(water.sum()), "leak" if real else "unresolved", leak, from_spread


def check_phase(
    src: SourceGrid,
    ph: PhaseSetup,
    *,
    voxel_size_m,
    max_voxels: int,
    refine: bool,
    refine_voxels: int | None = None,
) -> PhaseOutcome:
    """Flood one cage's open water from its seeds; refine while unresolved and within budget.

    ``refine_voxels``: the largest window a refinement may take (default ``max_voxels``).
    """
    import time

    started = time.perf_counter()
    cells = window_cells(src, ph.sensors)
    sub = choose_sub(src, cells, ph.sensors, voxel_size_m, max_voxels)
    budget = max_voxels if refine_voxels is None else max(refine_voxels, max_voxels)
    while True:
        grid, checked, status, leak, from_spread = _one_pass(src, ph, cells, sub)
        finer = 2 * sub
        if status != "unresolved" or not refine or voxel_count(src, cells, finer) > budget:
            break
        logger.info("verify: unresolved at %.1f m voxels; refining to %.1f m", grid.size_m, grid.size_m / 2)
        sub = finer
    seconds = time.perf_counter() - started
    logger.info(
        "verify: %s cage of %d stations: %s (%d water voxels of %.1f m x %.1f m, %d layers, %.1f s)",
        ph.cage_type, len(ph.sensors), status, checked, grid.size_m, grid.layer_m, grid.layers, seconds,
    )  # fmt: skip
    return PhaseOutcome(status, checked, grid.size_m, leak, from_spread, seconds)
