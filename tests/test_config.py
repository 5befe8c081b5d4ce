"""Scenario config loading: types, key paths in every error, --set overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from geocage.config import load_config
from geocage.errors import InputError

ROOT = Path(__file__).resolve().parents[1]

GOOD = """
[terrain]
bathymetry = "{bathy}"
values = "elevation"

[entity]
sightings = [ {{ lon = 11.20, lat = 56.10, depth_m = 20.0, time = "2026-06-01T08:00:00Z" }} ]
speed_m_s = 1.5

[fleet]
speed_m_s = 2.0
starts = [ {{ lon = 10.9, lat = 56.0, depth_m = 0.0 }}, {{ lon = 10.95, lat = 56.0 }} ]
deploy_time = "2026-06-01T09:00:00Z"

[sensor]
shape = "sphere"
range_m = 150.0
"""


def _write(tmp_path, text, name="s.toml"):
    bathy = tmp_path / "b.tif"
    bathy.write_bytes(b"")
    path = tmp_path / name
    path.write_text(text.format(bathy=bathy.name))
    return path


def test_good_config_loads_with_types_and_relative_paths(tmp_path):
    cfg = load_config(_write(tmp_path, GOOD))
    assert cfg.terrain.bathymetry == (tmp_path / "b.tif").resolve()
    assert cfg.entity.speed_m_s == 1.5
    assert cfg.entity.sightings[0].depth_m == 20.0
    assert cfg.entity.sightings[0].time.tzinfo is not None
    assert len(cfg.fleet.starts) == 2 and cfg.fleet.starts[1].depth_m == 0.0
    assert cfg.sensor.range_m == 150.0 and cfg.sensor.cone_height_m is None
    assert cfg.cage.neighbourhood == 16


def test_set_override_parses_toml_values(tmp_path):
    cfg = load_config(
        _write(tmp_path, GOOD),
        overrides=["entity.speed_m_s=1.2", "sensor.shape=cone", "sensor.cone_height_m=40"],
    )
    assert cfg.entity.speed_m_s == 1.2
    assert cfg.sensor.shape == "cone" and cfg.sensor.cone_height_m == 40.0
    assert cfg.sensor.keeping_m == pytest.approx(0.05 * cfg.sensor.range_m)  # the default
    kept = load_config(_write(tmp_path, GOOD), overrides=["sensor.station_keeping_m=3.5"])
    assert kept.sensor.keeping_m == 3.5 and kept.sensor.planning_range_m == kept.sensor.range_m - 3.5


@pytest.mark.parametrize(
    ("item", "match"),
    [
        (
            "entity.sped_m_s=1",
            r"entity.sped_m_s is not a known key.*\(it comes from --set 'entity.sped_m_s=1'\)",
        ),
        (
            "fleet.speed_m_s=-2",
            r"fleet.speed_m_s = -2 must be > 0.*\(it comes from --set 'fleet.speed_m_s=-2'\)",
        ),
    ],
)
def test_a_bad_set_override_is_named_in_the_error(tmp_path, item, match):
    with pytest.raises(InputError, match=match):
        load_config(_write(tmp_path, GOOD), overrides=["sensor.range_m=100", item])


def test_an_error_in_the_file_is_not_blamed_on_a_set_override(tmp_path):
    path = _write(tmp_path, GOOD.replace("speed_m_s = 1.5", "speed_m_s = -1.5"))
    with pytest.raises(InputError, match=r"entity.speed_m_s = -1.5 must be > 0") as err:
        load_config(path, overrides=["fleet.speed_m_s=3"])
    assert "--set" not in str(err.value)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("speed_m_s = 1.5", "speed_m_s = -1.5"), r"entity.speed_m_s = -1.5 must be > 0"),
        (("speed_m_s = 2.0", "speed_m_s = 0"), r"fleet.speed_m_s = 0 must be > 0"),
        (("range_m = 150.0", "range_m = 150.0\ncolour = 1"), r"sensor.colour is not a known key"),
        (("[sensor]", "[sensors]"), r"sensors is not a known key"),
        (("lat = 56.10", "lat = 'north'"), r"entity.sightings\[0\].lat = 'north' is not a number"),
        (("2026-06-01T08:00:00Z", "2026-06-01T08:00:00"), r"entity.sightings\[0\].time .* no time zone"),
        (("2026-06-01T09:00:00Z", "yesterday"), r"fleet.deploy_time = 'yesterday' is not an ISO-8601"),
        (('shape = "sphere"', 'shape = "cube"'), r"sensor.shape = 'cube' is not allowed; use one of sphere"),
        (('shape = "sphere"', 'shape = "cone"'), r"sensor.cone_height_m is missing"),
        (('values = "elevation"', 'values = "metres"'), r"terrain.values = 'metres' is not allowed"),
        (
            ("range_m = 150.0", "range_m = 150.0\nstation_keeping_m = 150.0"),
            r"station_keeping_m = 150 must be >= 0",
        ),
        (
            ("range_m = 150.0", "range_m = 150.0\nstation_keeping_m = -2"),
            r"station_keeping_m = -2 must be >= 0",
        ),
        (("depth_m = 20.0", "depth_m = -3.0"), r"depth_m = -3.0 is negative"),
        (("depth_m = 20.0", "depth_m = nan"), r"sightings\[0\].depth_m = nan is not a finite number"),
        (("[sensor]", "[cage]\nmargin_s = nan\n[sensor]"), r"cage.margin_s = nan is not a finite number"),
        (("[sensor]", "[cage]\nmargin_s = -inf\n[sensor]"), r"cage.margin_s = -inf is not a finite number"),
        (("range_m = 150.0", "range_m = inf"), r"sensor.range_m = inf is not a finite number"),
        (("speed_m_s = 2.0", "speed_m_s = inf"), r"fleet.speed_m_s = inf is not a finite number"),
        (("speed_m_s = 1.5", "speed_m_s = 1e12"), r"entity.speed_m_s = 1e\+12 is out of range"),
        (("depth_m = 20.0", "depth_m = 12000.0"), r"depth_m = 12000 is out of range"),
        (
            ('values = "elevation"', 'values = "elevation"\nwork_crs = "EPSG:999999"'),
            r"terrain.work_crs = 'EPSG:999999' is not a CRS pyproj knows; give a projected CRS in metres",
        ),
        (
            ('values = "elevation"', 'values = "elevation"\nwork_crs = "EPSG:4326"'),
            r"terrain.work_crs = 'EPSG:4326' is not projected in metres",
        ),
        (
            ("[sensor]", "[simulate]\nstep_s = 0.001\n[sensor]"),
            r"simulate.step_s = 0.001 makes 2.16e\+07 steps",
        ),
        (("[sensor]", "[simulate]\nruns = 10000000\n[sensor]"), r"simulate.runs = 10000000 is out of range"),
    ],
)
def test_bad_values_name_file_key_and_fix(tmp_path, edit, match):
    text = GOOD.replace(*edit)
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=match) as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_missing_bathymetry_file_names_the_key(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD.format(bathy="missing.tif"))
    with pytest.raises(
        InputError, match=r"terrain.bathymetry = 'missing.tif'.*does not exist; give a path relative"
    ):
        load_config(path)


def test_missing_absolute_path_is_not_told_to_give_a_relative_one(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD.format(bathy="/nonexistent/missing.tif"))
    with pytest.raises(InputError, match=r"/nonexistent/missing.tif does not exist; check the path") as info:
        load_config(path)
    assert "relative" not in str(info.value)


def test_values_are_checked_before_the_files(tmp_path):
    """A bad number is named even where the rasters are absent (a clone without ../shared)."""
    path = tmp_path / "s.toml"
    path.write_text(GOOD.format(bathy="missing.tif").replace("speed_m_s = 1.5", "speed_m_s = nan"))
    with pytest.raises(InputError, match=r"entity.speed_m_s = nan is not a finite number"):
        load_config(path)


def test_missing_section_and_file(tmp_path):
    path = _write(tmp_path, GOOD.split("[fleet]")[0])
    with pytest.raises(InputError, match=r"\[fleet\] is missing"):
        load_config(path)
    with pytest.raises(InputError, match=r"config file .*nope.toml does not exist"):
        load_config(tmp_path / "nope.toml")


def test_bad_toml_and_bad_override(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[terrain\n")
    with pytest.raises(InputError, match=r"not valid TOML"):
        load_config(path)
    with pytest.raises(InputError, match=r"--set 'speed' is not key=value"):
        load_config(_write(tmp_path, GOOD), overrides=["speed"])


def test_sightings_must_be_in_time_order(tmp_path):
    text = GOOD.replace(
        'time = "2026-06-01T08:00:00Z" }}',
        'time = "2026-06-01T08:00:00Z" }}, '
        '{{ lon = 11.2, lat = 56.1, depth_m = 5, time = "2026-06-01T07:00:00Z" }}',
    )
    with pytest.raises(InputError, match=r"sightings\[1\].time .* not after the previous"):
        load_config(_write(tmp_path, text))


@pytest.mark.parametrize("config", sorted((ROOT / "pipelines").glob("*.toml")), ids=lambda p: p.stem)
def test_every_pipeline_config_is_valid(config, sample_survey):
    overrides = []
    if config.stem == "sample":  # its rasters are built by `make demo`; point it at a fresh copy
        raster, coast = sample_survey
        overrides = [f'terrain.bathymetry="{raster}"', f'terrain.coastline="{coast}"']
    else:
        from tests.conftest import region_paths

        region_paths({"sweep_kattegat": "kattegat"}.get(config.stem, config.stem))
    cfg = load_config(config, overrides=overrides)
    assert cfg.entity.sightings and cfg.fleet.starts
    assert len(cfg.fleet.starts) >= 3


def test_a_cone_height_for_a_sphere_is_warned_about(tmp_path, caplog):
    with caplog.at_level("WARNING", logger="geocage.config"):
        cfg = load_config(_write(tmp_path, GOOD), overrides=["sensor.cone_height_m=40"])
    assert cfg.sensor.shape == "sphere" and cfg.sensor.cone_height_m is None
    assert any("cone_height_m = 40 is ignored" in r.getMessage() for r in caplog.records)
