"""verify reads what the vehicles fly, and what the audit found it trusted or skipped.

Real plans of the embedded sample (a containing cage; and with a second
sighting, a containing cage and a capturing cylinder with its shrink) are
written once per module with ``geocage plan``; each test copies one and
tampers with it: the QGroundControl missions and ``routes.gpx``, a vehicle
holding two stations, a missing capture position, a station inside the rock,
a plan that is not flyable, the coastline's sidecars.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from geocage.errors import InputError
from geocage.verify import verify_plan

ROOT = Path(__file__).resolve().parents[1]
CAPTURE_SIGHTING = '{ lon = -123.455, lat = 49.203, depth_m = 60.0, time = "2026-05-20T12:30:00Z" },\n'


def _config(raster: Path, coast: Path, out: Path, *, capture: bool) -> Path:
    text = (ROOT / "pipelines" / "sample.toml").read_text()
    text = text.replace("../out/sample-data/salish_sea.tif", str(raster))
    text = text.replace("../out/sample-data/salish_sea_land.shp", str(coast))
    if capture:
        head, sep, tail = text.partition("sightings = [\n")
        first, nl, rest = tail.partition("\n")
        text = head + sep + first + nl + "  " + CAPTURE_SIGHTING + rest
    out.write_text(text)
    return out


def _plan(config: Path, out: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q"],
        check=True,
        capture_output=True,
    )
    return out


@pytest.fixture(scope="module")
def sample_data(tmp_path_factory) -> tuple[Path, Path]:
    from geocage.terrain import write_sample

    return write_sample(tmp_path_factory.mktemp("verify-missions-data"))


@pytest.fixture(scope="module")
def contain_plan(sample_data, tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("verify-missions-contain")
    return _plan(_config(*sample_data, base / "sample.toml", capture=False), base / "plan")


@pytest.fixture(scope="module")
def capture_plan(sample_data, tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("verify-missions-capture")
    return _plan(_config(*sample_data, base / "capture.toml", capture=True), base / "plan")


def _copy(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / "plan"))


def _read(path: Path):
    return json.loads(path.read_text())


def _write(path: Path, doc) -> None:
    path.write_text(json.dumps(doc))


def _cli(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "geocage", "verify", str(folder)], capture_output=True, text=True
    )


# ---------------------------------------------------------------- coastline sidecars


def test_coastline_digest_is_the_planners_digest(sample_data, tmp_path):
    from geocage.terrain.read import sha256_coastline
    from geocage.verify.inputs import coastline_sha256

    _, coast = sample_data
    assert coastline_sha256(coast) == sha256_coastline(coast)
    upper = tmp_path / "LAND.SHP"
    for part in coast.parent.glob(coast.stem + ".*"):
        shutil.copy(part, tmp_path / ("LAND" + part.suffix.upper()))
    assert coastline_sha256(upper) == sha256_coastline(upper)
    other = tmp_path / "land.gpkg"
    other.write_bytes(b"not a shapefile")
    assert coastline_sha256(other) == sha256_coastline(other)


def test_a_changed_prj_beside_the_coastline_is_noticed(contain_plan, sample_data):
    _, coast = sample_data
    prj = coast.with_suffix(".prj")
    original = prj.read_bytes()
    try:
        prj.write_text(original.decode().replace("WGS 84", "WGS 84 moved", 1) + " ")
        with pytest.raises(
            InputError, match=r"coastline file .*salish_sea_land\.shp \(with .*\.prj.*changed"
        ):
            verify_plan(contain_plan)
    finally:
        prj.write_bytes(original)
    assert verify_plan(contain_plan).closed
