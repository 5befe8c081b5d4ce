"""Tests of geocage.report.page (without a browser) and of report.outputs.write_plan_files.

The report must be one offline file: no script or style sheet from a URL, the
vendored Leaflet inlined, the bathymetry overlay placed exactly (checked cell
by cell through the Web-Mercator formula on the fixture and the real
regions), the depth profile equal to Terrain.depth_at along the cage. The set
of plan files is written all or nothing.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from _plan_fixtures import make_capturing_plan, make_containing_plan, make_fixture_terrain
from matplotlib.figure import Figure
from matplotlib.image import imread
from pyproj import CRS, Transformer

from geocage.errors import CRSError, InputError
from geocage.export import qgc as export_qgc
from geocage.report import outputs
from geocage.report import page as report

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
REGIONS = [
    "kattegat_danish_straits",
    "firth_of_lorn_scotland",
    "medes_islands_catalonia",
    "sandy_strait_queensland",
]


@pytest.fixture(scope="module")
def terrain():
    return make_fixture_terrain()


@pytest.fixture(scope="module")
def containing(terrain):
    return make_containing_plan(terrain)


@pytest.fixture(scope="module")
def capturing(terrain):
    return make_capturing_plan(terrain)


@pytest.fixture(scope="module")
def page(containing, terrain):
    extra = Figure(figsize=(3, 2))
    extra.add_subplot().plot([4, 6, 12], [1.0, 1.2, 1.5])
    return report.report_html(containing, terrain, figures={"Cage radius against N": extra})


# ---------------------------------------------------------------- offline page


def test_report_loads_nothing_from_the_network(page):
    assert not re.search(r"<script[^>]*\bsrc=", page)
    assert not re.search(r"<link[^>]*\bhref=", page)
    assert not re.search(r"\b(src|href)=['\"]?(https?:)?//", page.split("<script>", 1)[0])
    assert "cdn.jsdelivr" not in page and "cdnjs" not in page and "code.jquery" not in page
    assert "Leaflet 1.9.4" in page  # the vendored copy, inlined
    assert "L.Control.Measure" in page
    assert "sourceMappingURL" not in page
    assert "url(images/" not in page  # CSS images became data: URIs


def test_report_has_layers_legend_table_and_figures(page, containing):
    for name in ("Bathymetry", "Land", "Contaminated area", "Cage", "Stations", "Transits", "Sightings"):
        assert f'"{name}"' in page  # layer-control entry
    assert "Capture sphere" not in page
    assert "geocage-legend" in page and "Depth (m)" in page
    assert "containment_margin_s" in page and "EPSG:32632" in page
    for s in containing.stations:
        assert f"depth {s.depth_m:.1f} m" in page  # the station popups
    cage_tip = f"length {containing.cage_length_m:,.0f} m, wall area {containing.wall_area_m2:,.0f} m²"
    assert cage_tip in page
    images = re.findall(r"<img alt='([^']*)' src='data:image/png;base64,([^']+)'", page)
    assert [alt for alt, _ in images] == [
        "Seabed along the cage wall",
        "Timeline: vehicles against the entity",  # the fixture has no search: no search plot
        "Cage radius against N",
    ]
    for _, data in images:
        assert imread(io.BytesIO(base64.b64decode(data))).shape[2] in (3, 4)


def test_report_of_a_capturing_plan_draws_the_sphere(capturing, terrain):
    page = report.report_html(capturing, terrain, figures={"raw png": _png_bytes()})
    assert '"Capture sphere"' in page
    assert f"radius {capturing.sphere.radius_m:,.1f} m" in page
    assert "alt='raw png'" in page
    # the top and bottom stations share a position, hence one marker listing both
    assert re.search(r"geocage-station geocage-auv-5 geocage-auv-6", page)


def _png_bytes() -> bytes:
    fig = Figure(figsize=(1, 1))
    fig.add_subplot().plot([0, 1])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def test_report_refuses_a_plan_in_another_crs(containing, terrain):
    other = dataclasses.replace(containing, crs=CRS.from_epsg(32633))
    with pytest.raises(CRSError, match="differs from terrain CRS EPSG:32632"):
        report.report_html(other, terrain)


def test_unvendored_cdn_resources_are_refused(containing, terrain, monkeypatch):
    import folium.plugins

    monkeypatch.setattr(
        folium.plugins.MeasureControl,
        "default_js",
        [("leaflet_measure_js", "x"), ("new_plugin", "https://cdn.example/p.js")],
    )
    with pytest.raises(RuntimeError, match=r"needs https://cdn.example/p.js; vendor it"):
        report.report_html(containing, terrain)


# ---------------------------------------------------------------- bathymetry overlay


def _overlay_pixels(terrain):
    url, ((south, west), (north, east)), vmax_m = report.bathymetry_overlay(terrain)
    rgba = (imread(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))) * 255).round().astype(np.uint8)
    return rgba, (south, west, north, east), vmax_m


def _mercator_y(lat):
    return np.log(np.tan(np.pi / 4 + np.radians(lat) / 2))


def _classes_agree(terrain, sample_count=400, seed=0) -> float:
    """Share of sampled interior cells whose overlay pixel has the cell's class colour."""
    rgba, (south, west, north, east), _ = _overlay_pixels(terrain)
    height, width = rgba.shape[:2]
    klass = np.where(terrain.land, 1, np.where(terrain.unknown, 2, 0))
    same = np.ones_like(klass, dtype=bool)  # a 3x3 block of one class: immune to resampling at edges
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            same &= np.roll(klass, (dr, dc), axis=(0, 1)) == klass
    same[[0, -1], :] = same[:, [0, -1]] = False
    rows, cols = np.nonzero(same)
    pick = np.random.default_rng(seed).choice(len(rows), size=min(sample_count, len(rows)), replace=False)
    to_lonlat = Transformer.from_crs(terrain.crs, "EPSG:4326", always_xy=True)
    x, y = terrain.transform @ (cols[pick] + 0.5, rows[pick] + 0.5)
    lon, lat = to_lonlat.transform(x, y)
    px = ((np.asarray(lon) - west) / (east - west) * width).astype(int)
    py = (
        (_mercator_y(north) - _mercator_y(np.asarray(lat)))
        / (_mercator_y(north) - _mercator_y(south))
        * height
    ).astype(int)
    pixels = rgba[np.clip(py, 0, height - 1), np.clip(px, 0, width - 1)]
    expected = klass[rows[pick], cols[pick]]
    is_land = np.all(pixels == report.LAND_RGBA, axis=1)
    is_unknown = np.all(pixels == report.UNKNOWN_RGBA, axis=1)
    got = np.where(is_land, 1, np.where(is_unknown, 2, 0))
    return float(np.mean(got == expected))


def test_overlay_is_placed_by_web_mercator_on_the_fixture(terrain):
    assert _classes_agree(terrain) > 0.99
    rgba, (south, west, north, east), vmax_m = _overlay_pixels(terrain)
    assert max(rgba.shape[:2]) <= report.MAX_OVERLAY_PIXELS
    assert vmax_m == pytest.approx(np.nanpercentile(terrain.depth_m[terrain.water], 99))
    to_lonlat = Transformer.from_crs(terrain.crs, "EPSG:4326", always_xy=True)
    left, bottom, right, top = terrain.bounds
    for x, y in ((left, bottom), (left, top), (right, bottom), (right, top)):
        lon, lat = to_lonlat.transform(x, y)
        assert west - 1e-9 <= lon <= east + 1e-9 and south - 1e-9 <= lat <= north + 1e-9


@pytest.mark.parametrize("region", REGIONS)
def test_overlay_is_placed_by_web_mercator_on_real_regions(region):
    from geocage.terrain import read_terrain

    folder = DATA / region
    if not folder.exists():
        pytest.skip(f"{folder} missing")
    terrain = read_terrain(folder / "bathymetry.tif", folder / "land.shp")
    assert _classes_agree(terrain, sample_count=300) > 0.97


# ---------------------------------------------------------------- depth profile


def test_depth_profile_follows_the_seabed_and_marks_every_station(containing, terrain):
    fig = report.depth_profile_figure(containing, terrain)
    ax = fig.axes[0]
    seabed = [line for line in ax.lines if len(line.get_xdata()) > 2]  # not the markers, not axvline
    offset = 0.0
    for part, line in zip(containing.cage_lines.geoms, seabed, strict=True):
        d, depth = line.get_xdata() - offset, line.get_ydata()
        points = [part.interpolate(v) for v in d]
        truth = terrain.depth_at([p.x for p in points], [p.y for p in points])
        np.testing.assert_allclose(depth, truth, atol=1e-9)
        assert d[-1] == pytest.approx(part.length)
        offset += part.length
    stations = [line for line in ax.lines if line.get_marker() == "o"]
    assert sorted(float(s.get_ydata()[0]) for s in stations) == sorted(s.depth_m for s in containing.stations)
    assert len(ax.patches) == len(containing.stations)  # one sensor disc each
    assert ax.yaxis_inverted()


# ---------------------------------------------------------------- write_plan_files


def _names(plan) -> set[str]:
    return {*outputs.PLAN_FILE_NAMES, *(export_qgc.qgc_plan_name(s.auv_id) for s in plan.stations)}


def test_write_plan_files_writes_the_set(containing, terrain, tmp_path):
    out = tmp_path / "plan"
    paths = outputs.write_plan_files(containing, terrain, out)
    assert {p.name for p in paths} == _names(containing) == {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert {k: v for k, v in summary.items() if k not in ("flyable", "missions")} == containing.summary
    assert summary["flyable"] is True
    (m,) = summary["missions"]  # one phase: the missions at the top, held until released
    assert (m["phase"], m["folder"], m["hold"], m["cage_type"]) == (1, ".", "until released", "containing")
    assert m["auv_ids"] == sorted(s.auv_id for s in containing.stations)
    assert (out / "summary.json").read_text().startswith('{\n  "cage_type"')  # indent 2
    assert [p.name for p in tmp_path.iterdir()] == ["plan"]  # no staging folder left


def test_write_plan_files_refuses_to_overwrite(containing, terrain, tmp_path):
    out = tmp_path / "plan"
    outputs.write_plan_files(containing, terrain, out)
    before = (out / "plan.geojson").stat().st_mtime_ns
    with pytest.raises(
        InputError, match=r"plan\.geojson exists \(and 10 more plan files\); pass --overwrite"
    ):
        outputs.write_plan_files(containing, terrain, out)
    with pytest.raises(InputError, match=r"plan files\); pass --overwrite"):
        outputs.check_outputs_free(out)
    outputs.check_outputs_free(out, overwrite=True)
    assert (out / "plan.geojson").stat().st_mtime_ns == before
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match="is a file; give --out a folder"):
        outputs.check_outputs_free(tmp_path / "afile")


def test_overwrite_replaces_and_drops_stale_missions(containing, terrain, tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    (out / "mission-auv9.plan").write_text("{}")  # a vehicle of an earlier, larger plan
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"mission-auv9\.plan exists"):
        outputs.write_plan_files(containing, terrain, out)
    outputs.write_plan_files(containing, terrain, out, overwrite=True)
    assert {p.name for p in out.iterdir()} == _names(containing) | {"notes.txt"}


def test_a_failure_while_writing_leaves_nothing(containing, terrain, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(outputs, "write_gpx", broken)
    with pytest.raises(OSError, match="disk full"):
        outputs.write_plan_files(containing, terrain, tmp_path / "new")
    assert list(tmp_path.iterdir()) == []


def test_a_failure_while_moving_restores_the_old_files(containing, terrain, tmp_path, monkeypatch):
    out = tmp_path / "plan"
    out.mkdir()
    (out / "plan.geojson").write_text("old")
    (out / "report.html").write_text("old report")
    real_replace, moves = outputs.os.replace, []

    def flaky(src, dst):
        if Path(dst).parent == out and Path(src).parent.name != ".previous":
            moves.append(dst)
            if len(moves) == 3:  # the old files are saved, two new ones are in place
                raise OSError("device gone")
        return real_replace(src, dst)

    monkeypatch.setattr(outputs.os, "replace", flaky)
    with pytest.raises(OSError, match="device gone"):
        outputs.write_plan_files(containing, terrain, out, overwrite=True)
    assert {p.name: p.read_text() for p in out.iterdir()} == {
        "plan.geojson": "old",
        "report.html": "old report",
    }
    assert [p.name for p in tmp_path.iterdir()] == ["plan"]


def test_summary_non_finite_numbers_become_null(containing, terrain, tmp_path):
    summary = {**containing.summary, "containment_margin_s": -math.inf, "auv_count": np.int64(6)}
    plan = dataclasses.replace(containing, summary=summary)
    outputs.write_plan_files(plan, terrain, tmp_path / "p")
    written = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert written["containment_margin_s"] is None and written["auv_count"] == 6
