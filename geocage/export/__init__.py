"""The formats users take away: GeoJSON, KML, QGroundControl plans, GPX."""

from __future__ import annotations

from geocage.export.common import (
    DEGREE_DECIMALS,
    MissionSet,
    briefing_plan,
    json_ready,
    lonlat_geometry,
    mission_sets,
    write_atomic,
)
from geocage.export.geojson import (
    plan_feature_collection,
    write_geojson,
)
from geocage.export.gpx import (
    gpx_tree,
    route_xyz_m,
    vehicle_route,
    write_gpx,
)
from geocage.export.kml import (
    write_kml,
)
from geocage.export.qgc import (
    hold_headings,
    qgc_plan,
    qgc_plan_name,
    write_qgc_plan,
    write_qgc_plans,
)

__all__ = [
    "DEGREE_DECIMALS",
    "MissionSet",
    "briefing_plan",
    "gpx_tree",
    "hold_headings",
    "json_ready",
    "lonlat_geometry",
    "mission_sets",
    "plan_feature_collection",
    "qgc_plan",
    "qgc_plan_name",
    "route_xyz_m",
    "vehicle_route",
    "write_atomic",
    "write_geojson",
    "write_gpx",
    "write_kml",
    "write_qgc_plan",
    "write_qgc_plans",
]
