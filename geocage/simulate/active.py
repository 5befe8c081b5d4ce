"""The active cage of a simulation run (private to :mod:`geocage.simulate.simulation`).

:class:`Active` is the mutable state of the cage the vehicles are building or
holding: its stations and arrival times, whether it has closed, and for a
capture its centre, hull and shrinking radius; :func:`_set_region` gives a
containing cage its inside test. The time loop that drives them is
:class:`~geocage.simulate.run.Run`; they are here, below it, so that
:mod:`geocage.simulate.run` stays a readable size. They import nothing from
the run, so the imports go one way; :mod:`geocage.simulate.run` re-exports
:class:`Active`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from geocage.cage.cut import Cage
from geocage.model import CagePhase
from geocage.terrain.read import Terrain

__all__ = ["Active"]


# --------------------------------------------------------------------------- the active cage


@dataclass(slots=True, eq=False)
class Active:
    """The cage the vehicles are building or holding (mutable run state)."""

    kind: str
    phase: CagePhase
    index: int
    reachable: bool
    planned_s: float
    close_s: float
    sensors_xyz: np.ndarray  # disc centres (x, y, depth), one per station
    station_vehicle: np.ndarray
    arrive_s: np.ndarray
    closed: bool = False
    region: Any = None
    lines: Any = None
    volume_m3: float = math.inf
    centre: np.ndarray | None = None
    hull: np.ndarray | None = None  # unit-hull planes (n, 4): n . u + b <= 0 inside, sphere frame
    shrink_axes: np.ndarray = field(default_factory=lambda: np.ones(3))  # a cylinder keeps its depths
    radius0_m: float = 0.0
    capture_radius_m: float = 0.0
    ttc_s: float = 0.0
    claimed: bool = False

    def shrunk(self, xyz: np.ndarray, radius_m: float | np.ndarray) -> np.ndarray:
        """Where stations at ``xyz`` (planned at ``radius0_m``) are when the cage has shrunk to ``radius_m``.

        A sphere shrinks towards its centre, a cylinder towards its axis. An
        array of radii gives one row of positions per radius.
        """
        scale = 1.0 + (np.asarray(radius_m, float)[..., None] / self.radius0_m - 1.0) * self.shrink_axes
        return self.centre + scale * (xyz - self.centre)

    def radius_at(self, t_s: float, fleet_speed_m_s: float) -> float:
        """Station radius of a capturing sphere at ``t_s`` (shrinks after closing)."""
        shrink = max(0.0, t_s - self.close_s) * fleet_speed_m_s
        return max(self.radius0_m - shrink, self.capture_radius_m)


# --------------------------------------------------------------------------- geometry helpers


def _set_region(a: Active, cage: Cage, terrain: Terrain) -> None:
    """Inside test of a containing cage: its smoothed inside region (everything, for a closed basin)."""
    if cage.closed_basin or cage.region.is_empty:
        a.region = shapely.box(*terrain.bounds).buffer(1e9)
    else:
        a.region = cage.region
    shapely.prepare(a.region)
    a.lines = cage.lines
    cell_m2 = terrain.cell_size_m**2
    a.volume_m3 = float(np.nansum(np.where(cage.inside & terrain.water, terrain.depth_m, 0.0)) * cell_m2)
