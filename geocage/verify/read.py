"""Reading a written plan for :mod:`geocage.verify.check` (private): files, checksums, geometry.

The independent check reads only what ``geocage plan`` wrote. This module
turns those files into what the check needs, in the terrain's work CRS:
:func:`read_json` reads ``summary.json`` and ``plan.geojson``,
:func:`read_plan_terrain` re-reads the terrain files ``summary.json`` names
(their checksums must still match), and :func:`parse_plan` gives the
stations' sensors, the contaminated area, the cage trace and the last
sighting as a :class:`PlanGeometry`. It is apart from the voxel check so
that :mod:`geocage.verify.check` holds the check itself: the flood, the leak and
the report.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Transformer
from shapely.geometry import shape
from shapely.geometry.base import BaseGeometry

from geocage.errors import InputError
from geocage.terrain.read import Terrain, read_terrain, sha256_file

__all__ = ["PlanGeometry", "Sensor", "parse_plan", "read_json", "read_plan_terrain"]


@dataclass(frozen=True, slots=True)
class Sensor:
    auv_id: int | None
    station_xyz: tuple[float, float, float]
    range_m: float
    apex_xyz: tuple[float, float, float] | None = None  # cone only
    height_m: float | None = None  # cone only


@dataclass(frozen=True, slots=True, eq=False)
class PlanGeometry:
    cage_type: str
    sensors: tuple[Sensor, ...]
    area: BaseGeometry
    cage_lines: BaseGeometry | None
    sighting_xyz: tuple[float, float, float] | None
    capture_shape: str = "sphere"  # a capturing cage: "sphere" (its shell) or "cylinder" (its wall)

    @property
    def sphere(self) -> bool:
        """A capturing sphere: the cage is its shell around the later sighting, not a wall."""
        capturing = self.cage_type == "capturing" and self.sighting_xyz is not None
        return capturing and self.capture_shape == "sphere"


def read_json(path: Path, fix: str) -> Any:
    if not path.is_file():
        msg = f"{path} does not exist; {fix}"
        raise InputError(msg)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        msg = f"{path} is not valid JSON ({exc}); re-run geocage plan to rewrite it"
        raise InputError(msg) from exc


def _input_file(summary: dict, key: str, source: Path) -> Path | None:
    inputs = summary.get("inputs")
    if not isinstance(inputs, dict) or key not in inputs:
        if key == "coastline":
            return None
        msg = f"{source}: inputs.{key} is missing; re-run geocage plan to write a complete summary"
        raise InputError(msg)
    entry = inputs[key]
    if entry is None and key == "coastline":
        return None
    if not isinstance(entry, dict) or "path" not in entry or "sha256" not in entry:
        msg = f"{source}: inputs.{key} must be {{path, sha256}}; re-run geocage plan"
        raise InputError(msg)
    path = Path(entry["path"])
    if not path.is_file():
        msg = f"{key} file {path} named in {source} does not exist; restore it or re-run geocage plan"
        raise InputError(msg)
    digest = sha256_file(path)
    if digest != entry["sha256"]:
        msg = (
            f"{key} file {path} has changed since the plan was written (sha256 {digest[:12]}… but "
            f"{source} records {str(entry['sha256'])[:12]}…); restore the file or re-run geocage plan"
        )
        raise InputError(msg)
    return path


def read_plan_terrain(summary: dict, source: Path) -> Terrain:
    bathymetry = _input_file(summary, "bathymetry", source)
    coastline = _input_file(summary, "coastline", source)
    options = summary.get("terrain_options") or {}
    terrain = read_terrain(
        bathymetry,
        coastline,
        values=options.get("values", "auto"),
        nodata=options.get("nodata", "auto"),
        work_crs=options.get("work_crs"),
    )
    recorded = summary.get("work_crs")
    if recorded and not terrain.crs.equals(CRS.from_user_input(recorded)):
        msg = (
            f"{source}: work_crs is {recorded} but the terrain reads as {terrain.crs.to_string()}; "
            "re-run geocage plan with the current terrain options"
        )
        raise InputError(msg)
    return terrain


def _xyz(tf: Transformer, lonlat: Any, depth_m: float, what: str) -> tuple[float, float, float]:
    try:
        lon, lat = float(lonlat[0]), float(lonlat[1])
    except (TypeError, ValueError, IndexError) as exc:
        msg = f"{what}: position {lonlat!r} is not [lon, lat, -depth]; re-run geocage plan"
        raise InputError(msg) from exc
    x, y = tf.transform(lon, lat)
    return float(x), float(y), float(depth_m)


def _number(props: dict, key: str, what: str, default: float | None = None) -> float:
    value = props.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        msg = f"{what}: property {key} = {value!r} is not a number; re-run geocage plan"
        raise InputError(msg)
    return float(value)


def _sensor(tf: Transformer, feature: dict, index: int, default_shape: str, source: Path) -> Sensor:
    props = feature.get("properties") or {}
    what = f"{source}: station feature {index} (auv_id {props.get('auv_id')})"
    coords = (feature.get("geometry") or {}).get("coordinates") or []
    fallback = -float(coords[2]) if len(coords) > 2 else None
    depth = _number(props, "depth_m", what, fallback)
    radius = _number(props, "sensor_range_m", what)
    if radius <= 0:
        msg = f"{what}: sensor_range_m = {radius} must be > 0; re-run geocage plan"
        raise InputError(msg)
    station = _xyz(tf, coords, depth, what)
    auv = props.get("auv_id")
    auv = int(auv) if isinstance(auv, (int, float)) and not isinstance(auv, bool) else None
    if props.get("sensor_shape", default_shape) != "cone":
        return Sensor(auv, station, radius)
    vehicle = props.get("vehicle")
    if not isinstance(vehicle, list) or len(vehicle) < 3:
        msg = f"{what}: a cone sensor needs property vehicle = [lon, lat, -depth_m]; re-run geocage plan"
        raise InputError(msg)
    apex = _xyz(tf, vehicle, -float(vehicle[2]), what)
    distance = float(np.linalg.norm(np.subtract(station, apex)))
    height = _number(props, "cone_height_m", what, distance)
    if distance <= 0 or height <= 0:
        msg = f"{what}: the vehicle sits on its station; a cone needs a positive height"
        raise InputError(msg)
    return Sensor(auv, station, radius, apex, height)


def parse_plan(doc: Any, summary: dict, terrain: Terrain, source: Path) -> PlanGeometry:
    if not isinstance(doc, dict) or not isinstance(doc.get("features"), list):
        msg = f"{source} is not a GeoJSON FeatureCollection; re-run geocage plan"
        raise InputError(msg)
    tf = Transformer.from_crs("EPSG:4326", terrain.crs, always_xy=True)
    by_kind: dict[str, list[dict]] = {}
    for feature in doc["features"]:
        kind = ((feature or {}).get("properties") or {}).get("kind")
        by_kind.setdefault(str(kind), []).append(feature)
    cage_type = summary.get("cage_type", "containing")
    if cage_type not in ("containing", "capturing"):
        msg = f"{source.with_name('summary.json')}: cage_type {cage_type!r}; use containing or capturing"
        raise InputError(msg)
    stations = by_kind.get("station", [])
    of_type = [f for f in stations if (f.get("properties") or {}).get("cage_type", cage_type) == cage_type]
    if not of_type:
        msg = (
            f"{source} has no station features of the {cage_type} cage; nothing to verify "
            "(re-run geocage plan, or check that the plan found a cage)"
        )
        raise InputError(msg)
    shape_default = summary.get("sensor_shape", "sphere")
    sensors = tuple(_sensor(tf, f, i, shape_default, source) for i, f in enumerate(of_type))
    areas = by_kind.get("contaminated_area", [])
    if cage_type == "capturing" and areas:  # the capture's: the area when it closes, the last one
        areas = [max(areas, key=lambda f: str((f.get("properties") or {}).get("at_time", "")))]
    area = _union(tf, areas)
    if area is None or area.is_empty:
        msg = f"{source} has no contaminated_area feature; re-run geocage plan"
        raise InputError(msg)

    def of_cage(f: dict) -> bool:
        return (f.get("properties") or {}).get("cage_type", cage_type) == cage_type

    lines = _union(tf, [f for f in by_kind.get("cage", []) if of_cage(f)])
    shape = str((summary.get("capture") or {}).get("shape", "sphere"))
    sighting = _last_sighting(tf, by_kind.get("sighting", []))
    return PlanGeometry(cage_type, sensors, area, lines, sighting, shape)


def _union(tf: Transformer, features: list[dict]) -> BaseGeometry | None:
    import shapely

    geoms = []
    for f in features:
        try:
            g = shape(f["geometry"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            msg = f"plan feature {f.get('properties')} has no valid geometry ({exc}); re-run geocage plan"
            raise InputError(msg) from exc
        geoms.append(shapely.transform(g, lambda xy: np.column_stack(tf.transform(xy[:, 0], xy[:, 1]))))
    return shapely.union_all(geoms) if geoms else None


def _last_sighting(tf: Transformer, features: list[dict]) -> tuple[float, float, float] | None:
    if not features:
        return None
    last = max(features, key=lambda f: (f.get("properties") or {}).get("index", 0))
    props = last.get("properties") or {}
    coords = (last.get("geometry") or {}).get("coordinates") or []
    depth = props.get("depth_m", -coords[2] if len(coords) > 2 else 0.0)
    return _xyz(tf, coords, float(depth), "sighting")
