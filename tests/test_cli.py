"""The command line: exit codes, one-line messages, no traceback, no overwrite."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from geocage.cli import cli

ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.output


def test_help_lists_every_contract_command():
    code, out = _run("--help")
    assert code == 0
    for command in ("sample", "plan", "simulate", "sphere", "table1", "verify"):
        assert command in out


def test_every_command_has_help_and_verbosity_flags():
    for command in ("sample", "plan", "simulate", "verify", "sphere", "table1"):
        code, out = _run(command, "--help")
        assert code == 0, command
        assert "-v, --verbose" in out and "-q, --quiet" in out, command


def test_sample_writes_then_refuses_to_overwrite(tmp_path):
    code, out = _run("sample", "--out", str(tmp_path))
    assert code == 0 and "salish_sea.tif" in out
    code, out = _run("sample", "--out", str(tmp_path))
    assert code == 2
    assert "exists; pass --overwrite" in out and "Traceback" not in out
    code, _ = _run("sample", "--out", str(tmp_path), "--overwrite")
    assert code == 0


def test_plan_with_missing_config_exits_2_with_one_line(tmp_path):
    code, out = _run("plan", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o"))
    assert code == 2
    assert out.strip().count("\n") == 0 and "none.toml does not exist" in out
    assert not (tmp_path / "o").exists()


def test_plan_with_bad_override_names_the_key(tmp_path):
    """The value is named before the files are looked for: this passes without ../shared too."""
    code, out = _run(
        "plan",
        str(ROOT / "pipelines" / "kattegat.toml"),
        "--out",
        str(tmp_path / "o"),
        "--set",
        "entity.speed_m_s=-1",
    )
    assert code == 2
    assert "entity.speed_m_s = -1 must be > 0" in out and "bathymetry" not in out
    assert out.strip().count("\n") == 0 and not (tmp_path / "o").exists()


def test_unknown_work_crs_is_exit_2_naming_the_key(tmp_path):
    """Issue #16 item 4: was a pyproj CRSError traceback, exit 1."""
    code, out = _run(
        "plan",
        str(ROOT / "pipelines" / "kattegat.toml"),
        "--out",
        str(tmp_path / "o"),
        "--set",
        'terrain.work_crs="EPSG:999999"',
    )
    assert code == 2 and "Traceback" not in out
    assert "kattegat.toml: terrain.work_crs = 'EPSG:999999' is not a CRS pyproj knows" in out
    assert not (tmp_path / "o").exists()


def test_sighting_on_land_is_exit_2(tmp_path):
    from tests.conftest import region_paths

    region_paths("kattegat")
    code, out = _run(
        "plan",
        str(ROOT / "pipelines" / "kattegat.toml"),
        "--out",
        str(tmp_path / "o"),
        "--set",
        "entity.sightings=[{lon=10.60, lat=55.86, depth_m=1.0, time=2026-06-01T08:00:00Z}]",
    )
    assert code == 2, out
    assert "sighting 0 (10.60000, 55.86000) lies on land in bathymetry.tif; give a point in water" in out
    assert not (tmp_path / "o").exists()


def test_python_dash_m_runs_the_cli():
    proc = subprocess.run(
        [sys.executable, "-m", "geocage", "--version"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0 and "geocage" in proc.stdout


def test_a_negative_simulation_seed_is_exit_2_before_any_work(tmp_path):
    code, out = _run(
        "simulate", str(ROOT / "pipelines" / "sample.toml"), "--out", str(tmp_path / "o"), "--seed", "-1"
    )
    assert code == 2 and "--seed" in out and "internal error" not in out
    assert not (tmp_path / "o").exists()
