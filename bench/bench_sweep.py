"""Benchmark ``geocage sweep`` on the Kattegat (pipelines/sweep_kattegat.toml, 600 x 1000 cells of 400 m).

Prints, in one process:

* per-candidate cost: CPU seconds of a sweep candidate
  (:func:`geocage.sweep.evaluate_candidate` on the shared context, warm as a
  worker is after its first candidate) against a
  standalone plan of the same sighting with the same fleet
  (:func:`geocage.plan.planner.plan_scenario`: terrain read, fleet field,
  search), for ``--candidates`` grid candidates from the nearest to the first base
  to one at the median distance, and the ratio;
* throughput of a LocalCluster with 2 workers against 1 on ``--scaling``
  candidates (wall seconds of :func:`geocage.sweep.run_sweep`, cluster start
  excluded), and the ratio;
* the whole sweep at ``--spacing-m`` (default 4000 m) on 2 workers for at
  most ``--minutes`` (0: to the end), journalled in ``--out`` so a second
  run continues it: candidates done, candidates per second, and the time
  the rest would take at that rate.

Run: ``nice .venv/bin/python bench/bench_sweep.py [--candidates 2] [--scaling 4] [--minutes 15]``
"""

from __future__ import annotations

import argparse
import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from geocage.config import SightingConfig, load_config
from geocage.errors import InfeasibleError
from geocage.plan.planner import plan_scenario
from geocage.sweep import (
    JOURNAL_NAME,
    Candidates,
    SweepInterruptedError,
    evaluate_candidate,
    fleet_config,
    grid_candidates,
    lonlat,
    open_client,
    prepare_sweep,
    run_sweep,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "pipelines" / "sweep_kattegat.toml"


def nearest(cands: Candidates, x_m: float, y_m: float, n: int) -> Candidates:
    """The ``n`` candidates nearest (x_m, y_m), as a Candidates of their own."""
    order = np.argsort(np.hypot(cands.x_m - x_m, cands.y_m - y_m))[:n]
    return replace(
        cands,
        id=cands.id[order],
        x_m=cands.x_m[order],
        y_m=cands.y_m[order],
        row=cands.row[order],
        col=cands.col[order],
        skip=tuple(cands.skip[i] for i in order),
    )


def per_candidate(cfg, ctx, cands: Candidates) -> None:
    lon, lat = lonlat(cands)
    time0 = cfg.entity.sightings[0].time
    ratios = []
    # warm, as a worker is after its first candidate: the coastline-filtered water graph and the
    # bases' transit fields are built once per worker, not per candidate (excluded from the figure)
    t0 = time.process_time()
    evaluate_candidate(ctx, int(cands.id[0]), float(cands.x_m[0]), float(cands.y_m[0]))
    print(f"  warm-up (first candidate of a worker, not counted): {time.process_time() - t0:.1f} s CPU")
    for i in range(len(cands)):
        t0 = time.process_time()
        record = evaluate_candidate(ctx, int(cands.id[i]), float(cands.x_m[i]), float(cands.y_m[i]))
        sweep_s = time.process_time() - t0
        one = fleet_config(cfg, ctx.max_vehicles_per_base)
        one = replace(
            one,
            entity=replace(one.entity, sightings=(SightingConfig(float(lon[i]), float(lat[i]), 0.0, time0),)),
        )
        t0 = time.process_time()
        try:
            phase = plan_scenario(one).phases[0]
        except InfeasibleError:  # no cage can be designed at all: the sweep says no_cage
            phase = None
        plan_s = time.process_time() - t0
        if phase is not None and phase.reachable:
            same = len(phase.stations_xyz_m) == record["auvs_needed"]
        else:
            same = record["auvs_needed"] is None
        ratios.append((sweep_s / plan_s, record["status"] == "cageable"))
        print(
            f"  candidate {int(cands.id[i])}: sweep {sweep_s:6.1f} s CPU, standalone plan {plan_s:6.1f} s "
            f"CPU, ratio {sweep_s / plan_s:.2f}; {record['status']} {record['auvs_needed']} AUVs; "
            f"same figure: {same}"
        )
    cageable = [r for r, ok in ratios if ok]
    if cageable:  # the headline: a candidate that needs a cage searched in full
        print(
            f"per-candidate cost, sweep / standalone plan, cageable: median {np.median(cageable):.2f} "
            f"over {len(cageable)} (target <= 0.5)"
        )
    print(f"per-candidate cost, sweep / standalone plan, all: median {np.median([r for r, _ in ratios]):.2f}")


def throughput(ctx, cands: Candidates, workers: int, folder: Path) -> float:
    journal = folder / f"scaling-{workers}.jsonl"
    journal.unlink(missing_ok=True)
    with open_client(workers=workers) as client:
        t0 = time.perf_counter()
        run_sweep(ctx, cands, journal, client)
        wall_s = time.perf_counter() - t0
    print(
        f"  {workers} worker(s): {len(cands)} candidates in {wall_s:.1f} s wall, "
        f"{len(cands) / wall_s:.3f} per s"
    )
    return len(cands) / wall_s


def whole_sweep(ctx, cands: Candidates, folder: Path, minutes: float) -> None:
    journal = folder / JOURNAL_NAME
    start = {"t": 0.0, "n": None}

    def stop_when_due(record, done, total):
        if start["n"] is None:
            start["n"] = done - 1
        if minutes and time.perf_counter() - start["t"] > 60 * minutes:
            raise KeyboardInterrupt

    def due(_signum, _frame):  # also when no result comes: two long candidates hold both workers
        raise KeyboardInterrupt

    with open_client(workers=2) as client:
        start["t"] = time.perf_counter()
        old = signal.signal(signal.SIGALRM, due)
        if minutes:
            signal.alarm(max(1, round(60 * minutes)))
        try:
            records = run_sweep(ctx, cands, journal, client, on_result=stop_when_due)
            finished = True
        except SweepInterruptedError:
            from geocage.sweep import read_journal

            records, finished = read_journal(journal)[1], False
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)
        wall_s = time.perf_counter() - start["t"]
    this_run = len(records) - (start["n"] or 0)
    rate = this_run / wall_s if wall_s > 0 else float("nan")
    status = [r["status"] for r in records.values()]
    left = len(cands) - len(records)
    print(
        f"Kattegat at {cands.spacing_m:.0f} m: {len(cands)} candidates; {len(records)} journalled "
        f"({this_run} this run in {wall_s:.0f} s wall on 2 workers): {rate:.3f} candidates per s; "
        f"cageable {status.count('cageable')}, no cage {status.count('no_cage')}; "
        + ("complete" if finished else f"{left} left, about {left / rate / 3600:.1f} h more at this rate")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=2)
    parser.add_argument("--scaling", type=int, default=4)
    parser.add_argument("--spacing-m", type=float, default=4000.0)
    parser.add_argument("--minutes", type=float, default=15.0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_sweep_kattegat"))
    args = parser.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = load_config(CONFIG)
    t0 = time.process_time()
    ctx = prepare_sweep(cfg)
    print(f"shared context (terrain, water graph, fleet field) once: {time.process_time() - t0:.1f} s CPU")
    cands = grid_candidates(ctx.terrain, spacing_m=args.spacing_m)
    base = ctx.bases_xyz_m[0]
    near = nearest(cands, base[0], base[1], max(args.candidates, args.scaling))
    if args.candidates:  # the nearest to the first base and, spread out, ever farther ones
        order = np.argsort(np.hypot(cands.x_m - base[0], cands.y_m - base[1]))
        picks = order[np.linspace(0, len(order) // 2, args.candidates).astype(int)]
        per_candidate(
            cfg,
            ctx,
            Candidates(
                cands.id[picks],
                cands.x_m[picks],
                cands.y_m[picks],
                cands.row[picks],
                cands.col[picks],
                tuple(cands.skip[i] for i in picks),
                cands.transform,
                cands.shape,
                cands.crs,
                cands.spacing_m,
            ),
        )
    if args.scaling:
        subset = nearest(near, base[0], base[1], args.scaling)
        one = throughput(ctx, subset, 1, args.out)
        two = throughput(ctx, subset, 2, args.out)
        print(f"throughput, 2 workers / 1: {two / one:.2f} (target >= 1.7; {os.cpu_count()} cores, shared)")
    whole_sweep(ctx, cands, args.out, args.minutes)


if __name__ == "__main__":
    main()
