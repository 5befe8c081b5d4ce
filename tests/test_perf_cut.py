"""The windowed cut is the cut of the whole raster (geocage.cage.cut, geocage.cage.grid).

Reference: :func:`geocage.cage.cut.min_cut` on the whole prebuilt
:func:`geocage.cage.grid.build_grid_graph` with the same sources and inner
cells (the code path that never windows).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from geocage.cage.cut import min_cut, solve_cage, terrain_masks
from geocage.cage.grid import build_grid_graph, iter_grid_edges, problem_window
from geocage.terrain import make_terrain
from tests.conftest import region_terrain


def seabed(size: int = 120, seed: int = 0):
    rng = np.random.default_rng(seed)
    z = ndimage.gaussian_filter(rng.normal(size=(size, size)), size / 30.0)
    z = (z - z.mean()) / z.std()
    depth = np.clip(30.0 + 15.0 * z, 2.0, 60.0)
    depth[z < -1.6] = 0.0  # islands
    return make_terrain(depth, cell_size_m=50.0)


def _disc(terrain, centre, radius):
    rows, cols = np.mgrid[: terrain.shape[0], : terrain.shape[1]]
    return ((rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 < radius**2) & terrain.water


def _reference_inside(terrain, source, outside, neighbourhood):
    masks = terrain_masks(terrain)
    sinks = masks.sinks | (outside & ~terrain.land)
    labels = masks.labels
    basins = np.isin(labels, np.unique(labels[source]))
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    cut = min_cut(graph, source, inner=basins & ~sinks, backend="ortools")
    return cut.inside, cut.cut_value_m2


@pytest.mark.parametrize("neighbourhood", [4, 8, 16])
def test_window_edges_are_the_raster_edges_between_its_cells(neighbourhood):
    terrain = seabed(40, seed=2)
    r0, r1, c0, c1 = 5, 31, 7, 29
    whole = build_grid_graph(terrain, neighbourhood=neighbourhood)
    rows, cols = np.divmod(whole.tail, terrain.shape[1])
    hr, hc = np.divmod(whole.head, terrain.shape[1])
    both = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
    both &= (hr >= r0) & (hr < r1) & (hc >= c0) & (hc < c1)
    expect = {
        ((r - r0) * (c1 - c0) + c - c0, (a - r0) * (c1 - c0) + b - c0): cap
        for r, c, a, b, cap in zip(
            rows[both], cols[both], hr[both], hc[both], whole.capacity_m2[both], strict=True
        )
    }
    got = {}
    for _, tail, head, cap in iter_grid_edges(terrain, neighbourhood=neighbourhood, window=(r0, r1, c0, c1)):
        got.update(zip(zip(tail.tolist(), head.tolist(), strict=True), cap.tolist(), strict=True))
    assert got.keys() == expect.keys()
    assert all(got[k] == expect[k] for k in got)


@pytest.mark.parametrize("neighbourhood", [4, 16])
def test_windowed_cage_equals_the_whole_graph_cut(neighbourhood):
    terrain = seabed()
    source = _disc(terrain, (60, 60), 8)
    # the planner's unmanned cells: water no vehicle reaches in time, far from the disc
    outside = terrain.water & ~_disc(terrain, (60, 60), 30) & ~source
    cage = solve_cage(terrain, source, neighbourhood=neighbourhood, outside=outside, backend="ortools")
    inside, value = _reference_inside(terrain, source, outside, neighbourhood)
    np.testing.assert_array_equal(cage.inside, inside)
    assert cage.cut_value_m2 == pytest.approx(value, rel=1e-12)
    window = problem_window(source | (terrain.water & ~outside), neighbourhood)
    assert (window[1] - window[0]) * (window[3] - window[2]) < 0.5 * terrain.water.size


def test_without_outside_the_window_is_the_water_and_the_cut_the_same():
    terrain = seabed(seed=4)
    source = _disc(terrain, (50, 70), 6)
    cage = solve_cage(terrain, source, neighbourhood=16, backend="ortools")
    inside, value = _reference_inside(terrain, source, np.zeros_like(source), 16)
    np.testing.assert_array_equal(cage.inside, inside)
    assert cage.cut_value_m2 == pytest.approx(value, rel=1e-12)


def test_terrain_masks_are_kept_and_follow_a_changed_terrain():
    terrain = seabed(30)
    first = terrain_masks(terrain)
    assert terrain_masks(terrain) is first
    other = make_terrain(np.where(terrain.land, 0.0, 10.0), cell_size_m=50.0)
    assert terrain_masks(other) is not first


@pytest.mark.slow
def test_kattegat_windowed_cage_equals_the_whole_graph_cut():
    terrain = region_terrain("kattegat")
    x, y = terrain.cell_centres()
    source = ((x - 590_500.0) ** 2 + (y - 6_190_500.0) ** 2 < 4_000.0**2) & terrain.water
    reach = ((x - 590_500.0) ** 2 + (y - 6_190_500.0) ** 2 < 20_000.0**2) & terrain.water
    outside = terrain.water & ~reach & ~source
    cage = solve_cage(terrain, source, neighbourhood=16, outside=outside, backend="ortools")
    inside, value = _reference_inside(terrain, source, outside, 16)
    np.testing.assert_array_equal(cage.inside, inside)
    assert cage.cut_value_m2 == pytest.approx(value, rel=1e-12)
