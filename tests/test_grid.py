"""Tests for geocage.cage.grid: wall-area capacities, Cauchy–Crofton weights, land and sinks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from geocage.cage import build_grid_graph, family_lengths_m, sink_mask, to_networkx
from geocage.errors import InputError
from geocage.terrain import make_terrain


def edge_between(graph, a, b):
    """Capacity of the edge between cells a and b, or None."""
    cols = graph.shape[1]
    ia, ib = a[0] * cols + a[1], b[0] * cols + b[1]
    hit = np.flatnonzero(
        ((graph.tail == ia) & (graph.head == ib)) | ((graph.tail == ib) & (graph.head == ia))
    )
    return None if hit.size == 0 else float(graph.capacity_m2[hit[0]])


def test_paper_capacity_is_side_length_times_mean_depth():
    depth = np.array([[10.0, 20.0, 0.0], [30.0, 40.0, 5.0], [6.0, 7.0, 8.0]])
    graph = build_grid_graph(make_terrain(depth, cell_size_m=5.0), neighbourhood=4)
    assert edge_between(graph, (0, 0), (0, 1)) == pytest.approx(5.0 * 15.0)
    assert edge_between(graph, (0, 0), (1, 0)) == pytest.approx(5.0 * 20.0)
    assert edge_between(graph, (1, 1), (2, 1)) == pytest.approx(5.0 * 23.5)
    assert edge_between(graph, (0, 0), (1, 1)) is None  # no diagonals in the paper's graph
    # (0, 2) is land: no edge touches it.
    assert edge_between(graph, (0, 1), (0, 2)) is None
    assert edge_between(graph, (0, 2), (1, 2)) is None
    assert graph.edge_count == 2 * 3 * 2 - 2
    assert np.all(graph.capacity_m2 > 0)
    np.testing.assert_allclose(graph.length_m, 5.0)


def test_cauchy_crofton_weights_match_the_formula():
    offsets, lengths = family_lengths_m(8, 2.0)
    # w = δ² Δφ / (2 |e|): Δφ = π/4 for every family of the 8-neighbourhood.
    np.testing.assert_allclose(lengths[:2], 4.0 * (math.pi / 4) / (2 * 2.0))
    np.testing.assert_allclose(lengths[2:], 4.0 * (math.pi / 4) / (2 * 2.0 * math.sqrt(2)))
    offsets, lengths = family_lengths_m(16, 1.0)
    axis = math.atan2(1, 2)  # the axis families cover ±26.57°
    np.testing.assert_allclose(lengths[0], axis / 2)
    np.testing.assert_allclose(lengths[2], (math.pi / 4 - axis) / 2 / math.sqrt(2))
    np.testing.assert_allclose(lengths[4], (math.pi / 8) / (2 * math.sqrt(5)))  # covers 22.5°
    assert offsets.tolist()[4] == [1, 2]


def line_cost_per_length(neighbourhood: int, theta: np.ndarray) -> np.ndarray:
    """Cut cost per unit length of a straight line at angle theta (flat unit depth, δ = 1)."""
    offsets, lengths = family_lengths_m(neighbourhood, 1.0)
    phi = np.arctan2(offsets[:, 0], offsets[:, 1])
    norm = np.hypot(offsets[:, 0], offsets[:, 1])
    # A unit segment crosses |e × u| edges of a family per unit area of cells.
    return (lengths * norm * np.abs(np.sin(theta[:, None] - phi[None, :]))).sum(axis=1)


@pytest.mark.parametrize(("neighbourhood", "worst"), [(4, math.sqrt(2) - 1), (8, 0.052), (16, 0.0145)])
def test_cut_length_error_over_all_angles(neighbourhood, worst):
    theta = np.linspace(0, math.pi, 3601)
    ratio = line_cost_per_length(neighbourhood, theta)
    if neighbourhood == 4:  # the paper's graph measures L1 length
        np.testing.assert_allclose(ratio, np.abs(np.cos(theta)) + np.abs(np.sin(theta)), atol=1e-12)
    else:
        assert np.mean(ratio) == pytest.approx(1.0, abs=2e-3)  # exact on average (Cauchy–Crofton)
    assert np.max(np.abs(ratio - 1.0)) == pytest.approx(worst, abs=1e-3)


def test_straight_cut_on_a_flat_grid_costs_length_times_depth():
    # Count the edges of a real graph that cross the line y = x tan(θ) through a flat sea.
    depth_m, size = 7.0, 120
    graph = build_grid_graph(make_terrain(np.full((size, size), depth_m), cell_size_m=1.0), neighbourhood=16)
    rows, cols = np.divmod(np.arange(size * size), size)
    theta = math.radians(30.0)
    side = np.sin(theta) * (cols - size / 2) - np.cos(theta) * (rows - size / 2) > 0
    crossing = side[graph.tail] != side[graph.head]
    # Keep edges whose midpoint is well inside the grid: the line is size - 40 long there.
    mid_r = 0.5 * (rows[graph.tail] + rows[graph.head]) - size / 2
    mid_c = 0.5 * (cols[graph.tail] + cols[graph.head]) - size / 2
    along = np.cos(theta) * mid_c + np.sin(theta) * mid_r
    inner = np.abs(along) < (size - 40) / 2
    cost = graph.capacity_m2[crossing & inner].sum()
    expected = (size - 40) * depth_m * line_cost_per_length(16, np.array([-theta]))[0]
    assert cost == pytest.approx(expected, rel=0.02)
    assert cost == pytest.approx((size - 40) * depth_m, rel=0.03)


def test_long_edges_over_land_are_dropped():
    depth = np.full((4, 4), 10.0)
    depth[0, 1] = 0.0  # land on the path of the knight's move (0,0) -> (1,2)
    depth[1, 0] = 0.0  # with (0,1): both side cells of diagonal (0,0) -> (1,1) are land
    graph = build_grid_graph(make_terrain(depth), neighbourhood=16)
    assert edge_between(graph, (0, 0), (1, 1)) is None
    assert edge_between(graph, (0, 0), (1, 2)) is None
    assert edge_between(graph, (0, 0), (2, 1)) is None  # crosses (1,0)
    assert edge_between(graph, (1, 1), (2, 2)) is not None
    assert edge_between(graph, (0, 2), (1, 3)) is not None  # one side cell (0,3) is water
    depth2 = np.full((3, 3), 10.0)
    depth2[0, 1] = 0.0  # only one side cell of the diagonal is land
    graph2 = build_grid_graph(make_terrain(depth2), neighbourhood=8)
    assert edge_between(graph2, (0, 0), (1, 1)) == pytest.approx(10.0 * family_lengths_m(8, 1.0)[1][2])


def test_unknown_cells_are_sinks_and_take_the_water_depth():
    depth = np.full((5, 5), 12.0)
    depth[0, :] = 0.0  # land along the north edge
    unknown = np.zeros((5, 5), bool)
    unknown[2, 2] = unknown[2, 3] = True
    terrain = make_terrain(depth, unknown=unknown)
    graph = build_grid_graph(terrain, neighbourhood=4)
    assert edge_between(graph, (2, 1), (2, 2)) == pytest.approx(12.0)
    assert edge_between(graph, (2, 2), (2, 3)) is None
    np.testing.assert_array_equal(graph.sink, sink_mask(terrain))


def test_water_within_two_cells_of_unknown_is_a_sink():
    depth = np.full((11, 11), 12.0)
    depth[4, 1:4] = 0.0  # land keeps its own class inside the clearance
    unknown = np.zeros((11, 11), bool)
    unknown[5, 5] = True
    terrain = make_terrain(depth, unknown=unknown)
    expected = np.zeros((11, 11), bool)
    expected[3:8, 3:8] = True  # 8-connected distance <= 2 from (5, 5)
    expected[0, :] = expected[-1, :] = expected[:, 0] = expected[:, -1] = True  # the frame
    expected &= ~terrain.land
    np.testing.assert_array_equal(sink_mask(terrain), expected)
    assert not sink_mask(terrain)[4, 3] and terrain.land[4, 3]


def test_bad_neighbourhood_is_an_input_error():
    with pytest.raises(InputError, match="neighbourhood 6 is not supported"):
        build_grid_graph(make_terrain(np.ones((3, 3))), neighbourhood=6)


def test_to_networkx_matches_the_edge_arrays():
    rng = np.random.default_rng(1)
    depth = rng.uniform(1, 30, (8, 9))
    depth[3:5, 3:6] = 0.0
    graph = build_grid_graph(make_terrain(depth, cell_size_m=3.0), neighbourhood=16)
    g = to_networkx(graph)
    assert g.number_of_edges() == graph.edge_count
    assert sum(d["capacity"] for _, _, d in g.edges(data=True)) == pytest.approx(graph.capacity_m2.sum())
    assert g.nodes[(0, 0)]["sink"] and not g.nodes[(2, 2)]["sink"]
    mask = np.zeros(graph.shape, bool)
    mask[:3, :3] = True
    sub = to_networkx(graph, mask)
    assert set(sub.nodes) <= {(r, c) for r in range(3) for c in range(3)}
    assert sub.number_of_edges() == 12 + 8 + 8  # 4-, diagonal and knight's edges of a 3x3 block
    with pytest.raises(InputError, match="mask shape"):
        to_networkx(graph, np.zeros((2, 2), bool))


@st.composite
def random_terrains(draw, unknown_fraction=0.05):
    rows = draw(st.integers(4, 16))
    cols = draw(st.integers(4, 16))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.5, 40.0, (rows, cols))
    depth[ndimage.gaussian_filter(rng.normal(size=(rows, cols)), 1.0) > 0.2] = 0.0
    unknown = rng.random((rows, cols)) < unknown_fraction
    return make_terrain(depth, cell_size_m=draw(st.sampled_from([1.0, 10.0, 400.0])), unknown=unknown)


@settings(max_examples=40, deadline=None)
@given(random_terrains(unknown_fraction=0.0), st.sampled_from([4, 8, 16]))
def test_graph_connectivity_is_four_connectivity_of_water(terrain, neighbourhood):
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    n = graph.node_count
    adj = coo_array((np.ones(graph.edge_count), (graph.tail, graph.head)), shape=(n, n))
    _, graph_labels = connected_components(adj, directed=False)
    wet_labels, count = ndimage.label(~terrain.land)  # 4-connected
    wet = ~terrain.land.ravel()
    pairs = set(zip(graph_labels[wet].tolist(), wet_labels.ravel()[wet].tolist(), strict=True))
    assert len(pairs) == count  # one graph component per water body, and vice versa
    assert len({a for a, _ in pairs}) == count
    assert np.all(graph.capacity_m2 > 0)
    land = terrain.land.ravel()
    assert not np.any(land[graph.tail] | land[graph.head])


@pytest.mark.parametrize("neighbourhood", [4, 8, 16])
def test_edge_grids_and_crossing_capacities_are_the_graphs_edges(neighbourhood):
    """Sliced edge grids and a cut's crossing capacities against the flat edge list (islands, unknown)."""
    from geocage.cage.grid import iter_crossing_capacities, iter_edge_grids

    rng = np.random.default_rng(neighbourhood)
    depth = rng.uniform(-4.0, 30.0, (37, 45))
    depth[depth < 0] = 0.0  # scattered land cells and spits
    unknown = np.zeros(depth.shape, bool)
    unknown[:4, 30:] = True
    terrain = make_terrain(np.where(unknown, np.nan, depth), cell_size_m=10.0, unknown=unknown)
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    window = (3, 34, 2, 41)
    r0, r1, c0, c1 = window
    cols = terrain.shape[1]
    tail_r, tail_c = np.divmod(graph.tail, cols)
    head_r, head_c = np.divmod(graph.head, cols)
    within = (tail_r >= r0) & (tail_r < r1) & (head_r >= r0) & (head_r < r1)
    within &= (np.minimum(tail_c, head_c) >= c0) & (np.maximum(tail_c, head_c) < c1)
    expected = {
        ((tr - r0) * (c1 - c0) + tc - c0, (hr - r0) * (c1 - c0) + hc - c0): cap
        for tr, tc, hr, hc, cap in zip(
            tail_r[within],
            tail_c[within],
            head_r[within],
            head_c[within],
            graph.capacity_m2[within],
            strict=True,
        )
    }
    index = np.arange((r1 - r0) * (c1 - c0)).reshape(r1 - r0, c1 - c0)
    found = {}
    for _, tail, head, capacity in iter_edge_grids(terrain, neighbourhood=neighbourhood, window=window):
        keep = capacity > 0
        found.update(zip(zip(index[tail][keep], index[head][keep], strict=True), capacity[keep], strict=True))
    assert found == expected

    inside = rng.random((r1 - r0, c1 - c0)) < 0.4
    flat = inside.ravel()
    crossing = sorted(cap for (a, b), cap in expected.items() if flat[a] != flat[b])
    got = [
        c
        for caps in iter_crossing_capacities(terrain, inside, neighbourhood=neighbourhood, window=window)
        for c in caps
    ]
    assert sorted(c for c in got if c > 0) == pytest.approx(crossing, rel=1e-12)
    assert len(crossing) > 100
