"""The wall under a cage line, sampled along its arc length: what every cover step reads.

:class:`WallProfile` is the cover stage's input type. It lives below
:mod:`geocage.cover.wall` (which builds profiles from a cage) so that the cone,
problem and placement modules can name it without importing the module that
imports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["WallProfile"]


@dataclass(frozen=True, slots=True, eq=False)
class WallProfile:
    """The wall under one part of the cage line, sampled along its arc length.

    Attributes
    ----------
    part_index : int
        Index of the part (LineString) in the cage lines.
    closed : bool
        True for a ring (arc length wraps at ``length_m``).
    s_m : ndarray, shape (k,)
        Arc length of each node, metres, from 0 to the part's length.
    xy_m : ndarray, shape (k, 2)
        Node positions in the work CRS.
    depth_m : ndarray, shape (k,)
        Seabed depth D(s) at the nodes (positive down; 0 on land).
    depth_mid_m : ndarray, shape (k - 1,)
        Seabed depth half-way between consecutive nodes. Nodes sit at every
        change of the bilinear seabed's formula and at every interior maximum,
        so between nodes D(s) is the quadratic through the three values and
        monotone.
    """

    part_index: int
    closed: bool
    s_m: np.ndarray
    xy_m: np.ndarray
    depth_m: np.ndarray
    depth_mid_m: np.ndarray

    @property
    def length_m(self) -> float:
        """Arc length of the part."""
        return float(self.s_m[-1])

    @property
    def area_m2(self) -> float:
        """Wall area (Simpson's rule, exact for the quadratic pieces)."""
        ds = np.diff(self.s_m)
        return float(np.sum(ds * (self.depth_m[:-1] + 4 * self.depth_mid_m + self.depth_m[1:]) / 6))
