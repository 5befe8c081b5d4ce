"""Bottleneck assignment of vehicles to stations ("Reachable Cages").

A cage is complete only when every vehicle is on its station, so the time
that matters is the *latest* arrival: the Linear Bottleneck Assignment
Problem (LBAP) of the paper, ``min_f max_a C(a, f(a))``. Among the
assignments that reach that optimum, the one with the least total travel is
chosen, which saves energy and breaks ties deterministically.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import maximum_bipartite_matching, min_weight_full_bipartite_matching

from geocage.errors import InfeasibleError, InputError

__all__ = ["Assignment", "assign_vehicles"]

logger = logging.getLogger(__name__)

# An eta of exactly 0 must still be an edge for the sparse matcher, which drops
# explicit zeros; the smallest positive double keeps it without changing sums.
_TINY = np.finfo(np.float64).tiny
# Above this share of allowed pairs the dense solver is faster than the sparse one.
_DENSE_SHARE = 0.25


@dataclass(frozen=True, slots=True, eq=False)
class Assignment:
    """Which vehicle goes to which station.

    Attributes
    ----------
    station_vehicle : ndarray of int, shape (n_stations,)
        The vehicle index assigned to each station.
    bottleneck_eta_s : float
        The latest arrival, ``max_j eta[station_vehicle[j], j]``: when the
        cage is complete. 0.0 when there are no stations.
    total_eta_s : float
        Sum of the assigned etas, least among bottleneck-optimal assignments.
    unused_vehicles : ndarray of int
        Vehicles with no station, ascending.
    """

    station_vehicle: np.ndarray
    bottleneck_eta_s: float
    total_eta_s: float
    unused_vehicles: np.ndarray

    def __post_init__(self) -> None:
        used = np.asarray(self.station_vehicle)
        if np.unique(used).size != used.size:
            msg = f"station_vehicle {used.tolist()} gives a vehicle two stations"
            raise InputError(msg)
        if np.intersect1d(used, self.unused_vehicles).size:
            msg = "a vehicle is both assigned and unused"
            raise InputError(msg)


def _check_eta(eta_s: np.ndarray) -> np.ndarray:
    eta = np.asarray(eta_s, dtype=float)
    if eta.ndim != 2:
        msg = f"eta_s must be a 2-D (n_vehicles, n_stations) array, got shape {eta.shape}"
        raise InputError(msg)
    if np.isnan(eta).any() or (eta < 0).any():
        i, j = np.argwhere(np.isnan(eta) | (eta < 0))[0]
        msg = f"eta_s[{i}, {j}] = {eta[i, j]}: etas must be >= 0 seconds (inf = cannot reach)"
        raise InputError(msg)
    return eta


def assign_vehicles(eta_s: np.ndarray) -> Assignment:
    """Assign one distinct vehicle to every station, minimising the latest arrival.

    Parameters
    ----------
    eta_s : array_like, shape (n_vehicles, n_stations)
        Travel time of each vehicle to each station; ``inf`` where the vehicle
        cannot reach the station. More vehicles than stations is allowed (the
        assignment chooses which go).

    Returns
    -------
    Assignment

    Raises
    ------
    InputError
        ``eta_s`` is not 2-D, or holds NaN or a negative value.
    InfeasibleError
        Fewer vehicles than stations; a station no vehicle can reach; or a
        group of stations that together can be reached by too few vehicles.

    Notes
    -----
    Exact. The bottleneck is the smallest eta value ``b`` for which the
    bipartite graph of pairs with ``eta <= b`` has a matching that covers
    every station (``scipy.sparse.csgraph.maximum_bipartite_matching``,
    Hopcroft-Karp). It is found by bisection over the sorted distinct etas,
    starting from the lower bound ``max_j min_i eta[i, j]`` and growing the
    candidate set by doubling, so only the smallest etas are ever sorted.
    The least total among assignments with every eta ``<= b`` is then a
    minimum-weight full matching of that graph (LAPJVsp,
    ``min_weight_full_bipartite_matching``, or ``linear_sum_assignment`` with
    forbidden pairs set to inf when the graph is dense). See R. E. Burkard,
    M. Dell'Amico, S. Martello, *Assignment Problems*, SIAM 2009, ch. 6.

    Examples
    --------
    >>> a = assign_vehicles([[1.0, 9.0], [2.0, 3.0], [4.0, 1.0]])
    >>> a.station_vehicle.tolist(), a.bottleneck_eta_s, a.total_eta_s
    ([0, 2], 1.0, 2.0)
    """
    eta = _check_eta(eta_s)
    n_vehicles, n_stations = eta.shape
    if n_stations == 0:
        return Assignment(np.zeros(0, dtype=np.int64), 0.0, 0.0, np.arange(n_vehicles))
    if n_vehicles < n_stations:
        msg = (
            f"the cage needs {n_stations} vehicles, the fleet has {n_vehicles}: add {n_stations - n_vehicles}"
        )
        raise InfeasibleError(msg)
    cost = np.ascontiguousarray(eta.T)  # rows are stations
    nearest = cost.min(axis=1)
    lost = np.flatnonzero(~np.isfinite(nearest))
    if lost.size:
        msg = (
            f"no vehicle can reach station(s) {lost.tolist()}: give them a reachable "
            "position or add a vehicle that can reach them"
        )
        raise InfeasibleError(msg)
    bottleneck = _bottleneck(cost, float(nearest.max()))
    station_vehicle = _least_total(cost, bottleneck)
    total = float(cost[np.arange(n_stations), station_vehicle].sum())
    unused = np.setdiff1d(np.arange(n_vehicles), station_vehicle)
    logger.debug(
        "assignment: %d stations, %d vehicles, bottleneck %.1f s, total %.1f s",
        n_stations,
        n_vehicles,
        bottleneck,
        total,
    )
    return Assignment(station_vehicle.astype(np.int64), bottleneck, total, unused)


def _full_matching(cost: np.ndarray, limit: float) -> np.ndarray:
    """Vehicle matched to each station using only pairs with cost <= limit (-1 if none)."""
    graph = sparse.csr_array(cost <= limit)
    return maximum_bipartite_matching(graph, perm_type="column")


def _bottleneck(cost: np.ndarray, lower: float) -> float:
    """Smallest eta value at which every station can be matched."""
    n_stations = cost.shape[0]
    if (_full_matching(cost, lower) >= 0).all():
        return lower
    pool = cost[np.isfinite(cost) & (cost > lower)]
    if pool.size == 0:
        _raise_hall(cost)
    size = 4 * n_stations
    while True:
        values = np.unique(pool if size >= pool.size else np.partition(pool, size - 1)[:size])
        if (_full_matching(cost, values[-1]) >= 0).all():
            break
        if size >= pool.size:
            _raise_hall(cost)
        size *= 4
    lo, hi = -1, values.size - 1  # values[hi] is feasible, lower is not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if (_full_matching(cost, values[mid]) >= 0).all():
            hi = mid
        else:
            lo = mid
    return float(values[hi])


def _least_total(cost: np.ndarray, bottleneck: float) -> np.ndarray:
    """Vehicle of each station: least total cost among pairs with cost <= bottleneck."""
    allowed = cost <= bottleneck
    if allowed.mean() > _DENSE_SHARE:
        rows, cols = linear_sum_assignment(np.where(allowed, cost, np.inf))
    else:
        r, c = np.nonzero(allowed)
        weights = np.maximum(cost[r, c], _TINY)
        graph = sparse.csr_array((weights, (r, c)), shape=cost.shape)
        rows, cols = min_weight_full_bipartite_matching(graph)
    out = np.empty(cost.shape[0], dtype=np.int64)
    out[rows] = cols
    return out


def _raise_hall(cost: np.ndarray) -> None:
    """Raise InfeasibleError naming stations that too few vehicles can reach.

    From a maximum matching of all reachable pairs, the stations reachable by
    alternating paths from an unmatched station form a set S whose vehicles
    N(S) number fewer than S (Hall's theorem, via König's construction).
    """
    reach = np.isfinite(cost)
    match = _full_matching(cost, float(cost[reach].max()))
    vehicle_station = np.full(cost.shape[1], -1)
    vehicle_station[match[match >= 0]] = np.flatnonzero(match >= 0)
    stations = set(np.flatnonzero(match < 0).tolist())
    vehicles: set[int] = set()
    frontier = list(stations)
    while frontier:
        s = frontier.pop()
        for v in np.flatnonzero(reach[s]).tolist():
            if v not in vehicles:
                vehicles.add(v)
                t = int(vehicle_station[v])
                if t >= 0 and t not in stations:
                    stations.add(t)
                    frontier.append(t)
    msg = (
        f"stations {sorted(stations)} can only be reached by vehicles {sorted(vehicles)}: "
        f"{len(vehicles)} vehicle(s) for {len(stations)} stations; add "
        f"{len(stations) - len(vehicles)} vehicle(s) that can reach them"
    )
    raise InfeasibleError(msg)
