"""What the vehicles fly, checked against what verify verified (private to :mod:`geocage.verify.check`).

``geocage plan`` writes one QGroundControl ``mission-auv<K>.plan`` per vehicle
and phase (at the top of the plan folder for a single-phase plan, else in
``phase<N>-contain/`` and ``phase<N>-capture/``) and ``routes.gpx`` with one
route per vehicle and phase (``auv<K>``, or ``auv<K>-phase<N>-contain`` /
``-capture``). The vehicles fly those files, not plan.geojson, so verify reads
every one with its own parsing (:mod:`json`, :mod:`xml.etree.ElementTree`) and
checks, for each vehicle of each verified phase:

* there is exactly one mission and one route, and no mission file that no
  verified vehicle flies;
* the route is the transit verify timed: its home (a route's first point) is
  the transit's start, every waypoint on the way is a vertex of that transit
  (in order; the writer simplifies the transit by dropping vertices), and the
  hold is where the station's vehicle holds (a capture then flies on to its
  ``capture_position``), each within :data:`HORIZONTAL_M` and :data:`VERTICAL_M`;
* the mission sets a speed (MAV_CMD_DO_CHANGE_SPEED) before it moves, never
  above the config's fleet speed, and its legs at the speeds it sets, with the
  waypoints' own holds, bring the vehicle to its station no later than verify
  timed it (and a shrink to its end no later than verified);
* the holds are as the config says: hold until released (a LOITER_UNLIM at
  the last waypoint and nowhere else) or ``[missions] hold_s`` at the last
  waypoint; a capturing station waits for the cage's last vehicle before its
  shrink, and no waypoint on the way holds;
* no leg runs through a land cell of the source raster (:func:`land_crossing`).

Every disagreement is one line naming the file and the item.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import Transformer

from geocage.verify.inputs import Inputs
from geocage.verify.plan_files import PlanClaims, StationClaim, TransitClaim
from geocage.verify.recompute import ETA_SLACK_S, Phase
from geocage.verify.source import SourceGrid
from geocage.verify.timing import land_crossing

__all__ = ["HORIZONTAL_M", "VERTICAL_M", "check_missions"]

HORIZONTAL_M = 1.0
"""Largest horizontal gap between a mission point and what verify verified (the files keep 1e-6 degree)."""
VERTICAL_M = 0.5
"""Largest vertical gap (the files keep 0.01 m of altitude)."""
SPEED_ROUNDING_M_S = 0.005
"""The missions give the speed to 0.01 m/s: a commanded speed may exceed the fleet speed by this."""
NAV_WAYPOINT, NAV_LOITER_UNLIM, CONDITION_YAW, DO_CHANGE_SPEED = 16, 17, 115, 178
FRAME_GLOBAL_RELATIVE_ALT = 3
GPX_NS = "{http://www.topografix.com/GPX/1/1}"


@dataclass(frozen=True, slots=True)
class _Leg:
    """One vehicle in one phase, as verified."""

    cage_type: str
    number: int
    folder: str  # "" at the top of the plan folder
    station: StationClaim
    transit: TransitClaim
    eta_s: float  # transit at fleet speed
    wait_s: float  # a capture's wait for its cage's last vehicle before the shrink
    shrink_s: float | None

    @property
    def route_name(self) -> str:
        k = self.station.auv_id
        return f"auv{k}" if not self.folder else f"auv{k}-{self.folder}"

    @property
    def hold_xyz(self) -> tuple[float, float, float]:
        return self.station.end_xyz


@dataclass(frozen=True, slots=True)
class _Nav:
    item: int  # index in mission.items
    command: int
    xyz: tuple[float, float, float]
    hold_s: float
    speed_m_s: float | None  # in effect when the vehicle flies to this item


def _legs(claims: PlanClaims, phases: list[Phase]) -> list[_Leg]:
    flown = [
        p for p in phases if p.cage_type in ("containing", "capturing") and claims.phases.get(p.cage_type)
    ]
    multi = len(flown) > 1
    out = []
    for number, ph in enumerate(flown, start=1):
        label = "contain" if ph.cage_type == "containing" else "capture"
        folder = f"phase{number}-{label}" if multi else ""
        last = max(ph.etas.values(), default=0.0)
        for st in claims.phases[ph.cage_type].stations:
            tr, eta = ph.transits.get(st.auv_id), ph.etas.get(st.auv_id)
            if tr is None or eta is None:
                continue  # recompute says why
            wait = last - eta if st.capture_xyz is not None else 0.0
            out.append(_Leg(ph.cage_type, number, folder, st, tr, eta, wait, ph.shrink_s))
    return out


def _off(a, b) -> tuple[float, float]:
    return float(math.hypot(a[0] - b[0], a[1] - b[1])), abs(float(a[2]) - float(b[2]))


def _near(a, b) -> bool:
    h, v = _off(a, b)
    return h <= HORIZONTAL_M and v <= VERTICAL_M


class _Checker:
    def __init__(self, folder: Path, inp: Inputs, src: SourceGrid) -> None:
        self.folder = folder
        self.inp = inp
        self.src = src
        self.tf = Transformer.from_crs(4326, src.work_crs, always_xy=True)
        self.back = Transformer.from_crs(src.work_crs, 4326, always_xy=True)
        self.problems: list[str] = []
        self.points: list[tuple[str, tuple[float, float, float]]] = []  # where a vehicle goes

    def where(self, xyz) -> str:
        lon, lat = self.back.transform(xyz[0], xyz[1])
        return f"({lon:.6f}, {lat:.6f}) at {xyz[2]:.2f} m depth"

    def work(self, lon: float, lat: float, depth_m: float) -> tuple[float, float, float]:
        x, y = self.tf.transform(lon, lat)
        return float(x), float(y), float(depth_m)

    # ------------------------------------------------------------ routes

    def route(self, what: str, leg: _Leg, home, points: list) -> int | None:
        """Where the points (after home) match the verified route; the index of the station hold, or None.

        ``home`` is (xyz, with_depth): the route's start, compared horizontally only for a
        QGroundControl home (it is at the surface). ``points`` are (label, xyz).
        """
        path = leg.transit.path_xyz
        home_xyz, with_depth = home
        h, v = _off(home_xyz, path[0])
        if h > HORIZONTAL_M or (with_depth and v > VERTICAL_M):
            self.problems.append(
                f"{what}: starts at {self.where(home_xyz)}, {h:.1f} m from the start of the transit of auv "
                f"{leg.station.auv_id} that verify timed, {self.where(path[0])}"
            )
            return None
        expected = [leg.hold_xyz] + ([leg.station.capture_xyz] if leg.station.capture_xyz is not None else [])
        if len(points) < len(expected):
            self.problems.append(
                f"{what}: has {len(points)} waypoints; it must end at the station of auv "
                f"{leg.station.auv_id} {self.where(leg.hold_xyz)}"
                + (" and fly on to its capture_position" if len(expected) > 1 else "")
            )
            return None
        tail = points[len(points) - len(expected) :]
        names = ("station", "capture_position")
        for (label, xyz), want, name in zip(tail, expected, names, strict=False):
            if not _near(xyz, want):
                h, v = _off(xyz, want)
                self.problems.append(
                    f"{what}: {label} is at {self.where(xyz)}, {h:.1f} m and {v:.2f} m in depth from the "
                    f"{leg.cage_type} {name} of auv {leg.station.auv_id} {self.where(want)}"
                )
                return None
        j = 0
        for label, xyz in points[: len(points) - len(expected)]:
            k = next((k for k in range(j, len(path)) if _near(xyz, path[k])), None)
            if k is None:
                self.problems.append(
                    f"{what}: {label} {self.where(xyz)} is not a vertex of the transit of auv "
                    f"{leg.station.auv_id} that verify timed (after its vertex {j})"
                )
                return None
            j = k
        return len(points) - len(expected)

    def crossing(self, what: str, path_xyz: np.ndarray) -> None:
        hit = land_crossing(self.src, path_xyz)
        if hit is not None:
            lon, lat = self.back.transform(*hit)
            self.problems.append(
                f"{what}: a leg runs through land of {self.src.source} at ({lon:.5f}, {lat:.5f})"
            )

    # ------------------------------------------------------------ QGroundControl

    def mission(self, path: Path, leg: _Leg) -> None:
        name = path.relative_to(self.folder).as_posix()
        parsed = self.read_mission(path, name)
        if parsed is None:
            return
        home, navs = parsed
        if not navs:
            self.problems.append(f"{name}: has no waypoint; the vehicle would not leave its home")
            return
        self.holds(name, navs)
        self.points += [(f"{name}: items[{n.item}]", n.xyz) for n in navs]
        waypoints = [n for n in navs if n.command == NAV_WAYPOINT]
        points = [(f"items[{n.item}]", n.xyz) for n in waypoints]
        station_at = self.route(name, leg, (home, False), points)
        if station_at is None:
            return
        start = np.asarray(leg.transit.path_xyz[0], dtype=float)
        arrive_s, at = 0.0, start
        for n in waypoints[: station_at + 1]:
            if n.speed_m_s is None:
                self.problems.append(
                    f"{name}: items[{n.item}] is flown before any change-speed item "
                    "(MAV_CMD_DO_CHANGE_SPEED), at a speed verify cannot know"
                )
                return
            arrive_s += float(np.linalg.norm(np.subtract(n.xyz, at))) / n.speed_m_s
            arrive_s += n.hold_s if n is not waypoints[station_at] else 0.0
            at = np.asarray(n.xyz)
        slack = ETA_SLACK_S + 0.002 * leg.eta_s
        if arrive_s > leg.eta_s + slack:
            self.problems.append(
                f"{name}: the vehicle of auv {leg.station.auv_id} reaches its {leg.cage_type} station "
                f"{arrive_s:.1f} s after it sets off, but verify timed it {leg.eta_s:.1f} s along its transit"
            )
        route = [start] + [np.asarray(n.xyz) for n in waypoints]
        self.crossing(name, np.asarray(route))
        if leg.station.capture_xyz is not None:
            self.shrink(name, leg, waypoints[station_at], waypoints[station_at + 1])

    def shrink(self, name: str, leg: _Leg, hold: _Nav, end: _Nav) -> None:
        if abs(hold.hold_s - min(max(leg.wait_s, 0.0), 65535.0)) > 1.0 + 0.002 * leg.eta_s:
            self.problems.append(
                f"{name}: items[{hold.item}] holds {hold.hold_s:g} s at the capturing station before the "
                f"shrink, but the cage's last vehicle arrives {leg.wait_s:.1f} s after this one"
            )
        took = float(np.linalg.norm(np.subtract(end.xyz, hold.xyz))) / (end.speed_m_s or math.inf)
        if leg.shrink_s is not None and took > leg.shrink_s + ETA_SLACK_S + 0.002 * leg.shrink_s:
            self.problems.append(
                f"{name}: items[{end.item}] takes {took:.1f} s to the end of the shrink; verify checked "
                f"the shrink ending {leg.shrink_s:.1f} s after the cage closes"
            )

    def holds(self, name: str, navs: list[_Nav]) -> None:
        """Until released (a last LOITER_UNLIM at the last waypoint), or ``hold_s`` at the last waypoint."""
        loiters = [n for n in navs if n.command == NAV_LOITER_UNLIM]
        waypoints = [n for n in navs if n.command == NAV_WAYPOINT]
        if self.inp.hold_s is None:
            last = navs[-1]
            if last.command != NAV_LOITER_UNLIM or len(loiters) != 1:
                self.problems.append(
                    f"{name}: the vehicle must hold at its station until released (one "
                    "MAV_CMD_NAV_LOITER_UNLIM as the last navigation item; the config sets no "
                    f"[missions] hold_s), but it has {len(loiters)} loiter items and ends with command "
                    f"{last.command}"
                )
            elif waypoints and not _near(last.xyz, waypoints[-1].xyz):
                self.problems.append(
                    f"{name}: items[{last.item}] loiters at {self.where(last.xyz)}, not at its last waypoint "
                    f"{self.where(waypoints[-1].xyz)}"
                )
        else:
            if loiters:
                self.problems.append(
                    f"{name}: items[{loiters[0].item}] loiters until released, but the config's [missions] "
                    f"hold_s = {self.inp.hold_s:g} s holds that long and ends the mission"
                )
            if waypoints and abs(waypoints[-1].hold_s - self.inp.hold_s) > 0.05:
                self.problems.append(
                    f"{name}: items[{waypoints[-1].item}] holds {waypoints[-1].hold_s:g} s at the station; "
                    f"the config's [missions] hold_s is {self.inp.hold_s:g} s"
                )

    def read_mission(self, path: Path, name: str):
        """(home xyz, navigation items) of a QGroundControl plan, or None with the problem recorded."""
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            self.problems.append(f"{name}: is not a readable QGroundControl plan ({exc})")
            return None
        mission = doc.get("mission") if isinstance(doc, dict) else None
        items = mission.get("items") if isinstance(mission, dict) else None
        home = mission.get("plannedHomePosition") if isinstance(mission, dict) else None
        if doc.get("fileType") != "Plan" or not isinstance(items, list) or not _numbers(home, 2):
            self.problems.append(f"{name}: is not a QGroundControl plan (fileType Plan, mission.items, home)")
            return None
        navs, speed = [], None
        for i, item in enumerate(items):
            got = self.item(name, i, item, speed)
            if got is None:
                return None
            if isinstance(got, float):
                speed = got
            elif isinstance(got, _Nav):
                navs.append(got)
        return self.work(float(home[1]), float(home[0]), 0.0), navs

    def item(self, name: str, i: int, item: Any, speed: float | None):
        """A speed (float), a navigation item, True for a yaw item; None with a problem recorded."""
        what = f"{name}: items[{i}]"
        params = item.get("params") if isinstance(item, dict) else None
        command = item.get("command") if isinstance(item, dict) else None
        if item.get("type") != "SimpleItem" if isinstance(item, dict) else True:
            self.problems.append(f"{what} is not a SimpleItem; verify checks only what geocage writes")
            return None
        if not isinstance(params, list) or len(params) < 7:
            self.problems.append(f"{what} has no 7 params")
            return None
        if command == CONDITION_YAW:
            return True
        if command == DO_CHANGE_SPEED:
            v = params[1]
            if not _numbers([v], 1) or not v > 0:
                self.problems.append(f"{what} sets speed {v!r}; give a positive m/s")
                return None
            if v > self.inp.fleet_speed_m_s + SPEED_ROUNDING_M_S:
                self.problems.append(
                    f"{what} sets {v:g} m/s, faster than the config's fleet speed "
                    f"{self.inp.fleet_speed_m_s:g} m/s"
                )
            return float(v)
        if command not in (NAV_WAYPOINT, NAV_LOITER_UNLIM):
            self.problems.append(
                f"{what} is command {command!r}; a geocage mission holds only waypoints (16), a loiter (17), "
                "yaw (115) and change-speed (178) items"
            )
            return None
        if item.get("frame") != FRAME_GLOBAL_RELATIVE_ALT or not _numbers(params[4:7], 3):
            self.problems.append(
                f"{what} is not a position relative to home (frame 3, numeric lat, lon, altitude)"
            )
            return None
        if "Altitude" in item and (
            not _numbers([item["Altitude"]], 1) or abs(item["Altitude"] - params[6]) > 1e-6
        ):
            self.problems.append(
                f"{what}: Altitude {item['Altitude']!r} is not its params altitude {params[6]!r}"
            )
        hold = float(params[0]) if command == NAV_WAYPOINT and _numbers([params[0]], 1) else 0.0
        if command == NAV_WAYPOINT and not 0 <= hold <= 65535:
            self.problems.append(f"{what} holds {params[0]!r} s")
        return _Nav(
            i, int(command), self.work(float(params[5]), float(params[4]), -float(params[6])), hold, speed
        )

    # ------------------------------------------------------------ GPX

    def gpx(self, path: Path, legs: list[_Leg]) -> None:
        name = path.name
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError) as exc:
            self.problems.append(f"{name}: is not readable GPX ({exc})")
            return
        routes: dict[str, list] = {}
        for r, rte in enumerate(root.findall(f"{GPX_NS}rte")):
            label = (rte.findtext(f"{GPX_NS}name") or "").strip()
            pts = []
            for p, pt in enumerate(rte.findall(f"{GPX_NS}rtept")):
                try:
                    lat, lon = float(pt.get("lat")), float(pt.get("lon"))
                    ele = float(pt.findtext(f"{GPX_NS}ele") or "nan")
                except (TypeError, ValueError):
                    lat = lon = ele = math.nan
                if not all(math.isfinite(v) for v in (lat, lon, ele)):
                    self.problems.append(
                        f"{name}: route {label or r} point {p} has no finite lat, lon and ele"
                    )
                    break
                pts.append((f"route {label} point {p}", self.work(lon, lat, -ele)))
            else:
                if label in routes:
                    self.problems.append(f"{name}: two routes are named {label}")
                routes[label] = pts
        for leg in legs:
            pts = routes.pop(leg.route_name, None)
            if pts is None:
                self.problems.append(f"{name}: has no route {leg.route_name} for auv {leg.station.auv_id}")
                continue
            if not pts:
                self.problems.append(f"{name}: route {leg.route_name} has no points")
                continue
            what = f"{name} route {leg.route_name}"
            self.points += [(f"{name}: {label}", xyz) for label, xyz in pts[1:]]
            if self.route(what, leg, (pts[0][1], True), pts[1:]) is not None:
                self.crossing(what, np.asarray([xyz for _, xyz in pts]))
        for label in routes:
            self.problems.append(f"{name}: route {label!r} is no vehicle's route of the verified plan")


def _numbers(values: Any, n: int) -> bool:
    return (
        isinstance(values, list)
        and len(values) >= n
        and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values[:n]
        )
    )


def check_missions(folder: Path, summary: dict, claims: PlanClaims, phases: list[Phase], inp: Inputs, src):
    """Every problem of the mission files and routes.gpx against the verified phases (list of str)."""
    ck = _Checker(folder, inp, src)
    legs = _legs(claims, phases)
    expected: dict[Path, _Leg] = {}
    for leg in legs:
        path = (folder / leg.folder if leg.folder else folder) / f"mission-auv{leg.station.auv_id}.plan"
        expected.setdefault(path, leg)
    for path, leg in expected.items():
        if not path.is_file():
            ck.problems.append(
                f"{path.relative_to(folder).as_posix()} is missing: auv {leg.station.auv_id} holds a "
                f"{leg.cage_type} station and has no mission to fly"
            )
        else:
            ck.mission(path, leg)
    for path in sorted(folder.rglob("*.plan")):
        if path not in expected:
            ck.problems.append(
                f"{path.relative_to(folder).as_posix()} is a mission no vehicle of the verified plan flies; "
                "remove it or re-run geocage plan"
            )
    gpx = folder / "routes.gpx"
    if legs and not gpx.is_file():
        ck.problems.append("routes.gpx is missing; geocage plan writes one route per vehicle and phase")
    elif legs:
        ck.gpx(gpx, legs)
    ck.problems.extend(_summary_missions(summary, legs))
    holds = [
        (f"plan.geojson features[{st.index}]: the {pc.cage_type} {what} of auv {st.auv_id}", xyz)
        for pc in claims.phases.values()
        for st in pc.stations
        for what, xyz in (("hold", st.end_xyz), ("capture_position", st.capture_xyz))
        if xyz is not None
    ]
    # a holding vehicle keeps missions.min_water_m above and below it (the README's promise); a
    # vehicle in transit keeps in the water, never in the rock or above the surface
    ck.problems.extend(water_problems(src, holds, inp.min_water_m))
    transit = "a vehicle in transit keeps in the water, between the surface and the seabed"
    ck.problems.extend(water_problems(src, ck.points, 0.0, transit))
    return ck.problems


def _summary_missions(summary: dict, legs: list[_Leg]) -> list[str]:
    """summary.json's ``missions`` must list each phase's folder and vehicles as verified."""
    listed = summary.get("missions")
    if listed is None:
        return []
    if not isinstance(listed, list) or not all(isinstance(m, dict) for m in listed):
        return ["summary.json missions is not a list of mission sets"]
    want: dict[int, tuple[str, list[int]]] = {}
    for leg in legs:
        folder, ids = want.setdefault(leg.number, (leg.folder or ".", []))
        ids.append(leg.station.auv_id)
    got = {m.get("phase"): (m.get("folder"), sorted(m.get("auv_ids") or [])) for m in listed}
    out = []
    for number, (folder, ids) in want.items():
        if got.get(number) != (folder, sorted(ids)):
            out.append(
                f"summary.json missions lists phase {number} as {got.get(number)!r}; verify flies "
                f"{folder} with auv {sorted(ids)}"
            )
    return out


def seabed_m(src: SourceGrid, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """The seabed (m) at work-CRS points on verify's reading of the source raster.

    The bilinear depth between the four source cell centres around the point (land as 0), the
    seabed model the README promises stations and waypoints keep ``missions.min_water_m`` above.
    (The depth of the cell holding the point, taken as the cell's whole area, was the stricter
    reading: on a grid that is its own source the planner's bilinear stations sat up to 1.7 m
    below it, Firth of Lorn.) NaN where a cell used is unknown.
    """
    row, col = src.work_to_rc(np.atleast_1d(x_m), np.atleast_1d(y_m))
    rows, cols = src.shape
    depth = np.where(src.land, 0.0, src.depth_m)

    def at(r, c):
        return depth[np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1)]

    r0, c0 = np.floor(row - 0.5).astype(int), np.floor(col - 0.5).astype(int)
    ty, tx = np.clip(row - 0.5 - r0, 0, 1), np.clip(col - 0.5 - c0, 0, 1)
    bilinear = (1 - ty) * ((1 - tx) * at(r0, c0) + tx * at(r0, c0 + 1)) + ty * (
        (1 - tx) * at(r0 + 1, c0) + tx * at(r0 + 1, c0 + 1)
    )
    outside = (row < 0) | (row >= rows) | (col < 0) | (col >= cols)
    return np.where(outside, np.nan, bilinear)


def water_problems(
    src: SourceGrid,
    points: list[tuple[str, tuple[float, float, float]]],
    min_water_m: float,
    rule: str | None = None,
):
    """Points (label, work xyz) with less than ``min_water_m`` of water above or below them.

    ``rule``: what the message says the point must keep (default: the config's min_water_m).
    """
    rule = rule or f"the config's missions.min_water_m is {min_water_m:g} m"
    if not points:
        return []
    xyz = np.array([p for _, p in points], dtype=float)
    bed = seabed_m(src, xyz[:, 0], xyz[:, 1])
    back = Transformer.from_crs(src.work_crs, 4326, always_xy=True)
    out, seen = [], {}
    for (label, p), b in zip(points, bed, strict=True):
        key = (round(p[0]), round(p[1]), round(p[2], 1))
        if key in seen:  # the same point in another file: counted on the first line about it
            seen[key][1] += 1
            continue
        lon, lat = back.transform(p[0], p[1])
        where = f"({lon:.6f}, {lat:.6f}) at {p[2]:.2f} m depth"
        if not math.isfinite(b):
            out.append(f"{label} {where}: the seabed there is unknown or off {src.source}")
        elif p[2] < min_water_m - 1e-6 or b - p[2] < min_water_m - 1e-6:
            out.append(
                f"{label} {where} has {p[2]:.2f} m of water above and {b - p[2]:.2f} m below it (seabed "
                f"{b:.2f} m on {src.source}); {rule}"
            )
        else:
            continue
        seen[key] = [len(out) - 1, 0]
    for k, more in seen.values():
        if more:
            out[k] += f" (and {more} more mission items or route points there)"
    return out
