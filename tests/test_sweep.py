"""geocage.sweep: the fewest AUVs per candidate sighting, on Dask (issue 17).

A flat 20 m seabed, 5 km x 3 km of 50 m cells, a west coast with one base
near it, a headland in the south-east holding a bay whose mouth an island
narrows to two 100 m gaps. The entity swims 0.2 m/s, the vehicles 3 m/s and
leave 60 s after the sighting, sensors reach 300 m: every cage takes a few
stations, so each candidate plans in seconds.
"""

from __future__ import annotations

import json
import math
import os
import signal
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from pyproj import Transformer
from rasterio.transform import from_origin

from geocage.cli import cli
from geocage.config import load_config
from geocage.errors import InputError
from geocage.sweep import (
    FIGURES,
    JOURNAL_NAME,
    NODATA,
    OUTPUT_NAMES,
    Candidates,
    SweepInterruptedError,
    evaluate_candidate,
    file_candidates,
    fleet_config,
    grid_candidates,
    open_client,
    prepare_sweep,
    read_journal,
    run_sweep,
    write_sweep_files,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROWS, COLS, CELL_M = 60, 100, 50.0
X0, Y0 = 600_000.0, 6_200_000.0
DEPTH_M = 20.0
BASE_RC = (30, 4)
ENTITY_M_S, FLEET_M_S, DELAY_S, RANGE_M = 0.2, 3.0, 60.0, 300.0
CAP = 8  # vehicles per base
BAY_RC, OPEN_RC, LAND_RC = (48, 70), (20, 70), (45, 58)


def _xy(rc: tuple[int, int]) -> tuple[float, float]:
    return X0 + (rc[1] + 0.5) * CELL_M, Y0 - (rc[0] + 0.5) * CELL_M


def _lonlat(rc: tuple[int, int]) -> tuple[float, float]:
    return Transformer.from_crs(32632, 4326, always_xy=True).transform(*_xy(rc))


def _depth() -> np.ndarray:
    depth = np.full((ROWS, COLS), DEPTH_M, "float32")
    depth[:, :2] = -5.0  # west coast
    depth[36:, 55:86] = -5.0  # a headland ...
    depth[40:56, 60:81] = DEPTH_M  # ... with a bay inside
    depth[36:40, 66:75] = DEPTH_M  # its mouth, 9 cells wide
    depth[36:40, 68:73] = -5.0  # an island in the mouth: two gaps of 2 cells
    return depth


def _config_text(sighting_rc: tuple[int, int], starts: int = 1) -> str:
    slon, slat = _lonlat(sighting_rc)
    blon, blat = _lonlat(BASE_RC)
    start = f"{{ lon = {blon!r}, lat = {blat!r}, depth_m = 0.0 }}"
    return f"""name = "flat"
[terrain]
bathymetry = "flat.tif"
values = "depth"
[entity]
sightings = [{{ lon = {slon!r}, lat = {slat!r}, depth_m = 5.0, time = "2026-06-01T08:00:00Z" }}]
speed_m_s = {ENTITY_M_S}
[fleet]
speed_m_s = {FLEET_M_S}
deploy_time = "2026-06-01T08:01:00Z"
starts = [{", ".join([start] * starts)}]
[sensor]
range_m = {RANGE_M}
"""


@pytest.fixture(scope="module")
def survey(tmp_path_factory) -> Path:
    """The flat survey on disk: flat.tif, flat.toml (the base as the one start) and points.geojson."""
    folder = tmp_path_factory.mktemp("flat")
    profile = {
        "driver": "GTiff",
        "height": ROWS,
        "width": COLS,
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:32632",
        "transform": from_origin(X0, Y0, CELL_M, CELL_M),
        "nodata": -9999.0,
    }
    with rasterio.open(folder / "flat.tif", "w", **profile) as dst:
        dst.write(_depth(), 1)
    (folder / "flat.toml").write_text(_config_text(BASE_RC), encoding="utf-8")
    points = [(30, 24), LAND_RC, BAY_RC, (30, 44)]  # one on the headland
    features = [
        {
            "type": "Feature",
            "properties": {"n": i},
            "geometry": {"type": "Point", "coordinates": list(_lonlat(rc))},
        }
        for i, rc in enumerate(points)
    ]
    (folder / "points.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return folder


@pytest.fixture(scope="module")
def ctx(survey):
    return prepare_sweep(load_config(survey / "flat.toml"), max_vehicles_per_base=CAP)


_RECORDS: dict[tuple[int, int], dict] = {}


def _record(ctx, rc: tuple[int, int]) -> dict:
    """evaluate_candidate at a cell, once per test module."""
    if rc not in _RECORDS:
        _RECORDS[rc] = evaluate_candidate(ctx, 0, *_xy(rc))
    return _RECORDS[rc]


def _far_radius_m(distance_m: float, sign: float) -> float:
    """Contaminated radius a circular cage must hold on the flat seabed (closed form).

    The cage of radius rho around a sighting D from the base closes when a
    vehicle reaches its near side (sign -1, a lower bound) or its far side
    (sign +1, the bottleneck of a ring of stations): rho = v_e (t_d + (D +
    sign rho) / v_p), so rho = v_e (t_d + D / v_p) / (1 - sign v_e / v_p).
    """
    return ENTITY_M_S * (DELAY_S + distance_m / FLEET_M_S) / (1.0 - sign * ENTITY_M_S / FLEET_M_S)


def test_auvs_needed_grow_with_distance_as_the_flat_closed_form_says(ctx):
    cols = (24, 44, 64)
    records = [_record(ctx, (30, c)) for c in cols]
    assert [r["status"] for r in records] == ["cageable"] * 3
    walls = [r["wall_area_m2"] for r in records]
    auvs = [r["auvs_needed"] for r in records]
    assert walls == sorted(walls) and walls[0] < walls[-1]
    assert auvs == sorted(auvs) and auvs[0] < auvs[-1]
    for col, wall, n in zip(cols, walls, auvs, strict=True):
        distance_m = (col - BASE_RC[1]) * CELL_M
        low, high = _far_radius_m(distance_m, -1.0), _far_radius_m(distance_m, 1.0)
        # the wall rings at least the near-side radius and, with the scan's 1.6x design-time
        # steps, stays within twice the ring of the far-side (bottleneck) radius
        assert 0.95 * 2 * math.pi * low * DEPTH_M <= wall <= 2.0 * 2 * math.pi * high * DEPTH_M
        # a disc covers at most 2 r of the ring
        assert n >= math.ceil(2 * math.pi * low / (2 * RANGE_M))


def test_a_bay_closed_by_an_island_needs_fewer(ctx):
    bay, open_water = _record(ctx, BAY_RC), _record(ctx, OPEN_RC)
    assert bay["status"] == open_water["status"] == "cageable"
    assert bay["auvs_needed"] < open_water["auvs_needed"]
    # the two 100 m gaps of the mouth, one 300 m station each, close the bay: never more than that
    # (the search's dense pass may find a ring small enough for one station at an early design time)
    assert bay["auvs_needed"] <= 2
    if bay["auvs_needed"] == 2:
        assert bay["cage_length_m"] == pytest.approx(2 * 2 * CELL_M, rel=0.01)
        assert bay["wall_area_m2"] <= 2 * 2 * CELL_M * DEPTH_M


def test_candidates_on_land_are_skipped(ctx, survey):
    grid = grid_candidates(ctx.terrain, spacing_m=500.0)
    cells = [ctx.terrain.rowcol(x, y) for x, y in zip(grid.x_m, grid.y_m, strict=True)]
    assert all(ctx.terrain.water[r, c] for r, c in cells)
    centres = _depth()[5::10, 5::10]  # the 500 m cells' centres on the 50 m grid
    assert grid.shape == centres.shape == (6, 10)
    assert len(grid) == int(np.sum(centres > 0)) == 60 - 4  # four centres on the headland
    points = file_candidates(ctx.terrain, survey / "points.geojson", spacing_m=500.0)
    assert points.skip == ("", "on land", "", "")


def test_the_figure_equals_geocage_plan_with_enough_vehicles(ctx, survey):
    from geocage.plan.planner import plan_scenario

    record = _record(ctx, OPEN_RC)
    (survey / "open.toml").write_text(_config_text(OPEN_RC, starts=CAP), encoding="utf-8")
    cfg = load_config(survey / "open.toml")
    assert len(cfg.fleet.starts) == len(fleet_config(load_config(survey / "flat.toml"), CAP).fleet.starts)
    phase = plan_scenario(cfg).phases[0]
    assert phase.reachable
    assert len(phase.stations_xyz_m) == record["auvs_needed"]
    assert phase.wall_area_m2 == pytest.approx(record["wall_area_m2"], rel=1e-9)
    assert phase.margin_s == pytest.approx(record["margin_s"], rel=1e-6)
    assert phase.design_s == pytest.approx(record["design_s"], rel=1e-9)


@pytest.fixture(scope="module")
def client():
    with open_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def points(ctx, survey) -> Candidates:
    return file_candidates(ctx.terrain, survey / "points.geojson", spacing_m=500.0)


def _files(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in OUTPUT_NAMES}


@pytest.fixture(scope="module")
def full_run(ctx, points, client, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("full")
    records = run_sweep(ctx, points, out / JOURNAL_NAME, client)
    write_sweep_files(ctx, points, records, out, complete=True)
    return out


def test_resume_after_an_interruption_gives_the_same_outputs(ctx, points, client, full_run, tmp_path):
    journal = tmp_path / JOURNAL_NAME

    def stop_after_two(record, done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(SweepInterruptedError, match="2 of 4 candidates done"):
        run_sweep(ctx, points, journal, client, on_result=stop_after_two)
    _, partial = read_journal(journal)
    assert len(partial) == 2
    write_sweep_files(ctx, points, partial, tmp_path, complete=False)  # what Ctrl-C leaves
    seen = []
    records = run_sweep(ctx, points, journal, client, on_result=lambda r, d, t: seen.append(r["id"]))
    assert sorted(seen) == sorted(set(range(4)) - set(partial))
    write_sweep_files(ctx, points, records, tmp_path, complete=True)
    assert _files(tmp_path) == _files(full_run)


def test_a_journal_of_another_sweep_is_refused(ctx, points, client, full_run, tmp_path):
    other = replace(points, spacing_m=600.0)
    with pytest.raises(InputError, match="belongs to a different sweep"):
        run_sweep(ctx, other, full_run / JOURNAL_NAME, client)


def test_a_killed_worker_loses_and_duplicates_nothing(ctx, points, tmp_path):
    journal = tmp_path / JOURNAL_NAME
    with open_client(workers=2) as own:
        killed = []

        def kill_a_busy_worker(record, done, total):
            if killed or record["status"] == "skipped":
                return
            busy = [w for w, tasks in own.processing().items() if tasks]
            if busy:
                pid = own.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)  # a worker process of this test's own cluster
                killed.append(pid)

        records = run_sweep(ctx, points, journal, own, on_result=kill_a_busy_worker)
        # every worker, the one the nanny started again too, runs with glibc's thresholds set
        # (geocage.sweep.workers: Dask's MALLOC_TRIM_THRESHOLD_ made numpy 6x slower there)
        from geocage.sweep.workers import freed_memory_kept

        kept = own.run(freed_memory_kept)
    assert killed
    assert len(kept) == 2 and all(kept.values()), kept
    ids = [json.loads(line)["id"] for line in journal.read_text().splitlines()[1:]]
    assert sorted(ids) == [0, 1, 2, 3] == sorted(records)
    assert records[1]["status"] == "skipped" and records[1]["reason"] == "on land"


def test_sweep_tif_opens_with_crs_transform_band_names_and_nodata(ctx, points, full_run):
    records = {
        r["properties"]["id"]: r for r in json.loads((full_run / "sweep.geojson").read_text())["features"]
    }
    with rasterio.open(full_run / "sweep.tif") as src:
        assert src.crs == ctx.terrain.crs
        assert src.transform == points.transform
        assert src.descriptions == FIGURES
        assert src.nodata == NODATA
        assert (src.height, src.width) == points.shape
        bands = src.read()
    for i in range(len(points)):
        r, c = points.row[i], points.col[i]
        props = records[int(points.id[i])]["properties"]
        if props["status"] == "cageable":
            assert bands[0, r, c] == props["auvs_needed"]
            assert bands[1, r, c] == pytest.approx(props["wall_area_m2"], rel=1e-6)
        else:
            assert np.all(bands[:, r, c] == NODATA)
    assert np.sum(bands[0] != NODATA) == 3  # three candidates in water, on three cells
    summary = json.loads((full_run / "summary.json").read_text())
    assert summary["complete"] and summary["skipped"] == 1 and summary["cageable"] == 3
    assert summary["cageable_curve"][-1]["fraction"] == 1.0


def test_cli_refuses_bad_input_with_exit_2(survey, tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        cli, ["sweep", str(survey / "flat.toml"), "--out", str(tmp_path / "a"), "--spacing-m", "10"]
    )
    assert result.exit_code == 2 and "finer than the terrain's 50 m cells" in result.output
    assert "Traceback" not in result.output
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "sweep.tif").write_bytes(b"not ours")
    result = runner.invoke(cli, ["sweep", str(survey / "flat.toml"), "--out", str(tmp_path / "b")])
    assert result.exit_code == 2 and "pass --overwrite" in result.output
    result = runner.invoke(
        cli,
        [
            "sweep",
            str(survey / "flat.toml"),
            "--out",
            str(tmp_path / "c"),
            "--workers",
            "1",
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
    )
    assert result.exit_code == 2 and "not both" in result.output


def test_an_existing_cluster_by_its_scheduler_address_gives_identical_records(
    ctx, points, client, full_run, tmp_path
):
    with open_client(scheduler=client.scheduler.address) as remote:
        assert remote.cluster is None
        records = run_sweep(ctx, points, tmp_path / JOURNAL_NAME, remote)
    _, expected = read_journal(full_run / JOURNAL_NAME)
    assert records == expected
