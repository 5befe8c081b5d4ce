"""Benchmark geocage.fleet.assign_transits alone: 100, 1,000 and 10,000 vehicles to 20 stations.

Kattegat; vehicles drawn (fixed seed) from the water within 8 km of a point beside
Samsø, stations on a ring of 5 km around it. Prints CPU seconds, how many of the
(vehicle, station) pairs were routed and the bottleneck. The plan-level figures
are in bench_fleet.py (the planner calls it since it was wired in).

Run:  nice /work/main/.venv/bin/python bench/bench_assign_transits.py
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import bench_scale

from geocage.fleet import assign_transits
from geocage.terrain.read import read_terrain

K = bench_scale.KATTEGAT
t = read_terrain(K / "bathymetry.tif", K / "land.shp")
rng = np.random.default_rng(0)
rows, cols = np.nonzero(t.water)
cx, cy = 590_500.0, 6_190_500.0
x, y = t.transform @ (cols + 0.5, rows + 0.5)
near = np.flatnonzero(np.hypot(x - cx, y - cy) < 8000)
tg = np.flatnonzero(np.abs(np.hypot(x - cx, y - cy) - 5000) < 200)
T = tg[rng.choice(tg.size, 20, replace=False)]
targets = np.column_stack([x[T], y[T], np.full(20, 3.0)])
for n in (100, 1000, 10000):
    S = near[rng.choice(near.size, n, replace=n > near.size)]
    starts = np.column_stack([x[S], y[S], np.zeros(n)])
    t0 = time.process_time()
    routes, a = assign_transits(t, starts, targets, speed_m_s=2.5, snap_targets=True)
    print(
        n,
        f"{time.process_time() - t0:.2f} s CPU",
        int(routes.exact.sum()),
        "pairs routed of",
        routes.exact.size,
        f"bottleneck {a.bottleneck_eta_s:.0f} s",
        flush=True,
    )
