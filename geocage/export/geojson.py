"""``plan.geojson``: a plan as an RFC 7946 FeatureCollection in EPSG:4326.

Every writer of the export stage takes a :class:`geocage.model.Plan` (work
CRS, metres, depth positive down) and writes EPSG:4326 longitude/latitude. A
depth always goes out as a negative third coordinate (or altitude, or GPX
``ele``) and, where the format has properties, also as ``depth_m`` (positive
down). Each writer writes a temporary file beside the target and renames it
into place (:func:`geocage.export.common.write_atomic`), so a reader never sees half a file.

The stage is one module per output format, so each reads in one sitting:

- :mod:`geocage.export.common`: the shared helpers (lon/lat transform and
  rounding, depth checks, vehicle ids, headings, atomic writes);
- this module: ``plan.geojson`` (:func:`plan_feature_collection`, :func:`write_geojson`);
- :mod:`geocage.export.kml`: ``plan.kml``, the GeoJSON layers for Google Earth;
- :mod:`geocage.export.qgc`: one QGroundControl ``mission-auv<K>.plan`` per
  vehicle (waypoints, yaw items, hold headings);
- :mod:`geocage.export.gpx`: each vehicle's route (its transit simplified in
  3-D, one leg per phase), which the missions reuse, and ``routes.gpx``.

The whole set of a plan's files, report included, is written by
:func:`geocage.report.outputs.write_plan_files`, above both stages.

References: RFC 7946 (GeoJSON).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import Transformer
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry

from geocage.export.common import (
    _depth,
    _geometry_lonlat,
    _heading_deg,
    _iso_z,
    _lonlat,
    _position,
    _transformer,
    mission_sets,
    write_atomic,
)
from geocage.model import Plan

__all__ = ["plan_feature_collection", "write_geojson"]

logger = logging.getLogger(__name__)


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


def _phase_features(tf: Transformer, phase: Plan, flown: dict[str, Any] | None = None) -> list[dict]:
    """Contaminated area, cage, stations and transits of one phase.

    ``flown`` (the phase's mission set: ``phase``, ``mission_folder``,
    ``fly_from``, ``on_station_by``) goes into every station and transit.
    """
    features = [
        _feature(
            _geometry_dict(tf, phase.contaminated_area),
            {
                "kind": "contaminated_area",
                "cage_type": phase.cage_type,  # which phase's: a capture may close before the containing cage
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
    moving = _station_features(tf, phase) + _transit_features(tf, phase)
    for f in moving if flown else ():
        f["properties"].update(flown)
    return features + moving


def plan_feature_collection(plan: Plan) -> dict[str, Any]:
    """The plan as an RFC 7946 FeatureCollection (a JSON-ready dict).

    Features, each with the property ``kind`` (CONTRACT.md): ``sighting``
    (Point [lon, lat, -depth_m]; ``time``, ``index``, ``depth_m``),
    ``contaminated_area`` ((Multi)Polygon; ``cage_type``, ``at_time``, ``entity_speed_m_s``),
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
    Stations and transits also say which mission set flies them and when
    (:func:`geocage.export.common.mission_sets`): ``phase`` (1, 2, …),
    ``mission_folder`` (``"."``: the output folder itself, else ``phase<N>-contain`` /
    ``phase<N>-capture``), ``fly_from`` (when the set is started: the
    deployment, or the capture's sighting) and ``on_station_by`` (ISO 8601 UTC).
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
    sets = {id(m.plan.stations): m for m in mission_sets(plan)}
    for phase in plan.phases:
        m = sets.get(id(phase.stations))
        flown = None
        if m is not None:
            flown = {
                "phase": m.number,
                "mission_folder": m.folder or ".",
                "fly_from": _iso_z(m.start_time),
                "on_station_by": _iso_z(m.close_time),
            }
        features.extend(_phase_features(tf, phase, flown))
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
    logger.debug("wrote %s: %d features", out, len(fc["features"]))
    return out
