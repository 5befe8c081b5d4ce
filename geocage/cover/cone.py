"""Cone sensors on the cage wall (private to :mod:`geocage.cover.wall`).

A cone sensor has its apex at the vehicle and its base, a disc of radius
``range_m``, at ``cone_height_m`` along its horizontal axis. A vehicle holds
within the station keeping δ of its position, so a wall point counts as
covered only if the ball of radius δ around it lies in the cone
(:class:`geocage.cover.kernels.Cones`, the test ``geocage verify`` makes in
3-D too). Here: the cone's numbers (:class:`ConeSpec`), how far the wall
leaves the plane of a disc (:func:`wall_offsets`) and the disc stations are
placed for on a bent wall (:func:`fit_band`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

import geocage.cover.kernels as ck
from geocage.errors import InputError

if TYPE_CHECKING:
    from geocage.cover.profile import WallProfile

__all__ = ["ConeSpec", "cone_model", "fit_band", "flat_cone", "wall_offsets"]

BAND_QUANTILE = 0.9
"""Cones are placed for the wall's bend over a disc at this quantile (the rest is repaired)."""


@dataclass(frozen=True, slots=True)
class ConeSpec:
    """A cone sensor (height h, base radius r) held within ``drift_m`` of where it holds.

    A wall point counts as covered if the ball of ``drift_m`` around it lies in
    the cone (:class:`geocage.cover.kernels.Cones`). Over its disc the wall
    leaves the plane through the station by up to ``band_m`` in all (towards
    and away from the vehicle): the vehicle holds off the wall by ``h - drift``
    less how far the wall bends away from it, so the wall stays in front of
    the cone's base, and the cone then covers at least a disc of ``radius_m``
    around the station. That disc is what stations are placed for; the exact
    cones are proven at the end.
    """

    height_m: float
    range_m: float
    drift_m: float
    band_m: float = 0.0

    @property
    def slope(self) -> float:
        """Base radius over height: how fast the cone widens."""
        return self.range_m / self.height_m

    @property
    def reach_m(self) -> float:
        """Largest standoff: the wall must lie at least ``drift_m`` in front of the base."""
        return self.height_m - self.drift_m

    @property
    def radius_m(self) -> float:
        """Radius of the disc a station covers on the wall, drift and bend allowed for."""
        return self.slope * (self.reach_m - self.band_m) - self.drift_m * math.sqrt(1.0 + self.slope**2)

    def cones(self, st: ck.Pts, vehicles: np.ndarray) -> ck.Cones:
        """The cones of vehicles ``vehicles`` (x, y, depth) looking at stations ``st``."""
        axis = st.xy - vehicles[:, :2]
        axis /= np.maximum(np.hypot(*axis.T), 1e-300)[:, None]
        return ck.Cones(vehicles[:, :2].copy(), axis, self.height_m, self.slope, self.drift_m)


def wall_offsets(s: np.ndarray, xy: np.ndarray, closed: bool, s_q: np.ndarray, radius: float):
    """Chord normals at arc lengths ``s_q`` and how far the wall within ``radius`` lies on each side.

    The normal is that of the chord over half a radius either side, so a
    kink tilts it by half the kink. Returns (normal, e_plus, e_minus): the
    largest offset of the line's nodes within ``radius`` of arc along +normal
    and along -normal.
    """
    length = float(s[-1])

    def at(q):
        q = np.mod(q, length) if closed else np.clip(q, 0.0, length)
        return np.column_stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])])

    tan = at(s_q + 0.5 * radius) - at(s_q - 0.5 * radius)
    tan /= np.maximum(np.hypot(*tan.T), 1e-300)[:, None]
    normal = np.column_stack([-tan[:, 1], tan[:, 0]])
    here = at(s_q)
    e_plus, e_minus = np.zeros(s_q.size), np.zeros(s_q.size)
    for k in range(s_q.size):
        near = np.abs(s - s_q[k])
        if closed:
            near = np.minimum(near, length - near)
        dev = (xy[near <= radius] - here[k]) @ normal[k]
        e_plus[k], e_minus[k] = max(float(dev.max(initial=0.0)), 0.0), max(float(-dev.min(initial=0.0)), 0.0)
    return normal, e_plus, e_minus


def fit_band(cone: ConeSpec, wall: tuple[WallProfile, ...]) -> ConeSpec:
    """The cone with the band most of the wall stays within over a disc (the rest is repaired)."""
    r = cone.radius_m
    bands = []
    for p in wall:
        wet = np.flatnonzero(p.depth_m > 0)
        if wet.size:
            _, e_plus, e_minus = wall_offsets(p.s_m, p.xy_m, p.closed, p.s_m[wet], r)
            bands.append(e_plus + e_minus)
    if not bands:
        return cone
    band = float(np.quantile(np.concatenate(bands), BAND_QUANTILE))
    fitted = ConeSpec(cone.height_m, cone.range_m, cone.drift_m, band)
    # a wall that zigzags within a disc (a staircase of cells) would leave nothing: place for the flat
    # disc instead and let the proof add stations where the wall bends off it
    return fitted if fitted.radius_m > 0.25 * r else cone


def flat_cone(cone: ConeSpec) -> ConeSpec:
    """The cone on a flat wall: it covers the largest disc any cone covers, so a bound for it holds.

    (On a wall that does not fold back within a disc: a cone never covers
    farther across its axis than this disc's radius, and the arc is then
    about that distance.)
    """
    return ConeSpec(cone.height_m, cone.range_m, cone.drift_m, 0.0)


def cone_model(shape: str, range_m: float, height_m: float | None, keeping_m: float) -> ConeSpec | None:
    """The cone of a cone sensor (None for a sphere), after checking the station keeping fits."""
    if not (isinstance(keeping_m, int | float) and math.isfinite(keeping_m) and 0 <= keeping_m < range_m):
        msg = f"sensor station_keeping_m = {keeping_m!r}; must be >= 0 and less than range_m = {range_m:g}"
        raise InputError(msg)
    if shape != "cone":
        return None
    cone = ConeSpec(float(height_m), range_m, float(keeping_m))
    if not cone.radius_m > 0:
        msg = (
            f"sensor station_keeping_m = {keeping_m:g} is too large for a cone of height {height_m:g} m "
            f"and range {range_m:g} m: drifting that far its disc may leave the wall; use a smaller "
            "station_keeping_m or a taller cone"
        )
        raise InputError(msg)
    return cone
