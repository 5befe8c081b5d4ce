"""Reading a written plan for :mod:`geocage.verify.check` (private): what the plan claims.

:func:`read_json` reads ``summary.json`` and ``plan.geojson``;
:func:`work_crs_of` takes the work CRS summary.json records; :func:`parse_plan`
turns plan.geojson into :class:`PlanClaims` in that CRS: the phases' stations
(with the sensor and ETA each claims), cage traces and contaminated areas, and
the transits. Every malformed value (a feature that is not an object,
coordinates that are not numbers, NaN) is an :class:`~geocage.errors.InputError`
naming the file and the feature, never a traceback. Nothing here is trusted:
the check compares it with its own recomputation.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError
from shapely.geometry import shape
from shapely.geometry.base import BaseGeometry

from geocage.errors import InputError

__all__ = [
    "PhaseClaims",
    "PlanClaims",
    "StationClaim",
    "TransitClaim",
    "parse_plan",
    "read_json",
    "work_crs_of",
]

_FIX = "re-run geocage plan"


@dataclass(frozen=True, slots=True)
class StationClaim:
    index: int
    auv_id: int
    xyz: tuple[float, float, float]
    props: dict
    vehicle_xyz: tuple[float, float, float] | None  # a cone's vehicle (its apex)
    capture_xyz: tuple[float, float, float] | None = None  # a capture's station at the end of its shrink

    @property
    def end_xyz(self) -> tuple[float, float, float]:
        """Where the vehicle holds: the cone's apex, else the station."""
        return self.vehicle_xyz if self.vehicle_xyz is not None else self.xyz


@dataclass(frozen=True, slots=True)
class TransitClaim:
    index: int
    auv_id: int
    path_xyz: np.ndarray
    props: dict


@dataclass(slots=True)
class PhaseClaims:
    cage_type: str
    stations: list[StationClaim] = field(default_factory=list)
    cage_lines: BaseGeometry | None = None
    area: BaseGeometry | None = None


@dataclass(frozen=True, slots=True)
class PlanClaims:
    phases: dict[str, PhaseClaims]
    transits: tuple[TransitClaim, ...]
    sightings: tuple[tuple[int, tuple[float, float, float]], ...]


def read_json(path: Path, fix: str) -> Any:
    if not path.is_file():
        msg = f"{path} does not exist; {fix}"
        raise InputError(msg)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        msg = f"{path} is not valid JSON ({exc}); re-run geocage plan to rewrite it"
        raise InputError(msg) from exc


def work_crs_of(summary: dict, source: Path) -> CRS | None:
    """The projected metric CRS summary.json records under ``work_crs`` (None if absent)."""
    value = summary.get("work_crs")
    if value is None:
        return None
    try:
        crs = CRS.from_user_input(value) if isinstance(value, (str, int)) else None
    except CRSError:
        crs = None
    if crs is None or not crs.is_projected or crs.axis_info[0].unit_name not in ("metre", "meter"):
        msg = f"{source}: work_crs = {value!r} is not a projected metric CRS; {_FIX} (or restore the file)"
        raise InputError(msg)
    return crs


def _coords(value: Any, what: str, n: int | None = None) -> np.ndarray:
    """A position or a list of positions as floats; InputError if not numbers or not finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        msg = f"{what}: coordinates {str(value)[:60]} are not numbers; {_FIX}"
        raise InputError(msg) from exc
    if arr.dtype.kind != "f" or arr.size == 0 or not np.all(np.isfinite(arr)) or arr.shape[-1] < 2:
        msg = f"{what}: coordinates {str(value)[:60]} are not finite [lon, lat, -depth] numbers; {_FIX}"
        raise InputError(msg)
    if n is not None and arr.ndim != n:
        msg = f"{what}: coordinates {str(value)[:60]} have the wrong nesting; {_FIX}"
        raise InputError(msg)
    if isinstance(value, list) and any(
        isinstance(v, (str, bool)) for v in np.ravel(np.asarray(value, dtype=object))
    ):
        msg = f"{what}: coordinates {str(value)[:60]} hold text; {_FIX}"
        raise InputError(msg)
    return arr


def _number(props: dict, key: str, what: str) -> float:
    value = props.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        msg = f"{what}: property {key} = {value!r} is not a number; {_FIX}"
        raise InputError(msg)
    return float(value)


class _Reader:
    def __init__(self, tf: Transformer, source: Path) -> None:
        self.tf = tf
        self.source = source

    def xyz(self, pos: Any, what: str) -> tuple[float, float, float]:
        p = _coords(pos, what, 1)
        x, y = self.tf.transform(p[0], p[1])
        depth = -float(p[2]) if p.size > 2 else 0.0
        return float(x), float(y), depth

    def path(self, coords: Any, what: str) -> np.ndarray:
        p = _coords(coords, what, 2)
        if p.shape[1] < 3:
            p = np.column_stack([p, np.zeros(len(p))])
        x, y = self.tf.transform(p[:, 0], p[:, 1])
        return np.column_stack([x, y, -p[:, 2]])

    def geometry(self, geom: dict, what: str) -> BaseGeometry:
        import shapely

        _coords_nested(geom.get("coordinates"), what)
        try:
            g = shape(geom)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            msg = f"{what} has no valid geometry ({exc}); {_FIX}"
            raise InputError(msg) from exc
        return shapely.transform(g, lambda xy: np.column_stack(self.tf.transform(xy[:, 0], xy[:, 1])))


def _coords_nested(value: Any, what: str) -> None:
    flat: list[Any] = []

    def walk(v: Any) -> None:
        if isinstance(v, list):
            for item in v:
                walk(item)
        else:
            flat.append(v)

    walk(value)
    if not flat or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in flat
    ):
        msg = f"{what}: coordinates must be finite numbers; {_FIX}"
        raise InputError(msg)


def _feature(f: Any, i: int, source: Path) -> tuple[dict, dict]:
    what = f"{source}: features[{i}]"
    if not isinstance(f, dict):
        msg = f"{what} = {str(f)[:40]!r} is not a GeoJSON Feature object; {_FIX}"
        raise InputError(msg)
    props = f.get("properties") if f.get("properties") is not None else {}
    if not isinstance(props, dict):
        msg = f"{what}.properties is a {type(props).__name__}, not an object; {_FIX}"
        raise InputError(msg)
    geom = f.get("geometry")
    if not isinstance(geom, dict) or not isinstance(geom.get("type"), str):
        msg = f"{what}.geometry is not a GeoJSON geometry object; {_FIX}"
        raise InputError(msg)
    return props, geom


def parse_plan(doc: Any, work_crs: CRS, source: Path) -> PlanClaims:
    """Every station, cage trace, contaminated area, transit and sighting of plan.geojson."""
    if not isinstance(doc, dict) or not isinstance(doc.get("features"), list):
        msg = f"{source} is not a GeoJSON FeatureCollection; {_FIX}"
        raise InputError(msg)
    rd = _Reader(Transformer.from_crs("EPSG:4326", work_crs, always_xy=True), source)
    phases: dict[str, PhaseClaims] = {}
    transits: list[TransitClaim] = []
    sightings: list[tuple[int, tuple[float, float, float]]] = []
    areas: list[tuple[str, BaseGeometry, str | None]] = []
    for i, f in enumerate(doc["features"]):
        props, geom = _feature(f, i, source)
        kind = props.get("kind")
        what = f"{source}: features[{i}] ({kind} of auv {props.get('auv_id')})"
        cage = props.get("cage_type")
        if cage is not None and cage not in ("containing", "capturing"):
            msg = f"{what}: cage_type = {cage!r}; use containing or capturing ({_FIX})"
            raise InputError(msg)
        if kind == "station":
            auv = props.get("auv_id")
            if isinstance(auv, bool) or not isinstance(auv, int) or auv < 1:
                msg = f"{what}: auv_id = {auv!r} is not a vehicle number; {_FIX}"
                raise InputError(msg)
            xyz = rd.xyz(geom.get("coordinates"), what)
            depth = _number(props, "depth_m", what) if "depth_m" in props else xyz[2]
            vehicle = (
                rd.xyz(props["vehicle"], f"{what} vehicle") if props.get("vehicle") is not None else None
            )
            phase = phases.setdefault(str(cage or "containing"), PhaseClaims(str(cage or "containing")))
            end = props.get("capture_position")
            end = rd.xyz(end, f"{what} capture_position") if end is not None else None
            phase.stations.append(StationClaim(i, auv, (xyz[0], xyz[1], depth), props, vehicle, end))
        elif kind == "transit":
            auv = props.get("auv_id")
            if isinstance(auv, bool) or not isinstance(auv, int):
                msg = f"{what}: auv_id = {auv!r} is not a vehicle number; {_FIX}"
                raise InputError(msg)
            transits.append(TransitClaim(i, auv, rd.path(geom.get("coordinates"), what), props))
        elif kind == "cage":
            phase = phases.setdefault(str(cage or "containing"), PhaseClaims(str(cage or "containing")))
            g = rd.geometry(geom, what)
            phase.cage_lines = g if phase.cage_lines is None else phase.cage_lines.union(g)
        elif kind == "contaminated_area":
            at = props.get("at_time")
            areas.append(
                (str(cage) if cage else "", rd.geometry(geom, what), at if isinstance(at, str) else None)
            )
        elif kind == "sighting":
            index = props.get("index", 0)
            if isinstance(index, bool) or not isinstance(index, int):
                msg = f"{what}: index = {index!r} is not an integer; {_FIX}"
                raise InputError(msg)
            sightings.append((index, rd.xyz(geom.get("coordinates"), what)))
    _assign_areas(phases, areas)
    return PlanClaims(phases, tuple(transits), tuple(sightings))


def _assign_areas(phases: dict[str, PhaseClaims], areas: list[tuple[str, BaseGeometry, str | None]]) -> None:
    """Give each phase its contaminated area: by cage_type, else the earliest to the containing cage."""
    import shapely

    untyped = sorted((a for a in areas if not a[0]), key=lambda a: a[2] or "")
    for cage, geom, _ in areas:
        if cage and cage in phases:
            phases[cage].area = geom if phases[cage].area is None else phases[cage].area.union(geom)
    order = [p for p in ("containing", "capturing") if p in phases and phases[p].area is None]
    if len(order) == 1 and untyped:
        phases[order[0]].area = shapely.union_all([g for _, g, _ in untyped])
    elif order and untyped:
        for name, (_, geom, _) in zip(order, [untyped[0], untyped[-1]], strict=False):
            phases[name].area = geom
