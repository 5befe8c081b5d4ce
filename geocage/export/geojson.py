"""Write a plan in the formats users take away; GeoJSON and the whole output set.

Every writer of the export stage takes a :class:`geocage.model.Plan` (work
CRS, metres, depth positive down) and writes EPSG:4326 longitude/latitude. A
depth always goes out as a negative third coordinate (or altitude, or GPX
``ele``) and, where the format has properties, also as ``depth_m`` (positive
down). Each writer writes a temporary file beside the target and renames it
into place (:func:`write_atomic`), so a reader never sees half a file.

The stage is one module per output format, so each reads in one sitting:

- this module: the shared helpers (lon/lat transform and rounding, depth
  checks, vehicle ids, headings), ``plan.geojson``
  (:func:`plan_feature_collection`, :func:`write_geojson`) and the set of
  ``plan`` outputs (:func:`write_plan_files`, :func:`check_outputs_free`);
- :mod:`geocage.export.kml`: ``plan.kml``, the GeoJSON layers for Google Earth;
- :mod:`geocage.export.qgc`: one QGroundControl ``mission-auv<K>.plan`` per
  vehicle (waypoints, yaw items, hold headings);
- :mod:`geocage.export.gpx`: each vehicle's route (its transit simplified in
  3-D, one leg per phase), which the missions reuse, and ``routes.gpx``.

The format modules import their helpers from here. :func:`write_plan_files`
writes the whole set into a folder, all or nothing, including
``report.html`` from :mod:`geocage.report.page`; it imports the format writers and
the report inside the function, since they all draw on this module, not the
other way round.

References: RFC 7946 (GeoJSON).
"""

from __future__ import annotations

import json
import logging
import math
import os
import secrets
import shutil
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from geocage.errors import InputError
from geocage.model import Plan, Station, Transit
from geocage.terrain.read import Terrain

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Figures = Mapping[str, "Figure | bytes"] | None

__all__ = [
    "DEGREE_DECIMALS",
    "PLAN_FILE_NAMES",
    "check_outputs_free",
    "lonlat_geometry",
    "plan_feature_collection",
    "write_atomic",
    "write_geojson",
    "write_plan_files",
]

logger = logging.getLogger(__name__)

DEGREE_DECIMALS = 6  # 1e-6 degree is about 0.1 m
DEPTH_DECIMALS = 2


# ---------------------------------------------------------------- shared helpers


def write_atomic(path: Path | str, data: bytes | str) -> Path:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place.

    The temporary file is created with mode 0o666 less the umask, like
    ``open(path, "w")``, so the result has the usual permissions.
    """
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def lonlat_geometry(geom: BaseGeometry, crs: Any) -> BaseGeometry:
    """A 2-D work-CRS geometry in EPSG:4326 lon/lat (rounded, right-hand-rule rings)."""
    return _geometry_lonlat(Transformer.from_crs(crs, "EPSG:4326", always_xy=True), geom)


def _iso_z(t: datetime) -> str:
    """ISO-8601 in UTC with a 'Z' suffix, to the second (or finer if present)."""
    utc = t.astimezone(UTC)
    text = utc.isoformat(timespec="microseconds" if utc.microsecond else "seconds")
    return text.replace("+00:00", "Z")


def _transformer(plan: Plan) -> Transformer:
    return Transformer.from_crs(plan.crs, "EPSG:4326", always_xy=True)


def _lonlat(tf: Transformer, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lon, lat = tf.transform(np.asarray(x_m, float), np.asarray(y_m, float))
    lon = np.round(np.asarray(lon, float), DEGREE_DECIMALS)
    lat = np.round(np.asarray(lat, float), DEGREE_DECIMALS)
    if not (np.all(np.isfinite(lon)) and np.all(np.isfinite(lat))):
        msg = "a plan coordinate has no longitude/latitude; check the plan CRS"
        raise InputError(msg)
    return lon, lat


def _geometry_lonlat(tf: Transformer, geom: BaseGeometry) -> BaseGeometry:
    """A 2-D geometry to rounded lon/lat with counter-clockwise exterior rings."""

    def to_lonlat(xy: np.ndarray) -> np.ndarray:
        lon, lat = _lonlat(tf, xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    out = shapely.transform(shapely.force_2d(geom), to_lonlat)
    if out.geom_type == "Polygon":
        return orient(out, 1.0)
    if out.geom_type == "MultiPolygon":
        return shapely.MultiPolygon([orient(p, 1.0) for p in out.geoms])
    return out


def _depth(value: float, what: str) -> float:
    if not math.isfinite(value) or value < 0:
        msg = f"{what} has depth {value} m; depths are positive down and finite"
        raise InputError(msg)
    return round(float(value), DEPTH_DECIMALS)


def _position(tf: Transformer, x_m: float, y_m: float, depth_m: float, what: str) -> list[float]:
    lon, lat = _lonlat(tf, np.array([x_m]), np.array([y_m]))
    return [float(lon[0]), float(lat[0]), -_depth(depth_m, what) or 0.0]


def _vehicle_xyz(station: Station) -> tuple[float, float, float]:
    if station.vehicle_xyz_m is not None:
        return station.vehicle_xyz_m
    return (station.x_m, station.y_m, station.depth_m)


def _transit_of(plan: Plan, auv_id: int) -> Transit | None:
    return next((t for t in plan.transits if t.auv_id == auv_id), None)


def _auv_ids(plan: Plan) -> list[int]:
    ids = sorted({s.auv_id for s in plan.stations})
    if len(ids) != len(plan.stations):
        msg = "plan has two stations with the same auv_id; give each vehicle one station"
        raise InputError(msg)
    return ids


def _fleet_ids(plan: Plan) -> list[int]:
    """Every vehicle with a station in any phase of the plan."""
    for phase in plan.phases:
        _auv_ids(phase)  # one station per vehicle and phase
    return sorted({s.auv_id for phase in plan.phases for s in phase.stations})


def _heading_deg(tf: Transformer, station: Station) -> float | None:
    """True-north heading from a station's vehicle to the station (None if it sits on it)."""
    from pyproj import Geod

    vx, vy, _ = _vehicle_xyz(station)
    if math.hypot(station.x_m - vx, station.y_m - vy) == 0:
        return None
    lon, lat = tf.transform(np.array([vx, station.x_m]), np.array([vy, station.y_m]))  # unrounded
    azimuth, _, _ = Geod(ellps="WGS84").inv(float(lon[0]), float(lat[0]), float(lon[1]), float(lat[1]))
    return float(azimuth) % 360.0


# ---------------------------------------------------------------- GeoJSON


def _feature(geometry: dict | None, properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _geometry_dict(tf: Transformer, geom: BaseGeometry | None) -> dict | None:
    if geom is None or geom.is_empty:
        return None
    return json.loads(json.dumps(mapping(_geometry_lonlat(tf, geom))))


def _station_features(tf: Transformer, plan: Plan) -> list[dict]:
    features = []
    shape = "sphere" if plan.cage_type == "capturing" else plan.summary.get("sensor_shape", "sphere")
    for s in sorted(plan.stations, key=lambda s: s.auv_id):
        what = f"station of vehicle {s.auv_id}"
        props = {
            "kind": "station",
            "auv_id": s.auv_id,
            "depth_m": _depth(s.depth_m, what),
            "sensor_range_m": float(s.sensor_range_m),
            "eta_s": None if s.eta_s is None else round(float(s.eta_s), 1),
            "cage_type": s.cage_type,
            "sensor_shape": shape,
        }
        if shape == "cone" and s.vehicle_xyz_m is not None:
            vx, vy, vd = s.vehicle_xyz_m
            props["vehicle"] = _position(tf, vx, vy, vd, f"vehicle {s.auv_id} position")
            height = plan.summary.get("cone_height_m")
            if not isinstance(height, int | float):  # an older plan: the vehicle stood on the cone's base
                height = math.dist((s.x_m, s.y_m, s.depth_m), (vx, vy, vd))
            props["cone_height_m"] = round(float(height), 2)
            heading = _heading_deg(tf, s)
            if heading is not None:
                props["heading_deg"] = round(heading, 2)  # the way the vehicle faces: along its cone
        if s.capture_xyz_m is not None:  # where the vehicle ends the shrink of a capturing cage
            props["capture_position"] = _position(
                tf, *s.capture_xyz_m, f"capture position of vehicle {s.auv_id}"
            )
        point = {"type": "Point", "coordinates": _position(tf, s.x_m, s.y_m, s.depth_m, what)}
        features.append(_feature(point, props))
    return features


def _transit_features(tf: Transformer, plan: Plan) -> list[dict]:
    features = []
    for t in sorted(plan.transits, key=lambda t: t.auv_id):
        path = np.asarray(t.path_xyz_m, dtype=float)
        if len(path) < 2:
            continue
        lon, lat = _lonlat(tf, path[:, 0], path[:, 1])
        depth = [_depth(d, f"transit of vehicle {t.auv_id}") for d in path[:, 2]]
        coords = [[float(a), float(b), -d or 0.0] for a, b, d in zip(lon, lat, depth, strict=True)]
        props = {
            "kind": "transit",
            "auv_id": t.auv_id,
            "length_m": round(float(t.length_m), 1),
            "eta_s": round(float(t.eta_s), 1),
        }
        features.append(_feature({"type": "LineString", "coordinates": coords}, props))
    return features


def _bbox(features: Iterable[dict]) -> list[float] | None:
    """RFC 7946 bbox: 3-D over all positions, 2-D positions counted at z = 0 (the surface)."""
    lons, lats, zs = [], [], []

    def walk(c: Any) -> None:
        if c and isinstance(c[0], (int, float)):
            lons.append(c[0])
            lats.append(c[1])
            zs.append(c[2] if len(c) > 2 else 0.0)
        else:
            for sub in c:
                walk(sub)

    for f in features:
        if f["geometry"] is not None:
            walk(f["geometry"]["coordinates"])
    if not lons:
        return None
    return [min(lons), min(lats), min(zs), max(lons), max(lats), max(zs)]


def _phase_features(tf: Transformer, phase: Plan) -> list[dict]:
    """Contaminated area, cage, stations and transits of one phase."""
    features = [
        _feature(
            _geometry_dict(tf, phase.contaminated_area),
            {
                "kind": "contaminated_area",
                "at_time": _iso_z(phase.contaminated_at_time),
                "entity_speed_m_s": float(phase.entity_speed_m_s),
            },
        ),
        _feature(
            _geometry_dict(tf, phase.cage_lines),
            {
                "kind": "cage",
                "cage_type": phase.cage_type,
                "wall_area_m2": round(float(phase.wall_area_m2), 1),
                "length_m": round(float(phase.cage_length_m), 1),
            },
        ),
    ]
    features.extend(_station_features(tf, phase))
    features.extend(_transit_features(tf, phase))
    return features


def plan_feature_collection(plan: Plan) -> dict[str, Any]:
    """The plan as an RFC 7946 FeatureCollection (a JSON-ready dict).

    Features, each with the property ``kind`` (CONTRACT.md): ``sighting``
    (Point [lon, lat, -depth_m]; ``time``, ``index``, ``depth_m``),
    ``contaminated_area`` ((Multi)Polygon; ``at_time``, ``entity_speed_m_s``),
    ``cage`` ((Multi)LineString; ``cage_type``, ``wall_area_m2``,
    ``length_m``), ``station`` (Point [lon, lat, -depth_m]; ``auv_id``,
    ``depth_m``, ``sensor_range_m``, ``eta_s``, ``cage_type``) and
    ``transit`` (3-D LineString; ``auv_id``, ``length_m``, ``eta_s``).

    Notes
    -----
    Coordinates are EPSG:4326 lon/lat rounded to 1e-6 degree (about 0.1 m),
    depths to 1 cm. Exterior rings are counter-clockwise and holes clockwise
    (RFC 7946 section 3.1.6). The top-level ``bbox`` is 3-D; surface
    geometries (area, cage) count at z = 0. Features whose geometry is empty
    keep their properties with ``"geometry": null``. A plan with earlier
    phases (a containing cage before a capturing one) writes the area, cage,
    stations and transits of every phase, each tagged by its ``cage_type``.
    """
    tf = _transformer(plan)
    features = []
    for s in plan.sightings:
        what = f"sighting {s.index}"
        point = {"type": "Point", "coordinates": _position(tf, s.x_m, s.y_m, s.depth_m, what)}
        props = {
            "kind": "sighting",
            "time": _iso_z(s.time),
            "index": s.index,
            "depth_m": _depth(s.depth_m, what),
        }
        features.append(_feature(point, props))
    for phase in plan.phases:
        features.extend(_phase_features(tf, phase))
    collection: dict[str, Any] = {"type": "FeatureCollection"}
    bbox = _bbox(features)
    if bbox is not None:
        collection["bbox"] = bbox
    collection["features"] = features
    return collection


def write_geojson(plan: Plan, path: Path | str) -> Path:
    """Write ``plan.geojson``: the plan as an RFC 7946 FeatureCollection.

    See :func:`plan_feature_collection` for the features. One feature per
    line, so that the file diffs and greps well.

    Returns
    -------
    Path
        The written file.
    """
    fc = plan_feature_collection(plan)
    dump = {"allow_nan": False, "separators": (",", ":")}
    head = {k: v for k, v in fc.items() if k != "features"}
    lines = ",\n".join(json.dumps(f, **dump) for f in fc["features"])
    text = json.dumps(head, **dump)[:-1] + ',"features":[\n' + lines + "\n]}\n"
    out = write_atomic(path, text)
    logger.info("wrote %s: %d features", out, len(fc["features"]))
    return out


# ---------------------------------------------------------------- the set of plan files

PLAN_FILE_NAMES = ("plan.geojson", "plan.kml", "routes.gpx", "report.html", "summary.json")
_MISSION_GLOB = "mission-auv*.plan"


def _json_ready(value: Any) -> Any:
    """Summary values as plain JSON: numpy scalars to Python, non-finite floats to null."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _existing_outputs(out_dir: Path, names: Iterable[str]) -> list[Path]:
    if not out_dir.exists():
        return []
    if not out_dir.is_dir():
        msg = f"{out_dir} is a file; give --out a folder"
        raise InputError(msg)
    found = [out_dir / n for n in names if (out_dir / n).exists()]
    return found + sorted(set(out_dir.glob(_MISSION_GLOB)) - set(found))


def check_outputs_free(out_dir: Path | str, *, overwrite: bool = False) -> None:
    """Refuse early if ``out_dir`` already holds plan files and ``overwrite`` is off.

    Checks :data:`PLAN_FILE_NAMES` and any ``mission-auv*.plan``, so the CLI
    can stop before the (long) planning rather than after it.

    Raises
    ------
    InputError
        "<file> exists; pass --overwrite", or ``out_dir`` is a file.
    """
    existing = _existing_outputs(Path(out_dir), PLAN_FILE_NAMES)
    if existing and not overwrite:
        more = f" (and {len(existing) - 1} more plan files)" if len(existing) > 1 else ""
        msg = f"{existing[0]} exists{more}; pass --overwrite"
        raise InputError(msg)


def _write_set(plan: Plan, terrain: Terrain, folder: Path, figures: Figures) -> list[str]:
    # the format writers and the report draw on this module: import them late
    from geocage.export.gpx import write_gpx
    from geocage.export.kml import write_kml
    from geocage.export.qgc import write_qgc_plans
    from geocage.report.page import write_report

    write_geojson(plan, folder / "plan.geojson")
    write_kml(plan, folder / "plan.kml")
    missions = [p.name for p in write_qgc_plans(plan, folder)]
    write_gpx(plan, folder / "routes.gpx")
    write_report(plan, terrain, folder / "report.html", figures=figures)
    summary = json.dumps(_json_ready(plan.summary), indent=2, allow_nan=False)
    write_atomic(folder / "summary.json", summary + "\n")
    return [*PLAN_FILE_NAMES[:2], *missions, *PLAN_FILE_NAMES[2:]]


def _move_into(staging: Path, out_dir: Path, names: list[str], stale: list[Path]) -> None:
    """Move the staged files into ``out_dir``; on failure put the old files back."""
    backup = staging / ".previous"
    backup.mkdir()
    saved: list[tuple[Path, Path]] = []
    placed: list[Path] = []
    try:
        for target in [out_dir / n for n in names] + stale:
            if target.exists():
                keep = backup / target.name
                os.replace(target, keep)
                saved.append((keep, target))
        for n in names:
            os.replace(staging / n, out_dir / n)
            placed.append(out_dir / n)
    except BaseException:
        for p in placed:
            p.unlink(missing_ok=True)
        for keep, target in saved:
            os.replace(keep, target)
        raise


def write_plan_files(
    plan: Plan, terrain: Terrain, out_dir: Path | str, *, overwrite: bool = False, figures: Figures = None
) -> list[Path]:
    """Write every ``plan`` output into ``out_dir``, all or nothing.

    Writes ``plan.geojson``, ``plan.kml``, ``mission-auv<K>.plan`` per
    vehicle, ``routes.gpx``, ``report.html`` (:func:`geocage.report.page.write_report`,
    with ``figures``) and ``summary.json`` (``plan.summary``, indent 2,
    non-finite numbers as null).

    Everything is first written into a temporary folder beside ``out_dir``
    (same file system); a new ``out_dir`` is then that folder renamed, an
    existing one receives the files by rename. If anything fails, the
    temporary folder is removed and files already moved are taken back, so
    no half-written set remains. With ``overwrite``, stale
    ``mission-auv*.plan`` files of vehicles no longer in the plan are removed.

    Returns
    -------
    list of Path
        The written files.

    Raises
    ------
    InputError
        If a target exists and ``overwrite`` is off ("… exists; pass
        --overwrite"), or ``out_dir`` is a file.
    """
    out_dir = Path(out_dir)
    check_outputs_free(out_dir, overwrite=overwrite)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = out_dir.parent / f".{out_dir.name}.{secrets.token_hex(6)}.tmp"
    staging.mkdir(0o777)
    try:
        names = _write_set(plan, terrain, staging, figures)
        if not out_dir.exists():
            os.rename(staging, out_dir)
        else:
            stale = [p for p in out_dir.glob(_MISSION_GLOB) if p.name not in names]
            _move_into(staging, out_dir, names, stale)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    logger.info("wrote %d plan files to %s", len(names), out_dir)
    return [out_dir / n for n in names]
