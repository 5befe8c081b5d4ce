"""Terrain reading: the four real regions, sign conventions and every input error."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from pyproj import Transformer
from rasterio.transform import from_origin

from geocage.errors import CRSError, InputError
from geocage.terrain import make_terrain, read_terrain, work_crs_for
from tests.conftest import region_paths, region_terrain


def _cell_at(terrain, lon, lat):
    x, y = Transformer.from_crs(4326, terrain.crs, always_xy=True).transform(lon, lat)
    return terrain.rowcol(x, y)


def test_kattegat_projected_grid_kept_and_islands_are_land():
    t = region_terrain("kattegat")
    assert t.crs.to_epsg() == 32632
    assert t.shape == (1000, 600) and t.cell_size_m == 400.0
    assert 0.45 < t.water.mean() < 0.49  # 287,598 valid cells less the few inside GSHHG land
    # under nodata = "auto" the nodata the coastline calls water (Vendsyssel, missing from
    # land.shp, and the Limfjord) is unknown water, and its area is reported
    bathy, _ = region_paths("kattegat")
    with rasterio.open(bathy) as ds:
        nodata = ds.read(1) == ds.nodata
    assert np.all(nodata[t.unknown])
    assert t.unknown.sum() * 0.16 == pytest.approx(t.conflicts["nodata_water_km2"])
    assert 800 < t.conflicts["nodata_water_km2"] < 1000
    assert t.land[_cell_at(t, 10.60, 55.86)]  # Samsø, interior
    assert t.land[_cell_at(t, 11.55, 56.71)]  # Anholt
    assert t.land[_cell_at(t, 11.63, 55.45)]  # Zealand
    assert np.all(t.depth_m[t.water] > 0) and np.all(t.depth_m[t.land] == 0)


def test_kattegat_nodata_land_keeps_land_and_warns(caplog):
    bathy, coast = region_paths("kattegat")
    with caplog.at_level("WARNING", logger="geocage.terrain.read"):
        t = read_terrain(bathy, coast, nodata="land")
    assert not t.unknown.any()  # nodata means land here
    assert 800 < t.conflicts["nodata_water_km2"] < 1000
    assert any("lie outside the coastline's land" in r.getMessage() for r in caplog.records)


def test_kattegat_depth_is_minus_elevation():
    bathy, _ = region_paths("kattegat")
    with rasterio.open(bathy) as ds:
        elev = ds.read(1)
    t = region_terrain("kattegat")
    w = t.water
    np.testing.assert_allclose(t.depth_m[w], -elev[w].astype(float))
    assert np.nanmax(t.depth_m) == pytest.approx(106.78, abs=0.01)


def test_firth_of_lorn_nodata_outside_mask_is_unknown_water():
    t = region_terrain("firth_of_lorn")
    assert t.crs.to_epsg() == 32629
    bathy, _ = region_paths("firth_of_lorn")
    with rasterio.open(bathy) as ds:
        nodata = ds.read(1) == ds.nodata
    # PROVENANCE: 74.2 % of nodata is inside land.shp; the rest is sea outside the mask.
    assert 5_000 < t.unknown.sum() < 0.3 * nodata.sum()
    assert np.all(nodata[t.unknown])
    assert np.all(np.isnan(t.depth_m[t.unknown]))
    assert t.land[_cell_at(t, -5.80, 56.45)]  # Mull


def test_medes_ten_metre_grid_with_raster_mask_coastline():
    t = region_terrain("medes")
    assert t.cell_size_m == 10.0 and t.shape == (221, 221)
    assert 45_500 < t.water.sum() <= 46_372  # 46,372 valid cells, a few under the mask polygons
    assert t.land[_cell_at(t, 3.2215, 42.0475)]  # Meda Gran


def test_sandy_strait_geographic_is_reprojected_to_utm_and_topography_is_land():
    t = region_terrain("sandy_strait")
    assert t.crs.to_epsg() == 32756  # UTM 56S
    assert 90 < t.cell_size_m < 120
    assert 0.50 < t.water.mean() < 0.60
    bathy, _ = region_paths("sandy_strait")
    with rasterio.open(bathy) as ds:
        elev = ds.read(1)
        lon, lat = ds.xy(367, 133)
    assert elev[367, 133] > 100  # K'gari (Fraser Island) dunes
    assert t.land[_cell_at(t, lon, lat)]
    assert np.all(t.depth_m[t.water] > 0)


def _write_raster(path, data, *, crs="EPSG:32632", nodata=-9999.0, description=None):
    profile = {
        "driver": "GTiff",
        "width": data.shape[1],
        "height": data.shape[0],
        "count": 1,
        "dtype": "float32",
        "transform": from_origin(500_000, 6_000_000, 100, 100),
        "nodata": nodata,
    }
    if crs:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data.astype("float32"), 1)
        if description:
            ds.set_band_description(1, description)
    return path


def test_values_auto_reads_depth_and_elevation_rasters_alike(tmp_path):
    depth = np.full((20, 30), 40.0)
    depth[5:10, 5:10] = -9999.0
    a = read_terrain(_write_raster(tmp_path / "depth.tif", depth))
    elev = np.where(depth == -9999.0, -9999.0, -depth)
    b = read_terrain(_write_raster(tmp_path / "elev.tif", elev))
    np.testing.assert_array_equal(a.water, b.water)
    np.testing.assert_allclose(a.depth_m, b.depth_m)
    assert a.depth_m[0, 0] == 40.0 and a.land[6, 6]


def test_values_override_beats_auto(tmp_path):
    data = np.full((10, 10), 30.0)
    data[0, 0] = -5.0  # would make "auto" say elevation
    t = read_terrain(_write_raster(tmp_path / "d.tif", data), values="depth")
    assert t.depth_m[5, 5] == 30.0 and t.land[0, 0]


def test_window_reads_part_of_a_large_raster():
    bathy, coast = region_paths("kattegat")
    t = read_terrain(bathy, coast, window_lonlat=(10.3, 55.6, 11.0, 56.1))
    assert t.shape[0] < 200 and t.shape[1] < 150
    assert t.water.any() and t.land.any()


def test_utm_zone_choice_and_ups_near_poles():
    assert work_crs_for(11.0, 56.0).to_epsg() == 32632
    assert work_crs_for(153.0, -25.5).to_epsg() == 32756
    assert work_crs_for(10.0, 85.0).to_epsg() == 32661
    assert work_crs_for(10.0, -85.0).to_epsg() == 32761


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match=r"does not exist; check terrain.bathymetry"):
        read_terrain(tmp_path / "nope.tif")


def test_unreadable_raster_is_an_input_error(tmp_path):
    bad = tmp_path / "bad.tif"
    bad.write_bytes(b"not a tiff at all")
    with pytest.raises(InputError, match=r"cannot read bathymetry .*bad.tif"):
        read_terrain(bad)


def test_raster_without_crs_is_a_crs_error(tmp_path):
    path = _write_raster(tmp_path / "nocrs.tif", np.full((5, 5), 10.0), crs=None)
    with pytest.raises(CRSError, match=r"has no CRS; assign one"):
        read_terrain(path)


def test_raster_without_water_is_an_input_error(tmp_path):
    path = _write_raster(tmp_path / "land.tif", np.full((5, 5), -9999.0))
    with pytest.raises(InputError, match=r"only nodata|no water"):
        read_terrain(path)


def test_coastline_that_misses_the_raster_is_an_input_error(tmp_path):
    import geopandas as gpd
    from shapely.geometry import box

    path = _write_raster(tmp_path / "d.tif", np.full((5, 5), 10.0))
    coast = tmp_path / "far.gpkg"
    gpd.GeoDataFrame(geometry=[box(0, 0, 1, 1)], crs="EPSG:4326").to_file(coast)
    with pytest.raises(InputError, match=r"does not overlap d.tif"):
        read_terrain(path, coast)


def test_coastline_lines_are_polygonized_and_burned_as_land(tmp_path):
    import geopandas as gpd
    from shapely.geometry import LineString

    path = _write_raster(tmp_path / "d.tif", np.full((20, 20), 10.0))
    # a closed line around cells rows 10..17, cols 5..12 (100 m cells from (500000, 6000000))
    x0, y0 = 500_000 + 500, 6_000_000 - 1000
    ring = LineString([(x0, y0), (x0 + 800, y0), (x0 + 800, y0 - 800), (x0, y0 - 800), (x0, y0)])
    coast = tmp_path / "coast.geojson"
    gpd.GeoDataFrame(geometry=[ring], crs="EPSG:32632").to_file(coast)
    t = read_terrain(path, coast)
    assert t.land[10:18, 5:13].all()
    assert t.land.sum() == 64
    assert t.water[0, 0] and t.water[19, 19]


def test_bad_option_values_name_the_key(tmp_path):
    path = _write_raster(tmp_path / "d.tif", np.full((5, 5), 10.0))
    with pytest.raises(InputError, match=r"terrain.values = 'metres'"):
        read_terrain(path, values="metres")
    with pytest.raises(InputError, match=r"terrain.nodata"):
        read_terrain(path, nodata="sea")


def test_make_terrain_masks_and_depth_at_bilinear():
    t = make_terrain(np.array([[10.0, 20.0], [0.0, np.nan]]), cell_size_m=10.0)
    assert t.water.tolist() == [[True, True], [False, False]]
    assert t.land[1, 0] and t.unknown[1, 1]
    x0, y0 = t.transform @ (0.5, 0.5)
    x1, _ = t.transform @ (1.5, 0.5)
    assert t.depth_at((x0 + x1) / 2, y0)[0] == pytest.approx(15.0)


def _reference_coastline_digest(shp):
    import hashlib

    digest = hashlib.sha256()
    for suffix in (".shp", ".shx", ".dbf", ".prj", ".cpg"):
        for part in (shp.with_suffix(suffix), shp.with_suffix(suffix.upper())):
            if part.is_file():
                data = part.read_bytes()
                digest.update(suffix.encode() + len(data).to_bytes(8, "little") + data)
                break
    return digest.hexdigest()


def test_coastline_checksum_covers_the_shapefile_sidecars(tmp_path):
    import hashlib

    import geopandas as gpd
    from shapely.geometry import box

    from geocage.terrain import sha256_coastline

    path = _write_raster(tmp_path / "d.tif", np.full((20, 20), 10.0))
    coast = tmp_path / "land.shp"
    gpd.GeoDataFrame(geometry=[box(500_500, 5_999_000, 501_300, 5_999_800)], crs="EPSG:32632").to_file(coast)
    assert coast.with_suffix(".prj").is_file()
    before = read_terrain(path, coast).checksums["coastline"]
    assert before == sha256_coastline(coast) == _reference_coastline_digest(coast)
    assert before != hashlib.sha256(coast.read_bytes()).hexdigest()

    # a .prj that shifts every polygon (same .shp bytes) changes the digest
    shp_bytes = coast.read_bytes()
    coast.with_suffix(".prj").write_text(rasterio.crs.CRS.from_epsg(32633).to_wkt())
    assert coast.read_bytes() == shp_bytes
    after = sha256_coastline(coast)
    assert after != before
    assert after == _reference_coastline_digest(coast)

    # a missing sidecar is left out, not an error; a non-shapefile is its plain sha256
    coast.with_suffix(".cpg").unlink(missing_ok=True)
    assert sha256_coastline(coast) == _reference_coastline_digest(coast)
    other = tmp_path / "land.geojson"
    gpd.GeoDataFrame(geometry=[box(0, 0, 1, 1)], crs="EPSG:4326").to_file(other)
    assert sha256_coastline(other) == hashlib.sha256(other.read_bytes()).hexdigest()
