"""Terrain: bathymetry and coastline in, one metric grid out.

Every later stage works on a :class:`Terrain`: a north-up grid in a projected
metric CRS with square cells, carrying depth (positive down), the water mask
and the cells whose content is unknown (nodata outside a survey mask). The
sign convention of the source raster is resolved here, once, and nowhere else.

Grid conventions (the same as rasterio's): ``depth_m[row, col]``, row 0 is the
northern edge, ``transform * (col, row)`` is the north-west corner of a cell
and ``transform * (col + 0.5, row + 0.5)`` its centre.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from affine import Affine
from pyproj import CRS

from geocage.errors import CRSError, InputError

__all__ = ["Terrain", "make_terrain"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """A metric, north-up bathymetry grid with land and unknown-water masks.

    Attributes
    ----------
    depth_m : ndarray of float64, shape (rows, cols)
        Water depth in metres, positive down. 0.0 on land, NaN where unknown.
    water : ndarray of bool
        True where the cell is known water (``depth_m > 0`` or a water cell of
        depth 0 in the source, which keeps a tiny positive depth).
    land : ndarray of bool
        True on land (nodata inside the coastline, elevation >= 0, or inside a
        coastline polygon).
    unknown : ndarray of bool
        True where the source has no data and the cell is not land, for
        example outside a survey mask. The entity may escape through such a
        cell and no wall may rest on it.
    transform : affine.Affine
        Grid to work-CRS coordinates; square cells, north up.
    crs : pyproj.CRS
        The projected metric work CRS.
    cell_size_m : float
        Side of a cell in metres.
    source : str
        Where the terrain came from (file names), for messages and summaries.
    """

    depth_m: np.ndarray
    water: np.ndarray
    land: np.ndarray
    unknown: np.ndarray
    transform: Affine
    crs: CRS
    cell_size_m: float
    source: str = "terrain"
    checksums: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.depth_m.shape
        if self.depth_m.ndim != 2:
            msg = f"{self.source}: depth grid must be 2-D, got shape {shape}"
            raise InputError(msg)
        for name in ("water", "land", "unknown"):
            arr = getattr(self, name)
            if arr.shape != shape or arr.dtype != bool:
                msg = f"{self.source}: mask {name!r} must be bool of shape {shape}"
                raise InputError(msg)
        if np.any(self.water & self.land) or np.any(self.water & self.unknown):
            msg = f"{self.source}: water, land and unknown masks overlap"
            raise InputError(msg)
        if not self.crs.is_projected:
            msg = f"{self.source}: work CRS {self.crs.to_string()} is not projected"
            raise CRSError(msg)
        if self.cell_size_m <= 0:
            msg = f"{self.source}: cell size {self.cell_size_m} m must be positive"
            raise InputError(msg)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (rows, cols)."""
        return self.depth_m.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) in the work CRS, metres."""
        rows, cols = self.shape
        left, top = self.transform * (0, 0)
        right, bottom = self.transform * (cols, rows)
        return (min(left, right), min(bottom, top), max(left, right), max(bottom, top))

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (x_m, y_m) arrays of every cell centre, each of grid shape."""
        rows, cols = self.shape
        c, r = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        x, y = self.transform * (c, r)
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

    def rowcol(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Return the (row, col) of the cell containing point (x_m, y_m).

        The result may lie outside the grid; check with :meth:`contains`.
        """
        col, row = ~self.transform * (x_m, y_m)
        return int(np.floor(row)), int(np.floor(col))

    def contains(self, row: int, col: int) -> bool:
        """True if (row, col) is inside the grid."""
        rows, cols = self.shape
        return 0 <= row < rows and 0 <= col < cols

    def depth_at(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Bilinear depth (m, positive down) at points in the work CRS.

        Land counts as depth 0 and unknown as NaN; outside the grid is NaN.
        Bilinear interpolation between cell centres gives a continuous seabed
        for wall areas and station depths.
        """
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        y = np.atleast_1d(np.asarray(y_m, dtype=float))
        col, row = ~self.transform * (x, y)
        fc = np.asarray(col, dtype=float) - 0.5
        fr = np.asarray(row, dtype=float) - 0.5
        rows, cols = self.shape
        grid = np.where(self.unknown, np.nan, np.where(self.land, 0.0, self.depth_m))
        c0 = np.clip(np.floor(fc).astype(int), 0, cols - 1)
        r0 = np.clip(np.floor(fr).astype(int), 0, rows - 1)
        c1 = np.clip(c0 + 1, 0, cols - 1)
        r1 = np.clip(r0 + 1, 0, rows - 1)
        tc = np.clip(fc - c0, 0.0, 1.0)
        tr = np.clip(fr - r0, 0.0, 1.0)
        top = grid[r0, c0] * (1 - tc) + grid[r0, c1] * tc
        bottom = grid[r1, c0] * (1 - tc) + grid[r1, c1] * tc
        out = top * (1 - tr) + bottom * tr
        outside = (fc < -0.5) | (fr < -0.5) | (fc > cols - 0.5) | (fr > rows - 0.5)
        out[outside] = np.nan
        return out


def make_terrain(
    depth_m: np.ndarray,
    *,
    cell_size_m: float = 1.0,
    origin_xy_m: tuple[float, float] = (500_000.0, 6_000_000.0),
    crs: CRS | str | int = 32632,
    unknown: np.ndarray | None = None,
    source: str = "synthetic",
) -> Terrain:
    """Build a :class:`Terrain` from a depth array (tests, samples, synthetic grids).

    Parameters
    ----------
    depth_m : array_like, shape (rows, cols)
        Depth in metres, positive down; cells <= 0 are land, NaN is unknown
        (unless ``unknown`` is given).
    cell_size_m : float
        Cell side in metres.
    origin_xy_m : (x, y)
        Work-CRS coordinates of the north-west corner of the grid.
    crs : pyproj.CRS, str or int
        A projected metric CRS (default EPSG:32632).
    unknown : ndarray of bool, optional
        Cells with no data that are not land.
    source : str
        Name used in messages.
    """
    depth = np.asarray(depth_m, dtype=float).copy()
    unk = np.isnan(depth) if unknown is None else np.asarray(unknown, bool) | np.isnan(depth)
    land = ~unk & (depth <= 0)
    water = ~unk & ~land
    depth[land] = 0.0
    depth[unk] = np.nan
    x0, y0 = origin_xy_m
    transform = Affine(cell_size_m, 0.0, x0, 0.0, -cell_size_m, y0)
    return Terrain(
        depth_m=depth,
        water=water,
        land=land,
        unknown=unk,
        transform=transform,
        crs=CRS.from_user_input(crs),
        cell_size_m=float(cell_size_m),
        source=source,
    )
