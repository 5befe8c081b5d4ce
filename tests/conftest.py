"""Shared test fixtures: the real regions in ../shared/data and a sample survey."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GEOCAGE_SHARED_DATA", ROOT.parent / "shared" / "data"))

# region -> (folder, coastline file, read_terrain keyword options)
REGIONS: dict[str, tuple[str, str, dict]] = {
    "kattegat": ("kattegat_danish_straits", "land.shp", {}),
    "firth_of_lorn": ("firth_of_lorn_scotland", "land.shp", {}),
    "medes": ("medes_islands_catalonia", "land_from_raster_mask.shp", {"nodata": "land"}),
    "sandy_strait": ("sandy_strait_queensland", "land.shp", {}),
}


def region_paths(name: str) -> tuple[Path, Path]:
    """(bathymetry.tif, coastline) of a region; skips if ../shared/data is absent."""
    folder, coast, _ = REGIONS[name]
    base = SHARED_DATA / folder
    if not (base / "bathymetry.tif").is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{base} missing: CI must have ../shared beside the checkout")
        pytest.skip(f"{base} not available")
    return base / "bathymetry.tif", base / coast


_TERRAIN_CACHE: dict[str, object] = {}


def region_terrain(name: str):
    """The region's Terrain, read once per test session."""
    from geocage.terrain import read_terrain

    if name not in _TERRAIN_CACHE:
        bathy, coast = region_paths(name)
        _TERRAIN_CACHE[name] = read_terrain(bathy, coast, **REGIONS[name][2])
    return _TERRAIN_CACHE[name]


@pytest.fixture(scope="session")
def sample_survey(tmp_path_factory) -> tuple[Path, Path]:
    """The embedded sample survey written once per session."""
    from geocage.terrain import write_sample

    return write_sample(tmp_path_factory.mktemp("sample"))
