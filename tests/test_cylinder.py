"""Tests of geocage.capture.cylinder: the capturing cylinder for water shallower than a sphere is wide."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from geocage.capture import cylinder as cy
from geocage.errors import InfeasibleError, InputError
from geocage.terrain import make_terrain, read_terrain

ORIGIN = (500_000.0, 6_003_000.0)
CENTRE = (501_500.0, 6_001_500.0)
KATTEGAT = Path(__file__).resolve().parents[2] / "shared" / "data" / "kattegat_danish_straits"
R_S = 50.0


def sea(depth_m: float = 30.0, island: tuple[float, float, float] | None = None, ridge: bool = False):
    """A 3 km square of flat seabed, 10 m cells; optionally an island (x, y, radius) or a ridge of
    land 30 m wide running east from 20 m off the centre."""
    depth = np.full((300, 300), depth_m)
    rows, cols = np.mgrid[:300, :300]
    x = ORIGIN[0] + (cols + 0.5) * 10.0
    y = ORIGIN[1] - (rows + 0.5) * 10.0
    if island is not None:
        depth[np.hypot(x - island[0], y - island[1]) < island[2]] = 0.0
    if ridge:
        depth[(x > CENTRE[0] + 20.0) & (np.abs(y - CENTRE[1]) < 15.0)] = 0.0
    return make_terrain(depth, cell_size_m=10.0, origin_xy_m=ORIGIN)


def wall_gap_m(cyl, placed, depth_m: float, radius_m: float | None = None, count: int = 20_000) -> float:
    """Largest distance from a random point of the N-gon's wall (flat seabed) to its nearest station,
    less r_s (<= 0: covered). At ``radius_m`` the stations have moved towards the axis."""
    rng = np.random.default_rng(0)
    radius = cyl.radius_m if radius_m is None else radius_m
    n = cyl.auvs
    corner = np.asarray(CENTRE) + radius * cyl.unit_points[:, :2]
    edge = rng.integers(0, n, count)
    t = rng.uniform(0, 1, count)[:, None]
    xy = corner[edge] + t * (corner[(edge + 1) % n] - corner[edge])
    p = np.column_stack([xy, rng.uniform(0, depth_m, count)])
    st = np.column_stack(
        [np.asarray(CENTRE) + radius * cyl.unit_points[placed.kept, :2], cyl.depths_m[placed.kept]]
    )
    return float(
        np.linalg.norm(p[:, None, :] - st[None, :, :], axis=2).min(axis=1).max() - cyl.sensor_range_m
    )


@pytest.mark.parametrize("n", [4, 8, 12])
def test_flat_sea_ring_is_as_wide_as_the_sensors_allow_and_has_no_hole(n):
    """On a flat seabed D deep the chord may be 2 sqrt(r^2 - (D/2)^2) with the stations at D/2."""
    cyl, placed = cy.place_cylinder(sea(30.0), CENTRE, n, R_S)
    best = math.sqrt(R_S**2 - 15.0**2) / math.sin(math.pi / n)
    assert 0.97 * best <= cyl.radius_m <= best
    assert np.allclose(cyl.depths_m, 15.0) and placed.kept.size == n and not placed.dropped
    assert wall_gap_m(cyl, placed, 30.0) <= 1e-9
    for radius in np.linspace(cyl.radius_m, cyl.capture_radius_m, 5):  # the shrink stays closed
        assert wall_gap_m(cyl, placed, 30.0, radius) <= 1e-9
    # a ring 3 % wider than the best has a hole, and the proof finds it
    wide = cy._proven(sea(30.0), CENTRE, cyl.unit_points, 1.03 * best, cyl.depths_m, R_S)
    assert wide is not None
    assert cyl.enclosed_radius_m == pytest.approx(cyl.radius_m * math.cos(math.pi / n))


def test_capture_radius_senses_the_whole_inside():
    cyl, _ = cy.place_cylinder(sea(30.0), CENTRE, 8, R_S)
    assert cyl.capture_radius_m == pytest.approx(math.sqrt(R_S**2 - 15.0**2))
    rng = np.random.default_rng(1)
    rho, phi = cyl.capture_radius_m * np.sqrt(rng.uniform(0, 1, 5000)), rng.uniform(0, 2 * math.pi, 5000)
    p = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), rng.uniform(0, 30.0, 5000)])
    p = p[
        np.all(
            cyl.hull_planes()[:, :2] @ p[:, :2].T + cyl.hull_planes()[:, 3:] * cyl.capture_radius_m <= 0, 0
        )
    ]
    st = np.column_stack([cyl.capture_radius_m * cyl.unit_points[:, :2], cyl.depths_m])
    assert np.linalg.norm(p[:, None, :] - st[None, :, :], axis=2).min(axis=1).max() <= R_S + 1e-9


def test_hull_planes_bound_the_n_gon():
    cyl, _ = cy.place_cylinder(sea(30.0), CENTRE, 6, R_S)
    planes = cyl.hull_planes()
    inside = planes[:, :3] @ np.zeros(3) + planes[:, 3]
    assert np.all(inside < 0)
    for u in cyl.unit_points:  # the vertices lie on the hull
        assert np.max(planes[:, :3] @ u + planes[:, 3]) == pytest.approx(0.0, abs=1e-12)
    mid = 0.5 * (cyl.unit_points[0] + cyl.unit_points[1]) * 1.001
    assert np.max(planes[:, :3] @ mid + planes[:, 3]) > 0


def test_land_across_the_ring_closes_it_and_spares_a_vehicle():
    """A ridge of land along the station at 0 degrees: no vehicle holds there (none could follow
    the shrink over land), the ridge closes the ring, and the capture radius halves."""
    terrain = sea(30.0, ridge=True)
    cyl, placed = cy.place_cylinder(terrain, CENTRE, 12, R_S)
    assert 0 not in placed.kept.tolist() and placed.kept.size < 12
    assert dict(placed.dropped)[0] == "land closes the ring there"
    for radius in (cyl.radius_m, cyl.capture_radius_m):
        assert cy._proven(terrain, CENTRE, cyl.unit_points, radius, cyl.depths_m, R_S, placed.kept) is None
    # without the ridge the same stations leave a hole
    assert cy._proven(sea(30.0), CENTRE, cyl.unit_points, cyl.radius_m, cyl.depths_m, R_S, placed.kept)
    # the cage's trace is the whole N-gon, over the ridge too, not the polygon of the kept stations
    trace = np.asarray(cyl.trace(CENTRE).coords)
    assert len(trace) == 13 and np.allclose(trace[0], (CENTRE[0] + cyl.radius_m, CENTRE[1]))
    gap = max(np.nanmax(cyl.depths_m), 30.0 - np.nanmin(cyl.depths_m))
    assert cyl.capture_radius_m <= 0.5 * math.sqrt(R_S**2 - gap**2) + 1e-9


def test_too_deep_or_bad_input_is_refused_clearly():
    with pytest.raises(InfeasibleError, match="more than 2 r_s"):
        cy.place_cylinder(sea(120.0), CENTRE, 8, R_S)
    with pytest.raises(InputError, match="at least 3"):
        cy.place_cylinder(sea(30.0), CENTRE, 2, R_S)
    with pytest.raises(InputError, match="not in water"):
        cy.place_cylinder(sea(30.0, (CENTRE[0], CENTRE[1], 50.0)), CENTRE, 8, R_S)


def test_kattegat_later_sighting_gets_a_proven_cylinder():
    """Where the pipeline's whole-fleet sphere leaks (kilometres wide in 20-45 m of water)."""
    if not KATTEGAT.exists():
        pytest.skip(f"{KATTEGAT} is missing")
    terrain = read_terrain(KATTEGAT / "bathymetry.tif", KATTEGAT / "land.shp")
    centre = (608_765.6, 6_184_809.9)
    cyl, placed = cy.place_cylinder(terrain, centre, 16, 950.0)
    assert cyl.radius_m > 2_000 and cyl.capture_radius_m > 0
    assert np.all(placed.stations_xyd_m[:, 2] < terrain.depth_at(*placed.stations_xyd_m[:, :2].T))
    for radius in (cyl.radius_m, cyl.capture_radius_m):
        assert cy._proven(terrain, centre, cyl.unit_points, radius, cyl.depths_m, 950.0, placed.kept) is None
