"""Arrival-time fields through water: the entity's spread and the vehicles' transit.

Two questions about time on a :class:`~geocage.terrain.read.Terrain`:

* :func:`entity_arrival_s` -- when could the entity first be in each cell?
  Its level set at ``t`` is the contaminated set of the paper (Definition 1),
  bounded by the sphere of radius ``v_e t`` and by land. The field is a
  *lower bound* of the true earliest arrival, so the contaminated set it
  gives is never smaller than the truth (:func:`contaminated_mask`,
  :func:`contaminated_polygon`).
* :func:`transit_routes` -- how long does each vehicle take to reach each
  target through known water, and by which route? These ETAs are the costs of
  the bottleneck assignment in :mod:`geocage.fleet.assign` ("Reachable Cages").

Both run Dijkstra (``scipy.sparse.csgraph.dijkstra``) on 16-neighbour grid
graphs built in :mod:`geocage.reach.kernels`.
"""

from __future__ import annotations

import hashlib
import logging
import math

import numpy as np
import rasterio.features
from scipy.sparse import csgraph
from shapely.geometry import MultiPolygon, Polygon, shape

import geocage.reach.kernels as kernels
from geocage.errors import InputError
from geocage.model import Transit
from geocage.reach.points import (
    _check_points,
    _check_speed,
    _fractional_rc,
    _locate,
    _start_cells,
)
from geocage.reach.routes import TransitRoutes
from geocage.reach.routes import seabed_clearance_m as seabed_clearance_m
from geocage.terrain.read import Terrain

__all__ = [
    "ENTITY_METHODS",
    "GRID_FACTOR_16",
    "TransitRoutes",
    "assigned_transits",
    "contaminated_mask",
    "contaminated_polygon",
    "entity_arrival_s",
    "fleet_arrival_s",
    "transit_routes",
]

logger = logging.getLogger(__name__)

ENTITY_METHODS = ("water", "euclidean")
GRID_FACTOR_16 = kernels.GRID_FACTOR_16
_HALF_DIAGONAL = math.sqrt(0.5)  # half a cell diagonal, in cells


def entity_arrival_s(
    terrain: Terrain,
    sighting_xy_m: tuple[float, float],
    *,
    speed_m_s: float,
    method: str = "water",
) -> np.ndarray:
    """Earliest time (s after the sighting) at which the entity could be in each cell.

    Parameters
    ----------
    terrain : Terrain
        The grid; the entity moves through water and unknown cells, never land.
    sighting_xy_m : (x_m, y_m)
        Where the entity was seen, in the terrain's work CRS.
    speed_m_s : float
        The entity's maximum speed ``v_e``.
    method : {"water", "euclidean"}
        "water" (default): shortest paths through water and unknown cells
        around land. "euclidean": the paper's disc, straight lines that ignore
        land (land cells themselves are still never reached).

    Returns
    -------
    ndarray of float64, grid shape
        A lower bound of the true earliest arrival time at any point of each
        cell; ``inf`` on land and where the entity can never go.

    Raises
    ------
    InputError
        The sighting lies outside the grid or on land; a bad speed or method.

    Notes
    -----
    The entity is modelled as a point moving at ``speed_m_s`` in the free
    space ``P``: the union of the closed water and unknown cells (and the sea
    outside the grid). Its horizontal track is no longer than its 3-D track,
    so horizontal distance gives a lower bound. Let ``s`` be the cell size,
    ``F = 1 / cos(atan(1/2) / 2) = 1.02749`` and ``h = s / sqrt(2)`` half a
    cell diagonal. The field is ``max(0, min_w D(w) / F - 2 h) / speed`` over
    the four corners ``w`` of the cell, where ``D`` is the Dijkstra distance
    from the four corners of the sighting cell on the *corner lattice*: nodes
    at cell corners, moves (1, 0), (1, 1), (2, 1) and their symmetric images,
    a move being an edge when its segment lies in ``P`` (an edge move needs
    one of its two cells passable, a diagonal or knight move every cell it
    crosses).

    *Claim:* for any point ``q`` of a passable cell ``C``,
    ``d_P(p, q) >= min_w D(w) / F - 2 h`` (``p`` the sighting).

    1. *Lemma.* If the segment ``[a, b]`` between two corners lies in ``P``,
       the lattice has a path from ``a`` to ``b`` no longer than
       ``F |ab|``. By the symmetries of the grid take ``0 <= slope <= 1``,
       ``b - a = (X, Y)``. For slope <= 1/2 take the corners
       ``(x, floor(x Y / X))``: each unit step is the bottom edge of a cell
       that ``[a, b]`` crosses, and where the floor steps up (never twice
       within two columns) replace the last two unit steps by one (2, 1) move,
       which crosses the two cells the segment crosses there. For slope
       >= 1/2 take ``(x, ceil(x Y / X))``: diagonal steps cross cells the
       segment crosses, and each flat step merges with the diagonal before it
       into a (2, 1) move over two crossed cells. Crossed cells are passable,
       so every move is an edge, and the path uses the two moves bracketing
       the direction of ``[a, b]``, which is at most ``1 / cos(theta / 2)``
       times ``|ab|`` for the angle ``theta <= atan(1/2)`` between them.
    2. A shortest path in ``P`` between two corners is a polyline whose bends
       are corners of ``P``, i.e. lattice corners; applying the lemma to each
       segment gives ``D_lattice(a, b) <= F d_P(a, b)``.
    3. Let ``c`` be the corner of the sighting cell nearest ``p`` and ``w``
       the corner of ``C`` nearest ``q``; both are within ``h`` in a straight
       line inside a passable cell. Hence
       ``min_w D(w) <= D(w) <= F d_P(c, w) <= F (d_P(p, q) + 2 h)``.

    Paths that leave the grid are covered too: a one-cell passable ring is
    added around the grid, and projecting any path outside the grid onto the
    (convex) grid rectangle makes it shorter and keeps it on that ring.

    The straight line to the nearest point of the cell is a lower bound too,
    and the field is the larger of the two. So in open water the field *is*
    the paper's disc (exact up to the cell), and behind land it is the path
    bound, within 2.7 % + ``2 h`` of the true time (figures in
    ``bench/bench_reach.py``).

    Examples
    --------
    >>> import numpy as np
    >>> from geocage.terrain.read import make_terrain
    >>> t = make_terrain(np.full((5, 5), 10.0), cell_size_m=100.0)
    >>> a = entity_arrival_s(t, (500_250.0, 5_999_750.0), speed_m_s=1.0)
    >>> float(a[2, 2])
    0.0
    """
    speed = _check_speed(speed_m_s, "entity")
    if method not in ENTITY_METHODS:
        msg = f"entity arrival method {method!r}; use one of {ENTITY_METHODS}"
        raise InputError(msg)
    passable = terrain.water | terrain.unknown
    rc = _fractional_rc(terrain, *sighting_xy_m)[0]
    row, col = _locate(terrain, rc, passable, "sighting", "give a sighting in water")
    key = _field_key(terrain, passable, sighting_xy_m, speed, method)
    kept = _FIELDS.get(key)
    if kept is not None:
        return kept.copy()
    dist_cells = _distance_to_cells(rc, terrain.shape)
    if method == "water":
        # both are lower bounds of the true distance, so their maximum is too
        np.maximum(dist_cells, _water_lower_bound_cells(passable, row, col), out=dist_cells)
    dist_cells *= terrain.cell_size_m  # in place, the same two roundings as (d * cell) / speed
    dist_cells /= speed
    dist_cells[~passable] = np.inf
    arrival = dist_cells
    del passable, dist_cells
    _keep_field(key, arrival)
    reached = int(np.isfinite(arrival).sum())
    logger.info(
        "entity arrival (%s) from (%.0f, %.0f) m at %.2f m/s: %d of %d cells reachable",
        method,
        sighting_xy_m[0],
        sighting_xy_m[1],
        speed,
        reached,
        arrival.size,
    )
    return arrival


FIELD_CACHE_BYTES = 256e6  # arrival fields kept for a repeated request (the report redraws the plan's)
_FIELDS: dict[bytes, np.ndarray] = {}


def _field_key(terrain: Terrain, passable: np.ndarray, xy_m, speed: float, method: str) -> bytes:
    """What an arrival field depends on: the passable cells, the grid, the sighting, speed and method."""
    h = hashlib.blake2b(np.packbits(passable).tobytes(), digest_size=16)
    h.update(repr((passable.shape, tuple(terrain.transform), terrain.cell_size_m)).encode())
    h.update(repr((float(xy_m[0]), float(xy_m[1]), float(speed), method)).encode())
    return h.digest()


def _keep_field(key: bytes, arrival: np.ndarray) -> None:
    """Keep a copy of the newest fields, within :data:`FIELD_CACHE_BYTES` (oldest dropped first).

    A plan asks for the same field more than once (the search, then the
    report's timeline); at 9.6 M cells one costs about 6 s, and a copy 77 MB.
    """
    if arrival.nbytes > FIELD_CACHE_BYTES:
        return
    _FIELDS.pop(key, None)
    _FIELDS[key] = arrival.copy()
    while sum(a.nbytes for a in _FIELDS.values()) > FIELD_CACHE_BYTES:
        _FIELDS.pop(next(iter(_FIELDS)))


def _distance_to_cells(rc: np.ndarray, grid_shape: tuple[int, int]) -> np.ndarray:
    """Straight-line distance (cells) from a point to the nearest point of every cell."""
    rows, cols = grid_shape
    r = np.arange(rows, dtype=float)
    c = np.arange(cols, dtype=float)
    dr = np.maximum(np.maximum(r - rc[0], rc[0] - (r + 1.0)), 0.0)
    dc = np.maximum(np.maximum(c - rc[1], rc[1] - (c + 1.0)), 0.0)
    return np.hypot(dr[:, None], dc[None, :])


def _water_lower_bound_cells(passable: np.ndarray, row: int, col: int) -> np.ndarray:
    """The corrected corner-lattice distance (cells) of :func:`entity_arrival_s`."""
    ringed = np.pad(passable, 1, constant_values=True)  # the sea goes on past the grid
    graph = kernels.lattice_graph(ringed)
    n_cols = ringed.shape[1] + 1
    sources = [(row + 1 + i) * n_cols + (col + 1 + j) for i in (0, 1) for j in (0, 1)]
    dist = csgraph.dijkstra(graph, directed=True, indices=sources, min_only=True)
    del graph, ringed  # the lattice (about 1 GB at 9.6 M cells) goes before the field is made
    corners = dist.reshape(-1, n_cols)
    nearest = np.minimum(corners[:-1, :-1], corners[:-1, 1:])
    np.minimum(nearest, corners[1:, :-1], out=nearest)
    np.minimum(nearest, corners[1:, 1:], out=nearest)
    del dist, corners
    out = nearest[1:-1, 1:-1] / GRID_FACTOR_16
    del nearest
    out -= 2.0 * _HALF_DIAGONAL
    return np.maximum(out, 0.0, out=out)


def contaminated_mask(arrival_s: np.ndarray, t_s: float) -> np.ndarray:
    """Cells the entity may occupy ``t_s`` seconds after the sighting (``arrival <= t``)."""
    return np.asarray(arrival_s) <= float(t_s)


def contaminated_polygon(terrain: Terrain, arrival_s: np.ndarray, t_s: float) -> Polygon | MultiPolygon:
    """The contaminated set at ``t_s`` as a (Multi)Polygon in the work CRS.

    Cells are traced as squares with ``rasterio.features.shapes``
    (4-connected), so the area is exactly the number of cells times the cell
    area; regions that touch only at a corner become separate parts of a
    MultiPolygon. An empty set gives an empty Polygon.
    """
    mask = contaminated_mask(arrival_s, t_s)
    if mask.shape != terrain.shape:
        msg = f"arrival grid shape {mask.shape} does not match the terrain {terrain.shape}"
        raise InputError(msg)
    polys = [
        shape(geom)
        for geom, _ in rasterio.features.shapes(
            mask.astype(np.uint8), mask=mask, connectivity=4, transform=terrain.transform
        )
    ]
    if not polys:
        return Polygon()
    return polys[0] if len(polys) == 1 else MultiPolygon(polys)


def transit_routes(
    terrain: Terrain,
    starts_xyz_m: np.ndarray,
    targets_xyz_m: np.ndarray,
    *,
    speed_m_s: float,
    allow_unreachable: bool = False,
    snap_targets: bool = False,
) -> TransitRoutes:
    """Shortest routes through known water from every start to every target.

    Parameters
    ----------
    terrain : Terrain
        Vehicles travel through known water only (``terrain.water``): never
        over land, never through unsurveyed (unknown) cells.
    starts_xyz_m : array_like, shape (n_vehicles, 3)
        Vehicle starts (x_m, y_m, depth_m) in the work CRS, depth positive down.
    targets_xyz_m : array_like, shape (n_targets, 3)
        Targets (stations) in the same form.
    speed_m_s : float
        Vehicle speed.
    allow_unreachable : bool
        If False (default) a (vehicle, target) pair with no route raises
        InfeasibleError; if True its eta is ``inf`` and its path None.
    snap_targets : bool
        A target in a water pocket no vehicle can reach (cut off by a raster
        corner) takes the nearest reachable cell of its 3 x 3 block instead;
        the last leg then cuts that corner. Targets on land cells (a wall
        ending at the shore) always snap to a water cell of their block.

    Returns
    -------
    TransitRoutes

    Raises
    ------
    InputError
        A start or target outside the grid, or not in known water; bad shapes.
    InfeasibleError
        A vehicle cannot reach a target (unless ``allow_unreachable``).

    Notes
    -----
    One Dijkstra per start (or per target, when there are fewer targets) on
    the 16-neighbour graph of water-cell centres, whose edges touch no other
    cell, not even at a corner. The grid path (start, cell centres, target)
    is then shortened by string pulling: a straight segment is kept when the
    cells it touches are all water, so routes are straight in open water.
    The depth goes linearly (in horizontal distance) from the start depth to
    the target depth and is clipped, at every vertex, to the seabed
    (bilinear :meth:`Terrain.depth_at`) minus :func:`seabed_clearance_m`;
    vertices are added at most one cell apart where the clip is active. The
    length is the sum of the 3-D segment lengths; the ETA is length / speed.
    """
    from geocage.reach.pairs import TransitProblem  # it builds on this module's checks

    problem = TransitProblem(
        terrain, starts_xyz_m, targets_xyz_m, speed_m_s=speed_m_s, snap_targets=snap_targets
    )
    return problem.routes(allow_unreachable=allow_unreachable)


def fleet_arrival_s(terrain: Terrain, starts_xyz_m: np.ndarray, *, speed_m_s: float) -> np.ndarray:
    """Earliest time (s after leaving) at which *any* vehicle can be at each water cell.

    One multi-source Dijkstra on the same 16-neighbour graph of water-cell
    centres as :func:`transit_routes` (horizontal distance only, so it never
    exceeds the time of a real transit by more than the depth change); inf
    where no vehicle can go. The planner compares it with the entity's
    arrival field: a wall cannot stand where the entity arrives first.
    """
    speed = _check_speed(speed_m_s, "vehicle")
    starts = _check_points(starts_xyz_m, "start")
    cells = _start_cells(terrain, _fractional_rc(terrain, starts[:, 0], starts[:, 1]))
    graph = kernels.water_graph(terrain.water).graph
    n_cols = terrain.shape[1]
    idx = np.unique([r * n_cols + c for r, c in cells])
    dist = csgraph.dijkstra(graph, directed=True, indices=idx, min_only=True)
    return (np.asarray(dist, dtype=float) * terrain.cell_size_m / speed).reshape(terrain.shape)


def assigned_transits(
    routes: TransitRoutes, station_vehicle: np.ndarray
) -> tuple[tuple[Transit, ...], np.ndarray]:
    """The :class:`~geocage.model.Transit` of each station's assigned vehicle, and their ETAs (s).

    ``station_vehicle[j]`` is the vehicle index of station j (from
    :func:`geocage.fleet.assign.assign_vehicles`); vehicle ids are index + 1.
    """
    transits = tuple(
        Transit(
            auv_id=int(v) + 1,
            path_xyz_m=routes.path_xyz_m(int(v), j),
            length_m=float(routes.length_m[v, j]),
            eta_s=float(routes.eta_s[v, j]),
        )
        for j, v in enumerate(station_vehicle)
    )
    return transits, np.array([routes.eta_s[v, j] for j, v in enumerate(station_vehicle)], dtype=float)
