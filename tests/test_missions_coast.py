"""Stations and transits keep out of the coastline's polygons and hold in enough water (#15 item 5).

A coarse raster hides shores: a water cell may hold part of an island. The
synthetic grids here are all water with 1 km cells and a land polygon no cell
centre falls in, so only the polygons can keep a route or a station off it;
the embedded sample is then checked end to end with shapely.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely.geometry import LineString, box, shape

from geocage.cover.wall import cover_wall
from geocage.errors import InfeasibleError
from geocage.reach.fields import transit_routes
from geocage.terrain import make_terrain
from tests.conftest import sample_config_text

ROOT = Path(__file__).resolve().parents[1]
X0, Y0 = 500_000.0, 6_012_000.0
CELL_M = 1000.0
ISLAND = box(505_900.0, 6_003_000.0, 506_100.0, 6_009_000.0)  # 200 m wide, between two columns of centres


def _terrain(depth_m: float = 20.0, land=None):
    t = make_terrain(np.full((12, 12), depth_m), cell_size_m=CELL_M, origin_xy_m=(X0, Y0), crs=32632)
    return dataclasses.replace(t, land_polygons=land)


def test_the_grid_cannot_see_the_island():
    t = _terrain(land=ISLAND)
    assert t.water.all()  # every cell centre is water: the raster alone would route across
    assert t.land_polygons is ISLAND


def test_a_transit_goes_around_land_a_water_cell_hides():
    start, target = np.array([[501_500.0, 6_006_500.0, 0.0]]), np.array([[510_500.0, 6_006_500.0, 5.0]])
    blind = transit_routes(_terrain(), start, target, speed_m_s=2.0).path_xyz_m(0, 0)
    assert LineString(blind[:, :2]).intersects(ISLAND)  # without the polygons: straight through it
    routes = transit_routes(_terrain(land=ISLAND), start, target, speed_m_s=2.0)
    path = routes.path_xyz_m(0, 0)
    assert not LineString(path[:, :2]).intersects(ISLAND)
    assert path[:, 1].min() < ISLAND.bounds[1] or path[:, 1].max() > ISLAND.bounds[3]  # round an end
    assert routes.length_m[0, 0] > np.linalg.norm(target - start)  # and longer for it


def test_no_station_inside_the_coastline_polygons():
    wall = LineString([(501_000.0, 6_006_500.0), (511_000.0, 6_006_500.0)])
    land = box(505_000.0, 6_006_000.0, 506_200.0, 6_007_000.0)  # the wall runs 1.2 km through it
    blind = cover_wall(_terrain(), wall, range_m=900.0, method="dp", compute_bound=False)
    assert shapely.contains_xy(land, *blind.vehicle_xyz_m[:, :2].T).any()  # the raster puts some on it
    cover = cover_wall(_terrain(land=land), wall, range_m=900.0, method="dp", compute_bound=False)
    assert not shapely.contains_xy(land, *cover.vehicle_xyz_m[:, :2].T).any()
    assert not shapely.contains_xy(land, *cover.stations_xyz_m[:, :2].T).any()


def test_stations_keep_min_water_above_and_below():
    wall = LineString([(501_000.0, 6_006_500.0), (511_000.0, 6_006_500.0)])
    for depth_m, water_m in ((20.0, 4.0), (2.5, 1.0)):
        cover = cover_wall(
            _terrain(depth_m), wall, range_m=300.0, method="dp", compute_bound=False, min_water_m=water_m
        )
        z = cover.vehicle_xyz_m[:, 2]
        assert z.min() >= water_m - 1e-9 and z.max() <= depth_m - water_m + 1e-9
    loose = cover_wall(_terrain(1.5), wall, range_m=300.0, method="dp", compute_bound=False)
    assert loose.vehicle_xyz_m[:, 2].max() < 1.0  # the default holds vehicles in 1.5 m of water
    with pytest.raises(InfeasibleError, match=r"no station fits.*missions\.min_water_m"):
        cover_wall(_terrain(1.5), wall, range_m=300.0, method="dp", compute_bound=False, min_water_m=1.0)


# ---------------------------------------------------------------- the embedded sample


@pytest.fixture(scope="module")
def sample_plan(sample_survey, tmp_path_factory):
    """``pipelines/sample.toml`` on the written sample, deployed 10 min after the sighting."""
    raster, coast = sample_survey
    base = tmp_path_factory.mktemp("sample-plan")
    text = sample_config_text(raster, coast)
    config = base / "sample.toml"
    config.write_text(text)
    out = base / "out"
    cmd = [
        sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q",
        "--set", 'fleet.deploy_time="2026-05-20T12:10:00Z"',
    ]  # fmt: skip
    proc = subprocess.run(cmd, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out, coast


def test_the_sample_plan_keeps_out_of_the_land_polygons(sample_plan):
    import geopandas as gpd

    out, coast = sample_plan
    summary = json.loads((out / "summary.json").read_text())
    land = shapely.union_all(gpd.read_file(coast).to_crs(summary["work_crs"]).geometry.values)
    to_work = Transformer.from_crs(4326, summary["work_crs"], always_xy=True)
    features = json.loads((out / "plan.geojson").read_text())["features"]
    stations = [f for f in features if f["properties"]["kind"] == "station"]
    transits = [f for f in features if f["properties"]["kind"] == "transit"]
    assert stations and len(transits) == len(stations)
    for f in stations:
        x, y = to_work.transform(*f["geometry"]["coordinates"][:2])
        assert not land.contains(shapely.Point(x, y)), f["properties"]["auv_id"]
        assert f["properties"]["depth_m"] >= 1.0  # missions.min_water_m below the surface
    for f in transits:
        xy = np.array([to_work.transform(*c[:2]) for c in shape(f["geometry"]).coords])
        assert LineString(xy).intersection(land).length == 0.0, f["properties"]["auv_id"]
    for path in out.glob("mission-auv*.plan"):  # the missions fly the same: no waypoint on land
        items = json.loads(path.read_text())["mission"]["items"]
        pts = [to_work.transform(i["params"][5], i["params"][4]) for i in items if i["command"] in (16, 17)]
        assert not shapely.contains_xy(land, *np.array(pts).T).any()
