"""Does each cage close before the entity can reach it? (private to :mod:`geocage.verify.check`)

The paper's rule: a cage counts only if it closes -- its last vehicle holds
its station -- before the contaminated set reaches it. The planner enforces
it as ``close + margin <= the entity's earliest arrival on the cage lines``
(``geocage.plan.evaluate``). verify does not trust the lines: it checks the
rule on the points of the wall it knows from its own data, the stations.

Every station lies on its cage's wall: a containing cage's stations are the
centres of the sensor discs on the wall's trace (the wall is vertical, so the
entity reaches the wall there when it reaches the station's column at any
depth); a capturing cage's stations lie on its sphere or cylinder, outside
the ball the planner proves the entity cannot leave before the cage closes.
So a plan the planner calls in time has every station's vehicle on station
before the entity can reach *any* station: the cage is **late** if a vehicle
(by verify's own transit times) arrives after verify's lower bound of the
entity's arrival at the first station it can reach. The lower bound at a
point is the larger of the source-cell bound of
:func:`geocage.verify.timing.entity_arrival_s` (the least over the cells the
point touches) and the straight line from the sighting (2-D for a
containing cage's columns, 3-D for a capturing cage's stations).

Nothing here reads the plan's ``cage`` lines or contaminated area. Checking
only the stations is weaker than checking the whole wall (the trace between
two stations can be nearer the sighting), never stricter than the planner.
That the recomputed contaminated set at closing stays inside the sensed
barrier is the voxel flood's job (:mod:`geocage.verify.phase`).
"""

from __future__ import annotations

import math

import numpy as np

from geocage.verify.phase import PhaseSetup
from geocage.verify.source import SourceGrid

__all__ = ["late_stations", "point_arrival_s"]

_NUDGE = 1e-6  # a point on a cell side is in both cells: each bounds it from below


def point_arrival_s(src: SourceGrid, setup: PhaseSetup, xyz: np.ndarray, *, in_3d: bool) -> np.ndarray:
    """Lower bound of the entity's first arrival (s after the sighting) at points of the work CRS.

    Parameters
    ----------
    src : SourceGrid
    setup : PhaseSetup
        Its ``arrival_s`` (the source-cell bound), sighting and entity speed.
    xyz : ndarray (n, 3)
        Work x, y and depth (m, positive down).
    in_3d : bool
        The straight line to the point itself (True) or to its water column.

    Returns
    -------
    ndarray (n,)
        ``inf`` where every cell the point touches is land and the point
        lies on the map (the entity cannot be there at all).
    """
    pts = np.atleast_2d(np.asarray(xyz, dtype=float))
    row, col = src.work_to_rc(pts[:, 0], pts[:, 1])
    row, col = np.atleast_1d(row), np.atleast_1d(col)
    rows, cols = src.shape
    cell = np.full(len(pts), np.inf)
    for dr in (-_NUDGE, _NUDGE):
        for dc in (-_NUDGE, _NUDGE):
            r = np.floor(row + dr).astype(int)
            c = np.floor(col + dc).astype(int)
            on_map = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            t = np.zeros(len(pts))  # off the map: no bound but the straight line
            t[on_map] = setup.arrival_s[r[on_map], c[on_map]]
            cell = np.minimum(cell, t)
    sx, sy, sz = setup.sighting_xyz
    d2 = (pts[:, 0] - sx) ** 2 + (pts[:, 1] - sy) ** 2 + ((pts[:, 2] - sz) ** 2 if in_3d else 0.0)
    return np.maximum(cell, np.sqrt(d2) / setup.entity_speed_m_s)


def late_stations(
    src: SourceGrid, setup: PhaseSetup, arrivals: dict[int, float]
) -> list[tuple[int, float, tuple[float, float]]]:
    """Stations whose vehicle arrives after the entity can reach the cage, by verify's own data.

    Parameters
    ----------
    src : SourceGrid
    setup : PhaseSetup
        The recomputed phase: its sensors (stations) and the entity's bound.
    arrivals : dict
        auv id -> when its vehicle holds its station (s after the phase's sighting).

    Returns
    -------
    list of (auv_id, late_s, (x, y))
        Each late station's vehicle, how many seconds after the entity can
        first reach a station of the cage it arrives, and where (the work
        x, y of that first station). Empty if the cage closes in time.
    """
    timed = [s for s in setup.sensors if s.auv_id in arrivals]
    if not timed:
        return []
    xyz = np.array([s.station_xyz for s in setup.sensors], dtype=float)
    reach_s = point_arrival_s(src, setup, xyz, in_3d=setup.cage_type != "containing")
    first = int(np.argmin(reach_s))
    first_s = float(reach_s[first])
    if not math.isfinite(first_s):
        return []
    where = (float(xyz[first, 0]), float(xyz[first, 1]))
    out = [(s.auv_id, arrivals[s.auv_id] - first_s, where) for s in timed if arrivals[s.auv_id] > first_s]
    return sorted(out, key=lambda item: -item[1])
