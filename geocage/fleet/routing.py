"""Route and assign a fleet together, routing only the pairs the assignment can use.

``assign_vehicles(transit_routes(...).eta_s)`` routes every (vehicle,
station) pair: with 10,000 vehicles and dozens of stations that is hundreds
of thousands of string-pulled 3-D routes, nearly all of them for vehicles
too far away to matter. :func:`assign_transits` gives the same assignment
(the same bottleneck, the same stations' vehicles, the same total) and the
same routes for the pairs it routes, from far fewer routes:

1. Every pair starts with a lower bound of its ETA
   (:attr:`geocage.reach.pairs.TransitProblem.lower_bound_s`: the straight
   3-D line; ``inf`` exactly where no route exists), and the few nearest
   vehicles of each station are routed.
2. :func:`~geocage.fleet.assign.assign_vehicles` runs on the matrix ``M`` of
   exact ETAs where routed and bounds elsewhere. Every pair not yet routed
   with ``M <= b`` (``b`` its bottleneck) is routed, and step 2 repeats.
3. When no unrouted pair has ``M <= b``, the answer is exact: ``M`` is at
   most the true ETAs ``E`` everywhere, so the true bottleneck ``b* >= b``;
   an assignment reaching ``b`` on ``M`` uses only pairs with ``M <= b``,
   all routed (``M = E``), so ``b* = b``; and every pair with ``E <= b*``
   has ``M <= b``, so the pairs the least-total step may use, and their
   costs, are those of ``E``. Infeasibility is decided by which pairs are
   finite, the same in ``M`` and ``E``, so the same errors are raised.

The pairs not routed keep their bound in ``eta_s``, flagged by the result's
``exact`` mask (:class:`geocage.reach.routes.TransitRoutes`).
"""

from __future__ import annotations

import logging

import numpy as np

from geocage.fleet.assign import Assignment, assign_vehicles
from geocage.reach.pairs import TransitProblem
from geocage.reach.routes import TransitRoutes
from geocage.terrain.read import Terrain

__all__ = ["assign_transits"]

logger = logging.getLogger(__name__)

_FIRST_NEAREST = 3  # vehicles routed first to each station, nearest by the bound


def assign_transits(
    terrain: Terrain,
    starts_xyz_m: np.ndarray,
    targets_xyz_m: np.ndarray,
    *,
    speed_m_s: float,
    snap_targets: bool = False,
) -> tuple[TransitRoutes, Assignment]:
    """Routes and the bottleneck assignment of vehicles to targets, routing only what can matter.

    The same as ``routes = transit_routes(terrain, starts, targets,
    speed_m_s=..., allow_unreachable=True, snap_targets=...)`` followed by
    ``assign_vehicles(routes.eta_s)``, except that ``routes.eta_s`` holds a
    lower bound (and ``routes.exact`` is False, the path None) for the pairs
    proven slower than the bottleneck without being routed. See the module
    notes for why the assignment is the same.

    Raises
    ------
    InputError
        As :func:`geocage.reach.fields.transit_routes`.
    InfeasibleError
        As :func:`geocage.fleet.assign.assign_vehicles` (too few vehicles, a
        station no vehicle can reach, a group of stations reached by too few).
    """
    problem = TransitProblem(
        terrain, starts_xyz_m, targets_xyz_m, speed_m_s=speed_m_s, snap_targets=snap_targets
    )
    n_v, n_t = problem.shape
    bound = problem.lower_bound_s
    eta = bound.copy()
    length = np.full((n_v, n_t), np.inf)
    paths: list[list[np.ndarray | None]] = [[None] * n_t for _ in range(n_v)]
    routed = ~np.isfinite(bound)  # no route: inf is exact
    todo = np.zeros((n_v, n_t), dtype=bool)
    if n_v and n_t:
        nearest = np.argsort(bound, axis=0, kind="stable")[: min(_FIRST_NEAREST, n_v)]
        todo[nearest, np.arange(n_t)[None, :]] = True
    todo &= ~routed
    rounds = 0
    while True:
        pairs = np.argwhere(todo)
        got, found = problem.route(pairs)
        for (i, j), value, path in zip(pairs.tolist(), got, found, strict=True):
            length[i, j] = value
            paths[i][j] = path
        eta[todo] = got / problem.speed_m_s
        routed |= todo
        rounds += 1
        assignment = assign_vehicles(eta)
        todo = ~routed & (eta <= assignment.bottleneck_eta_s)
        if not todo.any():
            break
    logger.info(
        "assign transits: %d of %d pairs routed in %d rounds, bottleneck %.1f s",
        int((routed & np.isfinite(bound)).sum()), n_v * n_t, rounds, assignment.bottleneck_eta_s,
    )  # fmt: skip
    routes = TransitRoutes(
        eta_s=eta,
        length_m=np.where(routed, length, eta * problem.speed_m_s),
        speed_m_s=problem.speed_m_s,
        paths=tuple(tuple(row) for row in paths),
        exact=routed.copy(),
    )
    return routes, assignment
