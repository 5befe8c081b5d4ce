"""Tests of geocage.capture.sphere_points and geocage.capture.sphere: Thomson minima, hole-free radius,
enclosure, shrink, terrain fit.

Geometric claims are checked independently of the code under test: the
covering radius against scipy's SphericalVoronoi, hole-freeness by dense
barycentric samples of the hull faces and by rays from the centre, the
enclosed and capture radii by sampling points in the ball.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import SphericalVoronoi

from geocage.capture import sphere as sp
from geocage.capture import sphere_points as spp
from geocage.errors import InfeasibleError, InputError
from geocage.terrain import make_terrain

# Wikipedia, "Thomson problem": global minima of sum 1/r_ij.
KNOWN_ENERGY = {
    2: 0.500000000, 3: 1.732050808, 4: 3.674234614, 5: 6.474691495, 6: 9.985281374,
    7: 14.452977414, 8: 19.675287861, 9: 25.759986531, 10: 32.716949460, 11: 40.596450510,
    12: 49.165253058, 13: 58.853230612, 14: 69.306363297, 15: 80.670244114, 16: 92.911655302,
    17: 106.050404829, 18: 120.084467447, 19: 135.089467557, 20: 150.881568334,
    21: 167.641622399, 22: 185.287536149, 23: 203.930190663, 24: 223.347074052,
    25: 243.812760299, 26: 265.133326317, 27: 287.302615033, 28: 310.491542358,
    29: 334.634439920, 30: 359.603945904, 31: 385.530838063, 32: 412.261274651,
    72: 2255.001190975, 100: 4448.350634331,
}  # fmt: skip
# Longest Delaunay edge of the Thomson minimum (converged damped runs reach these).
CONVERGED_MAX_EDGE = {4: 1.63299, 5: 1.73205, 6: 1.41421, 10: 1.28167, 12: 1.05146, 20: 1.08444}
# Best known covering radii (degrees), Tarnai & Gáspár / Sloane's tables; 4, 5, 6, 12 are exact.
BEST_COVERING_DEG = {4: 70.5288, 5: 63.4349, 6: 54.7356, 7: 51.0265, 8: 48.1395, 9: 45.8788,
                     10: 42.3078, 12: 37.3774, 20: 29.6231}  # fmt: skip


def sv_covering_deg(u: np.ndarray) -> float:
    """Covering radius from scipy's spherical Voronoi vertices (independent of the code)."""
    vor = SphericalVoronoi(u, radius=1.0, threshold=1e-9)
    cosines = np.clip(vor.vertices @ u.T, -1, 1).max(axis=1)
    return math.degrees(math.acos(cosines.min()))


def planar_face_samples(corners: np.ndarray, m: int = 40) -> np.ndarray:
    """Barycentric samples of planar triangles (f, 3, 3), not projected to the sphere."""
    i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
    keep = i + j <= m
    lam = np.column_stack([i[keep], j[keep], m - i[keep] - j[keep]]) / m
    return np.einsum("pk,fkd->fpd", lam, corners)


def nearest_station_m(points: np.ndarray, stations: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points[..., None, :] - stations, axis=-1).min(axis=-1)


def ray_miss_m(directions: np.ndarray, stations: np.ndarray) -> np.ndarray:
    """Closest approach of each ray {t v, t >= 0} to its nearest station."""
    along = directions @ stations.T
    dist2 = np.einsum("ij,ij->i", stations, stations)[None, :] - np.maximum(along, 0) ** 2
    return np.sqrt(np.maximum(dist2, 0)).min(axis=1)


def random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.normal(size=(n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def inside_hull(points: np.ndarray, stations: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (stations[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    offset = np.einsum("ij,ij->i", normal, a)
    return (points @ normal.T <= offset * (1 + 1e-12)).all(axis=1)


# --------------------------------------------------------------------------- Thomson


@pytest.mark.parametrize("n", [*range(2, 33), 72, 100])
def test_thomson_from_scratch_reaches_known_minimum(n: int) -> None:
    u = spp.solve_thomson(n, use_table=False)
    assert np.allclose(np.linalg.norm(u, axis=1), 1.0)
    assert spp.coulomb_energy(u) == pytest.approx(KNOWN_ENERGY[n], rel=1e-8)


def test_shipped_table_holds_stationary_minima() -> None:
    from geocage.capture.sphere_kernels import coulomb_energy_grad

    for n in range(2, 101):
        u = np.asarray(spp.solve_thomson(n))
        if n in KNOWN_ENERGY:
            assert spp.coulomb_energy(u) == pytest.approx(KNOWN_ENERGY[n], rel=1e-8)
        _, grad = coulomb_energy_grad(u.ravel(), n)
        assert np.abs(grad).max() < 1e-5 * n, n


@pytest.mark.parametrize("n", [40, 57, 64, 88])
def test_shipped_table_matches_a_fresh_search(n: int) -> None:
    fresh = spp.coulomb_energy(spp.solve_thomson(n, use_table=False, seed=1))
    assert spp.coulomb_energy(spp.solve_thomson(n)) <= fresh * (1 + 1e-10)


def test_thomson_is_deterministic_for_a_seed() -> None:
    run = spp._thomson_multistart.__wrapped__
    assert np.array_equal(run(23, 7, 12), run(23, 7, 12))


def test_icosadeltahedral_seed_finds_122() -> None:
    from geocage.capture.sphere_kernels import geodesic_points, polish_thomson

    seed = geodesic_points(2, 2)
    assert len(seed) == 122
    assert polish_thomson(seed)[1] == pytest.approx(6698.374499261, rel=1e-9)


@pytest.mark.parametrize(
    ("n", "edge", "radius"),
    [(4, math.sqrt(8 / 3), 1.060660), (6, math.sqrt(2), 1.224745), (12, 1.0514622, 1.647278)],
)
def test_platonic_solids_and_their_exact_radius(n: int, edge: float, radius: float) -> None:
    u = spp.solve_thomson(n)
    edges = spp.delaunay_edge_lengths(u)
    assert edges.min() == pytest.approx(edge, abs=1e-6) and edges.max() == pytest.approx(edge, abs=1e-6)
    assert spp.cage_radius(u, 1.0) == pytest.approx(radius, abs=1e-6)
    assert spp.cage_radius(u, 1.0, rule="paper") == pytest.approx(radius, abs=1e-6)


# --------------------------------------------------------------------------- damped simulation


@pytest.mark.parametrize("n", [6, 10])
def test_damped_simulation_converges_and_records_edges(n: int) -> None:
    run = spp.simulate_damped(n, seed=3, record=True)
    assert run.converged.all()
    assert run.energy == pytest.approx(KNOWN_ENERGY[n], rel=1e-9)
    assert len(run.max_edge) == run.iterations[0] + 1
    assert (run.max_edge >= run.mean_edge).all() and (run.mean_edge >= run.min_edge).all()
    assert run.max_edge[-1] == pytest.approx(CONVERGED_MAX_EDGE[n], abs=1e-5)


def test_table1_converged_rows() -> None:
    rows = spp.table1(runs=4, seed=0)
    assert [r.auvs for r in rows] == [4, 5, 6, 10, 12, 20]
    for r in rows:
        assert r.damped_converged == 1.0
        assert r.damped_md_mean == pytest.approx(CONVERGED_MAX_EDGE[r.auvs], abs=1e-4)
        assert r.polished_md_mean == pytest.approx(CONVERGED_MAX_EDGE[r.auvs], abs=1e-5)
        assert r.paper_md_mean == spp.PAPER_TABLE1[r.auvs][0]
        assert r.radii_per_rs["thomson/paper"] == pytest.approx(math.sqrt(3) / r.optimum_md)
        assert r.radii_paper()["thomson/paper"] == pytest.approx(0.5 / r.optimum_md)
        assert r.radii_per_rs["covering/exact"] >= r.radii_per_rs["thomson/exact"] - 1e-9
    # The paper's 1.786 (N=5) and 1.349 (N=10) lie above the converged maxima: early stopping.
    assert rows[1].paper_md_mean > rows[1].damped_md_mean + 0.04
    assert rows[3].paper_md_mean > rows[3].damped_md_mean + 0.05


# --------------------------------------------------------------------------- covering radius and rules


@settings(max_examples=25, deadline=None)
@given(st.integers(6, 40), st.integers(0, 2**31))
def test_covering_radius_is_the_largest_voronoi_hole(n: int, seed: int) -> None:
    u = random_unit(np.random.default_rng(seed), n)
    theta = spp.covering_radius_deg(u)
    if theta < 89.0:
        assert theta == pytest.approx(sv_covering_deg(u), abs=1e-7)


def test_obtuse_faces_are_covered_and_do_not_set_the_radius_alone() -> None:
    rng = np.random.default_rng(11)
    u = random_unit(rng, 14)
    faces = spp.sphere_faces(u)
    r_s = 1.0
    radius = spp.cage_radius(u, r_s)
    corners = radius * u[faces]
    samples = planar_face_samples(corners, m=60)
    gap = nearest_station_m(samples.reshape(-1, 3), radius * u)
    assert gap.max() <= r_s * (1 + 1e-9)
    # an obtuse face: its own vertices cover it within less than its circumradius
    a, b, c = (corners[:, k] for k in range(3))
    cosines = np.stack([np.einsum("ij,ij->i", b - a, c - a), np.einsum("ij,ij->i", a - b, c - b),
                        np.einsum("ij,ij->i", a - c, b - c)], axis=1)  # fmt: skip
    obtuse = np.flatnonzero((cosines < 0).any(axis=1))
    assert obtuse.size > 0
    plane_d = spp._k.face_cos_circumradius(u, faces) * radius
    circum = np.sqrt(radius**2 - plane_d**2)
    for f in obtuse:
        own = np.linalg.norm(samples[f][:, None, :] - corners[f][None], axis=2).min(axis=1).max()
        assert own < circum[f] - 1e-6


@settings(max_examples=25, deadline=None)
@given(st.integers(8, 40), st.integers(0, 2**31))
def test_paper_rule_is_hole_free_and_never_beats_exact(n: int, seed: int) -> None:
    u = random_unit(np.random.default_rng(seed), n)
    if spp.covering_radius_deg(u) > 80:
        return
    exact, paper = spp.cage_radius(u, 1.0), spp.cage_radius(u, 1.0, rule="paper")
    assert paper <= exact * (1 + 1e-12)
    faces = spp.sphere_faces(u)
    samples = planar_face_samples(paper * u[faces], m=24).reshape(-1, 3)
    assert nearest_station_m(samples, paper * u).max() <= 1.0 + 1e-9


@pytest.mark.parametrize(("n", "points"), [(4, "thomson"), (12, "thomson"), (20, "thomson"), (20, "covering"),
                                          (33, "covering"), (50, "thomson")])  # fmt: skip
def test_exact_radius_is_the_largest_without_a_hole(n: int, points: str) -> None:
    r_s = 30.0
    cage = sp.capture_sphere(n, r_s, points=points)
    corners = cage.stations_m[cage.faces]
    samples = planar_face_samples(corners, m=30).reshape(-1, 3)
    assert nearest_station_m(samples, cage.stations_m).max() <= r_s * (1 + 1e-9)
    rays = random_unit(np.random.default_rng(n), 20000)
    assert ray_miss_m(rays, cage.stations_m).max() <= r_s * (1 + 1e-9)
    # 0.1 % larger: the ray through the worst circumcentre escapes every ball
    u = cage.unit_points
    cos_f = spp._k.face_cos_circumradius(u, cage.faces)
    worst = int(np.argmin(cos_f))
    a, b, c = u[cage.faces[worst]]
    centre_dir = np.cross(b - a, c - a)
    centre_dir /= np.linalg.norm(centre_dir)
    assert ray_miss_m(centre_dir[None], 1.001 * cage.radius_m * u)[0] > r_s
    # ... and the sphere of radius R itself is NOT covered: the cage surface is the polyhedron
    assert nearest_station_m(cage.radius_m * centre_dir[None], cage.stations_m)[0] > r_s * 1.001


@pytest.mark.parametrize("n", [4, 5, 6, 7, 8, 9, 10, 12, 20])
def test_covering_points_reach_best_known_radius(n: int) -> None:
    u = spp.optimise_covering(n)
    theta = spp.covering_radius_deg(u)
    assert theta == pytest.approx(sv_covering_deg(u), abs=1e-7)
    assert theta <= BEST_COVERING_DEG[n] + 2e-4
    assert theta <= spp.covering_radius_deg(spp.solve_thomson(n)) + 1e-9


def test_covering_table_is_never_worse_than_thomson_and_locally_optimal() -> None:
    for n in range(4, 101):
        assert (
            spp.covering_radius_deg(spp.optimise_covering(n))
            <= spp.covering_radius_deg(spp.solve_thomson(n)) + 1e-9
        )
    for n in (11, 20, 30):
        u = np.asarray(spp.optimise_covering(n))
        again, _, _ = spp._k.slp_covering(u)
        assert spp.covering_radius_deg(again) >= spp.covering_radius_deg(u) - 1e-7


def test_covering_search_from_scratch_n20() -> None:
    u = spp.optimise_covering(20, use_table=False, starts=12, seed=0)
    theta = spp.covering_radius_deg(u)
    assert theta < spp.covering_radius_deg(spp.solve_thomson(20)) - 2.0
    assert theta == pytest.approx(29.6231, abs=0.2)
    assert spp.cage_radius(u, 1.0) > 1.98


# --------------------------------------------------------------------------- enclosure, capture, shrink


@pytest.mark.parametrize("rule", ["exact", "paper", "enclose"])
def test_enclosed_ball_is_inside_hull_or_sensed(rule: str) -> None:
    r_s = 1.0
    cage = sp.capture_sphere(12, r_s, rule=rule)
    rho = cage.enclosed_radius_m
    rng = np.random.default_rng(5)
    pts = random_unit(rng, 40000) * rho * rng.uniform(0, 1, 40000)[:, None] ** (1 / 3)
    shell = random_unit(rng, 20000) * rho
    for x in (pts, shell):
        ok = inside_hull(x, cage.stations_m, cage.faces) | (nearest_station_m(x, cage.stations_m) <= r_s)
        assert ok.all()
    # just beyond, toward a face centre (icosahedron faces are acute): outside both
    u = cage.unit_points
    a, b, c = u[cage.faces[0]]
    v = (a + b + c) / np.linalg.norm(a + b + c)
    x = 1.01 * rho * v[None]
    assert not inside_hull(x, cage.stations_m, cage.faces)[0]
    assert nearest_station_m(x, cage.stations_m)[0] > r_s


def test_enclose_rule_maximises_the_enclosed_radius() -> None:
    c = {rule: sp.capture_sphere(20, 1.0, rule=rule) for rule in spp.RULES}
    assert c["enclose"].enclosed_radius_m == pytest.approx(c["exact"].radius_m)
    for f in np.linspace(0.3, 1.0, 15):
        theta = math.radians(c["exact"].covering_radius_deg)
        r = f * c["exact"].radius_m
        assert (
            spp.enclosed_radius(r, 1.0, c["exact"].covering_radius_deg)
            <= c["enclose"].enclosed_radius_m + 1e-12
        )
        assert r * math.sin(theta) <= 1.0 + 1e-12


@settings(max_examples=15, deadline=None)
@given(st.integers(8, 30), st.integers(0, 2**31))
def test_enclosed_radius_bound_holds_for_any_points(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    u = random_unit(rng, n)
    theta = spp.covering_radius_deg(u)
    if theta > 80:
        return
    radius = spp.cage_radius(u, 1.0) * rng.uniform(0.5, 1.0)
    rho = spp.enclosed_radius(radius, 1.0, theta)
    x = random_unit(rng, 5000) * rho
    ok = inside_hull(x, radius * u, spp.sphere_faces(u)) | (nearest_station_m(x, radius * u) <= 1.0 + 1e-9)
    assert ok.all()


def test_capture_radius_is_sensor_range() -> None:
    r_s = 10.0
    cage = sp.capture_sphere(20, r_s)
    rng = np.random.default_rng(2)
    for scale, covered in ((1.0, True), (1.01, False)):
        stations = scale * r_s * cage.unit_points
        x = random_unit(rng, 30000) * scale * r_s * rng.uniform(0, 1, 30000)[:, None]
        x = np.vstack([x[inside_hull(x, stations, cage.faces)], np.zeros((1, 3))])
        assert bool(nearest_station_m(x, stations).max() <= r_s * (1 + 1e-12)) is covered
    assert cage.capture_radius_m == r_s


def test_shrink_schedule_moves_radially_no_faster_than_the_fleet() -> None:
    cage = sp.capture_sphere(12, 50.0)
    sched = sp.shrink_schedule(cage, fleet_speed_m_s=2.0, step_s=1.0)
    assert sched.time_to_capture_s == pytest.approx((cage.radius_m - 50.0) / 2.0)
    assert sched.radii_m[0] == cage.radius_m and sched.radii_m[-1] == pytest.approx(50.0)
    assert (np.diff(sched.radii_m) <= 0).all()
    theta = math.radians(cage.covering_radius_deg)
    assert (sched.radii_m * math.sin(theta) <= 50.0 * (1 + 1e-12)).all()
    for t0, t1 in zip(sched.times_s[:-1], sched.times_s[1:], strict=True):
        step = np.linalg.norm(sched.positions_m(t1) - sched.positions_m(t0), axis=1)
        assert (step <= 2.0 * (t1 - t0) * (1 + 1e-9)).all()
    assert sched.radius_at(1e9) == pytest.approx(50.0)


def test_capture_timing_margin() -> None:
    cage = sp.capture_sphere(12, 100.0)
    hold = cage.enclosed_radius_m
    ok = sp.check_capture_timing(cage, entity_speed_m_s=1.0, close_after_s=hold - 5, fleet_speed_m_s=2.0)
    late = sp.check_capture_timing(cage, entity_speed_m_s=1.0, close_after_s=hold + 5, fleet_speed_m_s=2.0)
    assert ok.closes_in_time and ok.margin_m == pytest.approx(5.0)
    assert not late.closes_in_time and late.margin_m == pytest.approx(-5.0)
    err = sp.check_capture_timing(cage, entity_speed_m_s=1.0, close_after_s=hold - 5, fleet_speed_m_s=2.0,
                                  position_error_m=6.0)  # fmt: skip
    assert not err.closes_in_time
    assert cage.margin_m == pytest.approx(cage.radius_m - hold)
    assert ok.time_to_capture_s == pytest.approx((cage.radius_m - 100.0) / 2.0)


# --------------------------------------------------------------------------- terrain


def flat_terrain(depth_m: float, cells: int = 60, cell_m: float = 4.0):
    return make_terrain(
        np.full((cells, cells), depth_m), cell_size_m=cell_m, origin_xy_m=(0.0, cells * cell_m)
    )


def water_part_covered(placed: sp.PlacedSphere, cage: sp.CaptureSphere, terrain) -> bool:
    x0, y0, d0 = placed.centre_xyd_m
    samples = planar_face_samples(placed.radius_m * cage.unit_points[cage.faces], m=50).reshape(-1, 3)
    depth = d0 - samples[:, 2]
    seabed = terrain.depth_at(x0 + samples[:, 0], y0 + samples[:, 1])
    wet = (depth > 0) & ~(depth >= seabed)
    rel = placed.stations_xyd_m - np.array([x0, y0, d0])
    rel[:, 2] *= -1
    return bool((nearest_station_m(samples[wet], rel) <= placed.sensor_range_m * (1 + 1e-9)).all())


def test_sphere_in_deep_water_keeps_every_station() -> None:
    terrain = flat_terrain(500.0)
    cage = sp.capture_sphere(12, 40.0)
    placed = sp.place_sphere(cage, (120.0, 120.0, 250.0), terrain)
    assert placed.kept.tolist() == list(range(12)) and placed.dropped == () and placed.samples_checked == 0


def test_surface_closes_the_cage_where_a_station_is_dropped() -> None:
    terrain = flat_terrain(300.0)
    cage = sp.capture_sphere(6, 45.0)
    top = int(np.argmax(cage.unit_points[:, 2]))
    placed = sp.place_sphere(cage, (120.0, 120.0, 8.0), terrain)
    assert [i for i, _ in placed.dropped] == [top] and "above the surface" in placed.dropped[0][1]
    assert placed.samples_checked > 0
    depth = placed.stations_xyd_m[:, 2]
    assert ((depth > 0) & (depth < terrain.depth_at(*placed.stations_xyd_m[:, :2].T))).all()
    assert water_part_covered(placed, cage, terrain)


def test_needed_station_out_of_water_is_infeasible() -> None:
    cage = sp.capture_sphere(6, 45.0)
    with pytest.raises(InfeasibleError, match=r"station \d is [\d.]+ m above the surface"):
        sp.place_sphere(cage, (120.0, 120.0, 40.0), flat_terrain(300.0))
    # one land cell under an equatorial station
    depth = np.full((60, 60), 300.0)
    east = int(np.argmax(cage.unit_points[:, 0]))
    x = 120.0 + cage.stations_m[east, 0]
    depth[:, int(x // 4.0) - 1 : int(x // 4.0) + 3] = 0.0
    terrain = make_terrain(depth, cell_size_m=4.0, origin_xy_m=(0.0, 240.0))
    with pytest.raises(InfeasibleError, match=rf"station {east} is on land"):
        sp.place_sphere(cage, (120.0, 120.0, 150.0), terrain)


def test_place_sphere_input_errors() -> None:
    cage = sp.capture_sphere(6, 45.0)
    with pytest.raises(InputError, match="not in water"):
        sp.place_sphere(cage, (120.0, 120.0, 400.0), flat_terrain(300.0))
    with pytest.raises(InputError, match="leaves holes"):
        sp.place_sphere(cage, (120.0, 120.0, 150.0), flat_terrain(300.0), radius_m=2 * cage.radius_m)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"auv_count": 3, "sensor_range_m": 1.0}, "AUV count 3: need an integer >= 4"),
        ({"auv_count": 6, "sensor_range_m": 0.0}, "sensor range 0.0 m"),
        ({"auv_count": 6, "sensor_range_m": -2.0}, "sensor range -2.0 m"),
        ({"auv_count": 6, "sensor_range_m": 1.0, "rule": "wide"}, "radius rule 'wide'"),
        ({"auv_count": 6, "sensor_range_m": 1.0, "points": "grid"}, "point set 'grid'"),
    ],
)
def test_capture_sphere_rejects_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        sp.capture_sphere(**kwargs)


def test_hemisphere_points_cannot_close() -> None:
    u = random_unit(np.random.default_rng(0), 10)
    u[:, 2] = np.abs(u[:, 2]) + 0.1
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    with pytest.raises(InfeasibleError, match="no radius closes it"):
        spp.cage_radius(u, 1.0)
    with pytest.raises(InputError, match="Thomson method"):
        spp.solve_thomson(5, method="newton")


def test_capture_sphere_fields() -> None:
    cage = sp.capture_sphere(12, 150.0)
    assert cage.stations_m == pytest.approx(cage.radius_m * cage.unit_points)
    assert not cage.stations_m.flags.writeable
    assert cage.energy == pytest.approx(KNOWN_ENERGY[12], rel=1e-9)
    d = cage.to_dict()
    assert len(d["stations"]) == 12 and d["radius_m"] == cage.radius_m


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.sampled_from([8, 12, 20]))
def test_placed_sphere_never_leaks_on_random_seabeds(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:50, 0:50] * 4.0
    depth = np.full((50, 50), rng.uniform(20, 60))
    for _ in range(4):
        cx, cy, w, h = rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(10, 40), rng.uniform(-60, 40)
        depth += h * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * w * w))
    terrain = make_terrain(depth, cell_size_m=4.0, origin_xy_m=(0.0, 200.0))
    cage = sp.capture_sphere(n, rng.uniform(15, 30), rule=str(rng.choice(["exact", "enclose"])))
    x, y = rng.uniform(70, 130, 2)
    seabed = float(terrain.depth_at(x, y)[0])
    if not seabed > 1:
        return
    try:
        placed = sp.place_sphere(cage, (x, y, rng.uniform(0.2, 0.8) * seabed), terrain)
    except InfeasibleError as exc:
        assert "not in water" in str(exc) or "above the surface" in str(exc) or "seabed" in str(exc)
        return
    xyd = placed.stations_xyd_m
    assert ((xyd[:, 2] > 0) & (xyd[:, 2] < terrain.depth_at(xyd[:, 0], xyd[:, 1]))).all()
    assert len(placed.kept) + len(placed.dropped) == n
    assert water_part_covered(placed, cage, terrain)


def test_shrink_in_terrain_checks_every_radius() -> None:
    terrain = flat_terrain(300.0, cells=100)
    cage = sp.capture_sphere(12, 20.0)
    top = int(np.argmax(cage.unit_points[:, 2]))
    result = sp.shrink_in_terrain(cage, (200.0, 200.0, 15.0), terrain, radius_step_m=2.0)
    assert result.radii_m[0] == cage.radius_m and result.radii_m[-1] == pytest.approx(20.0)
    assert (np.diff(result.radii_m) < 0).all() and (np.diff(result.radii_m) >= -2.0 - 1e-9).all()
    # the top station stays above the surface (15 m < capture radius 20 m), the others stay in water
    depth = 15.0 - result.radii_m[:, None] * cage.unit_points[None, :, 2]
    assert np.array_equal(result.in_water, depth > 0)
    assert not result.in_water[:, top].any() and math.isnan(result.join_radius_m[top])
    others = [i for i in range(12) if i != top]
    assert (result.join_radius_m[others] == cage.radius_m).all()


def test_shrink_in_terrain_reports_the_leaking_radius() -> None:
    cage = sp.capture_sphere(6, 45.0)
    with pytest.raises(InfeasibleError, match=r"shrinking to radius 55\.1 m: capture sphere leaks"):
        sp.shrink_in_terrain(cage, (120.0, 120.0, 40.0), flat_terrain(300.0))
