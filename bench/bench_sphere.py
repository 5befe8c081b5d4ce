"""Benchmark the capture-sphere point sets against the paper's damped simulation.

For N = 10, 50, 100, 200: wall time, Coulomb energy, covering radius and the
cage radius per rule of (a) the paper's damped charge simulation (one run, the
baseline), (b) the multi-start L-BFGS Thomson solver, (c) the covering
optimiser started from (b). Ratios are against (a) in the same process.
Nothing is read from the shipped point table (``use_table=False``).

    python bench/bench_sphere.py [--sizes 10 50 100 200] [--starts 4]
    python bench/bench_sphere.py --build-table   # regenerate geocage/data/sphere_points.npz
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from geocage.capture import sphere_points as sp


def measure(n: int, starts: int, covering_starts: int) -> list[dict]:
    """Time the three point sets for one N; return one dict per method."""
    rows = []
    t = time.perf_counter()
    damped = sp.simulate_damped(n, seed=0)
    rows.append({"method": "damped (paper)", "s": time.perf_counter() - t, "u": damped.points,
                 "note": f"{int(damped.iterations[0])} it"})  # fmt: skip
    t = time.perf_counter()
    thomson = sp.solve_thomson(n, seed=0, starts=starts, use_table=False)
    rows.append(
        {"method": f"thomson ({starts} starts)", "s": time.perf_counter() - t, "u": thomson, "note": ""}
    )
    t = time.perf_counter()
    covering = sp._covering_from(thomson, 0, covering_starts)
    rows.append({"method": f"covering (+{covering_starts})", "s": time.perf_counter() - t, "u": covering,
                 "note": "after thomson"})  # fmt: skip
    for row in rows:
        u = row["u"]
        row["energy"] = sp.coulomb_energy(u)
        row["theta"] = sp.covering_radius_deg(u)
        row["exact"] = sp.cage_radius(u, 1.0, rule="exact")
        row["paper"] = sp.cage_radius(u, 1.0, rule="paper")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 100, 200])
    parser.add_argument("--starts", type=int, default=4, help="Thomson starts (library default 16 + N/10)")
    parser.add_argument("--covering-starts", type=int, default=1)
    parser.add_argument("--build-table", action="store_true", help="regenerate the shipped point table")
    args = parser.parse_args(argv)
    if args.build_table:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
        path = sp.build_point_table()
        print(f"wrote {path}")
        return 0
    head = (f"{'N':>4} {'method':<20} {'time s':>8} {'x damped':>9} {'energy':>16} {'ΔE/E damped':>12} "
            f"{'θ °':>8} {'R/r_s exact':>11} {'R/r_s paper':>11} {'x damped':>9}  note")  # fmt: skip
    print(head)
    for n in args.sizes:
        rows = measure(n, args.starts, args.covering_starts)
        base = rows[0]
        for r in rows:
            print(
                f"{n:>4} {r['method']:<20} {r['s']:8.3f} {r['s'] / base['s']:9.2f} {r['energy']:16.9f} "
                f"{(r['energy'] - base['energy']) / base['energy']:12.2e} {r['theta']:8.4f} "
                f"{r['exact']:11.5f} "
                f"{r['paper']:11.5f} {r['exact'] / base['exact']:9.4f}  {r['note']}"
            )
        sys.stdout.flush()
    print(
        "x damped: ratio to the paper's damped simulation (time; exact-rule radius). ΔE/E < 0: lower energy."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
