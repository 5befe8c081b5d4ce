"""Write QGroundControl ``.plan`` missions (ArduSub): one per vehicle and phase.

A QGroundControl ``.plan`` holds exactly one mission, and QGroundControl keeps
one plan per vehicle: with several vehicles connected the user picks a vehicle
in the Plan view, opens that vehicle's file and uploads it. A single
``mission.plan`` can therefore not describe a fleet, and a file holding one
vehicle's mission under a fleet-wide name would be uploaded to the wrong
vehicle sooner or later. geocage writes one complete plan per vehicle,
``mission-auv<K>.plan`` (K = ``auv_id``), and no ``mission.plan``
(CONTRACT.md: "one file per vehicle").

Phases (Algorithm 1). A plan with a containing and a capturing cage is two
mission sets (:func:`geocage.export.common.mission_sets`), each in its own
folder and flown at its own time: ``phase1-contain/`` from the deployment,
``phase2-capture/`` at the capture's sighting, from where the vehicles then
are (its missions start there). A single-phase plan keeps its missions at
the top of the output folder.

Each mission starts with a change-speed item (MAV_CMD_DO_CHANGE_SPEED, ground
speed = the fleet speed the ETAs assume), then the vehicle's transit route
simplified in 3-D (Ramer-Douglas-Peucker, ``tolerance_m``;
:func:`geocage.export.gpx.vehicle_route`) as MAV_CMD_NAV_WAYPOINT items in
MAV_FRAME_GLOBAL_RELATIVE_ALT with the altitude ``-depth_m`` relative to a
home at the sea surface (the vehicle's start), to its station. There it
holds *until released*: a MAV_CMD_NAV_LOITER_UNLIM at the station, so the
wall stays manned until the operator starts the next set (or recovers the
vehicle); no hidden timeout. With ``hold_s`` (config ``[missions] hold_s``)
the station waypoint holds that long instead and the mission then ends. A
capturing station first holds until the cage's last vehicle has arrived
(the largest ETA of its phase less its own), so the shrink starts together,
then flies straight to where the shrink ends and holds there the same way.
A vehicle with a cone sensor turns to face its station
(MAV_CMD_CONDITION_YAW, absolute heading from true north, which ArduSub runs
with the next navigation item, the hold), so its cone looks at the wall.
``routes.gpx`` (:mod:`geocage.export.gpx`) carries the same routes.

References: the QGroundControl developer guide, "Plan File Format"; MAVLink
MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_DO_CHANGE_SPEED,
MAV_CMD_CONDITION_YAW.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

from geocage.errors import InputError
from geocage.export.common import (
    DEGREE_DECIMALS,
    _depth,
    _heading_deg,
    _lonlat,
    _transformer,
    _transit_of,
    mission_sets,
    write_atomic,
)
from geocage.export.gpx import vehicle_route
from geocage.model import Plan, Transit

__all__ = [
    "hold_headings",
    "qgc_plan",
    "qgc_plan_name",
    "write_qgc_plan",
    "write_qgc_plans",
]

logger = logging.getLogger(__name__)

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_CONDITION_YAW = 115
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0  # frame of the yaw and speed items (ArduPilot reads no position from them)
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SUBMARINE = 12
QGC_ALTITUDE_MODE_RELATIVE = 1  # QGroundControlQmlGlobal::AltitudeModeRelative
SPEED_TYPE_GROUND = 1  # MAV_CMD_DO_CHANGE_SPEED param1: ground speed
MAX_HOLD_S = 65535.0  # ArduPilot stores a waypoint's hold time in 16 bits


def qgc_plan_name(auv_id: int) -> str:
    """File name of one vehicle's QGroundControl plan: ``mission-auv<K>.plan``."""
    return f"mission-auv{auv_id}.plan"


def _nav_item(
    seq: int, command: int, lat: float, lon: float, depth_m: float, p1: float, p2: float
) -> dict[str, Any]:
    altitude = -depth_m or 0.0
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": altitude,
        "AltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
        "autoContinue": True,
        "command": command,
        "doJumpId": seq,
        "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
        # waypoint: hold s, acceptance radius m; loiter: empty, empty; then radius 0, yaw null (keep)
        "params": [p1, p2, 0, None, lat, lon, altitude],
        "type": "SimpleItem",
    }


def _qgc_item(
    seq: int, lat: float, lon: float, depth_m: float, hold_s: float, acceptance_radius_m: float
) -> dict[str, Any]:
    return _nav_item(seq, MAV_CMD_NAV_WAYPOINT, lat, lon, depth_m, hold_s, acceptance_radius_m)


def _qgc_loiter_item(seq: int, lat: float, lon: float, depth_m: float) -> dict[str, Any]:
    """Hold here until the operator starts another mission (MAV_CMD_NAV_LOITER_UNLIM)."""
    return _nav_item(seq, MAV_CMD_NAV_LOITER_UNLIM, lat, lon, depth_m, 0, 0)


def _qgc_command_item(seq: int, command: int, params: list[float]) -> dict[str, Any]:
    return {
        "autoContinue": True,
        "command": command,
        "doJumpId": seq,
        "frame": MAV_FRAME_GLOBAL,
        "params": params,
        "type": "SimpleItem",
    }


def _qgc_yaw_item(seq: int, heading_deg: float) -> dict[str, Any]:
    # heading deg from true north, rate (0: default), direction (0: shortest), absolute
    return _qgc_command_item(seq, MAV_CMD_CONDITION_YAW, [round(heading_deg % 360.0, 2), 0, 0, 0, 0, 0, 0])


def _qgc_speed_item(seq: int, speed_m_s: float) -> dict[str, Any]:
    # speed type (ground), speed m/s, throttle (-1: no change), unused
    return _qgc_command_item(seq, MAV_CMD_DO_CHANGE_SPEED, [SPEED_TYPE_GROUND, speed_m_s, -1, 0, 0, 0, 0])


def hold_headings(plan: Plan, auv_id: int) -> list[float | None]:
    """Heading (degrees from true north) a vehicle must face at each of its holds, None for a sphere.

    A cone sensor looks along its axis, from the vehicle to its station: the
    vehicle faces that way while it holds. One entry per phase in which the
    vehicle has a station, as the holds of :func:`geocage.export.gpx.vehicle_route`.
    """
    cone = plan.summary.get("sensor_shape") == "cone"
    tf, out = _transformer(plan), []
    for phase in plan.phases:
        station = next((s for s in phase.stations if s.auv_id == auv_id), None)
        if station is not None:
            out.append(_heading_deg(tf, station) if cone and phase.cage_type == "containing" else None)
    return out


def _holds(plan: Plan, auv_id: int, hold_s: float) -> list[tuple[float, float | None]]:
    """(hold s, heading) at each hold of :func:`geocage.export.gpx.vehicle_route`, in order.

    A station holds ``hold_s``, facing its heading (:func:`hold_headings`).
    A capturing station with a shrink holds until the last vehicle of its
    cage has arrived (the largest ETA of the phase less its own, so that the
    shrink starts together), then moves on to where the shrink ends and holds
    ``hold_s`` there.
    """
    headings = iter(hold_headings(plan, auv_id))
    out: list[tuple[float, float | None]] = []
    for phase in plan.phases:
        station = next((s for s in phase.stations if s.auv_id == auv_id), None)
        if station is None:
            continue
        heading = next(headings)
        if station.capture_xyz_m is None:
            out.append((hold_s, heading))
            continue
        etas = [s.eta_s for s in phase.stations if s.eta_s is not None and math.isfinite(s.eta_s)]
        own = station.eta_s if station.eta_s is not None and math.isfinite(station.eta_s) else 0.0
        wait = min(max(max(etas, default=own) - own, 0.0), MAX_HOLD_S)
        out += [(round(wait, 1), heading), (hold_s, None)]
    return out


def _qgc_speed_m_s(plan: Plan, transit: Transit | None) -> float:
    """The fleet speed the ETAs assume: the summary's ``fleet_speed_m_s``, else the transit's own."""
    speed = plan.summary.get("fleet_speed_m_s")
    if isinstance(speed, int | float) and not isinstance(speed, bool) and math.isfinite(speed) and speed > 0:
        return round(float(speed), 2)
    if transit is None or not transit.eta_s > 0 or not transit.length_m > 0:
        return 1.0
    return round(float(transit.length_m / transit.eta_s), 2)


def qgc_plan(
    plan: Plan,
    auv_id: int,
    *,
    home: tuple[float, float] | None = None,
    hold_s: float | None = None,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> dict[str, Any]:
    """One vehicle's QGroundControl plan (ArduSub) as a JSON-ready dict.

    ``plan`` has one phase; a plan with several is flown as one mission set
    per phase (:func:`write_qgc_plans`; :func:`geocage.export.common.mission_sets`
    gives each phase alone).

    Parameters
    ----------
    plan : Plan
    auv_id : int
        The vehicle.
    home : (lon, lat), optional
        Planned home position at the sea surface; default the vehicle's start
        (the first vertex of its transit), which is then not repeated as a
        waypoint. With an explicit ``home`` the start is the first waypoint.
    hold_s : float or None
        None (the default): the vehicle holds at its (last) station until
        released, a MAV_CMD_NAV_LOITER_UNLIM there. A number: the station
        waypoint holds that many seconds (MAV_CMD_NAV_WAYPOINT param1,
        0 to 65535) and the mission ends.
    acceptance_radius_m : float
        Waypoint acceptance radius (param2).
    tolerance_m : float
        Route simplification tolerance, see :func:`geocage.export.gpx.route_xyz_m`.

    Returns
    -------
    dict
        fileType "Plan", version 1; mission version 2, firmwareType 3
        (ArduPilot), vehicleType 12 (submarine), globalPlanAltitudeMode 1
        (relative), plannedHomePosition [lat, lon, 0], cruiseSpeed and
        hoverSpeed the fleet speed; items: a DO_CHANGE_SPEED to the fleet
        speed, one waypoint per route vertex (yaw after a cone's hold), and
        the LOITER_UNLIM hold; empty geoFence and rallyPoints (version 2).

    Raises
    ------
    InputError
        If the vehicle has neither a transit nor ``home``, an option is out
        of range, or ``plan`` has several phases.
    """
    if hold_s is not None and not 0 <= hold_s <= MAX_HOLD_S:
        msg = f"QGC hold_s {hold_s}; ArduSub holds 0 to 65535 s (or leave it unset: hold until released)"
        raise InputError(msg)
    if not acceptance_radius_m > 0:
        msg = f"QGC acceptance_radius_m {acceptance_radius_m}; must be > 0"
        raise InputError(msg)
    if len([p for p in plan.phases if p.stations]) > 1:
        msg = (
            f"plan has {len(plan.phases)} phases, each flown at its own time; make one mission per "
            "phase (geocage.export.mission_sets, as write_qgc_plans does)"
        )
        raise InputError(msg)
    route, holds = vehicle_route(plan, auv_id, tolerance_m=tolerance_m)
    transit = next((t for p in plan.phases if (t := _transit_of(p, auv_id)) is not None), None)
    tf = _transformer(plan)
    lon, lat = _lonlat(tf, route[:, 0], route[:, 1])
    if home is None:
        if transit is None:
            msg = f"vehicle {auv_id} has no transit to take a home from; pass home=(lon, lat)"
            raise InputError(msg)
        home = (float(lon[0]), float(lat[0]))
        if len(route) > 1:  # the start is home, not a waypoint
            route, holds, lon, lat = route[1:], holds[1:], lon[1:], lat[1:]
    at_holds = iter(_holds(plan, auv_id, 0.0 if hold_s is None else hold_s)[-int(holds.sum()) :])
    speed = _qgc_speed_m_s(plan, transit)
    items = [_qgc_speed_item(1, speed)]
    last = len(route) - 1
    for i, (x, y, d) in enumerate(zip(lon, lat, route[:, 2], strict=True)):
        depth = _depth(d, f"route of vehicle {auv_id}")
        wait, heading = next(at_holds) if holds[i] else (0, None)
        items.append(_qgc_item(len(items) + 1, float(y), float(x), depth, wait, acceptance_radius_m))
        if heading is not None:
            items.append(_qgc_yaw_item(len(items) + 1, heading))
        if i == last and hold_s is None:  # hold until released: no timeout
            items.append(_qgc_loiter_item(len(items) + 1, float(y), float(x), depth))
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": speed,
            "items": items,
            "plannedHomePosition": [round(home[1], DEGREE_DECIMALS), round(home[0], DEGREE_DECIMALS), 0],
            "vehicleType": MAV_TYPE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(
    plan: Plan,
    path: Path | str,
    *,
    auv_id: int,
    home: tuple[float, float] | None = None,
    hold_s: float | None = None,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> Path:
    """Write one vehicle's QGroundControl ``.plan`` (options as in :func:`qgc_plan`).

    Returns
    -------
    Path
        The written file.
    """
    doc = qgc_plan(
        plan,
        auv_id,
        home=home,
        hold_s=hold_s,
        acceptance_radius_m=acceptance_radius_m,
        tolerance_m=tolerance_m,
    )
    out = write_atomic(path, json.dumps(doc, indent=4, allow_nan=False) + "\n")
    logger.debug("wrote %s: %d items for vehicle %d", out, len(doc["mission"]["items"]), auv_id)
    return out


def write_qgc_plans(
    plan: Plan,
    out_dir: Path | str,
    *,
    home: tuple[float, float] | None = None,
    hold_s: float | None = None,
    acceptance_radius_m: float = 2.0,
    tolerance_m: float = 5.0,
) -> list[Path]:
    """Write ``mission-auv<K>.plan`` for every vehicle and phase into ``out_dir``.

    A single-phase plan's missions go into ``out_dir`` itself; a plan with
    several phases gets one folder per phase (``phase1-contain/``,
    ``phase2-capture/``, see :func:`geocage.export.common.mission_sets`),
    each holding the missions of that phase's vehicles. Options as in
    :func:`qgc_plan`; ``home`` applies to every vehicle.

    Returns
    -------
    list of Path
        The written files, phase by phase and by ``auv_id``.
    """
    out_dir = Path(out_dir)
    written = []
    for mset in mission_sets(plan):
        folder = out_dir / mset.folder if mset.folder else out_dir
        folder.mkdir(exist_ok=True)
        written += [
            write_qgc_plan(
                mset.plan,
                folder / qgc_plan_name(k),
                auv_id=k,
                home=home,
                hold_s=hold_s,
                acceptance_radius_m=acceptance_radius_m,
                tolerance_m=tolerance_m,
            )
            for k in mset.auv_ids
        ]
    return written
