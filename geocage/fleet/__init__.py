"""The fleet: bottleneck assignment of vehicles to stations, and routing only the pairs it needs."""

from __future__ import annotations

from geocage.fleet.assign import (
    Assignment,
    assign_vehicles,
)
from geocage.fleet.routing import (
    assign_transits,
    nearest_transits,
)

__all__ = [
    "Assignment",
    "assign_transits",
    "assign_vehicles",
    "nearest_transits",
]
