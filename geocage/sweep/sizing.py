"""One candidate of a sweep: the fewest AUVs that close a containing cage in time.

The shared part of every candidate's plan -- the terrain, its water graph and
the fleet's arrival field from the bases -- is built once
(:class:`SweepContext`, :func:`prepare_sweep`) and handed to each candidate.
Per candidate only the entity's arrival field from the candidate and the
design-time search remain (:func:`evaluate_candidate`).

:func:`fewest_auvs` is the fleet sizing: every base holds as many vehicles as
a cage could need (a cap per base), so each station is manned from the base
that reaches it first. It runs the planner's own search
(:func:`geocage.plan.run_search`), sharing the fleet's arrival field
through a :class:`geocage.plan.SearchCache`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from geocage.config import ScenarioConfig
from geocage.errors import GeocageError, InputError
from geocage.model import CagePhase, Scenario, Sighting
from geocage.plan import SearchCache, prepare_scenario, run_search
from geocage.reach.fields import entity_arrival_s, fleet_arrival_s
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
    the same cuts and covers.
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
    found = run_search(scn, cache=SearchCache(scn, arrival_s=arrival, fleet_s=ctx.fleet_s), bound=False)
    phase, why = found.best, found.why
    used = 0
    if phase is not None and len(phase.station_vehicle):
        used = int(np.bincount(np.asarray(phase.station_vehicle, int) // per_base).max())
    return phase, used, "found" if phase is not None and phase.reachable else why


def fleet_config(cfg: ScenarioConfig, per_base: int) -> ScenarioConfig:
    """The config with ``per_base`` vehicles at each of its starts (base 0's first, in order)."""
    starts = tuple(p for p in cfg.fleet.starts for _ in range(per_base))
    return replace(cfg, fleet=replace(cfg.fleet, starts=starts))


# a record's figures, None where no reachable cage exists
_FIGURES = (
    "auvs_needed", "vehicles_per_base", "wall_area_m2", "cage_length_m", "margin_s", "design_s", "close_s",
)  # fmt: skip


def empty_record(cand_id: int, status: str, reason: str | None = None) -> dict[str, Any]:
    """A candidate's record with every figure None: ``status`` and ``reason`` say why."""
    return {"id": int(cand_id), "status": status, **dict.fromkeys(_FIGURES), "reason": reason}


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
    record = empty_record(cand_id, "no_cage")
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
