"""Fleet sizing: what would make a containing cage close in time.

:func:`size_fleet` answers, for a scenario, how many AUVs a containing cage
that closes before the entity can reach it needs if every vehicle start
were a base with as many vehicles as needed: the planner's design-time
search (:mod:`geocage.plan.search`) run with each station manned from its
nearest start and no cap from the fleet. When no cage closes in time even
so, time binds: it gives the fleet speed and the earlier deployment that
would close the cage that comes closest, over every cage evaluated. Its
``advice`` is the planner's error and ``summary.json``'s ``advice`` when no
cage is reachable; a sweep over scenarios calls it directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from geocage.plan.search import SIZING_FACTOR, SearchResult, _Cache, _Search

if TYPE_CHECKING:
    from geocage.model import CagePhase, Scenario

__all__ = ["FleetSizing", "size_fleet"]


@dataclass(frozen=True, slots=True)
class FleetSizing:
    """What would make a containing cage close in time (:func:`size_fleet`).

    Attributes
    ----------
    auvs_available : int
        The fleet's vehicles (one per configured start).
    auvs_needed : int or None
        The fewest AUVs of a containing cage that closes in time if every
        start were a base with as many vehicles as needed; None if no cage
        the search evaluated closes in time even so (then the fleet is too
        slow or deploys too late).
    design_s, close_s, wall_area_m2 : float or None
        That cage's design time and closing time (s after the sighting) and wall.
    most_per_start : int or None
        The most of its stations one start serves (its nearest stations).
    speed_needed_m_s : float or None
        The least fleet speed that would close, at the same starts and
        deployment, the cage that comes closest to closing in time.
    deploy_earlier_s : float or None
        How much earlier a deployment would close that cage.
    advice : str
        One line: what binds across the whole search and what would make a cage.
    """

    auvs_available: int
    auvs_needed: int | None
    design_s: float | None
    close_s: float | None
    wall_area_m2: float | None
    most_per_start: int | None
    speed_needed_m_s: float | None
    deploy_earlier_s: float | None
    advice: str


def size_fleet(
    scn: Scenario, *, cache: _Cache | None = None, searched: SearchResult | None = None
) -> FleetSizing:
    """The fewest AUVs that close a containing cage in time, with as many vehicles per start as needed.

    Runs the design-time search of :func:`run_search` with every start a
    base of unlimited vehicles: each station is manned from its nearest
    start, and the station count is not capped by the fleet (walls are
    covered up to :data:`SIZING_FACTOR` times the fleet's vehicles; the
    bracket is narrowed to 5 %). When no cage closes in time even so, the
    binding constraint is time: the result
    gives the fleet speed and the earlier deployment that would close the
    cage that comes closest, over every cage evaluated.

    Parameters
    ----------
    scn : Scenario
        As from :func:`geocage.plan.planner.prepare_scenario`.
    cache : optional
        The cache of an earlier search of the same scenario (its cuts and
        covers are reused).
    searched : SearchResult, optional
        That search: its cages count for the speed and deployment figures.

    Returns
    -------
    FleetSizing
        ``advice`` is the one-line answer (the planner's error and
        ``summary.json``'s ``advice`` when no cage is reachable).

    Examples
    --------
    A sweep over scenarios calls it per scenario::

        sizing = size_fleet(prepare_scenario(load_config("pipelines/kattegat.toml")))
        print(sizing.auvs_needed, sizing.advice)
    """
    cache = cache or _Cache(scn)
    cfg, n = scn.config, len(scn.starts_xyz_m)
    found = _Search(cache, per_base=True).run()
    evals = found.evals + (searched.evals if searched is not None else [])
    speed, earlier = _time_figures(scn, [e.phase for e in evals if e.status == "late"])
    if found.best is not None and found.best.reachable:
        p = found.best
        count = len(p.stations_xyz_m)
        most = int(np.bincount(np.asarray(p.station_vehicle, int)).max()) if count else 0
        if count > n:
            advice = (
                f"no containing cage closes in time with the fleet's {n} AUVs: the fewest that would close "
                f"one are {count} (design time {p.design_s:.0f} s, closing {p.close_s:.0f} s after the "
                f"sighting, up to {most} from one start); add {count - n} vehicles at the starts or use a "
                "longer sensor range"
            )
        else:
            advice = (
                f"no containing cage closes in time with one vehicle per start: {count} AUVs would close one "
                f"(design time {p.design_s:.0f} s, closing {p.close_s:.0f} s after the sighting) with up to "
                f"{most} at one start; put more vehicles at the starts nearest the wall"
            )
        return FleetSizing(n, count, p.design_s, p.close_s, p.wall_area_m2, most, speed, earlier, advice)
    designed = [e for e in evals if e.status != "edge"]
    if not designed:
        edge = next((e.note for e in evals if e.status == "edge"), found.why)
        advice = f"no containing cage can be designed at any design time: {edge}"
    elif speed is None and earlier is None:
        advice = (
            f"no containing cage closes in time, at any fleet size up to {SIZING_FACTOR * n} AUVs: "
            f"{found.why}"
        )
    else:
        parts = []
        if speed is not None:
            parts.append(f"a fleet speed of at least {speed:.2f} m/s (now {cfg.fleet.speed_m_s})")
        if earlier is not None:
            parts.append(f"deploying at least {earlier:.0f} s earlier")
        advice = (
            "no containing cage closes in time even with as many vehicles per start as needed (the fleet "
            f"is too slow for every cage evaluated, up to {SIZING_FACTOR * n} AUVs): "
            + " or ".join(parts)
            + " would close the one that comes closest"
        )
    return FleetSizing(n, None, None, None, None, None, speed, earlier, advice)


def _time_figures(scn: Scenario, late: list[CagePhase]) -> tuple[float | None, float | None]:
    """The least fleet speed and the least earlier deployment that close one of the ``late`` cages."""
    cfg = scn.config
    speeds, earlier = [], []
    for p in late:
        if not len(p.etas_s) or not np.isfinite(p.etas_s).all():
            continue
        short_s = cfg.cage.margin_s - p.margin_s  # how late it closes
        travel_m = float(np.max(p.etas_s)) * cfg.fleet.speed_m_s
        window = p.wall_arrival_s - scn.deploy_s - cfg.cage.margin_s
        if window > 0:
            speeds.append(travel_m / window)
        if short_s <= scn.deploy_s:  # the fleet cannot deploy before the sighting is made
            earlier.append(short_s)
    return (min(speeds) if speeds else None), (min(earlier) if earlier else None)
