"""Routing only the pairs an assignment can use gives the same assignment (geocage.fleet.routing)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from geocage.errors import InfeasibleError
from geocage.fleet import assign_transits, assign_vehicles, nearest_transits
from geocage.reach.fields import transit_routes
from geocage.terrain import make_terrain
from tests.conftest import region_terrain


def islands(rows: int = 80, cols: int = 100, seed: int = 1):
    rng = np.random.default_rng(seed)
    z = ndimage.gaussian_filter(rng.normal(size=(rows, cols)), 3.5)
    depth = np.where(z > 0.1, 0.0, 5.0 + 30.0 * rng.random((rows, cols)))
    return make_terrain(depth, cell_size_m=40.0)


def points(terrain, n: int, seed: int, depth_m: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(terrain.water)
    pick = rng.choice(rows.size, size=n, replace=n > rows.size)
    jitter = rng.uniform(0.2, 0.8, size=(n, 2))
    x, y = terrain.transform @ (cols[pick] + jitter[:, 1], rows[pick] + jitter[:, 0])
    return np.column_stack([x, y, np.full(n, depth_m)])


def _check_same(terrain, starts, targets):
    full = transit_routes(terrain, starts, targets, speed_m_s=2.0, allow_unreachable=True, snap_targets=True)
    try:
        expect = assign_vehicles(full.eta_s)
    except InfeasibleError as exc:
        with pytest.raises(InfeasibleError, match=str(exc)[:40]):
            assign_transits(terrain, starts, targets, speed_m_s=2.0, snap_targets=True)
        return None
    routes, got = assign_transits(terrain, starts, targets, speed_m_s=2.0, snap_targets=True)
    np.testing.assert_array_equal(got.station_vehicle, expect.station_vehicle)
    assert got.bottleneck_eta_s == expect.bottleneck_eta_s
    assert got.total_eta_s == expect.total_eta_s
    np.testing.assert_array_equal(got.unused_vehicles, expect.unused_vehicles)
    exact = routes.exact
    np.testing.assert_array_equal(routes.eta_s[exact], full.eta_s[exact])  # routed pairs: the same
    assert np.all(routes.eta_s[~exact] <= full.eta_s[~exact])  # the others: lower bounds...
    assert np.all(routes.eta_s[~exact] > got.bottleneck_eta_s)  # ...above the bottleneck
    for j, v in enumerate(got.station_vehicle):
        np.testing.assert_array_equal(routes.path_xyz_m(v, j), full.path_xyz_m(v, j))
    return exact.mean()


@pytest.mark.parametrize(("n_vehicles", "seed"), [(12, 0), (40, 1), (150, 2), (300, 3)])
def test_same_assignment_as_routing_every_pair(n_vehicles, seed):
    terrain = islands(seed=seed)
    starts = points(terrain, n_vehicles, seed, 0.0)
    targets = points(terrain, 8, seed + 100, 3.0)
    share = _check_same(terrain, starts, targets)
    if share is not None and n_vehicles >= 150:
        assert share < 0.5  # most pairs were never routed


def test_too_few_vehicles_raise_the_same_error():
    terrain = islands(seed=5)
    _check_same(terrain, points(terrain, 3, 5, 0.0), points(terrain, 6, 6, 2.0))


@pytest.mark.slow
def test_kattegat_many_vehicles_same_assignment():
    terrain = region_terrain("kattegat")
    share = _check_same(terrain, points(terrain, 400, 7, 0.0), points(terrain, 6, 8, 5.0))
    assert share is None or share < 0.5


def _check_nearest(terrain, starts, targets):
    """nearest_transits gives argmin of the full ETA matrix (lowest index on ties) and its routes."""
    full = transit_routes(terrain, starts, targets, speed_m_s=2.0, allow_unreachable=True, snap_targets=True)
    routes, got = nearest_transits(terrain, starts, targets, speed_m_s=2.0, snap_targets=True)
    np.testing.assert_array_equal(got, np.argmin(full.eta_s, axis=0))
    cols = np.arange(len(targets))
    np.testing.assert_array_equal(routes.eta_s[got, cols], full.eta_s.min(axis=0))
    exact = routes.exact
    np.testing.assert_array_equal(routes.eta_s[exact], full.eta_s[exact])
    assert np.all(routes.eta_s[~exact] <= full.eta_s[~exact])  # unrouted: lower bounds...
    assert np.all(routes.eta_s[~exact] > full.eta_s.min(axis=0)[np.nonzero(~exact)[1]])  # ...above the best
    for j, v in enumerate(got):
        if np.isfinite(full.eta_s[v, j]):
            np.testing.assert_array_equal(routes.path_xyz_m(v, j), full.path_xyz_m(v, j))
    return exact.mean()


def _bases(terrain, n_bases: int, per_base: int, seed: int) -> np.ndarray:
    """``per_base`` vehicles at each of ``n_bases`` points (the sweep's and sizing's fleets): exact ties."""
    return np.repeat(points(terrain, n_bases, seed, 0.0), per_base, axis=0)


@pytest.mark.parametrize(("n_vehicles", "seed"), [(12, 0), (150, 2), (300, 3)])
def test_nearest_vehicle_as_argmin_of_every_pair(n_vehicles, seed):
    terrain = islands(seed=seed)
    share = _check_nearest(
        terrain, points(terrain, n_vehicles, seed, 0.0), points(terrain, 8, seed + 100, 3.0)
    )
    if n_vehicles >= 150:
        assert share < 0.5


@pytest.mark.parametrize("seed", [4, 9])
def test_vehicles_sharing_a_start_tie_as_the_full_assignment(seed):
    """Many vehicles on one point have equal ETAs: the tie-breaks must be those of the full matrix."""
    terrain = islands(seed=seed)
    starts = _bases(terrain, 7, 20, seed)
    targets = points(terrain, 10, seed + 100, 3.0)
    _check_same(terrain, starts, targets)
    _check_nearest(terrain, starts, targets)


def test_kattegat_bases_same_assignment_and_nearest():
    """A real instance: Kattegat, 25 bases of 8 vehicles each and scattered vehicles, 9 stations."""
    terrain = region_terrain("kattegat")
    starts = np.vstack([_bases(terrain, 25, 8, 11), points(terrain, 60, 12, 0.0)])
    targets = points(terrain, 9, 13, 4.0)
    _check_same(terrain, starts, targets)
    _check_nearest(terrain, starts, targets)


def test_vehicles_at_one_point_get_that_points_routes():
    """Routes are made once per (start point, target): a fleet of bases routes as its bases do."""
    terrain = islands(seed=4)
    bases = points(terrain, 6, 4, 0.0)
    fleet = np.repeat(bases, 5, axis=0)[np.random.default_rng(0).permutation(30)]
    targets = points(terrain, 7, 104, 3.0)
    alone = transit_routes(terrain, bases, targets, speed_m_s=2.0, allow_unreachable=True)
    routes = transit_routes(terrain, fleet, targets, speed_m_s=2.0, allow_unreachable=True)
    base_of = [int(np.flatnonzero((bases == p).all(axis=1))[0]) for p in fleet]
    np.testing.assert_array_equal(routes.eta_s, alone.eta_s[base_of])
    for i, b in enumerate(base_of):
        for j in range(len(targets)):
            if np.isfinite(alone.eta_s[b, j]):
                np.testing.assert_array_equal(routes.path_xyz_m(i, j), alone.path_xyz_m(b, j))
