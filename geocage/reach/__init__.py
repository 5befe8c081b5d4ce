"""Arrival-time fields through water (the entity's spread, the vehicles' transit) and 3-D routes."""

from __future__ import annotations

from geocage.reach.fields import (
    ENTITY_METHODS,
    GRID_FACTOR_16,
    TransitRoutes,
    assigned_transits,
    contaminated_mask,
    contaminated_polygon,
    entity_arrival_s,
    fleet_arrival_s,
    transit_routes,
)
from geocage.reach.kernels import (
    centre_graph,
    segment_clear,
)

__all__ = [
    "ENTITY_METHODS",
    "GRID_FACTOR_16",
    "TransitRoutes",
    "assigned_transits",
    "centre_graph",
    "contaminated_mask",
    "contaminated_polygon",
    "entity_arrival_s",
    "fleet_arrival_s",
    "segment_clear",
    "transit_routes",
]
