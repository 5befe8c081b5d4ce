"""How a plan's cost grows with the fleet: Kattegat with 20, 100 and 10,000 vehicles.

The Kattegat pipeline with its starts replaced by N points drawn (fixed seed)
from the known water cells within 8 km of the sighting, at the surface. Each
fleet size is planned in its own subprocess by :func:`bench_scale.child`
(``plan_scenario`` and ``write_plan_files``), which prints the CPU time of
every stage and the peak RSS.

With ``--wired`` the planner's ``transit_routes`` + ``assign_vehicles`` are
replaced by :func:`geocage.fleet.routing.assign_transits` (the change proposed
for ``geocage/plan/planner.py``; see :func:`bench_scale.wire_assign_transits`).

Run:  nice /work/main/.venv/bin/python bench/bench_fleet.py [--sizes 20 100 10000] [--repo PATH] [--wired]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scale import CONFIG, KATTEGAT, ROOT, WIRE_ENV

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 100, 10000])
    parser.add_argument("--repo", type=Path, default=ROOT)
    parser.add_argument(
        "--wired",
        action="store_true",
        help="plan as if planner.py called fleet.assign_transits (bench_scale.wire_assign_transits)",
    )
    args = parser.parse_args()
    sys.path.insert(0, str(args.repo))
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        tmp = Path(tmp)
        for n in args.sizes:
            config = fleet_config(tmp, n)
            env = dict(os.environ, PYTHONPATH=str(args.repo.resolve()), OPENBLAS_NUM_THREADS="1")
            if args.wired:
                env[WIRE_ENV] = "1"
            done = subprocess.run(
                [sys.executable, str(ROOT / "bench" / "bench_scale.py"), "--child", str(config),
                 str(tmp / f"out{n}")],
                env=env, capture_output=True, text=True, check=False,
            )  # fmt: skip
            if done.returncode != 0:
                print(f"{n} vehicles: failed\n{done.stderr[-2000:]}", flush=True)
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            stages = ", ".join(
                f"{k} {v:.1f}" for k, v in sorted(row["stages_s"].items(), key=lambda kv: -kv[1])
            )
            print(
                f"{n:6d} vehicles  CPU {row['cpu_s']:7.1f} s  peak {row['peak_rss_gb']:.2f} GB  "
                f"AUVs {row['auv_count']}  wall {row['wall_area_m2']:.4g} m2  [{stages}]",
                flush=True,
            )


if __name__ == "__main__":
    main()
