"""Benchmark geocage.reach.fields on the real Kattegat grid (600 x 1000 cells of 400 m).

Prints, in one process:

* the entity arrival field (corner-lattice Dijkstra) time, and its accuracy
  against the straight line in open water (synthetic grid, by distance);
* transit routes for 10 starts to N targets (Dijkstra + string pulling);
* the same single-source Dijkstra in networkx on the same graph, on a window
  of the grid (``--window``, default 250 cells; ``--window 0`` = the whole
  grid, which needs a few GB of memory), and the ratio.

Run: ``.venv/bin/python bench/bench_reach.py [--targets 20] [--window 250] [--many 1000]``
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import networkx as nx
import numpy as np
from scipy.sparse.csgraph import dijkstra

from geocage.reach import fields as reach
from geocage.reach import kernels as kernels
from geocage.terrain import read_terrain

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("GEOCAGE_SHARED_DATA", ROOT.parent / "shared" / "data"))
REGION = DATA / "kattegat_danish_straits"


def timed(func):
    t0 = time.perf_counter()
    out = func()
    return time.perf_counter() - t0, out


def open_water_accuracy() -> None:
    """Shortfall of the lattice bound (without the straight-line floor) vs the truth."""
    n = 420
    lattice = reach._water_lower_bound_cells(np.ones((n, n), dtype=bool), 10, 10)
    r, c = np.mgrid[0:n, 0:n]
    gap = np.hypot(np.maximum(np.abs(r - 10) - 1, 0), np.maximum(np.abs(c - 10) - 1, 0))
    print("open water, lattice bound vs straight line between the cells (worst over directions):")
    for dist in (25, 50, 100, 200, 400):
        ring = (gap >= dist - 0.5) & (gap < dist + 0.5)
        short = 1.0 - lattice[ring] / gap[ring]
        print(f"  {dist:4d} cells: {100 * short.max():5.2f} % earlier (mean {100 * short.mean():4.2f} %)")
    print("  the field is max(lattice bound, straight line): exact in open water")


def networkx_ratio(water_or_unknown: np.ndarray, window: int) -> None:
    """csgraph vs networkx single-source Dijkstra on the same corner-lattice graph."""
    rows, cols = water_or_unknown.shape
    if window:
        r0, c0 = max(0, rows // 2 - window // 2), max(0, cols // 2 - window // 2)
        water_or_unknown = water_or_unknown[r0 : r0 + window, c0 : c0 + window]
    graph = kernels.corner_lattice_graph(np.pad(water_or_unknown, 1, constant_values=True))
    source = int(np.argmax(np.diff(graph.indptr) > 0))
    t_cs, dist = timed(lambda: dijkstra(graph, directed=True, indices=source))
    t_build, g_nx = timed(lambda: nx.from_scipy_sparse_array(graph, create_using=nx.DiGraph))
    t_nx, lengths = timed(lambda: nx.single_source_dijkstra_path_length(g_nx, source))
    worst = max(abs(dist[k] - v) for k, v in lengths.items())
    if worst > 1e-6:
        raise SystemExit(f"networkx and csgraph disagree by {worst}")
    print(
        f"Dijkstra on {water_or_unknown.shape} cells ({graph.shape[0]} nodes, {graph.nnz} arcs): "
        f"csgraph {t_cs:.3f} s, networkx {t_nx:.3f} s (+{t_build:.1f} s to build): "
        f"ratio {t_nx / t_cs:.1f}x"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=20)
    parser.add_argument("--window", type=int, default=250, help="networkx window side (0 = all)")
    parser.add_argument("--many", type=int, default=0, help="also time this many starts to 5 targets")
    args = parser.parse_args()
    t_read, terrain = timed(lambda: read_terrain(REGION / "bathymetry.tif", REGION / "land.shp"))
    print(f"read_terrain {terrain.shape} in {t_read:.2f} s; {int(terrain.water.sum())} water cells")
    open_water_accuracy()

    rng = np.random.default_rng(3)
    water = np.argwhere(terrain.water)
    sighting_rc = water[len(water) // 2]
    sx, sy = terrain.transform @ (sighting_rc[1] + 0.5, sighting_rc[0] + 0.5)
    t_field, field = timed(lambda: reach.entity_arrival_s(terrain, (sx, sy), speed_m_s=1.5))
    disc = reach.entity_arrival_s(terrain, (sx, sy), speed_m_s=1.5, method="euclidean")
    ok = np.isfinite(field)
    later = field[ok] > disc[ok] * 1.01
    delay = np.median(field[ok][later] / disc[ok][later])
    print(
        f"entity field (water): {t_field:.3f} s; {int(ok.sum())} cells reachable; land delays "
        f"{100 * later.mean():.0f} % of them by > 1 % (median x{delay:.2f})"
    )
    t_poly, poly = timed(lambda: reach.contaminated_polygon(terrain, field, 6 * 3600.0))
    print(f"contaminated polygon at 6 h: {t_poly:.3f} s, {poly.area / 1e6:.0f} km2")

    def pick(n: int) -> np.ndarray:
        rc = water[rng.choice(len(water), n, replace=False)] + 0.5
        x, y = terrain.transform @ (rc[:, 1], rc[:, 0])
        return np.column_stack([x, y, np.zeros(n)])

    starts, targets = pick(10), pick(args.targets)
    t_transit, routes = timed(
        lambda: reach.transit_routes(terrain, starts, targets, speed_m_s=2.0, allow_unreachable=True)
    )
    fin = np.isfinite(routes.eta_s)
    straight = np.linalg.norm(starts[:, None, :] - targets[None, :, :], axis=2)
    print(
        f"transit 10 starts x {args.targets} targets: {t_transit:.2f} s; {int(fin.sum())} reachable; "
        f"route / straight line median {np.median(routes.length_m[fin] / straight[fin]):.3f}, "
        f"max {np.max(routes.length_m[fin] / straight[fin]):.2f}"
    )
    if args.many:
        many = pick(args.many)
        t_many, routes = timed(
            lambda: reach.transit_routes(terrain, many, targets[:5], speed_m_s=2.0, allow_unreachable=True)
        )
        print(f"transit {args.many} starts x 5 targets (Dijkstra from the targets): {t_many:.2f} s")
    networkx_ratio(terrain.water | terrain.unknown, args.window)


if __name__ == "__main__":
    main()
