"""Set cover of the cage wall: sensor stations that leave no hole in the wall."""

from __future__ import annotations

from geocage.cover.kernels import (
    Pts,
    clearance,
)
from geocage.cover.problem import (
    build_problem,
)
from geocage.cover.wall import (
    SHAPES,
    WallCover,
    WallProfile,
    cover_wall,
    sample_wall,
)

__all__ = [
    "SHAPES",
    "Pts",
    "WallCover",
    "WallProfile",
    "build_problem",
    "clearance",
    "cover_wall",
    "sample_wall",
]
