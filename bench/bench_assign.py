"""Benchmark geocage.fleet.assign.assign_vehicles against a Hopcroft-Karp threshold bisection.

Two baselines, the same answer (checked):

* ``hk``: the honest textbook LBAP: bisection over all sorted distinct etas,
  each threshold tested with ``scipy.sparse.csgraph.maximum_bipartite_matching``
  (Hopcroft-Karp) on the pairs at or below it, then one
  ``linear_sum_assignment`` for the least total among them. This is the
  headline ratio.
* ``lsa`` (footnote): the same bisection testing each threshold with a full
  ``linear_sum_assignment`` on a 0/1 cost, which is what the README once
  compared against (8-36x; against ``hk`` the lead is smaller).

Every solver is timed the same way: CPU seconds (``time.process_time``), the
median of ``--repeat`` calls.

Run: ``nice .venv/bin/python bench/bench_assign.py [--size 1000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import maximum_bipartite_matching

from geocage.fleet import assign_vehicles


def _least_total(cost: np.ndarray, bottleneck: float) -> float:
    r, c = linear_sum_assignment(np.where(cost <= bottleneck, cost, np.inf))
    return float(cost[r, c].sum())


def baseline_hk(eta: np.ndarray) -> tuple[float, float]:
    """(bottleneck, least total): bisection over sorted etas, Hopcroft-Karp per threshold."""
    cost = eta.T  # rows are stations
    values = np.unique(cost[np.isfinite(cost)])
    lo, hi = -1, values.size - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        match = maximum_bipartite_matching(sparse.csr_array(cost <= values[mid]), perm_type="column")
        if (match >= 0).all():
            hi = mid
        else:
            lo = mid
    bottleneck = float(values[hi])
    return bottleneck, _least_total(cost, bottleneck)


def baseline_lsa(eta: np.ndarray) -> tuple[float, float]:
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
    return bottleneck, _least_total(cost, bottleneck)


def median_cpu(func, repeat: int) -> tuple[float, object]:
    """Median CPU seconds of ``repeat`` calls, and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.process_time()
        out = func()
        times.append(time.process_time() - t0)
    return statistics.median(times), out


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
    print(f"CPU s, median of {args.repeat} calls each; {args.size} stations")
    print(f"{'case':32s} {'geocage':>8s} {'HK bisect':>10s} {'ratio':>6s} {'LSA bisect':>11s} {'ratio':>6s}")
    for name, eta in cases.items():
        t_ours, a = median_cpu(lambda eta=eta: assign_vehicles(eta), args.repeat)
        t_hk, (b, total) = median_cpu(lambda eta=eta: baseline_hk(eta), args.repeat)
        t_lsa, (b2, total2) = median_cpu(lambda eta=eta: baseline_lsa(eta), args.repeat)
        for got_b, got_total in ((b, total), (b2, total2)):
            if a.bottleneck_eta_s != got_b or not np.isclose(a.total_eta_s, got_total, rtol=1e-9):
                raise SystemExit(
                    f"{name}: mismatch {a.bottleneck_eta_s} vs {got_b}, {a.total_eta_s} vs {got_total}"
                )
        print(
            f"{name:32s} {t_ours:8.3f} {t_hk:10.3f} {t_hk / t_ours:5.1f}x "
            f"{t_lsa:11.3f} {t_lsa / t_ours:5.1f}x"
        )


if __name__ == "__main__":
    main()
