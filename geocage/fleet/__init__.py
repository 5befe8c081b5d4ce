"""The fleet: bottleneck assignment of vehicles to stations."""

from __future__ import annotations

from geocage.fleet.assign import (
    Assignment,
    assign_vehicles,
)

__all__ = [
    "Assignment",
    "assign_vehicles",
]
