"""Coastline input: open lines closed against the frame, empty files, no land in the frame, conflicts."""

from __future__ import annotations

import geopandas as gpd
import numpy as np
import pytest
import rasterio
import shapely
from pyproj import Transformer
from rasterio.transform import from_origin

from geocage.errors import InputError
from geocage.terrain import read_terrain
from tests.conftest import region_paths


def _cell_at(terrain, lon, lat):
    x, y = Transformer.from_crs(4326, terrain.crs, always_xy=True).transform(lon, lat)
    return terrain.rowcol(x, y)


def _write_raster(path, data, *, nodata=-9999.0):
    profile = {
        "driver": "GTiff", "width": data.shape[1], "height": data.shape[0], "count": 1, "dtype": "float32",
        "transform": from_origin(500_000, 6_000_000, 100, 100), "nodata": nodata, "crs": "EPSG:32632",
    }  # fmt: skip
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data.astype("float32"), 1)
    return path


def _clipped_lines(coast, bathy):
    """The coastline as real extracts give it: land outlines as lines, cut open at the raster frame."""
    with rasterio.open(bathy) as ds:
        frame = shapely.box(*ds.bounds)
    polys = gpd.read_file(coast)
    outlines = shapely.get_parts(shapely.boundary(np.asarray(polys.geometry)))
    cut = shapely.difference(outlines, frame.exterior.buffer(1.0))
    lines = [g for g in shapely.get_parts(cut) if g.geom_type == "LineString" and g.length > 0]
    return gpd.GeoDataFrame(geometry=lines, crs=polys.crs)


def test_firth_of_lorn_open_lines_close_against_the_frame_and_mull_stays_land(tmp_path, caplog):
    bathy, coast = region_paths("firth_of_lorn")
    lines = _clipped_lines(coast, bathy)
    assert (~lines.geometry.is_closed).sum() >= 3  # Mull, the mainland and Lismore run off the map
    path = tmp_path / "lines.shp"
    lines.to_file(path)
    polygons = read_terrain(bathy, coast, nodata="coastline")
    with caplog.at_level("WARNING", logger="geocage.terrain.read"):
        t = read_terrain(bathy, path, nodata="coastline")
    assert any("closed against the raster frame" in r.getMessage() for r in caplog.records)
    assert t.land[_cell_at(t, -5.80, 56.45)]  # Mull
    assert polygons.land[_cell_at(t, -5.535, 56.50)]
    assert t.land[_cell_at(t, -5.535, 56.50)]  # the mainland north of Oban
    assert t.water[_cell_at(t, -5.635, 56.418)]  # the sighting's channel
    # the same cells as with the polygons, bar the 1 m strip cut off at the frame
    assert abs(int(t.unknown.sum()) - int(polygons.unknown.sum())) < 0.02 * polygons.unknown.sum()
    assert np.mean(t.land == polygons.land) > 0.995


def test_open_lines_that_end_inside_the_frame_are_named_in_a_warning(tmp_path, caplog):
    path = _write_raster(tmp_path / "d.tif", np.full((20, 20), 10.0))
    coast = tmp_path / "dangling.geojson"
    line = shapely.LineString([(500_500, 5_999_500), (501_000, 5_999_000)])
    gpd.GeoDataFrame(geometry=[line], crs="EPSG:32632").to_file(coast)
    with caplog.at_level("WARNING", logger="geocage.terrain.read"):
        t = read_terrain(path, coast)
    assert t.water.all()
    assert any("end inside the raster frame" in r.getMessage() and "Polygonize" in r.getMessage()
               for r in caplog.records)  # fmt: skip


def test_empty_coastline_says_it_has_no_features(tmp_path):
    path = _write_raster(tmp_path / "d.tif", np.full((5, 5), 10.0))
    coast = tmp_path / "empty.shp"
    gpd.GeoDataFrame(geometry=gpd.GeoSeries([], crs="EPSG:32632")).to_file(coast)
    with pytest.raises(InputError, match=r"empty.shp has no features"):
        read_terrain(path, coast)


def test_open_sea_raster_inside_the_coastline_area_is_not_refused(tmp_path):
    # a 2 km square of open sea, with the coastline of the surrounding area given
    path = _write_raster(tmp_path / "sea.tif", np.full((20, 20), 30.0))
    coast = tmp_path / "coast.geojson"
    islands = [
        shapely.box(490_000, 5_990_000, 495_000, 5_995_000),
        shapely.box(505_000, 6_005_000, 506_000, 6_006_000),
    ]
    gpd.GeoDataFrame(geometry=islands, crs="EPSG:32632").to_file(coast)
    t = read_terrain(path, coast)
    assert t.water.all()


def _block_with_half_coastline(tmp_path):
    data = np.full((20, 20), 10.0)
    data[5:10, 4:14] = -9999.0  # 50 nodata cells (0.5 km2)
    coast = tmp_path / "coast.geojson"
    # land over the left half of the block (cols 4..8), so cols 9..13 are nodata the coastline calls water
    land = shapely.box(500_000 + 400, 6_000_000 - 1000, 500_000 + 900, 6_000_000 - 500)
    gpd.GeoDataFrame(geometry=[land], crs="EPSG:32632").to_file(coast)
    return _write_raster(tmp_path / "d.tif", data), coast


def test_nodata_the_coastline_calls_water_is_unknown_under_auto(tmp_path):
    path, coast = _block_with_half_coastline(tmp_path)
    t = read_terrain(path, coast)
    assert t.land[5:10, 4:9].all()
    assert t.unknown[5:10, 9:14].all() and t.unknown.sum() == 25
    assert t.conflicts["nodata_water_km2"] == pytest.approx(0.25)
    (place,) = t.conflicts["nodata_water_places"]
    x, y = Transformer.from_crs(4326, 32632, always_xy=True).transform(place["lon"], place["lat"])
    assert 500_000 + 900 <= x <= 500_000 + 1400 and 6_000_000 - 1000 <= y <= 6_000_000 - 500
    assert t.conflicts["land_over_water_km2"] == 0.0


def test_nodata_land_keeps_the_conflict_as_land_with_a_warning(tmp_path, caplog):
    path, coast = _block_with_half_coastline(tmp_path)
    with caplog.at_level("WARNING", logger="geocage.terrain.read"):
        t = read_terrain(path, coast, nodata="land")
    assert t.land[5:10, 4:14].all() and not t.unknown.any()
    assert t.conflicts["nodata_water_km2"] == pytest.approx(0.25)
    assert any("0.250 km2 of nodata lie outside the coastline" in r.getMessage() for r in caplog.records)


def test_coastline_over_valid_water_is_reported(tmp_path):
    path = _write_raster(tmp_path / "d.tif", np.full((20, 20), 10.0))
    coast = tmp_path / "coast.geojson"
    gpd.GeoDataFrame(
        geometry=[shapely.box(500_000, 5_999_700, 500_300, 6_000_000)], crs="EPSG:32632"
    ).to_file(coast)
    t = read_terrain(path, coast)
    assert t.land[0:3, 0:3].all() and t.land.sum() == 9
    assert t.conflicts["land_over_water_km2"] == pytest.approx(0.09)
