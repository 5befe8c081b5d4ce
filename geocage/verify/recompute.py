"""verify's recomputation of each phase from the inputs, and its comparison with the plan's claims.

For every cage of the plan (private to :mod:`geocage.verify.check`):

* the **sensors** come from the config (shape, range, cone height), shrunk
  for station keeping: a vehicle that drifts up to ``keeping_m`` from where it
  holds still senses the ball of ``range_m - keeping_m`` around its station;
  a cone keeps the points whose ``keeping_m``-ball lies inside it (the same
  cone with its apex moved ``keeping_m / sin(half-angle)`` along the axis and
  its base ``keeping_m`` nearer);
* the **timing** from the transits' own geometry: each station's vehicle must
  fly a transit that starts where the vehicle is (its configured start for
  the containing cage; for a capture, where it is on its containing transit
  at the capture's sighting) and ends where it holds, never through a land
  cell of the source; its arrival is the departure (deployment, or the
  capture's sighting) plus the transit's 3-D length at the config fleet
  speed. The cage closes when the last vehicle arrives;
* the **contaminated set** at that closing time from the phase's sighting at
  the config entity speed (:func:`geocage.verify.timing.entity_arrival_s`).

A claim of the plan that disagrees (a station's ``sensor_range_m``, ``eta_s``,
the contaminated area, a transit's length) is a *problem*: one line, and the
plan is not closed. A station whose vehicle arrives after the entity can reach
the cage's trace within its range is *late*, with the seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime

import numpy as np
import shapely
from pyproj import Transformer

from geocage.errors import InputError
from geocage.verify.closing import late_stations
from geocage.verify.inputs import Inputs
from geocage.verify.phase import PhaseSetup, Sensor
from geocage.verify.plan_files import PhaseClaims, PlanClaims, StationClaim, TransitClaim
from geocage.verify.source import SourceGrid
from geocage.verify.timing import entity_arrival_s, land_crossing, transit_length_m

__all__ = ["Phase", "recompute_phases"]

MATCH_M = 1.5
"""Largest gap (m) between a transit's end and its station (plan.geojson rounds to ~0.1 m)."""
ETA_SLACK_S = 0.5
"""Largest disagreement between a claimed ETA and the recomputed one, plus 0.2 % of it."""


@dataclass(slots=True)
class Phase:
    """One cage as recomputed: its setup for the voxel check and what is wrong with its claims."""

    cage_type: str
    setup: PhaseSetup | None
    close_time: datetime | None
    arrivals: dict[int, float] = field(default_factory=dict)  # auv -> s after the phase's sighting
    problems: list[str] = field(default_factory=list)
    late: list[tuple[int, float, tuple[float, float]]] = field(default_factory=list)  # auv, s, where
    station_count: int = 0
    transits: dict[int, TransitClaim] = field(default_factory=dict)  # auv -> the transit timed
    etas: dict[int, float] = field(default_factory=dict)  # auv -> transit s at fleet speed
    depart_s: float = 0.0  # departure, s after the phase's sighting
    shrink_s: float | None = None  # a capture's shrink at fleet speed (None: no shrink checked)


def _lonlat(src: SourceGrid, x: float, y: float) -> str:
    lon, lat = Transformer.from_crs(src.work_crs, 4326, always_xy=True).transform(x, y)
    return f"({lon:.5f}, {lat:.5f})"


def _sensor(inp: Inputs, st: StationClaim) -> Sensor | str:
    """The station's guaranteed sensing volume, or why it cannot be built."""
    k = inp.keeping_m
    if inp.sensor_shape == "sphere":
        return Sensor(st.auv_id, st.xyz, inp.range_m - k)
    if st.vehicle_xyz is None:
        msg = (
            f"plan.geojson features[{st.index}]: the station of auv {st.auv_id} has a cone sensor "
            "but no vehicle position (property vehicle = [lon, lat, -depth_m]); re-run geocage plan"
        )
        raise InputError(msg)
    apex, station = np.asarray(st.vehicle_xyz), np.asarray(st.xyz)
    length = float(np.linalg.norm(station - apex))
    if length <= 0:
        return f"station of auv {st.auv_id}: the vehicle sits on its station; a cone needs a positive height"
    u = (station - apex) / length
    height, radius = float(inp.cone_height_m), inp.range_m
    sin_half = radius / math.hypot(radius, height)
    shift = k / sin_half
    eroded = height - k - shift
    if eroded <= 0:
        return f"station keeping of {k:g} m leaves nothing of a {height:g} m cone"
    new_apex = apex + shift * u
    return Sensor(st.auv_id, st.xyz, eroded * radius / height, tuple(map(float, new_apex)), eroded)


def _claims_of_station(inp: Inputs, st: StationClaim, cage: str) -> list[str]:
    out = []
    who = f"{cage} station of auv {st.auv_id}"
    rng = st.props.get("sensor_range_m")
    if (
        not isinstance(rng, (int, float))
        or isinstance(rng, bool)
        or abs(float(rng) - inp.range_m) > 1e-6 * inp.range_m
    ):
        out.append(f"{who} claims sensor_range_m = {rng!r} but the config gives {inp.range_m:g}")
    shape = st.props.get("sensor_shape", inp.sensor_shape)
    if shape != inp.sensor_shape:
        out.append(f"{who} claims sensor_shape = {shape!r} but the config gives {inp.sensor_shape!r}")
    if inp.sensor_shape == "cone":
        h = st.props.get("cone_height_m")
        if (
            not isinstance(h, (int, float))
            or isinstance(h, bool)
            or abs(float(h) - float(inp.cone_height_m)) > 1e-6
        ):
            out.append(f"{who} claims cone_height_m = {h!r} but the config gives {inp.cone_height_m:g}")
    return out


def _position_along(path: np.ndarray, travelled_m: float) -> np.ndarray:
    if len(path) == 1 or travelled_m <= 0:
        return path[0].copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if travelled_m >= cum[-1]:
        return path[-1].copy()
    k = int(np.searchsorted(cum, travelled_m, side="right") - 1)
    frac = (travelled_m - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    return path[k] + frac * (path[k + 1] - path[k])


def _ends_at(tr: TransitClaim, xyz) -> bool:
    return float(np.linalg.norm(tr.path_xyz[-1] - np.asarray(xyz))) <= MATCH_M


class _Fleet:
    """The vehicles' configured starts and their containing transits, in the work CRS."""

    def __init__(self, inp: Inputs, src: SourceGrid) -> None:
        tf = Transformer.from_crs(4326, src.work_crs, always_xy=True)
        lon_lat_depth = np.asarray(inp.starts, dtype=float).reshape(-1, 3)
        x, y = tf.transform(lon_lat_depth[:, 0], lon_lat_depth[:, 1])  # one call for the whole fleet
        self.starts = list(np.column_stack([x, y, lon_lat_depth[:, 2]]))
        self.containing: dict[int, TransitClaim] = {}
        self.inp = inp

    def start(self, auv: int) -> np.ndarray | None:
        return self.starts[auv - 1] if 1 <= auv <= len(self.starts) else None

    def position_at(self, auv: int, depart_s_after_deploy: float) -> np.ndarray | None:
        tr = self.containing.get(auv)
        if tr is None:
            return self.start(auv)
        return _position_along(tr.path_xyz, max(0.0, depart_s_after_deploy) * self.inp.fleet_speed_m_s)


def _transit_of(claims: PlanClaims, st: StationClaim, used: set[int]) -> TransitClaim | None:
    for tr in claims.transits:
        if tr.auv_id == st.auv_id and tr.index not in used and _ends_at(tr, st.end_xyz):
            return tr
    return None


def _time_stations(phase: Phase, pc: PhaseClaims, claims, fleet: _Fleet, src, inp, depart_s, start_of, used):
    """Arrival of every station's vehicle (s after ``depart``'s reference) and the transit problems."""
    v = inp.fleet_speed_m_s
    for st in pc.stations:
        who = f"{pc.cage_type} station of auv {st.auv_id}"
        tr = _transit_of(claims, st, used)
        if tr is None:
            phase.problems.append(f"{who} has no transit ending where it holds; re-run geocage plan")
            continue
        used.add(tr.index)
        phase.transits[st.auv_id] = tr
        if pc.cage_type == "containing":
            fleet.containing[st.auv_id] = tr
        start = start_of(st.auv_id)
        if start is None:  # _vehicle_problems says so
            continue
        gap = float(np.linalg.norm(tr.path_xyz[0] - start))
        if gap > MATCH_M:
            phase.problems.append(
                f"the transit of auv {st.auv_id} to its {pc.cage_type} station starts {gap:.0f} m "
                f"from where the vehicle is then {_lonlat(src, *start[:2])}"
            )
        crossing = land_crossing(src, tr.path_xyz)
        if crossing is not None:
            phase.problems.append(
                f"the transit of auv {st.auv_id} to its {pc.cage_type} station crosses land of "
                f"{src.source} at {_lonlat(src, *crossing)}"
            )
        eta = transit_length_m(tr.path_xyz) / v
        for what, props in (("station", st.props), ("transit", tr.props)):
            claimed = props.get("eta_s")
            number = isinstance(claimed, (int, float)) and not isinstance(claimed, bool)
            if number and abs(float(claimed) - eta) > ETA_SLACK_S + 0.002 * eta:
                phase.problems.append(
                    f"{who}: the {what} claims eta_s = {claimed:g} but its transit is "
                    f"{eta * v:.0f} m long, {eta:.1f} s at {v:g} m/s"
                )
        phase.arrivals[st.auv_id] = depart_s + eta
        phase.etas[st.auv_id] = eta


def _vehicle_problems(pc: PhaseClaims, inp: Inputs) -> list[str]:
    """One station per vehicle in a phase, and every vehicle one of the config's fleet."""
    out = []
    seen: dict[int, int] = {}
    for st in pc.stations:
        if st.auv_id in seen:
            out.append(
                f"auv {st.auv_id} holds two {pc.cage_type} stations at once (plan.geojson features"
                f"[{seen[st.auv_id]}] and [{st.index}]); a vehicle holds one station per phase"
            )
        seen.setdefault(st.auv_id, st.index)
        if not 1 <= st.auv_id <= len(inp.starts):
            out.append(
                f"{pc.cage_type} station of auv {st.auv_id}: the config's fleet has vehicles 1 to "
                f"{len(inp.starts)} (fleet.starts)"
            )
    return list(dict.fromkeys(out))


def _area_holds_spread(phase: Phase, setup: PhaseSetup, src: SourceGrid, tol_m: float) -> None:
    """The plan's contaminated area must hold the recomputed contaminated set at closing."""
    spread = (setup.arrival_s <= setup.horizon_s) & ~src.land
    if setup.area is None or setup.area.is_empty:
        phase.problems.append(f"plan.geojson has no contaminated area for the {setup.cage_type} cage")
        return
    r, c = np.nonzero(spread)
    if not r.size:
        return
    x, y = src.cell_centres_work(r, c)
    grown = setup.area.buffer(tol_m)
    outside = ~shapely.contains_xy(grown, np.atleast_1d(x), np.atleast_1d(y))
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        phase.problems.append(
            f"the contaminated_area of the {setup.cage_type} cage in plan.geojson does not hold "
            f"the recomputed contaminated set at its closing time: {int(outside.sum())} source cells "
            "lie outside it, "
            f"e.g. {_lonlat(src, float(np.atleast_1d(x)[k]), float(np.atleast_1d(y)[k]))}"
        )


def recompute_phases(
    inp: Inputs,
    claims: PlanClaims,
    src: SourceGrid,
    expected: list[str],
    tol_m: float,
    capture_shape: str,
    *,
    shrink_claimed: bool = False,
):
    """The recomputed phases (containing first), each with its setup, timing and problems.

    ``shrink_claimed``: summary.json says the capture shrinks; then every capturing station
    must say where its shrink ends (``capture_position``), else the shrink is NOT CHECKED.
    """
    fleet = _Fleet(inp, src)
    tf = Transformer.from_crs(4326, src.work_crs, always_xy=True)
    used: set[int] = set()
    out = []
    deploy = inp.deploy_time
    for cage in ("containing", "capturing"):
        pc = claims.phases.get(cage)
        if cage not in expected and (pc is None or not pc.stations):
            continue
        sighting = inp.sightings[0] if cage == "containing" else inp.sightings[-1]
        phase = Phase(cage, None, None)
        out.append(phase)
        if pc is None or not pc.stations:
            phase.problems.append(
                f"plan.geojson has no station of the {cage} cage that summary.json describes"
            )
            continue
        phase.station_count = len(pc.stations)
        phase.problems.extend(_vehicle_problems(pc, inp))
        t_sighting = sighting.time
        if cage == "containing":
            depart = max(deploy, t_sighting)
            start_of = fleet.start
        else:
            depart = max(deploy, t_sighting)
            after_deploy = (depart - deploy).total_seconds()

            def start_of(auv, after_deploy=after_deploy):
                return fleet.position_at(auv, after_deploy)

        depart_s = (depart - t_sighting).total_seconds()
        phase.depart_s = depart_s
        _time_stations(phase, pc, claims, fleet, src, inp, depart_s, start_of, used)
        sensors = []
        for st in pc.stations:
            phase.problems.extend(_claims_of_station(inp, st, cage))
            s = _sensor(inp, st)
            if isinstance(s, str):
                if s not in phase.problems:
                    phase.problems.append(s)
            else:
                sensors.append(s)
        if not sensors:
            continue
        horizon = max(phase.arrivals.values(), default=depart_s)
        from datetime import timedelta

        phase.close_time = t_sighting + timedelta(seconds=horizon)
        x, y = tf.transform(sighting.lon, sighting.lat)
        row, col = src.work_to_rc(x, y)
        rows, cols = src.shape
        if not (0 <= row < rows and 0 <= col < cols) or src.land[int(row), int(col)]:
            where = "outside" if not (0 <= row < rows and 0 <= col < cols) else "on land of"
            msg = (
                f"{inp.config}: the {cage} cage's sighting ({sighting.lon:.5f}, {sighting.lat:.5f}) "
                f"lies {where} {src.source}; fix the sighting or re-run geocage plan"
            )
            raise InputError(msg)
        shrink = _shrink_s(pc, inp) if cage == "capturing" else None
        phase.shrink_s = shrink
        unchecked = _unchecked_shrink(pc, shrink_claimed) if cage == "capturing" else None
        reach_s = horizon + (shrink or 0.0)
        arrival = entity_arrival_s(src, (float(row), float(col)), inp.entity_speed_m_s, reach_s)
        shell = None
        if cage == "capturing" and capture_shape == "sphere":
            centre = np.array([x, y, sighting.depth_m])
            radius = float(np.median([np.linalg.norm(np.subtract(s.station_xyz, centre)) for s in sensors]))
            shell = (centre, radius)
        phase.setup = PhaseSetup(
            cage, tuple(sensors), pc.area, pc.cage_lines, (float(x), float(y), sighting.depth_m),
            arrival, horizon, inp.entity_speed_m_s, shell,
        )  # fmt: skip
        _area_holds_spread(phase, phase.setup, src, tol_m)
        # the timing verdict from verify's own data only (the stations), never the plan's cage lines
        phase.late = late_stations(src, phase.setup, phase.arrivals)
        if shrink is not None:
            out.append(_shrunk_phase(phase, pc, sensors, shrink))
        elif unchecked is not None:
            out.append(
                Phase("shrunk capturing", None, None, problems=[unchecked], station_count=len(pc.stations))
            )
    return out


def _unchecked_shrink(pc: PhaseClaims, claimed: bool) -> str | None:
    """Why the capture's shrink cannot be checked although the plan has one, or None."""
    missing = [st.auv_id for st in pc.stations if st.capture_xyz is None]
    if not missing or not (claimed or len(missing) < len(pc.stations)):
        return None
    who = (
        "any capturing station" if len(missing) == len(pc.stations) else f"auv {', '.join(map(str, missing))}"
    )
    return (
        f"the capture shrinks (summary.json capture, or other stations' capture_position) but plan.geojson "
        f"gives no capture_position for {who}, so where the shrink ends is unknown; re-run geocage plan"
    )


def _shrink_s(pc: PhaseClaims, inp: Inputs) -> float | None:
    """How long the capture's shrink takes at fleet speed, if every station claims where it ends."""
    if not pc.stations or any(st.capture_xyz is None for st in pc.stations):
        return None
    moves = [float(np.linalg.norm(np.subtract(st.capture_xyz, st.xyz))) for st in pc.stations]
    return max(moves) / inp.fleet_speed_m_s


def _shrunk_phase(phase: Phase, pc: PhaseClaims, sensors: list[Sensor], shrink_s: float) -> Phase:
    """The capturing cage at the end of its shrink: each sensor moved to its claimed capture position.

    It must still hold the entity's spread from the capture's sighting at the time the last vehicle
    gets there (the cage's closing time plus the longest move at fleet speed).
    """
    from datetime import timedelta

    setup = phase.setup
    by_index = {st.auv_id: st for st in pc.stations}
    moved = []
    for s in sensors:
        d = np.subtract(by_index[s.auv_id].capture_xyz, s.station_xyz)
        apex = None if s.apex_xyz is None else tuple(map(float, np.add(s.apex_xyz, d)))
        moved.append(
            Sensor(s.auv_id, tuple(map(float, np.add(s.station_xyz, d))), s.range_m, apex, s.height_m)
        )
    ring = [st.capture_xyz[:2] for st in pc.stations]
    lines = None
    if len(ring) >= 3 and setup.shell is None:
        c = np.mean(ring, axis=0)
        order = np.argsort([math.atan2(p[1] - c[1], p[0] - c[0]) for p in ring])
        lines = shapely.LineString([ring[k] for k in [*order, order[0]]])
    shell = None
    if setup.shell is not None:
        centre = setup.shell[0]
        shell = (
            centre,
            float(np.median([np.linalg.norm(np.subtract(s.station_xyz, centre)) for s in moved])),
        )
    out = Phase("shrunk capturing", None, None, station_count=len(moved))
    horizon = setup.horizon_s + shrink_s
    out.close_time = phase.close_time + timedelta(seconds=shrink_s) if phase.close_time else None
    out.setup = PhaseSetup(
        out.cage_type, tuple(moved), None, lines, setup.sighting_xyz, setup.arrival_s, horizon,
        setup.entity_speed_m_s, shell,
    )  # fmt: skip
    return out
