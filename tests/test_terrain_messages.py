"""Terrain messages (#16 item 9): swapped lon/lat, a missing absolute path."""

from __future__ import annotations

from pathlib import Path

import pytest
from pyproj import Transformer

from geocage.config import load_config
from geocage.errors import InputError
from geocage.plan.planner import prepare_scenario
from geocage.terrain import make_terrain, outside_hint
from tests.conftest import SHARED_DATA, region_terrain

ROOT = Path(__file__).resolve().parents[1]


def test_swapped_lon_lat_gets_the_extent_and_the_swap():
    t = region_terrain("kattegat")
    x, y = Transformer.from_crs(4326, t.crs, always_xy=True).transform(55.35, 10.95)  # lat, lon swapped
    hint = outside_hint(t, x, y)
    assert "its extent is lon 9.44853 to 13.48764, lat 53.82869 to 57.49182" in hint
    assert "lon and lat look swapped: try lon = 10.95000, lat = 55.35000" in hint
    x, y = Transformer.from_crs(4326, t.crs, always_xy=True).transform(20.0, 55.0)  # just outside, east
    assert "swapped" not in outside_hint(t, x, y) and "its extent" in outside_hint(t, x, y)
    assert outside_hint(make_terrain([[5.0]]), 0.0, 0.0) == ""


def test_plan_with_swapped_sighting_says_swap(tmp_path):
    region_terrain("kattegat")  # skips without ../shared/data
    text = (ROOT / "pipelines" / "kattegat.toml").read_text()
    text = text.replace('"../../shared/data/', f'"{SHARED_DATA}/').replace(
        "lon = 10.75, lat = 55.80", "lon = 55.80, lat = 10.75"
    )
    path = tmp_path / "swapped.toml"
    path.write_text(text)
    cfg = load_config(path)
    with pytest.raises(
        InputError, match=r"sighting 0 .*lies outside bathymetry.tif \(its extent is lon.*swapped"
    ):
        prepare_scenario(cfg)


def test_missing_absolute_path_is_not_told_to_be_relative(tmp_path):
    text = (ROOT / "pipelines" / "medes.toml").read_text()
    bathy = tmp_path / "nowhere" / "bathymetry.tif"
    text = text.replace('"../../shared/data/medes_islands_catalonia/bathymetry.tif"', f'"{bathy}"')
    cfg = tmp_path / "abs.toml"
    cfg.write_text(text)
    with pytest.raises(InputError) as info:
        load_config(cfg)
    assert f"{bathy} does not exist; check the path" in str(info.value)
    assert "relative" not in str(info.value)
