"""The plan: what the pipeline hands to export, report and verify.

A :class:`Plan` holds every geometry in the projected work CRS (metres) with
depths positive down; only :mod:`geocage.export.geojson` converts to EPSG:4326. The
field names match the feature properties of ``plan.geojson`` in
../shared/CONTRACT.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from pyproj import CRS
from shapely.geometry.base import BaseGeometry

from geocage.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    from geocage.config import ScenarioConfig
    from geocage.terrain.read import Terrain

__all__ = ["CagePhase", "CageType", "Plan", "Scenario", "Sighting", "Sphere", "Station", "Transit"]

CageType = str  # "containing" | "capturing"
CAGE_TYPES = ("containing", "capturing")


@dataclass(frozen=True, slots=True)
class Sighting:
    """One sighting of the entity: position in the work CRS, depth and time."""

    x_m: float
    y_m: float
    depth_m: float
    time: datetime
    index: int = 0

    def __post_init__(self) -> None:
        if self.time.tzinfo is None:
            msg = f"sighting {self.index} time {self.time} has no time zone; add 'Z'"
            raise InputError(msg)


@dataclass(frozen=True, slots=True)
class Station:
    """Where one vehicle's sensor disc is centred.

    ``vehicle_xyz_m`` is where the vehicle itself holds (x_m, y_m, depth_m):
    the station for a spherical sensor, a point ``cone_height_m`` off the
    wall for a cone. ``capture_xyz_m``, for a capturing cage, is where the
    vehicle is when the shrink reaches the capture radius: once every vehicle
    holds, it moves there straight from its station at fleet speed.
    """

    auv_id: int
    x_m: float
    y_m: float
    depth_m: float
    sensor_range_m: float
    cage_type: CageType
    eta_s: float | None = None
    vehicle_xyz_m: tuple[float, float, float] | None = None
    capture_xyz_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.cage_type not in CAGE_TYPES:
            msg = f"station cage_type {self.cage_type!r}; use one of {CAGE_TYPES}"
            raise InputError(msg)
        if not self.sensor_range_m > 0:
            msg = f"station sensor_range_m {self.sensor_range_m}; must be > 0"
            raise InputError(msg)


@dataclass(frozen=True, slots=True, eq=False)
class Transit:
    """A vehicle's route from its start to its station through water.

    ``path_xyz_m`` is an (n, 3) array of (x_m, y_m, depth_m) vertices.
    """

    auv_id: int
    path_xyz_m: np.ndarray
    length_m: float
    eta_s: float

    def __post_init__(self) -> None:
        if self.path_xyz_m.ndim != 2 or self.path_xyz_m.shape[1] != 3:
            msg = f"transit {self.auv_id}: path must be (n, 3), got {self.path_xyz_m.shape}"
            raise InputError(msg)


@dataclass(frozen=True, slots=True)
class Sphere:
    """A capturing cage: a sphere of stations around a sighting."""

    centre_x_m: float
    centre_y_m: float
    centre_depth_m: float
    radius_m: float
    time_to_capture_s: float | None = None

    def equator_xy_m(self, vertex_count: int = 128) -> list[tuple[float, float]]:
        """Closed ring of the sphere's horizontal great circle (x_m, y_m)."""
        angles = np.linspace(0.0, 2.0 * math.pi, vertex_count + 1)
        return [
            (self.centre_x_m + self.radius_m * math.cos(a), self.centre_y_m + self.radius_m * math.sin(a))
            for a in angles
        ]


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """Everything one planning step produced, in the work CRS.

    Attributes
    ----------
    crs : pyproj.CRS
        The projected work CRS of every coordinate here.
    cage_type : str
        "containing" or "capturing".
    sightings : tuple of Sighting
    contaminated_area : shapely geometry
        Where the entity may be when the cage closes ((Multi)Polygon).
    contaminated_at_time : datetime
    entity_speed_m_s : float
    cage_lines : shapely (Multi)LineString
        Surface trace of the containing wall, or the capture sphere's equator.
    wall_area_m2, cage_length_m : float
    stations, transits : tuples
    sphere : Sphere or None
        Set for a capturing cage.
    summary : dict
        The figures of ``summary.json`` (CONTRACT.md), JSON-ready.
    earlier : tuple of Plan
        Phases that came before this one (the containing cage a capturing
        plan replaces): exported beside it, and each vehicle's route visits
        its stations phase by phase.
    """

    crs: CRS
    cage_type: CageType
    sightings: tuple[Sighting, ...]
    contaminated_area: BaseGeometry
    contaminated_at_time: datetime
    entity_speed_m_s: float
    cage_lines: BaseGeometry
    wall_area_m2: float
    cage_length_m: float
    stations: tuple[Station, ...] = ()
    transits: tuple[Transit, ...] = ()
    sphere: Sphere | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    earlier: tuple[Plan, ...] = ()

    @property
    def phases(self) -> tuple[Plan, ...]:
        """Every phase in order: the earlier ones, then this plan."""
        return (*self.earlier, self)

    def __post_init__(self) -> None:
        if self.cage_type not in CAGE_TYPES:
            msg = f"plan cage_type {self.cage_type!r}; use one of {CAGE_TYPES}"
            raise InputError(msg)
        if not self.crs.is_projected:
            msg = f"plan CRS {self.crs.to_string()} must be projected (metres)"
            raise InputError(msg)


@dataclass(frozen=True, slots=True, eq=False)
class Scenario:
    """A config resolved onto its terrain: every position in the work CRS."""

    config: ScenarioConfig
    terrain: Terrain
    sightings: tuple[Sighting, ...]
    starts_xyz_m: np.ndarray
    deploy_s: float  # deployment time, seconds after the first sighting


@dataclass(frozen=True, slots=True, eq=False)
class CagePhase:
    """One evaluated cage: geometry, stations, assignment and timing (s after sighting 0)."""

    cage_type: str
    design_s: float
    cage_lines: Any
    wall_area_m2: float
    cage_length_m: float
    stations_xyz_m: np.ndarray
    vehicle_xyz_m: np.ndarray
    station_vehicle: np.ndarray
    etas_s: np.ndarray
    transits: tuple[Transit, ...]
    close_s: float
    wall_arrival_s: float
    margin_s: float
    reachable: bool
    contaminated: Any
    auv_lower_bound: float = float("nan")
    sphere: Sphere | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    capture_xyz_m: np.ndarray | None = None  # a capturing cage: each station's end of the shrink

    @classmethod
    def empty(
        cls,
        cage_type: str,
        design_s: float,
        cage_lines: Any,
        *,
        reachable: bool,
        close_s: float = math.inf,
        margin_s: float = math.inf,
        cage_length_m: float = 0.0,
        contaminated: Any = None,
        auv_lower_bound: float = float("nan"),
        sphere: Sphere | None = None,
        extra: dict[str, Any] | None = None,
    ) -> CagePhase:
        """A phase without stations: nothing to man (a closed basin) or a cage that cannot be placed.

        No stations, vehicles, transits or wall area; the entity never reaches
        the (absent) wall (``wall_arrival_s`` inf).
        """
        none = np.zeros((0, 3))
        return cls(
            cage_type, design_s, cage_lines, 0.0, cage_length_m, none, none, np.zeros(0, int),
            np.zeros(0), (), close_s, math.inf, margin_s, reachable, contaminated, auv_lower_bound,
            sphere, {} if extra is None else extra,
        )  # fmt: skip
