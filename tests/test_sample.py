"""The embedded sample: real Salish Sea data from installed packages."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from pyproj import Transformer

from geocage.errors import InputError
from geocage.terrain import SAMPLE_RASTER, read_gshhg_land, read_terrain, sample_topobathy, write_sample


def test_topobathy_is_north_up_with_real_salish_sea_values():
    elevation, (west, south, east, north) = sample_topobathy()
    assert elevation.shape == (91, 120)
    assert west == pytest.approx(-126.0, abs=0.05) and east == pytest.approx(-122.0, abs=0.05)
    assert south == pytest.approx(48.0, abs=0.05) and north == pytest.approx(50.0, abs=0.05)
    assert elevation.min() < -1000 and elevation.max() > 2000  # Pacific shelf and the Coast Mountains


def test_gshhg_land_has_vancouver_island():
    from shapely.geometry import Point

    land = read_gshhg_land((-126.0, 48.0, -122.0, 50.0))
    assert len(land) > 20
    assert any(p.contains(Point(-124.5, 49.3)) for p in land)  # Vancouver Island interior
    assert not any(p.contains(Point(-123.45, 49.2)) for p in land)  # Strait of Georgia


def test_sample_terrain_reads_with_water_in_the_straits(sample_survey):
    raster, coast = sample_survey
    t = read_terrain(raster, coast)
    assert t.crs.to_epsg() == 32610  # UTM 10N for a geographic source
    to_work = Transformer.from_crs(4326, t.crs, always_xy=True)
    r, c = t.rowcol(*to_work.transform(-123.45, 49.2))
    assert t.water[r, c] and t.depth_m[r, c] > 100  # Strait of Georgia is deep
    r, c = t.rowcol(*to_work.transform(-124.5, 49.3))
    assert t.land[r, c]
    with rasterio.open(raster) as ds:
        assert ds.crs.to_epsg() == 4326 and ds.count == 1
        assert np.isfinite(ds.read(1)).all()


def test_write_sample_refuses_to_overwrite(tmp_path):
    write_sample(tmp_path)
    with pytest.raises(InputError, match=r"exists; pass --overwrite"):
        write_sample(tmp_path)
    write_sample(tmp_path, overwrite=True)
    assert (tmp_path / SAMPLE_RASTER).is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".geocage-sample-")]
