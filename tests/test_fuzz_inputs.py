"""Fuzz: bad rasters, coastlines, tampered plans and bad options (issue #16).

A corpus generated here on the synthetic survey of ``tests/conftest.py``:
truncated, empty, non-raster, CRS-less, NaN and all-nodata GeoTIFFs, rotated
and sheared ones, empty, open-line and garbage coastlines, plans whose
files were tampered with, and bad ``sphere``/``table1``/``sample`` options.
Each case runs the command in-process and asserts the exit code (2 bad
input, 1 no plan), one ``geocage:`` line naming the file or key, no
traceback and nothing left beside the output.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from affine import Affine

from tests.conftest import (
    SYN_CELL_M,
    SYN_CONFIG,
    SYN_ORIGIN_XY_M,
    assert_refused,
    run_cli,
    synthetic_elevation,
    write_raster,
    write_synthetic_survey,
)


@pytest.fixture
def runs(tmp_path) -> Path:
    parent = tmp_path / "runs"
    parent.mkdir()
    return parent


def _survey(tmp_path: Path, **kwargs) -> Path:
    return write_synthetic_survey(tmp_path / "survey", **kwargs)


# --- rasters --------------------------------------------------------------------------------
def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])


RASTER_BYTES = {
    "truncated": _truncate,
    "empty file": lambda p: p.write_bytes(b""),
    "text": lambda p: p.write_text("not a raster\n"),
    "png header": lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100)),
}


@pytest.mark.parametrize("damage", sorted(RASTER_BYTES))
def test_damaged_raster_is_refused(tmp_path, runs, damage):
    config = _survey(tmp_path)
    RASTER_BYTES[damage](config.parent / "b.tif")
    assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "b.tif", parent=runs)


def _nan(z):
    return np.full_like(z, np.nan)


def _nodata(z):
    return np.full_like(z, -9999.0)


def _land(z):
    return np.full_like(z, 10.0)


RASTER_VALUES = {"all NaN": _nan, "all nodata": _nodata, "all land": _land}


@pytest.mark.parametrize("what", sorted(RASTER_VALUES))
def test_raster_without_water_is_refused(tmp_path, runs, what):
    config = _survey(tmp_path, z=RASTER_VALUES[what](synthetic_elevation()))
    assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "b.tif", parent=runs)


def test_raster_without_crs_is_refused(tmp_path, runs):
    config = _survey(tmp_path, crs=None)
    line = assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "b.tif", parent=runs)
    assert "CRS" in line


def test_sighting_on_nan_cells_is_refused(tmp_path, runs):
    z = synthetic_elevation()
    z[15:25, 15:25] = np.nan  # around the sighting (cell 20, 20)
    config = _survey(tmp_path, z=z)
    assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "sighting 0", parent=runs)


def test_sighting_outside_the_raster_is_refused(tmp_path, runs):
    config = _survey(tmp_path)
    swapped = "entity.sightings=[{lon=55.92556, lat=10.6168, depth_m=10.0, time=2026-06-01T08:00:00Z}]"
    assert_refused(
        run_cli("plan", config, "--out", runs / "o", "--set", swapped), 2, "sighting 0", "b.tif", parent=runs
    )


def test_swapped_lon_lat_is_told_the_extent_and_the_swap(tmp_path, runs):
    config = _survey(tmp_path)
    swapped = "entity.sightings=[{lon=55.92556, lat=10.6168, depth_m=10.0, time=2026-06-01T08:00:00Z}]"
    line = assert_refused(run_cli("plan", config, "--out", runs / "o", "--set", swapped), 2, parent=runs)
    assert "swap" in line


def _rotated(degrees: float) -> Affine:
    x0, y0 = SYN_ORIGIN_XY_M
    return Affine.translation(x0, y0) @ Affine.rotation(degrees) @ Affine.scale(SYN_CELL_M, -SYN_CELL_M)


@pytest.mark.parametrize(
    "transform",
    [_rotated(20.0), Affine.translation(*SYN_ORIGIN_XY_M) @ Affine.shear(15.0, 0.0) @ Affine.scale(50, -50)],
    ids=["rotated 20 degrees", "sheared 15 degrees"],
)
def test_rotated_or_sheared_raster_is_not_read_as_north_up(tmp_path, transform):
    """Refused naming the file, or warped north-up at the true cell size (not 93.97 m for 100 m)."""
    from geocage.errors import InputError
    from geocage.terrain import read_terrain

    path = write_raster(tmp_path / "b.tif", synthetic_elevation(), transform=transform)
    try:
        terrain = read_terrain(path, values="elevation", nodata="unknown")
    except InputError as exc:
        assert "b.tif" in str(exc) and "\n" not in str(exc)
        return
    assert terrain.cell_size_m == pytest.approx(SYN_CELL_M, rel=0.02)
    assert terrain.transform.b == 0 and terrain.transform.d == 0  # the grid it plans on is north-up
    for (col, row), land in (((2.5, 20.5), True), ((30.5, 20.5), False)):  # the land strip, the water
        x, y = transform @ (col, row)  # where that raster cell truly is
        c, r = (int(v) for v in ~terrain.transform @ (x, y))
        assert bool(terrain.land[r, c]) is land, (col, row)


def test_whole_world_raster_is_refused_or_warned(tmp_path, runs):
    from rasterio.transform import from_origin

    z = np.full((90, 180), -3000.0, dtype="float32")
    config = _survey(tmp_path, z=z, crs="EPSG:4326", transform=from_origin(-180, 90, 2.0, 2.0))
    outcome = run_cli("plan", config, "--out", runs / "o", "-q")
    assert outcome[0] == 2 or "window_lonlat" in outcome[2]
    if outcome[0] == 2:
        assert_refused(outcome, 2, "b.tif", parent=runs)


# --- coastlines -----------------------------------------------------------------------------
def _with_coastline(tmp_path: Path, write) -> Path:
    config = _survey(
        tmp_path,
        config=SYN_CONFIG.replace('values = "elevation"', 'coastline = "land.shp"\nvalues = "elevation"'),
    )
    write(config.parent / "land.shp")
    return config


def _gdf(geoms, path: Path, crs="EPSG:32632") -> None:
    import geopandas as gpd

    gpd.GeoDataFrame({"level": [1] * len(geoms)}, geometry=list(geoms), crs=crs).to_file(path)


def _land_box(path: Path) -> None:
    from shapely.geometry import box

    x0, y0 = SYN_ORIGIN_XY_M
    _gdf([box(x0 - 100, y0 - 2000 - 100, x0 + 250, y0 + 100)], path)


def _empty(path: Path) -> None:
    import geopandas as gpd

    gpd.GeoDataFrame({"level": []}, geometry=[], crs="EPSG:32632").to_file(path)


def _far_away(path: Path) -> None:
    from shapely.geometry import box

    _gdf([box(100_000, 100_000, 101_000, 101_000)], path)


def _garbage(path: Path) -> None:
    path.write_bytes(b"\x00\x01garbage" * 50)


def _no_sidecars(path: Path) -> None:
    _land_box(path)
    for ext in (".shx", ".dbf"):
        path.with_suffix(ext).unlink()


COASTLINES = {"empty": _empty, "far away": _far_away, "garbage": _garbage}


def test_good_coastline_baseline_loads(tmp_path):
    """The coastline corpus's baseline reads: each failure below is the damage, not the setup."""
    from geocage.config import load_config
    from geocage.terrain import read_terrain

    cfg = load_config(_with_coastline(tmp_path, _land_box))
    terrain = read_terrain(
        cfg.terrain.bathymetry, cfg.terrain.coastline, values="elevation", nodata="unknown"
    )
    assert terrain.land[:, :3].all() and terrain.water[:, 10:].all()


@pytest.mark.parametrize("what", sorted(COASTLINES))
def test_bad_coastline_is_refused(tmp_path, runs, what):
    config = _with_coastline(tmp_path, COASTLINES[what])
    assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "land.shp", parent=runs)


def test_coastline_without_sidecars_is_refused_or_read(tmp_path, runs):
    """GDAL may rebuild a missing .shx; either way no traceback and nothing left behind."""
    config = _with_coastline(tmp_path, _no_sidecars)
    outcome = run_cli("plan", config, "--out", runs / "o", "-q")
    assert outcome[3] is None and "Traceback" not in outcome[2]
    if outcome[0] == 2:
        assert_refused(outcome, 2, "land.shp", parent=runs)


def test_empty_coastline_says_it_has_no_features(tmp_path, runs):
    config = _with_coastline(tmp_path, _empty)
    line = assert_refused(run_cli("plan", config, "--out", runs / "o"), 2, "land.shp", parent=runs)
    assert "no features" in line


def test_open_coastline_lines_never_turn_the_rasters_water_into_land(tmp_path, runs, caplog):
    """An open line across the frame (a clipped coast) over valid water: the face it would make land is
    water in the raster, so it stays water (the conversion errs towards water) and a warning says so."""
    from shapely.geometry import LineString

    x0, y0 = SYN_ORIGIN_XY_M
    line = LineString([(x0 + 250, y0 + 100), (x0 + 250, y0 - 2100)])
    config = _with_coastline(tmp_path, lambda p: _gdf([line], p))
    from geocage.config import load_config
    from geocage.terrain import read_terrain

    cfg = load_config(config)
    with caplog.at_level("WARNING"):
        terrain = read_terrain(
            cfg.terrain.bathymetry, cfg.terrain.coastline, values="depth", nodata="coastline"
        )
    assert terrain.water[:, :4].all()  # the raster's water west of the line
    assert "open lines closed against the raster frame" in caplog.text


# --- no plan possible: exit 1 ---------------------------------------------------------------
def test_no_cage_possible_is_exit_1_with_what_would_make_one(tmp_path, runs):
    config = _survey(tmp_path)
    line = assert_refused(
        run_cli(
            "plan",
            config,
            "--out",
            runs / "o",
            "-q",
            "--set",
            "sensor.range_m=150",
            "--set",
            "fleet.speed_m_s=2",
        ),
        1,
        "no containing cage closes in time",
    )
    # a plan that cannot close says why in the report and summary, and leaves nothing to fly (#15)
    assert sorted(p.name for p in (runs / "o").iterdir()) == ["report.html", "summary.json"]
    assert [p.name for p in runs.iterdir()] == ["o"]
    assert "use a larger raster" in line or "add vehicles" in line


def test_no_station_fits_is_exit_1_asking_for_a_longer_range(tmp_path, runs, monkeypatch):
    """Item 12: a wall no station of this range fits (Medes at range_m = 6) is no plan, not bad input.

    The column DP is made to get stuck at every design time, as it does on
    the Medes shallows with 6 m sensors (a 5-minute plan on the real data).
    """
    import geocage.cover.solve as solve

    monkeypatch.setattr(solve, "dp_columns", lambda line, metric, radius, **kw: ([], 0.5 * line.length))
    config = _survey(tmp_path)
    line = assert_refused(
        run_cli("plan", config, "--out", runs / "o", "-q"),
        1,
        "no containing cage closes in time",
    )
    # a plan that cannot close says why in the report and summary, and leaves nothing to fly (#15)
    assert sorted(p.name for p in (runs / "o").iterdir()) == ["report.html", "summary.json"]
    assert [p.name for p in runs.iterdir()] == ["o"]
    assert "no station fits in the water near" in line and "use a longer sensor range_m" in line
    assert "move the cage" not in line


# --- tampered plans (verify) ----------------------------------------------------------------
@pytest.fixture(scope="module")
def written_plan(tmp_path_factory) -> Path:
    """One real plan on the synthetic survey (about 4 s of CPU)."""
    folder = tmp_path_factory.mktemp("plan")
    config = write_synthetic_survey(folder / "survey")
    code, _out, err, exc = run_cli("plan", config, "--out", folder / "plan", "-q")
    assert exc is None and code == 0, err
    return folder / "plan"


def _edit_json(name: str, edit):
    def apply(folder: Path) -> None:
        path = folder / name
        path.write_text(json.dumps(edit(json.loads(path.read_text()))))

    return apply


def _first_feature(edit):
    def change(doc):
        edit(doc["features"][0])
        return doc

    return _edit_json("plan.geojson", change)


def _set(key, value):
    def change(d):
        d[key] = value
        return d

    return change


def _inputs_path(value):
    def change(d):
        d["inputs"]["bathymetry"]["path"] = value
        return d

    return change


def _nan_first_coordinate(doc):
    """NaN (json.dumps writes the bare token) as the first x of every cage line's first point."""
    lines = [f for f in doc["features"] if f["geometry"]["type"] in ("LineString", "MultiLineString")]
    assert lines, "the plan has no cage line to tamper with"
    for f in lines:
        coords = f["geometry"]["coordinates"]
        point = coords[0] if f["geometry"]["type"] == "LineString" else coords[0][0]
        point[0] = float("nan")
    return doc


TAMPERED = {
    "summary not JSON": (lambda f: (f / "summary.json").write_text("{"), "summary.json"),
    "summary a list": (_edit_json("summary.json", lambda d: [d]), "summary.json"),
    "summary empty": (lambda f: (f / "summary.json").write_text(""), "summary.json"),
    "plan not JSON": (lambda f: (f / "plan.geojson").write_text("{"), "plan.geojson"),
    "plan missing": (lambda f: (f / "plan.geojson").unlink(), "plan.geojson"),
    "bad work_crs": (_edit_json("summary.json", _set("work_crs", "EPSG:999999")), "work_crs"),
    "terrain_options a list": (_edit_json("summary.json", _set("terrain_options", [1])), "terrain_options"),
    "path an integer": (_edit_json("summary.json", _inputs_path(5)), "path"),
    "inputs a string": (_edit_json("summary.json", _set("inputs", "x")), "inputs"),
    "coordinates as strings": (
        _first_feature(lambda f: f["geometry"].__setitem__("coordinates", "1,2")),
        "plan.geojson",
    ),
    "feature a string": (
        _edit_json("plan.geojson", lambda d: {**d, "features": ["x", *d["features"][1:]]}),
        "plan.geojson",
    ),
    "properties a list": (_first_feature(lambda f: f.__setitem__("properties", [1])), "plan.geojson"),
    "NaN coordinates": (_edit_json("plan.geojson", _nan_first_coordinate), "plan.geojson"),
}


@pytest.mark.parametrize(
    "case",
    sorted(TAMPERED),
)
def test_tampered_plan_is_refused_by_verify(written_plan, tmp_path, case):
    folder = tmp_path / "plan"
    shutil.copytree(written_plan, folder)
    tamper, name = TAMPERED[case]
    tamper(folder)
    before = sorted(p.name for p in folder.iterdir())
    assert_refused(run_cli("verify", folder), 2, name)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_untampered_plan_verifies(written_plan):
    """The tampered corpus's baseline: the plan as written is closed (exit 0)."""
    code, out, err, exc = run_cli("verify", written_plan)
    assert exc is None and code == 0, err + out


# --- outputs (owned by the missions contributor) --------------------------------------------
def test_out_under_a_file_is_refused_before_any_work(tmp_path, runs, monkeypatch):
    import geocage.plan.planner as planner

    def no_plan(*args, **kwargs):
        raise AssertionError("planned although --out cannot be written")

    monkeypatch.setattr(planner, "plan_scenario", no_plan)
    config = _survey(tmp_path)
    blocker = runs / "file"
    blocker.write_text("x")
    outcome = run_cli("plan", config, "--out", blocker / "o")
    blocker.unlink()
    assert_refused(outcome, 2, "file", parent=runs)


# --- sphere, table1, sample options ---------------------------------------------------------
OPTIONS = [
    (("sphere", "--auvs", "3", "--sensor-range-m", "10"), "AUV count 3"),
    (("sphere", "--auvs", "-1", "--sensor-range-m", "10"), "AUV count -1"),
    (("sphere", "--auvs", "4", "--sensor-range-m", "nan"), "sensor range nan"),
    (("sphere", "--auvs", "4", "--sensor-range-m", "inf"), "sensor range inf"),
    (("sphere", "--auvs", "4", "--sensor-range-m", "-inf"), "sensor range -inf"),
    (("sphere", "--auvs", "4", "--sensor-range-m", "0"), "sensor range 0"),
    (("sphere", "--auvs", "4", "--sensor-range-m", "1e308"), "--sensor-range-m 1e+308 is out of range"),
    (("sphere", "--auvs", "100000", "--sensor-range-m", "10"), "--auvs 100000 is over 500"),
    (("sample", "--out", "/proc/geocage-sample"), "--out /proc/geocage-sample: cannot write there"),
    (("table1", "--runs", "0"), "run count 0"),
    (("table1", "--runs", "-5"), "run count -5"),
]


@pytest.mark.parametrize(("args", "names"), OPTIONS, ids=[" ".join(a) for a, _ in OPTIONS])
def test_bad_option_is_exit_2_with_one_line(args, names):
    assert_refused(run_cli(*args), 2, names)


@pytest.mark.parametrize("value", ["four", "4.5", ""])
def test_option_of_the_wrong_type_is_a_usage_error(value):
    code, _out, err, exc = run_cli("sphere", "--auvs", value, "--sensor-range-m", "10")
    assert exc is None and code == 2 and "--auvs" in err and "Traceback" not in err


def test_sample_into_a_file_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _out, err, exc = run_cli("sample", "--out", blocker)
    assert exc is None and code == 2 and "file" in err and "Traceback" not in err
    assert blocker.read_text() == "x"


def test_unexpected_exception_is_one_line_exit_1(monkeypatch, tmp_path):
    """A bug (not bad input) is still one line and exit 1 without -v; -v shows the traceback."""
    import sys

    import geocage.capture.sphere as sphere_module

    cli_sphere = sys.modules["geocage.cli.sphere"]  # geocage.cli.sphere is also the command's name

    def boom(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(cli_sphere, "capture_sphere", boom)
    assert sphere_module.capture_sphere is not boom
    code, _out, err, exc = run_cli("sphere", "--auvs", "4", "--sensor-range-m", "10")
    assert exc is None and code == 1 and "Traceback" not in err
    assert err.strip() == (
        "geocage: internal error: ZeroDivisionError: float division by zero; "
        "run again with -v for the traceback and report it"
    )
    code, _out, err, _exc = run_cli("sphere", "--auvs", "4", "--sensor-range-m", "10", "-v")
    assert code == 1 and "Traceback" in err
