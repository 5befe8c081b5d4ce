"""How a plan's cost grows with the fleet: Kattegat with 100 and 10,000 vehicles, plan and verify.

The Kattegat pipeline with its starts replaced by N points drawn (fixed seed)
from the known water cells within 8 km of the sighting, at the surface (the
same draw for every repeat; the 100 are not a subset of the 10,000). Each run
is one subprocess that plans (``plan_scenario`` + ``write_plan_files``, as
``geocage plan`` does; every stage's exclusive CPU time as in
:mod:`bench_scale`) and then verifies the written plan (``verify_plan``, as
``geocage verify`` does). The sizes are interleaved over ``--repeat`` rounds
so a change of machine load hits them alike; the medians of the CPU times
and their ratio to the smallest size are printed (issue #16: 10,000 vehicles
at most 3x 100), with the load average before and after.

Run:  nice /work/main/.venv/bin/python bench/bench_fleet.py [--sizes 100 10000] [--repeat 3] [--repo PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scale import CONFIG, KATTEGAT, ROOT

RADIUS_M = 8000.0


def fleet_config(tmp: Path, n: int, seed: int = 0) -> Path:
    """The Kattegat pipeline with ``n`` random surface starts near the sighting."""
    from pyproj import Transformer

    from geocage.config import load_config
    from geocage.terrain.read import read_terrain

    cfg = load_config(CONFIG)
    terrain = read_terrain(KATTEGAT / "bathymetry.tif", KATTEGAT / "land.shp")
    to_work = Transformer.from_crs("EPSG:4326", terrain.crs, always_xy=True)
    s = cfg.entity.sightings[0]
    sx, sy = to_work.transform(s.lon, s.lat)
    rows, cols = np.nonzero(terrain.water)
    x, y = terrain.transform @ (cols + 0.5, rows + 0.5)
    near = np.flatnonzero(np.hypot(x - sx, y - sy) < RADIUS_M)
    pick = np.random.default_rng(seed).choice(near, size=n, replace=n > near.size)
    lon, lat = to_work.transform(x[pick], y[pick], direction="INVERSE")
    starts = ",\n".join(
        f"  {{ lon = {a:.6f}, lat = {b:.6f}, depth_m = 0.0 }}" for a, b in zip(lon, lat, strict=True)
    )
    text = CONFIG.read_text(encoding="utf-8")
    text = re.sub(r"starts = \[.*?\n\]", f"starts = [\n{starts},\n]", text, flags=re.S)
    text = re.sub(r'bathymetry\s*=\s*"[^"]*"', f'bathymetry = "{KATTEGAT / "bathymetry.tif"}"', text)
    text = re.sub(r'coastline\s*=\s*"[^"]*"', f'coastline  = "{KATTEGAT / "land.shp"}"', text)
    path = tmp / f"kattegat_{n}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def child(config: Path, out_dir: Path) -> None:
    """Plan, write and verify one fleet; print the figures as JSON (run in a subprocess)."""
    import bench_scale

    import geocage.capture.planning
    import geocage.report.outputs  # noqa: F401
    from geocage.config import load_config
    from geocage.plan import planner
    from geocage.verify.check import verify_plan

    totals: dict[str, float] = {}
    bench_scale._wrap_stages(totals)
    from geocage.report import outputs

    start = time.process_time()
    result = planner.plan_scenario(load_config(config))
    outputs.write_plan_files(result.plan, result.terrain, out_dir, overwrite=True, figures=result.figures)
    plan_s = time.process_time() - start
    totals["other"] = plan_s - sum(totals.values())
    start = time.process_time()
    verified = verify_plan(out_dir)
    verify_s = time.process_time() - start
    summary = result.plan.summary
    print(
        json.dumps(
            {
                "plan_s": plan_s,
                "verify_s": verify_s,
                "closed": bool(verified.closed),
                "stages_s": totals,
                "auv_count": summary.get("auv_count"),
                "decision": summary.get("decision"),
                "files": len(list(out_dir.iterdir())),
            }
        )
    )


def _load() -> str:
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 10000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--repo", type=Path, default=ROOT, help="checkout to plan with (default: this one)")
    parser.add_argument("--child", nargs=2, type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        sys.path.insert(0, os.environ.get("PYTHONPATH", str(ROOT)))
        child(*args.child)
        return
    sys.path.insert(0, str(args.repo))
    print(f"Kattegat, fleets of {args.sizes}, {args.repeat} rounds, planned with {args.repo}; {_load()}")
    runs: dict[int, list[dict]] = {n: [] for n in args.sizes}
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        tmp = Path(tmp)
        configs = {n: fleet_config(tmp, n) for n in args.sizes}
        env = dict(os.environ, PYTHONPATH=str(args.repo.resolve()), OPENBLAS_NUM_THREADS="1")
        for k in range(args.repeat):
            for n in args.sizes:
                done = subprocess.run(
                    [sys.executable, __file__, "--child", str(configs[n]), str(tmp / f"out{n}_{k}")],
                    env=env, capture_output=True, text=True, check=False,
                )  # fmt: skip
                if done.returncode != 0:
                    print(f"{n} vehicles: failed\n{done.stderr[-2000:]}", flush=True)
                    continue
                row = json.loads(done.stdout.strip().splitlines()[-1])
                runs[n].append(row)
                stages = ", ".join(
                    f"{s} {v:.1f}" for s, v in sorted(row["stages_s"].items(), key=lambda kv: -kv[1])
                )
                print(
                    f"  round {k}: {n:6d} vehicles  plan CPU {row['plan_s']:6.1f} s  verify CPU "
                    f"{row['verify_s']:6.1f} s  closed {row['closed']}  AUVs {row['auv_count']}  "
                    f"{row['decision']}  {row['files']} files  [{stages}]",
                    flush=True,
                )
    medians = {
        n: (statistics.median(r["plan_s"] for r in rows), statistics.median(r["verify_s"] for r in rows))
        for n, rows in runs.items()
        if rows
    }
    if not medians:
        return
    base = min(medians)
    p0, v0 = medians[base]
    for n, (p, v) in medians.items():
        print(
            f"{n:6d} vehicles  median plan CPU {p:6.1f} s ({p / p0:.2f}x {base})  median verify CPU "
            f"{v:6.1f} s ({v / v0:.2f}x)  plan+verify {(p + v) / (p0 + v0):.2f}x"
        )
    print(_load())


if __name__ == "__main__":
    main()
