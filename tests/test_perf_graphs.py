"""Graphs built once or in blocks equal the graphs built whole (geocage.reach.kernels)."""

from __future__ import annotations

import numpy as np
import pytest

import geocage.reach.kernels as kernels


def _masks():
    rng = np.random.default_rng(0)
    for shape in ((7, 9), (23, 17), (40, 41)):
        yield rng.random(shape) > 0.3


def _same_graph(a, b) -> None:
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.data, b.data)


@pytest.mark.parametrize("build", [kernels.corner_lattice_graph, kernels.centre_graph])
def test_blocked_assembly_equals_one_block(monkeypatch, build):
    for mask in _masks():
        whole = build(mask)  # one block: every node at once
        monkeypatch.setattr(kernels, "_ASSEMBLE_BLOCK", 7)
        blocked = build(mask)
        monkeypatch.setattr(kernels, "_ASSEMBLE_BLOCK", 1 << 18)
        _same_graph(whole, blocked)
        assert whole.nnz > 0
        # symmetric, as Dijkstra on it assumes
        assert abs(whole - whole.T).max() == 0


def test_lattice_is_kept_per_mask_and_rebuilt_when_it_changes():
    mask = np.ones((30, 30), dtype=bool)
    first = kernels.lattice_graph(mask)
    assert kernels.lattice_graph(mask.copy()) is first  # same bits, another array
    mask[10:20, 10:20] = False
    changed = kernels.lattice_graph(mask)
    assert changed is not first
    _same_graph(changed, kernels.corner_lattice_graph(mask))
    assert changed.nnz < first.nnz


def _off_land_reference(terrain, graph):
    """Every edge tested against the polygons one by one, the graph rebuilt through COO."""
    import shapely
    from scipy import sparse

    csr = sparse.csr_array(graph)
    cols = terrain.shape[1]
    src = np.repeat(np.arange(csr.shape[0]), np.diff(csr.indptr))
    dst = csr.indices.astype(np.int64)

    def centres(flat):
        x, y = terrain.transform @ (flat % cols + 0.5, flat // cols + 0.5)
        return np.column_stack([x, y])

    lines = shapely.linestrings(np.stack([centres(src), centres(dst)], axis=1))
    keep = ~shapely.intersects(terrain.land_polygons, lines)
    return sparse.csr_array((csr.data[keep], (src[keep], dst[keep])), shape=csr.shape)


@pytest.mark.parametrize(("block", "in_place"), [(1 << 20, False), (5, False), (1 << 20, True), (7, True)])
def test_off_land_filter_equals_testing_every_edge(monkeypatch, block, in_place):
    import dataclasses

    from shapely.geometry import Point, box

    import geocage.reach.routes as routes
    from geocage.terrain import make_terrain

    monkeypatch.setattr(routes, "_TEST_BLOCK", block)
    t = make_terrain(np.full((30, 26), 20.0), cell_size_m=100.0, origin_xy_m=(500_000.0, 6_003_000.0))
    # a thin island between cell centres and a round one: both cut hops the raster allows
    thin = box(500_940.0, 6_000_600.0, 500_960.0, 6_002_200.0)
    land = thin.union(Point(501_800.0, 6_001_200.0).buffer(230))
    t = dataclasses.replace(t, land_polygons=land)
    base = kernels.water_graph(t.water).graph
    want = _off_land_reference(t, base)
    given = base.copy() if in_place else base
    got = routes.off_land_graph(t, given, in_place=in_place)
    _same_graph(got, want)
    assert 0 < got.nnz < base.nnz  # the polygons did cut some hops, and not all
    if in_place:
        assert np.shares_memory(got.indices, given.indices)  # the graph's own arrays, compacted
    clear = dataclasses.replace(t, land_polygons=box(0.0, 0.0, 1.0, 1.0))  # far away: nothing is cut
    assert routes.off_land_graph(clear, base) is base


def test_a_released_water_graph_is_rebuilt_the_same_and_a_forgotten_one_anew():
    mask = np.random.default_rng(1).random((25, 31)) > 0.2
    g = kernels.water_graph(mask)
    first = g.graph.copy()
    labels = g.labels.copy()
    assert g.held and g.nbytes > 0
    assert g.release()
    assert not g.held and g.nbytes == 0
    _same_graph(g.graph, first)  # rebuilt on use
    np.testing.assert_array_equal(g.labels, labels)
    assert kernels.water_graph(mask) is g
    derived = kernels.WaterGraph(b"derived", first)
    derived.cache["transit_fields"] = {b"k": derived}  # a field refers back to its graph: a cycle
    g.cache["x"] = (b"key", derived)
    assert kernels.forget_water_graph(mask)
    assert derived.cache == {}  # the cycle is cut: freed now, without the garbage collector
    assert kernels.water_graph(mask) is not g
    assert g.cache == {}  # what was kept with it goes with it
    assert not kernels.forget_water_graph(mask.copy())  # another array: nothing kept for it
    plain = kernels.WaterGraph(b"x", first)  # no builder: cannot be released
    assert not plain.release() and plain.held


def _coast_terrain():
    import dataclasses

    from shapely.geometry import box

    from geocage.terrain import make_terrain

    t = make_terrain(np.full((30, 26), 20.0), cell_size_m=100.0, origin_xy_m=(500_000.0, 6_003_000.0))
    return dataclasses.replace(t, land_polygons=box(500_940.0, 6_000_600.0, 500_960.0, 6_002_200.0))


def test_routing_releases_a_large_base_graph_and_the_fleet_field_stays_the_same(monkeypatch):
    from geocage.reach.fields import fleet_arrival_s
    from geocage.reach.pairs import off_land_water_graph

    t = _coast_terrain()
    starts = np.array([[500_250.0, 6_000_250.0, 0.0]])
    before = fleet_arrival_s(t, starts, speed_m_s=2.0)
    base = kernels.water_graph(t.water)
    monkeypatch.setattr(kernels, "GRAPH_KEEP_BYTES", 0)
    kept = off_land_water_graph(t, kernels.WaterGraph(b"copy", base.graph.copy())).graph  # not in place
    routed = off_land_water_graph(t, base)
    assert routed.held and not base.held  # routes use the off-land graph only
    _same_graph(routed.graph, kept)  # filtered in place: the same graph
    np.testing.assert_array_equal(fleet_arrival_s(t, starts, speed_m_s=2.0), before)  # base rebuilt
    monkeypatch.setattr(kernels, "GRAPH_KEEP_BYTES", 256e6)
    kernels.forget_water_graph(t.water)
    base = kernels.water_graph(t.water)
    off_land_water_graph(t, base)
    assert base.held  # a small graph is kept


def test_a_repeated_entity_field_is_the_same_and_a_copy():
    from geocage.reach.fields import _FIELDS, entity_arrival_s

    t = _coast_terrain()
    _FIELDS.clear()
    first = entity_arrival_s(t, (501_250.0, 6_001_250.0), speed_m_s=1.0)
    assert len(_FIELDS) == 1
    first_copy = first.copy()
    first[:] = -1.0  # a caller that writes into its field does not change the next one
    again = entity_arrival_s(t, (501_250.0, 6_001_250.0), speed_m_s=1.0)
    np.testing.assert_array_equal(again, first_copy)
    other = entity_arrival_s(t, (501_250.0, 6_001_250.0), speed_m_s=2.0)
    np.testing.assert_array_equal(other, first_copy / 2.0)  # open water: the disc, at twice the speed
    assert len(_FIELDS) == 2


def test_water_graph_components_are_the_undirected_ones():
    from scipy.sparse import csgraph

    for mask in _masks():
        g = kernels.WaterGraph(b"m", kernels.centre_graph(mask))
        _, plain = csgraph.connected_components(g.graph, directed=False)
        # the same partition: a label of one numbering determines the other's, both ways
        pairs = np.unique(np.column_stack([g.labels, plain]), axis=0)
        assert len(np.unique(pairs[:, 0])) == len(pairs) == len(np.unique(pairs[:, 1]))
        assert len(pairs) > 1  # the masks have several water bodies (and land nodes alone)
