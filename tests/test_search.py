"""The design-time search finds the reachable cage with the fewest AUVs, and says what would make one.

Synthetic flat seabeds written as GeoTIFFs (EPSG:32632) so the whole
pipeline runs on them, and one scenario per real region.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from geocage.cage.cut import Cut, solve_cut
from geocage.config import load_config
from geocage.errors import InfeasibleError, InputError
from geocage.plan import plan_scenario, prepare_scenario, size_fleet
from geocage.plan.search import SCAN_FACTOR, _Cache, _Search
from tests.conftest import sample_config_text

ROOT = Path(__file__).resolve().parents[1]
CELL_M = 25.0
ORIGIN = (600_000.0, 6_200_000.0)


def _write_flat(
    tmp: Path, *, size_m: float, depth_m: float = 40.0, shoal_m: tuple[float, float] | None = None
) -> tuple[Path, tuple[float, float]]:
    """A flat seabed of ``depth_m`` (25 m cells), a square of side ``size_m``; the tif and its centre.

    ``shoal_m`` (inner, outer radius): a ring of 1 m deep water around the centre, too shallow for a
    station to hold in (1 m of water kept above and below it) yet open water the entity crosses.
    """
    import rasterio
    from affine import Affine

    n = round(size_m / CELL_M)
    path = tmp / "flat.tif"
    depth = np.full((n, n), depth_m, dtype="float32")
    if shoal_m is not None:
        d_m = np.hypot(*np.meshgrid(np.arange(n) - n / 2, np.arange(n) - n / 2)) * CELL_M
        depth[(d_m >= shoal_m[0]) & (d_m <= shoal_m[1])] = 1.0
    with rasterio.open(
        path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32", crs="EPSG:32632",
        transform=Affine(CELL_M, 0, ORIGIN[0], 0, -CELL_M, ORIGIN[1]), nodata=np.nan,
    ) as ds:  # fmt: skip
        ds.write(depth, 1)
    return path, (ORIGIN[0] + size_m / 2 + CELL_M / 2, ORIGIN[1] - size_m / 2 - CELL_M / 2)


def _flat_config(
    tmp: Path, *, size_m: float, vehicles: int, starts_xy=None, extra: str = "", shoal_m=None
) -> Path:
    """The issue's flat case: entity 0.5 m/s, fleet 2 m/s, deployed 20 min after sighting, 120 m spheres."""
    from pyproj import Transformer

    tif, (cx, cy) = _write_flat(tmp, size_m=size_m, shoal_m=shoal_m)
    to_ll = Transformer.from_crs(32632, 4326, always_xy=True)
    lon, lat = to_ll.transform(cx, cy)
    points = starts_xy or [(cx, cy)] * vehicles
    starts = ",\n".join(
        "  {{ lon = {:.7f}, lat = {:.7f}, depth_m = 0.0 }}".format(*to_ll.transform(x, y)) for x, y in points
    )
    cfg = tmp / "flat.toml"
    cfg.write_text(
        f'name = "flat"\n[terrain]\nbathymetry = "{tif}"\nvalues = "depth"\n'
        f"[entity]\nsightings = [{{ lon = {lon:.7f}, lat = {lat:.7f}, depth_m = 10.0, "
        'time = "2026-06-01T08:00:00Z" }]\nspeed_m_s = 0.5\n'
        f'[fleet]\nspeed_m_s = 2.0\ndeploy_time = "2026-06-01T08:20:00Z"\nstarts = [\n{starts}\n]\n'
        f'[sensor]\nshape = "sphere"\nrange_m = 120.0\n{extra}'
    )
    return cfg


@pytest.fixture(scope="module")
def flat(tmp_path_factory):
    """60 vehicles at the sighting of a flat 40 m seabed (5 km square)."""
    cfg = load_config(_flat_config(tmp_path_factory.mktemp("flat"), size_m=5000.0, vehicles=60))
    return cfg, plan_scenario(cfg)


def test_flat_best_cage_lies_between_two_scan_points(flat):
    """The scan evaluates 1200 s and 1920 s; the cage with the fewest AUVs is designed between them.

    Today's main returns 28 AUVs at 1920 s (the bisection starts from the last unreachable design
    time of the whole scan, far above the first reachable one); this search returns 25 or fewer.
    """
    _cfg, result = flat
    summary = result.plan.summary
    design_s = summary["design_time_s"]
    assert summary["reachable"] is True
    assert 1200.0 < design_s < 1200.0 * SCAN_FACTOR
    assert summary["auv_count"] <= 25
    # the continuous optimum: the circle where entity and fleet arrive together, r = 800 m
    optimum_m2 = 2 * math.pi * 800.0 * 40.0
    assert summary["wall_area_m2"] <= 1.10 * optimum_m2


def test_flat_summary_states_bracket_resolution_and_stop(flat):
    _cfg, result = flat
    s = result.plan.summary
    lo, hi = s["search_bracket"]
    assert lo < hi == pytest.approx(s["design_time_s"]) or s["design_time_s"] < hi
    assert hi - lo <= s["search_resolution_s"] == pytest.approx(0.01 * hi)
    reach = {round(e["design_s"], 6): e["feasible"] for e in s["search"]}
    assert reach[round(lo, 6)] is False and reach[round(hi, 6)] is True
    assert s["search_stop"].startswith("stopped at")


def test_flat_no_finer_scan_does_better(flat):
    """Design times 1 % apart from the deployment to the chosen one find no reachable cage with fewer AUVs."""
    cfg, result = flat
    best = result.plan.summary["auv_count"]
    assert _no_finer_scan_does_better(prepare_scenario(cfg), best, result.plan.summary["design_time_s"])


def _no_finer_scan_does_better(
    scn, best: int, design_s: float, *, upto: float = 1.25, cache=None, offset: float = 1.0
) -> bool:
    """Evaluate design times 1 % apart from the deployment to ``upto`` x ``design_s``: none beats ``best``.

    ``cache``: a search's own (cuts and covers of identical masks are reused); ``offset`` shifts the
    grid (1.005: half a step, design times the search's dense pass never evaluated).
    """
    search = _Search(cache or _Cache(scn))
    t = max(scn.deploy_s, 60.0) * offset
    while t <= upto * design_s:
        cache = search.cache
        cage = cache.design_cut(t)
        assert not isinstance(cage, str) or "edge" in cage or "unknown water" in cage, cage
        if (
            not isinstance(cage, str)
            and cache.stations_lower_bound(cage) <= best - 1
            and cache.could_close_in_time(cage)
        ):
            phase = search.cache.phase(t, cage, best - 1, False)  # a cover of more fails fast
            if not isinstance(phase, str) and phase.reachable:
                assert len(phase.stations_xyz_m) >= best, f"{len(phase.stations_xyz_m)} AUVs at {t:.0f} s"
        t *= 1.01
    return True


def test_a_window_of_reachable_cages_between_uncoverable_walls_is_found(tmp_path):
    """Reachability is not monotone: late, reachable, uncoverable, reachable again as T grows.

    A 1 m deep ring 1000-1100 m around the sighting: from the moment the fleet's water reaches it
    (about 1700 s) until the contaminated set crosses it (2000 s), the min cut runs along the ring,
    where no station holds (1 m of water kept above and below). The geometric scan evaluates
    1200 s (too late), 1920 s (the ring: no cover) and 3072 s (a circle of ~1550 m, reachable); a
    bisection between the last two finds a circle past the ring. The fewest AUVs close the circle
    of about 800 m in the window 1600-1700 s, strictly between two scan points of which neither is
    reachable.
    """
    cfg = load_config(_flat_config(tmp_path, size_m=5000.0, vehicles=60, shoal_m=(1000.0, 1100.0)))
    scn = prepare_scenario(cfg)
    found = _Search(_Cache(scn)).run()
    status: dict[int, str] = {}
    for e in found.evals:  # the first evaluation of each design time (the dense pass may skip it later)
        status.setdefault(round(e.design_s), e.status)
    assert status[1200] == "late" and status[1920] == "fleet"  # the geometric scan's points
    assert found.best is not None and found.best.reachable
    assert 1200.0 < found.best.design_s < 1920.0
    # the circle where entity and fleet meet (r = 800 m), not one outside the ring (r > 1100 m)
    assert found.best.wall_area_m2 <= 1.10 * 2 * math.pi * 800.0 * 40.0
    assert _no_finer_scan_does_better(scn, len(found.best.stations_xyz_m), found.best.design_s)


def test_the_stop_rule_solves_the_whole_water_body_only_when_it_could_stop(flat):
    """``_beyond`` decides as the shortest line alone would, and skips that cut when the design cage fits.

    The design cage at t holds C(t) and none of the frame, so its wet length bounds the shortest
    line from above: when it fits the stations, the whole-water-body cut is not solved.
    """
    cfg, _ = flat
    scn = prepare_scenario(cfg)
    search, reference = _Search(_Cache(scn)), _Cache(scn)
    per_m = math.pi * cfg.sensor.range_m
    skipped = 0
    for t in (600.0, 1200.0, 1920.0, 3072.0):
        line = solve_cut(reference.length_terrain, reference.sources(t), neighbourhood=cfg.cage.neighbourhood)
        shortest_m = line.cut_value_m2  # the whole water body's cut, nothing nested
        design = search.cache.design_cut(t)
        upper_m = search.cache.wet_length_m(design)
        assert upper_m >= shortest_m - 1e-6  # an upper bound, and close to it (a circle's cut)
        for count in (1, 3, 10, 30, 60):
            flows = search.cache.max_flows
            stop = search._beyond(t, count)
            assert (stop is not None) == (0.97 * shortest_m / per_m > count), (t, count)
            if 0.97 * upper_m / per_m <= count:
                assert search.cache.max_flows == flows  # decided by the design cage alone
                skipped += 1
    assert skipped >= 5


def test_flat_too_few_vehicles_gives_the_fleet_size(tmp_path):
    """With 12 AUVs no cage closes in time; the error names the fewest AUVs that would, and when."""
    cfg = load_config(_flat_config(tmp_path, size_m=5000.0, vehicles=12))
    with pytest.raises(InfeasibleError, match=r"the fewest that would close one are (\d+)") as err:
        plan_scenario(cfg)
    need = int(err.value.args[0].split("the fewest that would close one are ")[1].split()[0])
    assert 20 <= need <= 30 and "design time" in str(err.value)
    sizing = size_fleet(prepare_scenario(cfg))
    assert sizing.auvs_needed == need and sizing.auvs_available == 12


@pytest.mark.parametrize("margin", ["-100000.0", "inf", "nan"])
def test_margin_must_be_finite_and_not_negative(tmp_path, margin):
    path = _flat_config(tmp_path, size_m=1000.0, vehicles=1, extra=f"[cage]\nmargin_s = {margin}\n")
    with pytest.raises(
        InputError, match=r"cage\.margin_s .*(must be finite and >= 0|is not a finite number)"
    ):
        load_config(path)


def test_quiet_cli_ends_with_the_fleet_size(tmp_path):
    """``geocage plan -q`` on a fleet too small for any cage: exit 1 and one line with the fleet size."""
    from click.testing import CliRunner

    from geocage.cli import cli

    cfg = _flat_config(tmp_path, size_m=5000.0, vehicles=12)
    result = CliRunner().invoke(cli, ["plan", str(cfg), "--out", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines and "the fewest that would close one are" in lines[-1]
    assert not any("design time" in line and "stations" in line for line in lines[:-1])  # no INFO log


@pytest.mark.slow
def test_great_belt_with_too_few_vehicles_advises_the_fleet_size():
    """Great Belt, 12 AUVs on four boats 3 km around the sighting, 500 m spheres: no cage closes in time.

    The advice is the fleet size from the whole search (the fewest AUVs that close a cage in time,
    with as many vehicles per start as needed), not the last evaluation's reason.
    """
    import sys

    from tests.conftest import region_paths

    region_paths("kattegat")
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_search import SCENARIOS

    name, overrides = SCENARIOS["great_belt_12"]
    result = plan_scenario(load_config(ROOT / "pipelines" / name, overrides=overrides))
    summary = result.plan.summary
    assert summary["reachable"] is False
    sizing = summary["fleet_sizing"]
    assert sizing["auvs_available"] == 12 and sizing["auvs_needed"] > 12
    assert f"the fewest that would close one are {sizing['auvs_needed']}" in summary["advice"]


def _random_seabed_scenario(seed, *, vehicles=1, margin_s=0.0):
    """A 36 x 36 random seabed with islands, the sighting in the middle, a patchy fleet field from a corner.

    Returns (scn, arrival_s, fleet_s, rng): a duck-typed scenario for ``_Cache`` with the fields given.
    """
    from types import SimpleNamespace

    from geocage.terrain import make_terrain

    rng = np.random.default_rng(seed)
    n, cell_m = 36, 25.0
    depth = rng.uniform(2.0, 40.0, (n, n))
    for _ in range(6):  # islands
        r, c = rng.integers(0, n, 2)
        depth[max(r - 2, 0) : r + rng.integers(1, 4), max(c - 2, 0) : c + rng.integers(1, 4)] = -1.0
    centre = n // 2
    depth[centre - 1 : centre + 2, centre - 1 : centre + 2] = 20.0
    terrain = make_terrain(depth, cell_size_m=cell_m)
    rows, cols = np.mgrid[0:n, 0:n]
    arrival_s = np.hypot(rows - centre, cols - centre) * cell_m / 0.5
    arrival_s[terrain.land] = np.inf
    fleet_s = 200.0 + np.hypot(rows - 4, cols - 4) * cell_m / 2.0 + rng.uniform(0.0, 300.0, (n, n))
    x_m, y_m = terrain.transform @ (centre + 0.5, centre + 0.5)
    scn = SimpleNamespace(
        terrain=terrain,
        sightings=(SimpleNamespace(x_m=x_m, y_m=y_m),),
        deploy_s=200.0,
        starts_xyz_m=np.array([[*(terrain.transform @ (4.5, 4.5)), 0.0]] * vehicles),
        config=SimpleNamespace(
            sensor=SimpleNamespace(shape="sphere", range_m=40.0, cone_height_m=None),
            cage=SimpleNamespace(neighbourhood=(4, 8, 16)[seed % 3], margin_s=margin_s),
            fleet=SimpleNamespace(speed_m_s=2.0),
            missions=SimpleNamespace(min_water_m=1.0),
        ),
    )
    return scn, arrival_s, fleet_s, rng


@pytest.mark.parametrize("seed", range(8))
def test_nested_design_cuts_are_the_cuts_of_the_whole_problem(seed):
    """A design cut solved between its neighbours' cuts (the band only) is the whole problem's cut.

    As t grows the sources only grow and the outside only shrinks, so the least min cuts are
    nested; ``_Cache.design_cut`` joins what the nearest solved cuts below and above t prove to
    the terminals. Random seabeds with islands, patchy fleet fields (so the outside has holes),
    design times in random order: every cage is the one a fresh, whole-problem cut gives (the same
    inside cells, the same value), every refusal the same message; every shortest-line cut (the
    stop rule's, nested the same way) has the whole problem's value.
    """
    from geocage.cage.cut import solve_cage

    scn, arrival_s, fleet_s, rng = _random_seabed_scenario(seed)
    terrain = scn.terrain
    cache = _Cache(scn, arrival_s=arrival_s, fleet_s=fleet_s)
    times = rng.permutation(np.geomspace(60.0, 1400.0, 30))
    banded = 0
    for t in times:
        lower, upper = cache._nested(t, b"A")
        banded += lower is not None and upper is not None
        got = cache.design_cut(float(t))
        sources = cache.sources(t)
        try:
            want = solve_cage(
                terrain, sources, neighbourhood=scn.config.cage.neighbourhood,
                outside=terrain.water & (fleet_s > t) & ~sources,
            )  # fmt: skip
        except InfeasibleError as exc:
            want = str(exc)
        if isinstance(want, str):
            assert got == want, t
            continue
        assert not isinstance(got, str), (t, got)
        assert np.array_equal(got.inside, want.inside), (t, int((got.inside ^ want.inside).sum()))
        assert got.cut_value_m2 == pytest.approx(want.cut_value_m2, rel=1e-9)
        line = cache.shortest_line_cut(float(t))  # nested too: the sources grow, the frame stays
        alone = solve_cut(cache.length_terrain, sources, neighbourhood=scn.config.cage.neighbourhood)
        assert line.cut_value_m2 == pytest.approx(alone.cut_value_m2, rel=1e-9)  # a 1 m sea: many ties
    assert banded >= 10  # most were solved between two others


def test_design_times_skipped_by_their_band_are_late_or_too_long_as_whole_problem_cuts():
    """The dense pass never cuts a design time whose band of nested cuts is proven late or too long.

    ``_Search._settle`` marks the design times between two solved cuts when no cut of that band can
    close in time by its cells (``band_never_in_time``) or every one needs more stations than the
    fleet by its shortest line (``band_too_long``). Random seabeds with islands and patchy fleet
    fields, margins 0 to 300 s, 3 to 12 vehicles: every marked design time, cut afresh as a whole
    problem, fails ``could_close_by_cells`` (late) or has a wet line needing at least the stations
    the band claims (long); both kinds occur.
    """
    from geocage.plan.search import _LINE_SLACK

    late = long = 0
    for seed in range(12):
        vehicles, margin_s = (3, 6, 12)[seed % 3], (0.0, 100.0, 300.0)[seed // 3 % 3]
        scn, arrival_s, fleet_s, _ = _random_seabed_scenario(seed, vehicles=vehicles, margin_s=margin_s)
        cache = _Cache(scn, arrival_s=arrival_s, fleet_s=fleet_s)
        _Search(cache)._settle([float(t) for t in np.geomspace(60.0, 1400.0, 60)])
        per_m = np.pi * scn.config.sensor.range_m
        for t in cache.late_by_band:
            fresh = _Cache(scn, arrival_s=arrival_s, fleet_s=fleet_s)
            cut = fresh.design_untraced(t)
            if isinstance(cut, Cut):
                assert not fresh.could_close_by_cells(cut), (seed, t, cache.late_by_band[t])
                late += 1
        for t, (_, _, need) in cache.long_by_band.items():
            fresh = _Cache(scn, arrival_s=arrival_s, fleet_s=fleet_s)
            cut = fresh.design_untraced(t)
            if isinstance(cut, Cut):
                assert _LINE_SLACK * fresh.wet_length_m(cut) / per_m >= need * (1 - 1e-9), (seed, t, need)
                long += 1
    assert late >= 20 and long >= 20, (late, long)


def test_design_cuts_avoid_water_no_station_can_cover_and_find_the_coverable_wall():
    """The least wall through a shoal neck has no cover; barred, the cut walls the channel's 3 m gut.

    A 30 m basin opens to the sea through a channel: a 3 m gut one cell wide, then a 1 m shoal 5
    cells wide and 17 long with a 1-cell neck in its middle. Stations need 2 m of water (1 m above and
    below); with 30 m spheres none within reach of the neck has it, so a wall there is uncoverable
    (the cover says so). The cut given the barred water walls the gut instead (dearer), and that
    wall is covered. With all the water barred no wall is left at all.
    """
    from types import SimpleNamespace

    from geocage.cage.cut import UncoverableError, solve_cage
    from geocage.cover.wall import cover_wall
    from geocage.terrain import make_terrain

    n, cell_m, range_m = 64, 25.0, 30.0
    depth = np.full((n, n), -1.0)  # land
    depth[10:30, 10:50] = 30.0  # the basin
    depth[30:34, 30] = 3.0  # the channel south to the sea: a 3 m gut one cell wide, then a 1 m shoal
    depth[34:51, 28:33] = 1.0
    depth[41:43, 28:33] = -1.0
    depth[41:43, 30] = 1.0  # the shoal's neck
    depth[51:, :] = 30.0  # the sea, open to the map's edges
    terrain = make_terrain(depth, cell_size_m=cell_m)
    scn = SimpleNamespace(
        terrain=terrain,
        config=SimpleNamespace(
            sensor=SimpleNamespace(shape="sphere", range_m=range_m, cone_height_m=None),
            missions=SimpleNamespace(min_water_m=1.0),
        ),
    )
    barred = _Cache._unholdable(scn, ndimage_max3(terrain))
    assert barred is not None and barred[41, 30] and not barred[32, 30]  # the neck, not the gut
    sources = np.zeros((n, n), bool)
    sources[18:22, 28:32] = True

    free = solve_cage(terrain, sources)
    assert free.inside[40, 30] and not free.inside[44, 30]  # the least wall: across the neck
    with pytest.raises(InfeasibleError, match="no station fits"):
        cover_wall(terrain, free.lines, range_m=range_m, min_water_m=1.0)

    held = solve_cage(terrain, sources, barred=barred)
    assert not held.inside[34, 30] and held.cut_value_m2 > free.cut_value_m2
    cover = cover_wall(terrain, held.lines, range_m=range_m, min_water_m=1.0)
    assert cover.station_count >= 1

    with pytest.raises(UncoverableError):  # all water barred: every wall has a point in it
        solve_cage(terrain, sources, barred=terrain.water)


def ndimage_max3(terrain):
    """The 3 x 3 maximum of the wet depths (what ``_Cache`` keeps as ``depth_around_m``)."""
    from scipy import ndimage

    wet = np.where(terrain.water & np.isfinite(terrain.depth_m), terrain.depth_m, 0.0)
    return ndimage.maximum_filter(np.maximum(wet, 0.0), size=3, mode="nearest")


def _evaluated_in_full(scn, cache, times):
    """(t, cage, phase) of every design time with a cage the planner can cover, route and time."""
    from geocage.plan.evaluate import evaluate_containing

    for t in map(float, times):
        cage = cache.design_cut(t)
        if isinstance(cage, str):
            continue
        try:
            yield t, cage, evaluate_containing(scn, cache.arrival, t, cage)
        except InfeasibleError:
            continue


def test_walls_skipped_by_their_cells_never_close_in_time(tmp_path):
    """``could_close_by_cells`` rejects only walls whose full evaluation (cover, routes, timing) is late.

    Vehicles start 2.1 km north-west of the sighting on a flat seabed: the early walls wrap the
    entity-first region, near the sighting towards the fleet and far from it on the other side,
    and close too late; later ones close in time. Every design time the cell test rejects is
    evaluated in full anyway and must not be reachable.
    """

    size_m = 8000.0
    corner = (ORIGIN[0] + size_m / 2 - 1500.0, ORIGIN[1] - size_m / 2 + 1500.0)  # 2.1 km north-west
    cfg = load_config(_flat_config(tmp_path, size_m=size_m, vehicles=100, starts_xy=[corner] * 100))
    scn = prepare_scenario(cfg)
    cache = _Cache(scn)
    rejected = accepted = 0
    for t, _, phase in _evaluated_in_full(scn, cache, np.geomspace(1300.0, 4000.0, 9)):
        if not cache.could_close_by_cells(cache.design_untraced(t)):
            rejected += 1
            assert not phase.reachable, (t, phase.margin_s)
        elif phase.reachable:
            accepted += 1
    assert rejected >= 3 and accepted >= 1


def test_no_cover_has_fewer_stations_than_the_walls_packing(flat):
    """``packing_count``: wet wall points pairwise over twice the reach apart, a bound every cover meets.

    Circles around the sighting on the flat 40 m seabed (120 m spheres) at several design times: the
    cover's stations are never fewer than the packing, and the packing is close (on a circle a
    station covers about 2r of line, the packing spaces its points just over 2r apart); nor fewer
    than the packing of the cut's cells (``packing_by_cells``), which is close too.
    """
    from geocage.plan.evaluate import cover_cage

    cfg, _ = flat
    scn = prepare_scenario(cfg)
    cache = _Cache(scn)
    for t in (1800.0, 2400.0, 3000.0):
        cage = cache.design_cut(t)
        assert not isinstance(cage, str), cage
        packed = cache.packing_count(cage)
        stations = cover_cage(scn, cage, compute_bound=False).station_count
        assert packed <= stations, (t, packed, stations)
        assert packed >= 0.75 * stations, (t, packed, stations)
        assert cache.stations_lower_bound(cage) >= packed
        by_cells = cache.packing_by_cells(cache.design_untraced(t))  # before tracing: half a cell looser
        assert 0.6 * stations <= by_cells <= stations, (t, by_cells, stations)


@pytest.mark.parametrize("near", [12, 24])
def test_walls_with_too_few_vehicles_in_time_never_close_in_time(tmp_path, near):
    """``enough_vehicles_in_time`` rejects only walls whose full evaluation is late.

    ``near`` vehicles at the sighting and 30 in a far corner of the flat seabed. With 12 every
    wall needs more stations than the near vehicles, though each of its points alone is within
    their reach in time: only the matching (one vehicle per station) rejects it, and the full
    evaluation must find it late. With 24 some walls pass and close in time.
    """
    from geocage.plan.evaluate import station_reach_m, wall_arrival_s

    size_m = 5000.0
    centre = (ORIGIN[0] + size_m / 2 + CELL_M / 2, ORIGIN[1] - size_m / 2 - CELL_M / 2)
    corner = (ORIGIN[0] + 300.0, ORIGIN[1] - 300.0)
    starts = [centre] * near + [corner] * 30
    cfg = load_config(_flat_config(tmp_path, size_m=size_m, vehicles=near + 30, starts_xy=starts))
    scn = prepare_scenario(cfg)
    cache = _Cache(scn)
    by_count = accepted = 0
    for t, cage, phase in _evaluated_in_full(scn, cache, np.geomspace(1300.0, 3600.0, 10)):
        if not cache.enough_vehicles_in_time(cage):
            assert not phase.reachable, (t, phase.margin_s)
            points = cache.packed_points(cage)
            by_s = wall_arrival_s(scn.terrain, cache.arrival, cage.lines) - cfg.cage.margin_s - scn.deploy_s
            near_m = np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])
            near_s = (near_m - station_reach_m(scn)) / cfg.fleet.speed_m_s
            by_count += bool((near_s <= by_s).all()) and len(points) > near  # each point alone is in time
        elif phase.reachable:
            accepted += 1
    if near == 12:
        assert by_count >= 2
    else:
        assert accepted >= 1


@pytest.fixture(scope="module")
def sample_cfg(sample_survey, tmp_path_factory):
    """``pipelines/sample.toml`` on the written sample (32 vehicles, an orca at 0.6 m/s)."""
    raster, coast = sample_survey
    text = sample_config_text(raster, coast)
    path = tmp_path_factory.mktemp("sample-cfg") / "sample.toml"
    path.write_text(text)
    return load_config(path)


def _at_speed(cfg, speed_m_s: float):
    from dataclasses import replace

    return replace(cfg, fleet=replace(cfg.fleet, speed_m_s=speed_m_s))


def test_a_paced_design_is_the_design_of_the_slower_fleet(sample_cfg):
    """The cuts of ``_Cache.paced(k)`` are those of a fleet k times slower (sinks, first region)."""
    fast = prepare_scenario(_at_speed(sample_cfg, 1.0))
    slow = prepare_scenario(_at_speed(sample_cfg, 1.0 / 1.15))
    paced, own = _Cache(fast).paced(1.15), _Cache(slow)
    assert np.array_equal(paced.first, own.first)
    np.testing.assert_allclose(paced.design_fleet_s, own.fleet_s, rtol=1e-9)
    for t in (1500.0, 3000.0, 6000.0):
        a, b = paced.design_untraced(t), own.design_untraced(t)
        assert isinstance(a, Cut) and isinstance(b, Cut)
        assert np.array_equal(a.inside, b.inside), t
    # ... while every bound that skips a wall stays the real fleet's
    assert np.array_equal(paced.manned_s, _Cache(fast).manned_s)


def test_designs_that_run_ahead_of_the_fleet_still_find_its_cage_at_a_slower_pace(sample_cfg):
    """A design that takes the fleet for faster than it is walls where it cannot close in time.

    (At 0.8 m/s the sample's search did that to itself once: every design time walled where the
    faster fleet reached first, too far, while the 0.76 m/s cage would close; the advice asked
    for 0.84 m/s.) Here the first search designs as for a fleet 2.5 times as fast: no cage closes,
    a near miss. The retry designs as for the real fleet and slower ones, covers, routes and times
    with the real one: the cage the honest search finds.
    """
    from geocage.plan import search

    scn = prepare_scenario(_at_speed(sample_cfg, 1.0))
    honest = search.run_search(scn).best
    assert honest.reachable

    seen = []

    def run(paces):
        cache = _Cache(scn)
        cache.design_fleet_s = scn.deploy_s + (cache.fleet_s - scn.deploy_s) / 2.5
        old, search.DESIGN_PACES = search.DESIGN_PACES, paces
        seen.clear()
        try:
            return search.run_search(scn, cache=cache, on_evaluated=seen.append)
        finally:
            search.DESIGN_PACES = old

    ahead = run(())
    assert not ahead.best.reachable and search._near_miss(ahead, scn)
    found = run((0.4, *search.DESIGN_PACES))  # a first retry as ahead of the fleet as the first search
    assert found.best.reachable
    assert len(found.best.stations_xyz_m) == len(honest.stations_xyz_m)
    assert found.best.margin_s == pytest.approx(honest.margin_s, abs=1.0)
    assert any(entry.get("design_pace", 1.0) > 1.0 for entry in found.trace)
    assert found.trace == seen  # every design time of every search tried, in order
    assert {entry.get("design_pace") for entry in found.trace} >= {None, 0.4}
    assert found.max_flows > ahead.max_flows
