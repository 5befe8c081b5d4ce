"""Point sets on the unit sphere and the hole-free radius they allow.

The first half of the capturing cage (the paper's Algorithm 3, made exact):
put N points on the unit sphere (:func:`solve_thomson`, or
:func:`optimise_covering`), take their spherical Delaunay triangulation
(:func:`sphere_faces`, the convex hull) and scale to the largest radius that
leaves no hole (:func:`cage_radius`; :func:`enclosed_radius` is the
contaminated ball that cage holds). :func:`table1` re-computes the paper's
Table I and :func:`build_point_table` the shipped table of minima. None of
this needs a terrain: :mod:`geocage.capture.sphere` builds the cage from these points,
times, shrinks and places it (it imports this module, never the reverse).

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

import geocage.capture.sphere_kernels as _k
from geocage.errors import InfeasibleError, InputError

__all__ = [
    "PAPER_SENSOR_RANGE",
    "PAPER_TABLE1",
    "POINT_SETS",
    "RULES",
    "DampedRun",
    "Table1Row",
    "best_points",
    "build_point_table",
    "cage_radius",
    "coulomb_energy",
    "covering_radius_deg",
    "delaunay_edge_lengths",
    "enclosed_radius",
    "optimise_covering",
    "simulate_damped",
    "solve_thomson",
    "sphere_faces",
    "table1",
    "unit_points_for",
]

logger = logging.getLogger(__name__)

POINT_SETS = ("auto", "thomson", "covering", "damped")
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
TABLE_PATH = Path(__file__).parent.parent / "data" / "sphere_points.npz"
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


def best_points(auv_count: int, *, seed: int = 0) -> tuple[str, np.ndarray]:
    """``("thomson" | "covering", points)``: the set with the larger hole-free radius for this N.

    The hole-free radius is ``r_s / sin θ`` (θ the covering radius), so the
    set with the smaller θ cages more for the same vehicles: covering for
    N = 20 (θ 29.6° against 32.9°, R 2.023 r_s against 1.841 r_s), the same
    octahedron for N = 6. Ties go to Thomson (evenly spread, the paper's choice).
    """
    thomson = solve_thomson(auv_count, seed=seed)
    covering = optimise_covering(auv_count, seed=seed)
    if covering_radius_deg(covering) < covering_radius_deg(thomson) - 1e-9:
        return "covering", covering
    return "thomson", thomson


def unit_points_for(auv_count: int, points: str, *, seed: int = 0) -> np.ndarray:
    """Unit vectors of a point set: ``"auto"`` (:func:`best_points`), ``"thomson"``, ``"covering"``
    or ``"damped"`` (one paper run)."""
    if points == "auto":
        return best_points(auv_count, seed=seed)[1]
    if points == "thomson":
        return solve_thomson(auv_count, seed=seed)
    if points == "covering":
        return optimise_covering(auv_count, seed=seed)
    if points == "damped":
        return solve_thomson(auv_count, seed=seed, method="damped")
    msg = f"point set {points!r}; use one of {POINT_SETS}"
    raise InputError(msg)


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
