"""Write a plan in the formats users take away: GeoJSON, KML, QGroundControl, GPX.

Every writer takes a :class:`geocage.model.Plan` (work CRS, metres, depth
positive down) and writes EPSG:4326 longitude/latitude. A depth always goes out
as a negative third coordinate (or altitude, or GPX ``ele``) and, where the
format has properties, also as ``depth_m`` (positive down). Each writer writes
a temporary file beside the target and renames it into place, so a reader
never sees half a file. :func:`write_plan_files` writes the whole set of
``plan`` outputs into a folder, all or nothing, including ``report.html`` from
:mod:`geocage.report` (imported inside the function: the report draws on this
module, not the other way round).

QGroundControl and a fleet
--------------------------
A QGroundControl ``.plan`` holds exactly one mission, and QGroundControl keeps
one plan per vehicle: with several vehicles connected the user picks a vehicle
in the Plan view, opens that vehicle's file and uploads it. A single
``mission.plan`` can therefore not describe a fleet, and a file holding one
vehicle's mission under a fleet-wide name would be uploaded to the wrong
vehicle sooner or later. geocage writes one complete plan per vehicle,
``mission-auv<K>.plan`` (K = ``auv_id``), and no ``mission.plan``
(CONTRACT.md: "one file per vehicle"). Each mission is the vehicle's transit
route simplified in 3-D (Ramer-Douglas-Peucker, ``tolerance_m``), as
MAV_CMD_NAV_WAYPOINT items in MAV_FRAME_GLOBAL_RELATIVE_ALT with the altitude
``-depth_m`` relative to a home at the sea surface (the vehicle's start), and
ends at its station with a hold. A vehicle with a cone sensor then turns to
face its station (MAV_CMD_CONDITION_YAW, absolute heading from true north,
which ArduSub runs as it heads for the hold), so its cone looks at the wall.
``routes.gpx`` carries the same routes.

References: RFC 7946 (GeoJSON); OGC KML 2.2; the QGroundControl developer
guide, "Plan File Format"; MAVLink MAV_CMD_NAV_WAYPOINT; GPX 1.1 (Topografix).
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
from fastkml.containers import Document, Folder
from fastkml.data import Data, ExtendedData
from fastkml.enums import AltitudeMode
from fastkml.features import Placemark
from fastkml.geometry import create_kml_geometry
from fastkml.kml import KML
from fastkml.styles import IconStyle, LineStyle, PolyStyle, Style, StyleUrl
from lxml import etree
from pyproj import Transformer
from shapely.geometry import mapping, shape
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from geocage.errors import InputError
from geocage.model import Plan, Station, Transit
from geocage.terrain import Terrain

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Figures = Mapping[str, "Figure | bytes"] | None

__all__ = [
    "DEGREE_DECIMALS",
    "PLAN_FILE_NAMES",
    "check_outputs_free",
    "gpx_tree",
    "hold_headings",
    "lonlat_geometry",
    "plan_feature_collection",
    "qgc_plan",
    "qgc_plan_name",
    "route_xyz_m",
    "vehicle_route",
    "write_atomic",
    "write_geojson",
    "write_gpx",
    "write_kml",
    "write_plan_files",
    "write_qgc_plan",
    "write_qgc_plans",
]

logger = logging.getLogger(__name__)

DEGREE_DECIMALS = 6  # 1e-6 degree is about 0.1 m
DEPTH_DECIMALS = 2
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_CONDITION_YAW = 115
MAV_FRAME_GLOBAL = 0  # frame of the yaw item (ArduPilot reads no position from it)
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SUBMARINE = 12
QGC_ALTITUDE_MODE_RELATIVE = 1  # QGroundControlQmlGlobal::AltitudeModeRelative
GPX_NS = "http://www.topografix.com/GPX/1/1"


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


def vehicle_route(plan: Plan, auv_id: int, *, tolerance_m: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """One vehicle's waypoints through every phase, and which of them are holds.

    Each phase in which the vehicle has a station adds its leg
    (:func:`route_xyz_m`); a later leg starts where the previous one held,
    so its first vertex is not repeated.

    Returns
    -------
    route : ndarray, shape (n, 3)
        (x_m, y_m, depth_m) in the work CRS.
    holds : ndarray of bool, shape (n,)
        True at the station ending each leg.
    """
    legs = [
        route_xyz_m(phase, auv_id, tolerance_m=tolerance_m)
        for phase in plan.phases
        if any(s.auv_id == auv_id for s in phase.stations)
    ]
    if not legs:
        msg = f"vehicle {auv_id} has no station in the plan; use one of {_fleet_ids(plan)}"
        raise InputError(msg)
    points, holds = [legs[0]], [np.arange(len(legs[0])) == len(legs[0]) - 1]
    for leg in legs[1:]:
        rest = leg[1:] if len(leg) > 1 else leg
        points.append(rest)
        holds.append(np.arange(len(rest)) == len(rest) - 1)
    return np.vstack(points), np.concatenate(holds)


def _rdp_keep(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Boolean mask of the vertices Ramer-Douglas-Peucker keeps, in 3-D."""
    keep = np.zeros(len(points), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = points[i], points[j]
        ab = b - a
        rel = points[i + 1 : j] - a
        denom = float(ab @ ab)
        t = np.clip(rel @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(rel))
        dist = np.linalg.norm(rel - np.outer(t, ab), axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance_m:
            keep[i + 1 + k] = True
            stack.extend([(i, i + 1 + k), (i + 1 + k, j)])
    return keep


def route_xyz_m(plan: Plan, auv_id: int, *, tolerance_m: float = 5.0) -> np.ndarray:
    """The waypoints of one vehicle: its transit simplified in 3-D, ending at its station.

    Parameters
    ----------
    plan : Plan
    auv_id : int
        A vehicle with a station in ``plan``.
    tolerance_m : float
        Largest distance (metres, 3-D) between the transit and the simplified
        route. The start and the station are always kept.

    Returns
    -------
    ndarray, shape (n, 3)
        (x_m, y_m, depth_m) in the work CRS; row 0 is the start (or the
        station alone if the vehicle has no transit), the last row is where
        the vehicle holds.

    Raises
    ------
    InputError
        If ``auv_id`` has no station or ``tolerance_m`` is negative.
    """
    station = next((s for s in plan.stations if s.auv_id == auv_id), None)
    if station is None:
        msg = f"vehicle {auv_id} has no station in the plan; use one of {_auv_ids(plan)}"
        raise InputError(msg)
    if not tolerance_m >= 0:
        msg = f"route tolerance_m {tolerance_m}; must be >= 0"
        raise InputError(msg)
    hold = np.array(_vehicle_xyz(station), dtype=float)
    transit = _transit_of(plan, auv_id)
    if transit is None or len(transit.path_xyz_m) == 0:
        return hold[None, :]
    path = np.asarray(transit.path_xyz_m, dtype=float)
    if np.linalg.norm(path[-1] - hold) <= max(tolerance_m, 1.0):
        path = np.vstack([path[:-1], hold])
    else:
        path = np.vstack([path, hold])
    if len(path) > 2:
        path = path[_rdp_keep(path, tolerance_m)]
    return path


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


# ---------------------------------------------------------------- KML

_KML_LAYERS = (  # kind, folder name, line colour aabbggrr, fill colour, width
    ("sighting", "Sightings", "ff00d7ff", "ff00d7ff", 1.0),
    ("contaminated_area", "Contaminated area", "ff3c14dc", "553c14dc", 2.0),
    ("cage", "Cage", "ff0000ff", "00000000", 4.0),
    ("station", "Stations", "ffff9e1f", "ffff9e1f", 1.0),
    ("transit", "Transits", "ff32cd32", "00000000", 2.0),
)


def _kml_name(props: dict[str, Any]) -> str:
    kind = props["kind"]
    if kind == "sighting":
        return f"Sighting {props['index']} at {props['time']}"
    if kind in ("station", "transit"):
        return f"AUV {props['auv_id']} {kind}"
    if kind == "cage":
        return f"{props['cage_type'].capitalize()} cage"
    return "Contaminated area"


def _kml_placemark(feature: dict[str, Any]) -> Placemark:
    props = feature["properties"]
    kind = props["kind"]
    elements = [Data(name=k, value=str(v)) for k, v in props.items() if v is not None]
    kml_geometry = None
    if feature["geometry"] is not None:
        geom = shape(feature["geometry"])
        if kind in ("station", "sighting"):
            kml_geometry = create_kml_geometry(geom, altitude_mode=AltitudeMode.absolute)
        else:
            kml_geometry = create_kml_geometry(
                geom, tessellate=True, altitude_mode=AltitudeMode.clamp_to_ground
            )
    return Placemark(
        name=_kml_name(props),
        description=", ".join(f"{k} = {v}" for k, v in props.items() if k != "kind"),
        style_url=StyleUrl(url=f"#{kind}"),
        extended_data=ExtendedData(elements=elements),
        kml_geometry=kml_geometry,
    )


def _kml_style(kind: str, line: str, fill: str, width: float) -> Style:
    icon = IconStyle(
        color=fill, scale=0.8, icon_href="http://maps.google.com/mapfiles/kml/shapes/shaded_dot.png"
    )
    return Style(
        id=kind,
        styles=[
            icon,
            LineStyle(color=line, width=width),
            PolyStyle(color=fill, fill=fill != "00000000", outline=True),
        ],
    )


def write_kml(plan: Plan, path: Path | str) -> Path:
    """Write ``plan.kml``: the GeoJSON layers as KML 2.2 folders for Google Earth.

    One Folder per kind (Sightings, Contaminated area, Cage, Stations,
    Transits) with a shared Style per kind and the feature properties as
    ExtendedData. Stations and sightings are Points with ``altitudeMode``
    absolute and altitude ``-depth_m``; lines and polygons are clamped to the
    ground and tessellated (transits keep their depths as altitudes).

    Returns
    -------
    Path
        The written file.
    """
    fc = plan_feature_collection(plan)
    folders = []
    for kind, title, *_ in _KML_LAYERS:
        members = [f for f in fc["features"] if f["properties"]["kind"] == kind]
        folders.append(Folder(name=title, features=[_kml_placemark(f) for f in members]))
    doc = Document(
        name=f"geocage {plan.cage_type} plan",
        description=f"geocage plan in {plan.crs.to_string()} exported to EPSG:4326",
        styles=[_kml_style(kind, line, fill, width) for kind, _, line, fill, width in _KML_LAYERS],
        features=folders,
    )
    text = KML(features=[doc]).to_string(prettyprint=True, precision=7)
    out = write_atomic(path, '<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n")
    logger.info("wrote %s: %d placemarks", out, len(fc["features"]))
    return out


# ---------------------------------------------------------------- QGroundControl


def qgc_plan_name(auv_id: int) -> str:
    """File name of one vehicle's QGroundControl plan: ``mission-auv<K>.plan``."""
    return f"mission-auv{auv_id}.plan"


def _qgc_item(
    seq: int, lat: float, lon: float, depth_m: float, hold_s: float, acceptance_radius_m: float
) -> dict[str, Any]:
    altitude = -depth_m or 0.0
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": altitude,
        "AltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
        "autoContinue": True,
        "command": MAV_CMD_NAV_WAYPOINT,
        "doJumpId": seq,
        "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
        # hold s, acceptance radius m, pass radius m, yaw (null = NaN: keep heading)
        "params": [hold_s, acceptance_radius_m, 0, None, lat, lon, altitude],
        "type": "SimpleItem",
    }


def _qgc_yaw_item(seq: int, heading_deg: float) -> dict[str, Any]:
    return {
        "autoContinue": True,
        "command": MAV_CMD_CONDITION_YAW,
        "doJumpId": seq,
        "frame": MAV_FRAME_GLOBAL,
        # heading deg from true north, rate (0: default), direction (0: shortest), absolute
        "params": [round(heading_deg % 360.0, 2), 0, 0, 0, 0, 0, 0],
        "type": "SimpleItem",
    }


def hold_headings(plan: Plan, auv_id: int) -> list[float | None]:
    """Heading (degrees from true north) a vehicle must face at each of its holds, None for a sphere.

    A cone sensor looks along its axis, from the vehicle to its station: the
    vehicle faces that way while it holds. One entry per phase in which the
    vehicle has a station, as the holds of :func:`vehicle_route`.
    """
    cone = plan.summary.get("sensor_shape") == "cone"
    tf, out = _transformer(plan), []
    for phase in plan.phases:
        station = next((s for s in phase.stations if s.auv_id == auv_id), None)
        if station is not None:
            out.append(_heading_deg(tf, station) if cone and phase.cage_type == "containing" else None)
    return out


def _heading_deg(tf: Transformer, station: Station) -> float | None:
    """True-north heading from a station's vehicle to the station (None if it sits on it)."""
    from pyproj import Geod

    vx, vy, _ = _vehicle_xyz(station)
    if math.hypot(station.x_m - vx, station.y_m - vy) == 0:
        return None
    lon, lat = tf.transform(np.array([vx, station.x_m]), np.array([vy, station.y_m]))  # unrounded
    azimuth, _, _ = Geod(ellps="WGS84").inv(float(lon[0]), float(lat[0]), float(lon[1]), float(lat[1]))
    return float(azimuth) % 360.0


def _qgc_speed_m_s(transit: Transit | None) -> float:
    if transit is None or not transit.eta_s > 0 or not transit.length_m > 0:
        return 1.0
    return round(float(transit.length_m / transit.eta_s), 2)


def qgc_plan(
    plan: Plan,
    auv_id: int,
    *,
    home: tuple[float, float] | None = None,
    hold_s: float = 3600.0,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> dict[str, Any]:
    """One vehicle's QGroundControl plan (ArduSub) as a JSON-ready dict.

    Parameters
    ----------
    plan : Plan
    auv_id : int
        The vehicle.
    home : (lon, lat), optional
        Planned home position at the sea surface; default the vehicle's start
        (the first vertex of its transit), which is then not repeated as a
        waypoint. With an explicit ``home`` the start is the first waypoint.
    hold_s : float
        Hold time at the station, seconds (MAV_CMD_NAV_WAYPOINT param1;
        ArduPilot stores it in 16 bits, so 0 to 65535).
    acceptance_radius_m : float
        Waypoint acceptance radius (param2).
    tolerance_m : float
        Route simplification tolerance, see :func:`route_xyz_m`.

    Returns
    -------
    dict
        fileType "Plan", version 1; mission version 2, firmwareType 3
        (ArduPilot), vehicleType 12 (submarine), globalPlanAltitudeMode 1
        (relative), plannedHomePosition [lat, lon, 0]; one SimpleItem per
        waypoint; empty geoFence and rallyPoints (version 2).

    Raises
    ------
    InputError
        If the vehicle has neither a transit nor ``home``, or an option is
        out of range.
    """
    if not 0 <= hold_s <= 65535:
        msg = f"QGC hold_s {hold_s}; ArduSub holds 0 to 65535 s"
        raise InputError(msg)
    if not acceptance_radius_m > 0:
        msg = f"QGC acceptance_radius_m {acceptance_radius_m}; must be > 0"
        raise InputError(msg)
    route, holds = vehicle_route(plan, auv_id, tolerance_m=tolerance_m)
    transit = next((t for p in plan.phases if (t := _transit_of(p, auv_id)) is not None), None)
    tf = _transformer(plan)
    lon, lat = _lonlat(tf, route[:, 0], route[:, 1])
    if home is None:
        if transit is None:
            msg = f"vehicle {auv_id} has no transit to take a home from; pass home=(lon, lat)"
            raise InputError(msg)
        home = (float(lon[0]), float(lat[0]))
        if len(route) > 1:  # the start is home, not a waypoint
            route, holds, lon, lat = route[1:], holds[1:], lon[1:], lat[1:]
    headings = iter(hold_headings(plan, auv_id)[-int(holds.sum()) :])
    items = []
    for i, (x, y, d) in enumerate(zip(lon, lat, route[:, 2], strict=True)):
        depth = _depth(d, f"route of vehicle {auv_id}")
        items.append(
            _qgc_item(
                len(items) + 1, float(y), float(x), depth, hold_s if holds[i] else 0, acceptance_radius_m
            )
        )
        heading = next(headings) if holds[i] else None
        if heading is not None:
            items.append(_qgc_yaw_item(len(items) + 1, heading))
    speed = _qgc_speed_m_s(transit)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": speed,
            "items": items,
            "plannedHomePosition": [round(home[1], DEGREE_DECIMALS), round(home[0], DEGREE_DECIMALS), 0],
            "vehicleType": MAV_TYPE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(
    plan: Plan,
    path: Path | str,
    *,
    auv_id: int,
    home: tuple[float, float] | None = None,
    hold_s: float = 3600.0,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> Path:
    """Write one vehicle's QGroundControl ``.plan`` (options as in :func:`qgc_plan`).

    Returns
    -------
    Path
        The written file.
    """
    doc = qgc_plan(
        plan,
        auv_id,
        home=home,
        hold_s=hold_s,
        acceptance_radius_m=acceptance_radius_m,
        tolerance_m=tolerance_m,
    )
    out = write_atomic(path, json.dumps(doc, indent=4, allow_nan=False) + "\n")
    logger.info("wrote %s: %d waypoints for vehicle %d", out, len(doc["mission"]["items"]), auv_id)
    return out


def write_qgc_plans(
    plan: Plan,
    out_dir: Path | str,
    *,
    home: tuple[float, float] | None = None,
    hold_s: float = 3600.0,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> list[Path]:
    """Write ``mission-auv<K>.plan`` for every vehicle with a station into ``out_dir``.

    Options as in :func:`qgc_plan`; ``home`` applies to every vehicle.

    Returns
    -------
    list of Path
        The written files, by ``auv_id``.
    """
    out_dir = Path(out_dir)
    return [
        write_qgc_plan(
            plan,
            out_dir / qgc_plan_name(k),
            auv_id=k,
            home=home,
            hold_s=hold_s,
            acceptance_radius_m=acceptance_radius_m,
            tolerance_m=tolerance_m,
        )
        for k in _fleet_ids(plan)
    ]


# ---------------------------------------------------------------- GPX


def gpx_tree(plan: Plan, *, created: datetime | None = None, tolerance_m: float = 5.0) -> etree._ElementTree:
    """The plan's routes as a GPX 1.1 document (an lxml ElementTree).

    One ``<rte>`` per vehicle (``auv<K>``) whose ``<rtept>`` are the
    waypoints of :func:`route_xyz_m`, each with ``<ele>`` = -depth_m, a
    ``<name>`` and ``<desc>depth … m</desc>``. ``<metadata>`` holds the
    creation time (``created``, default now) and the bounds of all points.
    """
    tf = _transformer(plan)
    gpx = etree.Element(f"{{{GPX_NS}}}gpx", nsmap={None: GPX_NS}, version="1.1", creator="geocage")
    meta = etree.SubElement(gpx, f"{{{GPX_NS}}}metadata")
    etree.SubElement(meta, f"{{{GPX_NS}}}name").text = f"geocage {plan.cage_type} plan"
    etree.SubElement(
        meta, f"{{{GPX_NS}}}desc"
    ).text = "Vehicle routes from start to station; ele is minus the depth in metres"
    stamp = (created or datetime.now(UTC)).replace(microsecond=0)
    etree.SubElement(meta, f"{{{GPX_NS}}}time").text = _iso_z(stamp)
    bounds = etree.SubElement(meta, f"{{{GPX_NS}}}bounds")
    all_lon, all_lat = [], []
    for k in _fleet_ids(plan):
        route, holds = vehicle_route(plan, k, tolerance_m=tolerance_m)
        lon, lat = _lonlat(tf, route[:, 0], route[:, 1])
        rte = etree.SubElement(gpx, f"{{{GPX_NS}}}rte")
        etree.SubElement(rte, f"{{{GPX_NS}}}name").text = f"auv{k}"
        etree.SubElement(rte, f"{{{GPX_NS}}}number").text = str(k)
        for i, (x, y, d) in enumerate(zip(lon, lat, route[:, 2], strict=True)):
            depth = _depth(d, f"route of vehicle {k}")
            pt = etree.SubElement(rte, f"{{{GPX_NS}}}rtept", lat=f"{y:.6f}", lon=f"{x:.6f}")
            etree.SubElement(pt, f"{{{GPX_NS}}}ele").text = f"{-depth or 0.0:.2f}"
            etree.SubElement(pt, f"{{{GPX_NS}}}name").text = f"auv{k}-{'station' if holds[i] else i}"
            etree.SubElement(pt, f"{{{GPX_NS}}}desc").text = f"depth {depth:.2f} m"
        all_lon.extend(lon)
        all_lat.extend(lat)
    if all_lon:
        for key, value in (
            ("minlat", min(all_lat)),
            ("minlon", min(all_lon)),
            ("maxlat", max(all_lat)),
            ("maxlon", max(all_lon)),
        ):
            bounds.set(key, f"{value:.6f}")
    else:
        meta.remove(bounds)
    return etree.ElementTree(gpx)


def write_gpx(
    plan: Plan, path: Path | str, *, created: datetime | None = None, tolerance_m: float = 5.0
) -> Path:
    """Write ``routes.gpx`` (GPX 1.1, one route per vehicle; see :func:`gpx_tree`).

    Returns
    -------
    Path
        The written file.
    """
    tree = gpx_tree(plan, created=created, tolerance_m=tolerance_m)
    raw = etree.tostring(tree, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    out = write_atomic(path, raw)
    logger.info("wrote %s: %d routes", out, len(tree.getroot()) - 1)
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
    from geocage.report import write_report  # report draws on export; import it late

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
    vehicle, ``routes.gpx``, ``report.html`` (:func:`geocage.report.write_report`,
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
