"""Benchmark the containing-cage min cut against networkx, PyMaxflow and OR-tools.

Every case runs in its own subprocess (so peak memory is the case's own) on the
same grid graph for all solvers: a synthetic seabed (smooth random depth 2–60 m,
islands, 100 m cells) with a contaminated disc in the middle and the frame as
the sink, or the real Kattegat raster. "ours" is :func:`geocage.cage.cut.min_cut`
(reduction + the default back end + cut extraction) on a prebuilt graph: the median
of up to three calls while they total under 2 s (the first call is shown too);
"cage" is the whole :func:`geocage.cage.cut.solve_cage` (graph, cut, lines, wall).
The baselines get the same reduced problem (terminals merged); PyMaxflow and
OR-tools are timed for building their graph and solving, networkx for
``minimum_cut`` alone (building its Python graph is reported apart). No import
is timed. The "big" case runs only ``solve_cage``, so its peak memory is the
cage's own. Times are CPU seconds of the case's process (all solvers are
single-threaded; on 2 shared cores the wall clock mostly measures the neighbours).

Run:  /work/main/.venv/bin/python bench/bench_cut.py [--quick | --full] [--only CASE,...]
(default: about 5 minutes of CPU; --full adds the 2000 x 2000 16-neighbourhood cage)
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geocage.cage import (  # noqa: E402
    build_grid_graph,
    min_cut,
    solve_cage,
)
from geocage.cage.maxflow import reduce_problem, solve_reduced  # noqa: E402
from geocage.terrain import make_terrain, read_terrain  # noqa: E402

KATTEGAT = ROOT.parent / "shared" / "data" / "kattegat_danish_straits"


def synthetic(size: int, seed: int = 0):
    """A size x size seabed with islands and a contaminated disc in the middle."""
    rng = np.random.default_rng(seed)
    z = ndimage.gaussian_filter(rng.normal(size=(size, size)), size / 40.0, mode="wrap")
    z = (z - z.mean()) / z.std()
    depth = np.clip(30.0 + 18.0 * z, 2.0, 60.0)
    depth[z < -1.9] = 0.0  # islands on the shallowest ground
    terrain = make_terrain(depth, cell_size_m=100.0, source=f"synthetic {size}x{size}")
    rows, cols = np.mgrid[:size, :size]
    disc = (rows - size / 2) ** 2 + (cols - size / 2) ** 2 < (size / 20.0) ** 2
    return terrain, disc & terrain.water


def kattegat():
    terrain = read_terrain(KATTEGAT / "bathymetry.tif", KATTEGAT / "land.shp")
    x, y = terrain.cell_centres()
    disc = (x - 590_500.0) ** 2 + (y - 6_190_500.0) ** 2 < 5_000.0**2  # beside Samsø
    return terrain, disc & terrain.water


def problem_of(graph, source):
    keep = ~source.ravel() & ~graph.sink.ravel()
    return reduce_problem(graph.tail, graph.head, graph.capacity_m2, source.ravel(), keep)


def clock() -> float:
    """CPU seconds of this process: every solver here is single-threaded, and on 2 shared
    cores the wall clock mostly measures the neighbours."""
    return time.process_time()


def time_networkx(graph, source) -> tuple[float, float, float]:
    """Build the networkx graph of the reduced problem, then time ``minimum_cut`` alone."""
    import networkx as nx

    t0 = clock()
    p = problem_of(graph, source)
    g = nx.DiGraph()
    m = p.m
    for tail, head, capacity in p.chunks:
        for t, h, c in zip(tail.tolist(), head.tolist(), capacity.tolist(), strict=True):
            g.add_edge(t, h, capacity=c)
            g.add_edge(h, t, capacity=c)
    for v in np.flatnonzero(p.source_m2).tolist():
        g.add_edge(m, v, capacity=float(p.source_m2[v]))
    for v in np.flatnonzero(p.sink_m2).tolist():
        g.add_edge(v, m + 1, capacity=float(p.sink_m2[v]))
    t1 = clock()
    value, _ = nx.minimum_cut(g, m, m + 1)
    return clock() - t1, value + p.direct_m2, t1 - t0


def time_backend(graph, source, backend: str) -> tuple[float, float]:
    """The library alone on the reduced problem (graph build + solve)."""
    p = problem_of(graph, source)
    t0 = clock()
    _, flow, _ = solve_reduced(p, backend)
    return clock() - t0, flow + p.direct_m2


def import_solvers() -> None:
    """Import every installed max-flow library first: imports are not timed (nor is networkx's)."""
    for module in ("ortools.graph.python.max_flow", "maxflow"):
        if importlib.util.find_spec(module.split(".")[0]) is not None:
            importlib.import_module(module)


def time_ours(graph, source) -> tuple[float, float, float]:
    """``min_cut`` on the prebuilt graph: CPU s of the first call, median of up to three, value.

    Short calls are repeated: on 2 shared cores a neighbour's burst can double one short
    measurement, while the networkx run of half a minute averages such bursts out.
    """
    import_solvers()
    times = []
    while len(times) < 3 and sum(times) < 2.0:
        t0 = clock()
        cut = min_cut(graph, source)
        times.append(clock() - t0)
    return times[0], float(np.median(times)), cut.cut_value_m2


def run_case(name: str) -> dict:
    """One case, in this process; returns timings (s), values (m²) and peak RSS (MB)."""
    kind, _, rest = name.partition(":")
    size_s, _, nb_s = rest.partition("/")
    neighbourhood = int(nb_s or 16)
    terrain, source = kattegat() if kind == "kattegat" else synthetic(int(size_s))
    out: dict = {"case": name, "cells": int(terrain.depth_m.size)}
    if kind == "big":
        t0 = clock()
        cage = solve_cage(terrain, source, neighbourhood=neighbourhood)
        out.update(cage_s=clock() - t0, cage_wall_m2=cage.wall_area_m2, backend=cage.backend)
        out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        return out
    t0 = clock()
    graph = build_grid_graph(terrain, neighbourhood=neighbourhood)
    out["graph_s"] = clock() - t0
    out["edges"] = graph.edge_count
    out["ours_first_s"], out["ours_s"], out["ours_m2"] = time_ours(graph, source)
    if kind == "nx":
        out["networkx_s"], out["networkx_m2"], out["networkx_build_s"] = time_networkx(graph, source)
    if kind == "bk":
        out["pymaxflow_s"], out["pymaxflow_m2"] = time_backend(graph, source, "pymaxflow")
        out["ortools_s"], out["ortools_m2"] = time_backend(graph, source, "ortools")
    if kind == "kattegat":
        del graph
        t0 = clock()
        cage = solve_cage(terrain, source, neighbourhood=neighbourhood)
        out["cage_s"] = clock() - t0
        out["cage_wall_m2"] = cage.wall_area_m2
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def report(r: dict) -> str:
    edges = f"{r['edges']:>10,d} edges" if "edges" in r else "(graph streamed)"
    parts = [f"{r['case']:<16} {r['cells']:>9,d} cells {edges}"]
    if "ours_s" in r:
        parts.append(
            f"graph {r['graph_s']:6.2f} s  ours {r['ours_s']:6.2f} s"
            f" (median; first call {r['ours_first_s']:.2f} s)"
        )
    for base in ("networkx", "pymaxflow", "ortools"):
        if f"{base}_s" in r:
            same = abs(r[f"{base}_m2"] - r["ours_m2"]) <= 1e-6 * r["ours_m2"]
            parts.append(
                f"{base:<9} {r[f'{base}_s']:7.2f} s   {base}/ours = {r[f'{base}_s'] / r['ours_s']:5.1f}"
                f" (first call {r[f'{base}_s'] / r['ours_first_s']:.1f})   same cut value: {same}"
            )
    if "networkx_build_s" in r:
        parts.append(f"(networkx graph build {r['networkx_build_s']:.2f} s more, not counted)")
    if "cage_s" in r:
        parts.append(
            f"whole solve_cage {r['cage_s']:6.2f} s (graph, cut, lines, wall {r['cage_wall_m2']:.4g} m2)"
        )
        if "backend" in r:
            parts.append(f"back end chosen by the memory budget: {r['backend']}")
    parts.append(f"peak {r['peak_mb']:7.0f} MB")
    return "\n    ".join(parts)


CASES = [
    "nx:300/16",
    "nx:500/16",
    "bk:1000/16",
    "bk:1000/4",
    "bk:2000/4",
    "kattegat:/16",
    "kattegat:/4",
]
# The default neighbourhood at 2000 x 2000: about 2 minutes of CPU (PyMaxflow, chosen
# by the memory budget) and 3 GB.
FULL = [*CASES, "big:2000/16"]
QUICK = ["nx:300/16", "bk:1000/16", "kattegat:/16"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", help="run one case in this process and print JSON")
    parser.add_argument("--only", help="comma-separated cases to run")
    parser.add_argument("--quick", action="store_true", help="three small cases")
    parser.add_argument(
        "--full", action="store_true", help="add the whole cage at 2000 x 2000, 16-neighbourhood"
    )
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case)))
        return
    cases = args.only.split(",") if args.only else QUICK if args.quick else FULL if args.full else CASES
    print("containing-cage min cut; each case in its own process (2 shared cores)")
    for case in cases:
        if case.startswith("kattegat") and not KATTEGAT.exists():
            print(f"{case}: skipped, {KATTEGAT} is missing")
            continue
        done = subprocess.run(
            [sys.executable, __file__, "--case", case], capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            print(f"{case}: failed\n{done.stderr[-2000:]}")
            continue
        print(report(json.loads(done.stdout.strip().splitlines()[-1])), flush=True)


if __name__ == "__main__":
    main()
