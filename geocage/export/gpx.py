"""Vehicle routes: each vehicle's waypoints, and ``routes.gpx`` that carries them.

A vehicle's route is its transit simplified in 3-D (Ramer-Douglas-Peucker
within ``tolerance_m``, start and station always kept, :func:`route_xyz_m`),
one leg per phase in which it has a station (:func:`vehicle_route`).
``routes.gpx`` holds one GPX 1.1 ``<rte>`` per vehicle with ``ele`` =
-depth_m (:func:`gpx_tree`, :func:`write_gpx`). The routes live here, beside
the file that is nothing but them; :mod:`geocage.export.qgc` turns the same
routes into QGroundControl missions.

References: GPX 1.1 (Topografix); Ramer 1972, Douglas & Peucker 1973.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from lxml import etree

from geocage.errors import InputError
from geocage.export.common import (
    _auv_ids,
    _depth,
    _fleet_ids,
    _iso_z,
    _lonlat,
    _transformer,
    _transit_of,
    _vehicle_xyz,
    mission_sets,
    write_atomic,
)
from geocage.model import Plan

__all__ = ["gpx_tree", "route_xyz_m", "vehicle_route", "write_gpx"]

logger = logging.getLogger(__name__)

GPX_NS = "http://www.topografix.com/GPX/1/1"


# ---------------------------------------------------------------- routes


def vehicle_route(plan: Plan, auv_id: int, *, tolerance_m: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """One vehicle's waypoints through every phase, and which of them are holds.

    Each phase in which the vehicle has a station adds its leg
    (:func:`route_xyz_m`); a later leg starts where the previous one held,
    so its first vertex is not repeated. A capturing station with a shrink
    (``Station.capture_xyz_m``) adds one more hold where the shrink ends.

    Returns
    -------
    route : ndarray, shape (n, 3)
        (x_m, y_m, depth_m) in the work CRS.
    holds : ndarray of bool, shape (n,)
        True at the station ending each leg (and at the end of a shrink).
    """
    legs = []
    for phase in plan.phases:
        station = next((s for s in phase.stations if s.auv_id == auv_id), None)
        if station is not None:
            leg = route_xyz_m(phase, auv_id, tolerance_m=tolerance_m)
            holds = np.arange(len(leg)) == len(leg) - 1
            if station.capture_xyz_m is not None:  # the shrink: straight on to the capture radius
                leg, holds = np.vstack([leg, station.capture_xyz_m]), np.r_[holds, True]
            legs.append((leg, holds))
    if not legs:
        msg = f"vehicle {auv_id} has no station in the plan; use one of {_fleet_ids(plan)}"
        raise InputError(msg)
    points, holds = [legs[0][0]], [legs[0][1]]
    for leg, hold in legs[1:]:
        skip = 1 if len(leg) > 1 else 0  # a later leg starts where the previous one held
        points.append(leg[skip:])
        holds.append(hold[skip:])
    return np.vstack(points), np.concatenate(holds)


_SAME_M = 0.01  # a dropped vertex lies this close to the kept route across it, or the route is shallower


def _rdp_keep(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Boolean mask of the vertices a Ramer-Douglas-Peucker simplification keeps, safely.

    A vertex is dropped only if the straight route across it passes within
    ``tolerance_m`` in 3-D, within a centimetre horizontally and no deeper
    than the vertex. The planner checked its transit's legs against land
    and the seabed; the simplified route then runs over exactly those legs
    (only samples along a straight leg go), never deeper, so it cannot cut
    a shore's corner or dip into a shoal. (A plain 3-D tolerance of 5 m let
    a Medes route cut a land cell by its corner.)
    """
    keep = np.zeros(len(points), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = points[i], points[j]
        ab = b - a
        rel = points[i + 1 : j] - a
        denom = float(ab @ ab)
        t = np.clip(rel @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(rel))
        off3 = np.linalg.norm(rel - np.outer(t, ab), axis=1) - tolerance_m
        ab2 = ab[:2]
        denom2 = float(ab2 @ ab2)
        t2 = np.clip(rel[:, :2] @ ab2 / denom2, 0.0, 1.0) if denom2 > 0 else np.zeros(len(rel))
        off2 = np.linalg.norm(rel[:, :2] - np.outer(t2, ab2), axis=1) - _SAME_M
        deeper = (a[2] + t2 * ab[2]) - points[i + 1 : j, 2] - _SAME_M  # the route across, below the vertex
        worst = np.maximum(np.maximum(off3, off2), deeper)
        k = int(np.argmax(worst))
        if worst[k] > 0:
            keep[i + 1 + k] = True
            stack.extend([(i, i + 1 + k), (i + 1 + k, j)])
    return keep


def route_xyz_m(plan: Plan, auv_id: int, *, tolerance_m: float = 5.0) -> np.ndarray:
    """The waypoints of one vehicle: its transit simplified in 3-D, ending at its station.

    Parameters
    ----------
    plan : Plan
    auv_id : int
        A vehicle with a station in ``plan``.
    tolerance_m : float
        Largest distance (metres, 3-D) between the transit and the simplified
        route. The start and the station are always kept.

    Returns
    -------
    ndarray, shape (n, 3)
        (x_m, y_m, depth_m) in the work CRS; row 0 is the start (or the
        station alone if the vehicle has no transit), the last row is where
        the vehicle holds.

    Raises
    ------
    InputError
        If ``auv_id`` has no station or ``tolerance_m`` is negative.
    """
    station = next((s for s in plan.stations if s.auv_id == auv_id), None)
    if station is None:
        msg = f"vehicle {auv_id} has no station in the plan; use one of {_auv_ids(plan)}"
        raise InputError(msg)
    if not tolerance_m >= 0:
        msg = f"route tolerance_m {tolerance_m}; must be >= 0"
        raise InputError(msg)
    hold = np.array(_vehicle_xyz(station), dtype=float)
    transit = _transit_of(plan, auv_id)
    if transit is None or len(transit.path_xyz_m) == 0:
        return hold[None, :]
    path = np.asarray(transit.path_xyz_m, dtype=float)
    if np.linalg.norm(path[-1] - hold) <= max(tolerance_m, 1.0):
        path = np.vstack([path[:-1], hold])
    else:
        path = np.vstack([path, hold])
    if len(path) > 2:
        path = path[_rdp_keep(path, tolerance_m)]
    return path


# ---------------------------------------------------------------- GPX


def gpx_tree(plan: Plan, *, created: datetime | None = None, tolerance_m: float = 5.0) -> etree._ElementTree:
    """The plan's routes as a GPX 1.1 document (an lxml ElementTree).

    One ``<rte>`` per vehicle and phase (``auv<K>``, or ``auv<K>-phase<N>-contain``
    / ``-capture`` in a plan with several phases, as the mission sets of
    :func:`geocage.export.common.mission_sets`; its ``<desc>`` says the phase
    and when it is flown) whose ``<rtept>`` are the waypoints of
    :func:`route_xyz_m`, each with ``<ele>`` = -depth_m, a ``<name>`` and
    ``<desc>depth … m</desc>``. ``<metadata>`` holds the
    creation time (``created``, default now) and the bounds of all points.
    """
    tf = _transformer(plan)
    gpx = etree.Element(f"{{{GPX_NS}}}gpx", nsmap={None: GPX_NS}, version="1.1", creator="geocage")
    meta = etree.SubElement(gpx, f"{{{GPX_NS}}}metadata")
    etree.SubElement(meta, f"{{{GPX_NS}}}name").text = f"geocage {plan.cage_type} plan"
    etree.SubElement(
        meta, f"{{{GPX_NS}}}desc"
    ).text = "Vehicle routes from start to station; ele is minus the depth in metres"
    stamp = (created or datetime.now(UTC)).replace(microsecond=0)
    etree.SubElement(meta, f"{{{GPX_NS}}}time").text = _iso_z(stamp)
    bounds = etree.SubElement(meta, f"{{{GPX_NS}}}bounds")
    all_lon, all_lat = [], []
    sets = mission_sets(plan)
    for mset, k in ((m, k) for m in sets for k in m.auv_ids):
        route, holds = vehicle_route(mset.plan, k, tolerance_m=tolerance_m)
        lon, lat = _lonlat(tf, route[:, 0], route[:, 1])
        rte = etree.SubElement(gpx, f"{{{GPX_NS}}}rte")
        etree.SubElement(rte, f"{{{GPX_NS}}}name").text = (
            f"auv{k}-{mset.label}" if len(sets) > 1 else f"auv{k}"
        )
        etree.SubElement(rte, f"{{{GPX_NS}}}desc").text = (
            f"{mset.cage_type} phase {mset.number}: fly from {_iso_z(mset.start_time)}, "
            f"on station by {_iso_z(mset.close_time)}"
        )
        etree.SubElement(rte, f"{{{GPX_NS}}}number").text = str(k)
        for i, (x, y, d) in enumerate(zip(lon, lat, route[:, 2], strict=True)):
            depth = _depth(d, f"route of vehicle {k}")
            pt = etree.SubElement(rte, f"{{{GPX_NS}}}rtept", lat=f"{y:.6f}", lon=f"{x:.6f}")
            etree.SubElement(pt, f"{{{GPX_NS}}}ele").text = f"{-depth or 0.0:.2f}"
            etree.SubElement(pt, f"{{{GPX_NS}}}name").text = f"auv{k}-{'station' if holds[i] else i}"
            etree.SubElement(pt, f"{{{GPX_NS}}}desc").text = f"depth {depth:.2f} m"
        all_lon.extend(lon)
        all_lat.extend(lat)
    if all_lon:
        for key, value in (
            ("minlat", min(all_lat)),
            ("minlon", min(all_lon)),
            ("maxlat", max(all_lat)),
            ("maxlon", max(all_lon)),
        ):
            bounds.set(key, f"{value:.6f}")
    else:
        meta.remove(bounds)
    return etree.ElementTree(gpx)


def write_gpx(
    plan: Plan, path: Path | str, *, created: datetime | None = None, tolerance_m: float = 5.0
) -> Path:
    """Write ``routes.gpx`` (GPX 1.1, one route per vehicle; see :func:`gpx_tree`).

    Returns
    -------
    Path
        The written file.
    """
    tree = gpx_tree(plan, created=created, tolerance_m=tolerance_m)
    raw = etree.tostring(tree, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    out = write_atomic(path, raw)
    logger.debug("wrote %s: %d routes", out, len(tree.getroot()) - 1)
    return out
