"""Terrain: bathymetry and coastline in, one metric grid out; the embedded sample survey."""

from __future__ import annotations

from geocage.terrain.read import (
    Terrain,
    crop_terrain,
    make_terrain,
    outside_hint,
    read_terrain,
    sha256_coastline,
    sha256_file,
    work_crs_for,
)
from geocage.terrain.sample import (
    SAMPLE_COASTLINE,
    SAMPLE_RASTER,
    read_gshhg_land,
    sample_topobathy,
    write_sample,
)

__all__ = [
    "SAMPLE_COASTLINE",
    "SAMPLE_RASTER",
    "Terrain",
    "crop_terrain",
    "make_terrain",
    "outside_hint",
    "read_gshhg_land",
    "read_terrain",
    "sample_topobathy",
    "sha256_coastline",
    "sha256_file",
    "work_crs_for",
    "write_sample",
]
