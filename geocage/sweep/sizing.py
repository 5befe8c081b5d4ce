"""One candidate of a sweep: the fewest AUVs that close a containing cage in time.

The shared part of every candidate's plan -- the terrain, its water graph and
the fleet's arrival field from the bases -- is built once
(:class:`SweepContext`, :func:`prepare_sweep`) and handed to each candidate.
Per candidate only the entity's arrival field from the candidate and the
design-time search remain (:func:`evaluate_candidate`).

:func:`fewest_auvs` is the fleet sizing: every base holds as many vehicles as
a cage could need (a cap per base), so each station is manned from the base
that reaches it first. It is the one place to swap in the planner's own
fleet sizing when it lands.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import shapely

from geocage.cage.cut import solve_cage
from geocage.config import ScenarioConfig
from geocage.errors import GeocageError, InfeasibleError, InputError
from geocage.model import Sighting
from geocage.plan.planner import (
    _SCAN_FACTOR,
    _SCAN_STEPS,
    _STEPS_PAST_FIRST,
    CagePhase,
    Scenario,
    _Search,
    entity_first_region,
    evaluate_containing,
    prepare_scenario,
)
from geocage.reach.fields import contaminated_mask, entity_arrival_s, fleet_arrival_s
from geocage.terrain.read import Terrain

__all__ = [
    "DEFAULT_MAX_VEHICLES_PER_BASE",
    "FIGURES",
    "SweepContext",
    "evaluate_candidate",
    "fewest_auvs",
    "fleet_config",
    "prepare_sweep",
]

logger = logging.getLogger(__name__)

DEFAULT_MAX_VEHICLES_PER_BASE = 8
FIGURES = ("auvs_needed", "wall_area_m2", "margin_s")


@dataclass(frozen=True, slots=True, eq=False)
class SweepContext:
    """What every candidate shares: computed once, sent to each worker once.

    Attributes
    ----------
    scenario : Scenario
        The config on its terrain; its sightings are replaced per candidate.
    bases_xyz_m : ndarray, shape (n_bases, 3)
        The config's starts: where vehicles leave from (work CRS, depth down).
    fleet_s : ndarray of grid shape
        Earliest time (s after the sighting, deployment included) any
        vehicle can be at each cell. Independent of how many vehicles each
        base holds, so shared by every candidate and every fleet size.
    max_vehicles_per_base : int
        Cap of :func:`fewest_auvs`.
    checksum : str
        SHA-256 of what decides the figures (config, inputs, cap): a sweep
        resumes only into a journal with the same checksum.
    """

    scenario: Scenario
    bases_xyz_m: np.ndarray
    fleet_s: np.ndarray
    max_vehicles_per_base: int
    checksum: str

    @property
    def terrain(self) -> Terrain:
        """The terrain every candidate is planned on."""
        return self.scenario.terrain

    @property
    def config(self) -> ScenarioConfig:
        """The scenario config (entity, fleet, sensor, cage)."""
        return self.scenario.config


def _config_digest(cfg: ScenarioConfig, terrain: Terrain, cap: int) -> str:
    c = cfg
    data = {
        "terrain": terrain.checksums,
        "values": [c.terrain.values, c.terrain.nodata, c.terrain.work_crs],
        "entity_speed_m_s": c.entity.speed_m_s,
        "sighting_time": c.entity.sightings[0].time.isoformat(),
        "fleet": [
            c.fleet.speed_m_s,
            c.fleet.deploy_time.isoformat(),
            [[p.lon, p.lat, p.depth_m] for p in c.fleet.starts],
        ],
        "sensor": [c.sensor.shape, c.sensor.range_m, c.sensor.cone_height_m, c.sensor.keeping_m],
        "cage": [c.cage.neighbourhood, c.cage.spread, c.cage.margin_s],
        "max_vehicles_per_base": cap,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def prepare_sweep(
    cfg: ScenarioConfig, *, max_vehicles_per_base: int = DEFAULT_MAX_VEHICLES_PER_BASE
) -> SweepContext:
    """Read the terrain and compute the fleet's arrival field once for a whole sweep.

    The config's starts are the *bases*; its first sighting gives only the
    time (the deployment delay is ``fleet.deploy_time`` less it); its
    position is replaced by each candidate's.

    Raises
    ------
    InputError
        Bad inputs (as :func:`geocage.plan.planner.prepare_scenario`), or a cap below 1.
    """
    if max_vehicles_per_base < 1:
        msg = (
            f"--max-per-base {max_vehicles_per_base} must be >= 1; give e.g. {DEFAULT_MAX_VEHICLES_PER_BASE}"
        )
        raise InputError(msg)
    scn = prepare_scenario(cfg)
    fleet_s = scn.deploy_s + fleet_arrival_s(scn.terrain, scn.starts_xyz_m, speed_m_s=cfg.fleet.speed_m_s)
    fleet_s.flags.writeable = False
    digest = _config_digest(cfg, scn.terrain, max_vehicles_per_base)
    logger.info(
        "sweep context: %d bases, terrain %d x %d at %.0f m, deployment %.0f s after the sighting",
        len(scn.starts_xyz_m),
        *scn.terrain.shape,
        scn.terrain.cell_size_m,
        scn.deploy_s,
    )
    return SweepContext(scn, scn.starts_xyz_m.copy(), fleet_s, int(max_vehicles_per_base), digest)


def _wall_points_xy(terrain: Terrain, lines: Any) -> np.ndarray:
    """Points every quarter cell along the cage lines (as the planner samples the wall's arrival)."""
    return shapely.get_coordinates(shapely.segmentize(lines, terrain.cell_size_m / 4))


def _close_lower_bound_s(scn: Scenario, xy: np.ndarray) -> float:
    """A time before which no fleet from the bases can have closed a wall through the points ``xy``.

    Every wall point needs a vehicle within its reach (a sphere's range, or
    the slant range of a cone's rim, plus the station-keeping drift and two
    cell diagonals for a station snapped to water); a vehicle is no faster
    than the straight line from its base. So the wall closes no earlier
    than the deployment plus the largest, over the wall, of the least
    straight-line time from a base to within that reach.
    """
    cfg = scn.config
    reach_m = math.hypot(cfg.sensor.range_m, cfg.sensor.cone_height_m or 0.0) + cfg.sensor.keeping_m
    reach_m += 2.0 * math.sqrt(2.0) * scn.terrain.cell_size_m
    bases = np.unique(scn.starts_xyz_m[:, :2], axis=0)
    d = np.min(np.hypot(xy[:, None, 0] - bases[None, :, 0], xy[:, None, 1] - bases[None, :, 1]), axis=1)
    return scn.deploy_s + max(0.0, float(d.max()) - reach_m) / cfg.fleet.speed_m_s


class _PrunedSearch(_Search):
    """The planner's design-time search, skipping the cover of walls that cannot hold.

    A wall whose earliest entity arrival comes before the earliest time any
    fleet from the bases could close it (:func:`_close_lower_bound_s`), less
    the config's margin, is unreachable whatever its cover: it is noted like
    an unreachable cage (``last_bad``) without covering, assigning and
    routing it, which is most of a plan's time. A reachable cage is never
    skipped, so the cage found is the unpruned search's.
    """

    def evaluate(self, t: float) -> CagePhase | None:
        sources = contaminated_mask(self.arrival, t) | self.dominance
        unmanned = self.scn.terrain.water & (self.fleet_s > t) & ~sources
        try:
            cage = solve_cage(
                self.scn.terrain, sources, neighbourhood=self.scn.config.cage.neighbourhood, outside=unmanned
            )
        except InfeasibleError as exc:
            self._note(t, str(exc))
            self.stopped, self.why = True, str(exc)
            return None
        if not (cage.closed_basin or cage.lines.is_empty):
            terrain = self.scn.terrain
            xy = _wall_points_xy(terrain, cage.lines)
            col, row = ~terrain.transform @ (xy[:, 0], xy[:, 1])
            r = np.clip(np.floor(row).astype(int), 0, terrain.shape[0] - 1)
            c = np.clip(np.floor(col).astype(int), 0, terrain.shape[1] - 1)
            best_margin_s = float(np.min(self.arrival[r, c])) - _close_lower_bound_s(self.scn, xy)
            if best_margin_s < self.scn.config.cage.margin_s:
                self._note(t, f"cannot close in time (margin at most {best_margin_s:,.0f} s)",
                           wall_area_m2=float(cage.wall_area_m2))  # fmt: skip
                self.last_bad = t
                return None
        return self._cover(t, cage)

    def _cover(self, t: float, cage: Any) -> CagePhase | None:
        """The rest of :meth:`_Search.evaluate` for a cut already made."""
        try:
            phase = evaluate_containing(self.scn, self.arrival, t, cage)
        except InfeasibleError as exc:
            self._note(t, str(exc), wall_area_m2=float(cage.wall_area_m2))
            self.last_bad = t
            return None
        self._record(t, phase)
        if not phase.reachable:
            self.last_bad = t
            if self.best_bad is None or phase.margin_s > self.best_bad.margin_s:
                self.best_bad = phase
        return phase


def _search(
    scn: Scenario, arrival: np.ndarray, fleet_s: np.ndarray
) -> tuple[CagePhase | None, list[dict[str, Any]], str]:
    """:func:`geocage.plan.planner.search_containing_cage` with the fields given, not recomputed.

    The same scan, stop rule and bisection, so a candidate's cage is the one
    ``geocage plan`` finds for that sighting and fleet; walls that provably
    cannot close in time are not covered (:class:`_PrunedSearch`).
    """
    search = _PrunedSearch(scn, arrival, entity_first_region(scn, arrival, fleet_s), fleet_s)
    t = max(scn.deploy_s, 60.0)
    found: list[CagePhase] = []
    for _ in range(_SCAN_STEPS):
        phase = search.evaluate(t)
        if phase is not None and phase.reachable:
            found.append(phase)
        if search.stopped or len(found) > _STEPS_PAST_FIRST:
            break
        t *= _SCAN_FACTOR
    if not found:
        return search.best_bad, search.trace, search.why
    best = min(found, key=lambda p: p.wall_area_m2)
    if best is found[0]:
        best = search.bisect(best)
    return best, search.trace, "found"


def fewest_auvs(ctx: SweepContext, x_m: float, y_m: float) -> tuple[CagePhase | None, int, str]:
    """The cage a sighting at (x_m, y_m) needs, with as many vehicles per base as needed.

    Parameters
    ----------
    ctx : SweepContext
    x_m, y_m : float
        The candidate sighting in the work CRS (known water).

    Returns
    -------
    phase : CagePhase or None
        The smallest reachable containing cage (``reachable`` True; its
        station count is the AUVs needed), else the best unreachable one,
        else None.
    per_base : int
        The most vehicles any one base sends to that cage (0 if none).
    why : str
        "found" or why no cage is reachable.

    Notes
    -----
    Every base holds ``ctx.max_vehicles_per_base`` vehicles, so each station
    can be manned from the base that reaches it first: the closing time is
    then the least any fleet from these bases achieves, and the smallest
    reachable wall the fewest stations. One design-time search does it: the
    min cut at a design time does not depend on the fleet's size (its sources
    and sinks come from the entity's and the fleet's arrival fields), so
    growing the fleet step by step (1, 2, 4, ... per base) would only repeat
    the same cuts and covers. This is the one function to replace with the
    planner's own fleet sizing when it lands.
    """
    scn0 = ctx.scenario
    cfg = scn0.config
    per_base = ctx.max_vehicles_per_base
    sighting = Sighting(x_m=x_m, y_m=y_m, depth_m=0.0, time=scn0.sightings[0].time, index=0)
    arrival = entity_arrival_s(
        scn0.terrain, (x_m, y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread
    )
    scn = Scenario(
        fleet_config(cfg, per_base),
        scn0.terrain,
        (sighting,),
        np.repeat(ctx.bases_xyz_m, per_base, axis=0),
        scn0.deploy_s,
    )
    phase, _trace, why = _search(scn, arrival, ctx.fleet_s)
    used = 0
    if phase is not None and len(phase.station_vehicle):
        used = int(np.bincount(np.asarray(phase.station_vehicle, int) // per_base).max())
    return phase, used, "found" if phase is not None and phase.reachable else why


def fleet_config(cfg: ScenarioConfig, per_base: int) -> ScenarioConfig:
    """The config with ``per_base`` vehicles at each of its starts (base 0's first, in order)."""
    starts = tuple(p for p in cfg.fleet.starts for _ in range(per_base))
    return replace(cfg, fleet=replace(cfg.fleet, starts=starts))


def evaluate_candidate(ctx: SweepContext, cand_id: int, x_m: float, y_m: float) -> dict[str, Any]:
    """The sweep's record of one candidate: its figures, or why no cage exists.

    Returns
    -------
    dict
        ``id``, ``status`` ("cageable" | "no_cage"), ``auvs_needed``,
        ``vehicles_per_base``, ``wall_area_m2``, ``cage_length_m``,
        ``margin_s``, ``design_s``, ``close_s`` (None where no reachable cage
        exists) and ``reason`` (None when cageable). Infeasible searches and
        bad positions are recorded, not raised; any other error is raised
        (the engine retries it).
    """
    record: dict[str, Any] = {
        "id": int(cand_id),
        "status": "no_cage",
        "auvs_needed": None,
        "vehicles_per_base": None,
        "wall_area_m2": None,
        "cage_length_m": None,
        "margin_s": None,
        "design_s": None,
        "close_s": None,
        "reason": None,
    }
    try:
        phase, per_base, why = fewest_auvs(ctx, float(x_m), float(y_m))
    except GeocageError as exc:
        record["reason"] = str(exc)
        return record
    record["vehicles_per_base"] = per_base
    if phase is None or not phase.reachable:
        best = "" if phase is None else f" (the best cage closes {-phase.margin_s:,.0f} s too late)"
        cap = f" with up to {ctx.max_vehicles_per_base} AUVs per base"
        record["reason"] = f"no reachable containing cage{cap}{best}: {why}"
        return record
    record.update(
        status="cageable",
        auvs_needed=len(phase.stations_xyz_m),
        wall_area_m2=float(phase.wall_area_m2),
        cage_length_m=float(phase.cage_length_m),
        margin_s=_finite(phase.margin_s),
        design_s=float(phase.design_s),
        close_s=_finite(phase.close_s),
    )
    return record


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
