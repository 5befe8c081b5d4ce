"""Time-stepped cage-and-capture runs with a moving entity (``geocage simulate``).

A run starts at the first sighting and steps ``simulate.step_s`` seconds up
to ``simulate.duration_s``. Each step the entity moves through water (never
onto land; it escapes when it reaches unknown water or the map frame) and
the vehicles move along their planned routes at ``fleet.speed_m_s`` and hold
at their stations. At every sighting the planner runs the paper's
Algorithm 1 from the vehicles' *current* positions: a reachable capturing
sphere centred on the sighting (in shallow water, where no sphere closes, a
capturing cylinder: :mod:`geocage.capture.cylinder`), else a reachable containing
cage smaller than the current one, else the current cage stays.

Entity models (``simulate.entity_model``)
------------------------------------------
* "random_walk": a correlated random walk (the heading turns by a normal
  angle each step, the cruising speed drifts between 40 % and 100 % of the
  top speed).
* "straight": a straight run for open sea (towards the nearest exit, with
  some scatter), reflecting off land.
* "adversary": knows the plan. While vehicles are in transit it heads along
  the shortest water path for the weakest point of the wall: the station
  whose vehicle is still pending that it can reach with the most time to
  spare (one of the three best, by seed); once every station is held, or
  with no reachable cage, for the nearest exit (map frame or unknown
  water). Against a capturing sphere it runs for the latest-arriving station,
  then straight out from the centre.

The entity's depth wanders between the surface and the seabed; every 3-D
step is at most ``entity.speed_m_s`` times the time step.

Sightings
---------
* The first sighting is where the entity truly starts.
* Every later sighting of the config is a *scheduled observation time*: at
  that time the entity is observed at its **true simulated position**, not at
  the config's lon/lat (which only a plan, not a simulation, can use).
* Opportunistic detections: in a step in which the entity comes within
  ``sensor.range_m`` of a vehicle of the current plan it is seen with
  probability ``simulate.detection_probability``. The planner runs at such a
  sighting at most once per ``REPLAN_COOLDOWN_S``.
* A breach: the wall of a closed containing cage is covered by sensor balls
  without a hole, so an entity that crosses it is sensed there with
  certainty (that is what a closed cage means). The crossing point is a
  sighting, and Algorithm 1 runs from it; if nothing can be planned from
  there the entity has left the cage *seen* and the run ends "escaped".

Guarantees checked at every step (a failure is a ``guarantee_violated``
event and makes the run "escaped"):

* the entity is never ahead of the contaminated-set bound of the first
  sighting (``entity_arrival_s`` is a lower bound);
* when a reachable cage closes the entity is inside it (the smoothed inside
  region of the min cut for a containing cage, the hull of the stations for
  a capturing sphere, the stations' N-gon prism for a cylinder);
* after it closed the entity leaves it only through a sensor ball (for a
  containing cage: the crossing point of the cage line, at the entity's
  depth clamped to the seabed, is within range of a holding vehicle's
  station; for a sphere or a cylinder: the entity is in the shrinking hull
  or sensed; a sphere shrinks towards its centre, a cylinder towards its
  axis with every vehicle holding its depth);
* a claimed capture (the sphere shrunk to the capture radius) has the
  entity within sensor range of a vehicle.

:func:`prepare_simulation` does everything that is the same for every seed
(terrain, the first plan, the fields the adversary follows);
:func:`simulate_prepared` then runs one seed, so a benchmark plans once and
simulates many entities. This module holds those entry points and the
setup; the time loop of one seed (stepping, the guarantee checks,
Algorithm 1 at each sighting) is in :mod:`geocage.simulate.run`, and the
result type, the phase plans and the written files in
:mod:`geocage.simulate.results`.
"""

from __future__ import annotations

import logging

import numpy as np

import geocage.simulate.kernels as sk
from geocage.config import ScenarioConfig
from geocage.plan.planner import prepare_scenario, search_containing_cage
from geocage.plan.replan import cage_of, explain_no_cage
from geocage.reach.fields import entity_arrival_s
from geocage.simulate.results import (
    EVENTS,
    MAX_WRITTEN_STEPS,
    OUTCOMES,
    SimulationResult,
    check_output_free,
    thin_steps,
    write_simulation,
)
from geocage.simulate.run import REPLAN_COOLDOWN_S, Run
from geocage.simulate.setup import SimulationSetup

__all__ = [
    "EVENTS",
    "MAX_WRITTEN_STEPS",
    "OUTCOMES",
    "REPLAN_COOLDOWN_S",
    "SimulationResult",
    "SimulationSetup",
    "check_output_free",
    "prepare_simulation",
    "run_simulation",
    "simulate_prepared",
    "thin_steps",
    "write_simulation",
]

logger = logging.getLogger(__name__)


def prepare_simulation(cfg: ScenarioConfig) -> SimulationSetup:
    """Read the terrain and plan the first containing cage (shared by every seed).

    Raises
    ------
    InputError
        Bad positions or inputs (see :func:`geocage.plan.planner.prepare_scenario`).
    """
    scn = prepare_scenario(cfg)
    first, trace, why = search_containing_cage(scn)
    s0 = scn.sightings[0]
    arrival = entity_arrival_s(
        scn.terrain, (s0.x_m, s0.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread
    )
    cage = cage_of(scn, first, arrival)
    if first is None:
        why = explain_no_cage(scn, arrival, why)
    duration, step = cfg.simulate.duration_s, cfg.simulate.step_s
    scheduled = tuple(
        (t, i)
        for i, s in enumerate(scn.sightings[1:], start=1)
        if 0.0 < (t := (s.time - s0.time).total_seconds()) <= duration
    )
    grid = np.arange(0.0, duration + 1e-9, step)
    times = np.unique(np.concatenate([grid, [duration], [t for t, _ in scheduled]]))
    logger.info(
        "simulation setup: %d steps of %.0f s, first cage %s, %d scheduled sightings",
        times.size,
        step,
        "none" if first is None else ("reachable" if first.reachable else "unreachable"),
        len(scheduled),
    )
    return SimulationSetup(
        cfg, scn, first, cage, trace, why, arrival, sk.WaterMap(scn.terrain), times, scheduled
    )


def run_simulation(cfg: ScenarioConfig, *, seed: int = 0) -> SimulationResult:
    """Simulate one run of the scenario ``cfg`` with the entity's randomness seeded by ``seed``.

    The entity model is ``cfg.simulate.entity_model``; see the module notes
    for sightings, the planner at each sighting and the guarantee checks.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        Bad positions or inputs.

    Examples
    --------
    >>> from geocage.config import load_config  # doctest: +SKIP
    >>> run_simulation(load_config("pipelines/medes.toml"), seed=3).outcome  # doctest: +SKIP
    'contained'
    """
    return simulate_prepared(prepare_simulation(cfg), seed=seed)


def simulate_prepared(
    setup: SimulationSetup, *, seed: int = 0, replan_containing: bool = True
) -> SimulationResult:
    """Run one seed on a prepared scenario (see :func:`prepare_simulation`).

    Parameters
    ----------
    setup : SimulationSetup
    seed : int
        Seeds the entity's motion and the detection draws.
    replan_containing : bool
        If False, later sightings only try a capturing sphere and skip the
        (costly) search for a smaller containing cage.
    """
    return Run(setup, int(seed), replan_containing=replan_containing).run()
