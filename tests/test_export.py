"""Tests of the export stage (geocage.export.geojson, export_kml, export_qgc, export_gpx): GeoJSON, KML,
QGroundControl plans and GPX.

Each format is validated by an independent validator (geojson-pydantic, the
OGC KML 2.2 schema shipped with fastkml, the QGC plan JSON schema and the
GPX 1.1 XSD from ../shared/schemas), and each validator is shown to reject a
broken file, so a pass means something. Geometry is checked against the plan
by transforming back to the work CRS.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from _plan_fixtures import make_capturing_plan, make_containing_plan, make_fixture_terrain
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree
from pyproj import Transformer
from shapely.geometry import LineString, Polygon, shape

from geocage.errors import InputError
from geocage.export import DEGREE_DECIMALS
from geocage.export import geojson as export
from geocage.export import gpx as export_gpx
from geocage.export import kml as export_kml
from geocage.export import qgc as export_qgc
from geocage.model import Station

SCHEMAS = Path(__file__).resolve().parents[2] / "shared" / "schemas"
KML_NS = {"k": "http://www.opengis.net/kml/2.2"}
GPX_NS = {"g": "http://www.topografix.com/GPX/1/1"}

PROPERTIES = {
    "sighting": {"kind", "time", "index", "depth_m"},
    "contaminated_area": {"kind", "cage_type", "at_time", "entity_speed_m_s"},
    "cage": {"kind", "cage_type", "wall_area_m2", "length_m"},
    "station": {"kind", "auv_id", "depth_m", "sensor_range_m", "eta_s", "cage_type", "sensor_shape"},
    "transit": {"kind", "auv_id", "length_m", "eta_s"},
}
# which mission set flies a station or transit, and when (Algorithm 1: one set per phase)
MISSION_PROPERTIES = {"phase", "mission_folder", "fly_from", "on_station_by"}
PROPERTIES["station"] |= MISSION_PROPERTIES
PROPERTIES["transit"] |= MISSION_PROPERTIES
# what a cone-sensor station adds: where the vehicle holds, off the wall
CONE_PROPERTIES = {"vehicle", "cone_height_m"}


@pytest.fixture(scope="module")
def terrain():
    return make_fixture_terrain()


@pytest.fixture(scope="module", params=["containing", "capturing"])
def plan(request, terrain):
    return make_containing_plan(terrain) if request.param == "containing" else make_capturing_plan(terrain)


@pytest.fixture(scope="module")
def containing(terrain):
    return make_containing_plan(terrain)


def _to_work(plan):
    return Transformer.from_crs("EPSG:4326", plan.crs, always_xy=True)


def _positions(coords):
    if coords and isinstance(coords[0], (int, float)):
        yield coords
    else:
        for c in coords:
            yield from _positions(c)


def _schema(name: str) -> Path:
    path = SCHEMAS / name
    if not path.exists():
        pytest.skip(f"{path} missing (../shared/schemas is not beside the repo)")
    return path


# ---------------------------------------------------------------- GeoJSON


def _geojson(plan, tmp_path) -> dict:
    path = export.write_geojson(plan, tmp_path / "plan.geojson")
    return json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


def test_geojson_validates_with_geojson_pydantic(plan, tmp_path):
    geojson_pydantic = pytest.importorskip("geojson_pydantic")
    fc = _geojson(plan, tmp_path)
    parsed = geojson_pydantic.FeatureCollection.model_validate(fc)
    assert len(parsed.features) == len(fc["features"])
    broken = json.loads(json.dumps(fc))
    broken["features"][0]["geometry"]["coordinates"] = [10.9]  # a position needs >= 2 numbers
    with pytest.raises(ValueError, match="coordinates"):
        geojson_pydantic.FeatureCollection.model_validate(broken)


def test_geojson_has_no_crs_member_and_contract_properties(plan, tmp_path):
    fc = _geojson(plan, tmp_path)
    assert "crs" not in fc
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert kinds.count("station") == len(plan.stations) == 6
    assert kinds.count("transit") == len(plan.transits)
    assert kinds.count("sighting") == len(plan.sightings)
    assert kinds.count("cage") == kinds.count("contaminated_area") == 1
    for f in fc["features"]:
        assert "crs" not in f
        props = set(f["properties"])
        extra = CONE_PROPERTIES if f["properties"].get("sensor_shape") == "cone" else set()
        assert props == PROPERTIES[f["properties"]["kind"]] | extra
    cage = next(f for f in fc["features"] if f["properties"]["kind"] == "cage")
    assert cage["properties"]["cage_type"] == plan.cage_type
    assert cage["properties"]["length_m"] == pytest.approx(plan.cage_length_m, abs=0.05)
    for f in fc["features"]:
        for key in ("time", "at_time"):
            if key in f["properties"]:
                text = f["properties"][key]
                assert text.endswith("Z")
                assert datetime.fromisoformat(text).tzinfo is not None


def test_geojson_rings_follow_the_right_hand_rule(containing, tmp_path):
    fc = _geojson(containing, tmp_path)
    area = next(f for f in fc["features"] if f["properties"]["kind"] == "contaminated_area")
    polygon = shape(area["geometry"])
    assert isinstance(polygon, Polygon)
    assert len(polygon.interiors) == 1  # the rock
    assert polygon.exterior.is_ccw
    assert not polygon.interiors[0].is_ccw


def test_geojson_bbox_is_tight_and_3d_and_positions_are_lonlat(plan, tmp_path):
    fc = _geojson(plan, tmp_path)
    positions = [p for f in fc["features"] for p in _positions(f["geometry"]["coordinates"])]
    lon = [p[0] for p in positions]
    lat = [p[1] for p in positions]
    z = [p[2] if len(p) > 2 else 0.0 for p in positions]
    assert fc["bbox"] == [min(lon), min(lat), min(z), max(lon), max(lat), max(z)]
    assert all(-180 <= v <= 180 for v in lon) and all(-90 <= v <= 90 for v in lat)
    # the fixture lies at about 56N 10.9E: swapped axes would put lat near 10.9
    assert min(lat) > 55.9 and max(lat) < 56.1 and min(lon) > 10.8 and max(lon) < 11.0
    assert max(z) == 0.0 and min(z) < -10
    for value in lon + lat:
        assert round(value, DEGREE_DECIMALS) == value


def test_geojson_station_positions_round_trip_and_carry_depth(plan, tmp_path):
    fc = _geojson(plan, tmp_path)
    to_work = _to_work(plan)
    stations = {s.auv_id: s for s in plan.stations}
    for f in fc["features"]:
        if f["properties"]["kind"] != "station":
            continue
        s = stations[f["properties"]["auv_id"]]
        lon, lat, z = f["geometry"]["coordinates"]
        x, y = to_work.transform(lon, lat)
        assert math.hypot(x - s.x_m, y - s.y_m) < 0.2  # 1e-6 degree rounding
        assert z == -f["properties"]["depth_m"]
        assert f["properties"]["depth_m"] == pytest.approx(s.depth_m, abs=0.005)
        assert f["properties"]["eta_s"] == pytest.approx(s.eta_s, abs=0.05)


def test_geojson_transits_are_3d_from_surface_to_station(plan, tmp_path):
    fc = _geojson(plan, tmp_path)
    stations = {s.auv_id: s for s in plan.stations}
    transits = [f for f in fc["features"] if f["properties"]["kind"] == "transit"]
    assert len(transits) == 6
    for f in transits:
        coords = f["geometry"]["coordinates"]
        assert all(len(c) == 3 and c[2] <= 0 for c in coords)
        assert coords[-1][2] == pytest.approx(-stations[f["properties"]["auv_id"]].depth_m, abs=0.005)
    if plan.cage_type == "containing":
        assert all(f["geometry"]["coordinates"][0][2] == 0.0 for f in transits)


def test_geojson_empty_area_keeps_properties_with_null_geometry(containing, tmp_path):
    empty = dataclasses.replace(containing, contaminated_area=Polygon())
    fc = _geojson(empty, tmp_path)
    area = next(f for f in fc["features"] if f["properties"]["kind"] == "contaminated_area")
    assert area["geometry"] is None
    assert area["properties"]["entity_speed_m_s"] == 1.5


def test_geojson_rejects_a_negative_depth(containing, tmp_path):
    bad = dataclasses.replace(containing.stations[0], depth_m=-3.0)
    plan = dataclasses.replace(containing, stations=(bad, *containing.stations[1:]))
    with pytest.raises(InputError, match=r"station of vehicle 1 has depth -3.0 m"):
        export.write_geojson(plan, tmp_path / "plan.geojson")
    assert not (tmp_path / "plan.geojson").exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


# ---------------------------------------------------------------- KML


def test_kml_is_valid_ogc_kml_22(plan, tmp_path):
    from fastkml import validator

    path = export_kml.write_kml(plan, tmp_path / "plan.kml")
    assert validator.validate(file_to_validate=path) is True
    broken = tmp_path / "broken.kml"
    # <name> after <Placemark> is out of the schema's sequence order
    broken.write_text(
        path.read_text()
        .replace("<name>Stations</name>", "")
        .replace("</Folder>", "<name>late</name></Folder>", 1)
    )
    with pytest.raises(AssertionError):
        validator.validate(file_to_validate=broken)


def test_kml_layers_styles_and_station_altitudes(plan, tmp_path):
    root = etree.parse(str(export_kml.write_kml(plan, tmp_path / "plan.kml")))
    names = root.xpath("//k:Document/k:Folder/k:name/text()", namespaces=KML_NS)
    assert names == ["Sightings", "Contaminated area", "Cage", "Stations", "Transits"]
    style_ids = set(root.xpath("//k:Style/@id", namespaces=KML_NS))
    urls = {u.lstrip("#") for u in root.xpath("//k:styleUrl/text()", namespaces=KML_NS)}
    assert urls <= style_ids
    stations = root.xpath("//k:Folder[k:name='Stations']/k:Placemark", namespaces=KML_NS)
    assert len(stations) == len(plan.stations)
    depth_by_auv = {s.auv_id: s.depth_m for s in plan.stations}
    for pm in stations:
        data = {
            d.get("name"): d.findtext("k:value", namespaces=KML_NS)
            for d in pm.xpath(".//k:Data", namespaces=KML_NS)
        }
        assert PROPERTIES["station"] - {"eta_s"} <= set(data)
        assert pm.xpath("string(k:Point/k:altitudeMode)", namespaces=KML_NS) == "absolute"
        _, _, alt = map(float, pm.xpath("string(k:Point/k:coordinates)", namespaces=KML_NS).split(","))
        assert alt == pytest.approx(-depth_by_auv[int(data["auv_id"])], abs=0.005)
        assert float(data["depth_m"]) == pytest.approx(-alt)
    for kind in ("Cage", "Transits", "Contaminated area"):
        modes = root.xpath(f"//k:Folder[k:name='{kind}']//k:altitudeMode/text()", namespaces=KML_NS)
        assert modes and set(modes) == {"clampToGround"}


# ---------------------------------------------------------------- QGroundControl


def _qgc_validator():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(_schema("qgc-plan-ardusub.schema.json").read_text())
    return jsonschema.Draft202012Validator(schema)


def test_qgc_plans_are_valid_and_one_per_vehicle(plan, tmp_path):
    validator = _qgc_validator()
    paths = export_qgc.write_qgc_plans(plan, tmp_path)
    assert [p.name for p in paths] == [f"mission-auv{k}.plan" for k in range(1, 7)]
    for p in paths:
        doc = json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
        errors = sorted(validator.iter_errors(doc), key=str)
        assert errors == []
        mission = doc["mission"]
        assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
        assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 3, 12)
        assert doc["geoFence"]["version"] == doc["rallyPoints"]["version"] == 2


def test_qgc_schema_rejects_a_positive_relative_altitude(containing):
    validator = _qgc_validator()
    doc = export_qgc.qgc_plan(containing, 1)
    assert not list(validator.iter_errors(doc))
    doc["mission"]["items"][1]["params"][6] = 5.0  # 5 m above home: not a depth (item 0 sets the speed)
    assert list(validator.iter_errors(doc))


def test_qgc_items_follow_the_route_and_hold_at_the_station(containing):
    to_work = _to_work(containing)
    for station in containing.stations:
        doc = export_qgc.qgc_plan(containing, station.auv_id, hold_s=600.0)
        assert [it["doJumpId"] for it in doc["mission"]["items"]] == list(
            range(1, len(doc["mission"]["items"]) + 1)
        )
        speed, *items = doc["mission"]["items"]  # a set hold_s: no unlimited loiter after the station
        assert (speed["command"], speed["params"][:3]) == (export_qgc.MAV_CMD_DO_CHANGE_SPEED, [1, 2.0, -1])
        route = export_gpx.route_xyz_m(containing, station.auv_id)
        assert len(items) == len(route) - 1  # the start is home, not a waypoint
        for item, (x, y, depth) in zip(items, route[1:], strict=True):
            _, _, _, yaw, lat, lon, alt = item["params"]
            assert (item["command"], item["frame"], item["AltitudeMode"]) == (16, 3, 1)
            assert yaw is None and item["AMSLAltAboveTerrain"] is None and item["autoContinue"]
            assert alt == item["Altitude"] == pytest.approx(-depth, abs=0.005)
            px, py = to_work.transform(lon, lat)
            assert math.hypot(px - x, py - y) < 0.2
        assert [it["params"][0] for it in items] == [0] * (len(items) - 1) + [600.0]
        assert items[-1]["params"][6] == pytest.approx(-station.depth_m, abs=0.005)
        home_lat, home_lon, home_alt = doc["mission"]["plannedHomePosition"]
        start = next(t for t in containing.transits if t.auv_id == station.auv_id).path_xyz_m[0]
        hx, hy = to_work.transform(home_lon, home_lat)
        assert math.hypot(hx - start[0], hy - start[1]) < 0.2 and home_alt == 0
        assert doc["mission"]["cruiseSpeed"] == pytest.approx(2.0)


def test_qgc_home_option_and_errors(containing):
    doc = export_qgc.qgc_plan(containing, 2, home=(10.9, 56.0))
    assert doc["mission"]["plannedHomePosition"] == [56.0, 10.9, 0]
    items = doc["mission"]["items"]  # speed, the start kept, the route, the loiter until released
    assert len(items) == len(export_gpx.route_xyz_m(containing, 2)) + 2
    assert [items[0]["command"], items[-1]["command"]] == [178, export_qgc.MAV_CMD_NAV_LOITER_UNLIM]
    assert items[-1]["params"][4:] == items[-2]["params"][4:] and items[-2]["params"][0] == 0
    with pytest.raises(InputError, match="hold_s 70000"):
        export_qgc.qgc_plan(containing, 2, hold_s=70000)
    with pytest.raises(InputError, match=r"vehicle 9 has no station.*\[1, 2, 3, 4, 5, 6\]"):
        export_qgc.qgc_plan(containing, 9)
    no_transit = dataclasses.replace(containing, transits=())
    with pytest.raises(InputError, match="pass home="):
        export_qgc.qgc_plan(no_transit, 1)
    only_station = export_qgc.qgc_plan(no_transit, 1, home=(10.9, 56.0))["mission"]["items"]
    assert [i["command"] for i in only_station] == [178, 16, 17]  # no hidden 3600 s timeout
    assert only_station[1]["params"][0] == 0
    held = export_qgc.qgc_plan(no_transit, 1, home=(10.9, 56.0), hold_s=1200.0)["mission"]["items"]
    assert [i["command"] for i in held] == [178, 16] and held[1]["params"][0] == 1200.0


def test_route_keeps_every_transit_vertex_within_tolerance(containing):
    for transit in containing.transits:
        route = export_gpx.route_xyz_m(containing, transit.auv_id, tolerance_m=5.0)
        assert len(route) < len(transit.path_xyz_m)
        assert np.allclose(route[0], transit.path_xyz_m[0])
        line = LineString(route)  # shapely distance is 2-D; check 3-D by dense sampling
        samples = np.array([line.interpolate(f, normalized=True).coords[0] for f in np.linspace(0, 1, 4000)])
        for v in transit.path_xyz_m:
            assert np.min(np.linalg.norm(samples - v, axis=1)) <= 5.0 + 1.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-1e3, 1e3)] * 3), min_size=2, max_size=40), st.floats(0.0, 50.0))
def test_rdp_bounds_the_deviation_and_keeps_the_ends(points, tolerance_m):
    pts = np.array(points, dtype=float)
    keep = export_gpx._rdp_keep(pts, tolerance_m)
    assert keep[0] and keep[-1]
    kept = np.flatnonzero(keep)
    for a, b in itertools.pairwise(kept):
        seg = pts[b] - pts[a]
        for p in pts[a + 1 : b]:
            denom = seg @ seg
            t = 0.0 if denom == 0 else np.clip((p - pts[a]) @ seg / denom, 0, 1)
            assert np.linalg.norm(p - pts[a] - t * seg) <= tolerance_m + 1e-6


# ---------------------------------------------------------------- GPX


def _gpx_schema():
    xmlschema = pytest.importorskip("xmlschema")
    return xmlschema.XMLSchema(str(_schema("gpx-1.1.xsd")))


def test_gpx_is_valid_gpx_11(plan, tmp_path):
    schema = _gpx_schema()
    path = export_gpx.write_gpx(plan, tmp_path / "routes.gpx")
    schema.validate(str(path))
    broken = tmp_path / "broken.gpx"
    broken.write_text(path.read_text().replace("<ele>", "<ele>deep", 1))
    assert not schema.is_valid(str(broken))


def test_gpx_routes_depths_and_bounds(containing, tmp_path):
    created = datetime(2026, 6, 1, 7, 30, tzinfo=UTC)
    path = export_gpx.write_gpx(containing, tmp_path / "routes.gpx", created=created)
    root = etree.parse(str(path)).getroot()
    assert root.get("creator") == "geocage" and root.get("version") == "1.1"
    assert root.findtext("g:metadata/g:time", namespaces=GPX_NS) == "2026-06-01T07:30:00Z"
    routes = root.findall("g:rte", namespaces=GPX_NS)
    assert [r.findtext("g:name", namespaces=GPX_NS) for r in routes] == [f"auv{k}" for k in range(1, 7)]
    b = root.find("g:metadata/g:bounds", namespaces=GPX_NS)
    lo_lat, lo_lon, hi_lat, hi_lon = (float(b.get(k)) for k in ("minlat", "minlon", "maxlat", "maxlon"))
    lats, lons = [], []
    for rte in routes:
        k = int(rte.findtext("g:number", namespaces=GPX_NS))
        route = export_gpx.route_xyz_m(containing, k)
        points = rte.findall("g:rtept", namespaces=GPX_NS)
        assert len(points) == len(route)
        for pt, (_, _, depth) in zip(points, route, strict=True):
            ele = float(pt.findtext("g:ele", namespaces=GPX_NS))
            assert ele == pytest.approx(-depth, abs=0.005)
            assert pt.findtext("g:desc", namespaces=GPX_NS) == f"depth {0.0 - ele:.2f} m"
            lats.append(float(pt.get("lat")))
            lons.append(float(pt.get("lon")))
        assert points[-1].findtext("g:name", namespaces=GPX_NS) == f"auv{k}-station"
    assert (lo_lat, lo_lon, hi_lat, hi_lon) == (min(lats), min(lons), max(lats), max(lons))


def test_writers_leave_the_usual_file_mode(containing, tmp_path):
    path = export.write_geojson(containing, tmp_path / "plan.geojson")
    assert path.stat().st_mode & 0o644 == 0o644


def test_station_model_keeps_vehicle_position_for_cone_sensors(containing):
    s = containing.stations[0]
    cone = Station(
        auv_id=s.auv_id,
        x_m=s.x_m,
        y_m=s.y_m,
        depth_m=s.depth_m,
        sensor_range_m=50.0,
        cage_type="containing",
        eta_s=s.eta_s,
        vehicle_xyz_m=(s.x_m - 40.0, s.y_m, s.depth_m),
    )
    plan = dataclasses.replace(containing, stations=(cone, *containing.stations[1:]))
    route = export_gpx.route_xyz_m(plan, s.auv_id)
    assert np.allclose(route[-1], cone.vehicle_xyz_m)


def test_qgc_cone_vehicles_turn_to_face_their_station(containing):
    """A cone looks along its axis: after each hold waypoint a CONDITION_YAW faces the station."""
    import dataclasses

    from pyproj import Geod

    offsets = {s.auv_id: (30.0 * math.cos(s.auv_id), 30.0 * math.sin(s.auv_id)) for s in containing.stations}
    stations = tuple(
        dataclasses.replace(
            s, vehicle_xyz_m=(s.x_m + offsets[s.auv_id][0], s.y_m + offsets[s.auv_id][1], s.depth_m)
        )
        for s in containing.stations
    )
    cone = dataclasses.replace(
        containing,
        stations=stations,
        summary={**containing.summary, "sensor_shape": "cone", "cone_height_m": 31.0},
    )
    to_lonlat = Transformer.from_crs(cone.crs, "EPSG:4326", always_xy=True)
    validator = _qgc_validator()
    for s in stations:
        doc = export_qgc.qgc_plan(cone, s.auv_id)
        assert not list(validator.iter_errors(doc))
        items = doc["mission"]["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        yaws = [k for k, i in enumerate(items) if i["command"] == export_qgc.MAV_CMD_CONDITION_YAW]
        assert len(yaws) == 1  # right after the station waypoint, run with the hold that follows it
        assert [items[yaws[0] - 1]["command"], items[yaws[0] + 1]["command"]] == [16, 17]
        assert items[yaws[0] + 1]["params"][4:6] == items[yaws[0] - 1]["params"][4:6]
        (vlon, vlat), (slon, slat) = (
            to_lonlat.transform(*s.vehicle_xyz_m[:2]),
            to_lonlat.transform(s.x_m, s.y_m),
        )
        expected = Geod(ellps="WGS84").inv(vlon, vlat, slon, slat)[0] % 360.0
        assert abs((items[yaws[0]]["params"][0] - expected + 180) % 360 - 180) < 0.02
        grid = math.degrees(math.atan2(-offsets[s.auv_id][0], -offsets[s.auv_id][1])) % 360.0
        assert (
            abs((expected - grid + 180) % 360 - 180) < 3.0
        )  # true north is within a few degrees of grid north
        feature = next(
            f
            for f in export.plan_feature_collection(cone)["features"]
            if f["properties"]["kind"] == "station" and f["properties"]["auv_id"] == s.auv_id
        )
        assert feature["properties"]["heading_deg"] == items[yaws[0]]["params"][0]
    sphere_items = export_qgc.qgc_plan(containing, 1)["mission"]["items"]
    assert all(i["command"] != export_qgc.MAV_CMD_CONDITION_YAW for i in sphere_items)


def _with_shrink(plan, fraction: float = 0.4):
    """The capturing fixture with each station's shrink ending ``fraction`` of the way to the centre."""
    c = plan.sphere
    centre = np.array([c.centre_x_m, c.centre_y_m, c.centre_depth_m])
    stations = tuple(
        replace(
            s, capture_xyz_m=tuple(centre + (1 - fraction) * (np.array([s.x_m, s.y_m, s.depth_m]) - centre))
        )
        for s in plan.stations
    )
    return replace(plan, stations=stations)


def test_capture_missions_wait_for_the_last_vehicle_then_shrink(tmp_path):
    """A capturing station holds until its cage's last vehicle arrives, then flies to the end of
    the shrink and holds there; GeoJSON and GPX carry the same point."""
    terrain = make_fixture_terrain()
    plan = _with_shrink(make_capturing_plan(terrain))
    to_work = _to_work(plan)
    last = max(s.eta_s for s in plan.stations)
    fc = export.plan_feature_collection(plan)
    for s in plan.stations:
        items = export_qgc.qgc_plan(plan, s.auv_id, hold_s=900.0)["mission"]["items"]
        items = [it for it in items if it["command"] == export_qgc.MAV_CMD_NAV_WAYPOINT]
        waits = [it["params"][0] for it in items]
        assert waits[-2] == pytest.approx(last - s.eta_s, abs=0.1) and waits[-1] == 900.0
        assert all(w == 0 for w in waits[:-2])
        for item, xyz in ((items[-2], (s.x_m, s.y_m, s.depth_m)), (items[-1], s.capture_xyz_m)):
            px, py = to_work.transform(item["params"][5], item["params"][4])
            assert math.hypot(px - xyz[0], py - xyz[1]) < 0.2
            assert item["params"][6] == pytest.approx(-xyz[2], abs=0.005)
        route, holds = export_gpx.vehicle_route(plan, s.auv_id)
        assert np.allclose(route[-1], s.capture_xyz_m) and holds[-1] and holds[-2]
        feature = next(
            f for f in fc["features"]
            if f["properties"]["kind"] == "station" and f["properties"]["auv_id"] == s.auv_id
            and f["properties"]["cage_type"] == "capturing"
        )  # fmt: skip
        lon, lat, z = feature["properties"]["capture_position"]
        px, py = to_work.transform(lon, lat)
        assert math.hypot(px - s.capture_xyz_m[0], py - s.capture_xyz_m[1]) < 0.2
        assert z == pytest.approx(-s.capture_xyz_m[2], abs=0.005)
    validator = _qgc_validator()
    for p in export_qgc.write_qgc_plans(plan, tmp_path):
        assert sorted(validator.iter_errors(json.loads(p.read_text())), key=str) == []


def test_route_simplification_never_leaves_the_checked_legs_nor_goes_deeper():
    """The planner checked its transit's legs against land and the seabed: a simplified route may only
    drop samples along a straight leg, and never run deeper than them (a 5 m 3-D tolerance cut a
    Medes shore's corner by 2 m)."""
    from geocage.export.gpx import _rdp_keep

    corner = np.array([[0.0, 0.0, 5.0], [50.0, 3.0, 5.0], [100.0, 0.0, 5.0]])  # 3 m round a point of land
    assert _rdp_keep(corner, 5.0).all()
    over_shoal = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 8.0], [100.0, 0.0, 10.0]])  # up 2 m over a shoal
    assert _rdp_keep(over_shoal, 5.0).all()
    samples = np.array([[0, 0, 0], [25, 0, 5], [50, 0, 10], [75, 0, 10], [100, 0, 10]], dtype=float)
    # along one leg: the even descent and the level run go; the bend at 50 m stays (straight across it
    # would be shallower there, which is allowed, but 3.5 m off in 3-D is past the tolerance of 1 m)
    assert _rdp_keep(samples, 1.0).tolist() == [True, False, True, False, True]
    assert _rdp_keep(samples, 5.0).tolist() == [True, False, False, False, True]  # shallower across: safe
