"""Tampered and malformed plan files: exit 2 with a one-line message naming the file and key (#16 item 4).

Each case edits one value of a good synthetic plan (test_verify's ring) and
checks both the library (``InputError`` naming the file and the key) and the
CLI (exit 2, one line on stderr, no traceback).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from test_verify import ring_scenario, write_plan

from geocage.errors import InputError
from geocage.verify import verify_plan


@pytest.fixture
def plan(tmp_path) -> Path:
    tif, stations, area, line, sighting = ring_scenario(tmp_path)
    return write_plan(tmp_path / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)


def _first(doc: dict, kind: str) -> dict:
    return next(f for f in doc["features"] if isinstance(f, dict) and f["properties"]["kind"] == kind)


def _coords_as_strings(doc):
    f = _first(doc, "station")
    f["geometry"]["coordinates"] = [str(v) for v in f["geometry"]["coordinates"]]
    return doc


def _feature_a_string(doc):
    doc["features"][1] = "station"
    return doc


def _properties_a_list(doc):
    _first(doc, "station")["properties"] = [["kind", "station"]]
    return doc


def _nan_coordinates(doc):
    _first(doc, "station")["geometry"]["coordinates"][0] = math.nan
    return doc


def _nan_in_the_area(doc):
    _first(doc, "contaminated_area")["geometry"]["coordinates"][0][2][1] = math.nan
    return doc


def _transit_coords_strings(doc):
    _first(doc, "transit")["geometry"]["coordinates"][0] = ["9.0", "56.0", "0"]
    return doc


def _auv_id_text(doc):
    _first(doc, "station")["properties"]["auv_id"] = "one"
    return doc


PLAN_CASES = {
    "coordinates as strings": (_coords_as_strings, r"features\[\d+\].*coordinates .* (are not|hold text)"),
    "a feature that is a string": (_feature_a_string, r"features\[1\] = 'station' is not a GeoJSON Feature"),
    "properties as a list": (_properties_a_list, r"features\[\d+\]\.properties is a list, not an object"),
    "NaN coordinates": (_nan_coordinates, r"features\[\d+\].*coordinates .*not finite"),
    "NaN in the contaminated area": (
        _nan_in_the_area,
        r"features\[\d+\].*coordinates must be finite numbers",
    ),
    "transit coordinates as strings": (_transit_coords_strings, r"features\[\d+\] \(transit.*coordinates"),
    "auv_id as text": (_auv_id_text, r"features\[\d+\].*auv_id = 'one' is not a vehicle number"),
}


def _summary_work_crs(s):
    return {**s, "work_crs": "EPSG:999999"}


def _summary_path_int(s):
    s["inputs"]["bathymetry"]["path"] = 12
    return s


def _summary_options_list(s):
    return {**s, "terrain_options": ["depth", "land"]}


def _summary_cage_type(s):
    return {**s, "cage_type": "sphere"}


def _summary_overrides_text(s):
    return {**s, "overrides": "sensor.range_m=6"}


SUMMARY_CASES = {
    "a bad work_crs": (
        _summary_work_crs,
        r"summary\.json: work_crs = 'EPSG:999999' is not a projected metric CRS",
    ),
    "path as an integer": (_summary_path_int, r"summary\.json: inputs\.bathymetry = .* must be \{path: text"),
    "terrain_options as a list": (
        _summary_options_list,
        r"summary\.json: terrain_options = .* must be an object",
    ),
    "an unknown cage_type": (
        _summary_cage_type,
        r"summary\.json: cage_type = 'sphere'; use containing or capturing",
    ),
    "overrides not a list": (_summary_overrides_text, r"summary\.json: overrides = .* must be a list"),
}


def _edit(folder: Path, name: str, edit) -> None:
    path = folder / name
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def _assert_cli_exit_2(folder: Path, pattern: str) -> None:
    from click.testing import CliRunner

    from geocage.cli import cli

    out = CliRunner().invoke(cli, ["verify", str(folder)])
    assert out.exit_code == 2, out.output
    assert "Traceback" not in out.output
    lines = [line for line in out.output.splitlines() if line.strip()]
    assert len(lines) == 1, out.output
    import re

    assert re.search(pattern, lines[0]), lines[0]


@pytest.mark.parametrize("case", list(PLAN_CASES))
def test_malformed_plan_geojson_is_an_input_error(plan, case):
    edit, pattern = PLAN_CASES[case]
    _edit(plan, "plan.geojson", edit)
    with pytest.raises(InputError, match=r"plan\.geojson: " + pattern):
        verify_plan(plan)
    _assert_cli_exit_2(plan, pattern)


@pytest.mark.parametrize("case", list(SUMMARY_CASES))
def test_malformed_summary_json_is_an_input_error(plan, case):
    edit, pattern = SUMMARY_CASES[case]
    _edit(plan, "summary.json", edit)
    with pytest.raises(InputError, match=pattern):
        verify_plan(plan)
    _assert_cli_exit_2(plan, pattern)


def test_recorded_overrides_are_applied_to_the_config(plan):
    """A plan made with ``--set`` is verified with the same overrides, if summary.json records them."""
    assert verify_plan(plan).closed
    _edit(plan, "summary.json", lambda s: {**s, "overrides": ["sensor.range_m=120.0"]})
    result = verify_plan(plan)  # every station now claims 150 m against a config (plus --set) of 120 m
    assert not result.closed
    assert "claims sensor_range_m = 150.0 but the config gives 120" in result.message
    _edit(plan, "summary.json", lambda s: {**s, "overrides": ["sensor.range_m=150.0"]})
    assert verify_plan(plan).closed


def test_summary_without_the_config_is_an_input_error(plan):
    def drop(s):
        s["inputs"].pop("config")
        return s

    _edit(plan, "summary.json", drop)
    with pytest.raises(
        InputError, match=r"summary\.json: inputs\.config = None must be \{path: text, sha256: text\}"
    ):
        verify_plan(plan)


def test_a_moved_sighting_feature_is_a_mismatch(plan):
    def move(doc):
        f = _first(doc, "sighting")
        f["geometry"]["coordinates"][0] += 0.01  # about 600 m east
        return doc

    _edit(plan, "plan.geojson", move)
    result = verify_plan(plan)
    assert not result.closed and result.status == "mismatch"
    assert "plan.geojson puts sighting 0 6" in result.message
