"""Time-stepped cage-and-capture runs with a moving entity (``geocage simulate``).

A run starts at the first sighting and steps ``simulate.step_s`` seconds up
to ``simulate.duration_s``. Each step the entity moves through water (never
onto land; it escapes when it reaches unknown water or the map frame) and
the vehicles move along their planned routes at ``fleet.speed_m_s`` and hold
at their stations. At every sighting the planner runs the paper's
Algorithm 1 from the vehicles' *current* positions: a reachable capturing
sphere centred on the sighting, else a reachable containing cage smaller
than the current one, else the current cage stays.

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
  a capturing sphere);
* after it closed the entity leaves it only through a sensor ball (for a
  containing cage: the crossing point of the cage line, at the entity's
  depth clamped to the seabed, is within range of a holding vehicle's
  station; for a sphere: the entity is in the shrinking hull or sensed);
* a claimed capture (the sphere shrunk to the capture radius) has the
  entity within sensor range of a vehicle.

:func:`prepare_simulation` does everything that is the same for every seed
(terrain, the first plan, the fields the adversary follows);
:func:`simulate_prepared` then runs one seed, so a benchmark plans once and
simulates many entities.
"""

from __future__ import annotations

import json
import logging
import math
import os
import secrets
import shutil
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry import LineString, MultiLineString, Point

from geocage import _simulate_kernels as sk
from geocage.config import ScenarioConfig
from geocage.cut import Cage, solve_cage
from geocage.errors import InfeasibleError, InputError
from geocage.model import Plan, Sighting, Station
from geocage.planner import CagePhase, Scenario, prepare_scenario, search_containing_cage
from geocage.reach import contaminated_mask, entity_arrival_s
from geocage.terrain import Terrain

__all__ = [
    "EVENTS",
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

OUTCOMES = ("captured", "contained", "escaped", "not_containable")
EVENTS = (
    "cage_planned",
    "cage_closed",
    "sighting",
    "capture_planned",
    "shrink_started",
    "captured",
    "escaped",
    "guarantee_violated",
)
REPLAN_COOLDOWN_S = 600.0
MAX_WRITTEN_STEPS = 2000
_RANGE_TOL = 1e-6  # relative slack on sensor-range checks (float error only)


@dataclass(frozen=True, slots=True, eq=False)
class SimulationSetup:
    """What every seed of a scenario shares: the terrain, the first plan and the time grid.

    Attributes
    ----------
    scenario : geocage.planner.Scenario
    first : CagePhase or None
        The smallest reachable containing cage at the first sighting (or the
        best unreachable one, ``reachable`` False; None if none exists).
    first_cage : geocage.cut.Cage or None
        Its min cut (inside region), for the guarantee checks.
    trace, why :
        The planner's search trace and stop reason.
    arrival_s : ndarray
        Entity arrival lower bound from the first sighting (s).
    times_s : ndarray
        Step times, seconds after the first sighting (the scheduled sightings included).
    scheduled : tuple of (float, int)
        (time s, config index) of every later sighting within the duration.
    """

    config: ScenarioConfig
    scenario: Scenario
    first: CagePhase | None
    first_cage: Cage | None
    trace: list[dict[str, Any]]
    why: str
    arrival_s: np.ndarray
    water: sk.WaterMap
    times_s: np.ndarray
    scheduled: tuple[tuple[float, int], ...]
    fields: dict[Any, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, eq=False)
class SimulationResult:
    """One simulated run.

    Attributes
    ----------
    outcome : str
        "captured", "contained", "escaped" or "not_containable" (:data:`OUTCOMES`).
    message : str
        One line saying why.
    seed : int
    events : list of dict
        ``{"t_s", "time", "event", ...}`` in time order (:data:`EVENTS`).
    steps : list of dict
        ``{"t_s", "entity": [lon, lat, depth_m], "vehicles": [[lon, lat, depth_m], ...]}``.
    phases : list of (Plan, Terrain)
        The plan of every planning phase, in order.
    figures : dict
        Figures for the report (none yet).
    summary : dict
        The run's figures (``summary.json``).
    times_s, entity_xyz_m, vehicles_xyz_m : ndarray
        The same track in the work CRS: (n,), (n, 3), (n, vehicles, 3).
    """

    outcome: str
    message: str
    seed: int
    events: list[dict[str, Any]]
    steps: list[dict[str, Any]]
    phases: list[tuple[Plan, Terrain]]
    figures: dict[str, Any]
    summary: dict[str, Any]
    times_s: np.ndarray
    entity_xyz_m: np.ndarray
    vehicles_xyz_m: np.ndarray

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            msg = f"simulation outcome {self.outcome!r}; use one of {OUTCOMES}"
            raise InputError(msg)


def prepare_simulation(cfg: ScenarioConfig) -> SimulationSetup:
    """Read the terrain and plan the first containing cage (shared by every seed).

    Raises
    ------
    InputError
        Bad positions or inputs (see :func:`geocage.planner.prepare_scenario`).
    """
    scn = prepare_scenario(cfg)
    first, trace, why = search_containing_cage(scn)
    s0 = scn.sightings[0]
    arrival = entity_arrival_s(
        scn.terrain, (s0.x_m, s0.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread
    )
    cage = _cage_of(scn, first, arrival)
    if first is None:
        why = _explain_no_cage(scn, arrival, why)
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


def _explain_no_cage(scn: Scenario, arrival_s: np.ndarray, why: str) -> str:
    """Say so when it is the fleet that is too slow: the entity outruns it to the map edge."""
    from geocage.planner import entity_first_region
    from geocage.reach import fleet_arrival_s

    cfg = scn.config
    fleet_s = scn.deploy_s + fleet_arrival_s(scn.terrain, scn.starts_xyz_m, speed_m_s=cfg.fleet.speed_m_s)
    first = entity_first_region(scn, arrival_s, fleet_s)
    edge = scn.terrain.unknown.copy()
    edge[[0, -1], :] = True
    edge[:, [0, -1]] = True
    if not (first & edge & ~scn.terrain.land).any():
        return why
    return (
        f"{why}. The entity ({cfg.entity.speed_m_s} m/s) reaches the map edge or unknown water before any "
        f"vehicle ({cfg.fleet.speed_m_s} m/s, deploying {scn.deploy_s:.0f} s after the sighting) could stand "
        "in its way: the fleet is too slow or starts too far away; a faster fleet, closer starts or an "
        "earlier deployment would make a cage"
    )


def _cage_of(scn: Scenario, phase: CagePhase | None, arrival_s: np.ndarray) -> Cage | None:
    """The min cut behind a containing phase.

    Taken from ``phase.extra["cage"]``, where the planner keeps it. A phase
    without it gets the min cut around the contaminated set at its design
    time; a mismatch with the phase's wall is logged (the guarantee checks
    would then test a different cage).
    """
    if phase is None or phase.cage_type != "containing":
        return None
    cage = phase.extra.get("cage")
    if isinstance(cage, Cage):
        return cage
    mask = contaminated_mask(arrival_s, phase.design_s)
    cage = solve_cage(scn.terrain, mask, neighbourhood=scn.config.cage.neighbourhood)
    if not math.isclose(cage.length_m, phase.cage_length_m, rel_tol=1e-6, abs_tol=1e-3):
        logger.warning(
            "re-solved cage line %.1f m differs from the planned %.1f m", cage.length_m, phase.cage_length_m
        )
    return cage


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
    return _Run(setup, int(seed), replan_containing=replan_containing).run()


# --------------------------------------------------------------------------- the active cage


@dataclass(slots=True, eq=False)
class _Active:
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
    radius0_m: float = 0.0
    capture_radius_m: float = 0.0
    ttc_s: float = 0.0
    claimed: bool = False

    def radius_at(self, t_s: float, fleet_speed_m_s: float) -> float:
        """Station radius of a capturing sphere at ``t_s`` (shrinks after closing)."""
        shrink = max(0.0, t_s - self.close_s) * fleet_speed_m_s
        return max(self.radius0_m - shrink, self.capture_radius_m)


class _Run:
    """One seeded run: the time loop, the checks and Algorithm 1 at each sighting."""

    def __init__(self, setup: SimulationSetup, seed: int, *, replan_containing: bool) -> None:
        self.s = setup
        self.cfg = setup.config
        self.seed = seed
        self.replan_containing = replan_containing
        self.rng = np.random.default_rng(seed)
        times = setup.times_s
        starts = setup.scenario.starts_xyz_m
        self.ent = np.zeros((times.size, 3))
        self.veh = np.repeat(starts[None, :, :], times.size, axis=0).astype(float)
        self.events: list[dict[str, Any]] = []
        self.phases: list[tuple[Plan, Terrain]] = []
        self.active: _Active | None = None
        self.ever_reachable = False
        self.outcome: str | None = None
        self.message = ""
        self.last_plan_s = -math.inf
        self.scheduled = dict(setup.scheduled)
        s0 = setup.scenario.sightings[0]
        self.t0 = s0.time
        self.ent[0] = (s0.x_m, s0.y_m, s0.depth_m)
        self.state = sk.EntityState(self.ent[0].copy(), _initial_heading(setup, self.rng, s0))
        self.target: tuple[str, int] | None = None
        self.r_s = self.cfg.sensor.range_m

    # ----------------------------------------------------------------- loop

    def run(self) -> SimulationResult:
        s0 = self.s.scenario.sightings[0]
        self._event(0.0, "sighting", source="first", index=0, xyz=self.ent[0])
        self._adopt_first()
        last = 0
        for i in range(1, self.s.times_s.size):
            last = i
            self._step(i)
            if self.outcome is not None:
                break
        if self.outcome is None:
            self._finish(last)
        logger.info("simulation seed %d (%s): %s", self.seed, s0.time.isoformat(), self.outcome)
        return self._result(last)

    def _step(self, i: int) -> None:
        t = float(self.s.times_s[i])
        p0 = self.ent[i - 1].copy()
        self._move_entity(i, t, float(t - self.s.times_s[i - 1]))
        p1 = self.state.xyz.copy()
        self.ent[i] = p1
        if not self._check_bound(t, p1):
            return
        a = self.active
        if a is not None and a.reachable and not a.closed and t >= a.close_s:
            self._close(i, t, p0)
            if self.outcome is not None:
                return
        if a is not None and a.reachable and a.closed:
            if a.kind == "containing":
                self._check_containing(i, t, p0, p1)
            else:
                self._check_sphere(i, t, p0, p1)
            if self.outcome is not None or self.active is not a:
                return
        if self._check_escape(t, p1):
            return
        self._sightings(i, t, p0, p1)

    def _finish(self, last: int) -> None:
        a = self.active
        t = float(self.s.times_s[last])
        if a is not None and a.reachable:
            state = "closed" if a.closed else f"closing at {a.close_s:.0f} s, after the run ends"
            self._end("contained", f"the entity is inside a reachable {a.kind} cage ({state}) at {t:.0f} s")
        else:
            self._end("not_containable", self._not_containable_reason())

    def _not_containable_reason(self) -> str:
        first = self.s.first
        if first is None:
            return f"no containing cage can be designed: {self.s.why}"
        advice = _advice(self.s, first)
        return f"no reachable cage at any sighting: {advice}"

    def _end(self, outcome: str, message: str) -> None:
        self.outcome = outcome
        self.message = message

    # ----------------------------------------------------------------- events

    def _event(self, t_s: float, name: str, **details: Any) -> None:
        ev: dict[str, Any] = {"t_s": round(float(t_s), 3), "time": _iso(self.t0, t_s), "event": name}
        xyz = details.pop("xyz", None)
        if xyz is not None:
            ev.update(self._lonlat_point(xyz))
        ev.update({k: _json_value(v) for k, v in details.items()})
        self.events.append(ev)

    def _lonlat_point(self, xyz: np.ndarray) -> dict[str, float]:
        if "to_lonlat" not in self.s.fields:
            self.s.fields["to_lonlat"] = _to_lonlat(self.s.scenario.terrain)
        lon, lat = self.s.fields["to_lonlat"].transform(float(xyz[0]), float(xyz[1]))
        return {"lon": round(lon, 7), "lat": round(lat, 7), "depth_m": round(float(xyz[2]), 2)}

    def _violate(self, t_s: float, check: str, detail: str, xyz: np.ndarray) -> None:
        self._event(t_s, "guarantee_violated", check=check, detail=detail, xyz=xyz)
        self._event(t_s, "escaped", reason=f"guarantee violated ({check})", xyz=xyz)
        self._end("escaped", f"guarantee violated at {t_s:.0f} s: {check}: {detail}")

    # ----------------------------------------------------------------- adopting a plan

    def _adopt_first(self) -> None:
        first = self.s.first
        if first is None:
            return
        cfg = self.cfg
        a = self._adopt(0, first, kind="containing", depart_s=self.s.scenario.deploy_s, planned_s=0.0)
        if self.s.first_cage is not None:
            _set_region(a, self.s.first_cage, self.s.scenario.terrain)
        self._record_plan(a, self.s.scenario.sightings[0], "first", search=(self.s.trace, self.s.why))
        self._event(
            0.0,
            "cage_planned",
            phase=a.index,
            cage_type="containing",
            reachable=a.reachable,
            stations=len(first.stations_xyz_m),
            close_t_s=a.close_s,
            margin_s=first.margin_s,
            wall_area_m2=first.wall_area_m2,
            message="" if a.reachable else _advice(self.s, first),
        )
        if not a.reachable:
            logger.info("first cage is not reachable (margin %.0f s, %s)", first.margin_s, cfg.name)

    def _adopt(self, i: int, phase: CagePhase, *, kind: str, depart_s: float, planned_s: float) -> _Active:
        """Send the vehicles of ``phase`` along its transits from step ``i``; the others hold."""
        times = self.s.times_s
        v_p = self.cfg.fleet.speed_m_s
        n = len(phase.stations_xyz_m)
        arrive = np.zeros(n)
        used = set()
        for j, tr in enumerate(phase.transits):
            v = int(phase.station_vehicle[j])
            knot_t, knot_xyz = sk.route_knots(tr.path_xyz_m, depart_s, v_p)
            self.veh[i:, v] = sk.track_positions(knot_t, knot_xyz, times[i:])
            arrive[j] = knot_t[-1]
            used.add(v)
        for v in range(self.veh.shape[1]):
            if v not in used:
                self.veh[i + 1 :, v] = self.veh[i, v]
        close = max(float(arrive.max()) if n else depart_s, depart_s)
        a = _Active(
            kind=kind,
            phase=phase,
            index=len(self.phases) + 1,
            reachable=bool(phase.reachable),
            planned_s=planned_s,
            close_s=close,
            sensors_xyz=np.asarray(phase.stations_xyz_m, float),
            station_vehicle=np.asarray(phase.station_vehicle, int),
            arrive_s=arrive,
        )
        self.active = a
        self.target = None
        self.ever_reachable |= a.reachable
        return a

    def _record_plan(self, a: _Active, sighting: Sighting, source: str, *, search=None) -> None:
        plan = _phase_plan(self.s, a, sighting, source, self.t0, search=search)
        self.phases.append((plan, self.s.scenario.terrain))

    # ----------------------------------------------------------------- the entity

    def _move_entity(self, i: int, t: float, dt: float) -> None:
        step_m = self.cfg.entity.speed_m_s * dt
        model = self.cfg.simulate.entity_model
        if model != "adversary":
            sk.move_entity(self.s.water, self.state, self.rng, step_m, model)
            return
        fld, heading = self._adversary_goal(t)
        sk.move_entity(
            self.s.water, self.state, self.rng, step_m, "steer", goal_heading_rad=heading, field=fld
        )

    def _adversary_goal(self, t: float) -> tuple[np.ndarray | None, float | None]:
        """The adversary's way out: the weakest open hole of the cage, else the nearest exit."""
        a = self.active
        pos = self.state.xyz
        if a is None or not a.reachable:
            return _exit_field(self.s), None
        open_ = np.flatnonzero(a.arrive_s > t)
        if a.kind == "capturing":
            if not a.closed and open_.size:
                j = open_[np.argmax(self._slack(a, open_, t))]
                d = a.sensors_xyz[j, :2] - pos[:2]
                return None, math.atan2(d[1], d[0])
            d = pos[:2] - a.centre[:2]
            return None, (math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-6 else self.rng.uniform(0, 2 * math.pi))
        if self.target is None or self.target[1] not in open_:
            if not open_.size:
                return _exit_field(self.s), None
            slack = self._slack(a, open_, t)
            best = open_[np.argsort(-slack)][: min(3, open_.size)]
            self.target = ("hole", int(best[self.rng.integers(best.size)]))
        j = self.target[1]
        cell = self.s.water.flat(a.sensors_xyz[j, 0], a.sensors_xyz[j, 1])
        if cell < 0 or cell == self.s.water.flat(pos[0], pos[1]):
            return _exit_field(self.s), None
        return _hole_field(self.s, cell), None

    def _slack(self, a: _Active, idx: np.ndarray, t: float) -> np.ndarray:
        dist = np.linalg.norm(a.sensors_xyz[idx, :2] - self.state.xyz[None, :2], axis=1)
        return a.arrive_s[idx] - t - dist / self.cfg.entity.speed_m_s

    # ----------------------------------------------------------------- checks

    def _check_bound(self, t: float, p: np.ndarray) -> bool:
        """The entity is never ahead of the first sighting's contaminated-set bound."""
        f = self.s.water.flat(p[0], p[1])
        if f < 0:
            return True
        bound = float(self.s.arrival_s.flat[f])
        if bound <= t * (1 + 1e-9) + 1e-6:
            return True
        self._violate(t, "contaminated_bound", f"entity in a cell it cannot reach before {bound:.0f} s", p)
        return False

    def _close(self, i: int, t: float, p0: np.ndarray) -> None:
        """The last vehicle of a reachable cage arrives: the entity must be inside."""
        a = self.active
        a.closed = True
        if a.kind == "containing":
            inside = self._inside_containing(p0)
        else:  # inside the hull, or already within a sensor ball (then captured this step)
            near = np.linalg.norm(a.sensors_xyz - p0[None, :], axis=1).min(initial=math.inf)
            inside = self._inside_sphere(p0, a.radius0_m) or near <= self.r_s * (1 + _RANGE_TOL)
        self._event(a.close_s, "cage_closed", phase=a.index, cage_type=a.kind, stations=len(a.sensors_xyz))
        if not inside:
            self._violate(
                a.close_s, "inside_at_close", f"the entity is outside the {a.kind} cage it closed", p0
            )
            return
        if a.kind == "capturing":
            self._event(
                a.close_s, "shrink_started", phase=a.index, radius_m=a.radius0_m, time_to_capture_s=a.ttc_s
            )

    def _inside_containing(self, p: np.ndarray) -> bool:
        return bool(shapely.contains_xy(self.active.region, float(p[0]), float(p[1])))

    def _inside_sphere(self, p: np.ndarray, radius_m: float) -> bool:
        a = self.active
        rel = np.array([p[0] - a.centre[0], p[1] - a.centre[1], a.centre[2] - p[2]])
        return bool(np.all(a.hull[:, :3] @ rel + a.hull[:, 3] * radius_m <= 1e-9 * radius_m))

    def _check_containing(self, i: int, t: float, p0: np.ndarray, p1: np.ndarray) -> None:
        """After closing, the entity leaves a containing cage only through a sensor ball."""
        if self._inside_containing(p1):
            return
        a = self.active
        q, frac = _crossing(a, p0, p1)
        seabed = float(self.s.scenario.terrain.depth_at(q[0], q[1])[0])
        if math.isfinite(seabed):
            q[2] = min(max(q[2], 0.0), seabed)
        dist = np.linalg.norm(a.sensors_xyz - q[None, :], axis=1)
        j = int(np.argmin(dist))
        if dist[j] > self.r_s * (1 + _RANGE_TOL) + 1e-6:
            detail = f"crossed the cage line {dist[j]:.1f} m from the nearest station (range {self.r_s} m)"
            self._violate(t, "left_cage_unseen", detail, q)
            return
        tau = float(self.s.times_s[i - 1] + frac * (t - self.s.times_s[i - 1]))
        v = int(a.station_vehicle[j]) + 1
        ev = self._sighting_event(tau, "breach", q, auv_id=v, distance_m=float(dist[j]))
        ev["decision"] = self._algorithm1(i, tau, q, "breach")
        if self.active is a:
            reason = (
                "crossed the closed containing cage (seen at the wall) and no cage is reachable from there"
            )
            self._event(tau, "escaped", reason=reason, xyz=q)
            self._end("escaped", f"{reason} at {tau:.0f} s")

    def _check_sphere(self, i: int, t: float, p0: np.ndarray, p1: np.ndarray, substeps: int = 8) -> None:
        """In a closed sphere the entity is sensed or stays in the shrinking hull."""
        a = self.active
        v_p = self.cfg.fleet.speed_m_s
        t_prev = float(self.s.times_s[i - 1])
        for k in range(1, substeps + 1):
            f = k / substeps
            tau, e = t_prev + f * (t - t_prev), p0 + f * (p1 - p0)
            if tau < a.close_s:
                continue
            radius = a.radius_at(tau, v_p)
            sensors = a.centre + (radius / a.radius0_m) * (a.sensors_xyz - a.centre)
            dist = np.linalg.norm(sensors - e[None, :], axis=1)
            j = int(np.argmin(dist))
            if dist[j] <= self.r_s * (1 + _RANGE_TOL):
                v = int(a.station_vehicle[j]) + 1
                self._event(tau, "captured", phase=a.index, auv_id=v, distance_m=float(dist[j]), xyz=e)
                self._end(
                    "captured", f"sensed by AUV {v} at {dist[j]:.1f} m, {tau:.0f} s after the first sighting"
                )
                return
            if not self._inside_sphere(e, radius):
                self._violate(
                    tau, "left_sphere_unseen", f"outside the hull at radius {radius:.1f} m, unsensed", e
                )
                return
        if t >= a.close_s + a.ttc_s:
            detail = f"capture radius {a.capture_radius_m:.1f} m reached with the entity out of range"
            self._violate(t, "capture_claim", detail, p1)

    def _check_escape(self, t: float, p: np.ndarray) -> bool:
        why = self.s.water.escaped(p[0], p[1])
        if why is None:
            return False
        a = self.active
        if a is not None and a.reachable:
            self._violate(t, "escaped_before_close", f"reached {why} while the reachable cage was closing", p)
            return True
        self._event(t, "escaped", reason=f"reached {why}", xyz=p)
        outcome = "escaped" if self.ever_reachable else "not_containable"
        self._end(outcome, f"the entity reached {why} at {t:.0f} s; " + self._not_containable_reason())
        return True

    # ----------------------------------------------------------------- sightings and Algorithm 1

    def _sighting_event(self, t_s: float, source: str, xyz: np.ndarray, **details: Any) -> dict[str, Any]:
        self._event(t_s, "sighting", source=source, xyz=xyz, **details)
        return self.events[-1]

    def _sightings(self, i: int, t: float, p0: np.ndarray, p1: np.ndarray) -> None:
        if t in self.scheduled:
            ev = self._sighting_event(t, "scheduled", p1, index=self.scheduled[t])
            ev["decision"] = self._algorithm1(i, t, p1, "scheduled")
            return
        a = self.active
        p = self.cfg.simulate.detection_probability
        if a is None or p <= 0 or not len(a.sensors_xyz) or (a.kind == "capturing" and a.reachable):
            return
        sensors = np.where((a.arrive_s <= t)[:, None], a.sensors_xyz, self.veh[i, a.station_vehicle])
        dist = sk.segment_point_distance(p0, p1, sensors)
        j = int(np.argmin(dist))
        if dist[j] > self.r_s or self.rng.random() >= p:
            return
        ev = self._sighting_event(t, "detection", p1, auv_id=int(a.station_vehicle[j]) + 1)
        if t - self.last_plan_s >= REPLAN_COOLDOWN_S:
            ev["decision"] = self._algorithm1(i, t, p1, "detection")
        else:
            ev["decision"] = f"keep (planned less than {REPLAN_COOLDOWN_S:.0f} s ago)"

    def _algorithm1(self, i: int, t_sight: float, q: np.ndarray, source: str) -> str:
        """Algorithm 1 at a sighting: capture if reachable, else a smaller containing cage, else keep."""
        a = self.active
        self.last_plan_s = float(self.s.times_s[i])
        if a is not None and a.kind == "capturing" and a.reachable:
            return "keep (capture in progress)"
        depart = float(self.s.times_s[i])
        veh_now = self.veh[i].copy()
        number = sum(1 for ev in self.events if ev["event"] == "sighting") - 1
        sighting = Sighting(
            float(q[0]), float(q[1]), float(q[2]), self.t0 + timedelta(seconds=t_sight), number
        )
        cap = _plan_capture(self.s, sighting, t_sight, depart, veh_now)
        if cap is not None and cap[0].reachable:
            self._adopt_capture(i, cap, t_sight, depart, sighting, source)
            return "capture"
        within = (
            a if (a is not None and a.reachable and a.kind == "containing" and source != "breach") else None
        )
        if self.replan_containing:
            found = _plan_containing(self.s, sighting, t_sight, depart, veh_now, within)
            if found is not None:
                self._adopt_containing(i, found, t_sight, depart, sighting, source)
                return "contain"
        margin = None if cap is None else cap[0].extra.get("margin_m")
        return "keep" if margin is None else f"keep (best capture margin {margin:.0f} m)"

    def _adopt_capture(
        self, i: int, cap, t_sight: float, depart: float, sighting: Sighting, source: str
    ) -> None:
        phase, centre, hull, sphere = cap
        a = self._adopt(i, phase, kind="capturing", depart_s=depart, planned_s=t_sight)
        a.centre, a.hull = centre, hull
        a.radius0_m = sphere.radius_m
        a.capture_radius_m = float(phase.extra["capture_radius_m"])
        a.ttc_s = float(phase.extra["time_to_capture_s"])
        times = self.s.times_s
        k = int(np.searchsorted(times, a.close_s))
        if k < times.size:
            scale = np.array([a.radius_at(t, self.cfg.fleet.speed_m_s) for t in times[k:]]) / a.radius0_m
            for j, v in enumerate(a.station_vehicle):
                self.veh[k:, v] = a.centre + scale[:, None] * (a.sensors_xyz[j] - a.centre)
        self._record_plan(a, sighting, source)
        self._event(
            t_sight,
            "capture_planned",
            phase=a.index,
            cage_type="capturing",
            reachable=True,
            auvs=len(a.sensors_xyz),
            radius_m=a.radius0_m,
            close_t_s=a.close_s,
            margin_m=phase.extra.get("margin_m"),
            time_to_capture_s=a.ttc_s,
            source=source,
        )

    def _adopt_containing(
        self, i: int, found, t_sight: float, depart: float, sighting: Sighting, source: str
    ) -> None:
        phase, cage, volume, sub = found
        a = self._adopt(i, phase, kind="containing", depart_s=depart, planned_s=t_sight)
        _set_region(a, cage, sub)
        a.volume_m3 = volume
        self._record_plan(a, sighting, source)
        self._event(
            t_sight,
            "cage_planned",
            phase=a.index,
            cage_type="containing",
            reachable=True,
            stations=len(phase.stations_xyz_m),
            close_t_s=a.close_s,
            margin_s=phase.margin_s,
            wall_area_m2=phase.wall_area_m2,
            source=source,
        )

    # ----------------------------------------------------------------- result

    def _result(self, last: int) -> SimulationResult:
        n = last + 1
        times, ent, veh = self.s.times_s[:n].copy(), self.ent[:n].copy(), self.veh[:n].copy()
        steps = _lonlat_steps(self.s.scenario.terrain, times, ent, veh)
        summary = _run_summary(self, times)
        return SimulationResult(
            outcome=self.outcome,
            message=self.message,
            seed=self.seed,
            events=self.events,
            steps=steps,
            phases=self.phases,
            figures={},
            summary=summary,
            times_s=times,
            entity_xyz_m=ent,
            vehicles_xyz_m=veh,
        )


# --------------------------------------------------------------------------- geometry helpers


def _initial_heading(setup: SimulationSetup, rng: np.random.Generator, s0: Sighting) -> float:
    """Random for the random walk; towards the nearest open-sea exit (with scatter) for a straight run."""
    if setup.config.simulate.entity_model != "straight":
        return float(rng.uniform(0.0, 2.0 * math.pi))
    exits = np.flatnonzero(_exit_mask(setup.water).ravel())
    if exits.size == 0:
        return float(rng.uniform(0.0, 2.0 * math.pi))
    r, c = np.divmod(exits, setup.water.cols)
    x = setup.water.x0 + (c + 0.5) * setup.water.cell_m
    y = setup.water.y0 - (r + 0.5) * setup.water.cell_m
    k = int(np.argmin(np.hypot(x - s0.x_m, y - s0.y_m)))
    return math.atan2(y[k] - s0.y_m, x[k] - s0.x_m) + float(rng.normal(0.0, 0.35))


def _exit_mask(wm: sk.WaterMap) -> np.ndarray:
    """Where the entity escapes: unknown water and the free cells of the map frame."""
    mask = wm.unknown.copy()
    frame = np.zeros_like(mask)
    frame[[0, -1], :] = True
    frame[:, [0, -1]] = True
    return mask | (frame & wm.passable)


def _exit_field(setup: SimulationSetup) -> np.ndarray:
    if "exit" not in setup.fields:
        setup.fields["exit"] = sk.next_hop_field(setup.water, _exit_mask(setup.water))
    return setup.fields["exit"]


def _hole_field(setup: SimulationSetup, cell: int) -> np.ndarray:
    key = ("hole", cell)
    if key not in setup.fields:
        target = np.zeros(setup.water.rows * setup.water.cols, dtype=bool)
        target[cell] = True
        setup.fields[key] = sk.next_hop_field(setup.water, target.reshape(setup.water.rows, setup.water.cols))
    return setup.fields[key]


def _set_region(a: _Active, cage: Cage, terrain: Terrain) -> None:
    """Inside test of a containing cage: its smoothed inside region (everything, for a closed basin)."""
    if cage.closed_basin or cage.region.is_empty:
        a.region = shapely.box(*terrain.bounds).buffer(1e9)
    else:
        a.region = cage.region
    shapely.prepare(a.region)
    a.lines = cage.lines
    cell_m2 = terrain.cell_size_m**2
    a.volume_m3 = float(np.nansum(np.where(cage.inside & terrain.water, terrain.depth_m, 0.0)) * cell_m2)


def _crossing(a: _Active, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, float]:
    """First point where the step p0-p1 crosses the cage line (x, y, interpolated depth) and its fraction."""
    seg = LineString([tuple(p0[:2]), tuple(p1[:2])])
    pts = np.zeros((0, 2))
    for geom in (a.lines, a.region.boundary):
        if geom is not None and not geom.is_empty and seg.length > 0:
            pts = shapely.get_coordinates(seg.intersection(geom))
            if len(pts):
                break
    if not len(pts):
        return p1.copy(), 1.0
    along = np.array([seg.project(Point(*xy)) for xy in pts])
    k = int(np.argmin(along))
    frac = float(along[k] / seg.length)
    return np.array([pts[k, 0], pts[k, 1], p0[2] + frac * (p1[2] - p0[2])]), frac


# --------------------------------------------------------------------------- planning from a later sighting

_CAPTURE_COUNTS = (4, 5, 6, 8, 10, 12, 14, 16, 20, 24, 32, 48, 64)
_SHRINK_CHECKS = 4


def _sphere_for(setup: SimulationSetup, n: int):
    from geocage.sphere import capture_sphere

    key = ("sphere", n)
    if key not in setup.fields:
        cap = setup.config.capture
        setup.fields[key] = capture_sphere(n, setup.config.sensor.range_m, points=cap.points, rule=cap.rule)
    return setup.fields[key]


def _sphere_centre(terrain: Terrain, s: Sighting) -> tuple[tuple[float, float, float] | None, float]:
    """Centre for a sphere at a sighting: its depth moved just inside the water column if needed."""
    seabed = float(terrain.depth_at(s.x_m, s.y_m)[0])
    if not (math.isfinite(seabed) and seabed > 0):
        return None, 0.0
    eps = min(0.5, seabed / 4.0)
    depth = min(max(s.depth_m, eps), seabed - eps)
    return (s.x_m, s.y_m, depth), abs(depth - s.depth_m)


def _capture_etas(setup: SimulationSetup, veh: np.ndarray, targets: np.ndarray, *, routed: bool):
    """(eta (V, k), paths[v][j]): straight lines through known water, or routes on a window."""
    v_p = setup.config.fleet.speed_m_s
    eta = np.full((len(veh), len(targets)), np.inf)
    paths: dict[tuple[int, int], np.ndarray] = {}
    if not routed:
        for v, p in enumerate(veh):
            for j, q in enumerate(targets):
                if setup.water.clear_known(p[:2], q[:2]):
                    eta[v, j] = float(np.linalg.norm(q - p)) / v_p
                    paths[v, j] = np.vstack([p, q])
        return eta, paths
    from geocage.reach import transit_routes

    terrain = setup.scenario.terrain
    pts = np.vstack([veh, targets])
    (r0, c0), (r1, c1) = (
        terrain.rowcol(pts[:, 0].min(), pts[:, 1].max()),
        terrain.rowcol(pts[:, 0].max(), pts[:, 1].min()),
    )
    pad = 10
    sub = sk.crop_terrain(terrain, (r0 - pad, r1 + pad + 1), (c0 - pad, c1 + pad + 1))
    try:
        routes = transit_routes(sub, veh, targets, speed_m_s=v_p, allow_unreachable=True)
    except (InputError, InfeasibleError):
        return eta, paths
    for v in range(len(veh)):
        for j in range(len(targets)):
            if np.isfinite(routes.eta_s[v, j]):
                eta[v, j] = routes.eta_s[v, j]
                paths[v, j] = routes.path_xyz_m(v, j)
    return eta, paths


def _capture_candidate(
    setup: SimulationSetup, n: int, centre, shift_m: float, t_sight: float, depart: float, veh
):
    """Place, route, assign and time an n-vehicle sphere; None if it cannot be built."""
    from geocage.assign import assign_vehicles
    from geocage.sphere import check_capture_timing, place_sphere

    cfg = setup.config
    sph = _sphere_for(setup, n)
    try:
        placed = place_sphere(sph, centre, setup.scenario.terrain)
    except (InfeasibleError, InputError):
        return None
    targets = np.asarray(placed.stations_xyd_m, float)
    if not 0 < len(targets) <= len(veh):
        return None

    def timed(eta: np.ndarray):
        try:
            asg = assign_vehicles(eta)
        except InfeasibleError:
            return None, None
        timing = check_capture_timing(
            sph,
            entity_speed_m_s=cfg.entity.speed_m_s,
            close_after_s=depart - t_sight + asg.bottleneck_eta_s,
            fleet_speed_m_s=cfg.fleet.speed_m_s,
            position_error_m=shift_m + cfg.cage.margin_s * cfg.entity.speed_m_s,
        )
        return asg, timing

    # straight lines ignoring land are a lower bound: if even they are late, no route helps
    _asg, bound = timed(np.linalg.norm(veh[:, None, :] - targets[None, :, :], axis=2) / cfg.fleet.speed_m_s)
    if bound is None or not bound.closes_in_time:
        return None if bound is None else (bound, sph, placed, None, None, None)
    best = (bound, sph, placed, None, None, None)
    for routed in (False, True):
        eta, paths = _capture_etas(setup, veh, targets, routed=routed)
        asg, timing = timed(eta)
        if asg is None:
            continue
        best = (timing, sph, placed, asg, eta, paths)
        if timing.closes_in_time:
            break
    return best


def _capture_radius_m(sph, placed) -> float:
    """Radius at which the shrinking sphere has sensed all of its inside.

    With every station in water that is ``sph.capture_radius_m`` (r_s: the
    hull then lies in the union of the balls). When stations were dropped
    (above the surface, in the seabed or on land) that argument needs the
    dropped balls too, and a water point near them can be slightly beyond r_s
    from every kept station (seen on Kattegat: the centre 2.5 m above the
    stations' plane at R = r_s). Then the shrink goes on to r_s / 2, where
    every point of the hull is within 2 R <= r_s of each kept station.
    """
    if len(placed.kept) == sph.auvs:
        return float(sph.capture_radius_m)
    return min(float(sph.capture_radius_m), 0.5 * float(sph.sensor_range_m))


def _shrink_keeps_cage(setup: SimulationSetup, sph, centre, placed) -> bool:
    """The kept stations still close the cage at smaller radii of the shrink."""
    from geocage.sphere import place_sphere

    kept = set(placed.kept.tolist())
    for radius in np.linspace(sph.radius_m, _capture_radius_m(sph, placed), _SHRINK_CHECKS + 1)[1:]:
        try:
            p = place_sphere(sph, centre, setup.scenario.terrain, radius_m=float(radius))
        except (InfeasibleError, InputError):
            return False
        if not set(p.kept.tolist()) <= kept:
            return False
    return True


def _plan_capture(setup: SimulationSetup, sighting: Sighting, t_sight: float, depart: float, veh: np.ndarray):
    """A capturing sphere centred on the sighting, vehicles from their current positions.

    Tries N = 4 ... fleet size (:data:`_CAPTURE_COUNTS`), fits each sphere into
    the terrain (:func:`geocage.sphere.place_sphere`, stations in water only),
    assigns the vehicles by bottleneck ETA (straight lines through known
    water, else routes) and keeps the reachable sphere with the largest
    margin whose shrink stays hole-free. Returns (CagePhase, centre (3,),
    unit-hull planes, CaptureSphere), the phase's ``reachable`` False if none
    closes in time, or None if no sphere can be placed at all.
    """
    from scipy.spatial import ConvexHull

    centre, shift = _sphere_centre(setup.scenario.terrain, sighting)
    if centre is None:
        return None
    cands = []
    for n in (k for k in _CAPTURE_COUNTS if k <= len(veh)):
        c = _capture_candidate(setup, n, centre, shift, t_sight, depart, veh)
        if c is not None:
            cands.append(c)
    if not cands:
        return None
    cands.sort(key=lambda c: -c[0].margin_m)
    chosen = next(
        (
            c
            for c in cands
            if c[0].closes_in_time and c[3] is not None and _shrink_keeps_cage(setup, c[1], centre, c[2])
        ),
        None,
    )
    timing, sph, placed, asg, eta, paths = chosen if chosen is not None else cands[0]
    phase = _capture_phase(
        setup, chosen is not None, timing, sph, placed, asg, eta, paths, centre, t_sight, depart
    )
    hull = ConvexHull(np.asarray(sph.unit_points)).equations
    return phase, np.asarray(centre, float), hull, sph


def _capture_phase(
    setup, reachable, timing, sph, placed, asg, eta, paths, centre, t_sight, depart
) -> CagePhase:
    from geocage.model import Sphere, Transit

    cfg = setup.config
    stations = np.asarray(placed.stations_xyd_m, float)
    n = len(stations)
    if asg is None:  # not reachable: no routes worth keeping
        sv, etas, transits = np.arange(n), np.full(n, np.inf), ()
        close = math.inf
    else:
        sv = np.asarray(asg.station_vehicle, int)
        etas = np.array([eta[v, j] for j, v in enumerate(sv)])
        transits = tuple(
            Transit(int(v) + 1, paths[int(v), j], float(etas[j] * cfg.fleet.speed_m_s), float(etas[j]))
            for j, v in enumerate(sv)
        )
        close = depart + float(asg.bottleneck_eta_s)
    capture_radius = _capture_radius_m(sph, placed)
    ttc = max(sph.radius_m - capture_radius, 0.0) / cfg.fleet.speed_m_s
    model_sphere = Sphere(centre[0], centre[1], centre[2], sph.radius_m, ttc)
    reach_m = cfg.entity.speed_m_s * (close - t_sight) if math.isfinite(close) else sph.radius_m
    return CagePhase(
        "capturing",
        t_sight,
        MultiLineString([model_sphere.equator_xy_m()]),
        0.0,
        2.0 * math.pi * sph.radius_m,
        stations,
        stations.copy(),
        sv,
        etas,
        transits,
        close,
        math.inf,
        timing.margin_m / cfg.entity.speed_m_s,
        bool(reachable),
        Point(centre[0], centre[1]).buffer(max(reach_m, 1e-3)),
        sphere=model_sphere,
        extra={
            "margin_m": float(timing.margin_m),
            "auvs": int(sph.auvs),
            "stations_in_water": n,
            "radius_m": float(sph.radius_m),
            "enclosed_radius_m": float(sph.enclosed_radius_m),
            "close_after_sighting_s": float(close - t_sight) if math.isfinite(close) else None,
            "capture_radius_m": capture_radius,
            "time_to_capture_s": ttc,
        },
    )


def _window(setup: SimulationSetup, s: Sighting, veh: np.ndarray, within: _Active | None):
    """Rows and columns of the terrain window a containing cage from ``s`` is searched in.

    With vehicles at most D from the sighting, a cage closes after about
    ``(D + ρ) / v_p`` and must then hold radius ``ρ = v_e (D + ρ) / v_p``; the
    window is three times that plus two sensor ranges. Its frame is an
    escape for the entity, so a cage found in it is a true cage. A smaller
    cage than ``within`` lies inside that cage's inside region.
    """
    cfg, terrain = setup.config, setup.scenario.terrain
    v_e, v_p = cfg.entity.speed_m_s, cfg.fleet.speed_m_s
    d = float(np.max(np.hypot(veh[:, 0] - s.x_m, veh[:, 1] - s.y_m)))
    rho = v_e * d / max(v_p - v_e, 0.1 * v_p)
    half = math.ceil((3.0 * rho + 2.0 * cfg.sensor.range_m) / terrain.cell_size_m) + 10
    r, c = terrain.rowcol(s.x_m, s.y_m)
    rows, cols = [r - half, r + half + 1], [c - half, c + half + 1]
    if within is not None and within.region is not None:
        left, bottom, right, top = within.region.bounds
        (rt, cl), (rb, cr) = terrain.rowcol(left, top), terrain.rowcol(right, bottom)
        rows = [max(rows[0], rt - 3), min(rows[1], rb + 4)]
        cols = [max(cols[0], cl - 3), min(cols[1], cr + 4)]
    return tuple(rows), tuple(cols)


def _plan_containing(setup: SimulationSetup, s: Sighting, t_sight: float, depart: float, veh, within):
    """The smallest reachable containing cage from a later sighting, vehicles where they are now.

    Runs the planner's design-time search (:func:`geocage.planner.search_containing_cage`)
    on a window of the terrain (:func:`_window`) with the vehicles inside it.
    Returns (CagePhase in run time with fleet-wide vehicle indices, Cage,
    inside water volume m3, window terrain), or None if no reachable cage
    smaller than ``within`` exists.
    """
    from dataclasses import replace

    from geocage.model import Transit

    cfg = setup.config
    rows, cols = _window(setup, s, veh, within)
    sub = sk.crop_terrain(setup.scenario.terrain, rows, cols)
    fleet = [v for v, p in enumerate(veh) if _in_water(sub, p)]
    if not fleet or not _in_water(sub, (s.x_m, s.y_m, 0.0)):
        return None
    seabed = float(sub.depth_m[sub.rowcol(s.x_m, s.y_m)])
    local = Sighting(s.x_m, s.y_m, min(s.depth_m, seabed), s.time, 0)
    scn = Scenario(
        config=cfg,
        terrain=sub,
        sightings=(local,),
        starts_xyz_m=veh[fleet].copy(),
        deploy_s=max(0.0, depart - t_sight),
    )
    try:
        phase, _trace, _why = search_containing_cage(scn)
    except (InfeasibleError, InputError) as exc:
        logger.info("no containing cage from the sighting at %.0f s: %s", t_sight, exc)
        return None
    if phase is None or not phase.reachable or len(phase.stations_xyz_m) == 0:
        return None
    arrival = entity_arrival_s(sub, (s.x_m, s.y_m), speed_m_s=cfg.entity.speed_m_s, method=cfg.cage.spread)
    cage = _cage_of(scn, phase, arrival)
    volume = float(np.nansum(np.where(cage.inside & sub.water, sub.depth_m, 0.0)) * sub.cell_size_m**2)
    if within is not None and volume >= within.volume_m3:
        return None
    idx = np.asarray(fleet)
    transits = tuple(
        Transit(int(idx[t.auv_id - 1]) + 1, t.path_xyz_m, t.length_m, t.eta_s) for t in phase.transits
    )
    phase = replace(
        phase,
        station_vehicle=idx[np.asarray(phase.station_vehicle, int)],
        transits=transits,
        close_s=t_sight + phase.close_s,
        design_s=t_sight + phase.design_s,
    )
    return phase, cage, volume, sub


def _in_water(terrain: Terrain, p) -> bool:
    r, c = terrain.rowcol(float(p[0]), float(p[1]))
    return terrain.contains(r, c) and bool(terrain.water[r, c])


# --------------------------------------------------------------------------- plans, summaries, files


def _phase_plan(
    setup: SimulationSetup, a: _Active, s: Sighting, source: str, t0: datetime, *, search=None
) -> Plan:
    """The :class:`Plan` of one planning phase (for the phase-K plan files)."""
    cfg, ph = setup.config, a.phase
    stations = tuple(
        Station(
            auv_id=int(v) + 1,
            x_m=float(x),
            y_m=float(y),
            depth_m=float(d),
            sensor_range_m=cfg.sensor.range_m,
            cage_type=a.kind,
            eta_s=float(ph.etas_s[j]) if math.isfinite(ph.etas_s[j]) else None,
            vehicle_xyz_m=tuple(float(u) for u in ph.vehicle_xyz_m[j]),
        )
        for j, ((x, y, d), v) in enumerate(zip(ph.stations_xyz_m, ph.station_vehicle, strict=True))
    )
    lines = ph.cage_lines if isinstance(ph.cage_lines, MultiLineString) else MultiLineString([ph.cage_lines])
    bottleneck = float(np.max(ph.etas_s)) if len(ph.etas_s) else 0.0
    summary = {
        "scenario": cfg.name,
        "phase": a.index,
        "cage_type": a.kind,
        "sighting_source": source,
        "planned_at_s": a.planned_s,
        "close_time": _iso(t0, a.close_s),
        "close_t_s": _finite(a.close_s),
        "auv_count": len(stations),
        "auvs_available": len(cfg.fleet.starts),
        "wall_area_m2": ph.wall_area_m2,
        "cage_length_m": ph.cage_length_m,
        "bottleneck_eta_s": _finite(bottleneck),
        "containment_margin_s": _finite(ph.margin_s),
        "reachable": bool(ph.reachable),
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "sensor_range_m": cfg.sensor.range_m,
        "work_crs": setup.scenario.terrain.crs.to_string(),
        "inputs": _inputs(setup),
        **({"capture": {k: _json_value(v) for k, v in ph.extra.items()}} if a.kind == "capturing" else {}),
    }
    if search is not None:
        summary["search"], summary["search_stop"] = _json_value(search[0]), search[1]
    if not ph.reachable and a.kind == "containing":
        summary["advice"] = _advice(setup, ph)
    return Plan(
        crs=setup.scenario.terrain.crs,
        cage_type=a.kind,
        sightings=(s,),
        contaminated_area=ph.contaminated,
        contaminated_at_time=t0 + timedelta(seconds=a.close_s if math.isfinite(a.close_s) else a.planned_s),
        entity_speed_m_s=cfg.entity.speed_m_s,
        cage_lines=lines,
        wall_area_m2=ph.wall_area_m2,
        cage_length_m=ph.cage_length_m,
        stations=stations,
        transits=ph.transits,
        sphere=ph.sphere,
        summary=summary,
    )


def _inputs(setup: SimulationSetup) -> dict[str, Any]:
    t, terrain = setup.config.terrain, setup.scenario.terrain
    return {
        "config": str(setup.config.path),
        "bathymetry": {"path": str(t.bathymetry), "sha256": terrain.checksums.get("bathymetry")},
        "coastline": None
        if t.coastline is None
        else {"path": str(t.coastline), "sha256": terrain.checksums.get("coastline")},
    }


def _advice(setup: SimulationSetup, phase: CagePhase) -> str:
    """What would make the best unreachable containing cage close in time."""
    cfg = setup.config
    if not len(phase.etas_s) or not np.isfinite(phase.etas_s).all():
        return "the vehicles cannot reach the cage's stations; start them in the same water body"
    travel_m = float(np.max(phase.etas_s)) * cfg.fleet.speed_m_s
    window = phase.wall_arrival_s - setup.scenario.deploy_s - cfg.cage.margin_s
    if window <= 0:
        return "the entity can reach the wall before the fleet deploys: deploy earlier"
    return (
        f"the best cage closes {-phase.margin_s:.0f} s too late; a fleet speed of at least "
        f"{travel_m / window:.2f} m/s (now {cfg.fleet.speed_m_s}), an earlier deployment or "
        "vehicles starting closer would close it"
    )


def _run_summary(run: _Run, times: np.ndarray) -> dict[str, Any]:
    cfg, first = run.cfg, run.s.first
    counts: dict[str, int] = {}
    for ev in run.events:
        key = ev["event"] if ev["event"] != "sighting" else f"sighting_{ev.get('source')}"
        counts[key] = counts.get(key, 0) + 1

    def first_t(name: str) -> float | None:
        return next((ev["t_s"] for ev in run.events if ev["event"] == name), None)

    return {
        "scenario": cfg.name,
        "outcome": run.outcome,
        "message": run.message,
        "seed": run.seed,
        "entity_model": cfg.simulate.entity_model,
        "duration_s": cfg.simulate.duration_s,
        "step_s": cfg.simulate.step_s,
        "simulated_s": float(times[-1]),
        "steps": int(times.size),
        "detection_probability": cfg.simulate.detection_probability,
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "sensor_range_m": cfg.sensor.range_m,
        "auvs_available": len(cfg.fleet.starts),
        "first_cage_reachable": None if first is None else bool(first.reachable),
        "first_cage_close_s": None if first is None else _finite(first.close_s),
        "first_cage_margin_s": None if first is None else _finite(first.margin_s),
        "cage_closed_s": first_t("cage_closed"),
        "capture_planned_s": first_t("capture_planned"),
        "captured_s": first_t("captured"),
        "phase_count": len(run.phases),
        "event_counts": counts,
        "guarantee_violations": counts.get("guarantee_violated", 0),
        "start_time": _iso(run.t0, 0.0),
        "work_crs": run.s.scenario.terrain.crs.to_string(),
        "inputs": _inputs(run.s),
    }


def _to_lonlat(terrain: Terrain) -> Transformer:
    return Transformer.from_crs(terrain.crs, 4326, always_xy=True)


def _lonlat_steps(
    terrain: Terrain, times: np.ndarray, ent: np.ndarray, veh: np.ndarray
) -> list[dict[str, Any]]:
    tf = _to_lonlat(terrain)
    lon_e, lat_e = tf.transform(ent[:, 0], ent[:, 1])
    lon_v, lat_v = tf.transform(veh[:, :, 0].ravel(), veh[:, :, 1].ravel())
    lon_v = np.asarray(lon_v).reshape(veh.shape[:2])
    lat_v = np.asarray(lat_v).reshape(veh.shape[:2])
    out = []
    for k in range(times.size):
        vehicles = np.column_stack([lon_v[k].round(7), lat_v[k].round(7), veh[k, :, 2].round(2)]).tolist()
        out.append(
            {
                "t_s": float(times[k]),
                "entity": [round(float(lon_e[k]), 7), round(float(lat_e[k]), 7), round(float(ent[k, 2]), 2)],
                "vehicles": vehicles,
            }
        )
    return out


def _iso(t0: datetime, seconds: float) -> str:
    s = float(seconds) if math.isfinite(seconds) else 0.0
    return (t0 + timedelta(seconds=s)).isoformat().replace("+00:00", "Z")


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _json_value(v: Any) -> Any:
    """JSON-ready copy: numpy to Python, non-finite floats to None."""
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, np.ndarray):
        return _json_value(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    return str(v)


def thin_steps(steps: list[dict[str, Any]], events: list[dict[str, Any]], limit: int = MAX_WRITTEN_STEPS):
    """Every k-th step (k chosen to keep at most ``limit``), the last step and the steps at events."""
    if len(steps) <= limit:
        return list(steps)
    k = math.ceil(len(steps) / limit)
    times = np.array([s["t_s"] for s in steps])
    keep = set(range(0, len(steps), k)) | {len(steps) - 1}
    for ev in events:
        keep.add(int(min(np.searchsorted(times, ev["t_s"]), len(steps) - 1)))
    return [steps[i] for i in sorted(keep)]


def check_output_free(out_dir: str | os.PathLike[str], *, overwrite: bool = False) -> None:
    """Refuse early if ``out_dir`` is a file, or a non-empty folder and ``overwrite`` is off.

    The CLI can call this before a long run; :func:`write_simulation` calls it too.

    Raises
    ------
    InputError
        "<out_dir> exists; pass --overwrite", or "<out_dir> exists and is a file".
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        msg = f"{out} exists and is a file; give a folder for --out"
        raise InputError(msg)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        msg = f"{out} exists; pass --overwrite"
        raise InputError(msg)


def write_simulation(
    result: SimulationResult, out_dir: str | os.PathLike[str], *, overwrite: bool = False
) -> list[Path]:
    """Write a run: ``phase-K/`` plan files, ``timeline.json`` and ``summary.json``, all or nothing.

    Everything is written into a temporary folder beside ``out_dir`` and then
    renamed into place; an existing ``out_dir`` is replaced only with
    ``overwrite`` (and only after the new set is complete). ``timeline.json``
    is ``{"outcome", "seed", "message", "events", "steps"}`` with steps
    thinned to at most :data:`MAX_WRITTEN_STEPS` (events' steps kept).

    Raises
    ------
    InputError
        ``out_dir`` exists and is not empty, and ``overwrite`` is off
        ("… exists; pass --overwrite"), or it is a file.
    """
    from geocage.export import write_plan_files

    out = Path(out_dir)
    check_output_free(out, overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_hex(6)
    staging = out.parent / f".{out.name}.{token}.tmp"
    staging.mkdir()
    written: list[Path] = []
    try:
        for k, (plan, terrain) in enumerate(result.phases, start=1):
            files = write_plan_files(plan, terrain, staging / f"phase-{k}", figures=result.figures or None)
            written += [out / f"phase-{k}" / Path(f).name for f in files]
        timeline = {
            "outcome": result.outcome,
            "seed": result.seed,
            "message": result.message,
            "events": _json_value(result.events),
            "steps": thin_steps(result.steps, result.events),
        }
        for name, data in (("timeline.json", timeline), ("summary.json", _json_value(result.summary))):
            (staging / name).write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
            written.append(out / name)
        _swap_into_place(staging, out)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    logger.info("wrote simulation (%s, %d phases) to %s", result.outcome, len(result.phases), out)
    return written


def _swap_into_place(staging: Path, out: Path) -> None:
    if not out.exists():
        os.rename(staging, out)
        return
    old = out.parent / f".{out.name}.{secrets.token_hex(6)}.old"
    os.rename(out, old)
    try:
        os.rename(staging, out)
    except OSError:
        os.rename(old, out)
        raise
    shutil.rmtree(old)
