"""Lower bound on the station count of a wall cover (private, for :mod:`geocage.cover.wall`).

Weak duality. Cut the wall into vertical pieces and give piece k a weight
``w_k >= 0``, spread evenly over its depth. A station covers the share of
each piece inside its ball; its *load* is the weight so covered. If every
station anywhere on the wall (in the water) has load at most 1, a cover of n
stations covers every piece, so ``n >= sum(w)``.

The weights come from the covering LP (piece groups x candidate stations),
solved whole for a part up to 64 r long and in overlapping windows blended
with hat functions (:func:`_hats`) on a longer one; a copy is smoothed
along the wall (:func:`_diffusion`: LP duals are spiky vertices). The
heaviest stations the branch and bound finds between the candidates are
added as columns and the LP solved again while time allows. Two ways then
make the loads at most 1, both proven for stations at *any* position:

* global: divide by ``L``, an upper bound on the load of any station
  (:func:`geocage.cover.loads.max_load`);
* local: divide each piece's weight by ``cap_k``, an upper bound on the load
  of any station that reaches piece k (:func:`load_caps`). A station x then
  has load ``sum_k a_kx w_k / cap_k <= sum_k a_kx w_k / load(x) = 1``, as
  ``cap_k >= load(x)`` for every piece it reaches. The LP's loads exceed 1
  only in places (between candidates, at window seams), so this keeps most
  of the weight where the global division loses it everywhere.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse

import geocage.cover.kernels as ck
import geocage.cover.loads as cl
import geocage.cover.milp as cm

if TYPE_CHECKING:  # pragma: no cover
    from geocage.cover.problem import Problem

Candidates = Callable[[float, int, float, float], ck.Pts]  # (step, part, lo, hi) -> stations


def pieces(prob: Problem, step: float, *, spread: int = 4) -> tuple[cl.Pieces, np.ndarray, np.ndarray]:
    """Wall pieces carrying the dual weights, the weight group of each, and the groups' places.

    A group's place is (part, column, mid depth fraction).

    The wall is cut into columns ``step`` wide; a column's rows (thinner at
    the surface and the seabed) are groups, each spread evenly over
    ``spread`` vertical sub-pieces across the column, every sub-piece
    splitting its own depth. Spreading keeps the load of a station nearly
    continuous in its position, which keeps the bound tight.
    """
    empty = ck.Pts(np.zeros(0, int), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    out, za, zb, group, meta = [], [], [], [], []
    g = 0
    for line in prob.lines:
        n = max(math.ceil(line.length / step), 1)
        width = line.length / n
        centre = (np.arange(n) + (0.0 if line.closed else 0.5)) * width
        sub = centre[:, None] + ((np.arange(spread) + 0.5) / spread - 0.5)[None, :] * width
        _, d, _ = line.at(sub.ravel())
        d = d.reshape(sub.shape)
        for k in range(n):
            dk = float(d[k].max())
            if dk <= 0:
                continue
            rows = max(math.ceil(dk / step), 1)
            frac = np.unique(np.r_[0.0, 0.125 / rows, np.linspace(0.0, 1.0, rows + 1), 1 - 0.125 / rows, 1.0])
            z = d[k][:, None] * frac[None, :]
            ok = d[k] > 0
            m = frac.size - 1
            out.append(line.pts(np.repeat(sub[k][ok], m), z[ok, :-1].ravel()))
            za.append(z[ok, :-1].ravel())
            zb.append(z[ok, 1:].ravel())
            group.append(np.tile(g + np.arange(m), int(ok.sum())))
            meta.append(
                np.column_stack([np.full(m, line.index), np.full(m, k), 0.5 * (frac[:-1] + frac[1:])])
            )
            g += m
    if not out:
        return cl.Pieces(empty, np.zeros(0), np.zeros(0)), np.zeros(0, int), np.zeros((0, 3))
    pcs = cl.Pieces(ck.Pts.concat(out), np.concatenate(za), np.concatenate(zb))
    return pcs, np.concatenate(group), np.concatenate(meta)


def _diffusion(prob: Problem, meta: np.ndarray) -> sparse.csr_matrix:
    """Mass-preserving smoothing of group weights: half to the matching rows of the two neighbour columns.

    ``meta`` rows are (part, column, mid depth fraction) per group; a row is
    matched to the row of the next column whose mid fraction is nearest.
    """
    n = meta.shape[0]
    src, dst = [], []
    for line in prob.lines:
        on = np.flatnonzero(meta[:, 0] == line.index)
        cols = np.unique(meta[on, 1]).astype(int)
        by_col = {c: on[meta[on, 1] == c] for c in cols}
        for i, c in enumerate(cols):
            nxt = cols[(i + 1) % cols.size] if line.closed or i + 1 < cols.size else None
            if nxt is None or nxt == c:
                continue
            a, b = by_col[c], by_col[nxt]
            fa, fb = meta[a, 2], meta[b, 2]
            j = np.clip(np.searchsorted(fb, fa), 1, fb.size - 1) if fb.size > 1 else np.zeros(fa.size, int)
            if fb.size > 1:
                j = np.where(np.abs(fb[j - 1] - fa) <= np.abs(fb[j] - fa), j - 1, j)
            src += [a, b[j]]
            dst += [b[j], a]
    if not src:
        return sparse.identity(n, format="csr")
    s_i, d_i = np.concatenate(src), np.concatenate(dst)
    move = sparse.csr_matrix((np.full(s_i.size, 1.0), (d_i, s_i)), shape=(n, n))
    out_deg = np.asarray(move.sum(axis=0)).ravel()
    keep = sparse.diags(1.0 - 0.5 * (out_deg > 0))
    scale = sparse.diags(np.where(out_deg > 0, 0.5 / np.maximum(out_deg, 1), 0.0))
    return (keep + move @ scale).tocsr()


def _hats(prob: Problem, part: np.ndarray, s: np.ndarray, spacing: float) -> list[tuple]:
    """Overlapping windows: (part, centre, half-width, weight of each point), weights summing to 1.

    A part up to ``spacing`` long is one window; a longer one gets hat
    functions of arc length (linear interpolation's basis) about ``spacing``
    apart, so a ball sees only a slow change of weight.
    """
    out = []
    for line in prob.lines:
        on = part == line.index
        if line.length <= spacing:
            out.append((line.index, 0.5 * line.length, line.length, on * 1.0))
            continue
        n = max(round(line.length / spacing), 2)
        h = line.length / n
        for c in np.arange(n if line.closed else n + 1) * h:
            dist = np.abs(s - c)
            if line.closed:
                dist = np.minimum(dist, line.length - dist)
            out.append((line.index, c, h, np.where(on, np.clip(1.0 - dist / h, 0.0, 1.0), 0.0)))
    return out


def _windows(
    prob: Problem,
    cands: Candidates,
    pcs: cl.Pieces,
    agg: sparse.csr_matrix,
    g_part: np.ndarray,
    g_s: np.ndarray,
    step: float,
    spacing: float,
) -> list[list]:
    """Per window: [its groups, their hat weights, LP matrix (groups x candidate stations)]."""
    r = prob.radius
    wins = []
    for part, c, h, phi in _hats(prob, g_part, g_s, spacing):
        rows = np.flatnonzero(phi > 0)
        cand = cands(step, part, c - h - r, c + h + r)
        wins.append([rows, phi[rows], agg[rows] @ cl.piece_matrix(prob.geom, pcs, cand, r)])
    return wins


def lower_bound(
    prob: Problem,
    cands: Candidates,
    deadline: float,
    *,
    step_frac: float = 1 / 3,
    spread: int = 4,
    band_frac: float = 0.25,
    window_r: float = 64.0,
    rounds_share: float = 0.4,
) -> float:
    """Weak duality: the most weight no station can cover more than 1 of (module docstring).

    LP rounds (windows, then heavy stations added as columns) run for the
    first ``rounds_share`` of the time to ``deadline``, the local capping of the best
    weights the rest; the first round and the first levels of one capping
    always complete. ``cands(step, part, lo, hi)`` gives candidate stations
    on ``step`` grids over [lo, hi] of a part (in the water or not: the LP
    only needs columns).
    """
    r = prob.radius
    started = time.monotonic()
    pcs, group, meta = pieces(prob, r * step_frac, spread=spread)
    if len(pcs) == 0:
        return 0.0
    n_g = int(group.max()) + 1
    share = np.bincount(group, minlength=n_g).astype(float)
    g_part = np.zeros(n_g, int)
    g_part[group] = pcs.at.part
    g_s = np.zeros(n_g)
    np.maximum.at(g_s, group, pcs.at.s)
    agg = sparse.csr_matrix((1.0 / share[group], (group, np.arange(group.size))), shape=(n_g, group.size))
    cells = cl.coarse_cells(prob.cells, r / 4.0)
    wins = _windows(prob, cands, pcs, agg, g_part, g_s, r * step_frac, window_r * r)
    smooth = _diffusion(prob, meta)
    rounds_end = started + rounds_share * (deadline - started)
    best, best_w = 0.0, {}
    for _ in range(8):
        y = np.zeros(n_g)
        for rows, phi, a in wins:
            y[rows] += phi * cm.lp_cover(a)[1]
        ys = y
        for _step in range(12):
            ys = smooth @ ys
        for name, yv in (("smooth", ys), ("raw", y)):
            w = yv[group] / share[group]
            ub, found = cl.max_load(prob.geom, cells, pcs, w, r, prob.depth_at)
            heavy = found if name == "raw" else None
            if ub > 0 and float(yv.sum()) / ub > best_w.get(name, (0.0,))[0]:
                best_w[name] = (float(yv.sum()) / ub, w)
        best = max((v[0] for v in best_w.values()), default=0.0)
        if ub <= 1.0 + 4e-3 or len(heavy) == 0 or time.monotonic() > rounds_end:
            break
        extra = (agg @ cl.piece_matrix(prob.geom, pcs, heavy, r)).tocsc()
        for win in wins:
            sub = extra[win[0]]
            win[2] = sparse.hstack([win[2], sub[:, np.flatnonzero(sub.getnnz(axis=0))]]).tocsr()
    for i, (_, w) in enumerate(sorted(best_w.values(), key=lambda v: -v[0])):
        if i > 0 and time.monotonic() > deadline:
            break
        cap = load_caps(prob.geom, cells, pcs, w, r, prob.depth_at, band=r * band_frac, deadline=deadline)
        best = max(best, float(np.sum(np.where(cap > 0, w / np.where(cap > 0, cap, 1.0), 0.0))))
    return best


# ---------------------------------------------------------------- local caps


def _cell_pieces(geom, cells, pcs, radius):
    """(cell, piece, chord half, chord half from the mid point) for every piece the cell's stations may reach.

    The first half is an upper bound over the cell (its nearest point), the
    second exact for a station at the cell's mid point (0 if out of reach).
    """
    ic, jp = ck.cell_pairs(geom, cells, pcs.at, radius)
    sub, at = cells.take(ic), pcs.at.take(jp)
    rho = ck.reach_min(geom, sub, at)
    ok = np.flatnonzero(rho <= radius)
    sub, at = sub.take(ok), at.take(ok)
    mid = ck.cell_mid(sub)
    rho_mid = ck.reach_min(geom, ck.Cells(sub.part, mid.s, mid.s, mid.xy, mid.xy, sub.d_a, sub.d_b), at)
    half = np.sqrt(np.maximum(radius * radius - rho[ok] ** 2, 0.0))
    return ic[ok], jp[ok], half, np.sqrt(np.maximum(radius * radius - rho_mid**2, 0.0))


def _band_max(cell, za, zb, half, dens, top, band, nb):
    """Per cell and depth band k, max load over z in [k band, (k + 1) band] & [0, top], shape (cells, nb).

    The load ``sum dens * |[za, zb] & [z - half, z + half]|`` is piecewise
    linear in z, so its maximum over a band is at a breakpoint inside or at
    an end of the band; bands wholly deeper than ``top`` are -inf.
    """
    n = top.size
    k = np.tile(np.arange(nb + 1), n)
    probe_c = np.repeat(np.arange(n), nb + 1)
    probe_z = np.minimum(k * band, top[probe_c])
    cc = np.concatenate([cell] * 4 + [probe_c])
    pos = np.concatenate([za - half, za + half, zb - half, zb + half, probe_z])
    slope = np.concatenate([dens, -dens, -dens, dens, np.zeros(probe_c.size)])
    tag = np.r_[np.full(4 * cell.size, -1), k]
    order, _, _, val = cl.ramps_at_breaks(cc, pos, slope)
    cc, pos, tag = cc[order], pos[order], tag[order]
    t = top[cc]
    # breakpoints in [0, top]: their band; at the top of a band ending there, that band
    kb = np.floor(pos / band).astype(int)
    kb = np.where((kb >= 1) & (kb * band >= t - 1e-12), kb - 1, kb)
    bp = (tag < 0) & (pos >= -1e-12) & (pos <= t + 1e-12)
    # a probe at k band (or at the top) closes band k - 1 and opens band k
    opens = (tag >= 0) & (tag * band < t - 1e-12)
    closes = (tag >= 1) & ((tag - 1) * band < t - 1e-12)
    idx = np.concatenate(
        [(cc * nb + np.minimum(kb, nb - 1))[bp], (cc * nb + tag)[opens], (cc * nb + tag - 1)[closes]]
    )
    out = np.full(n * nb, -np.inf)
    np.maximum.at(out, idx, np.concatenate([val[bp], val[opens], val[closes]]))
    return out.reshape(n, nb)


def load_caps(
    geom: ck.Geom,
    cells: ck.Cells,
    pcs: cl.Pieces,
    w: np.ndarray,
    radius: float,
    depth_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    band: float,
    tol: float = 0.01,
    levels: int = 8,
    deadline: float = math.inf,
    min_levels: int = 3,
) -> np.ndarray:
    """Per piece, an upper bound on the load of any station whose ball reaches it (0 if no weight).

    Station positions are boxes: a cell of ``cells`` (wet ones) times a depth
    band ``band`` high. A box's load is bounded over the whole box (the
    chord at the cell's nearest point, the depth maximised exactly) and
    achieved at the cell's mid point; branch and bound halves the cells of
    boxes whose bound exceeds, by more than ``tol``, both 1 and the best load
    achieved in the box they started in. When ``levels`` is reached, or
    ``deadline`` after ``min_levels``, the boxes left keep their bound. Each
    piece gets the largest bound of the boxes that may reach it.
    """
    cap = np.zeros(len(pcs))
    sel = np.flatnonzero(w > 0)
    active = cells.take(np.flatnonzero(cells.dbar > 0))
    if sel.size == 0 or active.s_a.size == 0:
        return cap
    pcs_w = cl.Pieces(pcs.at.take(sel), pcs.z_a[sel], pcs.z_b[sel])
    dens = w[sel] / (pcs_w.z_b - pcs_w.z_a)
    nb = max(math.ceil(float(active.dbar.max()) / band), 1)
    kk = np.arange(nb)
    is_open = kk[None, :] * band < active.dbar[:, None] + 1e-12
    root = np.arange(active.s_a.size * nb).reshape(-1, nb)
    best = np.zeros(root.size)
    for level in range(levels + 1):
        c, j, h, h_mid = _cell_pieces(geom, active, pcs_w, radius)
        ub = _band_max(c, pcs_w.z_a[j], pcs_w.z_b[j], h, dens[j], active.dbar, band, nb)
        if level == levels or (level >= min_levels and time.monotonic() > deadline):
            done = is_open.copy()
        else:
            mid = ck.cell_mid(active)
            d_mid = np.maximum(np.nan_to_num(depth_at(mid.xy[:, 0], mid.xy[:, 1]), nan=0.0), 0.0)
            val = _band_max(c, pcs_w.z_a[j], pcs_w.z_b[j], h_mid, dens[j], d_mid, band, nb)
            np.maximum.at(best, root[is_open], np.maximum(val[is_open], 0.0))
            done = is_open & (ub <= np.maximum(best[root], 1.0) * (1.0 + tol))
        _assign_caps(cap, sel, c, j, h, pcs_w, np.where(done, np.maximum(ub, 0.0), -np.inf), band)
        is_open &= ~done
        rows = np.flatnonzero(is_open.any(axis=1))
        if rows.size == 0:
            break
        active = ck.split_cells(active.take(rows), depth_at)
        is_open = np.r_[is_open[rows], is_open[rows]] & (kk[None, :] * band < active.dbar[:, None] + 1e-12)
        root = np.r_[root[rows], root[rows]]
    return cap


def _assign_caps(cap, sel, c, j, h, pcs_w, ub_done, band):
    """cap[piece] = max(cap, the bounds of the finished boxes of its cells whose band it may reach)."""
    nb = ub_done.shape[1]
    # a station in band k reaches the piece only if [k b - h, (k + 1) b + h] meets [z_a, z_b]
    k0 = np.clip(np.floor((pcs_w.z_a[j] - h) / band).astype(int), 0, nb - 1)
    k1 = np.clip(np.floor((pcs_w.z_b[j] + h) / band).astype(int), 0, nb - 1)
    cnt = k1 - k0 + 1
    owner, rank = ck.ranges(cnt)
    if owner.size == 0:
        return
    vals = ub_done[c[owner], k0[owner] + rank]
    starts = np.r_[0, np.cumsum(cnt)[:-1]]
    pair_max = np.maximum.reduceat(vals, starts)
    np.maximum.at(cap, sel[j], np.maximum(pair_max, 0.0))
