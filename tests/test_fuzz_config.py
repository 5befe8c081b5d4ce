"""Fuzz: bad configs and ``--set`` strings are refused before any raster is read (issue #16).

Every case runs ``geocage plan`` (or ``simulate``) in-process on the
synthetic survey of ``tests/conftest.py`` and asserts the contract: exit 2,
one ``geocage: error:`` line naming the config file and the key, no
traceback, and nothing left in the folder the output would have gone in.
Hypothesis then draws config values and ``--set`` strings: ``load_config``
either returns finite numbers in range or raises :class:`InputError` naming
the key, never anything else.
"""

from __future__ import annotations

import math
import shutil
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from geocage.config import load_config
from geocage.errors import InputError
from tests.conftest import SYN_CONFIG, assert_refused, run_cli

SIGHTING = "{lon=10.6168, lat=55.92556, depth_m=%s, time=2026-06-01T08:00:00Z}"

# (--set string, what the one-line message must name)
BAD_SETS = [
    # item 8: non-finite numbers, each with its key path
    ("cage.margin_s=nan", "cage.margin_s = nan is not a finite number"),
    ("cage.margin_s=inf", "cage.margin_s = inf is not a finite number"),
    ("cage.margin_s=-inf", "cage.margin_s = -inf is not a finite number"),
    (f"entity.sightings=[{SIGHTING % 'nan'}]", "entity.sightings[0].depth_m = nan is not a finite"),
    ("entity.speed_m_s=inf", "entity.speed_m_s = inf is not a finite number"),
    ("entity.speed_m_s=nan", "entity.speed_m_s = nan is not a finite number"),
    ("fleet.speed_m_s=inf", "fleet.speed_m_s = inf is not a finite number"),
    ("sensor.range_m=inf", "sensor.range_m = inf is not a finite number"),
    ("sensor.range_m=nan", "sensor.range_m = nan is not a finite number"),
    ("sensor.station_keeping_m=nan", "sensor.station_keeping_m = nan is not a finite"),
    ("simulate.duration_s=inf", "simulate.duration_s = inf is not a finite number"),
    ("simulate.detection_probability=nan", "simulate.detection_probability = nan"),
    ("fleet.starts=[{lon=nan, lat=55.9}]", "fleet.starts[0].lon = nan is not a finite number"),
    ("fleet.starts=[{lon=10.6, lat=inf}]", "fleet.starts[0].lat = inf is not a finite number"),
    # out-of-range numbers
    ("entity.speed_m_s=1e300", "entity.speed_m_s = 1e+300 is out of range"),
    ("fleet.speed_m_s=-2", "fleet.speed_m_s = -2 must be > 0"),
    ("sensor.range_m=0", "sensor.range_m = 0 must be > 0"),
    ("sensor.range_m=1e9", "sensor.range_m = 1e+09 is out of range"),
    ("sensor.range_m=1e-3", "sensor.range_m = 0.001 is out of range (1 m is shorter"),
    (f"entity.sightings=[{SIGHTING % '20000.0'}]", "entity.sightings[0].depth_m = 20000 is out of range"),
    (f"entity.sightings=[{SIGHTING % '-1.0'}]", "entity.sightings[0].depth_m = -1.0 is negative"),
    ("fleet.starts=[{lon=200.0, lat=95.0}]", "fleet.starts[0] (200.0, 95.0) is not a lon/lat"),
    ("simulate.detection_probability=1.5", "simulate.detection_probability = 1.5 is not in [0, 1]"),
    ("simulate.runs=0", "simulate.runs = 0 is not a positive integer"),
    ("simulate.runs=1000000000", "simulate.runs = 1000000000 is out of range"),
    ("simulate.step_s=1e-6", "simulate.step_s = 1e-06 makes"),
    ("simulate.step_s=90000", "simulate.step_s = 90000 is longer than duration_s"),
    ("cage.neighbourhood=5", "cage.neighbourhood = 5 is not allowed"),
    ("sensor.station_keeping_m=600", "sensor.station_keeping_m = 600 must be >= 0"),
    # wrong types
    ("entity.speed_m_s=fast", "entity.speed_m_s = 'fast' is not a number"),
    ("entity.speed_m_s=true", "entity.speed_m_s = True is not a number"),
    ("entity.speed_m_s=[1, 2]", "entity.speed_m_s = [1, 2] is not a number"),
    ("sensor.shape=5", "sensor.shape = 5 is not a string"),
    ("sensor.shape=cube", "sensor.shape = 'cube' is not allowed"),
    ("entity.sightings=5", "entity.sightings = 5 is not a list"),
    ("entity.sightings=[]", "entity.sightings is missing or empty"),
    ("entity.sightings=[5]", "entity.sightings[0] = 5 is not a table"),
    ("fleet.starts={lon=1}", "fleet.starts = {'lon': 1} is not a list"),
    ("fleet.deploy_time=2026-06-01T08:00:00", "fleet.deploy_time = 2026-06-01T08:00:00 has no time zone"),
    ("fleet.deploy_time=tomorrow", "fleet.deploy_time = 'tomorrow' is not an ISO-8601 time"),
    ("terrain=5", "terrain = 5 is not a table"),
    ("cage=5", "cage is not a table"),
    ("simulate.runs=2.5", "simulate.runs = 2.5 is not a positive integer"),
    # unknown keys
    ("sensor.colour=1", "sensor.colour is not a known key"),
    ("nope.x=1", "nope is not a known key"),
    ("entity.sightings[0].lat=1", "'entity.sightings[0].lat' is not a key path (set the whole list"),
    ("0\n0=1", "'0\\n0' is not a key path"),
    ("entity.speed_m_s=1\nfleet.speed_m_s=9", "holds more than one TOML value; give one per --set"),
    # item 4: a CRS pyproj does not know, or not metric
    ('terrain.work_crs="EPSG:999999"', "terrain.work_crs = 'EPSG:999999' is not a CRS pyproj knows"),
    ('terrain.work_crs="EPSG:4326"', "terrain.work_crs = 'EPSG:4326' is not projected in metres"),
    ('terrain.work_crs="not a crs"', "terrain.work_crs = 'not a crs' is not a CRS"),
    ("terrain.work_crs=32632", "terrain.work_crs = 32632 is not a string"),
    # item 9: paths
    ('terrain.bathymetry="/nonexistent/b.tif"', "terrain.bathymetry = '/nonexistent/b.tif'"),
    ('terrain.bathymetry="missing.tif"', "relative to the config's folder"),
    ('terrain.bathymetry=""', "terrain.bathymetry = '' is not a file path"),
    ('terrain.bathymetry="."', "is a folder"),
    ("terrain.bathymetry=5", "terrain.bathymetry = 5 is not a string"),
    ('terrain.coastline="' + "x" * 5000 + '.shp"', "terrain.coastline"),
    # malformed --set strings
    ("speed", "--set 'speed' is not key=value"),
    ("=1", "--set '=1' is not key=value"),
    ("entity.speed_m_s.x=1", "--set entity.speed_m_s.x: speed_m_s is not a table"),
]


@pytest.fixture
def survey(synthetic_survey, tmp_path) -> tuple[Path, Path]:
    """(config, parent of --out): the synthetic survey copied into this test's folder."""
    folder = tmp_path / "survey"
    shutil.copytree(synthetic_survey.parent, folder)
    parent = tmp_path / "runs"
    parent.mkdir()
    return folder / "s.toml", parent


@pytest.mark.parametrize(("override", "names"), BAD_SETS, ids=[s for s, _ in BAD_SETS])
def test_bad_set_is_refused_with_the_key(survey, override, names):
    config, parent = survey
    line = assert_refused(
        run_cli("plan", config, "--out", parent / "o", "--set", override), 2, names, parent=parent
    )
    if not override.startswith(("speed", "=", "entity.speed_m_s.x")):
        assert str(config) in line


def test_absolute_missing_path_is_not_told_to_be_relative(survey):
    config, parent = survey
    line = assert_refused(
        run_cli("plan", config, "--out", parent / "o", "--set", 'terrain.bathymetry="/nonexistent/b.tif"'),
        2,
        "/nonexistent/b.tif does not exist",
        parent=parent,
    )
    assert "relative" not in line


@pytest.mark.parametrize("command", ["plan", "simulate"])
def test_bad_numbers_are_named_before_the_raster_is_read(survey, command, monkeypatch):
    """Item 8: the config check runs before any raster is opened (rasterio.open would raise)."""
    import rasterio

    def no_raster(*args, **kwargs):
        raise AssertionError("a raster was read before the config was checked")

    monkeypatch.setattr(rasterio, "open", no_raster)
    config, parent = survey
    assert_refused(
        run_cli(command, config, "--out", parent / "o", "--set", "cage.margin_s=nan"),
        2,
        "cage.margin_s = nan",
        parent=parent,
    )


def test_a_bad_number_is_named_even_where_the_rasters_are_absent(tmp_path):
    """Item 11: numbers first, files last, so the key is named in a clone without ../shared."""
    config = tmp_path / "c.toml"
    config.write_text(SYN_CONFIG.format(bathymetry="../../shared/data/absent.tif"), encoding="utf-8")
    parent = tmp_path / "runs"
    parent.mkdir()
    assert_refused(
        run_cli("plan", config, "--out", parent / "o", "--set", "entity.speed_m_s=-1"),
        2,
        "entity.speed_m_s = -1 must be > 0",
        parent=parent,
    )


MALFORMED = {
    "unclosed table": b"[terrain\n",
    "binary": bytes(range(256)),
    "utf-16": SYN_CONFIG.format(bathymetry="b.tif").encode("utf-16"),
    "duplicate key": SYN_CONFIG.format(bathymetry="b.tif")
    .replace("[sensor]", "[sensor]\nrange_m = 1")
    .encode(),
    "empty": b"",
    "only a comment": b"# nothing\n",
    "no fleet": SYN_CONFIG.format(bathymetry="b.tif").split("[fleet]")[0].encode(),
    "unknown section": SYN_CONFIG.format(bathymetry="b.tif").replace("[sensor]", "[sensors]").encode(),
    "unknown top-level key": b'colour = "red"\n' + SYN_CONFIG.format(bathymetry="b.tif").encode(),
    "section as a value": SYN_CONFIG.format(bathymetry="b.tif")
    .replace("[sensor]\n", "sensor = 5\n[x]\n")
    .encode(),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_config_file_is_refused(survey, name):
    config, parent = survey
    config.write_bytes(MALFORMED[name])
    assert_refused(run_cli("plan", config, "--out", parent / "o"), 2, str(config), parent=parent)


@pytest.mark.parametrize("what", ["missing", "folder"])
def test_config_that_is_not_a_file_is_refused(tmp_path, what):
    config = tmp_path / "c.toml"
    if what == "folder":
        config.mkdir()
    parent = tmp_path / "runs"
    parent.mkdir()
    code, _out, err, exc = run_cli("plan", config, "--out", parent / "o")
    assert exc is None and code == 2 and "Traceback" not in err and "c.toml" in err
    assert not any(parent.iterdir())


def test_unreadable_config_is_exit_2(survey, monkeypatch):
    """A config that cannot be read (permissions; root reads anything, so the read is made to fail)."""
    config, parent = survey
    real = Path.read_text

    def denied(self, *args, **kwargs):
        if self == config:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", denied)
    assert_refused(
        run_cli("plan", config, "--out", parent / "o"),
        2,
        f"{config} cannot be read (Permission denied)",
        parent=parent,
    )


# --- hypothesis: config values and --set strings --------------------------------------------
NUMERIC_KEYS = (
    "entity.speed_m_s",
    "fleet.speed_m_s",
    "sensor.range_m",
    "sensor.station_keeping_m",
    "cage.margin_s",
    "simulate.duration_s",
    "simulate.step_s",
    "simulate.detection_probability",
)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.booleans(),
    st.text(string.ascii_letters + string.digits, max_size=8),
    st.lists(st.integers(-5, 5), max_size=3),
)

_FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(key=st.sampled_from(NUMERIC_KEYS), value=VALUES)
@example(key="cage.margin_s", value=math.nan).via("issue #16 item 8")
@example(key="entity.speed_m_s", value=math.inf).via("issue #16 item 8")
def test_any_value_loads_finite_or_names_the_key(synthetic_survey, key, value):
    try:
        cfg = load_config(synthetic_survey, overrides=[f"{key}={_toml(value)}"])
    except InputError as exc:
        message = str(exc)
        assert "\n" not in message
        assert key in message or key.split(".")[0] in message, message
        return
    section, name = key.split(".")
    got = getattr(getattr(cfg, section), name)
    assert isinstance(got, float) and math.isfinite(got)
    assert not isinstance(value, (bool, str, list))


SET_TEXT = st.text(alphabet=string.printable, max_size=40)
SET_STRINGS = st.one_of(
    SET_TEXT,
    st.builds(
        lambda k, v: f"{k}={v}", st.sampled_from([*NUMERIC_KEYS, "terrain.work_crs", "x", "a.b.c"]), SET_TEXT
    ),
)


@_FUZZ
@given(override=SET_STRINGS)
def test_any_set_string_loads_or_is_input_error(synthetic_survey, override):
    try:
        load_config(synthetic_survey, overrides=[override])
    except InputError as exc:
        assert "\n" not in str(exc)


_CLI_FUZZ = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
BAD_NUMBERS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.floats(max_value=0.0, allow_nan=False),
    st.floats(min_value=1e7, allow_infinity=False),
)


@_CLI_FUZZ
@given(key=st.sampled_from(("entity.speed_m_s", "fleet.speed_m_s", "sensor.range_m")), value=BAD_NUMBERS)
def test_cli_refuses_any_bad_number(synthetic_survey, tmp_path_factory, key, value):
    parent = tmp_path_factory.mktemp("runs")
    assert_refused(
        run_cli("plan", synthetic_survey, "--out", parent / "o", "-q", "--set", f"{key}={_toml(value)}"),
        2,
        key,
        str(synthetic_survey),
        parent=parent,
    )
