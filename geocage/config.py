"""Scenario configuration: pipelines/*.toml -> frozen dataclasses.

The file format is fixed by ../shared/CONTRACT.md. Every error names the file
and the key path (``entity.sightings[1].lat``) and says how to fix it. Paths
in ``[terrain]`` are relative to the config file. ``--set key=value`` on the
command line overrides any scalar (the value is parsed as TOML, so
``--set sensor.range_m=200`` is a number and ``--set sensor.shape=cone`` a
string).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import re
import tomllib
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from geocage.errors import InputError

logger = logging.getLogger(__name__)

__all__ = [
    "CageConfig",
    "CaptureConfig",
    "EntityConfig",
    "FleetConfig",
    "MissionsConfig",
    "Point",
    "ScenarioConfig",
    "SensorConfig",
    "SightingConfig",
    "SimulationConfig",
    "TerrainConfig",
    "apply_overrides",
    "load_config",
]


@dataclass(frozen=True, slots=True)
class Point:
    """A position in WGS 84 with a depth (m, positive down)."""

    lon: float
    lat: float
    depth_m: float = 0.0


@dataclass(frozen=True, slots=True)
class SightingConfig:
    """A sighting: where and when the entity was seen."""

    lon: float
    lat: float
    depth_m: float
    time: datetime


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    """``[terrain]``: input rasters and how to read them."""

    bathymetry: Path
    coastline: Path | None = None
    values: str = "auto"
    nodata: str = "auto"
    work_crs: str | None = None


@dataclass(frozen=True, slots=True)
class EntityConfig:
    """``[entity]``: sightings (time-ordered) and the entity's top speed."""

    sightings: tuple[SightingConfig, ...]
    speed_m_s: float


@dataclass(frozen=True, slots=True)
class FleetConfig:
    """``[fleet]``: vehicle starts, speed and when they leave."""

    speed_m_s: float
    starts: tuple[Point, ...]
    deploy_time: datetime


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """``[sensor]``: the sensing volume; its disc of radius range_m builds the cage."""

    shape: str = "sphere"
    range_m: float = 150.0
    cone_height_m: float | None = None
    station_keeping_m: float | None = None

    @property
    def keeping_m(self) -> float:
        """How far a vehicle may drift from its station: the given value, else 5 % of the range."""
        return 0.05 * self.range_m if self.station_keeping_m is None else self.station_keeping_m

    @property
    def planning_range_m(self) -> float:
        """The range stations are placed for: ``range_m`` less the station-keeping tolerance.

        Every wall point stays within ``range_m`` of a vehicle that drifts up
        to ``keeping_m`` from its station, and an independent check
        (``geocage verify``) on a finite voxel grid has room to prove it.
        """
        return self.range_m - self.keeping_m


@dataclass(frozen=True, slots=True)
class CageConfig:
    """``[cage]`` (optional): how the containing cage is computed."""

    neighbourhood: int = 16
    spread: str = "water"
    margin_s: float = 0.0


@dataclass(frozen=True, slots=True)
class CaptureConfig:
    """``[capture]`` (optional): how the capturing sphere is built."""

    points: str = "auto"  # thomson or covering, whichever holds more for the N at hand
    rule: str = "exact"


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    """``[simulate]`` (optional): the time-stepped run."""

    duration_s: float = 6 * 3600.0
    step_s: float = 30.0
    entity_model: str = "random_walk"
    detection_probability: float = 0.2
    runs: int = 1


@dataclass(frozen=True, slots=True)
class MissionsConfig:
    """``[missions]`` (optional): how the QGroundControl missions hold and how much water a station needs.

    ``hold_s``: unset (the default), a vehicle holds at its station until
    released (MAV_CMD_NAV_LOITER_UNLIM: the wall stays manned until the
    operator starts the next mission set); a number of seconds (0 to 65535,
    ArduSub's limit) holds that long and then ends the mission.
    ``min_water_m``: the water a holding vehicle keeps above and below it
    (default 1 m): no station of a containing cage holds shallower than this
    under the surface or nearer than this to the seabed (so none holds in
    water shallower than twice it).
    """

    hold_s: float | None = None
    min_water_m: float = 1.0


@dataclass(frozen=True, slots=True)
class ScenarioConfig:
    """One scenario, as read from a pipelines/*.toml file."""

    path: Path
    terrain: TerrainConfig
    entity: EntityConfig
    fleet: FleetConfig
    sensor: SensorConfig = field(default_factory=SensorConfig)
    cage: CageConfig = field(default_factory=CageConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    simulate: SimulationConfig = field(default_factory=SimulationConfig)
    missions: MissionsConfig = field(default_factory=MissionsConfig)
    name: str = ""
    overrides: tuple[str, ...] = ()  # the --set strings applied on top of the file, in order


_SECTIONS: dict[str, set[str]] = {
    "terrain": {"bathymetry", "coastline", "values", "nodata", "work_crs"},
    "entity": {"sightings", "speed_m_s"},
    "fleet": {"speed_m_s", "starts", "deploy_time"},
    "sensor": {"shape", "range_m", "cone_height_m", "station_keeping_m"},
    "cage": {"neighbourhood", "spread", "margin_s"},
    "capture": {"points", "rule"},
    "simulate": {"duration_s", "step_s", "entity_model", "detection_probability", "runs"},
    "missions": {"hold_s", "min_water_m"},
}
_REQUIRED = ("terrain", "entity", "fleet")
_TOP_LEVEL = {"name", "description"}

# Upper bounds of the numbers a config may give (inclusive), with why: far past any real survey,
# so that a typo (an extra three zeros, 1e30) is refused here, before any raster is read, rather
# than overflowing a search or a time loop later.
_MAX: dict[str, tuple[float, str]] = {
    "speed_m_s": (100.0, "m/s is faster than anything that swims"),
    "range_m": (100_000.0, "m is past any underwater sensor"),
    "cone_height_m": (100_000.0, "m is past any underwater sensor"),
    "station_keeping_m": (100_000.0, "m is past any underwater sensor"),
    "depth_m": (11_000.0, "m is deeper than any ocean"),
    "margin_s": (30 * 86_400.0, "s is over 30 days"),
    "duration_s": (30 * 86_400.0, "s is over 30 days"),
    "step_s": (30 * 86_400.0, "s is over 30 days"),
}
# Lower bounds (inclusive) of numbers that must be > 0, where less makes the planner's work grow
# without bound (a range of 1 mm on a 3 km wall is billions of candidate stations).
_MIN: dict[str, tuple[float, str]] = {
    "range_m": (1.0, "m is shorter than any sensor that cages an entity"),
}
_MAX_SIM_STEPS = 1_000_000  # simulate.duration_s / simulate.step_s
_MAX_RUNS = 100_000  # simulate.runs


class _Reader:
    """Typed access to a parsed TOML table with key paths in every error."""

    def __init__(self, source: Path) -> None:
        self.source = source

    def fail(self, key: str, problem: str, fix: str) -> InputError:
        return InputError(f"{self.source}: {key} {problem}; {fix}")

    def number(
        self, table: dict, key: str, path: str, *, default: Any = None, positive: bool = True
    ) -> float:
        """``table[key]`` as a finite float: > 0 and >= ``_MIN[key]`` if ``positive``, <= ``_MAX[key]``."""
        if key not in table:
            if default is None:
                raise self.fail(f"{path}.{key}", "is missing", "add it")
            return default
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{path}.{key}", f"= {value!r} is not a number", "give a number")
        if not math.isfinite(value):
            raise self.fail(f"{path}.{key}", f"= {value} is not a finite number", "give a finite number")
        if positive and not value > 0:
            raise self.fail(f"{path}.{key}", f"= {value} must be > 0", "give a positive value")
        floor, why = _MIN.get(key, (-math.inf, ""))
        if positive and value < floor:
            raise self.fail(
                f"{path}.{key}", f"= {value:g} is out of range ({floor:g} {why})", f"give at least {floor:g}"
            )
        limit, why = _MAX.get(key, (math.inf, ""))
        if abs(value) > limit:
            raise self.fail(
                f"{path}.{key}", f"= {value:g} is out of range ({limit:g} {why})", f"give at most {limit:g}"
            )
        return float(value)

    def text(
        self,
        table: dict,
        key: str,
        path: str,
        *,
        choices: tuple[str, ...] | None = None,
        default: str | None = None,
    ) -> str:
        value = table.get(key, default)
        if value is None:
            raise self.fail(f"{path}.{key}", "is missing", "add it")
        if not isinstance(value, str):
            raise self.fail(f"{path}.{key}", f"= {value!r} is not a string", "quote it")
        if choices and value not in choices:
            raise self.fail(
                f"{path}.{key}", f"= {value!r} is not allowed", f"use one of {', '.join(choices)}"
            )
        return value

    def time(self, table: dict, key: str, path: str) -> datetime:
        value = table.get(key)
        if value is None:
            raise self.fail(f"{path}.{key}", "is missing", 'add an ISO time like "2026-06-01T08:00:00Z"')
        if isinstance(value, str):
            try:
                value = datetime.fromisoformat(value.replace("Z", "+00:00"))
            except ValueError as exc:
                raise self.fail(
                    f"{path}.{key}",
                    f"= {value!r} is not an ISO-8601 time",
                    'write it like "2026-06-01T08:00:00Z"',
                ) from exc
        if not isinstance(value, datetime):
            raise self.fail(f"{path}.{key}", f"= {value!r} is not a time", 'write "2026-06-01T08:00:00Z"')
        if value.tzinfo is None:
            raise self.fail(f"{path}.{key}", f"= {value.isoformat()} has no time zone", "append Z for UTC")
        return value

    def point(self, table: Any, path: str, *, need_time: bool = False) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise self.fail(path, f"= {table!r} is not a table", "write { lon = ..., lat = ... }")
        allowed = {"lon", "lat", "depth_m"} | ({"time"} if need_time else set())
        self.no_unknown(table, allowed, path)
        lon = self.number(table, "lon", path, positive=False)
        lat = self.number(table, "lat", path, positive=False)
        if not -180.0 <= lon <= 360.0 or not -90.0 <= lat <= 90.0:
            raise self.fail(path, f"({lon}, {lat}) is not a lon/lat position", "give degrees, WGS 84")
        depth = self.number(table, "depth_m", path, default=0.0, positive=False)
        if depth < 0:
            raise self.fail(f"{path}.depth_m", f"= {depth} is negative", "give depth positive down")
        out: dict[str, Any] = {"lon": lon, "lat": lat, "depth_m": depth}
        if need_time:
            out["time"] = self.time(table, "time", path)
        return out

    def no_unknown(self, table: dict, allowed: set[str], path: str) -> None:
        for key in table:
            if key not in allowed:
                where = f"{path}.{key}" if path else key
                raise self.fail(where, "is not a known key", f"use one of {', '.join(sorted(allowed))}")


def load_config(path: str | Path, *, overrides: list[str] | tuple[str, ...] = ()) -> ScenarioConfig:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : path
        The pipelines/*.toml file.
    overrides : list of "key.path=value"
        Command-line overrides (``--set``), applied before validation.

    Raises
    ------
    InputError
        A missing file, bad TOML, an unknown key, a wrong type or value;
        the message names the file and the key path.
    """
    source = Path(path)
    if not source.is_file():
        msg = f"config file {source} does not exist; give a pipelines/*.toml file"
        raise InputError(msg)
    try:
        raw = tomllib.loads(source.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        msg = f"{source}: not valid TOML ({exc}); fix the syntax"
        raise InputError(msg) from exc
    except OSError as exc:
        msg = f"config file {source} cannot be read ({exc.strerror}); check its permissions"
        raise InputError(msg) from exc
    raw = apply_overrides(raw, overrides, source)
    try:
        return dataclasses.replace(_parse(raw, source), overrides=tuple(overrides))
    except InputError as exc:  # name the --set that brought the bad key or value, not only the file
        text = str(exc)
        for item in reversed(overrides):
            key = item.partition("=")[0].strip()
            if re.search(rf"(^|[\s:]){re.escape(key)}(\s|$|[=\[.])", text):
                raise InputError(f"{text} (it comes from --set {item!r})") from exc
        raise


_KEY_PART = re.compile(r"[A-Za-z0-9_-]+")  # a bare TOML key: what a --set key path is made of


def apply_overrides(
    raw: dict[str, Any], overrides: list[str] | tuple[str, ...], source: Path
) -> dict[str, Any]:
    """Return a copy of ``raw`` with ``key.path=value`` overrides applied."""
    out = copy.deepcopy(raw)
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            msg = f"--set {item!r} is not key=value; write e.g. --set entity.speed_m_s=1.2"
            raise InputError(msg)
        try:
            parsed = tomllib.loads(f"v = {text}")
        except tomllib.TOMLDecodeError:
            parsed = {"v": text}
        if set(parsed) != {"v"}:  # "1\nx = 2": a second key after a newline, not part of the value
            msg = f"{source}: --set {item!r}: the value holds more than one TOML value; give one per --set"
            raise InputError(msg)
        value = parsed["v"]
        parts = key.strip().split(".")
        if not all(_KEY_PART.fullmatch(part) for part in parts):
            fix = (
                "set the whole list instead, e.g. --set 'entity.sightings=[{lon = 10.9, lat = 55.3, "
                "depth_m = 5.0, time = 2026-06-01T08:00:00Z}]'"
                if "[" in key
                else "write dotted names of letters, digits, _ and -, e.g. --set entity.speed_m_s=1.2"
            )
            msg = f"{source}: --set {item!r}: {key.strip()!r} is not a key path ({fix})"
            raise InputError(msg)
        table = out
        for part in parts[:-1]:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                msg = f"--set {key}: {part} is not a table in {source}"
                raise InputError(msg)
        table[parts[-1]] = value
    return out


def _parse(raw: dict[str, Any], source: Path) -> ScenarioConfig:
    r = _Reader(source)
    r.no_unknown(raw, set(_SECTIONS) | _TOP_LEVEL, "")
    for name in _REQUIRED:
        if name in raw and not isinstance(raw[name], dict):
            raise r.fail(name, f"= {raw[name]!r} is not a table", f"write a [{name}] table")
        if not isinstance(raw.get(name), dict):
            raise r.fail(f"[{name}]", "is missing", f"add a [{name}] table (see pipelines/sample.toml)")
    for name, keys in _SECTIONS.items():
        section = raw.get(name, {})
        if not isinstance(section, dict):
            raise r.fail(name, "is not a table", f"write [{name}]")
        r.no_unknown(section, keys, name)
    # Every value first, the files last: a bad number is named even where the rasters are absent,
    # and nothing here reads a raster (paths are only checked to exist).
    entity = _entity(r, raw["entity"])
    fleet = _fleet(r, raw["fleet"])
    sensor = _sensor(r, raw.get("sensor", {}))
    cage = _cage(r, raw.get("cage", {}))
    capture = CaptureConfig(
        points=r.text(
            raw.get("capture", {}),
            "points",
            "capture",
            choices=("auto", "thomson", "covering"),
            default="auto",
        ),
        rule=r.text(raw.get("capture", {}), "rule", "capture", choices=("exact", "paper"), default="exact"),
    )
    simulate = _simulate(r, raw.get("simulate", {}))
    missions = _missions(r, raw.get("missions", {}))
    return ScenarioConfig(
        path=source,
        name=str(raw.get("name", source.stem)),
        terrain=_terrain(r, raw["terrain"], source),
        entity=entity,
        fleet=fleet,
        sensor=sensor,
        cage=cage,
        capture=capture,
        simulate=simulate,
        missions=missions,
    )


def _resolve(r: _Reader, table: dict, key: str, base: Path) -> Path:
    text = r.text(table, key, "terrain")
    if not text.strip() or "\0" in text:
        raise r.fail(f"terrain.{key}", f"= {text!r} is not a file path", "give the path of the file")
    p = Path(text).expanduser()
    given_absolute = p.is_absolute()
    p = p if given_absolute else (base / p)
    try:
        exists = p.exists()
    except OSError as exc:  # e.g. a name too long for the file system
        raise r.fail(
            f"terrain.{key}", f"= {text!r} cannot be read ({exc.strerror})", "check the path"
        ) from exc
    if not exists:
        fix = (
            "check the path (it is absolute)"
            if given_absolute
            else f"give a path relative to the config's folder {base}, or an absolute path"
        )
        raise r.fail(f"terrain.{key}", f"= {text!r}: {p} does not exist", fix)
    if p.is_dir():
        raise r.fail(f"terrain.{key}", f"= {text!r}: {p} is a folder", "give the file inside it")
    return p.resolve()


def _work_crs(r: _Reader, t: dict) -> str | None:
    """``terrain.work_crs`` if it is a CRS pyproj knows, projected in metres (checked without any raster)."""
    if "work_crs" not in t:
        return None
    text = r.text(t, "work_crs", "terrain")
    from pyproj import CRS
    from pyproj.exceptions import CRSError as ProjCRSError

    fix = "give a projected CRS in metres, e.g. 'EPSG:32632' (UTM 32N), or leave it out for the UTM zone"
    try:
        crs = CRS.from_user_input(text)
    except ProjCRSError as exc:
        raise r.fail("terrain.work_crs", f"= {text!r} is not a CRS pyproj knows", fix) from exc
    if not crs.is_projected or crs.axis_info[0].unit_name not in ("metre", "meter"):
        raise r.fail("terrain.work_crs", f"= {text!r} is not projected in metres", fix)
    return text


def _terrain(r: _Reader, t: dict, source: Path) -> TerrainConfig:
    base = source.parent
    values = r.text(t, "values", "terrain", choices=("auto", "elevation", "depth"), default="auto")
    nodata = r.text(t, "nodata", "terrain", choices=("auto", "land", "unknown", "coastline"), default="auto")
    work_crs = _work_crs(r, t)
    return TerrainConfig(
        bathymetry=_resolve(r, t, "bathymetry", base),
        coastline=_resolve(r, t, "coastline", base) if "coastline" in t else None,
        values=values,
        nodata=nodata,
        work_crs=work_crs,
    )


def _entity(r: _Reader, e: dict) -> EntityConfig:
    items = e.get("sightings")
    if items is not None and not isinstance(items, list):
        raise r.fail(
            "entity.sightings", f"= {items!r} is not a list", "write [ { lon, lat, depth_m, time }, ... ]"
        )
    if not items:
        raise r.fail(
            "entity.sightings", "is missing or empty", "give at least one { lon, lat, depth_m, time }"
        )
    sightings = tuple(
        SightingConfig(**r.point(s, f"entity.sightings[{i}]", need_time=True)) for i, s in enumerate(items)
    )
    for i in range(1, len(sightings)):
        if sightings[i].time <= sightings[i - 1].time:
            raise r.fail(
                f"entity.sightings[{i}].time",
                f"= {sightings[i].time.isoformat()} is not after the previous sighting",
                "list sightings in time order",
            )
    return EntityConfig(sightings=sightings, speed_m_s=r.number(e, "speed_m_s", "entity"))


def _fleet(r: _Reader, f: dict) -> FleetConfig:
    items = f.get("starts")
    if items is not None and not isinstance(items, list):
        raise r.fail("fleet.starts", f"= {items!r} is not a list", "write [ { lon, lat, depth_m }, ... ]")
    if not items:
        raise r.fail("fleet.starts", "is missing or empty", "give one { lon, lat, depth_m } per vehicle")
    starts = tuple(Point(**r.point(s, f"fleet.starts[{i}]")) for i, s in enumerate(items))
    return FleetConfig(
        speed_m_s=r.number(f, "speed_m_s", "fleet"),
        starts=starts,
        deploy_time=r.time(f, "deploy_time", "fleet"),
    )


def _sensor(r: _Reader, s: dict) -> SensorConfig:
    shape = r.text(s, "shape", "sensor", choices=("sphere", "cone"), default="sphere")
    cone = r.number(s, "cone_height_m", "sensor") if shape == "cone" else None
    if shape != "cone" and "cone_height_m" in s:
        logger.warning(
            "%s: sensor.cone_height_m = %r is ignored: the sensor's shape is %r (set sensor.shape = \"cone\" "
            "to use it, or remove it)", r.source, s["cone_height_m"], shape,
        )  # fmt: skip
    range_m = r.number(s, "range_m", "sensor", default=150.0)
    keeping = None
    if "station_keeping_m" in s:
        keeping = r.number(s, "station_keeping_m", "sensor", positive=False)
        if not 0 <= keeping < range_m:
            raise r.fail(
                "sensor.station_keeping_m",
                f"= {keeping:g} must be >= 0 and less than range_m = {range_m:g}",
                "give how far a vehicle may drift from where it holds, in metres",
            )
    return SensorConfig(shape=shape, range_m=range_m, cone_height_m=cone, station_keeping_m=keeping)


def _cage(r: _Reader, c: dict) -> CageConfig:
    n = c.get("neighbourhood", 16)
    if n not in (4, 8, 16):
        raise r.fail("cage.neighbourhood", f"= {n!r} is not allowed", "use 4 (the paper's), 8 or 16")
    margin_s = r.number(c, "margin_s", "cage", default=0.0, positive=False)
    if not (math.isfinite(margin_s) and margin_s >= 0):  # a negative margin accepts cages that close too late
        raise r.fail(
            "cage.margin_s",
            f"= {margin_s:g} must be finite and >= 0",
            "give how many seconds the cage must close before the entity can reach its wall, e.g. 60",
        )
    return CageConfig(
        neighbourhood=int(n),
        spread=r.text(c, "spread", "cage", choices=("water", "euclidean"), default="water"),
        margin_s=margin_s,
    )


def _simulate(r: _Reader, s: dict) -> SimulationConfig:
    p = r.number(s, "detection_probability", "simulate", default=0.2, positive=False)
    if not 0.0 <= p <= 1.0:
        raise r.fail("simulate.detection_probability", f"= {p} is not in [0, 1]", "give a probability")
    runs = s.get("runs", 1)
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise r.fail("simulate.runs", f"= {runs!r} is not a positive integer", "give e.g. 100")
    if runs > _MAX_RUNS:
        raise r.fail("simulate.runs", f"= {runs} is out of range", f"give at most {_MAX_RUNS}")
    duration = r.number(s, "duration_s", "simulate", default=6 * 3600.0)
    step = r.number(s, "step_s", "simulate", default=30.0)
    if step > duration:
        raise r.fail(
            "simulate.step_s", f"= {step:g} is longer than duration_s = {duration:g}", "give a shorter step"
        )
    if duration / step > _MAX_SIM_STEPS:
        raise r.fail(
            "simulate.step_s",
            f"= {step:g} makes {duration / step:.3g} steps of duration_s = {duration:g}",
            f"give at most {_MAX_SIM_STEPS:,} steps (a longer step_s or a shorter duration_s)",
        )
    return SimulationConfig(
        duration_s=duration,
        step_s=step,
        entity_model=r.text(
            s,
            "entity_model",
            "simulate",
            choices=("random_walk", "straight", "adversary"),
            default="random_walk",
        ),
        detection_probability=p,
        runs=runs,
    )


def _missions(r: _Reader, m: dict) -> MissionsConfig:
    hold = None
    if "hold_s" in m:
        hold = r.number(m, "hold_s", "missions", positive=False)
        if not 0.0 <= hold <= 65535.0:
            raise r.fail(
                "missions.hold_s",
                f"= {hold:g} is not in [0, 65535]",
                "give the seconds ArduSub holds (it stores 16 bits), or leave it out to hold until released",
            )
    water = r.number(m, "min_water_m", "missions", default=1.0, positive=False)
    if not 0.0 <= water < 1000.0:
        raise r.fail(
            "missions.min_water_m",
            f"= {water:g} is not in [0, 1000)",
            "give the metres of water a holding vehicle keeps above and below it (default 1)",
        )
    return MissionsConfig(hold_s=hold, min_water_m=water)
