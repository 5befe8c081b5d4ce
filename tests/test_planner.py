"""The planner on real terrain: the smallest reachable cage, its timing, and a too-slow fleet."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from geocage.config import load_config
from geocage.errors import InfeasibleError, InputError
from geocage.plan import plan_scenario, prepare_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def firth():
    from tests.conftest import region_paths

    region_paths("firth_of_lorn")
    return plan_scenario(load_config(ROOT / "pipelines" / "firth_of_lorn.toml"))


def test_reachable_cage_closes_before_the_entity_reaches_its_wall(firth):
    plan, summary = firth.plan, firth.plan.summary
    containing = plan.phases[0]
    assert summary["reachable"] is True
    assert summary["containment_margin_s"] >= 0
    etas = [s.eta_s for s in containing.stations]
    # the bottleneck is the latest arrival, and the cage closes at deployment + bottleneck
    cfg = load_config(ROOT / "pipelines" / "firth_of_lorn.toml")
    deploy_s = (cfg.fleet.deploy_time - cfg.entity.sightings[0].time).total_seconds()
    assert max(etas) == pytest.approx(firth.phases[0].close_s - deploy_s)
    # the summary counts the vehicles of the cage it decided for (a later capture, if reachable)
    decided = plan.phases[-1] if summary["cage_type"] == "capturing" else containing
    assert summary["auv_count"] == len(decided.stations) <= summary["auvs_available"]
    assert len({s.auv_id for s in containing.stations}) == len(containing.stations)
    # every evaluated design time is in the summary, and the chosen one is reachable
    chosen = [t for t in summary["search"] if t["design_s"] == summary["design_time_s"]]
    assert chosen and chosen[0]["feasible"] is True


def test_summary_figures_describe_the_cage_decided_on(firth):
    """A capturing plan's top-level figures are the capture's (its wall, no set-cover bound); the
    containing cage's, bound and gap included, are under "containing". Mixing them said 4 AUVs
    with a lower bound of 5 on the Kattegat plan."""
    plan, summary = firth.plan, firth.plan.summary
    assert summary["cage_type"] == "capturing"  # the Firth of Lorn plan captures with a cylinder
    decided, containing = plan.phases[-1], plan.phases[0]
    assert summary["wall_area_m2"] == decided.wall_area_m2 != containing.wall_area_m2
    assert summary["cage_length_m"] == decided.cage_length_m
    assert summary["auv_lower_bound"] is None and summary["cover_gap"] is None
    held = summary["containing"]
    assert held["auv_count"] == len(containing.stations)
    assert held["wall_area_m2"] == containing.wall_area_m2
    assert 0 < held["auv_lower_bound"] <= held["auv_count"]
    assert held["cover_gap"] == pytest.approx(held["auv_count"] / held["auv_lower_bound"] - 1)
    assert held["reachable"] is True and held["containment_margin_s"] >= 0


def test_contaminated_area_lies_inside_the_holding_cage(firth):
    containing = firth.phases[0]
    region = containing.extra["cage"].region
    area = firth.plan.phases[0].contaminated_area
    assert area.area > 0
    assert area.difference(region.buffer(1e-6)).area == pytest.approx(0.0, abs=1e-3)


def test_too_slow_fleet_is_unreachable_with_advice():
    from tests.conftest import region_paths

    region_paths("firth_of_lorn")
    cfg = load_config(ROOT / "pipelines" / "firth_of_lorn.toml", overrides=["fleet.speed_m_s=0.2"])
    try:
        result = plan_scenario(cfg)
    except InfeasibleError as exc:  # no design at all is an acceptable, clear answer
        assert "contaminated set" in str(exc) or "fleet" in str(exc)
        return
    summary = result.plan.summary
    assert summary["reachable"] is False
    assert summary["containment_margin_s"] < 0
    assert "fleet speed of at least" in summary["advice"] or "deploy earlier" in summary["advice"]


def test_sighting_below_the_seabed_is_rejected():
    from tests.conftest import region_paths

    region_paths("firth_of_lorn")
    cfg = load_config(
        ROOT / "pipelines" / "firth_of_lorn.toml",
        overrides=["entity.sightings=[{lon=-5.635, lat=56.418, depth_m=500.0, time=2026-07-10T06:00:00Z}]"],
    )
    with pytest.raises(InputError, match=r"sighting 0 .* below the seabed"):
        prepare_scenario(cfg)


def test_capture_is_attempted_at_the_later_sighting(firth):
    capture = firth.plan.summary.get("capture")
    assert capture is not None
    assert np.isfinite(capture["radius_m"]) and capture["radius_m"] > 0
    if not capture["reachable"]:
        assert capture.get("reason") or capture.get("margin_m") is not None


def test_empty_phase_has_no_stations_and_its_own_extra():
    from shapely.geometry import MultiLineString

    from geocage.plan import CagePhase

    a = CagePhase.empty("containing", 120.0, MultiLineString(), reachable=True, close_s=30.0)
    b = CagePhase.empty("capturing", 60.0, None, reachable=False, margin_s=-math.inf, extra={"reason": "x"})
    for phase in (a, b):
        assert phase.stations_xyz_m.shape == phase.vehicle_xyz_m.shape == (0, 3)
        assert phase.station_vehicle.shape == phase.etas_s.shape == (0,) and phase.transits == ()
        assert phase.wall_area_m2 == 0.0 and phase.wall_arrival_s == math.inf
    assert (a.close_s, a.margin_s, a.reachable, b.close_s, b.reachable) == (
        30.0,
        math.inf,
        True,
        math.inf,
        False,
    )
    a.extra["note"] = 1  # each phase gets its own dict
    assert "note" not in CagePhase.empty("containing", 0.0, None, reachable=True).extra
    assert b.extra == {"reason": "x"}


# One scenario per real region whose cage needs 10-60 AUVs (a shorter sensor range than the
# pipeline's): the search's cage has the fewest AUVs that any design time 1 % apart finds.
REGION_SCENARIOS = [
    pytest.param("firth_of_lorn", 100.0, id="firth_of_lorn"),
    pytest.param("kattegat", 400.0, id="kattegat", marks=pytest.mark.slow),
    # the pipeline's 40 m cones need 6 since the dense pass (15 before it): a shorter range here
    pytest.param("medes", 25.0, id="medes", marks=pytest.mark.slow),
    pytest.param("sandy_strait", 150.0, id="sandy_strait", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("region", "range_m"), REGION_SCENARIOS)
def test_no_finer_scan_finds_fewer_auvs_on_real_regions(region, range_m):
    from geocage.plan.search import SearchCache, run_search
    from tests.conftest import region_paths
    from tests.test_search import _no_finer_scan_does_better

    region_paths(region)
    cfg = load_config(ROOT / "pipelines" / f"{region}.toml", overrides=[f"sensor.range_m={range_m}"])
    scn = prepare_scenario(cfg)
    cache = SearchCache(scn)
    found = run_search(scn, cache=cache)
    assert found.best is not None and found.best.reachable
    best = len(found.best.stations_xyz_m)
    assert 10 <= best <= 60
    lo, hi = found.bracket_s
    assert hi - lo <= found.resolution_s
    # half a step off the search's own grid: design times it never evaluated (identical masks reused)
    assert _no_finer_scan_does_better(scn, best, found.best.design_s, cache=cache, offset=1.005)


def test_summary_states_the_search_and_warns_of_a_thin_margin(firth):
    summary = firth.plan.summary
    lo, hi = summary["search_bracket"]
    assert lo < hi and hi - lo <= summary["search_resolution_s"]
    assert summary["search_stop"] and summary["search_work"]["design_times"] == len(summary["search"])
    margin = summary["containing"]["containment_margin_s"]
    close_s = firth.phases[0].close_s
    assert ("margin_warning" in summary) == (margin < max(60.0, 0.05 * close_s))


@pytest.mark.parametrize(
    ("close_s", "margin_s", "warned"),
    [(1000.0, 30.0, True), (1000.0, 70.0, False), (2000.0, 70.0, True), (2000.0, 120.0, False)],
)
def test_margin_warning_under_60_s_or_5_percent_of_the_close_time(close_s, margin_s, warned):
    from geocage.plan import CagePhase
    from geocage.plan.summary import margin_warning

    phase = CagePhase.empty("containing", 0.0, None, reachable=True, close_s=close_s, margin_s=margin_s)
    assert (margin_warning(phase) is not None) == warned
    late = CagePhase.empty("containing", 0.0, None, reachable=False, close_s=close_s, margin_s=-5.0)
    assert margin_warning(late) is None  # an unreachable cage gets advice instead


@pytest.mark.parametrize("seed", range(6))
def test_the_entity_first_region_holds_only_cells_no_station_within_reach_could_hold_in_time(seed):
    """A cell is in the region only if the entity reaches it before the fleet reaches any cell within reach.

    A wall point is held by a station up to the sensor's reach away: a wall may cross a cell the
    fleet itself reaches late if a station beside it is manned before the entity comes. The region
    used to test the fleet's arrival at the cell alone and so barred such walls (this fails there).
    """
    from types import SimpleNamespace

    from geocage.plan.evaluate import entity_first_region
    from geocage.terrain import make_terrain

    rng = np.random.default_rng(seed)
    n, cell_m, range_m = 40, 25.0, 60.0
    terrain = make_terrain(np.full((n, n), 20.0), cell_size_m=cell_m)
    rows, cols = np.mgrid[0:n, 0:n]
    centre = n // 2
    arrival_s = np.hypot(rows - centre, cols - centre) * cell_m / 0.5  # the entity at 0.5 m/s
    fleet_s = 300.0 + rng.uniform(0.0, 900.0, (n, n))  # late, and patchy
    x_m, y_m = terrain.transform @ (centre + 0.5, centre + 0.5)
    scn = SimpleNamespace(  # a start at the sighting and a fast fleet: the straight-line bound is no help
        terrain=terrain,
        sightings=(SimpleNamespace(x_m=x_m, y_m=y_m),),
        starts_xyz_m=np.array([[x_m, y_m, 0.0]]),
        deploy_s=0.0,
        config=SimpleNamespace(
            sensor=SimpleNamespace(shape="sphere", range_m=range_m, cone_height_m=None),
            fleet=SimpleNamespace(speed_m_s=1e6),
        ),
    )
    region = entity_first_region(scn, arrival_s, fleet_s)
    assert region[centre, centre]
    reach_cells = range_m / cell_m
    near = np.hypot(*np.mgrid[-3:4, -3:4]) <= reach_cells  # cell centres within reach
    for r, c in zip(*np.nonzero(region), strict=True):
        window = fleet_s[max(r - 3, 0) : r + 4, max(c - 3, 0) : c + 4]
        mask = near[max(3 - r, 0) : 7 - max(r + 4 - n, 0), max(3 - c, 0) : 7 - max(c + 4 - n, 0)]
        assert arrival_s[r, c] < window[mask].min(), (r, c)  # no station within reach is manned first
    # and the region is not empty of what the old test barred for nothing: it is smaller than that
    old = np.isfinite(arrival_s) & (arrival_s < fleet_s)
    assert region.sum() < old.sum()


@pytest.mark.parametrize("seed", range(4))
def test_no_vehicle_mans_a_station_before_the_earliest_manned_bound(seed):
    """``earliest_manned_s`` at p is below every real transit to a station within reach of p.

    The planner's own routes (string-pulled, so shorter than the 16-neighbour field they bound)
    on seabeds with islands and a long breakwater the fleet must go round; stations anywhere.
    The bare field is too late far out in open water, 13 degrees off the rows, where its steps are
    longest (this fails with it); so is the straight line less the reach alone (the cell's extent).
    """
    from types import SimpleNamespace

    from geocage.plan.evaluate import earliest_manned_s
    from geocage.reach.fields import fleet_arrival_s, transit_routes
    from geocage.terrain import make_terrain

    rng = np.random.default_rng(seed)
    n, cell_m, range_m, speed = 200, 25.0, 30.0, 2.0
    depth = np.full((n, n), 30.0)
    depth[140, 20:] = -1.0  # the breakwater: the far south is reached round its west end
    for _ in range(12):
        r, c = rng.integers(60, n, 2)
        depth[r : r + rng.integers(1, 6), c : c + rng.integers(1, 6)] = -1.0
    terrain = make_terrain(depth, cell_size_m=cell_m)
    water_rc = np.argwhere(terrain.water)
    x0, y0 = terrain.transform @ (0, 0)

    def xyz(rc):
        return np.column_stack([x0 + rc[:, 1] * cell_m, y0 - rc[:, 0] * cell_m, np.full(len(rc), 2.0)])

    starts = xyz(np.array([[3.5, 3.5], [5.2, 150.7]]))
    # open water 13.3 degrees off the rows, where 16-neighbour steps are longest (2.75 %), far out
    ray = np.linspace(120.0, 190.0, 20)
    along = np.column_stack(
        [3.5 + ray * math.sin(math.radians(13.28)), 3.5 + ray * math.cos(math.radians(13.28))]
    )
    anywhere = water_rc[rng.choice(len(water_rc), 40, replace=False)] + rng.uniform(0.05, 0.95, (40, 2))
    stations = xyz(np.vstack([along, anywhere]))
    deploy_s = 120.0
    fleet_s = deploy_s + fleet_arrival_s(terrain, starts, speed_m_s=speed)
    scn = SimpleNamespace(
        terrain=terrain, deploy_s=deploy_s, starts_xyz_m=starts,
        config=SimpleNamespace(
            sensor=SimpleNamespace(shape="sphere", range_m=range_m, cone_height_m=None),
            fleet=SimpleNamespace(speed_m_s=speed),
        ),
    )  # fmt: skip
    bound_s = earliest_manned_s(scn, fleet_s)
    routes = transit_routes(terrain, starts, stations, speed_m_s=speed, allow_unreachable=True)
    manned_s = deploy_s + routes.eta_s.min(axis=0)
    rows, cols = np.mgrid[0:n, 0:n]
    cx, cy = x0 + (cols + 0.5) * cell_m, y0 - (rows + 0.5) * cell_m
    checked = 0
    for (x, y, _), t in zip(stations, manned_s, strict=True):
        if not np.isfinite(t):
            continue
        # every cell with a point within reach of the station (its centre within reach + half a diagonal)
        near = np.hypot(cx - x, cy - y) <= range_m + cell_m / math.sqrt(2.0)
        assert bound_s[near].max() <= t + 1e-9, (x, y, t, bound_s[near].max())
        checked += 1
    assert checked >= 40
