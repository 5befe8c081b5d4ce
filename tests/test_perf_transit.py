"""The kept transit field gives the paths of a whole-grid Dijkstra (geocage.reach.transit).

Reference: ``geocage.reach.routes._grid_paths`` (today's per-call Dijkstra,
unbounded, predecessor lists walked in Python), forced to run from the
starts or from the targets as the field does.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from geocage.reach import fields as reach
from geocage.reach.kernels import water_graph
from geocage.reach.routes import _grid_paths
from geocage.reach.transit import TransitField, field_for, target_paths
from geocage.terrain import make_terrain
from tests.conftest import region_terrain


def islands(rows: int = 90, cols: int = 120, seed: int = 3):
    """A seabed with islands and a closed lagoon (a second water body)."""
    rng = np.random.default_rng(seed)
    z = ndimage.gaussian_filter(rng.normal(size=(rows, cols)), 4.0)
    depth = np.where(z > 0.08, 0.0, 20.0)
    depth[60:70, 10:20] = 0.0
    depth[63:67, 13:17] = 12.0  # the lagoon
    return make_terrain(depth, cell_size_m=50.0)


def _water_cells(terrain, n: int, seed: int) -> list[tuple[int, int]]:
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(terrain.water)
    pick = rng.choice(rows.size, size=n, replace=False)
    return [(int(r), int(c)) for r, c in zip(rows[pick], cols[pick], strict=True)]


def _reference(graph, n_cols, starts, targets, *, from_starts: bool):
    """_grid_paths forced to one direction (it picks the side with fewer cells)."""
    if from_starts:
        return _grid_paths(graph, n_cols, starts, targets)
    flipped = _grid_paths(graph, n_cols, targets, starts)  # targets as starts
    return [[None if flipped[j][i] is None else flipped[j][i][::-1] for j in range(len(targets))]
            for i in range(len(starts))]  # fmt: skip


def _same(a, b) -> None:
    assert len(a) == len(b)
    for row_a, row_b in zip(a, b, strict=True):
        for p, q in zip(row_a, row_b, strict=True):
            assert (p is None) == (q is None)
            if p is not None:
                np.testing.assert_array_equal(p, q)


def test_field_paths_equal_whole_grid_dijkstra_on_islands():
    terrain = islands()
    g = water_graph(terrain.water)
    n_cols = terrain.shape[1]
    starts = [*_water_cells(terrain, 5, seed=1), (64, 14)]  # one start in the lagoon
    field = TransitField(g, n_cols, starts)
    unreachable = 0
    for seed in range(4):  # several requests on one field: trees grow when targets move away
        targets = _water_cells(terrain, 7, seed=10 + seed)
        got = field.grid_paths(targets)
        _same(got, _reference(g.graph, n_cols, starts, targets, from_starts=True))
        unreachable += sum(p is None for row in got for p in row)
    assert unreachable > 0  # the lagoon's start reaches none of the sea and vice versa


def test_target_side_paths_equal_whole_grid_dijkstra():
    terrain = islands(seed=5)
    g = water_graph(terrain.water)
    starts = _water_cells(terrain, 12, seed=2)
    targets = _water_cells(terrain, 3, seed=4)
    got = target_paths(g, terrain.shape[1], starts, targets)
    _same(got, _reference(g.graph, terrain.shape[1], starts, targets, from_starts=False))


def test_field_is_kept_per_start_set():
    terrain = islands()
    g = water_graph(terrain.water)
    starts = _water_cells(terrain, 3, seed=7)
    assert field_for(g, terrain.shape[1], starts) is field_for(g, terrain.shape[1], list(starts))
    assert field_for(g, terrain.shape[1], starts[:2]) is not field_for(g, terrain.shape[1], starts)


def test_bounded_trees_hold_less_than_the_grid():
    terrain = make_terrain(np.full((200, 200), 15.0), cell_size_m=10.0)
    g = water_graph(terrain.water)
    field = TransitField(g, 200, [(100, 100)])
    field.grid_paths([(100, 110)])
    assert field.nbytes < 0.05 * 12 * terrain.water.size  # a disc of ~20 cells, not the raster


@pytest.mark.slow
def test_kattegat_routes_from_the_field_equal_the_reference():
    terrain = region_terrain("kattegat")
    g = water_graph(terrain.water)
    n_cols = terrain.shape[1]
    starts = _water_cells(terrain, 4, seed=11)
    targets = _water_cells(terrain, 6, seed=12)
    _same(
        TransitField(g, n_cols, starts).grid_paths(targets),
        _reference(g.graph, n_cols, starts, targets, from_starts=True),
    )


def test_transit_routes_use_the_field_and_keep_their_etas():
    terrain = islands()
    starts = _water_cells(terrain, 4, seed=21)
    targets = _water_cells(terrain, 5, seed=22)
    x, y = terrain.transform @ (
        np.array([c + 0.5 for _, c in starts]),
        np.array([r + 0.5 for r, _ in starts]),
    )
    tx, ty = terrain.transform @ (
        np.array([c + 0.5 for _, c in targets]),
        np.array([r + 0.5 for r, _ in targets]),
    )
    s_xyz = np.column_stack([x, y, np.zeros(len(starts))])
    t_xyz = np.column_stack([tx, ty, np.full(len(targets), 2.0)])
    first = reach.transit_routes(terrain, s_xyz, t_xyz, speed_m_s=2.0, allow_unreachable=True)
    again = reach.transit_routes(terrain, s_xyz, t_xyz, speed_m_s=2.0, allow_unreachable=True)
    np.testing.assert_array_equal(first.eta_s, again.eta_s)
    # the ETAs are at least the straight-line 3-D distance and finite where a grid path exists
    straight = np.linalg.norm(s_xyz[:, None, :] - t_xyz[None, :, :], axis=2) / 2.0
    finite = np.isfinite(first.eta_s)
    assert finite.any()
    assert np.all(first.eta_s[finite] >= straight[finite] - 1e-9)
