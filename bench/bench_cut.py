"""Benchmark the containing-cage min cut against PyMaxflow and plain OR-tools (networkx a footnote).

Every case runs in its own subprocess (so peak memory is the case's own) on the
same grid graph for all solvers: a synthetic seabed (smooth random depth 2–60 m,
islands, 100 m cells) with a contaminated disc in the middle and the frame as
the sink, or the real Kattegat raster. "ours" is :func:`geocage.cage.cut.min_cut`
(reduction + the default back end + cut extraction) on a prebuilt graph;
"cage" is the whole :func:`geocage.cage.cut.solve_cage` (graph, cut, lines, wall).
The headline baselines get the same reduced problem (terminals merged) and are
timed for building their graph and solving: PyMaxflow (``GraphFloat``, every
edge added once in both directions) and *plain* OR-tools (``SimpleMaxFlow`` with
the arcs in the order the reduction gives them, without this package's
renumbering and sorting). networkx (``minimum_cut`` alone; building its Python
graph is reported apart) is a footnote. Every solver is called ``--repeat``
times (default 3) and its median is shown, the first call too; no import is
timed. The "big" case runs only ``solve_cage``, so its peak memory is the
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


REPEAT = 3


def median_calls(func, repeat: int) -> tuple[float, float, object]:
    """(first call s, median s, last result) of ``repeat`` calls of ``func``."""
    times, out = [], None
    for _ in range(repeat):
        t0 = clock()
        out = func()
        times.append(clock() - t0)
    return times[0], float(np.median(times)), out


def plain_ortools(graph, source) -> tuple[float, float]:
    """OR-tools as a user would call it on the reduced problem; (solver s, flow m²).

    Both arcs of every edge and the terminal arcs, in the reduction's order, integer
    capacities scaled as :mod:`geocage.cage.maxflow` does (source total 2**50).
    """
    from ortools.graph.python import max_flow

    p = problem_of(graph, source)
    m, total = p.m, 2.0**50
    scale = total / float(p.source_m2.sum())
    tails, heads, caps = [], [], []
    for tail, head, capacity in p.chunks:
        cap = np.minimum(np.rint(capacity * scale), 2 * total).astype(np.int64)
        tails += [tail, head]
        heads += [head, tail]
        caps += [cap, cap]
    s_nodes = np.flatnonzero(p.source_m2 > 0)
    t_nodes = np.flatnonzero(p.sink_m2 > 0)
    tails += [np.full(s_nodes.size, m), t_nodes]
    heads += [s_nodes, np.full(t_nodes.size, m + 1)]
    caps += [np.minimum(np.rint(p.source_m2[s_nodes] * scale), 2 * total).astype(np.int64),
             np.minimum(np.rint(p.sink_m2[t_nodes] * scale), 2 * total).astype(np.int64)]  # fmt: skip
    tail, head, cap = (np.concatenate(x) for x in (tails, heads, caps))
    t0 = clock()
    solver = max_flow.SimpleMaxFlow()
    solver.add_arcs_with_capacity(tail.astype(np.int32), head.astype(np.int32), cap)
    solver.solve(m, m + 1)
    return clock() - t0, solver.optimal_flow() / scale + p.direct_m2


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


def time_ours(graph, source, repeat: int) -> tuple[float, float, float]:
    """``min_cut`` on the prebuilt graph: CPU s of the first call, median of ``repeat``, value."""
    import_solvers()
    first, median, cut = median_calls(lambda: min_cut(graph, source), repeat)
    return first, median, cut.cut_value_m2


def time_repeated(func, repeat: int) -> tuple[float, float, float]:
    """(first s, median s, value) of a baseline that times itself and returns (s, value)."""
    runs = [func() for _ in range(repeat)]
    return runs[0][0], float(np.median([r[0] for r in runs])), runs[-1][1]


def run_case(name: str, repeat: int = REPEAT) -> dict:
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
    out["ours_first_s"], out["ours_s"], out["ours_m2"] = time_ours(graph, source, repeat)
    if kind == "nx":
        runs = [time_networkx(graph, source) for _ in range(repeat)]
        out["networkx_first_s"], out["networkx_m2"] = runs[0][0], runs[-1][1]
        out["networkx_s"] = float(np.median([r[0] for r in runs]))
        out["networkx_build_s"] = runs[0][2]
    if kind in ("bk", "kattegat"):
        first, out["pymaxflow_s"], out["pymaxflow_m2"] = time_repeated(
            lambda: time_backend(graph, source, "pymaxflow"), repeat
        )
        out["pymaxflow_first_s"] = first
        first, out["plain-ortools_s"], out["plain-ortools_m2"] = time_repeated(
            lambda: plain_ortools(graph, source), repeat
        )
        out["plain-ortools_first_s"] = first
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
            f" (median of the calls; first call {r['ours_first_s']:.2f} s)"
        )
    for base in ("pymaxflow", "plain-ortools", "networkx"):
        if f"{base}_s" in r:
            same = abs(r[f"{base}_m2"] - r["ours_m2"]) <= 1e-6 * r["ours_m2"]
            note = " (footnote)" if base == "networkx" else ""
            parts.append(
                f"{base:<13} {r[f'{base}_s']:7.2f} s   {base}/ours = {r[f'{base}_s'] / r['ours_s']:5.1f}"
                f" (first calls {r[f'{base}_first_s'] / r['ours_first_s']:.1f})"
                f"   same cut value: {same}{note}"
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
    parser.add_argument("--repeat", type=int, default=REPEAT, help="calls of every solver (median)")
    parser.add_argument("--only", help="comma-separated cases to run")
    parser.add_argument("--quick", action="store_true", help="three small cases")
    parser.add_argument(
        "--full", action="store_true", help="add the whole cage at 2000 x 2000, 16-neighbourhood"
    )
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case, args.repeat)))
        return
    cases = args.only.split(",") if args.only else QUICK if args.quick else FULL if args.full else CASES
    print("containing-cage min cut; each case in its own process (2 shared cores)")
    for case in cases:
        if case.startswith("kattegat") and not KATTEGAT.exists():
            print(f"{case}: skipped, {KATTEGAT} is missing")
            continue
        done = subprocess.run(
            [sys.executable, __file__, "--case", case, "--repeat", str(args.repeat)],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            print(f"{case}: failed\n{done.stderr[-2000:]}")
            continue
        print(report(json.loads(done.stdout.strip().splitlines()[-1])), flush=True)


if __name__ == "__main__":
    main()
