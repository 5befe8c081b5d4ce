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
        pytest.skip(
            f"{base} not available: the real {name} region ({base.name}/bathymetry.tif and {coast}) of "
            "../shared/data beside the checkout, or GEOCAGE_SHARED_DATA"
        )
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


def sample_config_text(raster: Path, coast: Path) -> str:
    """``pipelines/sample.toml`` with its data paths on a written sample (:func:`sample_survey`)."""
    text = (ROOT / "pipelines" / "sample.toml").read_text()
    text = text.replace("../out/sample-data/salish_sea.tif", str(raster))
    return text.replace("../out/sample-data/salish_sea_land.shp", str(coast))


# --- ../shared beside the checkout ----------------------------------------------------------
SHARED = SHARED_DATA.parent


def shared_path(*parts: str) -> Path:
    """A path under ../shared; skips the test (fails under CI) if it is not there.

    A clone without ../shared passes ``make test``: what needs the real
    regions or the schemas skips with the path it looked for (for the tests
    that build such paths themselves; :func:`region_paths` for the regions).
    """
    path = SHARED.joinpath(*parts)
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{path} missing: CI must have ../shared beside the checkout")
        pytest.skip(f"{path} not available (../shared is not beside the checkout)")
    return path


# --- the command line in-process, and what a refusal must look like ------------------------
def run_cli(*args: str):
    """Run ``geocage ARGS`` in this process (click's runner): (exit code, stdout, stderr, exception)."""
    from click.testing import CliRunner

    from geocage.cli import cli

    result = CliRunner().invoke(cli, [str(a) for a in args])
    exc = None if isinstance(result.exception, SystemExit) else result.exception
    return result.exit_code, result.stdout, result.stderr, exc


def assert_refused(outcome, code: int, *names: str, parent: Path | None = None) -> str:
    """The run exited ``code`` with one ``geocage:`` line naming ``names``, no traceback, nothing left.

    Returns the message line. ``parent`` is the folder the output would have
    gone in: it must be empty afterwards (no output, no temp folder).
    """
    exit_code, _stdout, stderr, exc = outcome
    assert exc is None, f"uncaught {type(exc).__name__}: {exc}"
    assert "Traceback" not in stderr
    lines = [line for line in stderr.splitlines() if line.startswith("geocage:")]
    assert len(lines) == 1, stderr
    assert exit_code == code, stderr
    assert "internal error" not in lines[0], lines[0]
    for name in names:
        assert name in lines[0], (name, lines[0])
    if parent is not None:
        assert not any(parent.iterdir()), sorted(p.name for p in parent.iterdir())
    return lines[0]


# --- a small synthetic survey that plans in a few seconds ------------------------------------
SYN_CELL_M = 50.0
SYN_ORIGIN_XY_M = (600_000.0, 6_200_000.0)  # EPSG:32632, about 55.93 N 10.62 E
SYN_SHAPE = (40, 40)
SYN_CONFIG = """name = "synthetic"
[terrain]
bathymetry = "{bathymetry}"
values = "elevation"
nodata = "unknown"

[entity]
sightings = [ {{ lon = 10.6168, lat = 55.92556, depth_m = 10.0, time = "2026-06-01T08:00:00Z" }} ]
speed_m_s = 0.5

[fleet]
speed_m_s = 3.0
deploy_time = "2026-06-01T08:05:00Z"
starts = [
  {{ lon = 10.6250, lat = 55.92994 }}, {{ lon = 10.6246, lat = 55.92096 }},
  {{ lon = 10.6288, lat = 55.92540 }}, {{ lon = 10.6088, lat = 55.92566 }},
]

[sensor]
range_m = 500.0
"""


def synthetic_elevation():
    """40 x 40 cells of 50 m: water 30 m deep, a land strip 250 m wide on the west."""
    import numpy as np

    z = np.full(SYN_SHAPE, -30.0, dtype="float32")
    z[:, :5] = 5.0
    return z


def write_raster(path: Path, z, *, crs="EPSG:32632", transform=None, nodata=-9999.0) -> Path:
    """Write ``z`` as a one-band GeoTIFF (north-up on the synthetic grid unless ``transform``)."""
    import rasterio
    from rasterio.transform import from_origin

    if transform is None:
        transform = from_origin(*SYN_ORIGIN_XY_M, SYN_CELL_M, SYN_CELL_M)
    profile = {"driver": "GTiff", "height": z.shape[0], "width": z.shape[1], "count": 1}
    profile |= {"dtype": str(z.dtype), "transform": transform, "nodata": nodata}
    if crs is not None:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z, 1)
    return path


def write_synthetic_survey(folder: Path, *, z=None, config: str = SYN_CONFIG, **raster) -> Path:
    """The synthetic raster and a config beside it in ``folder``; returns the config path."""
    folder.mkdir(parents=True, exist_ok=True)
    write_raster(folder / "b.tif", synthetic_elevation() if z is None else z, **raster)
    path = folder / "s.toml"
    path.write_text(config.format(bathymetry="b.tif"), encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def synthetic_survey(tmp_path_factory) -> Path:
    """The synthetic survey's config (read-only: copy it to change it)."""
    return write_synthetic_survey(tmp_path_factory.mktemp("synthetic"))
