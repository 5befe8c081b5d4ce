"""The capturing cage: N stations on a sphere whose sensor balls leave no hole.

Pipeline (the paper's Algorithm 3, made exact): put N points on the unit
sphere (:func:`solve_thomson`, or :func:`optimise_covering`), take their
spherical Delaunay triangulation (:func:`sphere_faces`, the convex hull), scale
to the largest radius that leaves no hole (:func:`cage_radius`), then fit the
sphere into the terrain (:func:`place_sphere`), check it closes in time
(:func:`check_capture_timing`) and shrink it onto the entity
(:func:`shrink_schedule`). :func:`capture_sphere` does the open-water part in
one call; :func:`table1` re-computes the paper's Table I.

Notes
-----
Stations ``p_i = R u_i`` (|u_i| = 1), sensor balls of radius ``r_s``, hull
``H`` of the stations, ``θ`` the covering radius of the u_i: the largest
angle from any direction to its nearest u_i.

*Covering radius = largest face circumradius.* The Voronoi vertices of the
u_i are the circumcentres of the Delaunay (hull) faces and, by the empty-cap
property, lie at angle ``θ_f`` (the face's circumradius) from their nearest
u_i; the distance to the nearest site is largest at a Voronoi vertex. So
``θ = max_f θ_f``, obtuse faces included: an obtuse face's circumcentre lies
in a neighbouring face but is still a Voronoi vertex. ``cos θ_f`` is the
distance of the face's plane from the centre.

*Exact rule* ``R sin θ <= r_s``. The ray from the centre in direction ``v``
passes station ``p`` at closest distance ``R sin∠(v, p)``; so every ray meets
a ball exactly when ``R sin θ <= r_s`` (the ray through the worst circumcentre
is the last to close). The same condition covers the whole hull surface: a
face, scaled by R, has planar circumradius ``R sin θ_f``; its three vertex
balls cover it when acute, and when obtuse its farthest point from the
vertices lies on the long edge or an edge midpoint, at most half the long
edge. Conversely a bare spot on ∂H lets the ray through it escape. Any path
of the entity from inside H to outside meets ∂H (H is convex and compact),
hence a ball: the cage is hole-free. The rule does **not** cover the sphere
of radius R (its points above a face are ``2R sin(θ/2) > R sin θ`` from the
vertices); the cage surface is the polyhedron, not the sphere.

*Paper rule* ``l_max R = √3 r_s``: an acute triangle with longest side l has
circumradius ``l / (2 sin L) <= l/√3`` (largest angle 60° <= L <= 90°) and an
obtuse one is covered within half its long side, so the paper's rule is
hole-free too and never larger than the exact radius.

*Enclosed radius.* Each direction v has a station at angle ``α <= θ``; the
ray meets that ball on ``[R cos α - w, R cos α + w]``, ``w = sqrt(r_s² - R²
sin² α)``, and before it the ray is inside the insphere (radius R cos θ) of
H. Hence the ball of radius ``ρ(R) = R cos θ + sqrt(r_s² - R² sin² θ)`` lies
in H ∪ balls: every point of it the entity could occupy unseen is enclosed.
This bound is tight when the worst face is acute. A contaminated ball of
radius ρ <= ρ(R) is caged; at the exact radius ρ = R cos θ only. ρ(R) is
largest at ``R = r_s cot θ`` (rule ``"enclose"``), where it equals
``r_s / sin θ``, the exact radius itself.

*Shrink.* Stations move radially, ``R(t)`` non-increasing, so ``R(t) sin θ <=
r_s`` keeps every ∂H(t) covered. The entity's gauge ``λ(t) = |e(t)|_H1 /
R(t)`` (H1 the unit hull) is continuous; to get out it must reach λ = 1,
i.e. stand on ∂H(t), inside a ball: whatever its speed, it is sensed. H(t)
lies inside the balls once ``R <= r_s``: along any ray from the centre the
squared distance to the station covering the ray's exit point is convex in
the distance from the centre, so it is at most max(R², r_s²). The centre,
at distance R from every station, is the last point covered; the capture
radius is ``r_s`` and the time to capture ``(R0 - r_s) / v_fleet``.

References: Özkahraman & Ögren, Underwater Caging and Capture for
Autonomous Underwater Vehicles (Algorithm 3, Table I); Wales & Ulker 2006
(Thomson minima); Tarnai & Gáspár 1991 (spherical coverings).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geocage import _sphere_kernels as _k
from geocage.errors import InfeasibleError, InputError
from geocage.terrain import Terrain

__all__ = [
    "PAPER_SENSOR_RANGE",
    "PAPER_TABLE1",
    "POINT_SETS",
    "RULES",
    "CaptureSphere",
    "CaptureTiming",
    "DampedRun",
    "PlacedSphere",
    "ShrinkSchedule",
    "Table1Row",
    "TerrainShrink",
    "build_point_table",
    "cage_radius",
    "capture_sphere",
    "check_capture_timing",
    "coulomb_energy",
    "covering_radius_deg",
    "delaunay_edge_lengths",
    "enclosed_radius",
    "optimise_covering",
    "place_sphere",
    "shrink_in_terrain",
    "shrink_schedule",
    "simulate_damped",
    "solve_thomson",
    "sphere_faces",
    "table1",
]

logger = logging.getLogger(__name__)

POINT_SETS = ("thomson", "covering", "damped")
RULES = ("exact", "paper", "enclose")
#: r_s of the paper's Table I experiments (unit sphere).
PAPER_SENSOR_RANGE = 0.5 / math.sqrt(3.0)
#: Table I of the paper: N -> (MD mean, MD std, Platonic-solid edge or None).
PAPER_TABLE1: dict[int, tuple[float, float, float | None]] = {
    4: (1.633, 0.007, 1.633),
    5: (1.786, 0.061, None),
    6: (1.418, 0.057, 1.414),
    10: (1.349, 0.066, None),
    12: (1.058, 0.002, 1.051),
    20: (1.079, 0.017, None),
}
TABLE_PATH = Path(__file__).with_name("data") / "sphere_points.npz"
_HITS_TO_STOP = 3


# --------------------------------------------------------------------------- points


def _check_count(n: object, minimum: int, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < minimum:
        msg = f"{what} {n!r}: need an integer >= {minimum}"
        raise InputError(msg)
    return int(n)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@functools.lru_cache(maxsize=1)
def _table() -> dict[str, np.ndarray]:
    return _k.load_point_table(TABLE_PATH)


def _table_points(kind: str, n: int) -> np.ndarray | None:
    pts = _table().get(f"{kind}_{n:03d}")
    return None if pts is None else _k.normalise(pts.astype(float))


def _symmetric_seeds(n: int) -> list[np.ndarray]:
    """Icosadeltahedral seeds for N = 10T + 2, then the Fibonacci spiral."""
    seeds = []
    if (n - 2) % 10 == 0 and n >= 12:
        t = (n - 2) // 10
        for h in range(1, math.isqrt(t) + 1):
            for k in range(h + 1):
                if h * h + h * k + k * k == t:
                    seeds.append(_k.geodesic_points(h, k))
    seeds.append(_k.fibonacci_points(n))
    return seeds


@functools.lru_cache(maxsize=256)
def _thomson_multistart(n: int, seed: int, starts: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    seeds = _symmetric_seeds(n)
    best_u, best_e, hits = None, math.inf, 0
    for i in range(max(starts, len(seeds))):
        x0 = seeds[i] if i < len(seeds) else rng.normal(size=(n, 3))
        u, e, _ = _k.polish_thomson(x0)
        if e < best_e * (1.0 - 1e-10):
            best_u, best_e, hits = u, e, 1
        elif e <= best_e * (1.0 + 1e-10):
            hits += 1
        if hits >= _HITS_TO_STOP and i + 1 >= len(seeds):
            break
    return _frozen(_k.canonical(best_u))


def solve_thomson(
    n: int, *, seed: int = 0, method: str = "polish", starts: int | None = None, use_table: bool = True
) -> np.ndarray:
    """Place ``n`` unit charges at (the best known) minimum of the Coulomb energy.

    Parameters
    ----------
    n : int
        Number of points, >= 2.
    seed : int
        Seed of the random starts; the result is deterministic for a seed.
    method : {"polish", "damped"}
        ``"polish"``: multi-start L-BFGS on unnormalised vectors with the
        analytic gradient, from icosadeltahedral seeds (N = 10T+2), the
        Fibonacci spiral and random starts, stopping once the best energy has
        been reached from 3 starts (or after ``starts``). ``"damped"``: the
        paper's damped particle simulation, ``starts`` runs (default 1),
        lowest energy kept, no polish.
    starts : int, optional
        Largest number of starts (default ``16 + n // 10``).
    use_table : bool
        Return the shipped minimum for ``n <= 100`` (``geocage/data``), which
        the tests re-derive; ``seed`` then has no effect.

    Returns
    -------
    ndarray, shape (n, 3)
        Unit vectors (read-only) in a canonical orientation: point 0 at the
        north pole, its nearest neighbour at longitude 0, then ordered from
        the top down.
    """
    n = _check_count(n, 2, "point count")
    if method == "damped":
        return simulate_damped(n, seed=seed, runs=starts or 1).points
    if method != "polish":
        msg = f"Thomson method {method!r}; use 'polish' or 'damped'"
        raise InputError(msg)
    if use_table and (pts := _table_points("thomson", n)) is not None:
        return _frozen(_k.canonical(pts))
    return _thomson_multistart(n, int(seed), int(starts or 16 + n // 10))


@dataclass(frozen=True, slots=True, eq=False)
class DampedRun:
    """Result of the paper's damped charge simulation (the best of ``runs``).

    ``max_edge``, ``mean_edge``, ``min_edge`` hold the Delaunay edge lengths
    after every iteration of the best run (empty unless ``record``).
    ``final_max_edge`` and ``final_points`` hold every run's longest edge
    and final points, for Table I.
    """

    points: np.ndarray
    energy: float
    iterations: np.ndarray
    converged: np.ndarray
    final_max_edge: np.ndarray
    final_points: np.ndarray
    max_edge: np.ndarray = field(default_factory=lambda: np.empty(0))
    mean_edge: np.ndarray = field(default_factory=lambda: np.empty(0))
    min_edge: np.ndarray = field(default_factory=lambda: np.empty(0))


def simulate_damped(
    n: int,
    *,
    seed: int = 0,
    runs: int = 1,
    damping: float = 0.2,
    tol: float = 1e-6,
    max_iter: int = 5000,
    record: bool = False,
) -> DampedRun:
    """Simulate damped charges on the unit sphere until equilibrium (paper, Algorithm 3).

    Random starts (normal vectors, normalised) move under the tangential
    Coulomb forces with velocity damping ``damping`` per step; the step is
    ``1.6 / sqrt(0.21 n^1.5)``, about the heavy-ball optimum for the stiffest
    mode of the Thomson Hessian (its largest eigenvalue grows as 0.21 n^1.5).
    A run stops when every tangential force is below ``tol``. ``runs`` are
    simulated together; the lowest final energy is returned. With ``record``
    the Delaunay edge statistics of that run are kept for every iteration
    (it is re-run alone).
    """
    n = _check_count(n, 2, "point count")
    runs = _check_count(runs, 1, "run count")
    dt = 1.6 / math.sqrt(0.21 * n**1.5)
    opts = {"dt": dt, "damping": damping, "tol": tol, "max_iter": max_iter, "max_step": 0.3 / math.sqrt(n)}
    u0 = np.random.default_rng(seed).normal(size=(runs, n, 3))
    u, iters, conv, _ = _k.damped_batch(u0, **opts)
    energies = np.array([_k.coulomb_energy(x) for x in u])
    best = int(np.argmin(energies))
    final_max = np.array([delaunay_edge_lengths(x).max() for x in u]) if n >= 4 else np.full(runs, np.nan)
    hist: dict[str, np.ndarray] = {}
    if record and n >= 4:
        _, _, _, frames = _k.damped_batch(u0[best : best + 1], history=True, **opts)
        lengths = [delaunay_edge_lengths(f) for f in frames]
        hist = {
            "max_edge": np.array([x.max() for x in lengths]),
            "mean_edge": np.array([x.mean() for x in lengths]),
            "min_edge": np.array([x.min() for x in lengths]),
        }
    return DampedRun(_frozen(u[best]), float(energies[best]), iters, conv, final_max, _frozen(u), **hist)


def _covering_from(base: np.ndarray, seed: int, starts: int) -> np.ndarray:
    best_u, best_c, _ = _k.slp_covering(base)
    rng = np.random.default_rng(seed)
    for i in range(starts - 1):
        scale = (0.2, 0.4, 0.7, 1.0)[i % 4] / math.sqrt(len(base))
        u, c, _ = _k.slp_covering(base + rng.normal(scale=scale, size=base.shape))
        if c > best_c + 1e-14:
            best_u, best_c = u, c
    return _frozen(_k.canonical(best_u))


@functools.lru_cache(maxsize=128)
def _covering_multistart(n: int, seed: int, starts: int, use_table: bool) -> np.ndarray:
    return _covering_from(np.asarray(solve_thomson(n, seed=seed, use_table=use_table)), seed, starts)


def optimise_covering(
    n: int, *, seed: int = 0, starts: int | None = None, use_table: bool = True
) -> np.ndarray:
    """Place ``n >= 4`` points to minimise the covering radius (the largest hole).

    The hole-free radius ``r_s / sin θ`` depends on the covering radius θ
    only, and Thomson points do not minimise it (N = 20: 32.89° against
    29.62°). From the Thomson minimum and perturbations of it (scales 0.2 to
    1 over sqrt(n)), a sequential LP with a trust region maximises the
    smallest ``cos θ_f`` over the hull faces, re-triangulating after every
    step; the best of ``starts`` (default 12, 6 above N = 40, 3 above 100)
    wins. Never worse than Thomson. ``use_table`` returns the shipped best
    configuration for ``n <= 100``.
    """
    n = _check_count(n, 4, "point count")
    if use_table and (pts := _table_points("covering", n)) is not None:
        return _frozen(_k.canonical(pts))
    default = 12 if n <= 40 else 6 if n <= 100 else 3
    return _covering_multistart(n, int(seed), int(starts or default), use_table)


def coulomb_energy(points: np.ndarray) -> float:
    """Coulomb energy ``sum_{i<j} 1 / |u_i - u_j|`` of unit vectors."""
    return _k.coulomb_energy(np.asarray(points, dtype=float))


def sphere_faces(points: np.ndarray) -> np.ndarray:
    """Spherical Delaunay triangles = convex hull facets, (f, 3) indices, outward order."""
    return _k.outward_faces(np.asarray(points, dtype=float))


def delaunay_edge_lengths(points: np.ndarray, faces: np.ndarray | None = None) -> np.ndarray:
    """Chord lengths of the Delaunay edges (the paper's inter-agent distances)."""
    u = np.asarray(points, dtype=float)
    e = _k.face_edges(sphere_faces(u) if faces is None else faces)
    return np.linalg.norm(u[e[:, 0]] - u[e[:, 1]], axis=1)


def _covering_radius_rad(u: np.ndarray, faces: np.ndarray) -> float:
    return math.acos(float(np.clip(_k.face_cos_circumradius(u, faces).min(), -1.0, 1.0)))


def covering_radius_deg(points: np.ndarray, faces: np.ndarray | None = None) -> float:
    """Covering radius (degrees): the largest angle from a direction to its nearest point."""
    u = np.asarray(points, dtype=float)
    return math.degrees(_covering_radius_rad(u, sphere_faces(u) if faces is None else faces))


# --------------------------------------------------------------------------- radius


def cage_radius(
    points: np.ndarray, sensor_range_m: float, *, rule: str = "exact", faces: np.ndarray | None = None
) -> float:
    """Radius (m) at which the stations ``R u_i`` leave no hole.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Unit vectors, not all in one hemisphere.
    sensor_range_m : float
        r_s, the radius of each sensor ball.
    rule : {"exact", "paper", "enclose"}
        ``"exact"``: the largest hole-free radius ``r_s / sin θ``.
        ``"paper"``: ``√3 r_s / l_max`` (Algorithm 3). ``"enclose"``:
        ``r_s cot θ``, the radius that cages the largest contaminated ball
        (of radius ``r_s / sin θ``), see the module notes.
    """
    if not sensor_range_m > 0:
        msg = f"sensor range {sensor_range_m} m must be > 0"
        raise InputError(msg)
    u = np.asarray(points, dtype=float)
    faces = sphere_faces(u) if faces is None else faces
    theta = _covering_radius_rad(u, faces)
    if theta >= math.pi / 2:
        msg = f"the {len(u)} points leave a hole of {math.degrees(theta):.1f}° >= 90°; no radius closes it"
        raise InfeasibleError(msg)
    if rule == "exact":
        return sensor_range_m / math.sin(theta)
    if rule == "paper":
        return math.sqrt(3.0) * sensor_range_m / float(delaunay_edge_lengths(u, faces).max())
    if rule == "enclose":
        return sensor_range_m / math.tan(theta)
    msg = f"radius rule {rule!r}; use one of {RULES}"
    raise InputError(msg)


def enclosed_radius(radius_m: float, sensor_range_m: float, covering_radius_deg: float) -> float:
    """Radius (m) of the largest centred ball the cage holds: ``R cos θ + sqrt(r_s² − R² sin² θ)``.

    Every point of that ball is inside the hull or inside a sensor ball, so a
    contaminated set within it cannot leave unseen (module notes). Requires
    ``R sin θ <= r_s``.
    """
    t = math.radians(covering_radius_deg)
    slack = sensor_range_m**2 - (radius_m * math.sin(t)) ** 2
    if slack < -1e-9 * sensor_range_m**2:
        msg = f"radius {radius_m} m leaves holes for r_s {sensor_range_m} m at θ {covering_radius_deg}°"
        raise InfeasibleError(msg)
    return radius_m * math.cos(t) + math.sqrt(max(slack, 0.0))


# --------------------------------------------------------------------------- capture sphere


@dataclass(frozen=True, slots=True, eq=False)
class CaptureSphere:
    """A capturing cage in open water, relative to its centre.

    Attributes
    ----------
    auvs : int
    sensor_range_m : float
        r_s.
    points, rule : str
        Point set (:data:`POINT_SETS`) and radius rule (:data:`RULES`).
    radius_m : float
        Station radius R.
    energy : float
        Coulomb energy of ``unit_points``.
    max_edge_unit : float
        Longest Delaunay edge on the unit sphere.
    covering_radius_deg : float
        θ, the largest face circumradius (degrees).
    unit_points : ndarray (n, 3)
    stations_m : ndarray (n, 3)
        ``radius_m * unit_points``: x east, y north, z **up**, metres from
        the centre (depth of a station = centre depth − z).
    faces : ndarray (f, 3)
        Delaunay triangles (indices into the stations, outward order).
    enclosed_radius_m : float
        Largest contaminated radius the cage holds (:func:`enclosed_radius`).
    capture_radius_m : float
        Radius at which the shrinking cage has swept its inside (``r_s``,
        or R if smaller).
    """

    auvs: int
    sensor_range_m: float
    points: str
    rule: str
    radius_m: float
    energy: float
    max_edge_unit: float
    covering_radius_deg: float
    unit_points: np.ndarray
    stations_m: np.ndarray
    faces: np.ndarray
    enclosed_radius_m: float
    capture_radius_m: float

    def __post_init__(self) -> None:
        shape = (self.auvs, 3)
        if self.unit_points.shape != shape or self.stations_m.shape != shape:
            msg = f"capture sphere of {self.auvs} AUVs needs ({self.auvs}, 3) points"
            raise InputError(msg)
        if not (self.radius_m > 0 and self.sensor_range_m > 0):
            msg = f"capture sphere radius {self.radius_m} m and range {self.sensor_range_m} m must be > 0"
            raise InputError(msg)

    @property
    def margin_m(self) -> float:
        """``radius_m − enclosed_radius_m``: the slack to add to the entity's reach."""
        return self.radius_m - self.enclosed_radius_m

    def to_dict(self) -> dict[str, object]:
        """The JSON object of ``geocage sphere --json`` (CONTRACT.md)."""
        return {
            "auvs": self.auvs,
            "sensor_range_m": self.sensor_range_m,
            "points": self.points,
            "rule": self.rule,
            "radius_m": self.radius_m,
            "energy": self.energy,
            "max_edge_unit": self.max_edge_unit,
            "covering_radius_deg": self.covering_radius_deg,
            "enclosed_radius_m": self.enclosed_radius_m,
            "capture_radius_m": self.capture_radius_m,
            "stations": self.stations_m.tolist(),
        }


def unit_points_for(auv_count: int, points: str, *, seed: int = 0) -> np.ndarray:
    """Unit vectors of a point set: ``"thomson"``, ``"covering"`` or ``"damped"`` (one paper run)."""
    if points == "thomson":
        return solve_thomson(auv_count, seed=seed)
    if points == "covering":
        return optimise_covering(auv_count, seed=seed)
    if points == "damped":
        return solve_thomson(auv_count, seed=seed, method="damped")
    msg = f"point set {points!r}; use one of {POINT_SETS}"
    raise InputError(msg)


def capture_sphere(
    auv_count: int, sensor_range_m: float, *, points: str = "thomson", rule: str = "exact", seed: int = 0
) -> CaptureSphere:
    """Stations of a hole-free spherical cage of ``auv_count`` vehicles in open water.

    Parameters
    ----------
    auv_count : int
        N >= 4 (fewer points cannot surround the centre).
    sensor_range_m : float
        r_s > 0, radius of each sensor ball.
    points : {"thomson", "covering", "damped"}
        Thomson minimum, minimal covering radius, or one run of the paper's
        damped simulation.
    rule : {"exact", "paper", "enclose"}
        See :func:`cage_radius`.
    seed : int
        Seed of random starts (N > 100, or ``points="damped"``).

    Raises
    ------
    InputError
        N < 4, r_s <= 0, unknown point set or rule.

    Examples
    --------
    >>> round(capture_sphere(6, 1.0).radius_m, 6)
    1.224745
    """
    n = _check_count(auv_count, 4, "AUV count")
    real = isinstance(sensor_range_m, (int, float)) and not isinstance(sensor_range_m, bool)
    if not (real and math.isfinite(sensor_range_m) and sensor_range_m > 0):
        msg = f"sensor range {sensor_range_m!r} m: give a positive number of metres"
        raise InputError(msg)
    if rule not in RULES:
        msg = f"radius rule {rule!r}; use one of {RULES}"
        raise InputError(msg)
    u = np.asarray(unit_points_for(n, points, seed=seed), dtype=float)
    faces = sphere_faces(u)
    radius = cage_radius(u, sensor_range_m, rule=rule, faces=faces)
    theta_deg = covering_radius_deg(u, faces)
    sphere = CaptureSphere(
        auvs=n,
        sensor_range_m=float(sensor_range_m),
        points=points,
        rule=rule,
        radius_m=radius,
        energy=coulomb_energy(u),
        max_edge_unit=float(delaunay_edge_lengths(u, faces).max()),
        covering_radius_deg=theta_deg,
        unit_points=_frozen(u),
        stations_m=_frozen(radius * u),
        faces=_frozen(faces),
        enclosed_radius_m=enclosed_radius(radius, sensor_range_m, theta_deg),
        capture_radius_m=min(radius, float(sensor_range_m)),
    )
    logger.info(
        "capture sphere: %d AUVs, r_s %.1f m, %s points, %s rule -> R %.1f m (holds %.1f m, θ %.2f°)",
        n, sensor_range_m, points, rule, radius, sphere.enclosed_radius_m, theta_deg,
    )  # fmt: skip
    return sphere


# --------------------------------------------------------------------------- timing and shrink


@dataclass(frozen=True, slots=True)
class CaptureTiming:
    """Whether the sphere closes before the entity can reach its holes.

    ``contaminated_radius_m = entity_speed_m_s * close_after_s``; the cage
    closes in time when ``contaminated_radius_m + position_error_m <=
    enclosed_radius_m``, i.e. ``v_e Δt + margin <= R`` with ``margin =
    sphere.margin_m + position_error_m``. ``margin_m`` is what is left over
    (negative: too late).
    """

    contaminated_radius_m: float
    enclosed_radius_m: float
    radius_m: float
    margin_m: float
    closes_in_time: bool
    capture_radius_m: float
    time_to_capture_s: float


def check_capture_timing(
    sphere: CaptureSphere,
    *,
    entity_speed_m_s: float,
    close_after_s: float,
    fleet_speed_m_s: float,
    position_error_m: float = 0.0,
) -> CaptureTiming:
    """Check the cage holds the contaminated ball when it closes, and time the shrink.

    Parameters
    ----------
    sphere : CaptureSphere
    entity_speed_m_s : float
        Entity's top speed.
    close_after_s : float
        ``t_close − t_sighting``: the last vehicle's arrival after the sighting.
    fleet_speed_m_s : float
        Radial shrink speed of the vehicles.
    position_error_m : float
        Extra slack for station-keeping and sighting error.
    """
    for name, value in (("entity speed", entity_speed_m_s), ("fleet speed", fleet_speed_m_s)):
        if not value > 0:
            msg = f"{name} {value} m/s must be > 0"
            raise InputError(msg)
    if close_after_s < 0 or position_error_m < 0:
        msg = f"close_after_s {close_after_s} and position_error_m {position_error_m} must be >= 0"
        raise InputError(msg)
    reach = entity_speed_m_s * close_after_s
    margin = sphere.enclosed_radius_m - reach - position_error_m
    ttc = max(sphere.radius_m - sphere.capture_radius_m, 0.0) / fleet_speed_m_s
    return CaptureTiming(
        reach, sphere.enclosed_radius_m, sphere.radius_m, margin, margin >= 0, sphere.capture_radius_m, ttc
    )


@dataclass(frozen=True, slots=True, eq=False)
class ShrinkSchedule:
    """Radius against time after the cage closes; ``positions_m(t)`` gives the stations."""

    times_s: np.ndarray
    radii_m: np.ndarray
    capture_radius_m: float
    time_to_capture_s: float
    unit_points: np.ndarray

    def radius_at(self, t_s: float) -> float:
        """Station radius (m) ``t_s`` seconds after closing (constant after capture)."""
        return float(np.interp(t_s, self.times_s, self.radii_m))

    def positions_m(self, t_s: float) -> np.ndarray:
        """Station positions (n, 3), metres from the centre, z up, at ``t_s``."""
        return self.radius_at(t_s) * self.unit_points


def shrink_schedule(
    sphere: CaptureSphere, *, fleet_speed_m_s: float, step_s: float | None = None
) -> ShrinkSchedule:
    """Shrink the sphere radially at fleet speed from ``radius_m`` to the capture radius.

    ``R(t) = R0 − v t`` keeps ``R sin θ <= r_s`` (holes only close as R falls),
    every vehicle moves radially at exactly ``v``, and the entity stays inside
    the shrinking hull unseen or is sensed (module notes). Capture at
    ``R = r_s``, after ``(R0 − r_s) / v``.
    """
    if not fleet_speed_m_s > 0:
        msg = f"fleet speed {fleet_speed_m_s} m/s must be > 0"
        raise InputError(msg)
    r0, r_cap = sphere.radius_m, sphere.capture_radius_m
    ttc = max(r0 - r_cap, 0.0) / fleet_speed_m_s
    count = 2 if step_s is None or ttc == 0 else max(2, math.ceil(ttc / step_s) + 1)
    times = np.linspace(0.0, ttc, count)
    radii = np.maximum(r0 - fleet_speed_m_s * times, r_cap)
    return ShrinkSchedule(_frozen(times), _frozen(radii), r_cap, ttc, sphere.unit_points)


# --------------------------------------------------------------------------- terrain


@dataclass(frozen=True, slots=True, eq=False)
class PlacedSphere:
    """A capture sphere fitted into the terrain: only stations in water are kept.

    ``stations_xyd_m`` are (x_m, y_m, depth_m) in the terrain's work CRS of
    the kept stations, ``kept`` their indices in the sphere's points and
    ``dropped`` the (index, reason) of the others, which the surface, the
    seabed and the land replace.
    """

    centre_xyd_m: tuple[float, float, float]
    radius_m: float
    sensor_range_m: float
    kept: np.ndarray
    stations_xyd_m: np.ndarray
    dropped: tuple[tuple[int, str], ...]
    samples_checked: int
    spacing_m: float


def place_sphere(
    sphere: CaptureSphere,
    centre_xyd_m: tuple[float, float, float],
    terrain: Terrain,
    *,
    radius_m: float | None = None,
    spacing_m: float | None = None,
) -> PlacedSphere:
    """Fit ``sphere`` around ``centre_xyd_m`` (x_m, y_m, depth_m): keep the stations in water.

    A station is in water when ``0 < depth < terrain.depth_at(x, y)``. The
    others are dropped, which is safe only where the surface, seabed and land
    close the cage: the entity moves in water, so only the water part of the
    hull's surface must lie within r_s of a kept station. A face whose three
    vertices are kept is covered exactly (module notes); every other face is
    sampled on a barycentric grid and each node that could be within the
    sampling bound δ of water (depth > −δ and above seabed + δ (1 + slope),
    the seabed's bilinear slope bounded from the grid) must lie within
    ``r_s − δ`` of a kept station, so every water point of the face is within
    ``r_s``. Unknown cells and points off the grid count as water.

    Parameters
    ----------
    radius_m : float, optional
        Station radius (default ``sphere.radius_m``; at most the exact radius),
        e.g. a radius of the shrink schedule.
    spacing_m : float, optional
        Sample spacing (default ``min(r_s / 20, cell size / 2)``, coarser if a
        face would need more than 400 subdivisions).

    Raises
    ------
    InputError
        The centre is not in water, or ``radius_m`` leaves holes.
    InfeasibleError
        A station that is not in water is needed to close the cage.
    """
    x0, y0, d0 = (float(v) for v in centre_xyd_m)
    seabed0 = float(terrain.depth_at(x0, y0)[0])
    if not (d0 > 0 and (math.isnan(seabed0) or d0 < seabed0)):
        msg = (
            f"sphere centre ({x0:.1f}, {y0:.1f}) at depth {d0:.1f} m is not in water (seabed {seabed0:.1f} m)"
        )
        raise InputError(msg)
    r_s = sphere.sensor_range_m
    radius = sphere.radius_m if radius_m is None else float(radius_m)
    theta = math.radians(sphere.covering_radius_deg)
    if not radius > 0 or radius * math.sin(theta) > r_s * (1 + 1e-12):
        msg = f"radius {radius} m leaves holes; use at most {r_s / math.sin(theta):.3f} m"
        raise InputError(msg)
    rel = radius * np.asarray(sphere.unit_points)
    xyd = np.column_stack([x0 + rel[:, 0], y0 + rel[:, 1], d0 - rel[:, 2]])
    wet, reasons = _k.station_water(terrain, xyd)
    open_faces = sphere.faces[~wet[sphere.faces].all(axis=1)]
    spacing = spacing_m or min(r_s / 20.0, terrain.cell_size_m / 2.0)
    if open_faces.size:
        spacing = max(spacing, 1.1 * radius * sphere.max_edge_unit / 400.0)
        nodes, _, bound = _k.face_samples(rel[open_faces], spacing)
        slope = _k.slope_near(terrain, x0, y0, radius + spacing)
        nx, ny, nd = x0 + nodes[:, 0], y0 + nodes[:, 1], d0 - nodes[:, 2]
        seabed = terrain.depth_at(nx, ny)
        with np.errstate(invalid="ignore"):
            needed = (nd > -bound) & ~(nd >= seabed + bound * (1.0 + slope))
        gap = np.full(len(nodes), -np.inf)
        if wet.any() and needed.any():
            dist = np.linalg.norm(nodes[needed, None, :] - rel[None, wet, :], axis=2).min(axis=1)
            gap[needed] = dist - (r_s - bound[needed])
        elif needed.any():
            gap[needed] = np.inf
        if (gap > 0).any():
            _k.raise_leak(nodes[gap > 0], rel, wet, reasons, (x0, y0, d0), r_s)
        checked = int(needed.sum())
    else:
        checked = 0
    kept = np.flatnonzero(wet)
    dropped = tuple((int(i), reasons[i]) for i in np.flatnonzero(~wet))
    logger.info(
        "capture sphere in terrain: R %.1f m, %d of %d stations in water, %d hull samples checked",
        radius, kept.size, len(wet), checked,
    )  # fmt: skip
    return PlacedSphere(
        (x0, y0, d0), radius, r_s, _frozen(kept), _frozen(xyd[kept]), dropped, checked, spacing
    )


@dataclass(frozen=True, slots=True, eq=False)
class TerrainShrink:
    """The shrink checked in the terrain at decreasing radii.

    ``in_water[k, i]`` tells whether station i is in water at ``radii_m[k]``
    (there its vehicle must hold the station); ``join_radius_m[i]`` is the
    largest checked radius at which it is (NaN: never), where a vehicle whose
    station starts out of water waits to join.
    """

    radii_m: np.ndarray
    in_water: np.ndarray
    join_radius_m: np.ndarray
    capture_radius_m: float


def shrink_in_terrain(
    sphere: CaptureSphere,
    centre_xyd_m: tuple[float, float, float],
    terrain: Terrain,
    *,
    radius_step_m: float | None = None,
    spacing_m: float | None = None,
) -> TerrainShrink:
    """Check the radial shrink from ``sphere.radius_m`` to the capture radius in the terrain.

    Runs :func:`place_sphere` at radii ``radius_step_m`` apart (default
    r_s / 10) and raises its InfeasibleError, naming the radius, at the first
    that leaks. A check at sampled radii: between two of them a thin seabed
    feature could open a gap, and a vehicle whose ray crosses the seabed must
    go round; both are left to the planner.
    """
    r0, r_cap = sphere.radius_m, sphere.capture_radius_m
    step = radius_step_m or sphere.sensor_range_m / 10.0
    radii = np.linspace(r0, r_cap, max(2, math.ceil((r0 - r_cap) / step) + 1))
    wet = np.zeros((len(radii), sphere.auvs), dtype=bool)
    for k, radius in enumerate(radii):
        try:
            placed = place_sphere(sphere, centre_xyd_m, terrain, radius_m=float(radius), spacing_m=spacing_m)
        except InfeasibleError as exc:
            msg = f"shrinking to radius {radius:.1f} m: {exc}"
            raise InfeasibleError(msg) from exc
        wet[k, placed.kept] = True
    first = np.where(wet.any(axis=0), radii[np.argmax(wet, axis=0)], np.nan)
    return TerrainShrink(_frozen(radii), _frozen(wet), _frozen(first), r_cap)


# --------------------------------------------------------------------------- Table I


@dataclass(frozen=True, slots=True)
class Table1Row:
    """One row of Table I: the paper's max inter-agent distance (MD) beside ours.

    ``damped_*``: the paper's damped simulation run to equilibrium, over
    ``runs`` random starts; ``polished_*``: each of those polished by
    L-BFGS; ``optimum_md``: the longest Delaunay edge of the Thomson minimum.
    ``radii_per_rs`` maps "points/rule" to the station radius over r_s and
    ``enclosed_per_rs`` to the contaminated radius that cage holds;
    :meth:`radii_paper` scales the radii to the paper's r_s = 0.5/√3.
    """

    auvs: int
    runs: int
    paper_md_mean: float
    paper_md_std: float
    platonic_edge: float | None
    damped_md_mean: float
    damped_md_std: float
    damped_iterations_mean: float
    damped_converged: float
    polished_md_mean: float
    polished_md_std: float
    optimum_md: float
    radii_per_rs: dict[str, float]
    enclosed_per_rs: dict[str, float]

    def radii_paper(self) -> dict[str, float]:
        """Cage radii for the paper's r_s = 0.5/√3 on the unit sphere."""
        return {k: v * PAPER_SENSOR_RANGE for k, v in self.radii_per_rs.items()}


def table1(runs: int = 100, seed: int = 0) -> list[Table1Row]:
    """Re-compute Table I for N = 4, 5, 6, 10, 12, 20 (``runs`` damped runs each).

    The paper's means above the Platonic edges (5: 1.786, 10: 1.349) come
    from runs stopped before equilibrium: at equilibrium every run here
    reaches the Thomson minimum, whose longest Delaunay edges are 1.63299,
    1.73205, 1.41421, 1.28167, 1.05146, 1.08444.
    """
    runs = _check_count(runs, 1, "run count")
    rows = []
    for n, (p_mean, p_std, ps) in PAPER_TABLE1.items():
        run = simulate_damped(n, seed=seed + n, runs=runs)
        polished = np.array([delaunay_edge_lengths(_k.polish_thomson(x)[0]).max() for x in run.final_points])
        radii, holds = {}, {}
        for pts in ("thomson", "covering"):
            u = unit_points_for(n, pts, seed=seed)
            theta = covering_radius_deg(u)
            for rule in RULES:
                radii[f"{pts}/{rule}"] = cage_radius(u, 1.0, rule=rule)
                holds[f"{pts}/{rule}"] = enclosed_radius(radii[f"{pts}/{rule}"], 1.0, theta)
        md = run.final_max_edge
        rows.append(
            Table1Row(
                auvs=n,
                runs=runs,
                paper_md_mean=p_mean,
                paper_md_std=p_std,
                platonic_edge=ps,
                damped_md_mean=float(md.mean()),
                damped_md_std=float(md.std()),
                damped_iterations_mean=float(run.iterations.mean()),
                damped_converged=float(run.converged.mean()),
                polished_md_mean=float(polished.mean()),
                polished_md_std=float(polished.std()),
                optimum_md=float(delaunay_edge_lengths(solve_thomson(n)).max()),
                radii_per_rs=radii,
                enclosed_per_rs=holds,
            )
        )
    logger.info("table 1: %d point counts, %d damped runs each", len(rows), runs)
    return rows


def build_point_table(
    path: Path | str = TABLE_PATH, *, n_max: int = 100, seed: int = 0, covering_starts: int | None = None
) -> Path:
    """Compute and write the shipped table of Thomson (2..n_max) and covering (4..n_max) points.

    Thomson points are recomputed from scratch (``use_table=False``);
    covering points use ``covering_starts`` starts (default 48 up to N = 40,
    16 beyond). Slow (minutes); run it from ``bench/bench_sphere.py
    --build-table``.
    """
    arrays: dict[str, np.ndarray] = {}
    for n in range(2, n_max + 1):
        arrays[f"thomson_{n:03d}"] = np.asarray(solve_thomson(n, seed=seed, use_table=False))
        logger.info("table: thomson %d energy %.9f", n, coulomb_energy(arrays[f"thomson_{n:03d}"]))
    for n in range(4, n_max + 1):
        starts = covering_starts or (48 if n <= 40 else 16)
        base = arrays[f"thomson_{n:03d}"]
        u = _covering_from(base, seed, starts)
        arrays[f"covering_{n:03d}"] = u
        logger.info("table: covering %d θ %.6f°", n, covering_radius_deg(u))
    meta = f"{_k.TABLE_FORMAT}; seed={seed}; n_max={n_max}; covering_starts={covering_starts}"
    _k.save_point_table(path, arrays, meta)
    _table.cache_clear()
    return Path(path)
