"""The wall cover's shared problem (private, for :mod:`geocage.cover.wall`).

:func:`build_problem` turns the sampled wall into what every placement
method and the lower bound share: the parts as :class:`PartLine` s, their
cells for the certificate, the base samples, and the sensor model. The
sample and candidate grids of the MILPs are built here too. See
:mod:`geocage.cover.wall` for the coverage claim and its proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely

import geocage.cover.kernels as ck
from geocage.cover.cone import ConeSpec
from geocage.terrain.read import Terrain

if TYPE_CHECKING:  # pragma: no cover
    from geocage.cover.profile import WallProfile

R_OPT = 1.0 - 1e-4  # stations are placed for a radius this much smaller, then proven at the full one


def normals(line_xy: np.ndarray, closed: bool) -> np.ndarray:
    """Unit horizontal normals at nodes (left of the direction of travel)."""
    nxt = np.r_[line_xy[1:], line_xy[1:2] if closed else line_xy[-1:]]
    prv = np.r_[line_xy[-2:-1] if closed else line_xy[:1], line_xy[:-1]]
    tan = nxt - prv
    tan /= np.maximum(np.hypot(*tan.T), 1e-300)[:, None]
    return np.column_stack([-tan[:, 1], tan[:, 0]])


def vehicle_depths(terrain: Terrain, xy: np.ndarray, normal: np.ndarray, height: float) -> np.ndarray:
    """A vehicle's seabed on both sides at ``height`` along the normals, shape (n, 2); NaN as 0.

    The shallowest plausible seabed there (:meth:`~geocage.terrain.read.Terrain.vehicle_seabed_at`).
    """
    sides = [terrain.vehicle_seabed_at(*(xy + sign * height * normal).T) for sign in (1.0, -1.0)]
    return np.nan_to_num(np.column_stack(sides), nan=0.0)


@dataclass(slots=True, eq=False)
class Problem:
    """Everything the solvers share; ``witnesses`` grows as certificates find holes."""

    terrain: Terrain
    geom: ck.Geom
    lines: list[ck.PartLine]
    cells: ck.Cells
    radius: float
    base: ck.Pts
    witnesses: list[ck.Pts]
    cone: ConeSpec | None = None

    def depth_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.terrain.depth_at(x, y)

    def samples(self) -> ck.Pts:
        return ck.Pts.concat([self.base, *self.witnesses])

    def certify(self, st: ck.Pts) -> ck.Pts:
        return ck.certify(self.geom, self.cells, st, self.radius, self.depth_at)


def build_problem(
    terrain: Terrain, wall: tuple[WallProfile, ...], shape: str, radius: float, cone: ConeSpec | None
) -> Problem:
    lines = []
    for i, p in enumerate(wall):
        vlim = np.full(p.s_m.size, np.inf)
        if shape == "cone":
            vlim = vehicle_depths(terrain, p.xy_m, normals(p.xy_m, p.closed), cone.reach_m).max(axis=1)
        if terrain.shallow_m is not None:
            # a resampled grid: a station holds above the shallowest source seabed of the cells its
            # bilinear seabed draws on (nodes sit wherever that set of cells changes). A grid that is
            # its own source keeps its bilinear seabed (a cell-value limit held for the whole piece
            # between two nodes left coastal walls uncoverable by cones, Medes).
            shallow = terrain.shallow_at(p.xy_m[:, 0], p.xy_m[:, 1])
            vlim = np.fmin(vlim, np.nan_to_num(shallow, nan=np.inf))
        land = getattr(terrain, "land_polygons", None)
        if land is not None:  # no station where the coastline has land, though the coarse cell is water
            vlim = np.where(shapely.contains_xy(land, p.xy_m[:, 0], p.xy_m[:, 1]), 0.0, vlim)
        lines.append(ck.PartLine(i, p.s_m, p.xy_m, p.depth_m, p.depth_mid_m, vlim, p.closed))
    geom = ck.Geom(
        "3d" if shape == "sphere" else "wall",
        np.array([ln.length for ln in lines]),
        np.array([ln.closed for ln in lines], bool),
    )
    cells = ck.Cells(*(np.concatenate(v) for v in zip(*(_cell_tuple(ln) for ln in lines), strict=True)))
    prob = Problem(terrain, geom, lines, cells, radius, EMPTY, [], cone)
    prob.base = sample_grid(prob, radius / 5.0)
    return prob


def _cell_tuple(line: ck.PartLine) -> tuple:
    c = line.cells()
    return c.part, c.s_a, c.s_b, c.xy_a, c.xy_b, c.d_a, c.d_b


EMPTY = ck.Pts(np.zeros(0, int), np.zeros(0), np.zeros((0, 2)), np.zeros(0))


def window_s(line: ck.PartLine, step: float, lo: float = 0.0, hi: float | None = None) -> np.ndarray:
    """Arc lengths every ``step`` over [lo, hi] (the whole part by default)."""
    if hi is None:
        hi = line.length - (step * 1e-6 if line.closed else 0.0)
        if line.closed:
            return np.linspace(0.0, line.length, max(math.ceil(line.length / step), 1), endpoint=False)
    count = max(math.ceil((hi - lo) / step), 1) + 1
    return np.linspace(lo, hi, count)


def sample_grid(
    prob: Problem, step: float, *, part: int | None = None, lo: float = 0.0, hi: float | None = None
) -> ck.Pts:
    """Wall points on columns ``step`` apart, each from the surface to the seabed."""
    out = []
    for line in prob.lines if part is None else [prob.lines[part]]:
        s = window_s(line, step, lo, hi)
        _, d, _ = line.at(s)
        k = np.where(d > 0, np.ceil(d / step).astype(int) + 1, 0)
        owner, rank = ck.ranges(k)
        z = d[owner] * rank / np.maximum(k[owner] - 1, 1)
        out.append(line.pts(s[owner], z))
    return ck.Pts.concat(out) if out else EMPTY


def candidate_grid(
    prob: Problem,
    step: float,
    *,
    part: int | None = None,
    lo: float = 0.0,
    hi: float | None = None,
    in_water: bool = True,
) -> ck.Pts:
    """Station candidates on columns ``step`` apart: a depth grid plus the k-row depths D(2j-1)/2k."""
    out = []
    for line in prob.lines if part is None else [prob.lines[part]]:
        s = window_s(line, step, lo, hi)
        _, d, dl = line.at(s)
        if not in_water:
            dl = d
        eps = ck.clearance(dl, prob.radius) if in_water else np.zeros_like(dl)
        ss, zz = [], []
        for si, di, li, ei in zip(s, d, dl, eps, strict=True):
            if li - ei <= ei:
                continue
            k = np.arange(1, math.ceil(di / prob.radius) + 2)
            rows = np.concatenate([(np.arange(kk) + 0.5) * di / kk for kk in k])
            z = np.unique(np.clip(np.r_[np.arange(ei, li - ei, step), li - ei, rows], ei, li - ei))
            ss.append(np.full(z.size, si))
            zz.append(z)
        if ss:
            out.append(line.pts(np.concatenate(ss), np.concatenate(zz)))
    return ck.Pts.concat(out) if out else EMPTY


def near(pts: ck.Pts, ref: ck.Pts, margin: float) -> np.ndarray:
    """Mask of points inside the bounding box of ``ref`` grown by ``margin``."""
    if len(ref) == 0:
        return np.zeros(len(pts), bool)
    lo, hi = ref.xy.min(axis=0) - margin, ref.xy.max(axis=0) + margin
    return np.all((pts.xy >= lo) & (pts.xy <= hi), axis=1)
