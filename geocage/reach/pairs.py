"""Routing a fleet to targets pair by pair: :func:`geocage.reach.fields.transit_routes`, on demand.

:class:`TransitProblem` checks and locates the starts and targets once and
then routes any chosen (vehicle, target) pairs exactly as
:func:`~geocage.reach.fields.transit_routes` routes all of them (grid path,
string pulling, depth profile; see its notes), and gives a cheap lower bound
of every pair's ETA (:attr:`TransitProblem.lower_bound_s`). A fleet of
thousands routed to dozens of stations needs only the few pairs a bottleneck
assignment can use: :func:`geocage.fleet.routing.assign_transits` routes
those and proves the others slower than the bottleneck with the bound.
:func:`~geocage.reach.fields.transit_routes` is :meth:`TransitProblem.routes`
of every pair.
"""

from __future__ import annotations

import logging
import math

import numpy as np

import geocage.reach.kernels as kernels
from geocage.reach.points import (
    _KNOWN_WATER_FIX,
    _check_points,
    _check_speed,
    _fractional_rc,
    _locate,
    _raise_unreachable,
    _start_cells,
)
from geocage.reach.routes import TransitRoutes, _depth_profiles, _horizontal_route, off_land_graph
from geocage.reach.transit import FIELD_MAX_STARTS, TransitField, field_for
from geocage.terrain.read import Terrain

__all__ = ["TransitProblem"]

logger = logging.getLogger(__name__)

# The lower bound is shrunk by this much (relative, plus 1 um) so float round-off in the
# route's own length (its end points go through the grid transform) never puts it above.
_BOUND_SHRINK = 1e-9


class TransitProblem:
    """Vehicles' starts and targets located on a terrain, routed pair by pair on demand.

    Parameters
    ----------
    terrain, starts_xyz_m, targets_xyz_m, speed_m_s, snap_targets
        As :func:`geocage.reach.fields.transit_routes`.

    Raises
    ------
    InputError
        As :func:`~geocage.reach.fields.transit_routes`: a start or target
        outside the grid or not in known water, bad shapes or speed.
    """

    def __init__(
        self,
        terrain: Terrain,
        starts_xyz_m: np.ndarray,
        targets_xyz_m: np.ndarray,
        *,
        speed_m_s: float,
        snap_targets: bool = False,
    ) -> None:
        self.terrain = terrain
        self.speed_m_s = _check_speed(speed_m_s, "vehicle")
        self.starts = _check_points(starts_xyz_m, "start")
        self.targets = _check_points(targets_xyz_m, "target")
        self.start_rc = _fractional_rc(terrain, self.starts[:, 0], self.starts[:, 1])
        self.target_rc = _fractional_rc(terrain, self.targets[:, 0], self.targets[:, 1])
        self.start_cells = _start_cells(terrain, self.start_rc)
        #: (n_vehicles,) index of each vehicle's start point among the distinct ones
        self.start_point = np.unique(self.starts, axis=0, return_inverse=True)[1].reshape(-1)
        self.graph = off_land_water_graph(terrain, kernels.water_graph(terrain.water))
        n_cols = terrain.shape[1]
        label = self.graph.labels
        self.start_idx = np.array(self.start_cells, dtype=np.int64).reshape(-1, 2) @ np.array([n_cols, 1])
        start_label = np.asarray(label[self.start_idx], dtype=np.int64)
        reachable = np.isin(label, np.unique(start_label)).reshape(terrain.shape) & terrain.water
        self.target_cells = [
            _locate(
                terrain, p, terrain.water, f"target {j}", _KNOWN_WATER_FIX,
                snap=True, prefer=reachable if snap_targets else None,
            )
            for j, p in enumerate(self.target_rc)
        ]  # fmt: skip
        target_label = np.array([label[r * n_cols + c] for r, c in self.target_cells], dtype=np.int64)
        #: (n_vehicles, n_targets) True where a grid path exists (same body of known water)
        self.connected = start_label[:, None] == target_label[None, :]
        self._field: TransitField | None = None
        self._target_field: TransitField | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(n_vehicles, n_targets)."""
        return len(self.starts), len(self.targets)

    @property
    def lower_bound_s(self) -> np.ndarray:
        """(n_vehicles, n_targets) lower bounds of the ETAs: the straight 3-D line at full speed.

        A route runs from the start point to the target point (their own x, y
        and depth), so it is never shorter than the segment between them;
        ``inf`` where no route exists. Shrunk by a relative 1e-9 (and 1 um) so
        the bound stays at or below the route's own float length.
        """
        d = np.linalg.norm(self.starts[:, None, :] - self.targets[None, :, :], axis=2)
        bound = np.maximum(d * (1.0 - _BOUND_SHRINK) - 1e-6, 0.0) / self.speed_m_s
        return np.where(self.connected, bound, np.inf)

    def _grid_paths(self, pairs: np.ndarray) -> list[np.ndarray | None]:
        """Cell paths start -> target of ``pairs`` ((k, 2) vehicle, target), None if unreachable.

        At most :data:`~geocage.reach.transit.FIELD_MAX_STARTS` distinct starts:
        walked back from the fleet's kept :class:`~geocage.reach.transit.TransitField`.
        More: a bounded tree from each target of a pair, grown only until it
        reaches the starts of that target's pairs.
        """
        n_cols = self.terrain.shape[1]
        s_idx = self.start_idx
        t_idx = np.array([r * n_cols + c for r, c in self.target_cells], dtype=np.int64)
        if np.unique(s_idx).size <= FIELD_MAX_STARTS:
            if self._field is None:
                self._field = field_for(self.graph, n_cols, self.start_cells)
            wanted = np.unique(pairs[:, 1])
            table = self._field.grid_paths([self.target_cells[j] for j in wanted.tolist()])
            column = np.searchsorted(wanted, pairs[:, 1])
            return [table[i][c] for i, c in zip(pairs[:, 0].tolist(), column.tolist(), strict=True)]
        out: list[np.ndarray | None] = [None] * len(pairs)
        if self._target_field is None:
            self._target_field = TransitField(self.graph, n_cols, list(self.target_cells))
        for j in np.unique(pairs[:, 1]).tolist():
            rows = np.flatnonzero(pairs[:, 1] == j)
            paths = self._target_field.walk(int(t_idx[j]), s_idx[pairs[rows, 0]])
            for k, path in zip(rows.tolist(), paths, strict=True):
                out[k] = None if path is None else path[::-1]
        return out

    def route(self, pairs: np.ndarray, *, allow_unreachable: bool = True):
        """Length (m) and (n, 3) route of each (vehicle, target) pair; inf and None if unreachable.

        The same routes as :func:`~geocage.reach.fields.transit_routes` gives for these pairs.

        Raises
        ------
        InfeasibleError
            A pair has no route and ``allow_unreachable`` is False.
        """
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        # vehicles at one start point have one route to a target (a base of many vehicles):
        # route each (point, target) once, in the order the pairs first ask for it
        key = self.start_point[pairs[:, 0]] * max(self.shape[1], 1) + pairs[:, 1]
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        lengths, paths = self._route_distinct(pairs[first[order]], allow_unreachable)
        back = rank[inverse.reshape(-1)]
        return lengths[back], [paths[k] for k in back.tolist()]

    def _route_distinct(self, pairs: np.ndarray, allow_unreachable: bool):
        """:meth:`route` of pairs that are all distinct (start point, target)."""
        grid = self._grid_paths(pairs)
        lengths = np.full(len(pairs), np.inf)
        found = []
        for k, ((i, j), cells) in enumerate(zip(pairs.tolist(), grid, strict=True)):
            if cells is None:
                if not allow_unreachable:
                    _raise_unreachable(self.terrain, i, self.starts[i], j, self.targets[j])
                continue
            found.append(
                (k, i, j, _horizontal_route(self.terrain, self.start_rc[i], cells, self.target_rc[j]))
            )
        routes = _depth_profiles(
            self.terrain, [(i, j, xy) for _, i, j, xy in found], self.starts, self.targets
        )
        paths: list[np.ndarray | None] = [None] * len(pairs)
        for (k, _, _, _), path in zip(found, routes, strict=True):
            lengths[k] = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            paths[k] = path
        return lengths, paths

    def routes(self, *, allow_unreachable: bool = False) -> TransitRoutes:
        """:class:`TransitRoutes` of every pair: :func:`~geocage.reach.fields.transit_routes`.

        Raises
        ------
        InfeasibleError
            A pair has no route and ``allow_unreachable`` is False (the first
            such pair in vehicle-major order is named).
        """
        n_v, n_t = self.shape
        if not allow_unreachable and (~self.connected).any():
            i, j = np.argwhere(~self.connected)[0]
            _raise_unreachable(self.terrain, int(i), self.starts[i], int(j), self.targets[j])
        todo = np.argwhere(self.connected)
        got, paths = self.route(todo)
        length = np.full((n_v, n_t), np.inf)
        table: list[list[np.ndarray | None]] = [[None] * n_t for _ in range(n_v)]
        for (i, j), value, path in zip(todo.tolist(), got, paths, strict=True):
            length[i, j] = value
            table[i][j] = path
        eta = length / self.speed_m_s
        finite = np.isfinite(eta)
        longest = float(eta[finite].max()) if finite.any() else math.nan
        logger.info(
            "transit: %d vehicles x %d targets at %.2f m/s, %d reachable pairs, longest %.0f s",
            n_v, n_t, self.speed_m_s, int(finite.sum()), longest,
        )  # fmt: skip
        return TransitRoutes(
            eta_s=eta, length_m=length, speed_m_s=self.speed_m_s, paths=tuple(tuple(r) for r in table)
        )


def off_land_water_graph(terrain: Terrain, base: kernels.WaterGraph) -> kernels.WaterGraph:
    """``base`` without the hops that cross the coastline's land polygons (:func:`off_land_graph`).

    Kept in ``base``'s cache, so every routing of one terrain shares one graph
    (and its transit fields); its components are its own, so a start and a
    target the polygons separate are not "connected". ``base`` itself without
    polygons.

    Routes use only this graph, so a ``base`` larger than
    :data:`~geocage.reach.kernels.GRAPH_KEEP_BYTES` is filtered in place
    into it and released (:meth:`~geocage.reach.kernels.WaterGraph.release`;
    the fleet's arrival field, which runs on ``base``, rebuilds it if asked
    again): a plan never holds two graphs of the raster (0.9 GB each at
    9.6 M cells).
    """
    land = terrain.land_polygons
    if land is None:
        return base
    key = ("off_land", id(land))
    found = base.cache.get(key)
    if found is None or found[0] is not land:
        large = base.nbytes > kernels.GRAPH_KEEP_BYTES and base.release_ok
        graph = kernels.WaterGraph(
            base.digest + b"/off-land", off_land_graph(terrain, base.graph, in_place=large)
        )
        found = (land, graph)
        base.cache[key] = found
        if large:  # its arrays are the off-land graph's now (or it is that graph: released all the same)
            base.release()
    return found[1]
