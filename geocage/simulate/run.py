"""One seeded simulation run (private to :mod:`geocage.simulate.simulation`): the time loop.

:class:`Run` steps the entity and the vehicles, checks the guarantees at
every step, and runs Algorithm 1 at each sighting; :class:`Active` (in
:mod:`geocage.simulate.active`, re-exported here) is the cage the vehicles
are building or holding. The model they implement is described in
:mod:`geocage.simulate.simulation`, which prepares the setup every seed shares and
calls :class:`Run` for each seed. The run builds its
:class:`~geocage.simulate.results.SimulationResult` from :mod:`geocage.simulate.results`
and needs :class:`~geocage.simulate.simulation.SimulationSetup` only as a type, so the
imports go one way.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from datetime import timedelta
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

import geocage.simulate.kernels as sk
from geocage.export import json_ready
from geocage.model import CagePhase, Plan, Sighting
from geocage.plan.replan import plan_capture_in_run, plan_containing_in_run
from geocage.progress import progress
from geocage.simulate.active import Active, _set_region
from geocage.simulate.results import (
    SimulationResult,
    _finite,
    _inputs,
    advice,
    iso_time,
    lonlat_steps,
    phase_plan,
    to_lonlat,
)
from geocage.terrain.read import Terrain

if TYPE_CHECKING:
    from geocage.simulate.setup import SimulationSetup

__all__ = ["REPLAN_COOLDOWN_S", "Active", "Run"]

logger = logging.getLogger(__name__)

REPLAN_COOLDOWN_S = 600.0
_RANGE_TOL = 1e-6  # relative slack on sensor-range checks (float error only)


class Run:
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
        self.active: Active | None = None
        self.ever_reachable = False
        self.outcome: str | None = None
        self.message = ""
        self.last_plan_s = -math.inf
        self.scheduled = dict(setup.scheduled)
        s0 = setup.scenario.sightings[0]
        self.t0 = s0.time
        self.ent[0] = (s0.x_m, s0.y_m, s0.depth_m)
        self.state = sk.EntityState(
            self.ent[0].copy(),
            sk.initial_heading(setup.water, setup.config.simulate.entity_model, self.rng, s0.x_m, s0.y_m),
        )
        self.target: tuple[str, int] | None = None
        self.r_s = self.cfg.sensor.range_m
        scn = setup.scenario  # planning at later sightings uses the run's config (a test may vary it)
        self.scn = scn if scn.config is setup.config else replace(scn, config=setup.config)

    # ----------------------------------------------------------------- loop

    def run(self) -> SimulationResult:
        s0 = self.s.scenario.sightings[0]
        self._event(0.0, "sighting", source="first", index=0, xyz=self.ent[0])
        self._adopt_first()
        last = 0
        with progress(f"simulation seed {self.seed}", total=self.s.times_s.size - 1, unit="step") as update:
            for i in range(1, self.s.times_s.size):
                last = i
                self._step(i)
                update(1)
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
        return f"no reachable cage at any sighting: {advice(self.s, first)}"

    def _end(self, outcome: str, message: str) -> None:
        self.outcome = outcome
        self.message = message

    # ----------------------------------------------------------------- events

    def _event(self, t_s: float, name: str, **details: Any) -> None:
        ev: dict[str, Any] = {"t_s": round(float(t_s), 3), "time": iso_time(self.t0, t_s), "event": name}
        xyz = details.pop("xyz", None)
        if xyz is not None:
            ev.update(self._lonlat_point(xyz))
        ev.update({k: json_ready(v) for k, v in details.items()})
        self.events.append(ev)

    def _lonlat_point(self, xyz: np.ndarray) -> dict[str, float]:
        if "to_lonlat" not in self.s.fields:
            self.s.fields["to_lonlat"] = to_lonlat(self.s.scenario.terrain)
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
        message = "" if a.reachable else advice(self.s, first)
        self._planned(
            a, 0.0, self.s.scenario.sightings[0], "first", search=(self.s.trace, self.s.why), message=message
        )
        if not a.reachable:
            logger.info("first cage is not reachable (margin %.0f s, %s)", first.margin_s, cfg.name)

    def _adopt(self, i: int, phase: CagePhase, *, kind: str, depart_s: float, planned_s: float) -> Active:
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
        a = Active(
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

    def _planned(
        self, a: Active, t_s: float, sighting: Sighting, origin: str, *, search=None, **details: Any
    ) -> None:
        """Record the plan of the cage just adopted and its cage_planned / capture_planned event."""
        plan = phase_plan(self.s, a, sighting, origin, self.t0, search=search)
        self.phases.append((plan, self.s.scenario.terrain))
        ph = a.phase
        if a.kind == "capturing":
            name = "capture_planned"
            figures = {"auvs": len(a.sensors_xyz), "radius_m": a.radius0_m, "close_t_s": a.close_s}
            figures |= {"margin_m": ph.extra.get("margin_m"), "time_to_capture_s": a.ttc_s}
        else:
            name = "cage_planned"
            figures = {"stations": len(ph.stations_xyz_m), "close_t_s": a.close_s, "margin_s": ph.margin_s}
            figures["wall_area_m2"] = ph.wall_area_m2
        self._event(t_s, name, phase=a.index, cage_type=a.kind, reachable=a.reachable, **figures, **details)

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
            return sk.exit_field(self.s.water, self.s.fields), None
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
                return sk.exit_field(self.s.water, self.s.fields), None
            slack = self._slack(a, open_, t)
            best = open_[np.argsort(-slack)][: min(3, open_.size)]
            self.target = ("hole", int(best[self.rng.integers(best.size)]))
        j = self.target[1]
        cell = self.s.water.flat(a.sensors_xyz[j, 0], a.sensors_xyz[j, 1])
        if cell < 0 or cell == self.s.water.flat(pos[0], pos[1]):
            return sk.exit_field(self.s.water, self.s.fields), None
        return sk.hole_field(self.s.water, self.s.fields, cell), None

    def _slack(self, a: Active, idx: np.ndarray, t: float) -> np.ndarray:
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
        q, frac = sk.first_crossing(a.lines, a.region, p0, p1)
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
            sensors = a.shrunk(a.sensors_xyz, radius)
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
        if t < self.s.scenario.deploy_s:  # the vehicles are not in the water yet: no sensor is on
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
        # no vehicle leaves before the fleet deploys (a scheduled sighting may come earlier)
        depart = max(float(self.s.times_s[i]), self.s.scenario.deploy_s)
        veh_now = self.veh[i].copy()
        number = sum(1 for ev in self.events if ev["event"] == "sighting") - 1
        sighting = Sighting(
            float(q[0]), float(q[1]), float(q[2]), self.t0 + timedelta(seconds=t_sight), number
        )
        cap = plan_capture_in_run(self.scn, sighting, t_sight, depart, veh_now)
        if cap is not None and cap[0].reachable:
            self._adopt_capture(i, cap, t_sight, depart, sighting, source)
            return "capture"
        within = a is not None and a.reachable and a.kind == "containing" and source != "breach"
        if self.replan_containing:
            found = plan_containing_in_run(
                self.scn, sighting, t_sight, depart, veh_now,
                within_region=a.region if within else None, within_volume_m3=a.volume_m3 if within else None,
            )  # fmt: skip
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
        a.shrink_axes = sphere.shrink_axes
        a.radius0_m = sphere.radius_m
        a.capture_radius_m = float(phase.extra["capture_radius_m"])
        a.ttc_s = float(phase.extra["time_to_capture_s"])
        times = self.s.times_s
        k = int(np.searchsorted(times, a.close_s))
        if k < times.size:
            radii = np.array([a.radius_at(t, self.cfg.fleet.speed_m_s) for t in times[k:]])
            for j, v in enumerate(a.station_vehicle):
                self.veh[k:, v] = a.shrunk(a.sensors_xyz[j], radii)
        self._planned(a, t_sight, sighting, source, source=source)

    def _adopt_containing(
        self, i: int, found, t_sight: float, depart: float, sighting: Sighting, source: str
    ) -> None:
        phase, cage, volume, sub = found
        a = self._adopt(i, phase, kind="containing", depart_s=depart, planned_s=t_sight)
        _set_region(a, cage, sub)
        a.volume_m3 = volume
        self._planned(a, t_sight, sighting, source, source=source)

    # ----------------------------------------------------------------- result

    def _result(self, last: int) -> SimulationResult:
        n = last + 1
        times, ent, veh = self.s.times_s[:n].copy(), self.ent[:n].copy(), self.veh[:n].copy()
        steps = lonlat_steps(self.s.scenario.terrain, times, ent, veh)
        summary = run_summary(self, times)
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


def run_summary(run: Run, times: np.ndarray) -> dict[str, Any]:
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
        "start_time": iso_time(run.t0, 0.0),
        "work_crs": run.s.scenario.terrain.crs.to_string(),
        "inputs": _inputs(run.s),
    }
