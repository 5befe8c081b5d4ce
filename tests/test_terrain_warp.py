"""The conversion to the work grid only errs towards water: channels stay open, depths stay deep."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyproj import CRS, Transformer
from rasterio import features
from scipy import ndimage

from geocage.errors import InputError
from geocage.terrain import read_terrain
from tests.conftest import region_paths, region_terrain

NODATA = -9999.0


def _write(path, elevation, transform, crs):
    profile = {
        "driver": "GTiff",
        "width": elevation.shape[1],
        "height": elevation.shape[0],
        "count": 1,
        "dtype": "float32",
        "transform": transform,
        "crs": crs,
        "nodata": NODATA,
    }
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(elevation.astype("float32"), 1)
    return path


def _work_cell(terrain, src_crs, x, y):
    """(row, col) arrays of the work cells holding source points (x, y) in the source CRS."""
    tx, ty = Transformer.from_crs(src_crs, terrain.crs, always_xy=True).transform(x, y)
    col, row = ~terrain.transform @ (np.asarray(tx), np.asarray(ty))
    return np.floor(row).astype(int), np.floor(col).astype(int)


def _channels_raster(path):
    """Lon/lat land with one-cell-wide north-south water channels in every third column.

    At -25.5 deg a 0.001 deg cell is 100 m east-west and 111 m north-south;
    the work grid's 110 m cells skip about one source column in ten, so
    nearest neighbour closes some channels.
    """
    rows, cols = 200, 80
    elev = np.full((rows, cols), 5.0)
    elev[:, 2::3] = -1.6
    transform = Affine(0.001, 0.0, 152.90, 0.0, -0.001, -25.50)
    return _write(path, elev, transform, "EPSG:4326"), elev, transform


def _open_top_to_bottom(water, rows, cols):
    labels, _ = ndimage.label(water)  # 4-connected
    top = labels[rows[0], cols[0]]
    return top > 0 and top == labels[rows[-1], cols[-1]]


def test_one_cell_channels_that_nearest_neighbour_closes_stay_open(tmp_path):
    from rasterio.warp import Resampling, reproject

    path, elev, transform = _channels_raster(tmp_path / "channels.tif")
    t = read_terrain(path)
    assert t.crs.to_epsg() == 32756 and t.cell_size_m > 105  # coarser than the 100 m columns
    # the same grid by nearest neighbour (the old conversion) closes at least one channel
    nearest = np.zeros(t.shape, dtype=np.uint8)
    reproject((elev < 0).astype(np.uint8), nearest, src_transform=transform, src_crs="EPSG:4326",
              dst_transform=t.transform, dst_crs=t.crs.to_wkt(), resampling=Resampling.nearest)  # fmt: skip
    lat = -25.50 - 0.001 * (np.array([0, 199]) + 0.5)
    closed_nearest = 0
    for col in range(2, 80, 3):
        lon = 152.90 + 0.001 * (col + 0.5) * np.ones(2)
        r, c = _work_cell(t, "EPSG:4326", lon, lat)
        assert _open_top_to_bottom(t.water, r, c), f"channel in source column {col} is closed"
        closed_nearest += not _open_top_to_bottom(nearest.astype(bool), r, c)
        assert np.all(t.depth_m[r, c] == pytest.approx(1.6, abs=1e-5))
    assert closed_nearest >= 1


@st.composite
def _rasters(draw):
    rows = draw(st.integers(3, 9))
    cols = draw(st.integers(3, 9))
    wet = np.array(draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))).reshape(
        rows, cols
    )
    depth = np.array(draw(st.lists(st.floats(0.5, 60.0), min_size=rows * cols, max_size=rows * cols)))
    elev = np.where(wet, -depth.reshape(rows, cols), 3.0)
    kind = draw(st.sampled_from(["lonlat", "rotated"]))
    if kind == "lonlat":
        lat0 = draw(st.floats(-70.0, 70.0))
        lon0 = draw(st.floats(-179.0, 170.0))
        dlon = draw(st.floats(0.0005, 0.02))
        dlat = dlon * draw(st.floats(0.3, 3.0))
        transform = Affine(dlon, 0.0, lon0, 0.0, -dlat, lat0 + rows * dlat)
        crs = "EPSG:4326"
    else:
        angle = draw(st.floats(-60.0, 60.0))
        cell = draw(st.floats(20.0, 300.0))
        transform = (
            Affine.translation(500_000, 6_000_000) @ Affine.rotation(angle) @ Affine.scale(cell, -cell)
        )
        crs = "EPSG:32632"
    coast = None
    if draw(st.booleans()):
        # a land box over part of the raster, in pixel units
        r0, c0 = draw(st.floats(0, rows - 1)), draw(st.floats(0, cols - 1))
        r1, c1 = r0 + draw(st.floats(0.3, 3.0)), c0 + draw(st.floats(0.3, 3.0))
        coast = [transform @ p for p in ((c0, r0), (c1, r0), (c1, r1), (c0, r1))]
    return elev, transform, crs, coast


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_rasters())
def test_every_four_connected_source_water_path_stays_connected(case):
    import geopandas as gpd
    from shapely.geometry import Polygon

    elev, transform, crs, coast = case
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "r.tif", elev, transform, crs)
        coast_path = None
        water = elev < 0
        if coast is not None:
            poly = Polygon(coast)
            coast_path = Path(tmp) / "coast.geojson"
            gpd.GeoDataFrame(geometry=[poly], crs=crs).to_file(coast_path)
            # the source's own water: the coastline burns land where it covers a cell centre
            water &= ~features.rasterize([poly], out_shape=elev.shape, transform=transform).astype(bool)
        if not water.any():
            return
        t = read_terrain(path, coast_path)
    labels, count = ndimage.label(water)  # 4-connected source water
    rr, cc = np.nonzero(water)
    x, y = transform @ (cc + 0.5, rr + 0.5)
    wr, wc = _work_cell(t, CRS.from_user_input(crs), np.asarray(x), np.asarray(y))
    assert np.all((wr >= 0) & (wr < t.shape[0]) & (wc >= 0) & (wc < t.shape[1]))
    assert t.water[wr, wc].all()
    assert np.all(t.depth_m[wr, wc] >= -elev[rr, cc] - 1e-4)  # the deepest depth in the cell
    work_labels, _ = ndimage.label(t.water)  # 4-connected work water: the planner's connectivity
    for k in range(1, count + 1):
        hit = labels[rr, cc] == k
        assert len(np.unique(work_labels[wr[hit], wc[hit]])) == 1, "a source water path is cut"


def test_sandy_strait_one_point_six_metre_cell_is_water():
    # issue #19: the source's 1.6 m water cell near the sighting 152.91208, -25.52844
    bathy, _ = region_paths("sandy_strait")
    with rasterio.open(bathy) as ds:
        r, c = ds.index(152.91302, -25.52810)
        assert ds.read(1)[r, c] == pytest.approx(-1.63, abs=0.01)
    t = region_terrain("sandy_strait")
    wr, wc = _work_cell(t, "EPSG:4326", np.array([152.91302]), np.array([-25.52810]))
    assert t.water[wr[0], wc[0]]
    assert t.depth_m[wr[0], wc[0]] >= 1.63


def test_sandy_strait_every_source_water_cell_is_work_water_and_grid_is_kept():
    bathy, coast = region_paths("sandy_strait")
    t = region_terrain("sandy_strait")
    # GDAL's default grid (534 x 141 cells of 109.97 m), grown by the row and columns it left out
    assert t.shape == (535, 143) and t.cell_size_m == pytest.approx(109.97, abs=0.01)
    with rasterio.open(bathy) as ds:
        elev = ds.read(1)
        transform = ds.transform
    import geopandas as gpd

    land = features.rasterize(gpd.read_file(coast).geometry, out_shape=elev.shape, transform=transform)
    water = (elev < 0) & ~land.astype(bool)
    rr, cc = np.nonzero(water)
    x, y = transform @ (cc + 0.5, rr + 0.5)
    wr, wc = _work_cell(t, "EPSG:4326", np.asarray(x), np.asarray(y))
    assert t.water[wr, wc].all()


def test_projected_square_raster_in_the_work_crs_is_kept_exactly(tmp_path):
    rng = np.random.default_rng(3)
    elev = -rng.uniform(1, 50, (30, 40))
    elev[10:15, 10:20] = NODATA
    transform = Affine(25.0, 0.0, 400_000.0, 0.0, -25.0, 6_100_000.0)
    t = read_terrain(_write(tmp_path / "p.tif", elev, transform, "EPSG:32632"))
    assert t.transform == transform and t.shape == elev.shape
    np.testing.assert_array_equal(t.depth_m[t.water], -elev[elev != NODATA].astype("float32").astype(float))
    assert t.land[10:15, 10:20].all() and t.land.sum() == 50


def test_rotated_raster_is_warped_north_up_at_its_own_cell_size(tmp_path, caplog):
    elev = np.full((40, 40), -20.0)
    elev[15:25, 15:25] = 4.0  # an island, 1 km square, in the middle of the rotated grid
    transform = Affine.translation(500_000, 6_000_000) @ Affine.rotation(20.0) @ Affine.scale(100.0, -100.0)
    with caplog.at_level("WARNING", logger="geocage.terrain.read"):
        t = read_terrain(_write(tmp_path / "rot.tif", elev, transform, "EPSG:32632"))
    assert t.cell_size_m == pytest.approx(100.0)
    assert t.transform.b == 0 and t.transform.d == 0
    assert any("rotated, sheared or flipped" in r.getMessage() for r in caplog.records)
    # the island's centre is land where it really is; a point between island and frame is water
    for (c, r), want in (((20, 20), "land"), ((8, 8), "water"), ((32, 30), "water")):
        x, y = transform @ (c, r)
        wr, wc = t.rowcol(x, y)
        assert getattr(t, want)[wr, wc], (c, r, want)
    # land only where the whole work cell is island: the island's 100 m^2 x 100 cells shrink, never grow
    assert 0.6 * 100 < t.land.sum() < 100


def test_whole_world_lonlat_raster_is_refused_with_the_crop_fix(tmp_path):
    elev = np.full((180, 360), -3000.0)
    transform = Affine(1.0, 0.0, -180.0, 0.0, -1.0, 90.0)
    path = _write(tmp_path / "world.tif", elev, transform, "EPSG:4326")
    with pytest.raises(InputError, match=r"world.tif spans 360 degrees of longitude.*window_lonlat"):
        read_terrain(path)
    # a window of it is fine
    t = read_terrain(path, window_lonlat=(10.0, 54.0, 12.0, 56.0))
    assert t.water.sum() >= 8 and not t.land.any() and t.crs.to_epsg() == 32632


def test_south_up_raster_is_flipped_to_north_up(tmp_path):
    elev = np.full((20, 30), -10.0)
    elev[0:4, 0:5] = 3.0  # row 0 is the southern edge: the island is in the south-west corner
    transform = Affine(100.0, 0.0, 500_000.0, 0.0, 100.0, 5_998_000.0)
    t = read_terrain(_write(tmp_path / "south_up.tif", elev, transform, "EPSG:32632"))
    assert t.transform.e < 0 and t.shape == (20, 30) and t.cell_size_m == 100.0
    assert t.land[16:20, 0:5].all() and t.land.sum() == 20
    np.testing.assert_array_equal(t.depth_m[0:16], 10.0)


def test_sample_one_metre_cell_of_issue_19_is_water(sample_survey):
    # issue #19: the embedded sample's 1 m deep source cell at -124.16454, 49.29681 was land
    bathy, coast = sample_survey
    with rasterio.open(bathy) as ds:
        r, c = ds.index(-124.16454, 49.29681)
        assert ds.read(1)[r, c] == pytest.approx(-1.0)
    t = read_terrain(bathy, coast)
    wr, wc = _work_cell(t, "EPSG:4326", np.array([-124.16454]), np.array([49.29681]))
    assert t.water[wr[0], wc[0]] and t.depth_m[wr[0], wc[0]] >= 1.0
