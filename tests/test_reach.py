"""Tests for geocage.reach.fields: the entity's arrival field and vehicle transit routes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import rasterio.features
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Transformer
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, shape
from shapely.ops import unary_union

from geocage.errors import InfeasibleError, InputError
from geocage.reach import fields as reach
from geocage.reach.kernels import _GRAPHS, GRID_FACTOR_16, segment_clear, water_graph
from geocage.terrain import make_terrain
from tests.conftest import region_terrain

CELL = 100.0
X0, Y0 = 500_000.0, 6_000_000.0  # north-west corner of synthetic grids


def xy(row: float, col: float) -> tuple[float, float]:
    """Work-CRS point at fractional (row, col) of a synthetic grid."""
    return X0 + col * CELL, Y0 - row * CELL


def open_water(rows: int = 60, cols: int = 80, depth: float = 30.0):
    return make_terrain(np.full((rows, cols), depth), cell_size_m=CELL)


def wall_with_gap():
    """60 x 60 water, a land wall in column 30 from row 0 to row 44 (gap below)."""
    depth = np.full((60, 60), 40.0)
    depth[0:45, 30] = 0.0
    return make_terrain(depth, cell_size_m=CELL)


# --- exact reference: shortest paths in the union of closed passable cells ---


def _in_closed_union(passable: np.ndarray, a, b, eps: float = 1e-9) -> bool:
    """True if every point of segment a-b (row, col) lies in a closed passable cell."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    ts = {0.0, 1.0}
    for k in range(2):
        if d[k] != 0:
            for line in range(math.ceil(min(a[k], b[k])), math.floor(max(a[k], b[k])) + 1):
                t = (line - a[k]) / d[k]
                if 0 <= t <= 1:
                    ts.add(t)
    ts = sorted(ts)
    probes = ts + [(s + t) / 2 for s, t in itertools.pairwise(ts)]
    rows, cols = passable.shape
    for t in probes:
        p = a + t * d
        ok = False
        for dr, dc in itertools.product((-eps, eps), repeat=2):
            r, c = math.floor(p[0] + dr), math.floor(p[1] + dc)
            ok |= 0 <= r < rows and 0 <= c < cols and bool(passable[r, c])
        if not ok:
            return False
    return True


def exact_distances(passable: np.ndarray, p, targets) -> np.ndarray:
    """Euclidean shortest-path length (cells) from p to each target inside the
    closed passable cells plus a one-cell ring of sea around the grid (the
    shortest path bends only at cell corners: a visibility graph is exact)."""
    ringed = np.pad(passable, 1, constant_values=True)
    corners = [(float(r), float(c)) for r in range(ringed.shape[0] + 1) for c in range(ringed.shape[1] + 1)]
    shift = np.array([1.0, 1.0])
    nodes = [tuple(np.asarray(p) + shift), *corners, *[tuple(np.asarray(q) + shift) for q in targets]]
    n, n_corner = len(nodes), len(corners)
    w = np.zeros((n, n))
    for i in range(n_corner + 1):
        for j in range(i + 1, n):
            if _in_closed_union(ringed, nodes[i], nodes[j]):
                w[i, j] = w[j, i] = max(math.dist(nodes[i], nodes[j]), 1e-12)
    dist = dijkstra(csr_array(w), indices=0)
    return dist[n_corner + 1 :]


# --- entity arrival ---


def test_open_water_never_later_than_straight_line_and_close_to_it():
    t = open_water()
    p = xy(23.3, 31.7)
    a = reach.entity_arrival_s(t, p, speed_m_s=1.5)
    x, y = t.cell_centres()
    centre_s = np.hypot(x - p[0], y - p[1]) / 1.5
    assert np.all(a <= centre_s + 1e-9)
    # never earlier than the straight line to the nearest point of the cell
    # (half a cell diagonal short of the centre), so within 5 % 20 cells away
    assert np.all(a >= centre_s - CELL * math.sqrt(0.5) / 1.5 - 1e-9)
    far = centre_s > 20 * CELL / 1.5
    assert np.all(a[far] >= 0.95 * centre_s[far])
    assert a[t.rowcol(*p)] == 0.0


def test_lattice_bound_alone_is_within_grid_factor_in_open_water():
    # the path part of the field, without the straight-line floor: never above
    # the distance between the two cells, and within 2.75 % plus a cell
    # diagonal of it. 120 cells is far enough that dropping the division by
    # the grid factor would break the first property.
    n = 130
    passable = np.ones((n, n), dtype=bool)
    lattice = reach._water_lower_bound_cells(passable, 3, 4)
    r, c = np.mgrid[0:n, 0:n]
    gap = np.hypot(np.maximum(np.abs(r - 3) - 1, 0), np.maximum(np.abs(c - 4) - 1, 0))
    centre = np.hypot(r - 3, c - 4)
    assert np.all(lattice <= gap + 1e-9)
    assert np.all(lattice >= centre / GRID_FACTOR_16 - 2 * math.sqrt(2) - 1e-9)
    assert abs(GRID_FACTOR_16 - 1.02749) < 1e-5


def test_wall_with_gap_delays_the_far_side():
    t = wall_with_gap()
    p, q = (20.5, 20.5), (20.5, 40.5)  # either side of the wall
    a = reach.entity_arrival_s(t, xy(*p), speed_m_s=1.0)
    e = reach.entity_arrival_s(t, xy(*p), speed_m_s=1.0, method="euclidean")
    straight_m = math.dist(p, q) * CELL
    # round the wall's south end, or over its north end along the grid edge
    # (the sea goes on past the grid)
    south_m = (math.dist(p, (45.0, 30.0)) + 1.0 + math.dist((45.0, 31.0), q)) * CELL
    north_m = (math.dist(p, (0.0, 30.0)) + 1.0 + math.dist((0.0, 31.0), q)) * CELL
    around_m = min(south_m, north_m)
    cell = (20, 40)
    assert e[cell] <= straight_m  # the disc ignores the wall
    assert a[cell] > 1.3 * straight_m  # the water field goes round it
    assert a[cell] <= around_m  # ... and is still a lower bound of the detour
    assert a[cell] >= around_m / GRID_FACTOR_16 - 2 * CELL * math.sqrt(2)
    assert np.isinf(a[10, 30]) and np.isinf(e[10, 30])  # land is never reached


@st.composite
def small_maps(draw):
    rows, cols = draw(st.integers(3, 6)), draw(st.integers(3, 6))
    cells = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    passable = np.array(cells).reshape(rows, cols)
    free = np.argwhere(passable)
    if free.size == 0:
        passable[0, 0] = True
        free = np.argwhere(passable)
    r, c = free[draw(st.integers(0, len(free) - 1))]
    fr, fc = draw(st.floats(0.01, 0.99)), draw(st.floats(0.01, 0.99))
    return passable, (r + fr, c + fc)


@settings(max_examples=25, deadline=None)
@given(small_maps())
def test_field_is_a_lower_bound_of_exact_shortest_paths(case):
    # random land with pinch corners (cells touching only diagonally):
    # the field must never exceed the exact shortest path to any point of a cell
    passable, p = case
    depth = np.where(passable, 20.0, 0.0)
    t = make_terrain(depth, cell_size_m=1.0, origin_xy_m=(X0, Y0))
    a = reach.entity_arrival_s(t, (X0 + p[1], Y0 - p[0]), speed_m_s=1.0)
    free = np.argwhere(passable)
    probes = [(r + fr, c + fc) for r, c in free for fr, fc in ((0.5, 0.5), (0, 0), (1, 1), (0, 1), (1, 0))]
    exact = exact_distances(passable, p, probes)
    field = np.array([a[r, c] for r, c in free for _ in range(5)])
    assert np.all(field <= exact + 1e-9)


def test_unknown_water_is_passable_and_enclosed_water_unreachable():
    depth = np.full((20, 20), 10.0)
    depth[5:15, 5:15] = 0.0  # an island with a lake
    depth[9:11, 9:11] = 5.0
    unknown = np.zeros_like(depth, dtype=bool)
    unknown[0:5, :] = True  # unsurveyed strip
    t = make_terrain(depth, cell_size_m=CELL, unknown=unknown)
    a = reach.entity_arrival_s(t, xy(17.5, 2.5), speed_m_s=1.0)
    assert np.isfinite(a[2, 17])  # through unknown water
    assert np.isinf(a[9:11, 9:11]).all()  # the lake cannot be reached


def test_the_sea_goes_on_past_the_grid():
    # a wall from the top edge to the bottom edge: the only way round is outside the grid
    depth = np.full((20, 20), 10.0)
    depth[:, 10] = 0.0
    t = make_terrain(depth, cell_size_m=CELL)
    a = reach.entity_arrival_s(t, xy(10.5, 5.5), speed_m_s=1.0)
    assert np.isfinite(a[10, 15])
    assert a[10, 15] >= 2 * 9.0 * CELL / GRID_FACTOR_16 - 2 * CELL * math.sqrt(2)


@pytest.mark.parametrize(
    ("where", "match"),
    [
        ((10.5, 30.5), r"sighting \(503050\.0, 5998950\.0\) m .* lies on land .*give a sighting in water"),
        ((10.5, 70.5), r"lies outside the grid .*give a sighting in water"),
    ],
)
def test_bad_sighting(where, match):
    t = wall_with_gap()
    with pytest.raises(InputError, match=match):
        reach.entity_arrival_s(t, xy(*where), speed_m_s=1.0)


def test_bad_speed_and_method():
    t = open_water()
    with pytest.raises(InputError, match="speed_m_s"):
        reach.entity_arrival_s(t, xy(5, 5), speed_m_s=0.0)
    with pytest.raises(InputError, match="method 'disc'"):
        reach.entity_arrival_s(t, xy(5, 5), speed_m_s=1.0, method="disc")


def test_contaminated_mask_and_polygon():
    t = wall_with_gap()
    a = reach.entity_arrival_s(t, xy(20.5, 20.5), speed_m_s=1.0)
    for t_s in (0.0, 950.0, 2500.0):
        mask = reach.contaminated_mask(a, t_s)
        assert mask.sum() >= 1
        assert not (mask & t.land).any()
        poly = reach.contaminated_polygon(t, a, t_s)
        assert poly.is_valid
        assert poly.area == pytest.approx(mask.sum() * CELL**2)
        x, y = t.cell_centres()
        from shapely import points

        inside = poly.contains(points(x[mask], y[mask]))
        assert inside.all()
    assert reach.contaminated_polygon(t, a, -1.0).is_empty


def test_real_kattegat_behind_samso():
    t = region_terrain("kattegat")
    to_utm = Transformer.from_crs(4326, t.crs, always_xy=True)
    west, east = (445, 150), (445, 200)  # either side of Samsø (rows 411-478, cols 163-189)
    assert t.water[west] and t.water[east]
    assert t.land[445, 175]
    px, py = t.transform @ (west[1] + 0.5, west[0] + 0.5)
    a = reach.entity_arrival_s(t, (px, py), speed_m_s=1.5)
    e = reach.entity_arrival_s(t, (px, py), speed_m_s=1.5, method="euclidean")
    assert a[east] > 1.2 * e[east]
    assert np.all(a[np.isfinite(a)] >= e[np.isfinite(a)])
    sx, sy = to_utm.transform(10.60, 55.87)  # on Samsø
    with pytest.raises(InputError, match="lies on land"):
        reach.entity_arrival_s(t, (sx, sy), speed_m_s=1.5)


# --- vehicle transit ---


def land_union(t):
    """Everything that is not known water, as polygons in the work CRS."""
    blocked = ~t.water
    geoms = rasterio.features.shapes(blocked.astype(np.uint8), mask=blocked, transform=t.transform)
    return unary_union([shape(g) for g, _ in geoms])


def check_routes(t, routes, starts, targets):
    blocked = land_union(t)
    for i, j in itertools.product(range(len(starts)), range(len(targets))):
        path = routes.path_xyz_m(i, j)
        assert np.allclose(path[0], starts[i]) and np.allclose(path[-1], targets[j])
        assert not LineString(path[:, :2]).intersects(blocked)
        seabed = t.depth_at(path[1:-1, 0], path[1:-1, 1])
        assert np.all(path[1:-1, 2] <= seabed - reach.seabed_clearance_m(seabed) + 1e-9)
        assert np.all(path[:, 2] >= 0)
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert routes.length_m[i, j] == pytest.approx(length)
        assert routes.eta_s[i, j] == pytest.approx(length / routes.speed_m_s)


def test_open_water_transit_is_the_straight_3d_line():
    t = open_water(depth=60.0)
    starts = np.array([[*xy(5.2, 5.7), 0.0], [*xy(50.1, 70.3), 10.0]])
    targets = np.array([[*xy(40.4, 60.9), 35.0], [*xy(12.0, 33.3), 5.0], [*xy(55.5, 2.2), 50.0]])
    routes = reach.transit_routes(t, starts, targets, speed_m_s=2.0)
    straight = np.linalg.norm(starts[:, None, :] - targets[None, :, :], axis=2)
    assert np.allclose(routes.eta_s, straight / 2.0, rtol=0.02)
    assert np.all(routes.length_m >= straight - 1e-6)
    check_routes(t, routes, starts, targets)


def test_transit_goes_round_the_wall_and_never_crosses_land():
    t = wall_with_gap()
    starts = np.array([[*xy(20.5, 20.5), 0.0], [*xy(5.5, 5.5), 3.0], [*xy(50.0, 50.0), 0.0]])
    targets = np.array([[*xy(20.5, 40.5), 20.0], [*xy(3.3, 55.1), 10.0]])
    routes = reach.transit_routes(t, starts, targets, speed_m_s=1.0)
    straight = np.linalg.norm(starts[:, None, :] - targets[None, :, :], axis=2)
    assert routes.length_m[0, 0] > 1.5 * straight[0, 0]
    # a route round the wall end is close to the taut string past the corner (45, 30)-(45, 31)
    taut = (math.dist((20.5, 20.5), (45.0, 30.0)) + 1 + math.dist((45.0, 31.0), (20.5, 40.5))) * CELL
    assert taut <= routes.length_m[0, 0] <= 1.03 * math.hypot(taut, 20.0)
    check_routes(t, routes, starts, targets)
    # more starts than targets runs Dijkstra from the targets: same geometry rules
    many = np.vstack([starts, starts - np.array([0.0, 100.0, 0.0])])
    check_routes(t, reach.transit_routes(t, many, targets[:1], speed_m_s=1.0), many, targets[:1])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_random_maps_transit_never_touches_land(seed):
    rng = np.random.default_rng(seed)
    depth = np.where(rng.random((12, 12)) < 0.3, 0.0, 5.0 + 20.0 * rng.random((12, 12)))
    t = make_terrain(depth, cell_size_m=CELL)
    water = np.argwhere(t.water)
    pick = water[rng.choice(len(water), 4, replace=False)] + rng.random((4, 2))
    pts = np.array([[*xy(r, c), float(rng.random() * 3)] for r, c in pick])
    routes = reach.transit_routes(t, pts[:2], pts[2:], speed_m_s=1.5, allow_unreachable=True)
    blocked = land_union(t)
    for i, j in itertools.product(range(2), range(2)):
        if np.isinf(routes.eta_s[i, j]):
            continue
        path = routes.path_xyz_m(i, j)
        assert not LineString(path[:, :2]).intersects(blocked)
        assert routes.length_m[i, j] >= np.linalg.norm(pts[i] - pts[2 + j]) - 1e-6


def test_transit_stays_off_a_shoal():
    depth = np.full((20, 40), 50.0)
    depth[:, 18:22] = 4.0  # a shoal across the route
    t = make_terrain(depth, cell_size_m=CELL)
    starts = np.array([[*xy(10.5, 2.5), 30.0]])
    targets = np.array([[*xy(10.5, 37.5), 30.0]])
    routes = reach.transit_routes(t, starts, targets, speed_m_s=1.0)
    path = routes.path_xyz_m(0, 0)
    over_shoal = (path[:, 0] > X0 + 18.5 * CELL) & (path[:, 0] < X0 + 21.5 * CELL)
    assert over_shoal.any() and np.all(path[over_shoal, 2] <= 3.6 + 1e-9)  # 4 m - 10 %
    assert routes.length_m[0, 0] > 35 * CELL  # rising and diving costs length
    check_routes(t, routes, starts, targets)


def test_transit_errors():
    depth = np.full((20, 20), 10.0)
    depth[:, 10] = 0.0  # two basins
    unknown = np.zeros_like(depth, dtype=bool)
    unknown[0, 0] = True
    t = make_terrain(depth, cell_size_m=CELL, unknown=unknown)
    good = np.array([[*xy(5.5, 5.5), 0.0]])
    with pytest.raises(InputError, match=r"vehicle 1 start \(501050\.0, 5999450\.0\) m .* lies on land"):
        reach.transit_routes(t, np.vstack([good, [*xy(5.5, 10.5), 0]]), good, speed_m_s=1.0)
    outside, land = [*xy(5.5, 25.5), 0.0], [*xy(5.5, 10.5), 0.0]
    with pytest.raises(InputError, match=r"vehicle 2 start .* lies outside the grid"):  # the first bad one
        reach.transit_routes(t, np.vstack([good, good, outside, land]), good, speed_m_s=1.0)
    with pytest.raises(InputError, match=r"target 0 .* unknown depth"):
        reach.transit_routes(t, good, np.array([[*xy(0.5, 0.5), 0]]), speed_m_s=1.0)
    with pytest.raises(InputError, match="depth_m >= 0"):
        reach.transit_routes(t, good, np.array([[*xy(5.5, 5.5), -1.0]]), speed_m_s=1.0)
    far = np.array([[*xy(5.5, 15.5), 0.0]])
    with pytest.raises(
        InfeasibleError, match=r"vehicle 0 at \(500550\.0, 5999450\.0\) m cannot reach target 0"
    ):
        reach.transit_routes(t, good, far, speed_m_s=1.0)
    routes = reach.transit_routes(t, good, np.vstack([good, far]), speed_m_s=1.0, allow_unreachable=True)
    assert np.isinf(routes.eta_s[0, 1]) and routes.eta_s[0, 0] == 0.0
    with pytest.raises(InfeasibleError, match="cannot reach target 1"):
        routes.path_xyz_m(0, 1)


def test_segment_clear_touching_a_corner_is_blocked():
    water = np.ones((4, 4), dtype=bool)
    water[1, 2] = False
    assert not segment_clear(water, np.array([0.5, 0.5]), np.array([2.5, 4.5]))  # crosses (1, 2)
    assert not segment_clear(water, np.array([0.5, 1.5]), np.array([1.5, 2.5]))  # wait: ends in land
    assert not segment_clear(water, np.array([0.0, 1.0]), np.array([2.0, 3.0]))  # through corner (1, 2)
    assert segment_clear(water, np.array([2.5, 0.5]), np.array([3.5, 3.5]))


def test_real_kattegat_transit_round_samso():
    t = region_terrain("kattegat")
    west, east = (445, 150), (445, 200)
    sx, sy = t.transform @ (west[1] + 0.5, west[0] + 0.5)
    tx, ty = t.transform @ (east[1] + 0.5, east[0] + 0.5)
    starts = np.array([[sx, sy, 0.0], [sx, sy - 8000.0, 0.0]])
    targets = np.array([[tx, ty, 10.0]])
    assert all(t.water[t.rowcol(x, y)] for x, y, _ in np.vstack([starts, targets]))
    routes = reach.transit_routes(t, starts, targets, speed_m_s=2.0)
    straight = np.linalg.norm(starts - targets, axis=1)
    assert np.all(routes.length_m[:, 0] > 1.2 * straight)
    check_routes(t, routes, starts, targets)


def test_centre_graph_is_built_once_per_water_mask_and_follows_it():
    terrain = wall_with_gap()
    starts = np.array([[*xy(10.5, 10.5), 5.0], [*xy(50.5, 5.5), 5.0]])
    targets = np.array([[*xy(10.5, 50.5), 5.0]])
    first = water_graph(terrain.water)
    before = reach.transit_routes(terrain, starts, targets, speed_m_s=2.0)
    assert water_graph(terrain.water) is first  # reused, not rebuilt
    again = reach.transit_routes(terrain, starts, targets, speed_m_s=2.0)
    assert np.array_equal(before.eta_s, again.eta_s)
    # closing the gap in place: the digest changes, the graph is rebuilt and the route is gone
    terrain.water[44:, 30] = False
    terrain.land[44:, 30] = True
    rebuilt = water_graph(terrain.water)
    assert rebuilt is not first and rebuilt.graph.nnz < first.graph.nnz
    closed = reach.transit_routes(terrain, starts, targets, speed_m_s=2.0, allow_unreachable=True)
    assert np.isinf(closed.eta_s).all()
    # the cache lets go of a mask with its terrain
    key = id(terrain.water)
    assert key in _GRAPHS
    del terrain
    import gc

    gc.collect()
    assert key not in _GRAPHS
