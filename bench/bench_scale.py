"""How a plan's cost grows with the raster: Kattegat at 1x, 2x and 4x resolution.

The Kattegat bathymetry (400 m cells) is upsampled in the bench with rasterio
(bilinear, same extent and CRS, cells of 400 / k m) and written to a temporary
directory with a copy of ``pipelines/kattegat.toml`` that points at it (the
coastline stays the shared one). Each size is planned in its own subprocess
(``plan_scenario`` and ``write_plan_files``, as ``geocage plan`` does) so the
peak RSS is that size's own. Every stage's *exclusive* CPU time is measured by
wrapping the stage functions wherever the geocage modules hold them (a stage
called inside another is charged to itself, not to its caller); "other" is the
rest of the process's CPU after the imports.

Run:  nice /work/main/.venv/bin/python bench/bench_scale.py [--scales 1 2 4] [--repo PATH]
      nice /work/main/.venv/bin/python bench/bench_scale.py --pipelines [--repo PATH]  (the four real ones)
(``--repo`` plans with another checkout, e.g. a clean copy of main, for the ratios;
the default is this one.) Prints one table and, with ``--json FILE``, writes the figures.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KATTEGAT = ROOT.parent / "shared" / "data" / "kattegat_danish_straits"
CONFIG = ROOT / "pipelines" / "kattegat.toml"

# stage name -> (module, attribute) of the functions timed; wrapped wherever they are referenced
STAGES = {
    "terrain": [("geocage.terrain.read", "read_terrain")],
    "arrival": [("geocage.reach.fields", "entity_arrival_s"), ("geocage.reach.fields", "fleet_arrival_s")],
    "cut": [("geocage.cage.cut", "solve_cage")],
    "cover": [("geocage.cover.wall", "cover_wall")],
    "transit": [
        ("geocage.reach.fields", "transit_routes"),
        ("geocage.fleet.routing", "assign_transits"),
        ("geocage.fleet.routing", "nearest_transits"),
    ],
    "assign": [("geocage.fleet.assign", "assign_vehicles")],
    "contaminated": [("geocage.reach.fields", "contaminated_polygon")],
    "capture": [("geocage.capture.planning", "plan_capture")],
    "export+report": [("geocage.report.outputs", "write_plan_files")],
}


def upsample(src_path: Path, factor: int, out_path: Path) -> None:
    """Write ``src_path`` resampled to ``factor`` times the resolution (bilinear, same extent)."""
    import numpy as np
    import rasterio
    from rasterio.enums import Resampling

    with rasterio.open(src_path) as src:
        profile = src.profile.copy()
        height, width = src.height * factor, src.width * factor
        data = src.read(
            1, out_shape=(height, width), resampling=Resampling.bilinear, masked=True
        )  # nodata cells are not blended into their neighbours
        transform = src.transform * src.transform.scale(1.0 / factor, 1.0 / factor)
    profile.update(height=height, width=width, transform=transform, blockysize=max(1, 3 * factor))
    profile.pop("blockxsize", None)
    with rasterio.open(out_path, "w", **profile) as dst:
        dst.write(np.ma.filled(data, profile["nodata"]).astype(profile["dtype"]), 1)


def write_config(tmp: Path, factor: int) -> Path:
    """A copy of the Kattegat pipeline at ``factor`` x resolution, with absolute data paths."""
    bathy = KATTEGAT / "bathymetry.tif"
    if factor != 1:
        bathy = tmp / f"bathymetry_{factor}x.tif"
        upsample(KATTEGAT / "bathymetry.tif", factor, bathy)
    text = CONFIG.read_text(encoding="utf-8")
    text = re.sub(r'bathymetry\s*=\s*"[^"]*"', f'bathymetry = "{bathy}"', text)
    text = re.sub(r'coastline\s*=\s*"[^"]*"', f'coastline  = "{KATTEGAT / "land.shp"}"', text)
    path = tmp / f"kattegat_{factor}x.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _wrap_stages(totals: dict[str, float]) -> None:
    """Replace every stage function, wherever a geocage module holds it, by a timing wrapper."""
    import functools
    import importlib

    stack: list[float] = []  # CPU time of the nested stages of each open stage

    def timed(name, func):
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            start = time.process_time()
            stack.append(0.0)
            try:
                return func(*args, **kwargs)
            finally:
                spent = time.process_time() - start
                nested = stack.pop()
                totals[name] = totals.get(name, 0.0) + spent - nested
                if stack:
                    stack[-1] += spent

        return wrapper

    originals = {}
    for name, refs in STAGES.items():
        for module, attr in refs:
            try:  # another checkout (e.g. main, for the ratios) may not have every stage
                func = getattr(importlib.import_module(module), attr)
            except (ImportError, AttributeError):
                continue
            originals[id(func)] = (name, func)
    for module in [m for n, m in list(sys.modules.items()) if n.startswith("geocage") and m is not None]:
        for attr, value in list(vars(module).items()):
            hit = originals.get(id(value))
            if hit is not None and hit[1] is value:
                setattr(module, attr, timed(hit[0], value))


def child(config: Path, out_dir: Path) -> None:
    """Plan one size and print its figures as JSON (run in a subprocess)."""
    t0 = time.process_time()
    import geocage.capture.planning
    import geocage.report.outputs  # noqa: F401
    from geocage.config import load_config
    from geocage.plan import planner

    imports_s = time.process_time() - t0
    totals: dict[str, float] = {}
    _wrap_stages(totals)
    from geocage.report import outputs

    start = time.process_time()
    wall = time.perf_counter()
    result = planner.plan_scenario(load_config(config))
    outputs.write_plan_files(result.plan, result.terrain, out_dir, overwrite=True, figures=result.figures)
    cpu_s = time.process_time() - start
    summary = result.plan.summary
    totals["other"] = cpu_s - sum(totals.values())
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(
        json.dumps(
            {
                "cells": int(result.terrain.shape[0] * result.terrain.shape[1]),
                "imports_s": imports_s,
                "cpu_s": cpu_s,
                "wall_s": time.perf_counter() - wall,
                "user_s": usage.ru_utime,
                "sys_s": usage.ru_stime,
                "peak_rss_gb": usage.ru_maxrss / 1e6,
                "stages_s": totals,
                "auv_count": summary.get("auv_count"),
                "wall_area_m2": summary.get("wall_area_m2"),
                "reachable": summary.get("reachable"),
                "cage_type": summary.get("cage_type"),
            }
        )
    )


def run(repo: Path, scales: list[int]) -> list[dict]:
    """Plan each size in a subprocess with ``repo`` first on the path."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        tmp = Path(tmp)
        for factor in scales:
            config = write_config(tmp, factor)
            env = dict(os.environ, PYTHONPATH=str(repo), OPENBLAS_NUM_THREADS="1")
            done = subprocess.run(
                [sys.executable, __file__, "--child", str(config), str(tmp / f"out_{factor}x")],
                env=env,
                capture_output=True,
                text=True,
                check=False,
            )
            if done.returncode != 0:
                print(done.stderr[-3000:], file=sys.stderr)
                rows.append({"factor": factor, "error": done.stderr.strip().splitlines()[-1:]})
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            row["factor"] = factor
            rows.append(row)
            print(_line(row), flush=True)
    return rows


PIPELINES = ("kattegat", "firth_of_lorn", "medes", "sandy_strait")


def run_pipelines(repo: Path) -> list[dict]:
    """Plan each real pipeline as it is (pipelines/*.toml), one subprocess each, with ``repo``."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_pipelines_") as tmp:
        for name in PIPELINES:
            env = dict(os.environ, PYTHONPATH=str(repo), OPENBLAS_NUM_THREADS="1")
            config = ROOT / "pipelines" / f"{name}.toml"
            done = subprocess.run(
                [sys.executable, __file__, "--child", str(config), str(Path(tmp) / name)],
                env=env, capture_output=True, text=True, check=False,
            )  # fmt: skip
            if done.returncode != 0:
                print(f"{name}: failed\n{done.stderr[-2000:]}", file=sys.stderr)
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            row["factor"] = name
            rows.append(row)
            print(_line(row), flush=True)
    return rows


def _line(row: dict) -> str:
    suffix = "x" if isinstance(row["factor"], int) else ""
    stages = ", ".join(f"{k} {v:.1f}" for k, v in sorted(row["stages_s"].items(), key=lambda kv: -kv[1]))
    return (
        f"{row['factor']}{suffix}  {row['cells'] / 1e6:5.2f} M cells  CPU {row['cpu_s']:7.1f} s "
        f"(sys {row['sys_s']:.1f})  peak {row['peak_rss_gb']:.2f} GB  imports {row['imports_s']:.1f} s  "
        f"AUVs {row['auv_count']}  wall {row['wall_area_m2']:.4g} m2  [{stages}]"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--repo", type=Path, default=ROOT, help="checkout to plan with (default: this one)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--pipelines", action="store_true", help="plan the four real pipelines instead")
    parser.add_argument("--child", nargs=2, type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        sys.path.insert(0, os.environ.get("PYTHONPATH", str(ROOT)))
        child(*args.child)
        return
    if args.pipelines:
        rows = run_pipelines(args.repo.resolve())
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
        return
    print(f"Kattegat at {args.scales} x, planned with {args.repo}")
    rows = run(args.repo.resolve(), args.scales)
    ok = [r for r in rows if "error" not in r]
    for a, b in itertools.pairwise(ok):
        growth = math.log(b["cpu_s"] / a["cpu_s"]) / math.log(b["cells"] / a["cells"])
        print(f"growth {a['factor']}x -> {b['factor']}x: CPU ~ cells^{growth:.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
