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

:func:`nearest_transits` does the same for the fleet sizing's "each station
from its nearest start": a station's nearest vehicle by true ETA ``e_j`` is
known once every pair whose bound is at most the best routed ETA of that
station has been routed (any other pair's ETA is above its bound, hence above
``e_j``), and ties go to the lowest vehicle index, as ``argmin`` does.
"""

from __future__ import annotations

import logging

import numpy as np

from geocage.fleet.assign import Assignment, assign_vehicles
from geocage.reach.pairs import TransitProblem
from geocage.reach.routes import TransitRoutes
from geocage.terrain.read import Terrain

__all__ = ["assign_transits", "nearest_transits"]

logger = logging.getLogger(__name__)

_FIRST_NEAREST = 3  # vehicles routed first to each station, nearest by the bound


def _first_pairs(bound: np.ndarray, routed: np.ndarray) -> np.ndarray:
    """The few nearest vehicles of each target by the bound, not yet routed (a mask)."""
    n_v, n_t = bound.shape
    todo = np.zeros((n_v, n_t), dtype=bool)
    if n_v and n_t:
        nearest = np.argsort(bound, axis=0, kind="stable")[: min(_FIRST_NEAREST, n_v)]
        todo[nearest, np.arange(n_t)[None, :]] = True
    return todo & ~routed


class _Routing:
    """The ETA matrix of a :class:`TransitProblem`: bounds, replaced by routes pair by pair."""

    def __init__(self, problem: TransitProblem) -> None:
        self.problem = problem
        n_v, n_t = problem.shape
        self.bound = problem.lower_bound_s
        self.eta = self.bound.copy()
        self.length = np.full((n_v, n_t), np.inf)
        self.paths: list[list[np.ndarray | None]] = [[None] * n_t for _ in range(n_v)]
        self.routed = ~np.isfinite(self.bound)  # no route: inf is exact
        self.rounds = 0

    def route(self, todo: np.ndarray) -> None:
        """Route the pairs of the mask ``todo`` (none of them routed yet)."""
        pairs = np.argwhere(todo)
        got, found = self.problem.route(pairs)
        for (i, j), value, path in zip(pairs.tolist(), got, found, strict=True):
            self.length[i, j] = value
            self.paths[i][j] = path
        self.eta[todo] = got / self.problem.speed_m_s
        self.routed |= todo
        self.rounds += 1

    def routes(self) -> TransitRoutes:
        """The routes so far: exact where routed, the bound elsewhere (``exact`` says which)."""
        return TransitRoutes(
            eta_s=self.eta,
            length_m=np.where(self.routed, self.length, self.eta * self.problem.speed_m_s),
            speed_m_s=self.problem.speed_m_s,
            paths=tuple(tuple(row) for row in self.paths),
            exact=self.routed.copy(),
        )

    def log(self, what: str, value_s: float) -> None:
        """Log how few of the pairs were routed (the point of routing on demand), and the result."""
        n_v, n_t = self.problem.shape
        logger.debug(
            "%s: %d of %d pairs routed in %d rounds, %.1f s",
            what, int((self.routed & np.isfinite(self.bound)).sum()), n_v * n_t, self.rounds, value_s,
        )  # fmt: skip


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
    state = _Routing(problem)
    todo = _first_pairs(state.bound, state.routed)
    while True:
        state.route(todo)
        assignment = assign_vehicles(state.eta)
        todo = ~state.routed & (state.eta <= assignment.bottleneck_eta_s)
        if not todo.any():
            break
    state.log("assign transits, bottleneck", assignment.bottleneck_eta_s)
    return state.routes(), assignment


def nearest_transits(
    terrain: Terrain,
    starts_xyz_m: np.ndarray,
    targets_xyz_m: np.ndarray,
    *,
    speed_m_s: float,
    snap_targets: bool = False,
) -> tuple[TransitRoutes, np.ndarray]:
    """Routes and each target's nearest vehicle (by ETA), routing only the pairs that can be nearest.

    The fleet sizing's assignment (every start a base with as many vehicles
    as needed, so a vehicle index may serve several targets): the same as
    ``routes = transit_routes(..., allow_unreachable=True)`` and
    ``argmin(routes.eta_s, axis=0)`` (the lowest index among equal ETAs;
    vehicle 0 for a target no vehicle reaches), except that ``routes.eta_s``
    holds a lower bound where ``routes.exact`` is False (pairs proven slower
    than their target's nearest without being routed).

    Raises
    ------
    InputError
        As :func:`geocage.reach.fields.transit_routes`.
    """
    problem = TransitProblem(
        terrain, starts_xyz_m, targets_xyz_m, speed_m_s=speed_m_s, snap_targets=snap_targets
    )
    state = _Routing(problem)
    todo = _first_pairs(state.bound, state.routed)
    while todo.any():
        state.route(todo)
        best = np.where(state.routed, state.eta, np.inf).min(axis=0, initial=np.inf)
        todo = ~state.routed & (state.bound <= best[None, :])
    # every pair left unrouted has ETA >= bound > its target's best: argmin over the routed is exact
    station_vehicle = np.argmin(np.where(state.routed, state.eta, np.inf), axis=0)
    n_t = problem.shape[1]
    slowest = float(np.max(state.eta[station_vehicle, np.arange(n_t)], initial=0.0))
    state.log("nearest transits, slowest station", slowest)
    return state.routes(), station_vehicle
