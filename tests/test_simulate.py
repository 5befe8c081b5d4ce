"""Tests of geocage.simulate.simulation: seeded runs on synthetic bays and the four real regions.

Every run is checked for the invariants the simulation promises (the entity
stays in water and within its top speed, vehicles within fleet speed, no
guarantee is violated on a correct plan) and the guarantee checks are shown
to fire on a deliberately broken cage.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from pyproj import Transformer
from rasterio.transform import from_origin
from shapely.geometry import Point

from geocage.config import load_config
from geocage.errors import InputError
from geocage.simulate import (
    OUTCOMES,
    SimulationResult,
    prepare_simulation,
    run_simulation,
    simulate_prepared,
    thin_steps,
    write_simulation,
)
from geocage.simulate import kernels as sk
from geocage.terrain import make_terrain

ROOT = Path(__file__).resolve().parents[1]
X0, Y0 = 500_000.0, 6_200_000.0
T0 = "2026-06-01T08:00:00Z"


# --------------------------------------------------------------------------- synthetic scenarios


def _write_scenario(folder: Path, depth: np.ndarray, cell_m: float, sight_rc, starts_rc, **keys) -> Path:
    """A GeoTIFF (elevation, EPSG:32632) and a scenario TOML around it; returns the TOML path."""
    folder.mkdir(parents=True, exist_ok=True)
    rows, cols = depth.shape
    with rasterio.open(
        folder / "bathy.tif", "w", driver="GTiff", height=rows, width=cols, count=1, dtype="float32",
        crs="EPSG:32632", transform=from_origin(X0, Y0, cell_m, cell_m), nodata=-9999.0,
    ) as ds:  # fmt: skip
        ds.write((-depth).astype("float32"), 1)
    tf = Transformer.from_crs(32632, 4326, always_xy=True)

    def lonlat(r: float, c: float) -> tuple[float, float]:
        return tf.transform(X0 + (c + 0.5) * cell_m, Y0 - (r + 0.5) * cell_m)

    sightings = [(*sight_rc, 0)] if not isinstance(sight_rc[0], tuple) else list(sight_rc)
    items = []
    for r, c, minute in sightings:
        lon, lat = lonlat(r, c)
        items.append(
            f'{{ lon = {lon}, lat = {lat}, depth_m = 5.0, time = "2026-06-01T08:{minute:02d}:00Z" }}'
        )
    starts = ", ".join(
        f"{{ lon = {a!r}, lat = {b!r}, depth_m = 0.0 }}" for a, b in (lonlat(*rc) for rc in starts_rc)
    )
    text = f"""name = "{folder.name}"
[terrain]
bathymetry = "bathy.tif"
values = "elevation"
[entity]
sightings = [ {", ".join(items)} ]
speed_m_s = {keys.get("entity_speed", 0.5)}
[fleet]
speed_m_s = {keys.get("fleet_speed", 2.0)}
deploy_time = "2026-06-01T08:{keys.get("deploy", "02:00")}Z"
starts = [ {starts} ]
[sensor]
shape = "sphere"
range_m = {keys.get("range_m", 150.0)}
[simulate]
duration_s = {keys.get("duration_s", 3600.0)}
step_s = 30.0
detection_probability = {keys.get("detection", 0.2)}
"""
    path = folder / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _bay_depth() -> np.ndarray:
    """40 x 40 cells of 50 m: 20 m of water, a coast on the west, a peninsula and an island."""
    depth = np.full((40, 40), 20.0)
    depth[:, :4] = -5.0
    depth[16:22, 4:14] = -3.0
    depth[5:8, 26:30] = -2.0
    return depth


@pytest.fixture(scope="module")
def bay_config(tmp_path_factory) -> Path:
    rng = np.random.default_rng(7)
    rows, cols = rng.integers(24, 29, 10), rng.integers(17, 28, 10)
    starts = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]
    sightings = ((20, 22, 0), (24, 22, 3))  # the second one is a scheduled observation at 180 s
    folder = tmp_path_factory.mktemp("bay")
    return _write_scenario(folder, _bay_depth(), 50.0, sightings, starts, deploy="00:30", fleet_speed=3.0)


@pytest.fixture(scope="module")
def bay(bay_config):
    return prepare_simulation(load_config(bay_config))


def _with(setup, **simulate):
    """The same prepared scenario with other [simulate] settings (no re-planning)."""
    cfg = setup.config
    return replace(setup, config=replace(cfg, simulate=replace(cfg.simulate, **simulate)))


def _xy_speed_ok(result: SimulationResult, speed_m_s: float) -> bool:
    step = np.linalg.norm(np.diff(result.entity_xyz_m, axis=0), axis=1)
    dt = np.diff(result.times_s)
    return bool(np.all(step <= speed_m_s * dt + 1e-6))


def _violations(result: SimulationResult) -> list[dict]:
    return [e for e in result.events if e["event"] == "guarantee_violated"]


# --------------------------------------------------------------------------- invariants on the bay


@pytest.mark.parametrize("model", ["random_walk", "straight", "adversary"])
def test_runs_keep_the_physics_and_the_guarantees(bay, model):
    setup = _with(bay, entity_model=model)
    cfg = setup.config
    water = setup.water
    for seed in range(4):
        # the full Algorithm 1 (containing cages re-planned) for the random walk; captures only otherwise
        result = simulate_prepared(setup, seed=seed, replan_containing=model == "random_walk")
        assert result.outcome in OUTCOMES
        assert _violations(result) == [], result.message
        assert result.outcome != "escaped" or any(e["event"] == "escaped" for e in result.events)
        # the entity moves at most at its top speed and never touches land
        assert _xy_speed_ok(result, cfg.entity.speed_m_s)
        for p0, p1 in zip(result.entity_xyz_m[:-1], result.entity_xyz_m[1:], strict=True):
            assert water.clear(p0[:2], p1[:2])
        # vehicles move at most at fleet speed
        dv = np.linalg.norm(np.diff(result.vehicles_xyz_m, axis=0), axis=2)
        assert np.all(dv <= cfg.fleet.speed_m_s * np.diff(result.times_s)[:, None] * (1 + 1e-6) + 1e-6)
        # events in time order, each with the contract's keys
        ts = [e["t_s"] for e in result.events]
        assert ts == sorted(ts)
        _check_outcome_against_plans(setup, result)
        assert all({"t_s", "time", "event"} <= set(e) for e in result.events)


def test_after_closing_the_entity_is_inside_or_seen_crossing(bay):
    """Independent re-check of the containing guarantee on the track (first cage only)."""
    setup = replace(_with(bay, detection_probability=0.0, entity_model="adversary"), scheduled=())
    region = setup.first_cage.region
    for seed in range(3):
        result = simulate_prepared(setup, seed=seed)
        closed = [e["t_s"] for e in result.events if e["event"] == "cage_closed" and e["phase"] == 1]
        assert closed, "the first cage must close in this bay"
        breach = [e["t_s"] for e in result.events if e.get("source") == "breach"]
        end = breach[0] if breach else math.inf
        for t, p in zip(result.times_s, result.entity_xyz_m, strict=True):
            if closed[0] <= t < end:
                assert shapely.contains_xy(region, p[0], p[1])
        # the adversary runs for the exit once the cage is closed: it must be seen at the wall
        assert breach, "the adversary should reach the wall within the hour"
        ev = next(e for e in result.events if e.get("source") == "breach")
        assert ev["distance_m"] <= setup.config.sensor.range_m * (1 + 1e-6)


def test_captures_are_within_sensor_range(bay):
    setup = _with(bay, detection_probability=0.5)
    captured = 0
    r_s = setup.config.sensor.range_m
    for seed in range(5):
        result = simulate_prepared(setup, seed=seed, replan_containing=False)
        assert _violations(result) == []
        if result.outcome == "captured":
            captured += 1
            ev = next(e for e in result.events if e["event"] == "captured")
            assert ev["distance_m"] <= r_s * (1 + 1e-6)
            planned = [e for e in result.events if e["event"] == "capture_planned"]
            assert planned and planned[-1]["reachable"] is True
            # independent: at the last step some vehicle is within range (plus one step of motion)
            slack = (
                setup.config.entity.speed_m_s + setup.config.fleet.speed_m_s
            ) * setup.config.simulate.step_s
            d = np.linalg.norm(result.vehicles_xyz_m[-1] - result.entity_xyz_m[-1], axis=1).min()
            assert d <= r_s + slack
    assert captured >= 1


def test_scheduled_sighting_is_the_true_position(bay):
    setup = _with(bay, detection_probability=0.0)
    result = simulate_prepared(setup, seed=2)
    ev = next(e for e in result.events if e["event"] == "sighting" and e["source"] == "scheduled")
    assert ev["t_s"] == pytest.approx(180.0)
    step = next(s for s in result.steps if s["t_s"] == ev["t_s"])
    assert [ev["lon"], ev["lat"]] == pytest.approx(step["entity"][:2], abs=1e-6)
    cfg_s = setup.config.entity.sightings[1]
    assert abs(ev["lon"] - cfg_s.lon) + abs(ev["lat"] - cfg_s.lat) > 1e-6


def test_a_closed_cage_at_the_end_is_contained(bay):
    setup = replace(_with(bay, detection_probability=0.0), scheduled=())
    close = setup.first.close_s
    short = replace(setup, times_s=setup.times_s[setup.times_s <= close + 60.0])
    for seed in range(3):
        result = simulate_prepared(short, seed=seed)
        assert result.outcome == "contained", result.message
        assert [e["event"] for e in result.events] == ["sighting", "cage_planned", "cage_closed"]
        assert _violations(result) == []


def test_same_seed_same_run(bay):
    a = simulate_prepared(bay, seed=11)
    b = simulate_prepared(bay, seed=11)
    assert a.events == b.events
    np.testing.assert_array_equal(a.entity_xyz_m, b.entity_xyz_m)
    c = simulate_prepared(bay, seed=12)
    assert not np.array_equal(a.entity_xyz_m, c.entity_xyz_m)


# --------------------------------------------------------------------------- the checks can fail


def test_a_leaky_cage_is_reported_as_a_violation(bay):
    """A cover that lies: the sensors are 800 m north of the wall they claim to cover."""
    shifted = bay.first.stations_xyz_m + np.array([0.0, 800.0, 0.0])
    setup = replace(
        _with(bay, detection_probability=0.0), scheduled=(), first=replace(bay.first, stations_xyz_m=shifted)
    )
    for seed in range(2):
        result = simulate_prepared(setup, seed=seed, replan_containing=False)
        bad = _violations(result)
        assert bad and bad[0]["check"] == "left_cage_unseen", result.message
        assert result.outcome == "escaped"
        assert "guarantee violated" in result.message


def test_a_cage_closed_around_nothing_is_reported(bay):
    """An inside region that is not where the entity is: caught when the cage closes."""
    s0 = bay.scenario.sightings[0]
    away = Point(s0.x_m + 600.0, s0.y_m).buffer(100.0)
    broken = replace(bay.first_cage, region=away, lines=shapely.MultiLineString([away.exterior]))
    setup = replace(_with(bay, detection_probability=0.0), scheduled=(), first_cage=broken)
    result = simulate_prepared(setup, seed=0, replan_containing=False)
    assert [e["check"] for e in _violations(result)] == ["inside_at_close"]
    assert result.outcome == "escaped"


def test_an_entity_faster_than_planned_breaks_the_bound(bay):
    cfg = bay.config
    fast = replace(bay, config=replace(cfg, entity=replace(cfg.entity, speed_m_s=5.0)))
    result = simulate_prepared(_with(fast, entity_model="straight"), seed=1)
    assert [e["check"] for e in _violations(result)][:1] == ["contaminated_bound"]
    assert result.outcome == "escaped"


# --------------------------------------------------------------------------- not containable


def test_a_too_slow_fleet_is_not_containable(tmp_path):
    depth = np.full((30, 30), 15.0)
    path = _write_scenario(tmp_path / "slow", depth, 50.0, (15, 15), [(2, 2), (3, 3), (4, 4), (5, 5)],
                           fleet_speed=0.05, duration_s=1800.0)  # fmt: skip
    result = run_simulation(load_config(path), seed=0)
    assert result.outcome == "not_containable"
    assert "fleet is too slow" in result.message or "fleet speed of at least" in result.message
    assert not any(e["event"] == "captured" for e in result.events)
    assert _violations(result) == []


# --------------------------------------------------------------------------- files


def test_write_simulation_files_and_overwrite(bay, tmp_path):
    result = simulate_prepared(bay, seed=3)
    out = tmp_path / "run"
    written = write_simulation(result, out)
    assert (out / "timeline.json") in written and (out / "summary.json").is_file()
    assert (out / "phase-1" / "plan.geojson").is_file()
    assert len(list(out.glob("phase-*"))) == len(result.phases)
    timeline = json.loads((out / "timeline.json").read_text())
    assert timeline["outcome"] == result.outcome and timeline["seed"] == 3
    assert timeline["events"][0]["event"] == "sighting" and timeline["events"][0]["time"] == T0
    step = timeline["steps"][0]
    assert set(step) == {"t_s", "entity", "vehicles"} and len(step["entity"]) == 3
    assert len(step["vehicles"]) == len(bay.config.fleet.starts)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == result.outcome and summary["guarantee_violations"] == 0
    with pytest.raises(InputError, match="exists; pass --overwrite"):
        write_simulation(result, out)
    write_simulation(result, out, overwrite=True)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        write_simulation(result, tmp_path / "a-file", overwrite=True)


def test_thin_steps_keeps_events_and_the_end():
    steps = [{"t_s": float(t), "entity": [0, 0, 0], "vehicles": []} for t in range(5000)]
    events = [{"t_s": 1234.5, "event": "sighting"}]
    thin = thin_steps(steps, events, limit=500)
    times = [s["t_s"] for s in thin]
    assert len(thin) <= 502 and times[-1] == 4999.0 and 1235.0 in times
    assert thin_steps(steps[:10], events) == steps[:10]


def test_result_rejects_unknown_outcomes(bay):
    result = simulate_prepared(bay, seed=0)
    with pytest.raises(InputError, match="outcome"):
        replace(result, outcome="won")


# --------------------------------------------------------------------------- kernels


def test_straight_run_reflects_off_land_and_never_enters_it():
    depth = np.full((20, 20), 10.0)
    depth[:, 10] = 0.0  # a land wall down the middle
    terrain = make_terrain(depth, cell_size_m=10.0, origin_xy_m=(X0, Y0))
    wm = sk.WaterMap(terrain)
    st = sk.EntityState(np.array([X0 + 55.0, Y0 - 105.0, 2.0]), heading_rad=0.0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        before = st.xyz.copy()
        sk.move_entity(wm, st, rng, 7.0, "straight")
        assert wm.clear(before[:2], st.xyz[:2])
        assert st.xyz[0] < X0 + 100.0  # stays west of the wall
        assert np.linalg.norm(st.xyz - before) <= 7.0 + 1e-9


@pytest.mark.parametrize(("model", "least"), [("straight", 0.95), ("random_walk", 0.4 * 0.95)])
def test_the_entity_keeps_moving_in_open_water_at_utm_coordinates(model, least):
    """Every step uses its budget: no step is lost to float rounding at 6e6 m coordinates."""
    terrain = make_terrain(np.full((200, 200), 30.0), cell_size_m=50.0, origin_xy_m=(600_000.0, 6_185_000.0))
    wm = sk.WaterMap(terrain)
    st = sk.EntityState(np.array([605_000.0, 6_180_000.0, 10.0]), heading_rad=0.3)
    rng = np.random.default_rng(3)
    for _ in range(100):
        before = st.xyz.copy()
        sk.move_entity(wm, st, rng, 30.0, model)
        horizontal = float(np.hypot(*(st.xyz[:2] - before[:2])))
        assert least * 30.0 * 0.95 <= horizontal <= 30.0 + 1e-6
        assert np.linalg.norm(st.xyz - before) <= 30.0 + 1e-6


def test_next_hop_field_leads_to_the_target_around_land():
    depth = np.full((15, 15), 10.0)
    depth[2:13, 7] = 0.0
    terrain = make_terrain(depth, cell_size_m=10.0, origin_xy_m=(X0, Y0))
    wm = sk.WaterMap(terrain)
    target = np.zeros((15, 15), bool)
    target[7, 13] = True
    hop = sk.next_hop_field(wm, target)
    cell, rows = 7 * 15 + 1, []
    while hop[cell] >= 0 and len(rows) < 100:
        cell = int(hop[cell])
        rows.append(cell // 15)
        assert terrain.water.flat[cell]
    assert cell == 7 * 15 + 13
    assert min(rows) <= 1 or max(rows) >= 13  # it went round the wall


# --------------------------------------------------------------------------- real regions

# Overrides that keep each region's planner search short so the file runs in
# well under a minute; bench/bench_simulate.py runs the configs as they are,
# 100 seeds per region. Kattegat (1000 x 600 cells of 400 m) is read through a
# 90 x 90 window of its real raster around the sighting.
REAL = {
    "medes": ("medes.toml", ["sensor.range_m=80.0", 'fleet.deploy_time="2026-08-01T10:00:30Z"']),
    "sandy_strait": (
        "sandy_strait.toml",
        ["fleet.speed_m_s=3.0", 'fleet.deploy_time="2026-09-15T22:01:00Z"'],
    ),
    "firth_of_lorn": ("firth_of_lorn.toml", []),
    "kattegat": ("kattegat.toml", ["fleet.speed_m_s=10.0"]),
}
WINDOWED = {"kattegat": 45}


def _window_copy(src: Path, dst: Path, lonlat: tuple[float, float], half: int) -> Path:
    """A (2 half)^2-cell window of a raster around a point, with its tags (values = elevation)."""
    from rasterio.windows import Window

    with rasterio.open(src) as ds:
        x, y = Transformer.from_crs(4326, ds.crs, always_xy=True).transform(*lonlat)
        row, col = ds.index(x, y)
        win = Window(col - half, row - half, 2 * half, 2 * half).intersection(
            Window(0, 0, ds.width, ds.height)
        )
        profile = ds.profile | {
            "height": win.height,
            "width": win.width,
            "transform": ds.window_transform(win),
        }
        with rasterio.open(dst, "w", **profile) as out:
            out.write(ds.read(window=win))
            out.update_tags(**ds.tags())
            out.update_tags(1, **ds.tags(1))
    return dst


def _check_outcome_against_plans(setup, result) -> None:
    """not_containable exactly when no reachable cage was ever planned."""
    reachable = [
        e for e in result.events if e["event"] in ("cage_planned", "capture_planned") and e["reachable"]
    ]
    assert (result.outcome == "not_containable") == (not reachable), result.message
    if setup.first is not None and setup.first.reachable:
        kinds = {e["event"] for e in result.events}
        assert (
            "cage_closed" in kinds or "capture_planned" in kinds or result.times_s[-1] < setup.first.close_s
        )


@pytest.mark.parametrize("region", sorted(REAL))
def test_real_region_runs(region, tmp_path):
    from conftest import region_paths

    bathy, _coast = region_paths(region)  # skips without ../shared/data
    name, overrides = REAL[region]
    overrides = [*overrides, "simulate.duration_s=3600"]
    if region in WINDOWED:
        s0 = load_config(ROOT / "pipelines" / name).entity.sightings[0]
        small = _window_copy(bathy, tmp_path / "bathymetry.tif", (s0.lon, s0.lat), WINDOWED[region])
        overrides.append(f'terrain.bathymetry="{small}"')
    cfg = load_config(ROOT / "pipelines" / name, overrides=overrides)
    setup = prepare_simulation(cfg)
    for model, seed in (("random_walk", 0), ("straight", 1), ("adversary", 2)):
        result = simulate_prepared(_with(setup, entity_model=model), seed=seed, replan_containing=False)
        assert _violations(result) == [], result.message
        assert _xy_speed_ok(result, cfg.entity.speed_m_s)
        for p0, p1 in zip(result.entity_xyz_m[:-1], result.entity_xyz_m[1:], strict=True):
            assert setup.water.clear(p0[:2], p1[:2])
        _check_outcome_against_plans(setup, result)


# --------------------------------------------------------------------------- deployment time


@pytest.mark.parametrize("seed", [0, 1])
def test_no_vehicle_moves_before_the_deployment(tmp_path, seed):
    """The fleet deploys 8 min after the sighting; a scheduled sighting at 3 min and sure detections
    must not send any vehicle off early (#15: vehicles moved at t = 300 s before a 1800 s deployment)."""
    rng = np.random.default_rng(7)
    starts = [
        (int(r), int(c)) for r, c in zip(rng.integers(24, 29, 10), rng.integers(17, 28, 10), strict=True)
    ]
    path = _write_scenario(
        tmp_path / "late", _bay_depth(), 50.0, ((20, 22, 0), (24, 22, 3)), starts,
        deploy="08:00", fleet_speed=3.0, detection=1.0,
    )  # fmt: skip
    setup = prepare_simulation(load_config(path))
    deploy_s = setup.scenario.deploy_s
    assert deploy_s == pytest.approx(480.0)
    result = simulate_prepared(setup, seed=seed)
    before = result.times_s <= deploy_s
    assert before.sum() > 10  # the run does go through the wait
    still = result.vehicles_xyz_m[before] - setup.scenario.starts_xyz_m[None, :, :]
    assert np.abs(still).max() < 1e-3  # metres (float noise of the route knots only)
    moved = np.abs(result.vehicles_xyz_m[~before] - setup.scenario.starts_xyz_m[None]).max()
    assert moved > 0.0  # and they do leave afterwards
    for ev in result.events:
        if ev["event"] == "sighting" and ev["source"] == "detection":
            assert ev["t_s"] >= deploy_s
        if ev["event"] in ("cage_closed", "shrink_started", "captured"):
            assert ev["t_s"] > deploy_s
