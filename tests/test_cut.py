"""Tests for geocage.cage.cut: the containing cage (min cut), its lines and its errors."""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from rasterio.features import rasterize
from scipy import ndimage
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from geocage.cage import Cage, min_cut, solve_cage
from geocage.cage.cut import cut_value_m2
from geocage.cage.grid import UNKNOWN_CLEARANCE_CELLS, build_grid_graph, family_lengths_m, sink_mask
from geocage.errors import InfeasibleError, InputError
from geocage.terrain import make_terrain, read_terrain

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def disc(shape, centre, radius):
    """Cells whose centre lies within ``radius`` cells of ``centre`` (row, col)."""
    rows, cols = np.mgrid[: shape[0], : shape[1]] + 0.5
    return (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 < radius**2


def assert_encloses(terrain, cage: Cage, contaminated):
    """The cage region holds every contaminated cell centre and lines + land seal them in."""
    x, y = terrain.cell_centres()
    assert shapely.contains(cage.region, shapely.points(x[contaminated], y[contaminated])).all()
    sinks = sink_mask(terrain)
    assert not shapely.contains(cage.region, shapely.points(x[sinks], y[sinks])).any()
    barrier = terrain.land.copy()
    if not cage.lines.is_empty:
        barrier |= rasterize(
            list(cage.lines.geoms), out_shape=terrain.shape, transform=terrain.transform, all_touched=True
        ).astype(bool)
    labels, _ = ndimage.label(~barrier)  # 4-connected flood through water and unknown
    seeds = np.unique(labels[contaminated & ~barrier])
    reached = np.isin(labels, seeds[seeds > 0])
    assert not np.any(reached & sinks), "the entity escapes past the cage lines"


def installed_backends() -> list[str]:
    """The max-flow back ends importable here (OR-tools and PyMaxflow are optional)."""
    names = {"ortools": "ortools", "pymaxflow": "maxflow"}
    return [b for b, module in names.items() if importlib.util.find_spec(module)] + ["scipy"]


def endpoints_on_land(terrain, cage: Cage) -> int:
    """Number of line ends that lie on land (the cage rests there); asserts no loose end."""
    land = terrain.land
    on_land = 0
    for part in cage.lines.geoms:
        if part.is_closed:
            continue
        for x, y in (part.coords[0], part.coords[-1]):
            r, c = terrain.rowcol(x, y)
            near = land[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
            frame = not (0 < r < terrain.shape[0] - 1 and 0 < c < terrain.shape[1] - 1)
            assert near.any() or frame, f"line end ({x:.1f}, {y:.1f}) is neither on land nor on the frame"
            on_land += int(near.any())
    return on_land


# --------------------------------------------------------------------------
# Hand-checkable cases
# --------------------------------------------------------------------------


def strait_terrain(depth_m=10.0):
    """A bay (west) closed by land except a one-cell strait at (10, 15); open sea east."""
    depth = np.full((21, 30), depth_m)
    depth[:, 15] = 0.0
    depth[10, 15] = depth_m  # the strait
    depth[0, :16] = depth[-1, :16] = depth[:, 0] = 0.0
    return make_terrain(depth, cell_size_m=50.0)


@pytest.mark.parametrize("neighbourhood", [4, 8, 16])
def test_bay_closed_by_a_one_cell_strait_is_cut_at_the_strait(neighbourhood):
    terrain = strait_terrain()
    contaminated = disc(terrain.shape, (10.5, 7.5), 4) & terrain.water
    cage = solve_cage(terrain, contaminated, neighbourhood=neighbourhood)
    bay = np.zeros(terrain.shape, bool)
    bay[1:20, 1:15] = True
    sea = np.zeros(terrain.shape, bool)
    sea[:, 16:] = True
    assert cage.inside[bay].all()
    assert not cage.inside[sea].any()
    # Hand-computed: the edges into the strait cell that do not pass over land.
    _, w = family_lengths_m(neighbourhood, 50.0)
    if neighbourhood == 4:
        expected = w[0] * 10.0
    elif neighbourhood == 8:
        expected = (w[0] + 2 * w[2]) * 10.0
    else:
        expected = (w[0] + 2 * w[2] + 2 * w[4]) * 10.0
    assert cage.cut_value_m2 == pytest.approx(expected)
    # One wall across the strait, resting on the land either side of it.
    assert len(cage.lines.geoms) == 1
    (line,) = cage.lines.geoms
    left = terrain.bounds[0]
    xs = np.asarray(line.coords)[:, 0]
    assert np.all(np.abs(xs - (left + 15.5 * 50.0)) <= 50.0)
    assert 50.0 <= cage.length_m <= 1.5 * 50.0
    assert endpoints_on_land(terrain, cage) == 2
    assert 0.5 * 10.0 * 50.0 <= cage.wall_area_m2 <= 10.0 * 50.0 * 1.5
    assert_encloses(terrain, cage, contaminated)


def island_terrain(with_island: bool):
    depth = np.full((60, 60), 10.0)
    if with_island:
        depth[10:50, 34:41] = 0.0
    return make_terrain(depth, cell_size_m=10.0)


def test_an_island_beside_the_contaminated_set_shortens_the_wall():
    contaminated = disc((60, 60), (30, 25), 8)
    open_sea = solve_cage(island_terrain(False), contaminated)
    terrain = island_terrain(True)
    cage = solve_cage(terrain, contaminated)
    # Hand-checked: leave the disc (r = 8) at ±90° and run straight to the island shore
    # (9 cells from the centre): r π + 2 × 9 instead of 2 π r.
    ratio = (8 * math.pi + 2 * 9) / (2 * math.pi * 8)
    assert cage.wall_area_m2 / open_sea.wall_area_m2 == pytest.approx(ratio, rel=0.03)
    assert cage.cut_value_m2 / open_sea.cut_value_m2 == pytest.approx(ratio, rel=0.05)
    # The wall leaves the island and comes back to it: one line, both ends on the island.
    assert len(cage.lines.geoms) == 1
    assert endpoints_on_land(terrain, cage) == 2
    touching = ndimage.binary_dilation(terrain.land) & cage.inside
    assert touching.sum() >= 10  # the inside region reaches the island's shore
    assert_encloses(terrain, cage, contaminated)
    # Without the island the wall is one closed ring, hugging the disc.
    assert len(open_sea.lines.geoms) == 1 and open_sea.lines.geoms[0].is_closed


@pytest.mark.parametrize("neighbourhood", [4, 8, 16])
def test_flat_seabed_disc_wall_area(neighbourhood, capsys):
    depth_m, cell_m, radius = 20.0, 10.0, 15
    terrain = make_terrain(np.full((60, 60), depth_m), cell_size_m=cell_m)
    contaminated = disc(terrain.shape, (30, 30), radius)
    cage = solve_cage(terrain, contaminated, neighbourhood=neighbourhood)
    exact = 2 * math.pi * radius * cell_m * depth_m
    with capsys.disabled():
        print(
            f"\n  disc r={radius} cells, {neighbourhood:2d}-neighbourhood: cut/2πrD = "
            f"{cage.cut_value_m2 / exact:.4f}, wall/2πrD = {cage.wall_area_m2 / exact:.4f}, "
            f"length/2πr = {cage.length_m / (2 * math.pi * radius * cell_m):.4f}"
        )
    if neighbourhood == 4:  # the paper's graph measures L1 length: 8 r D
        assert cage.cut_value_m2 == pytest.approx(8 * radius * cell_m * depth_m, rel=0.01)
    else:
        assert cage.cut_value_m2 == pytest.approx(exact, rel=0.03)
    if neighbourhood == 16:  # the default
        assert cage.wall_area_m2 == pytest.approx(exact, rel=0.03)
    assert cage.wall_area_m2 == pytest.approx(depth_m * cage.length_m, rel=1e-6)
    assert_encloses(terrain, cage, contaminated)


def test_default_is_the_16_neighbourhood_and_backends_agree():
    terrain = island_terrain(True)
    contaminated = disc((60, 60), (30, 25), 8)
    cages = {b: solve_cage(terrain, contaminated, backend=b) for b in installed_backends()}
    assert {c.neighbourhood for c in cages.values()} == {16}
    values = [c.cut_value_m2 for c in cages.values()]
    assert max(values) - min(values) <= 1e-6 * max(values)


# --------------------------------------------------------------------------
# Closed basins, infeasible cases and bad input
# --------------------------------------------------------------------------


def test_closed_basin_returns_an_empty_cage_and_logs(caplog):
    depth = np.zeros((20, 20))
    depth[5:15, 5:15] = 8.0  # a lake
    depth[:, 17:] = 30.0  # the open sea, beyond land
    terrain = make_terrain(depth)
    contaminated = disc(terrain.shape, (10, 10), 3)
    with caplog.at_level(logging.DEBUG, logger="geocage.cage.cut"):
        cage = solve_cage(terrain, contaminated)
    assert cage.closed_basin
    assert cage.lines.is_empty and cage.wall_area_m2 == 0.0 and cage.length_m == 0.0
    assert cage.cut_value_m2 == 0.0
    np.testing.assert_array_equal(cage.inside, depth == 8.0)
    assert "reaches no escape" in caplog.text


@pytest.mark.parametrize(
    ("where", "cell"), [("north", (0, 10)), ("south", (19, 10)), ("west", (10, 0)), ("east", (10, 19))]
)
def test_touching_the_map_edge_is_infeasible(where, cell):
    terrain = make_terrain(np.full((20, 20), 10.0))
    contaminated = np.zeros(terrain.shape, bool)
    contaminated[cell] = True
    with pytest.raises(InfeasibleError, match=rf"reaches the {where} edge.*0 m.*larger raster"):
        solve_cage(terrain, contaminated)


def test_touching_unknown_water_is_infeasible():
    unknown = np.zeros((20, 20), bool)
    unknown[8:12, 8:12] = True
    terrain = make_terrain(np.full((20, 20), 10.0), unknown=unknown)
    band = ndimage.binary_dilation(unknown, np.ones((3, 3), bool), iterations=UNKNOWN_CLEARANCE_CELLS)
    contaminated = disc(terrain.shape, (10, 10), 6) & ~band
    # Around an unknown patch but clear of it: the wall keeps two cells off the patch, where the
    # seabed under the wall is known everywhere (no NaN in the bilinear depth).
    cage = solve_cage(terrain, contaminated)
    assert not cage.inside[band].any()
    assert_encloses(terrain, cage, contaminated)
    xy = shapely.get_coordinates(shapely.segmentize(cage.lines, 0.1))
    assert np.isfinite(terrain.depth_at(xy[:, 0], xy[:, 1])).all()
    assert cage.wall_area_m2 == pytest.approx(10.0 * cage.length_m, rel=1e-9)
    with pytest.raises(InfeasibleError, match=r"unknown water.*0 m.*deploy earlier"):
        solve_cage(terrain, disc(terrain.shape, (10, 10), 4))
    near = disc(terrain.shape, (10, 10), 6) & ~unknown  # touches the band, not the patch
    with pytest.raises(InfeasibleError, match=r"band of 2 m along unknown water"):
        solve_cage(terrain, near & ~disc(terrain.shape, (10, 10), 2.5))


def test_bad_masks_are_input_errors():
    terrain = island_terrain(True)
    with pytest.raises(InputError, match="empty"):
        solve_cage(terrain, np.zeros(terrain.shape, bool))
    with pytest.raises(InputError, match=r"shape \(5, 5\)"):
        solve_cage(terrain, np.ones((5, 5), bool))
    with pytest.raises(InputError, match="land cells"):
        solve_cage(terrain, disc(terrain.shape, (30, 38), 3))
    with pytest.raises(InputError, match="backend 'bk' is not known"):
        solve_cage(terrain, disc(terrain.shape, (30, 20), 3), backend="bk")
    with pytest.raises(InputError, match="neighbourhood"):
        solve_cage(terrain, disc(terrain.shape, (30, 20), 3), neighbourhood=6)


# --------------------------------------------------------------------------
# Invariants on random terrains
# --------------------------------------------------------------------------


@st.composite
def random_cases(draw):
    """Small random terrains (depths, land blobs, some unknown cells) and sources."""
    size = draw(st.integers(8, 20))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    depth = ndimage.gaussian_filter(rng.uniform(0.2, 60.0, (size, size)), draw(st.sampled_from([0, 1])))
    blobs = ndimage.gaussian_filter(rng.normal(size=(size, size)), 1.2)
    depth[blobs > draw(st.floats(0.1, 0.6))] = 0.0
    unknown = (rng.random((size, size)) < 0.03) & (depth > 0)
    terrain = make_terrain(depth, cell_size_m=draw(st.sampled_from([1.0, 25.0])), unknown=unknown)
    seeds = np.zeros(terrain.shape, bool)
    seeds[tuple(rng.integers(2, size - 2, (2, draw(st.integers(1, 3)))))] = True
    grow = draw(st.integers(0, 2))  # (iterations=0 would mean "until nothing changes")
    grown = ndimage.binary_dilation(seeds, iterations=grow) if grow else seeds
    source = grown & terrain.water & ~sink_mask(terrain)
    assume(source.any())
    return terrain, source, draw(st.sampled_from([4, 8, 16]))


def networkx_cut_value(graph, source):
    g = nx.DiGraph()
    for t, h, c in zip(graph.tail.tolist(), graph.head.tolist(), graph.capacity_m2.tolist(), strict=True):
        g.add_edge(t, h, capacity=c)
        g.add_edge(h, t, capacity=c)
    for v in np.flatnonzero(source.ravel()).tolist():
        g.add_edge("s", v)  # no capacity: infinite
    for v in np.flatnonzero(graph.sink.ravel()).tolist():
        g.add_edge(v, "t")
    g.add_nodes_from(["s", "t"])
    return nx.minimum_cut_value(g, "s", "t")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(random_cases())
def test_min_cut_invariants_on_random_terrains(case):
    terrain, source, neighbourhood = case
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    cut = min_cut(graph, source)
    # The cut value is the sum of the capacities of the cut edges, and equals the max flow.
    assert cut.cut_value_m2 == pytest.approx(graph.capacity_m2[cut.cut_edges].sum())
    assert cut.cut_value_m2 == pytest.approx(cut.flow_m2, rel=1e-9, abs=1e-9 + cut.rounding_bound_m2)
    inside = cut.inside.ravel()
    assert np.all(inside[graph.tail[cut.cut_edges]] != inside[graph.head[cut.cut_edges]])
    assert inside[source.ravel()].all() and not inside[graph.sink.ravel()].any()
    # Removing the cut edges disconnects every source from every sink.
    keep = np.ones(graph.edge_count, bool)
    keep[cut.cut_edges] = False
    n = graph.node_count
    adj = coo_array((np.ones(keep.sum()), (graph.tail[keep], graph.head[keep])), shape=(n, n))
    _, labels = connected_components(adj, directed=False)
    assert not np.intersect1d(labels[source.ravel()], labels[graph.sink.ravel()]).size
    # The same value as networkx and as the other back ends.
    reference = networkx_cut_value(graph, source)
    assert cut.cut_value_m2 == pytest.approx(reference, rel=1e-7, abs=1e-7 + cut.rounding_bound_m2)
    for backend in installed_backends():
        other = min_cut(graph, source, backend=backend)
        assert other.cut_value_m2 == pytest.approx(reference, rel=1e-6, abs=1e-6 + other.rounding_bound_m2)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(random_cases(), st.integers(0, 2**31 - 1))
def test_cut_value_of_any_mask_is_the_capacity_of_the_edges_leaving_it(case, seed):
    """``cut_value_m2`` of a mask is the whole graph's capacity crossing it, and a cut's own value."""
    terrain, source, neighbourhood = case
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    mask = (np.random.default_rng(seed).random(terrain.shape) < 0.3) & terrain.water
    crossing = mask.ravel()[graph.tail] != mask.ravel()[graph.head]
    expected = float(graph.capacity_m2[crossing].sum())
    assert cut_value_m2(terrain, mask, neighbourhood=neighbourhood) == pytest.approx(expected, abs=1e-9)
    try:
        cage = solve_cage(terrain, source, neighbourhood=neighbourhood)
    except InfeasibleError:
        return
    value = cut_value_m2(terrain, cage.inside, neighbourhood=neighbourhood)
    assert value == pytest.approx(cage.cut_value_m2, rel=1e-9, abs=1e-9)


def shuffled(graph):
    """The same grid graph with its edges in random order and some ends swapped."""
    rng = np.random.default_rng(7)
    order = rng.permutation(graph.edge_count)
    swap = rng.random(graph.edge_count) < 0.5
    tail, head = graph.tail[order], graph.head[order]
    return dataclasses.replace(
        graph,
        tail=np.where(swap, head, tail),
        head=np.where(swap, tail, head),
        family=graph.family[order],
        capacity_m2=graph.capacity_m2[order],
    )


@pytest.mark.skipif(importlib.util.find_spec("ortools") is None, reason="OR-tools is not installed")
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(random_cases())
def test_ortools_renumbering_finds_the_same_cut_in_any_edge_order(case):
    # Grid edges come in families of increasing tails: OR-tools then gets its arcs from a
    # vertex-by-slot table in breadth-first order from the sinks. Edges in any other order take
    # the plain tail-sorted path. Both must give the same (smallest) source side.
    terrain, source, neighbourhood = case
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    cut = min_cut(graph, source, backend="ortools")
    other = min_cut(shuffled(graph), source, backend="ortools")
    np.testing.assert_array_equal(cut.inside, other.inside)
    assert cut.cut_value_m2 == pytest.approx(other.cut_value_m2, rel=1e-12)
    assert cut.cut_value_m2 == pytest.approx(networkx_cut_value(graph, source), rel=1e-7, abs=1e-7)


def test_min_cut_with_water_the_sinks_never_reach():
    # A lake walled off by land holds no sink: its cells are unreachable from the sinks (the
    # breadth-first numbering puts them last). With a source in it the whole lake is inside.
    depth = np.full((30, 30), 12.0)
    depth[8:22, 8:22] = 0.0
    depth[10:20, 10:20] = 5.0  # the lake
    terrain = make_terrain(depth, cell_size_m=10.0)
    lake = depth == 5.0
    sea_source = disc(terrain.shape, (4, 15), 2) & terrain.water
    graph = build_grid_graph(terrain, neighbourhood=16)
    for backend in installed_backends():
        open_sea = min_cut(graph, sea_source, backend=backend)
        if backend != "pymaxflow":  # the smallest source side (PyMaxflow may add the lake: a tie)
            assert not open_sea.inside[lake].any()
        both = min_cut(graph, sea_source | disc(terrain.shape, (15, 15), 2), backend=backend)
        assert both.inside[lake].all()
        assert both.cut_value_m2 == pytest.approx(open_sea.cut_value_m2, rel=1e-9)
        assert both.cut_value_m2 == pytest.approx(networkx_cut_value(graph, sea_source), rel=1e-7)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(random_cases())
def test_cage_lines_enclose_on_random_terrains(case):
    terrain, source, neighbourhood = case
    cage = solve_cage(terrain, source, neighbourhood=neighbourhood)
    assert_encloses(terrain, cage, source)
    assert cage.lines.is_empty == cage.closed_basin or cage.cut_value_m2 == 0.0
    # The streamed solve finds the cut of the whole graph.
    graph_cut = min_cut(build_grid_graph(terrain, neighbourhood=neighbourhood), source)
    assert cage.cut_value_m2 == pytest.approx(graph_cut.cut_value_m2, rel=1e-9, abs=1e-9)
    assert cage.wall_area_m2 >= 0.0
    if not cage.closed_basin:
        endpoints_on_land(terrain, cage)
        over_land = shapely.intersection(cage.lines, land_polygons(terrain)).length
        assert over_land <= 1e-6 * max(cage.length_m, 1.0)


def land_polygons(terrain):
    from rasterio.features import shapes

    geoms = [
        shapely.geometry.shape(g)
        for g, _ in shapes(terrain.land.astype("uint8"), mask=terrain.land, transform=terrain.transform)
    ]
    return shapely.union_all(geoms) if geoms else shapely.Polygon()


# --------------------------------------------------------------------------
# Real regions
# --------------------------------------------------------------------------

REGIONS = [
    # region, coastline, disc centre (work CRS, m), radius (m)
    ("kattegat_danish_straits", "land.shp", (590_500.0, 6_190_500.0), 5_000.0),  # beside Samsø
    ("firth_of_lorn_scotland", "land.shp", (704_000.0, 6_265_000.0), 1_000.0),  # unknown water around
    ("medes_islands_catalonia", None, (518_800.0, 4_654_800.0), 120.0),  # 10 m cells, the islets
    ("sandy_strait_queensland", "land.shp", (495_000.0, 7_175_000.0), 1_000.0),  # among islands
]


@pytest.mark.parametrize(("region", "coastline", "centre", "radius_m"), REGIONS)
def test_real_region_cage(region, coastline, centre, radius_m, capsys):
    folder = DATA / region
    if not (folder / "bathymetry.tif").exists():
        pytest.skip(f"{folder} is missing")
    terrain = read_terrain(folder / "bathymetry.tif", None if coastline is None else folder / coastline)
    x, y = terrain.cell_centres()
    contaminated = ((x - centre[0]) ** 2 + (y - centre[1]) ** 2 < radius_m**2) & terrain.water
    assert contaminated.sum() >= 20
    cage = solve_cage(terrain, contaminated)
    with capsys.disabled():
        print(
            f"\n  {region}: {contaminated.sum()} contaminated cells, {cage.inside.sum()} inside, "
            f"cut {cage.cut_value_m2:.4g} m2, wall {cage.wall_area_m2:.4g} m2, "
            f"{cage.length_m:.0f} m of line in {len(cage.lines.geoms)} parts"
        )
    assert not cage.closed_basin
    assert_encloses(terrain, cage, contaminated)
    assert endpoints_on_land(terrain, cage) >= 2  # the cage rests on islands or the coast
    assert cage.inside.sum() > contaminated.sum()
    assert cage.wall_area_m2 == pytest.approx(cage.cut_value_m2, rel=0.25)
    assert cage.crs == terrain.crs


def test_one_cell_features_keep_a_wall_of_about_their_size():
    depth_m, cell_m = 10.0, 5.0
    terrain = make_terrain(np.full((15, 15), depth_m), cell_size_m=cell_m)
    single = np.zeros(terrain.shape, bool)
    single[7, 7] = True
    cage = solve_cage(terrain, single)
    # Between the diamond through the side midpoints (2.83 δ) and the cell square (4 δ).
    assert 2.8 * cell_m <= cage.length_m <= 4.0 * cell_m
    assert cage.wall_area_m2 == pytest.approx(depth_m * cage.length_m, rel=1e-6)
    assert_encloses(terrain, cage, single)
    # A one-cell patch of unknown water inside the contaminated set is walled off with its
    # two-cell clearance: a 5 x 5 block, so a hole between its diamond and its square.
    unknown = single.copy()
    terrain = make_terrain(np.full((15, 15), depth_m), cell_size_m=cell_m, unknown=unknown)
    band = ndimage.binary_dilation(unknown, np.ones((3, 3), bool), iterations=UNKNOWN_CLEARANCE_CELLS)
    ring = disc(terrain.shape, (7.5, 7.5), 7) & ~band
    cage = solve_cage(terrain, ring)
    hole = [g for g in cage.lines.geoms if g.length < 25 * cell_m]
    assert len(hole) == 1 and 2.8 * 5 * cell_m <= hole[0].length <= 4.0 * 5 * cell_m
    assert_encloses(terrain, cage, ring)


def test_every_backend_cuts_at_the_flow_when_a_block_has_no_sink():
    """Hypothesis found it: the reduction leaves a one-vertex block with no arc into T; OR-tools then
    dropped T from its graph and returned an empty source side (cut 557.2 m2 against a flow of 489.6)."""
    nan = np.nan
    depth = np.array(
        [
            [15.84440563, 18.04977038, 48.89069929, 5.69657334, 36.08601145, 43.7679195, 0.0, 0.0],
            [16.6431682, 39.51449429, 33.82348663, 9.17372335, nan, 40.22397845, 0.0, 0.0],
            [
                58.05266996,
                41.04727637,
                23.61916502,
                11.39770367,
                20.8884478,
                30.76174522,
                53.49432269,
                46.57872376,
            ],
            [0.0, 55.46817041, 28.36041115, 41.68677876, 6.61099705, 6.45170479, 12.27406536, 53.09009049],
            [0.0, 0.0, 38.7372889, 24.51123538, 31.09137601, 35.68792236, 51.7546555, 26.40353274],
            [0.0, 0.0, 0.0, 29.98375208, 41.61258428, 20.4737174, 31.46514453, 0.0],
            [6.2220754, 2.50852697, 42.17657869, 27.49455113, 53.884502, 0.0, 0.0, 0.0],
            [35.60530826, 45.99982219, nan, 11.93096074, 0.0, 0.0, 0.0, 6.93544474],
        ]
    )
    unknown = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 1, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 1, 0, 0, 0, 0, 0],
        ],
        dtype=bool,
    )
    source = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0, 0, 0],
            [0, 0, 1, 1, 1, 1, 1, 0],
            [0, 0, 0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0],
        ],
        dtype=bool,
    )
    graph = build_grid_graph(make_terrain(depth, cell_size_m=1.0, unknown=unknown), neighbourhood=4)
    for backend in ("ortools", "pymaxflow", "scipy"):
        cut = min_cut(graph, source, backend=backend)
        assert cut.cut_value_m2 == pytest.approx(cut.flow_m2, abs=1e-6 + cut.rounding_bound_m2), backend
        assert cut.flow_m2 == pytest.approx(489.632375145, abs=1e-6)
