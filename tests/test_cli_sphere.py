"""CLI tests of the ``sphere`` and ``table1`` commands on a bare click group."""

from __future__ import annotations

import json
import math

import click
import pytest
from click.testing import CliRunner

from geocage.cli import sphere, table1
from geocage.errors import InputError

KEYS = {"auvs", "sensor_range_m", "points", "rule", "radius_m", "energy", "max_edge_unit",
        "covering_radius_deg", "stations"}  # fmt: skip


@pytest.fixture
def group() -> click.Group:
    g = click.Group("geocage")
    g.add_command(sphere)
    g.add_command(table1)
    return g


def test_sphere_json_is_one_object_with_the_contract_keys(group: click.Group) -> None:
    result = CliRunner().invoke(group, ["sphere", "--auvs", "12", "--sensor-range-m", "1", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) >= KEYS
    assert data["auvs"] == 12 and data["points"] == "thomson" and data["rule"] == "exact"
    assert data["radius_m"] == pytest.approx(1.647278, abs=1e-6)
    assert data["energy"] == pytest.approx(49.165253058, rel=1e-9)
    assert len(data["stations"]) == 12
    assert all(sum(c * c for c in s) ** 0.5 == pytest.approx(data["radius_m"]) for s in data["stations"])


@pytest.mark.parametrize(
    ("points", "rule"), [("covering", "exact"), ("thomson", "paper"), ("covering", "enclose")]
)
def test_sphere_options(group: click.Group, points: str, rule: str) -> None:
    args = ["sphere", "--auvs", "20", "--sensor-range-m", "150", "--points", points, "--rule", rule, "--json"]
    data = json.loads(CliRunner().invoke(group, args).stdout)
    assert data["points"] == points and data["rule"] == rule
    if (points, rule) == ("covering", "exact"):
        assert data["covering_radius_deg"] == pytest.approx(29.623, abs=1e-3)
        assert data["radius_m"] / 150 == pytest.approx(1 / math.sin(math.radians(29.6231)), abs=1e-4)
    if rule == "paper":
        assert data["radius_m"] == pytest.approx(3**0.5 * 150 / data["max_edge_unit"])


def test_sphere_table_output(group: click.Group) -> None:
    result = CliRunner().invoke(group, ["sphere", "--auvs", "6", "--sensor-range-m", "10"])
    assert result.exit_code == 0
    assert "radius" in result.output and "12.247" in result.output
    assert len([line for line in result.output.splitlines() if line.strip()[:1].isdigit()]) == 6


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--auvs", "3", "--sensor-range-m", "10"], "AUV count 3"),
     (["--auvs", "8", "--sensor-range-m", "0"], "sensor range 0.0 m"),
     (["--auvs", "8", "--sensor-range-m", "-5"], "sensor range -5.0 m")],
)  # fmt: skip
def test_sphere_bad_input_raises_input_error(group: click.Group, args: list[str], match: str) -> None:
    result = CliRunner().invoke(group, ["sphere", *args])
    assert isinstance(result.exception, InputError)
    assert match in str(result.exception)


def test_sphere_usage_errors_exit_2(group: click.Group) -> None:
    result = CliRunner().invoke(group, ["sphere", "--auvs", "8", "--sensor-range-m", "5", "--rule", "wide"])
    assert result.exit_code == 2 and "wide" in result.output


def test_table1_prints_and_writes_figures(group: click.Group, tmp_path) -> None:
    out = tmp_path / "figs"
    result = CliRunner().invoke(group, ["table1", "--runs", "3", "--figures", str(out)])
    assert result.exit_code == 0, result.output
    assert "1.786" in result.output and "1.349" in result.output
    assert "1.28167" in result.output and "1.73205" in result.output
    for name in ("cage_radius.png", "convergence.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = CliRunner().invoke(group, ["table1", "--runs", "2", "--figures", str(out)])
    assert isinstance(again.exception, InputError) and "--overwrite" in str(again.exception)
    assert (
        CliRunner().invoke(group, ["table1", "--runs", "2", "--figures", str(out), "--overwrite"]).exit_code
        == 0
    )


def test_table1_bad_runs(group: click.Group) -> None:
    result = CliRunner().invoke(group, ["table1", "--runs", "0"])
    assert isinstance(result.exception, InputError) and "run count 0" in str(result.exception)


# ---------------------------------------------------------------- the auto point set (the default)


def test_default_points_are_auto_and_pick_covering_for_20(group: click.Group) -> None:
    result = CliRunner().invoke(group, ["sphere", "--auvs", "20", "--sensor-range-m", "1", "--json"])
    data = json.loads(result.stdout)
    assert data["points"] == "covering" and data["points_option"] == "auto"
    assert data["radius_m"] == pytest.approx(2.023, abs=5e-4)  # Thomson gives 1.841
    text = CliRunner().invoke(group, ["sphere", "--auvs", "20", "--sensor-range-m", "1"]).output
    assert "covering points (auto:" in text and "2.023 m" in text


@pytest.mark.parametrize("auvs", [4, 5, 6, 7, 10, 12, 17, 20, 24, 32])
def test_auto_gives_the_larger_hole_free_radius_of_the_two(auvs: int) -> None:
    from geocage.capture.sphere import capture_sphere

    auto = capture_sphere(auvs, 1.0)
    thomson = capture_sphere(auvs, 1.0, points="thomson")
    covering = capture_sphere(auvs, 1.0, points="covering")
    assert auto.points in ("thomson", "covering")
    assert auto.radius_m == pytest.approx(max(thomson.radius_m, covering.radius_m), rel=1e-9)
    chosen = thomson if auto.points == "thomson" else covering
    assert auto.radius_m == pytest.approx(chosen.radius_m, rel=1e-12)


def test_config_capture_points_default_to_auto() -> None:
    from geocage.config import CaptureConfig

    assert CaptureConfig().points == "auto"
