"""Tests of geocage.cover.stagger: staggered columns that share the wall between them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from geocage.cover import cover_wall
from geocage.cover import problem as cp
from geocage.cover import solve as cs
from geocage.cover import stagger as sg
from geocage.cover import wall as cv
from geocage.terrain import make_terrain

ORIGIN = (500_000.0, 6_001_000.0)
R = 25.0


def straight_wall(depth_m, length_m: float = 500.0):
    """A straight line over a seabed ``depth_m(x)`` (x in metres along the line), 5 m cells."""
    cell = 5.0
    cols = int(length_m / cell) + 20
    x = -50.0 + (np.arange(cols) + 0.5) * cell
    depth = np.tile(np.broadcast_to(depth_m(x), x.shape), (21, 1))
    terrain = make_terrain(depth, cell_size_m=cell, origin_xy_m=(ORIGIN[0] - 50.0, ORIGIN[1]))
    line = LineString([(ORIGIN[0], ORIGIN[1] - 52.5), (ORIGIN[0] + length_m, ORIGIN[1] - 52.5)])
    return terrain, line


def problem(terrain, line):
    wall = cv.sample_wall(terrain, line, step_m=min(R / 16, terrain.cell_size_m / 2))
    return cp.build_problem(terrain, wall, "sphere", R, None)


def stations(prob, cols):
    line = prob.lines[0]
    return cv.ck.Pts.concat([line.pts(np.full(z.size, s), z) for s, z in cols])


def brute_uncovered(cols, depth_of, lo, hi, count=40_000, seed=0):
    """Unrolled wall points in [lo, hi] farther than R from every station (none: covered)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(lo, hi, count)
    z = rng.uniform(0.0, 1.0, count) * depth_of(s)
    st_s = np.concatenate([np.full(zz.size, ss) for ss, zz in cols])
    st_z = np.concatenate([zz for _, zz in cols])
    d2 = (s[:, None] - st_s[None, :]) ** 2 + (z[:, None] - st_z[None, :]) ** 2
    return np.flatnonzero(d2.min(axis=1) > R * R)


def test_deep_flat_wall_takes_the_hexagonal_lattice():
    """100 m deep, r = 25 m: three rows (12.5, 50, 87.5 m) 43.3 m apart, alternate columns
    holding rows 1 and 3 and row 2, cover with 3 stations per 43.3 m where columns of 4
    stations 43.3 m wide need 4."""
    terrain, line = straight_wall(lambda x: np.full_like(x, 100.0))
    prob = problem(terrain, line)
    cols = sg.dp_stagger(prob.lines[0], R * cp.R_OPT)
    count = sum(z.size for _, z in cols)
    columns = len(cs.dp_stations(prob))
    assert count <= math.ceil(500.0 / 43.3 * 3) + 3 < columns
    gaps = np.diff([s for s, _ in cols])[2:-2]
    assert np.all(gaps <= 43.3 / 2 + 1e-6)  # never wider than the lattice allows
    assert np.median(gaps) > 0.95 * 43.3 / 2  # and close to it
    assert len(prob.certify(stations(prob, cols))) == 0
    assert brute_uncovered(cols, lambda s: np.full_like(s, 100.0), 0.0, 500.0).size == 0


def test_slab_condition_is_exact_on_the_lattice():
    """Columns (12.5, 87.5) and (50) a gap L apart: covered iff L <= sqrt(3) r / 2 (43.3 / 2)."""
    terrain, line = straight_wall(lambda x: np.full_like(x, 100.0))
    wall = sg._Wall.of(problem(terrain, line).lines[0], R, 0.0, 500.0)
    a = sg._cell_reach(np.array([[12.5, 87.5]]), wall)
    b = sg._cell_reach(np.array([[50.0, np.nan]]), wall)
    best = math.sqrt(3.0) * R / 2
    for gap, covered in ((0.97 * best, True), (1.03 * best, False)):
        fit = sg._pair_gap(wall, a, np.array([100.0]), b, np.array([100.0 + gap]))[0] >= gap
        assert fit == covered
        holes = brute_uncovered(
            [(100.0, np.array([12.5, 87.5])), (100.0 + gap, np.array([50.0]))],
            lambda s: np.full_like(s, 100.0),
            100.0,
            100.0 + gap,
        )
        assert (holes.size == 0) == covered


@settings(max_examples=50, deadline=None)
@given(
    depth=st.floats(5.0, 120.0),
    slope=st.floats(-0.3, 0.3),
    zp=st.lists(st.floats(0.0, 1.0), min_size=0, max_size=3),
    za=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4),
    zb=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4),
    fp=st.floats(0.2, 1.0),
    frac=st.floats(0.1, 1.2),
)
def test_a_pair_the_slab_condition_accepts_leaves_no_hole(depth, slope, zp, za, zb, fp, frac):
    """Columns a and b on a sloping seabed, with or without a column p before a: where the condition
    (a's envelope counting p's reach past a) accepts the gap, p, a and b leave no hole between a and b."""
    length = 500.0
    terrain, line = straight_wall(lambda x: np.clip(depth + slope * (x - 250.0), 1.0, None), length)
    part = problem(terrain, line).lines[0]
    wall = sg._Wall.of(part, R, 0.0, length)
    s_a = 250.0
    s_p, s_b = s_a - fp * 2 * R, s_a + frac * 2 * R
    _, d, _ = part.at(np.array([s_p, s_a, s_b]))
    cols = [(s, np.sort(np.array(z)) * dd) for s, z, dd in zip((s_p, s_a, s_b), (zp, za, zb), d, strict=True)]
    pad = [np.pad(z, (0, 4 - z.size), constant_values=np.nan)[None, :] for _, z in cols]
    p, a, b = (sg._cell_reach(z, wall) for z in pad)
    if zp:
        a = a.behind(p, np.array([s_a - s_p]))
    if sg._pair_gap(wall, a, np.array([s_a]), b, np.array([s_b]))[0] >= s_b - s_a:
        assert (
            brute_uncovered(cols[0 if zp else 1 :], lambda s: part.at(s)[1], s_a, s_b, count=20_000).size == 0
        )


def test_zigzag_down_a_slope_counts_the_station_behind():
    """Where the seabed rises, a zigzag's bottom station reaches past its top-only neighbour:
    counted, the gap to the next bottom station is wider, and still leaves no hole."""
    terrain, line = straight_wall(lambda x: 60 + 40 * np.sin(2 * np.pi * x / 1000.0), 1000.0)
    part = problem(terrain, line).lines[0]
    wall = sg._Wall.of(part, R * cp.R_OPT, 0.0, 1000.0)
    types = sg._Types.upto(3)

    def kind(k):
        return np.array(
            [int(np.flatnonzero((types.rows == 2) & (types.kind == k) & (types.spread == 1.0))[0])]
        )

    s_p, s_a = 480.0, 499.0
    p, _ = sg._columns_at(wall, types, kind(2), np.array([s_p]))  # bottom only
    a, _ = sg._columns_at(wall, types, kind(1), np.array([s_a]))  # top only

    def widest(col_a):
        ok = [
            g
            for g in np.arange(10.0, 30.0, 0.1)
            if sg._pair_gap(
                wall,
                col_a,
                np.array([s_a]),
                sg._columns_at(wall, types, kind(2), np.array([s_a + g]))[0],
                np.array([s_a + g]),
            )[0]
            >= g
        ]
        return max(ok)

    alone, behind = widest(a), widest(a.behind(p, np.array([s_a - s_p])))
    assert behind > 1.05 * alone
    b, _ = sg._columns_at(wall, types, kind(2), np.array([s_a + behind]))
    cols = [(s_p, p.z[0][~np.isnan(p.z[0])]), (s_a, a.z[0][~np.isnan(a.z[0])])]
    cols.append((s_a + behind, b.z[0][~np.isnan(b.z[0])]))
    assert brute_uncovered(cols, lambda s: part.at(s)[1], s_a, s_a + behind, count=40_000).size == 0


def test_strip_needs_fewer_stations_than_columns_and_stays_proven():
    """The brief's sinusoidal strip (300 m of it): staggered columns beat plain ones, no hole."""
    terrain, line = straight_wall(lambda x: 60 + 40 * np.sin(2 * np.pi * x / 1000.0), 300.0)
    prob = problem(terrain, line)
    cols = sg.dp_stagger(prob.lines[0], R * cp.R_OPT)
    plain = len(cs.dp_stations(prob))
    assert sum(z.size for _, z in cols) < plain
    cover = cover_wall(terrain, line, range_m=R, method="dp", time_limit_s=0.5)
    assert cover.method.startswith("stagger")
    assert cover.station_count < plain
    assert cover.station_count >= cover.lower_bound
    assert len(prob.certify(stations(prob, cols))) == 0


def test_dry_ground_splits_the_wall():
    """An island in the middle: each wet side is covered on its own, nothing over the island."""

    def depth(x):
        return np.where(np.abs(x - 250.0) < 60.0, 0.0, 70.0)

    terrain, line = straight_wall(depth)
    prob = problem(terrain, line)
    segs = sg.wet_segments(prob.lines[0], 0.0, 500.0)
    assert len(segs) == 2
    assert segs[0][1] == pytest.approx(190.0, abs=5.0) and segs[1][0] == pytest.approx(310.0, abs=5.0)
    cols = sg.dp_stagger(prob.lines[0], R * cp.R_OPT)
    pos = np.array([s for s, _ in cols])
    assert not np.any((pos > segs[0][1]) & (pos < segs[1][0]))
    assert len(prob.certify(stations(prob, cols))) == 0
