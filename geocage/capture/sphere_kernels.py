"""Numeric kernels of :mod:`geocage.capture.sphere` and :mod:`geocage.capture.sphere_points` (private).

Coulomb energy and its gradient, the batched damped particle simulation of
the paper's Algorithm 3, outward hull faces and their circumradii, the
sequential-LP covering optimiser and the symmetric seeds (Fibonacci spiral,
icosadeltahedral Goldberg-Coxeter points). Everything here works on unit
vectors in an ``(n, 3)`` float64 array; nothing here validates input.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, cKDTree
from scipy.spatial.distance import pdist

from geocage.errors import InfeasibleError
from geocage.terrain.read import Terrain

_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def normalise(x: np.ndarray) -> np.ndarray:
    """Scale each row of ``x`` to unit length."""
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def rotation_to_z(v: np.ndarray) -> np.ndarray:
    """Rotation matrix taking the unit vector ``v`` to +z (Rodrigues; a flip for -z)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(v, z)
    s, c = np.linalg.norm(axis), float(v @ z)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


# --------------------------------------------------------------------------- seeds


def fibonacci_points(n: int) -> np.ndarray:
    """Return ``n`` points of the Fibonacci (golden-angle) spiral on the unit sphere."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    s = np.sqrt(1.0 - z * z)
    phi = _GOLDEN_ANGLE * i
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def icosahedron() -> np.ndarray:
    """Return the 12 vertices of the regular icosahedron on the unit sphere."""
    g = (1.0 + np.sqrt(5.0)) / 2.0
    v = []
    for a in (-1.0, 1.0):
        for b in (-g, g):
            v += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    return normalise(np.array(v))


def geodesic_points(h: int, k: int) -> np.ndarray:
    """Return the ``10 T + 2`` icosadeltahedral points of class (h, k), T = h² + hk + k².

    The Goldberg-Coxeter construction: the triangular lattice points inside
    the equilateral triangle (0, h e1 + k e2, its 60° rotation) are mapped
    barycentrically onto every icosahedron face (counter-clockwise seen from
    outside, so chiral classes stay consistent across edges) and projected to
    the sphere. These seed the Thomson minima with icosahedral symmetry
    (N = 12, 32, 42, 72, 92, 122, ...) that random starts rarely find.
    """
    verts = icosahedron()
    faces = outward_faces(verts)
    e1 = np.array([1.0, 0.0])
    e2 = np.array([0.5, np.sqrt(3.0) / 2.0])
    p1 = h * e1 + k * e2
    p2 = -k * e1 + (h + k) * e2
    basis_inv = np.linalg.inv(np.column_stack([p1, p2]))
    ii, jj = np.meshgrid(np.arange(-k, h + 1), np.arange(0, h + k + 1), indexing="ij")
    lattice = np.outer(ii.ravel(), e1) + np.outer(jj.ravel(), e2)
    l12 = lattice @ basis_inv.T
    bary = np.column_stack([1.0 - l12.sum(axis=1), l12])
    bary = bary[np.all(bary > -1e-9, axis=1)]
    pts = np.einsum("pk,fkd->fpd", bary, verts[faces]).reshape(-1, 3)
    return unique_points(normalise(pts))


def unique_points(pts: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Drop points within ``tol`` of an earlier point."""
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    keep = np.ones(len(pts), dtype=bool)
    keep[pairs.max(axis=1)] = False
    return pts[keep]


# --------------------------------------------------------------------------- Coulomb


def coulomb_energy(u: np.ndarray) -> float:
    """Coulomb energy sum_{i<j} 1/|u_i - u_j| of the points ``u``."""
    return float(np.sum(1.0 / pdist(u)))


def coulomb_energy_grad(flat: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    """Energy of the normalised rows of ``flat`` and its gradient with respect to ``flat``.

    Working on unconstrained vectors ``x`` with ``u = x / |x|`` keeps the
    problem smooth and chart-free (no poles); the gradient is the tangential
    Coulomb force divided by ``|x|``.
    """
    x = flat.reshape(n, 3)
    r = np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]
    u = x / r
    d2 = np.maximum(2.0 - 2.0 * (u @ u.T), 1e-300)
    np.fill_diagonal(d2, np.inf)
    inv = 1.0 / np.sqrt(d2)
    inv3 = inv / d2
    grad_u = inv3 @ u - inv3.sum(axis=1)[:, None] * u
    grad_x = (grad_u - np.einsum("ij,ij->i", grad_u, u)[:, None] * u) / r
    return 0.5 * float(inv.sum()), grad_x.ravel()


def lbfgs(
    fun: object, x0: np.ndarray, *, memory: int = 20, gtol: float = 1e-10, max_iter: int = 20_000
) -> tuple[np.ndarray, float, int]:
    """Minimise ``fun(x) -> (f, grad)`` by L-BFGS with an Armijo backtracking line search.

    Only level-1 vector operations: scipy's L-BFGS-B calls OpenBLAS level-2
    routines whose threads slow it tenfold on a loaded two-core machine.
    Stops when ``max |grad| < gtol`` or the energy has stopped falling (relative
    decrease below 1e-16 three times running). Returns (x, f, iterations).
    """
    x = np.array(x0, dtype=float)
    f, g = fun(x)  # type: ignore[operator]
    pairs: list[tuple[np.ndarray, np.ndarray, float]] = []
    stall = it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - reported
        if np.abs(g).max() < gtol:
            break
        q = g.copy()
        alphas = []
        for s, y, rho in reversed(pairs):
            a = rho * (s @ q)
            alphas.append(a)
            q -= a * y
        s_last = pairs[-1] if pairs else None
        q *= (s_last[0] @ s_last[1]) / (s_last[1] @ s_last[1]) if s_last else 0.01 / np.abs(g).max()
        for (s, y, rho), a in zip(pairs, reversed(alphas), strict=True):
            q += (a - rho * (y @ q)) * s
        slope = -(g @ q)
        if slope >= 0:
            pairs.clear()
            q, slope = 0.01 * g / np.abs(g).max(), -(g @ g) * 0.01 / np.abs(g).max()
        step = 1.0
        while True:
            x_new = x - step * q
            f_new, g_new = fun(x_new)  # type: ignore[operator]
            if f_new <= f + 1e-4 * step * slope or step < 1e-12:
                break
            step *= 0.5
        s, y = x_new - x, g_new - g
        if s @ y > 1e-16 * (y @ y):
            pairs.append((s, y, 1.0 / (s @ y)))
            if len(pairs) > memory:
                pairs.pop(0)
        stall = stall + 1 if f - f_new <= 1e-16 * abs(f) else 0
        x, f, g = x_new, f_new, g_new
        if stall >= 3:
            break
    return x, float(f), it


def polish_thomson(x0: np.ndarray, *, gtol: float = 1e-10) -> tuple[np.ndarray, float, int]:
    """Minimise the Coulomb energy from ``x0`` with L-BFGS; return (points, energy, iterations)."""
    n = len(x0)
    x, _, it = lbfgs(lambda z: coulomb_energy_grad(z, n), np.asarray(x0, dtype=float).ravel(), gtol=gtol)
    u = normalise(x.reshape(n, 3))
    return u, coulomb_energy(u), it


def tangential_forces(u: np.ndarray) -> np.ndarray:
    """Coulomb forces sum_j (u_i - u_j)/|u_i - u_j|³ projected on the tangent planes.

    ``u`` may be batched, shape ``(..., n, 3)``.
    """
    diff = u[..., :, None, :] - u[..., None, :, :]
    d2 = np.einsum("...ijk,...ijk->...ij", diff, diff)
    n = u.shape[-2]
    d2[..., np.arange(n), np.arange(n)] = np.inf
    force = np.einsum("...ij,...ijk->...ik", d2**-1.5, diff)
    return force - np.einsum("...ik,...ik->...i", force, u)[..., None] * u


def damped_batch(
    u0: np.ndarray,
    *,
    dt: float,
    damping: float,
    tol: float,
    max_iter: int,
    max_step: float = 0.1,
    history: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """Run the damped charge simulation on a batch of configurations ``(runs, n, 3)``.

    Each step: ``v <- (1 - damping) v + dt F``, ``u <- normalise(u + dt v)``,
    then ``v`` is projected on the new tangent plane; a particle moves at
    most ``max_step`` per step (close random starts would otherwise fling
    charges across the sphere). A run stops when its
    largest tangential force is below ``tol`` (an equilibrium, the paper's
    stopping rule) or after ``max_iter`` steps. Returns the final points, the
    iterations each run took, whether it converged and, with ``history``, the
    points of run 0 at the start and after every step (iterations + 1 frames).
    """
    u = normalise(np.array(u0, dtype=float))
    v = np.zeros_like(u)
    runs = u.shape[0]
    iters = np.full(runs, max_iter, dtype=int)
    active = np.ones(runs, dtype=bool)
    frames: list[np.ndarray] = [u[0].copy()] if history else []
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ua, va = u[idx], v[idx]
        force = tangential_forces(ua)
        done = np.abs(force).max(axis=(1, 2)) < tol
        iters[idx[done]] = it
        active[idx[done]] = False
        va = (1.0 - damping) * va + dt * force
        speed = np.linalg.norm(va, axis=2, keepdims=True)
        va *= np.minimum(1.0, max_step / (dt * np.maximum(speed, 1e-300)))
        ua = normalise(ua + dt * va)
        va = va - np.einsum("rik,rik->ri", va, ua)[..., None] * ua
        keep = ~done
        u[idx[keep]], v[idx[keep]] = ua[keep], va[keep]
        if history and active[0]:
            frames.append(u[0].copy())
    return u, iters, ~active, frames


# --------------------------------------------------------------------------- faces


def outward_faces(u: np.ndarray) -> np.ndarray:
    """Triangles of the convex hull of ``u``, ordered counter-clockwise from outside.

    On the sphere the hull's facets are the spherical Delaunay triangles
    (qhull triangulates cocircular facets, e.g. the squares of an antiprism,
    by an arbitrary diagonal). The order follows qhull's outward normals, not
    the centre, so a face whose plane has the centre outside (all points in
    one hemisphere) gets a negative plane distance, i.e. ``cos θ_f <= 0``.
    """
    hull = ConvexHull(u)
    faces = hull.simplices.astype(np.int64)
    a, b, c = u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return faces


def face_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(e, 2)`` of a triangle list."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def face_cos_circumradius(u: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Cosine of each face's angular circumradius = distance of its plane from the centre.

    ``cos θ_f = a·(b×c) / |(b-a)×(c-a)|`` for unit vertices a, b, c; the
    plane of a face cuts the unit sphere in the face's circumcircle, so this is
    exact for obtuse triangles too.
    """
    a, b, c = u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]
    w = np.cross(a, b) + np.cross(b, c) + np.cross(c, a)
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / np.linalg.norm(w, axis=1)


def face_cos_grad(u: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cos θ_f`` and its tangential gradient with respect to the 3 vertices, shape (f, 3, 3)."""
    a, b, c = u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]
    bc, ca, ab = np.cross(b, c), np.cross(c, a), np.cross(a, b)
    w = ab + bc + ca
    m = np.linalg.norm(w, axis=1)[:, None]
    wh = w / m
    det = np.einsum("ij,ij->i", a, bc)[:, None]
    grads = [
        bc / m - det * np.cross(b - c, wh) / m**2,
        ca / m - det * np.cross(c - a, wh) / m**2,
        ab / m - det * np.cross(a - b, wh) / m**2,
    ]
    g = np.stack(grads, axis=1)
    verts = u[faces]
    g -= np.einsum("fkd,fkd->fk", g, verts)[..., None] * verts
    return (det / m)[:, 0], g


# --------------------------------------------------------------------------- covering


def slp_covering(u0: np.ndarray, *, max_iter: int = 400, tol: float = 1e-13) -> tuple[np.ndarray, float, int]:
    """Maximise min_f cos θ_f (minimise the covering radius) by sequential LP.

    Each step linearises every face's ``cos θ_f`` about the current points and
    solves the epigraph LP ``max s  s.t.  cos θ_f + g_f·δ >= s,  |δ|∞ <= Δ``
    with HiGHS (sparse: 9 nonzeros a row); the step is accepted when the true
    covering radius (recomputed on the new hull, so Delaunay flips are
    honoured) improves by at least a tenth of the predicted gain, and the
    trust region ``Δ`` grows or shrinks as usual. Returns (points, min cos θ,
    iterations).
    """
    n = len(u0)
    u = normalise(np.asarray(u0, dtype=float))
    faces = outward_faces(u)
    s = float(face_cos_circumradius(u, faces).min())
    delta = 0.1 / np.sqrt(n)
    cost = np.zeros(3 * n + 1)
    cost[-1] = -1.0
    bounds = np.array([(-1.0, 1.0)] * (3 * n) + [(-np.inf, np.inf)])
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - reported
        cos_f, grad = face_cos_grad(u, faces)
        nf = len(faces)
        rows = np.repeat(np.arange(nf), 10)
        cols = np.concatenate(
            [(3 * faces[:, :, None] + np.arange(3)).reshape(nf, 9), np.full((nf, 1), 3 * n)], 1
        )
        vals = np.concatenate([-grad.reshape(nf, 9), np.ones((nf, 1))], axis=1)
        a_ub = sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(nf, 3 * n + 1))
        bnd = bounds.copy()
        bnd[:-1] *= delta
        res = linprog(cost, A_ub=a_ub, b_ub=cos_f, bounds=bnd, method="highs")
        if res.status != 0:
            delta *= 0.3
            continue
        predicted = res.x[-1] - s
        trial = normalise(u + res.x[:-1].reshape(n, 3))
        trial_faces = outward_faces(trial)
        trial_s = float(face_cos_circumradius(trial, trial_faces).min())
        ratio = (trial_s - s) / predicted if predicted > 0 else -1.0
        if ratio > 0.1:
            u, faces, s = trial, trial_faces, trial_s
            if ratio > 0.75:
                delta = min(2.0 * delta, 0.5)
        else:
            delta *= 0.3
        if delta < 1e-11 or predicted < tol:
            break
    return u, s, it


# --------------------------------------------------------------------------- point table

TABLE_FORMAT = "geocage-sphere-points-1"


def save_point_table(path, arrays: dict[str, np.ndarray], meta: str) -> None:
    """Write ``arrays`` (keys ``thomson_005``, ``covering_020``, ...) and a metadata string."""
    np.savez_compressed(path, meta=np.array(meta), **arrays)


def load_point_table(path) -> dict[str, np.ndarray]:
    """Read a table written by :func:`save_point_table`; empty if the file is missing."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except FileNotFoundError:
        return {}


# --------------------------------------------------------------------------- face sampling


def face_samples(corners: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Barycentric grid points on planar triangles ``corners`` (f, 3, 3).

    Each face gets ``m = ceil(l / spacing)`` subdivisions (l its longest
    side); every point of the face is within ``l / (m √3)`` of a grid node
    (an acute sub-triangle's circumradius is at most its longest side over
    √3, an obtuse one is covered within half its long side). Returns the
    nodes (p, 3), the face of each node and that bound per node.
    """
    sides = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    subdiv = np.maximum(1, np.ceil(sides / spacing)).astype(int)
    pts, owner, bound = [], [], []
    for f, m in enumerate(subdiv):
        i, j = np.triu_indices(m + 1)
        j = j - i
        lam = np.column_stack([i, j, m - i - j]) / m
        pts.append(lam @ corners[f])
        owner.append(np.full(len(lam), f))
        bound.append(np.full(len(lam), sides[f] / (m * np.sqrt(3.0))))
    return np.concatenate(pts), np.concatenate(owner), np.concatenate(bound)


def seabed_slope_bound(depth_m: np.ndarray, cell_size_m: float) -> float:
    """Upper bound on the gradient (m/m) of the bilinear seabed over a depth block (NaN ignored)."""
    if depth_m.shape[0] < 2 and depth_m.shape[1] < 2:
        return 0.0
    with np.errstate(invalid="ignore"):
        gx = np.abs(np.diff(depth_m, axis=1)) if depth_m.shape[1] > 1 else np.zeros(1)
        gy = np.abs(np.diff(depth_m, axis=0)) if depth_m.shape[0] > 1 else np.zeros(1)
    mx = float(np.nanmax(gx)) if np.isfinite(gx).any() else 0.0
    my = float(np.nanmax(gy)) if np.isfinite(gy).any() else 0.0
    return float(np.hypot(mx, my) / cell_size_m)


# --------------------------------------------------------------------------- orientation and terrain


def canonical(u: np.ndarray) -> np.ndarray:
    """Rotate point 0 to the north pole and its nearest neighbour into the +x half of the xz plane,
    then order the points from the top down (ties by longitude): station 0 is the shallowest."""
    u = normalise(np.asarray(u, dtype=float))
    u = u @ rotation_to_z(u[0]).T
    near = int(np.argmax(u[1:, 2])) + 1
    phi = math.atan2(u[near, 1], u[near, 0])
    c, s = math.cos(-phi), math.sin(-phi)
    u = u @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    order = np.lexsort((np.round(np.arctan2(u[:, 1], u[:, 0]), 9), np.round(-u[:, 2], 9)))
    return u[order]


#: Water a capturing station keeps above the shallowest plausible seabed (missions.min_water_m's default).
STATION_WATER_M = 1.0


def station_water(terrain: Terrain, xyd: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Which stations a vehicle can hold: below the surface, :data:`STATION_WATER_M` above the seabed.

    The seabed is the shallowest plausible one (the bilinear seabed, or the
    shallowest source depth of the cells it draws on if less,
    :meth:`Terrain.shallow_at`); the entity's escape keeps the deepest.
    """
    x, y = xyd[:, 0], xyd[:, 1]
    seabed = terrain.depth_at(x, y)
    shallow = terrain.vehicle_seabed_at(x, y)
    reasons = []
    for d, s, v in zip(xyd[:, 2], seabed, shallow, strict=True):
        if not math.isfinite(s):
            reasons.append("over unknown water or off the grid")
        elif d <= 0:
            reasons.append(f"{-d:.1f} m above the surface")
        elif d >= s:
            reasons.append(f"{d - s:.1f} m below the seabed" if s > 0 else "on land")
        elif d > v - STATION_WATER_M:
            reasons.append(f"within {STATION_WATER_M:g} m of the shallowest seabed ({v:.1f} m) there")
        else:
            reasons.append("")
    return np.array([r == "" for r in reasons]), reasons


def slope_near(terrain: Terrain, x: float, y: float, reach: float) -> float:
    r0, c0 = terrain.rowcol(x - reach, y + reach)
    r1, c1 = terrain.rowcol(x + reach, y - reach)
    rows, cols = terrain.shape
    block = np.where(terrain.land, 0.0, terrain.depth_m)[
        max(r0 - 1, 0) : min(r1 + 2, rows), max(c0 - 1, 0) : min(c1 + 2, cols)
    ]
    return seabed_slope_bound(block, terrain.cell_size_m) if block.size else 0.0


def raise_leak(
    holes: np.ndarray, rel: np.ndarray, wet: np.ndarray, reasons: list[str], centre: tuple, r_s: float
) -> None:
    dist = np.linalg.norm(holes[:, None, :] - rel[None, :, :], axis=2)
    need = sorted({int(i) for i in np.flatnonzero(~wet) if (dist[:, i] <= r_s).any()})
    worst = holes[np.argmax(dist[:, wet].min(axis=1) if wet.any() else np.zeros(len(holes)))]
    where = f"({centre[0] + worst[0]:.1f}, {centre[1] + worst[1]:.1f}, depth {centre[2] - worst[2]:.1f} m)"
    names = "; ".join(f"station {i} is {reasons[i]}" for i in need[:6]) or "no single station would do"
    msg = (
        f"capture sphere leaks in water near {where} without stations that are not in water: {names}"
        f" ({len(need)} needed). Move the centre, use a smaller radius or more AUVs"
    )
    raise InfeasibleError(msg)
