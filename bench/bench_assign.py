"""Benchmark geocage.fleet.assign.assign_vehicles against a plain threshold search.

The baseline is the textbook LBAP: bisection over all sorted distinct etas,
testing each threshold with ``scipy.optimize.linear_sum_assignment`` on a 0/1
cost (a full assignment of cost 0 exists iff the threshold is feasible),
then one more ``linear_sum_assignment`` for the least total. Both must agree.

Run: ``.venv/bin/python bench/bench_assign.py [--size 1000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from geocage.fleet import assign_vehicles


def baseline(eta: np.ndarray) -> tuple[float, float]:
    """(bottleneck, least total) by bisection with linear_sum_assignment per threshold."""
    cost = eta.T
    values = np.unique(cost[np.isfinite(cost)])
    lo, hi = -1, values.size - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        over = (cost > values[mid]).astype(float)
        r, c = linear_sum_assignment(over)
        if over[r, c].sum() == 0:
            hi = mid
        else:
            lo = mid
    bottleneck = float(values[hi])
    r, c = linear_sum_assignment(np.where(cost <= bottleneck, cost, np.inf))
    return bottleneck, float(cost[r, c].sum())


def best_time(func, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1000, help="vehicles = stations")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    cases = {
        "square uniform": rng.random((args.size, args.size)) * 3600.0,
        "rectangular +20% vehicles": rng.random((args.size * 6 // 5, args.size)) * 3600.0,
        "square, 50% unreachable": np.where(
            rng.random((args.size, args.size)) < 0.5, np.inf, rng.random((args.size, args.size)) * 3600.0
        ),
        "square, integer etas (ties)": rng.integers(0, 3600, (args.size, args.size)).astype(float),
    }
    print(f"{'case':32s} {'geocage s':>10s} {'baseline s':>11s} {'ratio':>7s}  bottleneck_s")
    for name, eta in cases.items():
        t_ours, a = best_time(lambda eta=eta: assign_vehicles(eta), args.repeat)
        t_base, (b, total) = best_time(lambda eta=eta: baseline(eta), 1)
        if a.bottleneck_eta_s != b or not np.isclose(a.total_eta_s, total, rtol=1e-9):
            raise SystemExit(f"{name}: mismatch {a.bottleneck_eta_s} vs {b}, {a.total_eta_s} vs {total}")
        print(f"{name:32s} {t_ours:10.3f} {t_base:11.3f} {t_base / t_ours:6.1f}x  {b:.3f}")


if __name__ == "__main__":
    main()
