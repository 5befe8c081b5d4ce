"""verify reads what the vehicles fly, and what the audit found it trusted or skipped.

Real plans of the embedded sample (a containing cage; and with a second
sighting, a containing cage and a capturing cylinder with its shrink) are
written once per module with ``geocage plan``; each test copies one and
tampers with it: the QGroundControl missions and ``routes.gpx``, a vehicle
holding two stations, a missing capture position, a station inside the rock,
a plan that is not flyable, the coastline's sidecars.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from geocage.errors import InputError
from geocage.verify import verify_plan
from tests.conftest import sample_config_text

CAPTURE_SIGHTING = '{ lon = -123.455, lat = 49.203, depth_m = 60.0, time = "2026-05-20T12:30:00Z" },\n'


def _config(raster: Path, coast: Path, out: Path, *, capture: bool) -> Path:
    text = sample_config_text(raster, coast)
    if capture:
        head, sep, tail = text.partition("sightings = [\n")
        first, nl, rest = tail.partition("\n")
        text = head + sep + first + nl + "  " + CAPTURE_SIGHTING + rest
    out.write_text(text)
    return out


def _plan(config: Path, out: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q"],
        check=True,
        capture_output=True,
    )
    return out


@pytest.fixture(scope="module")
def sample_data(tmp_path_factory) -> tuple[Path, Path]:
    from geocage.terrain import write_sample

    return write_sample(tmp_path_factory.mktemp("verify-missions-data"))


@pytest.fixture(scope="module")
def contain_plan(sample_data, tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("verify-missions-contain")
    return _plan(_config(*sample_data, base / "sample.toml", capture=False), base / "plan")


@pytest.fixture(scope="module")
def capture_plan(sample_data, tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("verify-missions-capture")
    return _plan(_config(*sample_data, base / "capture.toml", capture=True), base / "plan")


def _copy(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / "plan"))


def _read(path: Path):
    return json.loads(path.read_text())


def _write(path: Path, doc) -> None:
    path.write_text(json.dumps(doc))


def _cli(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "geocage", "verify", str(folder)], capture_output=True, text=True
    )


# ---------------------------------------------------------------- coastline sidecars


def test_coastline_digest_is_the_planners_digest(sample_data, tmp_path):
    from geocage.terrain.read import sha256_coastline
    from geocage.verify.inputs import coastline_sha256

    _, coast = sample_data
    assert coastline_sha256(coast) == sha256_coastline(coast)
    upper = tmp_path / "LAND.SHP"
    for part in coast.parent.glob(coast.stem + ".*"):
        shutil.copy(part, tmp_path / ("LAND" + part.suffix.upper()))
    assert coastline_sha256(upper) == sha256_coastline(upper)
    other = tmp_path / "land.gpkg"
    other.write_bytes(b"not a shapefile")
    assert coastline_sha256(other) == sha256_coastline(other)


def test_a_changed_prj_beside_the_coastline_is_noticed(contain_plan, sample_data):
    _, coast = sample_data
    prj = coast.with_suffix(".prj")
    original = prj.read_bytes()
    try:
        prj.write_text(original.decode().replace("WGS 84", "WGS 84 moved", 1) + " ")
        with pytest.raises(
            InputError, match=r"coastline file .*salish_sea_land\.shp \(with .*\.prj.*changed"
        ):
            verify_plan(contain_plan)
    finally:
        prj.write_bytes(original)
    verify_plan(contain_plan)  # restored: the checksum matches again


# ---------------------------------------------------------------- the files the vehicles fly


def _stations(folder: Path, cage: str = "containing") -> list[dict]:
    doc = _read(folder / "plan.geojson")
    return [
        f
        for f in doc["features"]
        if f["properties"]["kind"] == "station" and f["properties"].get("cage_type") == cage
    ]


def _mission(folder: Path, auv: int, sub: str = "") -> tuple[Path, dict]:
    path = (folder / sub if sub else folder) / f"mission-auv{auv}.plan"
    return path, _read(path)


def _first_mission(plan: Path, tmp_path: Path) -> tuple[Path, int, Path, dict]:
    """A copy of ``plan`` to tamper with: the folder, its first containing station's auv and that mission."""
    folder = _copy(plan, tmp_path)
    auv = _stations(folder)[0]["properties"]["auv_id"]
    return (folder, auv, *_mission(folder, auv))


def _fails_with(folder: Path, pattern: str) -> None:
    result = verify_plan(folder)
    assert not result.closed, result.message
    assert any(__import__("re").search(pattern, p) for p in result.problems), result.message


def _not_water(problem: str) -> bool:
    return "missions.min_water_m" not in problem


def test_the_written_plans_missions_and_routes_agree_with_verify(contain_plan, capture_plan):
    # nothing about the written files disagrees (water depths included: the planner keeps its stations
    # above the shallowest plausible source seabed)
    for folder in (contain_plan, capture_plan):
        result = verify_plan(folder)
        assert not [p for p in result.problems if _not_water(p)], result.message


def test_a_moved_station_waypoint_in_a_mission_is_a_mismatch(contain_plan, tmp_path):
    folder, auv, path, doc = _first_mission(contain_plan, tmp_path)
    for item in doc["mission"]["items"]:
        if item["command"] in (16, 17):
            item["params"][5] += 0.05  # about 3.6 km east
    _write(path, doc)
    first = verify_plan(folder).message.splitlines()[0]
    assert first.startswith("NOT CLOSED"), first  # a failing verify states its verdict first
    _fails_with(
        folder, rf"mission-auv{auv}\.plan: items\[1\] is at .* from the containing station of auv {auv}"
    )


def test_a_mission_one_metre_deeper_than_its_station_is_a_mismatch(contain_plan, tmp_path):
    folder, auv, path, doc = _first_mission(contain_plan, tmp_path)
    item = next(i for i in doc["mission"]["items"] if i["command"] == 16)
    item["params"][6] -= 1.0
    item["Altitude"] = item["params"][6]
    _write(path, doc)
    _fails_with(folder, rf"mission-auv{auv}\.plan: items\[1\] is at .* 1\.00 m in depth from")


def test_a_missing_or_an_extra_mission_file_is_a_mismatch(contain_plan, tmp_path):
    folder, auv, path, _ = _first_mission(contain_plan, tmp_path)
    shutil.move(path, folder / "mission-auv99.plan")
    result = verify_plan(folder)
    assert not result.closed
    text = "\n".join(result.problems)
    assert f"mission-auv{auv}.plan is missing" in text
    assert "mission-auv99.plan is a mission no vehicle of the verified plan flies" in text


def test_a_mission_faster_than_the_fleet_or_slower_than_timed_is_a_mismatch(contain_plan, tmp_path):
    folder, auv, path, doc = _first_mission(contain_plan, tmp_path / "fast")
    doc["mission"]["items"][0]["params"][1] = 8.0
    _write(path, doc)
    _fails_with(
        folder, rf"mission-auv{auv}\.plan: items\[0\] sets 8 m/s, faster than the config's fleet speed 4"
    )
    doc["mission"]["items"][0]["params"][1] = 1.0
    _write(path, doc)
    _fails_with(folder, rf"mission-auv{auv}\.plan: the vehicle of auv {auv} reaches its containing station")


def test_a_mission_that_stops_holding_or_holds_on_the_way_is_a_mismatch(contain_plan, tmp_path):
    folder, auv, path, doc = _first_mission(contain_plan, tmp_path)
    original = json.loads(json.dumps(doc))
    doc["mission"]["items"] = [i for i in doc["mission"]["items"] if i["command"] != 17]
    _write(path, doc)
    _fails_with(folder, rf"mission-auv{auv}\.plan: the vehicle must hold at its station until released")
    doc = original
    doc["mission"]["items"].insert(1, {**doc["mission"]["items"][-1], "command": 20})  # return to launch
    _write(path, doc)
    _fails_with(folder, rf"mission-auv{auv}\.plan: items\[1\] is command 20")


def test_a_moved_gpx_point_or_a_missing_route_is_a_mismatch(contain_plan, tmp_path):
    folder = _copy(contain_plan, tmp_path)
    auv = _stations(folder)[0]["properties"]["auv_id"]
    gpx = folder / "routes.gpx"
    text = gpx.read_text()
    head, sep, tail = text.partition(f"<name>auv{auv}</name>")
    station = tail.index("<rtept", tail.index("<rtept") + 1)
    lon_at = tail.index('lon="', station) + 5
    lon = float(tail[lon_at : tail.index('"', lon_at)])
    tail = tail[:lon_at] + f"{lon + 0.1:.6f}" + tail[tail.index('"', lon_at) :]
    gpx.write_text(head + sep + tail)
    _fails_with(
        folder, rf"routes\.gpx route auv{auv}: route auv{auv} point 1 is at .* from the containing station"
    )
    gpx.write_text(text.replace(f"<name>auv{auv}</name>", "<name>auv999</name>"))
    _fails_with(folder, rf"routes\.gpx: has no route auv{auv} for auv {auv}")


def test_capture_missions_hold_for_the_cage_and_end_where_the_shrink_ends(capture_plan, tmp_path):
    folder = _copy(capture_plan, tmp_path)
    auv = _stations(folder, "capturing")[0]["properties"]["auv_id"]
    path, doc = _mission(folder, auv, "phase2-capture")
    original = json.loads(json.dumps(doc))
    navs = [i for i in doc["mission"]["items"] if i["command"] in (16, 17)]
    for item in navs[-2:]:  # the end of the shrink and its loiter
        item["params"][4] += 0.01
    _write(path, doc)
    _fails_with(
        folder, rf"phase2-capture/mission-auv{auv}\.plan: items\[\d+\] is at .* capture_position of auv {auv}"
    )
    doc = original
    hold = [i for i in doc["mission"]["items"] if i["command"] == 16][-2]
    hold["params"][0] += 120.0
    _write(path, doc)
    _fails_with(folder, rf"phase2-capture/mission-auv{auv}\.plan: items\[\d+\] holds .* before the shrink")


# ---------------------------------------------------------------- one vehicle per station, the shrink


def test_one_vehicle_holding_two_stations_is_a_mismatch(contain_plan, tmp_path):
    folder = _copy(contain_plan, tmp_path)
    doc = _read(folder / "plan.geojson")
    st = [f for f in doc["features"] if f["properties"]["kind"] == "station"]
    a, b = st[0]["properties"]["auv_id"], st[1]["properties"]["auv_id"]
    for f in doc["features"]:
        if f["properties"].get("auv_id") == b:
            f["properties"]["auv_id"] = a
    _write(folder / "plan.geojson", doc)
    _fails_with(folder, rf"auv {a} holds two containing stations at once")


def test_a_capture_without_its_capture_positions_is_not_checked(capture_plan, tmp_path):
    for how in ("one", "all"):
        folder = _copy(capture_plan, tmp_path / how)
        doc = _read(folder / "plan.geojson")
        caps = [
            f
            for f in doc["features"]
            if f["properties"]["kind"] == "station" and f["properties"].get("cage_type") == "capturing"
        ]
        for f in caps[:1] if how == "one" else caps:
            del f["properties"]["capture_position"]
        _write(folder / "plan.geojson", doc)
        result = verify_plan(folder)
        assert not result.closed
        shrunk = next(p for p in result.phases if p["cage_type"] == "shrunk capturing")
        assert shrunk["status"] == "missing"
        assert "NOT CHECKED" in shrunk["message"] and "capture_position" in shrunk["message"]


# ---------------------------------------------------------------- water, verdicts


def _ring(tmp_path: Path, depth_of_first_m: float, *, via_m: float | None = None) -> Path:
    from test_verify import ring_scenario, write_missions, write_plan

    tmp_path.mkdir(parents=True, exist_ok=True)
    tif, stations, area, line, sighting = ring_scenario(tmp_path)  # a flat 20 m seabed
    x, y, _ = stations[0]["xyz"]
    stations[0]["xyz"] = (x, y, depth_of_first_m)
    folder = write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
    if via_m is not None:  # a transit vertex, and so a mission waypoint, at this depth on the way down
        doc = _read(folder / "plan.geojson")
        tr = next(
            f
            for f in doc["features"]
            if f["properties"]["kind"] == "transit" and f["properties"]["auv_id"] == 1
        )
        a, b = tr["geometry"]["coordinates"]
        tr["geometry"]["coordinates"] = [a, [a[0], a[1], -via_m], b]
        _write(folder / "plan.geojson", doc)
        write_missions(folder)
    return folder


def test_a_station_or_waypoint_in_the_rock_or_at_the_surface_is_a_mismatch(tmp_path):
    for depth in (19.5, 25.0, 0.5):
        result = verify_plan(_ring(tmp_path / f"d{depth}", depth))
        assert not result.closed
        assert any("features[" in p and "min_water_m is 1 m" in p for p in result.problems), result.message
        assert result.message.splitlines()[0].startswith("NOT CLOSED: "), result.message  # verdict first
    result = verify_plan(_ring(tmp_path / "via", 10.0, via_m=30.0))  # 10 m into the rock on the way down
    assert any(
        p.startswith("mission-auv1.plan: items[1]") and "keeps in the water" in p for p in result.problems
    ), result.message
    # in transit a vehicle only keeps in the water: min_water_m is what a holding vehicle keeps
    low = verify_plan(_ring(tmp_path / "low", 10.0, via_m=19.6))  # 0.4 m above the seabed
    assert not [p for p in low.problems if "water above" in p], low.message
    assert verify_plan(_ring(tmp_path / "ok", 10.0)).closed


def test_a_plan_that_is_not_flyable_says_so_with_exit_1(contain_plan, tmp_path):
    folder = _copy(contain_plan, tmp_path)
    summary = _read(folder / "summary.json")
    summary.update(flyable=False, advice="a fleet speed of at least 9 m/s would close it")
    _write(folder / "summary.json", summary)
    doc = _read(folder / "plan.geojson")
    doc["features"] = [f for f in doc["features"] if f["properties"]["kind"] not in ("station", "transit")]
    _write(folder / "plan.geojson", doc)
    for p in folder.rglob("*.plan"):
        p.unlink()
    run = _cli(folder)
    assert run.returncode == 1, run.stderr
    assert (
        run.stdout.splitlines()[0]
        == "NOT CLOSED: plan not flyable: a fleet speed of at least 9 m/s would close it"
    )


def test_a_simulated_phase_names_why_it_cannot_be_verified(contain_plan, tmp_path):
    folder = _copy(contain_plan, tmp_path)
    summary = _read(folder / "summary.json")
    summary["sighting_source"] = "detection"
    _write(folder / "summary.json", summary)
    with pytest.raises(InputError, match=r"sighting_source = 'detection'.*simulation"):
        verify_plan(folder)
    summary["sighting_source"] = "first"  # a simulation's first phase: the config's own sighting 0
    _write(folder / "summary.json", summary)
    assert verify_plan(folder).closed
