"""Benchmark geocage.cover.wall: station count against the greedy set cover and the lower bound.

Walls: the synthetic strip of the brief (1000 m, seabed 60 + 40 sin(2 pi s / 1000) m,
r = 25 m), the same profile over 2000 m (about 100 stations), and rings around
points in water in the real regions of ../shared/data. For each wall it prints the
count of ``cover_wall`` (method "auto"), its proven lower bound and their ratio,
the column DP alone, the greedy baseline (the paper's suggestion: greedy set cover
of wall samples, holes found by the certificate added as rows), and the times:
CPU seconds of the process (the bound's thread included), median of 3 calls.

With ``--plans`` it also covers the containing walls ``geocage plan`` cuts for
the four real pipelines (``pipelines/*.toml``), with each pipeline's own
sensor: the walls users get, where the bench's rings are chosen to be hard.

Run from the repository root::

    .venv/bin/python bench/bench_cover.py            # all walls
    .venv/bin/python bench/bench_cover.py --quick    # the synthetic strips only
    .venv/bin/python bench/bench_cover.py --plans    # and the planner's walls (a minute more)
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from pyproj import Transformer
from shapely.geometry import LineString, Point

from geocage.cover import cover_wall
from geocage.terrain import make_terrain, read_terrain

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def strip(length_m: float):
    """The brief's strip: a straight line over a seabed 60 + 40 sin(2 pi s / 1000) m deep."""
    cell = 5.0
    cols = int(length_m / cell) + 20
    x = -50.0 + (np.arange(cols) + 0.5) * cell
    depth = np.tile(60 + 40 * np.sin(2 * np.pi * x / 1000.0), (21, 1))
    terrain = make_terrain(depth, cell_size_m=cell, origin_xy_m=(499_950.0, 6_001_000.0))
    return terrain, LineString([(500_000, 6_000_947.5), (500_000 + length_m, 6_000_947.5)])


def ring(region: str, coastline: str, centre, radius_m: float, lonlat: bool = False):
    terrain = read_terrain(DATA / region / "bathymetry.tif", DATA / region / coastline)
    if lonlat:
        centre = Transformer.from_crs(4326, terrain.crs, always_xy=True).transform(*centre)
    return terrain, Point(centre).buffer(radius_m, quad_segs=32).exterior


def walls(quick: bool):
    yield "strip 1000 m", lambda: strip(1000.0), "sphere", 25.0, None
    yield "strip 2000 m", lambda: strip(2000.0), "sphere", 25.0, None
    if quick or not DATA.exists():
        return
    kat = ("kattegat_danish_straits", "land.shp", (10.75, 55.85), 3000.0, True)
    yield "Kattegat ring 3 km (Samso)", lambda: ring(*kat), "sphere", 150.0, None
    yield "Kattegat ring 3 km, cone", lambda: ring(*kat), "cone", 150.0, 50.0
    medes = ("medes_islands_catalonia", "land_from_raster_mask.shp", (518_800.0, 4_654_500.0), 300.0)
    yield "Medes ring 300 m", lambda: ring(*medes), "sphere", 30.0, None
    lorn = ("firth_of_lorn_scotland", "land.shp", (708_042.0, 6_266_507.0), 1500.0)
    yield "Firth of Lorn ring 1.5 km", lambda: ring(*lorn), "sphere", 100.0, None
    sandy = ("sandy_strait_queensland", "land.shp", (497_325.0, 7_205_127.0), 1500.0)
    yield "Sandy Strait ring 1.5 km, cone", lambda: ring(*sandy), "cone", 50.0, 20.0


PIPELINES = ("kattegat", "firth_of_lorn", "medes", "sandy_strait")


def plan_walls():
    """The containing wall of each real pipeline's plan, with that pipeline's sensor."""
    from geocage.config import load_config
    from geocage.plan import plan_scenario

    root = Path(__file__).resolve().parents[1] / "pipelines"
    for name in PIPELINES:
        cfg = load_config(root / f"{name}.toml")
        result = plan_scenario(cfg)
        cage = result.phases[0].cage_lines
        sensor = cfg.sensor
        kw = {"station_keeping_m": sensor.keeping_m}
        yield (
            f"plan {name}",
            lambda r=result, c=cage: (r.terrain, c),
            sensor.shape,
            sensor.range_m,
            sensor.cone_height_m,
            kw,
        )


REPEAT = 3


def timed(terrain, line, **options):
    """(cover, CPU seconds): the median of :data:`REPEAT` cover_wall calls.

    CPU time of the whole process (``time.process_time``), so the lower bound's
    thread is charged to the call that starts it, and the neighbours on a shared
    machine are not.
    """
    times, cover = [], None
    for _ in range(REPEAT):
        started = time.process_time()
        cover = cover_wall(terrain, line, **options)
        times.append(time.process_time() - started)
    return cover, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="synthetic strips only")
    parser.add_argument("--plans", action="store_true", help="also the real pipelines' containing walls")
    parser.add_argument("--time-limit", type=float, default=3.0, help="cover_wall time_limit_s")
    args = parser.parse_args()
    head = (
        f"{'wall':32} {'shape':6} {'r m':>5} {'count':>5} {'bound':>6} {'ratio':>6} {'method':>8} "
        f"{'time s':>6} {'dp':>4} {'dp s':>5} {'greedy':>6} {'grd s':>5} {'grd/count':>9}"
    )
    print(head)
    print("-" * len(head))
    cases = [(*w, {}) for w in walls(args.quick)]
    if args.plans and DATA.exists():
        cases += list(plan_walls())
    for name, make, shape, r, height, extra in cases:
        terrain, line = make()
        kw = {"shape": shape, "range_m": r, "cone_height_m": height, **extra}
        best, t_best = timed(terrain, line, time_limit_s=args.time_limit, **kw)
        dp, t_dp = timed(terrain, line, method="dp", time_limit_s=0.0, compute_bound=False, **kw)
        greedy, t_gr = timed(terrain, line, method="greedy", time_limit_s=0.0, compute_bound=False, **kw)
        ratio = best.station_count / best.lower_bound if best.lower_bound > 0 else float("nan")
        print(
            f"{name:32} {shape:6} {r:5.0f} {best.station_count:5d} {best.lower_bound:6.1f} {ratio:6.3f} "
            f"{best.method:>8} {t_best:6.2f} {dp.station_count:4d} {t_dp:5.2f} {greedy.station_count:6d} "
            f"{t_gr:5.2f} {greedy.station_count / best.station_count:9.3f}"
        )


if __name__ == "__main__":
    main()
