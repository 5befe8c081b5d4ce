"""Independent re-check of a written plan: every phase, from the inputs, on the source terrain.

Modules, bottom up: :mod:`~geocage.verify.source` (the source raster and
coastline), :mod:`~geocage.verify.inputs` (the config and checksums),
:mod:`~geocage.verify.plan_files` (what the plan claims),
:mod:`~geocage.verify.timing` (the entity's spread, transit lengths),
:mod:`~geocage.verify.grid` (the voxel water model), :mod:`~geocage.verify.sensors`,
:mod:`~geocage.verify.flood`, :mod:`~geocage.verify.leak`,
:mod:`~geocage.verify.phase` (one cage's check), :mod:`~geocage.verify.recompute`
(each phase from the inputs) and :mod:`~geocage.verify.check` (the whole plan).
"""

from __future__ import annotations

from geocage.verify.check import (
    AREA_TOLERANCE_M,
    DEFAULT_MAX_VOXELS,
    VOXELS_PER_RANGE,
    VerifyResult,
    verify_plan,
)

__all__ = [
    "AREA_TOLERANCE_M",
    "DEFAULT_MAX_VOXELS",
    "VOXELS_PER_RANGE",
    "VerifyResult",
    "verify_plan",
]
