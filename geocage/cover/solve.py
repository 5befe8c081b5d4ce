"""Station placement for the wall cover (private, for :mod:`geocage.cover.wall`).

The column and staggered DPs, the whole-wall MILP with certificate rows, the
local search over windows (LNS), the paper's greedy baseline, the repairs
that add a station at every hole the proof finds, and where each cone's
vehicle holds. Every method here ends with stations the certificate has
proven (module notes of :mod:`geocage.cover.wall`).
"""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING

import numpy as np

import geocage.cover.kernels as ck
import geocage.cover.milp as cm
from geocage.cover.bound import lower_bound
from geocage.cover.columns import dp_columns
from geocage.cover.cone import ConeSpec, flat_cone, wall_offsets
from geocage.cover.problem import (
    EMPTY,
    R_OPT,
    Problem,
    build_problem,
    candidate_grid,
    near,
    sample_grid,
)
from geocage.cover.stagger import dp_stagger
from geocage.errors import InfeasibleError, InputError

if TYPE_CHECKING:  # pragma: no cover
    from geocage.cover.profile import WallProfile
    from geocage.terrain.read import Terrain

logger = logging.getLogger("geocage.cover.wall")

_MILP_MAX_STATIONS = 24  # "auto" solves the whole wall exactly up to about this many stations
# Work limits that make the stations the same on a busy machine as on an idle one (the
# time limit is a safety net): branch-and-bound nodes per MILP, windows the local search re-solves.
_MILP_NODES = 200
_MILP_ROUNDS = 6  # whole-wall MILPs, each with the holes the last one's proof found as rows
_MILP_NNZ = 60_000  # "auto" tries the whole-wall MILP only up to this many non-zeros
_LNS_NODES = 50
_LNS_WORK = 300_000  # non-zeros of the windows' LPs, MILPs counted 4 times (well under a second here)
_BOUND_TOL = 1e-6  # the dual bound is rounded up to a whole station count past this much
_SWEEP_FACTORS = (0.75, 0.5)  # shares of a bent wall's band that cones are placed for too
_SWEEP_BAND = 0.2  # ... where the band is over this share of the cone's reach
_SWEEP_MAX_STATIONS = 24  # ... and the wall needs at most this many stations


def dp_stations(prob: Problem) -> ck.Pts:
    out = []
    for line in prob.lines:
        cols, stuck = dp_columns(line, prob.geom.metric, prob.radius * R_OPT)
        if not math.isnan(stuck):
            xy, d, _ = line.at(np.array([stuck]))
            where = f"({xy[0, 0]:.1f}, {xy[0, 1]:.1f}) (seabed {d[0]:.1f} m)"
            if prob.cone is not None and d[0] >= 2 * ck.MIN_WATER_M.get():
                msg = (
                    f"cone_height_m = {prob.cone.height_m} puts the vehicle of every station near {where} on "
                    "land or into the seabed on both sides of the wall; use a smaller cone_height_m"
                )
                raise InfeasibleError(msg)  # this wall, not the input: another design time may do
            # The inputs are fine; no station holds in water this shallow (or on the coast's land) for
            # this sensor: an infeasible cover (the planner tries another design time; exit 1 at the end).
            msg = (
                f"no station fits in the water near {where} for sensors planned at {prob.radius:.3g} m: "
                "the wall runs through water too shallow for them; use a longer sensor range_m, a smaller "
                "missions.min_water_m, or a cage elsewhere"
            )
            raise InfeasibleError(msg)
        for col in cols:
            out.append(line.pts(np.full(col.depths.size, col.s_c), col.depths))
    return ck.Pts.concat(out) if out else EMPTY


def stagger_stations(prob: Problem) -> ck.Pts | None:
    """Staggered columns (:mod:`geocage.cover.stagger`) on every part; None if a part gets stuck."""
    out = []
    for line in prob.lines:
        cols = dp_stagger(line, prob.radius * R_OPT)
        if cols is None:
            return None
        out += [line.pts(np.full(z.size, s), z) for s, z in cols]
    return ck.Pts.concat(out) if out else EMPTY


def repair(prob: Problem, st: ck.Pts) -> ck.Pts:
    """Add a station at every hole the certificate finds until there is none."""
    for _ in range(200):
        wit = prob.certify(st)
        if len(wit) == 0:
            return st
        st = ck.Pts.concat([st, stations_at(prob, wit)])
    msg = "internal error: the wall cover could not be repaired"  # pragma: no cover
    raise RuntimeError(msg)  # pragma: no cover


def thin(pts: ck.Pts, spacing_m: float) -> ck.Pts:
    """A subset of the points, at least ``spacing_m`` apart in arc length along each part."""
    order = np.lexsort((pts.s, pts.part))
    keep, last = [], (-1, -math.inf)
    for k in order:
        if pts.part[k] != last[0] or pts.s[k] - last[1] >= spacing_m:
            keep.append(k)
            last = (pts.part[k], pts.s[k])
    return pts.take(np.array(keep, int))


def stations_at(prob: Problem, holes: ck.Pts) -> ck.Pts:
    """A station at every hole, kept off the surface and the seabed (and a cone's vehicle's seabed)."""
    add = []
    for part in np.unique(holes.part):
        w = holes.take(np.flatnonzero(holes.part == part))
        _, _, dl = prob.lines[part].at(w.s)
        eps = ck.clearance(dl, prob.radius)
        fits = dl >= 2 * eps  # no station where the water is too shallow to hold in (or on the coast's land)
        w = w.take(np.flatnonzero(fits)) if not fits.all() else w
        dl, eps = dl[fits], eps[fits]
        add.append(prob.lines[part].pts(w.s, np.clip(w.z, eps, np.maximum(dl - eps, eps))))
    return ck.Pts.concat(add)


def _resolve(
    prob: Problem, st: ck.Pts, rm: np.ndarray, cand: ck.Pts, limit_s: float, work: list[int]
) -> ck.Pts | None:
    """Re-cover what the stations ``rm`` cover with fewer, keeping the others; None if no gain.

    The window's LP relaxation is solved first: if it needs as many stations
    as the window has, no MILP is tried. ``work[0]`` grows by what was solved.
    """
    rem = st.take(np.flatnonzero(rm))
    keep = st.take(np.flatnonzero(~rm))
    allc = ck.Pts.concat([cand, rem])
    rad = np.r_[np.full(len(cand), prob.radius * R_OPT), np.full(len(rem), prob.radius)]
    near_keep = keep.take(np.flatnonzero(near(keep, rem, 3 * prob.radius)))
    for _ in range(6):
        smp = prob.samples()
        smp = smp.take(np.flatnonzero(near(smp, rem, prob.radius)))
        hit = ck.cover_matrix(prob.geom, smp, rem, prob.radius).getnnz(axis=1) > 0
        smp = smp.take(np.flatnonzero(hit))
        done = ck.cover_matrix(prob.geom, smp, near_keep, prob.radius).getnnz(axis=1) > 0
        a = ck.cover_matrix(prob.geom, smp.take(np.flatnonzero(~done)), allc, rad)
        lp, _ = cm.lp_cover(a)
        work[0] += a.nnz
        if math.ceil(lp - 1e-6) >= len(rem):
            return None
        work[0] += 4 * a.nnz
        res = cm.solve_milp(a, time_limit_s=limit_s, node_limit=_LNS_NODES)
        if res is None or res[0].size >= len(rem):
            return None
        new = ck.Pts.concat([keep, allc.take(res[0])])
        wit = prob.certify(new)
        if len(wit) == 0:
            return new
        prob.witnesses.append(wit)
    return None


def improve_lns(prob: Problem, st: ck.Pts, deadline: float) -> ck.Pts:
    """Large-neighbourhood search: re-solve windows of the wall exactly, keep what saves stations.

    It stops after ``_LNS_WORK`` of solver work (the same windows on any
    machine) or, as a safety net, at ``deadline``.
    """
    r = prob.radius
    width, step = 4.0 * r, 1.5 * r
    tried: set[bytes] = set()
    work = [0]
    for _ in range(4):
        gained = False
        for line in prob.lines:
            starts = np.arange(0.0, max(line.length - (0 if line.closed else width - step), step), step)
            for lo in starts:
                if work[0] >= _LNS_WORK or time.monotonic() > deadline:
                    return st
                rel = st.s - lo
                if line.closed:
                    rel = np.mod(rel, line.length)
                rm = (st.part == line.index) & (rel >= 0) & (rel <= width)
                key = np.round(np.column_stack([st.s[rm], st.z[rm]]), 3).tobytes()
                if rm.sum() < 2 or key in tried:
                    continue
                tried.add(key)
                cand = candidate_grid(
                    prob, r / 6.0, part=line.index, lo=lo - 0.25 * r, hi=lo + width + 0.25 * r
                )
                new = _resolve(prob, st, rm, cand, max(deadline - time.monotonic(), 0.0), work)
                if new is not None:
                    st, gained = new, True
        if not gained:
            break
    return st


def solve_all_milp(
    prob: Problem,
    start: ck.Pts,
    deadline: float,
    start_method: str,
    *,
    max_nonzeros: int | None = None,
    cap: int | None = None,
) -> tuple[ck.Pts, str]:
    """The whole wall as one MILP (certificate holes added as rows until none is left).

    With ``max_nonzeros`` a MILP larger than that is not tried (HiGHS can sit
    at the root of a large one for many seconds and the work it does there
    cannot be bounded by node counts): the DP's stations stand. With
    ``cap`` and more stations than that to start from, the MILP is not
    solved if its LP relaxation already needs more than ``cap`` (the rows
    only grow from round to round, so no round could reach it).
    """
    cand = candidate_grid(prob, prob.radius / 8.0)
    allc = ck.Pts.concat([cand, start])
    rad = np.r_[np.full(len(cand), prob.radius * R_OPT), np.full(len(start), prob.radius)]
    for _ in range(_MILP_ROUNDS):
        if time.monotonic() > deadline:
            break
        a = ck.cover_matrix(prob.geom, prob.samples(), allc, rad)
        if max_nonzeros is not None and a.nnz > max_nonzeros:
            break
        if cap is not None and len(start) > cap and math.ceil(cm.lp_cover(a)[0] - _BOUND_TOL) > cap:
            break
        res = cm.solve_milp(a, time_limit_s=deadline - time.monotonic(), node_limit=_MILP_NODES)
        if res is None:
            break
        new = allc.take(res[0])
        if len(new) > len(start) or (len(new) == len(start) and not res[1]):
            break
        wit = prob.certify(new)
        if len(wit) == 0:
            return new, "milp" if res[1] else "milp-timeout"
        prob.witnesses.append(wit)
    return start, start_method


def solve_greedy(prob: Problem) -> ck.Pts:
    """The paper's baseline: greedy set cover of wall samples.

    Samples ``h`` apart in arc length and depth are covered with the range
    shrunk by ``h / sqrt(2)`` (every wall point lies that close to a sample
    where the seabed is smooth); holes the certificate still finds are
    added as rows and covered greedily too.
    """
    h = prob.radius / 10.0
    smp = sample_grid(prob, h)
    cand = candidate_grid(prob, prob.radius / 8.0)
    reach = prob.radius * R_OPT - h / math.sqrt(2.0)
    chosen = cm.solve_greedy(ck.cover_matrix(prob.geom, smp, cand, reach))
    for _ in range(100):
        st = cand.take(chosen)
        wit = prob.certify(st)
        if len(wit) == 0:
            return st
        aw = ck.cover_matrix(prob.geom, wit, cand, prob.radius * R_OPT)
        aw = aw[np.flatnonzero(aw[:, chosen].getnnz(axis=1) == 0)]
        extra = cm.solve_greedy(aw)
        if extra.size == 0:
            return repair(prob, st)
        chosen = np.r_[chosen, extra]
    return repair(prob, cand.take(chosen))


def bound_candidates(prob: Problem):
    """Candidate stations for the bound's LP: (step, part, lo, hi) -> grid, in the water or not."""

    def cands(step: float, part: int, lo: float, hi: float) -> ck.Pts:
        return candidate_grid(prob, step, part=part, lo=lo, hi=hi, in_water=False)

    return cands


def find_stations(
    prob: Problem, method: str, search_end: float, cap: int | None = None
) -> tuple[ck.Pts, str]:
    """Stations by the chosen method, and what was used.

    ``cap``: the caller has no use for more stations than this (a fleet, or
    a search that wants fewer than its best); the whole-wall MILP is then
    skipped where its LP relaxation proves it cannot get there.
    """
    if method == "greedy":
        return solve_greedy(prob), "greedy"
    st, used = repair(prob, dp_stations(prob)), "dp"
    staggered = stagger_stations(prob)
    if staggered is not None:
        staggered = repair(prob, staggered)
        if len(staggered) < len(st):
            st, used = staggered, "stagger"
    if method == "milp" or (method == "auto" and len(st) <= _MILP_MAX_STATIONS):
        st, used = solve_all_milp(
            prob, st, search_end, used, max_nonzeros=None if method == "milp" else _MILP_NNZ, cap=cap
        )
    if used in ("dp", "stagger") and method != "milp" and time.monotonic() < search_end:
        n0 = len(st)
        st = improve_lns(prob, st, search_end)
        used = f"{used}+lns" if len(st) < n0 else used
    return st, used


def place_vehicles(prob: Problem, st: ck.Pts) -> np.ndarray:
    """Vehicle positions: the station (sphere) or off the wall on a side in water (cone).

    A cone's vehicle looks along the chord normal of the wall over its disc
    and holds ``reach_m`` off the wall less how far the wall within a radius
    bends away from it (so the wall stays in front of the cone's base); of
    the sides in water it takes the one the wall bends towards.
    """
    xyz = np.column_stack([st.xy, st.z])
    if prob.cone is None or len(st) == 0:
        return xyz.copy()
    normal, away = np.zeros((len(st), 2)), np.zeros((len(st), 2))
    for line in prob.lines:
        sel = np.flatnonzero(st.part == line.index)
        if sel.size:
            normal[sel], e_plus, e_minus = wall_offsets(line.s, line.xy, line.closed, st.s[sel], prob.radius)
            # a vehicle on +normal sees the wall bend away from it by e_minus
            away[sel] = np.column_stack([e_minus, e_plus])
    standoff = prob.cone.reach_m * R_OPT - away  # the wall's farthest point stays in front of the base
    apex = [st.xy + standoff[:, k : k + 1] * sign * normal for k, sign in ((0, 1.0), (1, -1.0))]
    dv = np.column_stack([np.nan_to_num(prob.terrain.vehicle_seabed_at(*a.T), nan=0.0) for a in apex])
    cone = prob.cone
    wet = dv - ck.MIN_WATER_M.get() >= st.z[:, None]  # the vehicle keeps min_water_m above the seabed
    sees = cone.slope * standoff > cone.drift_m * math.hypot(1.0, cone.slope)  # covers its own point
    ok = wet & sees
    bad = np.flatnonzero(~ok.any(axis=1))
    if bad.size:
        i = bad[0]
        where = f"station ({st.xy[i, 0]:.1f}, {st.xy[i, 1]:.1f}, depth {st.z[i]:.1f} m)"
        if not wet[i].any():
            why = (
                f"puts the vehicle of {where} on land or into the seabed on both sides of the wall (seabed "
                f"{dv[i, 0]:.1f} m and {dv[i, 1]:.1f} m there); use a smaller cone_height_m"
            )
        else:
            why = (
                f"is too short for the wall at {where}: it bends away from the vehicle by "
                f"{away[i][wet[i]].min():.1f} m over a disc, so the cone would cover nothing; use a taller "
                "cone_height_m or sphere sensors"
            )
        # this wall cannot be manned by these cones (another design time may be): infeasible, not bad input
        raise InfeasibleError(f"cone_height_m = {cone.height_m:g} {why}")
    first = ok[:, 0] & (~ok[:, 1] | (away[:, 0] <= away[:, 1]))
    return np.column_stack([np.where(first[:, None], apex[0], apex[1]), st.z])


def cone_repair(prob: Problem, st: ck.Pts) -> tuple[ck.Pts, np.ndarray]:
    """Place the vehicles, prove the exact cones, add a station at every hole until none is left.

    The stations were placed for the disc a cone covers on a straight wall;
    where the wall bends away from a vehicle its cone covers less, and the
    proof (:func:`geocage.cover.kernels.certify` with the cones) finds it.
    """
    vehicles = place_vehicles(prob, st)
    fewest, stalled = math.inf, 0
    for _ in range(100):
        cones = prob.cone.cones(st, vehicles)
        holes = ck.certify(prob.geom, prob.cells, st, prob.radius, prob.depth_at, cones=cones)
        if len(holes) == 0:
            return st, vehicles
        stalled = stalled + 1 if len(holes) >= fewest else 0
        fewest = min(fewest, len(holes))
        if stalled >= 3:  # stations added at the holes do not cover them
            break
        add = stations_at(prob, thin(holes, 0.5 * prob.radius))
        st = ck.Pts.concat([st, add])
        vehicles = np.vstack([vehicles, place_vehicles(prob, add)])
    c, (x, y), z = prob.cone, holes.xy[0], holes.z[0]
    seabed = float(np.nan_to_num(prob.depth_at(np.array([x]), np.array([y])), nan=0.0)[0])
    if seabed < 2 * ck.MIN_WATER_M.get():  # too shallow to hold in: an infeasible cover, not bad input
        msg = (
            f"no station fits in the water near ({x:.1f}, {y:.1f}) (seabed {seabed:.1f} m); "
            "a cage elsewhere or less missions.min_water_m"
        )
        raise InfeasibleError(msg)
    msg = (
        f"cone sensors (cone_height_m = {c.height_m:g}, range_m = {c.range_m:g}) cannot cover the wall near "
        f"({x:.1f}, {y:.1f}) at depth {z:.1f} m: the wall bends or the water shoals too sharply there for "
        "so flat a cone; use a taller cone_height_m, sphere sensors, or move the cage"
    )
    raise InputError(msg)


def bound_count(
    terrain: Terrain,
    wall: tuple[WallProfile, ...],
    shape: str,
    prob: Problem,
    cone: ConeSpec | None,
    deadline: float,
) -> float:
    """The proven lower bound on the station count, rounded up to a whole count.

    Independent of the stations, so :func:`geocage.cover.wall.cover_wall` runs it
    on a thread beside the placement (HiGHS and numpy release the GIL): the
    2000 m strip took 5.1-5.3 s one after the other, 3.1-4.1 s side by side
    on two cores. A cone's bound is for the flat disc its vehicle's standoff
    allows.
    """
    flat = (
        prob
        if cone is None
        else build_problem(terrain, wall, shape, flat_cone(cone).radius_m, flat_cone(cone))
    )
    bound = lower_bound(flat, bound_candidates(flat), deadline)
    return float(math.ceil(bound - _BOUND_TOL))  # a station count is a whole number


def place(
    prob: Problem, method: str, search_end: float, cap: int | None = None
) -> tuple[ck.Pts, str, np.ndarray]:
    """Stations, the method used, and the vehicles (a cone's proven and repaired); ``cap`` as in
    :func:`find_stations`."""
    st, used = find_stations(prob, method, search_end, cap)
    if prob.cone is None or not len(st):
        return st, used, place_vehicles(prob, st)
    n_model = len(st)
    st, vehicles = cone_repair(prob, st)
    if len(st) > n_model:
        logger.debug("cover: %d stations added where the wall bends off the cones", len(st) - n_model)
    return st, used, vehicles


def sweep_bands(
    terrain: Terrain,
    wall: tuple[WallProfile, ...],
    cone: ConeSpec,
    method: str,
    search_end: float,
    first: tuple[ck.Pts, str, np.ndarray],
    cap: int | None = None,
) -> tuple[ck.Pts, str, np.ndarray]:
    """On a tightly bent wall, cones placed for a narrower band too; the fewest proven stations win.

    The band :func:`fit_band` allows for (how far the wall leaves a disc's
    plane) shortens the standoff and so the disc stations are placed for.
    But where the wall bends away from the vehicle, it bends to where the cone
    is wider, and the exact cones (proven and repaired by :func:`cone_repair`
    either way) cover more than that disc. On the Medes plan's wall (about
    330 m around the sighting, band about 30 % of the reach) 3/4 of the band
    needs 7 stations and half of it 6, where the whole band needs 8. Tried
    only on small walls
    (``_SWEEP_MAX_STATIONS``) with a band over ``_SWEEP_BAND`` of the reach,
    where it costs little.
    """
    st, used, vehicles = first
    if len(st) > _SWEEP_MAX_STATIONS or cone.band_m <= _SWEEP_BAND * cone.reach_m:
        return st, used, vehicles
    for factor in _SWEEP_FACTORS:
        narrow = ConeSpec(cone.height_m, cone.range_m, cone.drift_m, cone.band_m * factor)
        try:
            prob = build_problem(terrain, wall, "cone", narrow.radius_m, narrow)
            got = place(prob, method, search_end, cap)
        except (InputError, InfeasibleError):  # the narrower band leaves a hole its stations cannot cover
            continue
        if len(got[0]) < len(st):
            st, used, vehicles = got
    return st, used, vehicles
