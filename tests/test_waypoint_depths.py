"""Every depth a plan writes keeps ``missions.min_water_m`` above the shallowest plausible source seabed.

The work grid a resampled raster is converted to holds the *deepest* source
depth of each cell (the entity's escape: no invented shallows). A vehicle's
waypoint must not rely on it: stations, holds and transit lines stay
``min_water_m`` above the shallowest source seabed at their point, here
taken from the source raster itself (the cell that holds the point and the
source's own bilinear seabed, whichever is shallower).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import Transformer

from tests.conftest import (
    SYN_CELL_M,
    SYN_ORIGIN_XY_M,
    SYN_SHAPE,
    run_cli,
    sample_config_text,
    synthetic_elevation,
    write_synthetic_survey,
)

NAV_WAYPOINT, NAV_LOITER_UNLIM = 16, 17
TOL_M = 0.05  # the missions' depths are rounded to centimetres


def source_seabed_m(raster: Path, lon, lat) -> np.ndarray:
    """The shallower of the source cell's depth and the source's bilinear seabed at (lon, lat); land 0."""
    with rasterio.open(raster) as ds:
        z = ds.read(1, masked=True).astype(float).filled(np.nan)
        x, y = Transformer.from_crs(4326, ds.crs, always_xy=True).transform(np.asarray(lon), np.asarray(lat))
        col, row = ~ds.transform @ (np.asarray(x, float), np.asarray(y, float))
    depth = np.maximum(-z, 0.0)  # elevation rasters: depth positive down, land 0
    rows, cols = depth.shape
    r = np.clip(np.floor(row).astype(int), 0, rows - 1)
    c = np.clip(np.floor(col).astype(int), 0, cols - 1)
    cell = depth[r, c]
    fr, fc = np.asarray(row) - 0.5, np.asarray(col) - 0.5
    r0 = np.clip(np.floor(fr).astype(int), 0, rows - 2)
    c0 = np.clip(np.floor(fc).astype(int), 0, cols - 2)
    tr, tc = np.clip(fr - r0, 0.0, 1.0), np.clip(fc - c0, 0.0, 1.0)
    top = depth[r0, c0] * (1 - tc) + depth[r0, c0 + 1] * tc
    bottom = depth[r0 + 1, c0] * (1 - tc) + depth[r0 + 1, c0 + 1] * tc
    return np.fmin(cell, top * (1 - tr) + bottom * tr)


def written_depths(out: Path) -> list[tuple[str, np.ndarray]]:
    """(what, [[lon, lat, depth_m], ...]) of every waypoint, station and transit line the plan wrote."""
    found = []
    for path in sorted(out.rglob("mission-auv*.plan")):
        for item in json.loads(path.read_text())["mission"]["items"]:
            if item.get("command") in (NAV_WAYPOINT, NAV_LOITER_UNLIM):
                lat, lon, alt = item["params"][4:7]
                found.append(
                    (f"{path.relative_to(out)} item {item['doJumpId']}", np.array([[lon, lat, -alt]]))
                )
    fc = json.loads((out / "plan.geojson").read_text())
    for f in fc["features"]:
        p, g = f["properties"], f["geometry"]
        if p["kind"] == "station":
            found.append(
                (
                    f"station of auv {p['auv_id']}",
                    np.array([[g["coordinates"][0], g["coordinates"][1], p["depth_m"]]]),
                )
            )
        elif p["kind"] == "transit":
            xyz = np.array(g["coordinates"], float)
            t = np.linspace(0.0, 1.0, 41)[:, None]
            line = np.vstack([a + t * (b - a) for a, b in itertools.pairwise(xyz)])
            line[:, 2] = -line[:, 2]
            found.append((f"transit of auv {p['auv_id']}", line))
    return found


def assert_above_source_seabed(out: Path, raster: Path, min_water_m: float) -> float:
    """Every written depth is at most the source seabed less ``min_water_m``; returns the least slack."""
    least = math.inf
    worst = ""
    for what, pts in written_depths(out):
        seabed = source_seabed_m(raster, pts[:, 0], pts[:, 1])
        deep = pts[:, 2] > 0  # points at the surface (a start) hold no water below them to keep
        if not deep.any():
            continue
        slack = seabed[deep] - min_water_m - pts[deep, 2]
        k = int(np.argmin(slack))
        if slack[k] < least:
            least = float(slack[k])
            worst = f"{what}: depth {pts[deep][k, 2]:.2f} m over a source seabed of {seabed[deep][k]:.2f} m"
    assert least >= -TOL_M, f"{worst} (min_water_m {min_water_m})"
    return least


def _plan(config: Path, out: Path, *sets: str) -> None:
    args = ["plan", config, "--out", out, "-q"]
    for s in sets:
        args += ["--set", s]
    code, _stdout, stderr, exc = run_cli(*args)
    assert exc is None and code == 0, stderr


@pytest.fixture(scope="module")
def bumpy_survey(tmp_path_factory) -> Path:
    """The synthetic survey on a grid rotated by 20 degrees, with single-cell shoals 12 m above the floor.

    The work grid is north-up, so each work cell overlaps several source
    cells: it keeps the deepest (30 m) while a shoal (18 m) lies in it.
    """
    z = synthetic_elevation()
    rows, cols = np.indices(SYN_SHAPE)
    shoal = ((rows + 2 * cols) % 3 == 0) & (z < 0)
    z = np.where(shoal, -18.0, z).astype("float32")
    # rotate about the grid's centre so the configured sighting and starts stay in its water
    half = SYN_SHAPE[0] * SYN_CELL_M / 2.0
    cx, cy = SYN_ORIGIN_XY_M[0] + half, SYN_ORIGIN_XY_M[1] - half
    transform = (
        Affine.translation(cx, cy) @ Affine.rotation(20.0) @ Affine.translation(-half, half)
        @ Affine.scale(SYN_CELL_M, -SYN_CELL_M)
    )  # fmt: skip
    return write_synthetic_survey(tmp_path_factory.mktemp("bumpy"), z=z, transform=transform)


@pytest.mark.parametrize("min_water_m", [1.0, 4.0])
def test_synthetic_shoals_finer_than_the_work_grid_keep_min_water(bumpy_survey, tmp_path, min_water_m):
    from geocage.terrain import read_terrain

    t = read_terrain(bumpy_survey.parent / "b.tif", values="elevation", nodata="unknown")
    assert t.shallow_m is not None and np.nanmax(t.depth_m - t.shallow_m) >= 11.9  # the shoals are hidden
    out = tmp_path / "out"
    _plan(bumpy_survey, out, f"missions.min_water_m={min_water_m}")
    assert any(out.rglob("mission-auv*.plan"))
    assert_above_source_seabed(out, bumpy_survey.parent / "b.tif", min_water_m)


def test_the_sample_plan_keeps_min_water_above_the_source_seabed(sample_survey, tmp_path):
    raster, coast = sample_survey
    text = sample_config_text(raster, coast)
    config = tmp_path / "sample.toml"
    config.write_text(text)
    out = tmp_path / "out"
    _plan(config, out)
    assert_above_source_seabed(out, raster, 1.0)


def test_shallow_at_is_the_least_of_the_cells_the_bilinear_seabed_draws_on():
    from geocage.terrain import make_terrain

    depth = np.array([[10.0, 20.0, 30.0], [40.0, 50.0, 60.0], [70.0, 80.0, 90.0]])
    t = make_terrain(depth, cell_size_m=10.0, origin_xy_m=(0.0, 30.0))
    t2 = type(t)(
        **{
            f: getattr(t, f)
            for f in ("depth_m", "water", "land", "unknown", "transform", "crs", "cell_size_m")
        },
        shallow_m=depth - 5.0,
    )
    # (12, 18): between the centres of cells (1, 0), (1, 1), (0, 0), (0, 1)
    assert t2.shallow_at(12.0, 18.0)[0] == pytest.approx(5.0)
    # on centre column 1 (x = 15) and centre row 2: the cells either side of the line count
    assert t2.shallow_at(15.0, 5.0)[0] == pytest.approx(min(depth[1:, 0:3].ravel()) - 5.0)
    # a grid that was not resampled: the depth of the cell holding the point
    assert t.shallow_at(12.0, 18.0)[0] == pytest.approx(50.0)
