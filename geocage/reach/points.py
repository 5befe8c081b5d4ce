"""Checks of the points the reach stage is given: speeds, positions, their cells in known water.

Shared by :mod:`geocage.reach.fields` and :mod:`geocage.reach.pairs`, below both.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from geocage.errors import InfeasibleError, InputError
from geocage.reach.routes import seabed_clearance_m as seabed_clearance_m
from geocage.terrain.read import Terrain

logger = logging.getLogger(__name__)


def _check_speed(speed_m_s: float, what: str) -> float:
    speed = float(speed_m_s)
    if not (math.isfinite(speed) and speed > 0):
        msg = f"{what} speed_m_s = {speed_m_s!r}; give a finite speed > 0 in m/s"
        raise InputError(msg)
    return speed


def _fractional_rc(terrain: Terrain, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """(n, 2) fractional (row, col) grid coordinates of points in the work CRS."""
    col, row = ~terrain.transform @ (np.asarray(x_m, float), np.asarray(y_m, float))
    return np.column_stack([np.atleast_1d(row), np.atleast_1d(col)]).astype(float)


def _locate(
    terrain: Terrain,
    rc: np.ndarray,
    allowed: np.ndarray,
    what: str,
    fix: str,
    *,
    snap: bool = False,
    prefer: np.ndarray | None = None,
) -> tuple[int, int]:
    """Cell of a fractional (row, col) point; InputError when outside ``allowed``.

    With ``snap`` a point in a disallowed cell takes the nearest allowed cell
    of its 3 x 3 block: a station on a wall that ends at the shore lies where
    the bilinear seabed is still water although its own cell is land.
    Cells where ``prefer`` is True (reachable by some vehicle) come first, so
    a station at a corner between two land cells is reached from the side
    the vehicles are on.
    """
    if not np.all(np.isfinite(rc)):
        msg = f"{what} has a non-finite coordinate; {fix}"
        raise InputError(msg)
    row, col = math.floor(rc[0]), math.floor(rc[1])
    if not terrain.contains(row, col):
        left, bottom, right, top = terrain.bounds
        msg = (
            f"{_where(terrain, rc, what)} lies outside the grid of {terrain.source} "
            f"(x {left:.0f}..{right:.0f}, y {bottom:.0f}..{top:.0f}); {fix}"
        )
        raise InputError(msg)
    stranded = allowed[row, col] and prefer is not None and not prefer[row, col]
    if snap and (terrain.land[row, col] or stranded):
        near = [
            (prefer is not None and not prefer[r, c], math.hypot(r + 0.5 - rc[0], c + 0.5 - rc[1]), r, c)
            for r in range(row - 1, row + 2)
            for c in range(col - 1, col + 2)
            if terrain.contains(r, c) and allowed[r, c]
        ]
        if near:
            return min(near)[2:]
    if not allowed[row, col]:
        kind = "land" if terrain.land[row, col] else "water of unknown depth"
        msg = (
            f"{_where(terrain, rc, what)} lies on {kind} (cell row {row}, col {col}) in {terrain.source}; "
            f"{fix}"
        )
        raise InputError(msg)
    return row, col


def _where(terrain: Terrain, rc: np.ndarray, what: str) -> str:
    """``what`` and its work-CRS position, for a message (only built when one is raised: the CRS
    name costs ~50 us, which a fleet of thousands located at every design time would pay each)."""
    x_m, y_m = terrain.transform @ (rc[1], rc[0])
    return f"{what} ({x_m:.1f}, {y_m:.1f}) m in {terrain.crs.to_string()}"


_KNOWN_WATER_FIX = "give a point in known (surveyed) water"


def _start_cells(terrain: Terrain, start_rc: np.ndarray) -> list[tuple[int, int]]:
    """Cells of the vehicle starts; InputError naming the vehicle if one is not in known water.

    The cells of :func:`_locate` (no snapping), found for all starts at once;
    the first start that is not in known water is located alone for its message.
    """
    rc = np.asarray(start_rc, dtype=float).reshape(-1, 2)
    finite = np.isfinite(rc).all(axis=1)
    cell = np.floor(np.where(finite[:, None], rc, -1.0)).astype(np.int64)
    n_rows, n_cols = terrain.shape
    inside = finite & (cell[:, 0] >= 0) & (cell[:, 0] < n_rows) & (cell[:, 1] >= 0) & (cell[:, 1] < n_cols)
    ok = inside.copy()
    ok[inside] = terrain.water[cell[inside, 0], cell[inside, 1]]
    for i in np.flatnonzero(~ok)[:1].tolist():
        _locate(terrain, rc[i], terrain.water, f"vehicle {i} start", _KNOWN_WATER_FIX)  # raises
    return list(zip(cell[:, 0].tolist(), cell[:, 1].tolist(), strict=True))


def _check_points(points: np.ndarray, what: str) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1 and pts.size == 3:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 3:
        msg = f"{what} must be an (n, 3) array of (x_m, y_m, depth_m), got shape {pts.shape}"
        raise InputError(msg)
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1) | (pts[:, 2] < 0))
    if bad.size:
        i = int(bad[0])
        msg = f"{what} {i} = {pts[i].tolist()}: coordinates must be finite and depth_m >= 0 (positive down)"
        raise InputError(msg)
    return pts


def _raise_unreachable(terrain: Terrain, i: int, start: np.ndarray, j: int, target: np.ndarray) -> None:
    msg = (
        f"vehicle {i} at ({start[0]:.1f}, {start[1]:.1f}) m cannot reach target {j} at "
        f"({target[0]:.1f}, {target[1]:.1f}) m through known water in {terrain.source} "
        "(separated by land or unsurveyed cells); move the start, or pass "
        "allow_unreachable=True to give it eta inf"
    )
    raise InfeasibleError(msg)
