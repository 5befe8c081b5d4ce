"""Tests of geocage.cover.wall: stations that leave no hole in the cage wall."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.spatial import cKDTree
from shapely.geometry import LineString, MultiLineString, Point

from geocage.cover import WallCover, cover_wall, sample_wall
from geocage.cover import bound as cb
from geocage.cover import kernels as ck
from geocage.cover import loads as cl
from geocage.cover import milp as cm
from geocage.cover import problem as cp
from geocage.cover import solve as cs
from geocage.cover.cone import ConeSpec
from geocage.errors import InfeasibleError, InputError
from geocage.terrain import make_terrain

ORIGIN = (500_000.0, 6_001_000.0)
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
R = 25.0


def flat_terrain(depth_m: float, n: int = 120, cell: float = 5.0):
    return make_terrain(np.full((n, n), depth_m), cell_size_m=cell, origin_xy_m=ORIGIN)


def strip_terrain():
    """Seabed 60 + 40 sin(2 pi x / 1000) m along x, 5 m cells: the bench's strip."""
    x = -50.0 + (np.arange(220) + 0.5) * 5.0
    depth = np.tile(60 + 40 * np.sin(2 * np.pi * x / 1000.0), (21, 1))
    return make_terrain(depth, cell_size_m=5.0, origin_xy_m=(ORIGIN[0] - 50.0, ORIGIN[1]))


def bowl_terrain():
    """A bowl 80 m deep at the centre with an island north-east of it."""
    yy, xx = np.mgrid[0:200, 0:200]
    depth = 80.0 - 0.5 * np.hypot(xx - 100, yy - 100)
    depth[np.hypot(xx - 140, yy - 60) < 12] = 0.0
    return make_terrain(np.clip(depth, 0, None), cell_size_m=5.0, origin_xy_m=ORIGIN)


def wall_points(terrain, lines, count: int, seed: int = 0):
    """Random wall points, found without geocage.cover.wall: (part, s, x, y, z)."""
    rng = np.random.default_rng(seed)
    parts = list(lines.geoms) if isinstance(lines, MultiLineString) else [lines]
    lengths = np.array([p.length for p in parts])
    part = rng.choice(len(parts), size=count, p=lengths / lengths.sum())
    s = rng.uniform(0.0, lengths[part])
    xy = np.array([parts[p].interpolate(si).coords[0][:2] for p, si in zip(part, s, strict=True)])
    depth = terrain.depth_at(xy[:, 0], xy[:, 1])
    z = rng.uniform(0.0, 1.0, count) * depth
    wet = depth > 0  # no wall over land
    return part[wet], s[wet], xy[wet], z[wet]


def uncovered_distance(cover: WallCover, terrain, lines, count: int = 20_000) -> float:
    """How far a random wall point falls short of being covered whatever the drift (<= 0: covered).

    A sphere must hold the point within ``range - station_keeping``; a cone
    must hold the ball of radius ``station_keeping`` around it (apex at the
    vehicle, axis towards the station, height ``cone_height_m``).
    """
    _, _, xy, z = wall_points(terrain, lines, count)
    p = np.column_stack([xy, z])
    drift = cover.station_keeping_m
    if cover.shape == "sphere":
        dist, _ = cKDTree(cover.stations_xyz_m).query(p)
        return float(dist.max() - (cover.sensor_range_m - drift))
    h, slope = cover.cone_height_m, cover.sensor_range_m / cover.cone_height_m
    axis = cover.stations_xyz_m - cover.vehicle_xyz_m
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    worst = -math.inf
    for chunk in np.array_split(np.arange(len(p)), max(1, len(p) // 2000)):
        d = p[chunk, None, :] - cover.vehicle_xyz_m[None]
        t = np.einsum("pck,ck->pc", d, axis)
        q = np.sqrt(np.maximum(np.einsum("pck,pck->pc", d, d) - t * t, 0.0))
        inside = np.minimum(h - t, (slope * t - q) / math.hypot(1.0, slope))  # distance to the cone's sides
        worst = max(worst, float(np.max(drift - inside.max(axis=1))))
    return worst


def assert_in_water(terrain, xyz: np.ndarray) -> None:
    seabed = terrain.depth_at(xyz[:, 0], xyz[:, 1])
    assert np.all(xyz[:, 2] > 0)
    assert np.all(xyz[:, 2] < seabed)


# ---------------------------------------------------------------- the wall


def test_sample_wall_flat_profile():
    line = LineString([(500_100, 6_000_500), (500_400, 6_000_500), (500_400, 6_000_700)])
    (profile,) = sample_wall(flat_terrain(30.0), line, step_m=2.0)
    assert profile.s_m[0] == 0.0 and profile.length_m == pytest.approx(500.0)
    assert np.all(np.diff(profile.s_m) <= 2.0 + 1e-9)
    assert np.allclose(profile.depth_m, 30.0) and np.allclose(profile.depth_mid_m, 30.0)
    assert profile.area_m2 == pytest.approx(500.0 * 30.0)
    assert not profile.closed


def test_sample_wall_is_the_bilinear_seabed_between_nodes():
    terrain = bowl_terrain()
    ring = Point(500_500, 6_000_500).buffer(230, quad_segs=8).exterior
    (profile,) = sample_wall(terrain, ring, step_m=3.0)
    assert profile.closed
    rng = np.random.default_rng(3)
    s = rng.uniform(0, profile.length_m, 2000)
    k = np.searchsorted(profile.s_m, s, side="right") - 1
    t = (s - profile.s_m[k]) / np.diff(profile.s_m)[k]
    d = ck.parabola(profile.depth_m[k], profile.depth_mid_m[k], profile.depth_m[k + 1], t)
    xy = np.array([ring.interpolate(si).coords[0] for si in s])
    assert np.allclose(d, terrain.depth_at(xy[:, 0], xy[:, 1]), atol=1e-9)
    # monotone between nodes: nowhere deeper than the deeper node
    assert np.all(d <= np.maximum(profile.depth_m[k], profile.depth_m[k + 1]) + 1e-9)


# ---------------------------------------------------------------- known counts


@pytest.mark.parametrize("depth", [10.0, 25.0, 40.0])
def test_flat_bottom_single_row_count(depth):
    """D <= sqrt(3) r: one row at D/2, spacing 2 w, w = sqrt(r^2 - (D/2)^2), count ceil(L / 2w).

    Each station covers a full-height strip of width 2w; n stations centred at
    (i - 1/2) L / n tile [0, L] when L / n <= 2w, ends included. No cover is
    smaller: a station at depth z covers surface length 2 sqrt(r^2 - z^2) and
    seabed length 2 sqrt(r^2 - (D - z)^2), whose mean is at most 2w when
    2w >= r, i.e. D <= sqrt(3) r; both edges have length L.
    """
    length = 437.0
    line = LineString([(500_100, 6_000_500), (500_100 + length, 6_000_500)])
    cover = cover_wall(flat_terrain(depth), line, range_m=R, method="dp", time_limit_s=0.5)
    w = math.sqrt(R * R - (depth / 2) ** 2)
    expected = math.ceil(length / (2 * w))
    assert cover.station_count == expected
    assert np.allclose(cover.stations_xyz_m[:, 2], depth / 2)
    assert 0 < cover.lower_bound <= expected + 1e-9
    assert cover.gap == pytest.approx(expected / cover.lower_bound - 1)


def test_flat_bottom_just_deeper_than_2r_needs_two_rows():
    depth = 2 * R + 2.0
    length = 300.0
    line = LineString([(500_100, 6_000_500), (500_100 + length, 6_000_500)])
    cover = cover_wall(flat_terrain(depth), line, range_m=R, method="dp", time_limit_s=0.5)
    _, per_column = np.unique(np.round(cover.station_s_m, 6), return_counts=True)
    assert np.all(per_column >= 2)  # one chord is at most 2 r < D
    w2 = math.sqrt(R * R - (depth / 4) ** 2)  # two rows at D/4 and 3D/4
    assert cover.station_count <= 2 * math.ceil(length / (2 * w2))
    assert cover.station_count >= 2 * math.ceil(length / (2 * R)) - 1


@settings(max_examples=6, deadline=None)
@given(depth=st.floats(4.0, 40.0), length=st.floats(60.0, 300.0))
def test_flat_bottom_count_property(depth, length):
    line = LineString([(500_100, 6_000_500), (500_100 + length, 6_000_500)])
    cover = cover_wall(flat_terrain(depth), line, range_m=R, method="dp", time_limit_s=0.2)
    w = math.sqrt(R * R - (depth / 2) ** 2) * (1 - 1e-4)
    assert cover.station_count in (math.ceil(length / (2 * w)), math.ceil(length / (2 * w / (1 - 1e-4))))


def _problem(terrain, line, shape="sphere", height=None):
    wall = sample_wall(terrain, line, step_m=min(R / 16, terrain.cell_size_m / 2))
    cone = None if height is None else ConeSpec(height, R, 0.0)  # covers a disc of R on a flat wall
    return cp.build_problem(terrain, wall, shape, R, cone)


@pytest.mark.parametrize("depth", [10.0, 30.0, 43.0])
def test_lower_bound_never_exceeds_the_flat_one_row_optimum(depth):
    """Open straight wall of length 2 w k over a flat seabed D <= sqrt(3) r: the optimum is exactly k.

    k stations at D/2 spaced 2 w apart, w = sqrt(r^2 - (D/2)^2), cover it
    (each covers the full height over a width 2 w). No fewer do: a station
    covers at most 2 sqrt(r^2 - z^2) of the surface and 2 sqrt(r^2 - (D-z)^2)
    of the seabed, together at most 4 w by concavity of the square root
    (z^2 + (D-z)^2 >= D^2 / 2), or 2 r <= 4 w if it reaches one edge only
    (2 w >= r when D <= sqrt(3) r); both edges are 2 w k long. A bound above
    k would be wrong; one far below it would be useless.
    """
    k = 6
    w = math.sqrt(R * R - depth * depth / 4)
    line = LineString([(500_100, 6_000_500), (500_100 + 2 * w * k, 6_000_500)])
    prob = _problem(flat_terrain(depth), line)
    bound = cb.lower_bound(prob, cs.bound_candidates(prob), time.monotonic() + 2.0)
    assert 0.85 * k <= bound <= k + 1e-6


def test_lower_bound_on_the_strip_beats_the_old_one():
    """The bench's strip: the old bound was 39.7 given 3 s; this one beats it given none (one LP, caps)."""
    prob = _problem(strip_terrain(), WALLS["strip"][1]())
    assert cb.lower_bound(prob, cs.bound_candidates(prob), time.monotonic()) >= 39.7


@pytest.mark.parametrize("shape", ["sphere", "cone"])
def test_load_caps_bound_every_station_anywhere(shape):
    """Weights divided by their caps: no station at any of many random positions covers more than 1."""
    terrain = bowl_terrain()
    ring = Point(500_500, 6_000_500).buffer(200, quad_segs=16).exterior
    prob = _problem(terrain, ring, shape, 8.0 if shape == "cone" else None)
    pcs, _, _ = cb.pieces(prob, R / 3)
    rng = np.random.default_rng(1)
    w = rng.exponential(0.2, len(pcs)) * (rng.random(len(pcs)) < 0.03)  # spiky, as LP duals are
    cells = cl.coarse_cells(prob.cells, R / 4)
    cap = cb.load_caps(prob.geom, cells, pcs, w, R, prob.depth_at, band=R / 4, levels=5)
    assert np.all(cap[w > 0] > 0)
    scaled = np.where(w > 0, w / np.where(cap > 0, cap, 1.0), 0.0)
    (line,) = prob.lines
    s = rng.uniform(0.0, line.length, 20_000)
    _, d, _ = line.at(s)
    st = line.pts(s, rng.uniform(0.0, 1.0, s.size) * d)
    load = cl.piece_matrix(prob.geom, pcs, st, R).T @ scaled
    assert load.max() <= 1.0 + 1e-9
    assert load.max() >= 0.9  # the caps are not loose: some station comes close to 1
    raw = cl.piece_matrix(prob.geom, pcs, st, R).T @ w
    assert raw.max() > 1.0  # the weights were not feasible to begin with


# ---------------------------------------------------------------- no hole anywhere

WALLS = {
    "strip": (strip_terrain, lambda: LineString([(500_000, 6_000_947.5), (501_000, 6_000_947.5)])),
    "ring": (bowl_terrain, lambda: Point(500_500, 6_000_500).buffer(240, quad_segs=16).exterior),
    "staircase": (
        lambda: flat_terrain(30.0),
        lambda: LineString([(500_150 + 10 * ((i + 1) // 2), 6_000_600 + 10 * (i // 2)) for i in range(30)]),
    ),
    "two parts and an island": (
        bowl_terrain,
        lambda: MultiLineString(
            [[(500_600, 6_000_700), (500_760, 6_000_700)], [(500_300, 6_000_300), (500_300, 6_000_420)]]
        ),
    ),
}


@pytest.mark.parametrize("name", list(WALLS))
@pytest.mark.parametrize("shape", ["sphere", "cone"])
def test_every_wall_point_is_covered(name, shape):
    make, lines = WALLS[name]
    terrain, line = make(), lines()
    cover = cover_wall(
        terrain,
        line,
        shape=shape,
        range_m=R,
        cone_height_m=8.0 if shape == "cone" else None,
        time_limit_s=0.5,
    )
    assert cover.station_count > 0
    assert uncovered_distance(cover, terrain, line) <= 1e-6
    assert_in_water(terrain, cover.stations_xyz_m)
    assert cover.lower_bound <= cover.station_count
    if shape == "cone":
        assert_in_water(terrain, cover.vehicle_xyz_m)
    else:
        assert np.array_equal(cover.vehicle_xyz_m, cover.stations_xyz_m)


@pytest.mark.parametrize("shape", ["sphere", "cone"])
def test_a_missing_station_leaves_a_hole(shape):
    """The coverage test above can fail: drop a station and a point goes uncovered."""
    terrain, line = strip_terrain(), WALLS["strip"][1]()
    height = 20.0 if shape == "cone" else None
    cover = cover_wall(
        terrain, line, shape=shape, range_m=R, cone_height_m=height, station_keeping_m=1.0, time_limit_s=0.2
    )
    assert uncovered_distance(cover, terrain, line) <= 1e-6
    keep = np.arange(cover.station_count) != cover.station_count // 2
    holed = WallCover(
        **{
            **{f: getattr(cover, f) for f in WallCover.__slots__},
            "stations_xyz_m": cover.stations_xyz_m[keep],
            "vehicle_xyz_m": cover.vehicle_xyz_m[keep],
            "station_count": int(keep.sum()),
        }
    )
    assert uncovered_distance(holed, terrain, line) > 0.5


def test_cone_vehicles_stand_off_the_wall_in_water():
    terrain = bowl_terrain()
    ring = Point(500_500, 6_000_500).buffer(200, quad_segs=16).exterior
    height, drift = 12.0, 0.6
    cover = cover_wall(
        terrain,
        ring,
        shape="cone",
        range_m=R,
        cone_height_m=height,
        station_keeping_m=drift,
        time_limit_s=0.5,
    )
    assert uncovered_distance(cover, terrain, ring) <= 1e-6  # whatever the drift, on a bent wall
    off = cover.vehicle_xyz_m - cover.stations_xyz_m
    standoff = np.hypot(off[:, 0], off[:, 1])
    assert np.all(standoff <= height - drift) and np.all(standoff > 0.8 * height)  # less the wall's bend
    disc = cover.disc_centres_xyz_m  # the cone's base, just behind the wall
    assert np.allclose(np.linalg.norm(disc - cover.vehicle_xyz_m, axis=1), height)
    assert np.allclose(np.cross(disc - cover.vehicle_xyz_m, off), 0.0)
    assert np.allclose(off[:, 2], 0.0)
    ahead = np.array([ring.interpolate(s + 0.01).coords[0] for s in cover.station_s_m])
    behind = np.array([ring.interpolate(max(s - 0.01, 0.0)).coords[0] for s in cover.station_s_m])
    tangent = ahead - behind
    cos = np.abs(np.sum(tangent * off[:, :2], axis=1)) / np.hypot(*tangent.T) / standoff
    assert np.all(cos < 0.06)  # along the chord normal over the disc: half a 5.6 degree kink at most
    assert_in_water(terrain, cover.vehicle_xyz_m)


def test_no_station_over_land():
    terrain = bowl_terrain()
    across_island = LineString([(500_640, 6_000_700), (500_760, 6_000_700)])
    cover = cover_wall(terrain, across_island, range_m=R, time_limit_s=0.3)
    assert_in_water(terrain, cover.stations_xyz_m)
    on_land = LineString([(500_690, 6_000_698), (500_710, 6_000_698)])
    empty = cover_wall(terrain, on_land, range_m=R, time_limit_s=0.3)
    assert empty.station_count == 0 and empty.stations_xyz_m.shape == (0, 3) and empty.gap == 0.0


# ---------------------------------------------------------------- solvers


@pytest.mark.parametrize("seed", range(8))
def test_milp_is_optimal_on_small_instances(seed):
    rng = np.random.default_rng(seed)
    rows, cols = 14, 11
    a = rng.random((rows, cols)) < 0.25
    a[np.arange(rows), rng.integers(0, cols, rows)] = True
    best = next(
        k
        for k in range(1, cols + 1)
        for c in itertools.combinations(range(cols), k)
        if a[:, list(c)].any(axis=1).all()
    )
    chosen, optimal = cm.solve_milp(sparse.csr_matrix(a), time_limit_s=5.0)
    assert optimal and chosen.size == best
    assert a[:, chosen].any(axis=1).all()
    greedy = cm.solve_greedy(sparse.csr_matrix(a))
    assert a[:, greedy].any(axis=1).all() and greedy.size >= best
    value, _ = cm.lp_cover(sparse.csr_matrix(a))
    assert value <= best + 1e-9


def test_milp_method_on_a_tiny_wall_is_optimal():
    length, depth = 150.0, 20.0
    line = LineString([(500_100, 6_000_500), (500_100 + length, 6_000_500)])
    cover = cover_wall(flat_terrain(depth), line, range_m=R, method="milp", time_limit_s=5.0)
    assert cover.method in ("milp", "dp", "stagger")
    assert cover.station_count == math.ceil(length / (2 * math.sqrt(R * R - (depth / 2) ** 2)))


def test_greedy_baseline_covers_and_is_no_better_than_the_bound():
    terrain, line = strip_terrain(), LineString([(500_000, 6_000_947.5), (500_300, 6_000_947.5)])
    greedy = cover_wall(terrain, line, range_m=R, method="greedy", time_limit_s=0.3)
    dp = cover_wall(terrain, line, range_m=R, method="dp", time_limit_s=0.3)
    assert greedy.method == "greedy"
    assert uncovered_distance(greedy, terrain, line, 5000) <= 1e-6
    assert greedy.station_count >= dp.lower_bound


def test_certificate_finds_a_real_hole():
    terrain = flat_terrain(30.0)
    (profile,) = sample_wall(terrain, LineString([(500_100, 6_000_500), (500_200, 6_000_500)]), step_m=1.0)
    inf = np.full(profile.s_m.size, np.inf)
    line = ck.PartLine(0, profile.s_m, profile.xy_m, profile.depth_m, profile.depth_mid_m, inf, False)
    geom = ck.Geom("3d", np.array([line.length]), np.array([False]))
    one = line.pts(np.array([50.0]), np.array([15.0]))
    holes = ck.certify(geom, line.cells(), one, R, terrain.depth_at)
    assert len(holes) > 0
    d = np.hypot(np.hypot(*(holes.xy - one.xy).T), holes.z - 15.0)
    assert np.all(d > R)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_range_is_an_input_error(bad):
    with pytest.raises(InputError, match="range_m"):
        cover_wall(flat_terrain(20.0), LineString([(500_100, 6_000_500), (500_200, 6_000_500)]), range_m=bad)


def test_bad_options_are_input_errors():
    terrain, line = flat_terrain(20.0), LineString([(500_100, 6_000_500), (500_200, 6_000_500)])
    with pytest.raises(InputError, match="shape"):
        cover_wall(terrain, line, shape="cube", range_m=R)
    with pytest.raises(InputError, match="cone_height_m"):
        cover_wall(terrain, line, shape="cone", range_m=R)
    with pytest.raises(InputError, match="method"):
        cover_wall(terrain, line, range_m=R, method="magic")
    with pytest.raises(InputError, match=r"\(Multi\)LineString, got Point"):
        cover_wall(terrain, Point(500_100, 6_000_500), range_m=R)
    with pytest.raises(InputError, match="outside"):
        cover_wall(terrain, LineString([(500_100, 6_000_500), (509_000, 6_000_500)]), range_m=R)


def test_unknown_water_under_the_line_is_an_input_error():
    depth = np.full((60, 60), 20.0)
    depth[:, 30:] = np.nan
    terrain = make_terrain(depth, cell_size_m=5.0, origin_xy_m=ORIGIN)
    with pytest.raises(InputError, match="unknown depth"):
        cover_wall(terrain, LineString([(500_050, 6_000_850), (500_250, 6_000_850)]), range_m=R)


def test_cone_height_into_land_is_infeasible_for_that_wall():
    """No station of these cones fits this wall: the search tries another design time (exit 1 at the end)."""
    depth = np.zeros((60, 60))
    depth[:, 28:32] = 15.0  # a 20 m wide channel between two shores
    terrain = make_terrain(depth, cell_size_m=5.0, origin_xy_m=ORIGIN)
    across = LineString([(500_150, 6_000_850), (500_150, 6_000_750)])
    with pytest.raises(
        InfeasibleError, match=r"cone_height_m = 40.0 puts the vehicle .* on land or into the seabed"
    ):
        cover_wall(terrain, across, shape="cone", range_m=10.0, cone_height_m=40.0)


def test_too_few_vehicles_is_infeasible():
    line = LineString([(500_100, 6_000_500), (500_500, 6_000_500)])
    with pytest.raises(InfeasibleError, match=r"needs \d+ stations .*lower bound .*the fleet has 2"):
        cover_wall(flat_terrain(20.0), line, range_m=R, max_stations=2, time_limit_s=0.3)


# ---------------------------------------------------------------- real regions


def _region(name: str, coastline: str = "land.shp"):
    from geocage.terrain import read_terrain

    folder = DATA / name
    if not (folder / "bathymetry.tif").exists():
        pytest.skip(f"{folder} is missing")
    return read_terrain(folder / "bathymetry.tif", folder / coastline)


def test_medes_islands_ring_is_covered():
    terrain = _region("medes_islands_catalonia", "land_from_raster_mask.shp")
    ring = Point(518_800, 4_654_500).buffer(300, quad_segs=32).exterior
    cover = cover_wall(terrain, ring, range_m=30.0, time_limit_s=1.0)
    assert uncovered_distance(cover, terrain, ring) <= 1e-6
    assert_in_water(terrain, cover.stations_xyz_m)
    assert 0 < cover.lower_bound <= cover.station_count


def test_kattegat_ring_near_samso_with_cones():
    from pyproj import Transformer

    terrain = _region("kattegat_danish_straits")
    x, y = Transformer.from_crs(4326, terrain.crs, always_xy=True).transform(10.75, 55.85)
    ring = Point(x, y).buffer(3000, quad_segs=32).exterior
    cover = cover_wall(terrain, ring, shape="cone", range_m=150.0, cone_height_m=50.0, time_limit_s=1.0)
    assert uncovered_distance(cover, terrain, ring) <= 1e-6
    assert_in_water(terrain, cover.vehicle_xyz_m)
    # a single row suffices (depth < sqrt(3) r): about one station per 2 r of ring, where r is
    # what a cone (slope 3) covers once the ring bends off its disc's plane by r**2 / (2 * 3000)
    r_bent = 150.0 - 3.0 * 150.0**2 / (2 * 3000.0)
    assert cover.station_count <= math.ceil(ring.length / (2 * math.sqrt(r_bent**2 - 14**2))) + 1
    assert cover.lower_bound <= cover.station_count


def test_stations_do_not_depend_on_the_time_budget():
    """The local search stops by work, not by the clock: a busy machine gets the same plan."""
    terrain = bowl_terrain()
    ring = (
        Point(500_500, 6_000_500).buffer(60, quad_segs=16).exterior
    )  # small: whole-wall MILPs, then windows
    a = cover_wall(terrain, ring, range_m=R, time_limit_s=1.0, compute_bound=False)
    b = cover_wall(terrain, ring, range_m=R, time_limit_s=5.0, compute_bound=False)
    assert a.station_count == b.station_count
    assert np.array_equal(a.stations_xyz_m, b.stations_xyz_m)


def test_a_flat_cone_on_a_tight_ring_is_repaired_where_the_wall_bends_off_it():
    """Slope 3 on a 30 m ring: the wall leaves a disc's plane by ~r^2 / 2 rho, more than the cone's
    height; stations placed for the flat disc leave holes the exact proof finds and repairs."""
    terrain = bowl_terrain()
    ring = Point(500_500, 6_000_500).buffer(30, quad_segs=16).exterior
    cover = cover_wall(terrain, ring, shape="cone", range_m=R, cone_height_m=8.0, time_limit_s=0.5)
    assert uncovered_distance(cover, terrain, ring) <= 1e-6
    assert_in_water(terrain, cover.vehicle_xyz_m)


def test_wide_cones_on_a_tight_ring_are_also_placed_for_a_narrower_band(monkeypatch):
    """A 45-degree cone 40 m high on a 55 m ring in 10 m of water: the wall leaves a disc's plane
    by about a third of the cone's reach. Bending away from the vehicle, it bends to where the cone
    is wider, so stations placed for 3/4 of that band need one fewer (7, not 8), still proven."""
    terrain = flat_terrain(10.0)
    ring = Point(ORIGIN[0] + 300, ORIGIN[1] - 300).buffer(55, quad_segs=32).exterior

    def cover():
        return cover_wall(
            terrain,
            ring,
            shape="cone",
            range_m=40.0,
            cone_height_m=40.0,
            station_keeping_m=2.0,
            time_limit_s=0.5,
        )

    swept = cover()
    monkeypatch.setattr(cs, "_SWEEP_FACTORS", ())
    whole_band = cover()
    assert swept.station_count < whole_band.station_count
    for c in (swept, whole_band):
        assert uncovered_distance(c, terrain, ring) <= 1e-6
        assert_in_water(terrain, c.vehicle_xyz_m)
    assert swept.station_count >= swept.lower_bound


def test_tiny_sensor_discs_fail_fast_against_the_fleet():
    """A 2 m cone with a 0.9 m drift covers a disc of about 2.4 m: the fleet check comes before placement."""
    terrain = bowl_terrain()
    ring = Point(500_500, 6_000_500).buffer(240, quad_segs=16).exterior
    with pytest.raises(InfeasibleError, match=r"needs at least about \d+ stations .* the fleet has 20"):
        cover_wall(
            terrain, ring, shape="cone", range_m=R, cone_height_m=2.0, station_keeping_m=0.9, max_stations=20
        )
