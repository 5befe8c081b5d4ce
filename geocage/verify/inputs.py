"""The inputs a plan was made from, as verify reads them (private to :mod:`geocage.verify.check`).

verify recomputes rather than trusts: the sensor, the sightings, the speeds,
the starts and the deployment time come from the config file that
``summary.json`` names (read here with :mod:`tomllib`, with the ``--set``
overrides the plan recorded, if it recorded them), and every input file must
still have the checksum ``summary.json`` records. This is verify's own
reading of the file format of CONTRACT.md; it shares no code with
:mod:`geocage.config`.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from geocage.errors import InputError

__all__ = ["Inputs", "coastline_sha256", "read_inputs", "sha256_of"]

SHAPEFILE_PARTS = (".shp", ".shx", ".dbf", ".prj", ".cpg")
"""The files of a shapefile the coastline digest covers, in this order."""


@dataclass(frozen=True, slots=True)
class Sighting:
    lon: float
    lat: float
    depth_m: float
    time: datetime


@dataclass(frozen=True, slots=True)
class Inputs:
    """What verify takes from the config file (and its overrides)."""

    config: Path
    bathymetry: Path
    coastline: Path | None
    values: str
    nodata: str
    work_crs: str | None
    sightings: tuple[Sighting, ...]
    entity_speed_m_s: float
    fleet_speed_m_s: float
    starts: tuple[tuple[float, float, float], ...]  # lon, lat, depth_m
    deploy_time: datetime
    sensor_shape: str
    range_m: float
    cone_height_m: float | None
    keeping_m: float
    overrides: tuple[str, ...]
    hold_s: float | None = None  # [missions] hold_s: None holds until released
    min_water_m: float = 1.0  # [missions] min_water_m: water kept above and below a holding vehicle


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shapefile_parts(path: Path) -> list[Path]:
    """The files of a shapefile that exist beside ``path`` (same stem), in :data:`SHAPEFILE_PARTS` order.

    Each suffix is tried in lower case, then in upper case; the first that exists counts.
    """
    out = []
    for suffix in SHAPEFILE_PARTS:
        for candidate in (path.with_suffix(suffix), path.with_suffix(suffix.upper())):
            if candidate.is_file():
                out.append(candidate)
                break
    return out


def coastline_sha256(path: Path) -> str:
    """Hex SHA-256 of a coastline: a shapefile with its sidecars, any other file by its bytes.

    For a ``.shp`` (any case) the digest runs over each existing part of
    :func:`shapefile_parts` as ``suffix.encode()`` (the lower-case suffix) +
    ``len(data)`` as 8 little-endian bytes + ``data``, so a changed ``.prj``
    (which moves every polygon) or ``.dbf`` changes it. This is verify's own
    code for the digest ``summary.json`` records (CONTRACT.md: checksums checked).
    """
    if path.suffix.lower() != ".shp":
        return sha256_of(path)
    digest = hashlib.sha256()
    for part in shapefile_parts(path):
        data = part.read_bytes()
        digest.update(part.suffix.lower().encode() + len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


def _entry(summary: dict, key: str, source: Path, *, optional: bool = False) -> Path | None:
    inputs = summary.get("inputs")
    if not isinstance(inputs, dict):
        msg = f"{source}: inputs is missing or not an object; re-run geocage plan to write a complete summary"
        raise InputError(msg)
    entry = inputs.get(key)
    if entry is None and optional:
        return None
    if (
        not isinstance(entry, dict)
        or not isinstance(entry.get("path"), str)
        or not isinstance(entry.get("sha256"), str)
    ):
        msg = f"{source}: inputs.{key} = {entry!r} must be {{path: text, sha256: text}}; re-run geocage plan"
        raise InputError(msg)
    path = Path(entry["path"])
    if not path.is_file():
        msg = (
            f"{key} file {path} named in {source} (inputs.{key}.path) does not exist; "
            "restore it or re-run geocage plan"
        )
        raise InputError(msg)
    digest = coastline_sha256(path) if key == "coastline" else sha256_of(path)
    if digest != entry["sha256"]:
        parts = shapefile_parts(path) if key == "coastline" and path.suffix.lower() == ".shp" else []
        covers = f" (with {', '.join(p.name for p in parts[1:])})" if len(parts) > 1 else ""
        msg = (
            f"{key} file {path}{covers} has changed since the plan was written (sha256 {digest[:12]}… but "
            f"{source} inputs.{key}.sha256 records {entry['sha256'][:12]}…); "
            "restore the file or re-run geocage plan"
        )
        raise InputError(msg)
    return path


def recorded_overrides(summary: dict, source: Path) -> tuple[str, ...]:
    """The ``--set`` overrides summary.json records (``overrides`` or ``inputs.config.overrides``)."""
    cfg = (summary.get("inputs") or {}).get("config") if isinstance(summary.get("inputs"), dict) else None
    value = summary.get("overrides", (cfg or {}).get("overrides") if isinstance(cfg, dict) else None)
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        msg = f"{source}: overrides = {value!r} must be a list of 'key=value' strings; re-run geocage plan"
        raise InputError(msg)
    return tuple(value)


def _apply(raw: dict, overrides: tuple[str, ...], source: Path) -> dict:
    out = copy.deepcopy(raw)
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            msg = f"{source}: recorded override {item!r} is not key=value; re-run geocage plan"
            raise InputError(msg)
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        table = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                msg = f"{source}: recorded override {item!r}: {part} is not a table"
                raise InputError(msg)
        table[parts[-1]] = value
    return out


class _R:
    def __init__(self, source: Path) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> InputError:
        return InputError(f"{self.source}: {key} {problem}; fix the config or re-run geocage plan")

    def table(self, raw: dict, key: str) -> dict:
        value = raw.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(f"[{key}]", "is not a table")
        return value

    def number(
        self, t: dict, key: str, path: str, default: float | None = None, positive: bool = True
    ) -> float:
        value = t.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"{path}.{key}", f"= {value!r} is not a finite number")
        if positive and not value > 0:
            raise self.fail(f"{path}.{key}", f"= {value!r} must be > 0")
        return float(value)

    def time(self, value: Any, path: str) -> datetime:
        if isinstance(value, str):
            try:
                value = datetime.fromisoformat(value.replace("Z", "+00:00"))
            except ValueError as exc:
                raise self.fail(path, f"= {value!r} is not an ISO-8601 time") from exc
        if not isinstance(value, datetime) or value.tzinfo is None:
            raise self.fail(path, f"= {value!r} is not a time with a zone")
        return value

    def point(self, p: Any, path: str) -> tuple[float, float, float]:
        if not isinstance(p, dict):
            raise self.fail(path, f"= {p!r} is not a table")
        return (
            self.number(p, "lon", path, positive=False),
            self.number(p, "lat", path, positive=False),
            self.number(p, "depth_m", path, default=0.0, positive=False),
        )

    def path(self, t: dict, key: str) -> Path | None:
        value = t.get(key)
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.fail(f"terrain.{key}", f"= {value!r} is not a path")
        p = Path(value).expanduser()
        return (p if p.is_absolute() else self.source.parent / p).resolve()


def read_inputs(summary: dict, source: Path) -> Inputs:
    """The config named in summary.json, checked against the checksums there, and the terrain files."""
    config = _entry(summary, "config", source)
    bathymetry = _entry(summary, "bathymetry", source)
    coastline = _entry(summary, "coastline", source, optional=True)
    overrides = recorded_overrides(summary, source)
    try:
        raw = tomllib.loads(config.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        msg = f"{config}: not valid TOML ({exc}); restore it or re-run geocage plan"
        raise InputError(msg) from exc
    raw = _apply(raw, overrides, config)
    r = _R(config)
    terrain, entity, fleet, sensor = (r.table(raw, k) for k in ("terrain", "entity", "fleet", "sensor"))
    missions = r.table(raw, "missions")
    hold_s = (
        None if missions.get("hold_s") is None else r.number(missions, "hold_s", "missions", positive=False)
    )
    min_water_m = r.number(missions, "min_water_m", "missions", default=1.0, positive=False)
    if min_water_m < 0 or (hold_s is not None and not 0 <= hold_s <= 65535):
        raise r.fail("[missions]", f"hold_s = {hold_s!r}, min_water_m = {min_water_m!r} are out of range")
    for key, named in (("bathymetry", bathymetry), ("coastline", coastline)):
        given = r.path(terrain, key)
        if given != (None if named is None else named.resolve()):
            msg = (
                f"{source}: inputs.{key} is {named} but {config} names terrain.{key} = {given}; "
                "re-run geocage plan"
            )
            raise InputError(msg)
    items = entity.get("sightings")
    if not isinstance(items, list) or not items:
        raise r.fail("entity.sightings", "is missing or empty")
    sightings = []
    for i, s in enumerate(items):
        lon, lat, depth = r.point(s, f"entity.sightings[{i}]")
        sightings.append(Sighting(lon, lat, depth, r.time(s.get("time"), f"entity.sightings[{i}].time")))
    starts = fleet.get("starts")
    if not isinstance(starts, list) or not starts:
        raise r.fail("fleet.starts", "is missing or empty")
    shape = sensor.get("shape", "sphere")
    if shape not in ("sphere", "cone"):
        raise r.fail("sensor.shape", f"= {shape!r} is not sphere or cone")
    range_m = r.number(sensor, "range_m", "sensor", default=150.0)
    keeping = r.number(sensor, "station_keeping_m", "sensor", default=0.05 * range_m, positive=False)
    if not 0 <= keeping < range_m:
        raise r.fail("sensor.station_keeping_m", f"= {keeping} must be >= 0 and < range_m")
    options = {}
    for key, default in (("values", "auto"), ("nodata", "auto")):
        value = terrain.get(key, default)
        if not isinstance(value, str):
            raise r.fail(f"terrain.{key}", f"= {value!r} is not text")
        options[key] = value
    work_crs = terrain.get("work_crs")
    if work_crs is not None and not isinstance(work_crs, str):
        raise r.fail("terrain.work_crs", f"= {work_crs!r} is not text")
    return Inputs(
        config=config,
        bathymetry=bathymetry,
        coastline=coastline,
        values=options["values"],
        nodata=options["nodata"],
        work_crs=work_crs,
        sightings=tuple(sightings),
        entity_speed_m_s=r.number(entity, "speed_m_s", "entity"),
        fleet_speed_m_s=r.number(fleet, "speed_m_s", "fleet"),
        starts=tuple(r.point(p, f"fleet.starts[{i}]") for i, p in enumerate(starts)),
        deploy_time=r.time(fleet.get("deploy_time"), "fleet.deploy_time"),
        sensor_shape=shape,
        range_m=range_m,
        cone_height_m=r.number(sensor, "cone_height_m", "sensor") if shape == "cone" else None,
        keeping_m=keeping,
        overrides=overrides,
        hold_s=hold_s,
        min_water_m=min_water_m,
    )
