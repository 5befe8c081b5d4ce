"""The formats users take away: GeoJSON, KML, QGroundControl plans, GPX."""

from __future__ import annotations

from geocage.export.geojson import (
    DEGREE_DECIMALS,
    PLAN_FILE_NAMES,
    check_outputs_free,
    lonlat_geometry,
    plan_feature_collection,
    write_atomic,
    write_geojson,
    write_plan_files,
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
    "PLAN_FILE_NAMES",
    "check_outputs_free",
    "gpx_tree",
    "hold_headings",
    "lonlat_geometry",
    "plan_feature_collection",
    "qgc_plan",
    "qgc_plan_name",
    "route_xyz_m",
    "vehicle_route",
    "write_atomic",
    "write_geojson",
    "write_gpx",
    "write_kml",
    "write_plan_files",
    "write_qgc_plan",
    "write_qgc_plans",
]
