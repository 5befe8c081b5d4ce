"""Independent re-check of a written plan on a voxel grid."""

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
