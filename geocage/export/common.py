"""Helpers every export format shares: lon/lat transform and rounding, depths, ids, atomic writes.

The format modules (:mod:`geocage.export.geojson`, :mod:`~geocage.export.kml`,
:mod:`~geocage.export.qgc`, :mod:`~geocage.export.gpx`) import them from here;
this module imports none of them, so the imports go one way.
"""

from __future__ import annotations

import dataclasses
import math
import os
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from geocage.errors import InputError
from geocage.model import Plan, Station, Transit

__all__ = [
    "DEGREE_DECIMALS",
    "DEPTH_DECIMALS",
    "MissionSet",
    "briefing_plan",
    "json_ready",
    "lonlat_geometry",
    "mission_sets",
    "write_atomic",
]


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
    try:  # opened inside the try: a stop signal just after the open still removes the file
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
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


# ---------------------------------------------------------------- mission sets


@dataclass(frozen=True, slots=True, eq=False)
class MissionSet:
    """The missions of one phase of a plan: which folder, which vehicles, and when they are flown.

    Algorithm 1 builds a plan phase by phase: the containing cage is flown
    from the deployment, and the capturing cage at the later sighting it is
    built around, from where the vehicles then are. Each phase is therefore a
    mission set of its own, started at its own time.

    Attributes
    ----------
    number : int
        1 for the first phase.
    folder : str
        Where its missions go inside the output folder: ``""`` for a
        single-phase plan (``mission-auv<K>.plan`` at the top), else
        ``phase<N>-contain`` or ``phase<N>-capture``.
    cage_type : str
    plan : Plan
        That phase alone (no earlier phases; the whole plan's summary).
    start_time : datetime
        When the set is started (all its vehicles together): the phase closes
        at ``contaminated_at_time``, when its last vehicle arrives, so it
        starts that long before, the bottleneck ETA: the deployment (or the
        first sighting, if the fleet deploys before it) for a containing
        cage, the capture's sighting (or the deployment, if it comes later:
        no vehicle leaves before it) for a capturing one.
    close_time : datetime
        When its last vehicle is on station.
    auv_ids : tuple of int
    """

    number: int
    folder: str
    cage_type: str
    plan: Plan
    start_time: datetime
    close_time: datetime
    auv_ids: tuple[int, ...]

    @property
    def label(self) -> str:
        """``phase<N>-contain`` / ``phase<N>-capture`` (also for a single phase)."""
        return f"phase{self.number}-{'contain' if self.cage_type == 'containing' else 'capture'}"


def mission_sets(plan: Plan) -> list[MissionSet]:
    """One :class:`MissionSet` per phase of ``plan`` that has stations, in order."""
    multi = len([p for p in plan.phases if p.stations]) > 1
    out: list[MissionSet] = []
    for phase in plan.phases:
        if not phase.stations:
            continue
        alone = dataclasses.replace(phase, earlier=(), summary=plan.summary)
        etas = [s.eta_s for s in phase.stations if s.eta_s is not None and math.isfinite(s.eta_s)]
        close = phase.contaminated_at_time
        number = len(out) + 1
        kind = "contain" if phase.cage_type == "containing" else "capture"
        out.append(
            MissionSet(
                number=number,
                folder=f"phase{number}-{kind}" if multi else "",
                cage_type=phase.cage_type,
                plan=alone,
                start_time=close - timedelta(seconds=max(etas, default=0.0)),
                close_time=close,
                auv_ids=tuple(_auv_ids(phase)),
            )
        )
    return out


def briefing_plan(plan: Plan) -> Plan:
    """``plan`` without stations or transits: what a plan that cannot close may show.

    Its sightings, contaminated areas and cages stay (for the briefing); no
    phase keeps a station or a route a vehicle could be sent along.
    """
    earlier = tuple(dataclasses.replace(p, stations=(), transits=()) for p in plan.earlier)
    return dataclasses.replace(plan, stations=(), transits=(), earlier=earlier)


# ---------------------------------------------------------------- GeoJSON


def json_ready(v: Any) -> Any:
    """A JSON-ready copy: numpy to Python, non-finite floats to None (JSON has no NaN), other objects as text.

    summary.json, timeline.json and the simulator's events are all written through it.
    """
    if isinstance(v, dict):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    if isinstance(v, np.ndarray):
        return json_ready(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    return str(v)
