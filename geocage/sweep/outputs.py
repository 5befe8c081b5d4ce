"""The files a sweep writes: sweep.tif, sweep.geojson, sweep.parquet and summary.json.

Every file is built from the journal's records sorted by candidate id, so a
resumed sweep writes the same bytes as an uninterrupted one, and each is
written to a temporary file beside its target and renamed into place.

- ``sweep.tif``: float32 GeoTIFF on the sweep grid (its CRS and transform),
  one band per figure (:data:`~geocage.sweep.sizing.FIGURES`, band
  descriptions set), nodata (-9999) where no candidate lies or no cage exists
  (and ``margin_s`` also where a closed basin needs no wall, margin infinite).
- ``sweep.geojson``: RFC 7946 points (lon/lat) with every figure, the status
  and the reason when no cage exists.
- ``sweep.parquet``: the same table (GeoParquet, lon/lat).
- ``summary.json``: counts, the inputs and the curve "fraction of the water
  cageable with at most K AUVs".
"""

from __future__ import annotations

import json
import logging
import math
import os
import secrets
from pathlib import Path
from typing import Any

import numpy as np

from geocage.sweep.candidates import Candidates, lonlat
from geocage.sweep.sizing import FIGURES, SweepContext

__all__ = ["NODATA", "OUTPUT_NAMES", "cageable_curve", "sweep_summary", "sweep_table", "write_sweep_files"]

logger = logging.getLogger(__name__)

NODATA = -9999.0
OUTPUT_NAMES = ("sweep.tif", "sweep.geojson", "sweep.parquet", "summary.json", "report.html")
COLUMNS = (
    "id",
    "lon",
    "lat",
    "x_m",
    "y_m",
    "status",
    "auvs_needed",
    "vehicles_per_base",
    "wall_area_m2",
    "cage_length_m",
    "margin_s",
    "design_s",
    "close_s",
    "reason",
)


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")


def _replace(tmp: Path, path: Path) -> Path:
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def sweep_table(candidates: Candidates, records: dict[int, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per journalled candidate, in id order, with its lon/lat and work-CRS position."""
    lon, lat = lonlat(candidates)
    rows = []
    for i in np.argsort(candidates.id, kind="stable"):
        record = records.get(int(candidates.id[i]))
        if record is None:
            continue
        row = {k: record.get(k) for k in COLUMNS}
        row.update(
            id=int(candidates.id[i]),
            lon=round(float(lon[i]), 7),
            lat=round(float(lat[i]), 7),
            x_m=float(candidates.x_m[i]),
            y_m=float(candidates.y_m[i]),
        )
        rows.append(row)
    return rows


def cageable_curve(rows: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Fraction of the planned water candidates cageable with at most K AUVs, K = 0 .. max needed.

    Each grid candidate stands for the same area of water, so this is the
    fraction of the swept water. Skipped candidates (land) do not count.
    """
    planned = [r for r in rows if r["status"] != "skipped"]
    needed = np.array([r["auvs_needed"] for r in planned if r["auvs_needed"] is not None], dtype=int)
    if not planned:
        return []
    top = int(needed.max()) if needed.size else 0
    return [{"auvs": k, "fraction": float(np.sum(needed <= k)) / len(planned)} for k in range(top + 1)]


def sweep_summary(
    ctx: SweepContext, candidates: Candidates, rows: list[dict[str, Any]], *, complete: bool
) -> dict[str, Any]:
    """The figures of ``summary.json`` (see the module notes)."""
    cfg = ctx.config
    status = [r["status"] for r in rows]
    needed = [r["auvs_needed"] for r in rows if r["auvs_needed"] is not None]
    return {
        "complete": complete,
        "candidates": len(candidates),
        "done": len(rows),
        "cageable": status.count("cageable"),
        "no_cage": status.count("no_cage"),
        "skipped": status.count("skipped"),
        "auvs_needed_min": min(needed) if needed else None,
        "auvs_needed_max": max(needed) if needed else None,
        "cageable_curve": cageable_curve(rows),
        "candidate_source": candidates.source,
        "spacing_m": candidates.spacing_m,
        "grid_shape": list(candidates.shape),
        "grid_transform": list(candidates.transform)[:6],
        "work_crs": candidates.crs.to_string(),
        "bases": [{"lon": p.lon, "lat": p.lat, "depth_m": p.depth_m} for p in cfg.fleet.starts],
        "max_vehicles_per_base": ctx.max_vehicles_per_base,
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "deploy_delay_s": ctx.scenario.deploy_s,
        "sensor": {
            "shape": cfg.sensor.shape,
            "range_m": cfg.sensor.range_m,
            "cone_height_m": cfg.sensor.cone_height_m,
        },
        "config": str(cfg.path.name),
        "inputs": dict(ctx.terrain.checksums),
        "checksum": ctx.checksum,
    }


def _write_tif(path: Path, candidates: Candidates, rows: list[dict[str, Any]]) -> None:
    import rasterio

    bands = np.full((len(FIGURES), *candidates.shape), NODATA, dtype=np.float32)
    index = {int(c): i for i, c in enumerate(candidates.id)}
    for row in reversed(rows):  # the lowest id wins a cell shared by several file points
        i = index[row["id"]]
        r, c = int(candidates.row[i]), int(candidates.col[i])
        if r < 0 or row["status"] != "cageable":
            continue
        for b, name in enumerate(FIGURES):
            value = row[name]
            bands[b, r, c] = NODATA if value is None or not math.isfinite(value) else value
    tmp = _tmp(path)
    profile = {
        "driver": "GTiff",
        "height": candidates.shape[0],
        "width": candidates.shape[1],
        "count": len(FIGURES),
        "dtype": "float32",
        "crs": candidates.crs.to_wkt(),
        "transform": candidates.transform,
        "nodata": NODATA,
        "compress": "deflate",
    }
    try:
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(bands)
            for b, name in enumerate(FIGURES, start=1):
                dst.set_band_description(b, name)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _replace(tmp, path)


def _geojson(rows: list[dict[str, Any]]) -> dict[str, Any]:
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [r["lon"], r["lat"]]},
            "properties": {k: r[k] for k in COLUMNS if k not in ("lon", "lat")},
        }
        for r in rows
    ]
    return {"type": "FeatureCollection", "features": features}


def _write_parquet(path: Path, rows: list[dict[str, Any]]) -> None:
    import geopandas as gpd
    import pandas as pd

    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    for name in ("auvs_needed", "vehicles_per_base"):
        frame[name] = frame[name].astype("Int64")
    for name in ("wall_area_m2", "cage_length_m", "margin_s", "design_s", "close_s"):
        frame[name] = frame[name].astype("float64")
    gdf = gpd.GeoDataFrame(frame, geometry=gpd.points_from_xy(frame["lon"], frame["lat"]), crs="EPSG:4326")
    tmp = _tmp(path)
    try:
        gdf.to_parquet(tmp, index=False)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _replace(tmp, path)


def write_sweep_files(
    ctx: SweepContext,
    candidates: Candidates,
    records: dict[int, dict[str, Any]],
    out_dir: Path,
    *,
    complete: bool,
) -> list[Path]:
    """Write sweep.tif, sweep.geojson, sweep.parquet, summary.json and report.html into ``out_dir``."""
    from geocage.export.geojson import write_atomic
    from geocage.sweep.report import write_sweep_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep_table(candidates, records)
    summary = sweep_summary(ctx, candidates, rows, complete=complete)
    _write_tif(out / "sweep.tif", candidates, rows)
    write_atomic(out / "sweep.geojson", json.dumps(_geojson(rows), allow_nan=False))
    _write_parquet(out / "sweep.parquet", rows)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    write_sweep_report(ctx, candidates, rows, summary, out / "report.html")
    logger.info("wrote %d candidates (%s) to %s", len(rows), "complete" if complete else "partial", out)
    return [out / n for n in OUTPUT_NAMES]
