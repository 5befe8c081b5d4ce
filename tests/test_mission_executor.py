"""Fly the written QGroundControl missions as ArduSub would, through the sightings of a two-phase plan.

The executor reads each ``mission-auv<K>.plan`` item by item: a
DO_CHANGE_SPEED sets the speed, a NAV_WAYPOINT is flown to in a straight
3-D line at that speed and then held for its param1 seconds, a
NAV_LOITER_UNLIM is flown to and held for good (nothing after it runs). Each
mission set is started when ``summary.json`` (``missions``) says, the time
the plan command prints and the README gives: ``phase1-contain/`` at the
deployment, ``phase2-capture/`` at the capture's sighting, each vehicle from
where it then is. Then, on the real Kattegat and Firth of Lorn plans:

- every containing station is manned from the containing cage's close time
  until the capture's sighting (the wall is never left open in between);
- every capturing station is reached after the later sighting and by the
  capture's close time, and the shrink starts together, once the last
  vehicle is there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer
from test_verify import real_plan

TWO_PHASE = ["kattegat", "firth_of_lorn"]
SPEED, WAYPOINT, LOITER, YAW = 178, 16, 17, 115
TOL_S = 2.0  # slack on times: the missions' coordinates are rounded to 0.1 m and holds to 0.1 s


def _t(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


@dataclass
class Flight:
    """A vehicle's track: (t, x, y, depth) knots, piecewise linear; holds for good after ``held_from``."""

    knots: list[tuple[float, float, float, float]] = field(default_factory=list)
    held_from: float = math.inf  # when it reached a loiter-unlimited item
    legs: list[dict] = field(default_factory=list)  # one per nav item: arrive, leave, position

    def at(self, t: float) -> np.ndarray:
        k = np.array(self.knots)
        return np.array([np.interp(t, k[:, 0], k[:, i]) for i in (1, 2, 3)])


def fly(doc: dict, start_s: float, start_xyz: np.ndarray, to_work: Transformer, flight: Flight) -> None:
    """Append one mission, started at ``start_s`` from ``start_xyz``, to ``flight``."""
    items = doc["mission"]["items"]
    assert items[0]["command"] == SPEED, "the mission must set its speed first"
    speed = float(items[0]["params"][1])
    t, here = start_s, np.asarray(start_xyz, float)
    if flight.knots:
        assert flight.knots[-1][0] <= t + 1e-6  # a later set starts after the earlier one's holds
    flight.knots.append((t, *here))
    flight.held_from = math.inf
    for item in items:
        command, p = item["command"], item["params"]
        if command == SPEED:
            speed = float(p[1])
            continue
        if command not in (WAYPOINT, LOITER):
            continue
        assert speed > 0
        x, y = to_work.transform(p[5], p[4])
        target = np.array([x, y, -p[6]])
        t += float(np.linalg.norm(target - here)) / speed
        here = target
        flight.knots.append((t, *here))
        hold = math.inf if command == LOITER else float(p[0])
        flight.legs.append({"command": command, "arrive_s": t, "leave_s": t + hold, "xyz": here})
        if command == LOITER:
            flight.held_from = t
            return
        t += hold
        flight.knots.append((t, *here))


def _fly_plan(folder: Path):
    summary = json.loads((folder / "summary.json").read_text())
    fc = json.loads((folder / "plan.geojson").read_text())
    to_work = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    flights: dict[int, Flight] = {}
    for m in summary["missions"]:
        start_s = _t(m["fly_from"])
        for k in m["auv_ids"]:
            doc = json.loads((folder / m["folder"] / f"mission-auv{k}.plan").read_text())
            lat, lon, _ = doc["mission"]["plannedHomePosition"]
            home = np.array([*to_work.transform(lon, lat), 0.0])
            f = flights.setdefault(k, Flight())
            if f.knots:  # a later set starts where the vehicle is: its home is the vehicle's position
                now = f.at(start_s)
                assert math.hypot(*(now[:2] - home[:2])) < 1.0, f"auv{k}: phase {m['phase']} home"
                home = now
            fly(doc, start_s, home, to_work, f)
    return summary, fc, to_work, flights


def _station_xyz(feature: dict, to_work: Transformer) -> np.ndarray:
    lon, lat, z = feature["properties"].get("vehicle") or feature["geometry"]["coordinates"]
    return np.array([*to_work.transform(lon, lat), -z])


@pytest.fixture(scope="module", params=TWO_PHASE)
def flown(request, tmp_path_factory):
    folder = real_plan(request.param, tmp_path_factory.getbasetemp())
    summary = json.loads((folder / "summary.json").read_text())
    if summary.get("decision") != "capture":
        pytest.skip(f"{request.param}: not a two-phase plan")
    return request.param, folder, *_fly_plan(folder)


def test_two_phase_plans_are_two_mission_sets_started_at_their_sightings(flown):
    _name, folder, summary, fc, _, _ = flown
    sets = summary["missions"]
    assert [(m["phase"], m["folder"], m["cage_type"]) for m in sets] == [
        (1, "phase1-contain", "containing"),
        (2, "phase2-capture", "capturing"),
    ]
    sightings = sorted(
        (f["properties"] for f in fc["features"] if f["properties"]["kind"] == "sighting"),
        key=lambda p: p["index"],
    )
    capture_sighting = sightings[summary["capture"]["sighting"]]["time"]
    assert _t(sets[1]["fly_from"]) == pytest.approx(_t(capture_sighting), abs=1e-3)
    assert _t(sets[0]["fly_from"]) >= _t(sightings[0]["time"])
    assert not list(folder.glob("mission-auv*.plan"))  # nothing at the top that could be flown at once
    for m in sets:
        assert sorted(p.name for p in (folder / m["folder"]).iterdir()) == sorted(
            f"mission-auv{k}.plan" for k in m["auv_ids"]
        )


def test_the_wall_is_manned_from_its_close_until_the_capture(flown):
    name, _folder, summary, fc, to_work, flights = flown
    close_s = _t(summary["containing"]["close_time"])
    capture_s = _t(summary["missions"][1]["fly_from"])
    keeping_m = float(summary.get("station_keeping_m") or 1.0)
    stations = [
        f for f in fc["features"]
        if f["properties"]["kind"] == "station" and f["properties"]["cage_type"] == "containing"
    ]  # fmt: skip
    assert stations
    for f in stations:
        k = f["properties"]["auv_id"]
        station = _station_xyz(f, to_work)
        flight = flights[k]
        hold = next(leg for leg in flight.legs if np.linalg.norm(leg["xyz"] - station) < 0.5)
        assert hold["arrive_s"] <= close_s + TOL_S, f"{name} auv{k} arrives late"
        for t in np.linspace(close_s, capture_s, 200):  # on station the whole time
            assert np.linalg.norm(flight.at(t) - station) <= keeping_m, f"{name} auv{k} off station at {t}"


def test_the_capture_is_flown_after_the_later_sighting_and_closes_in_time(flown):
    name, _folder, summary, fc, to_work, flights = flown
    sighting_s = _t(summary["missions"][1]["fly_from"])
    close_s = _t(summary["close_time"])
    stations = [
        f for f in fc["features"]
        if f["properties"]["kind"] == "station" and f["properties"]["cage_type"] == "capturing"
    ]  # fmt: skip
    assert stations
    arrivals, departures = [], []
    for f in stations:
        k = f["properties"]["auv_id"]
        station = _station_xyz(f, to_work)
        legs = [leg for leg in flights[k].legs if leg["arrive_s"] >= sighting_s - 1e-6]
        hold = next(leg for leg in legs if np.linalg.norm(leg["xyz"] - station) < 0.5)
        assert sighting_s <= hold["arrive_s"] <= close_s + TOL_S, f"{name} auv{k}"
        arrivals.append(hold["arrive_s"])
        departures.append(hold["leave_s"])
        end = f["properties"].get("capture_position")
        if end is not None:  # then on to the end of the shrink, held there until released
            last = flights[k].legs[-1]
            assert last["command"] == LOITER and last["leave_s"] == math.inf
            assert np.linalg.norm(last["xyz"] - np.array([*to_work.transform(*end[:2]), -end[2]])) < 0.5
    # the shrink starts together, once the last vehicle is on station
    assert min(departures) >= max(arrivals) - TOL_S
    assert max(departures) - min(departures) <= 2 * TOL_S
