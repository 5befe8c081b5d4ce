"""Design-time search: the old rule (scan, bisect from the last unreachable time) against the new one.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=. python bench/bench_search.py [name ...]

For each scenario, in one process and one after the other: the old rule
(geometric scan x1.6, two scan points past the first reachable cage, four
bisection steps from the *last* unreachable design time of the whole scan,
every evaluation solved and covered afresh with its lower bound: main
before issue 14), the new search without its dense pass (steps 1-3 of
:mod:`geocage.plan.planner`'s notes) and the whole new search
(:func:`geocage.plan.search.run_search`, plus
:func:`geocage.plan.sizing.size_fleet` when no cage is reachable). Prints
evaluations, AUVs, wall, design time and seconds (wall clock and CPU).
"""

from __future__ import annotations

import logging
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from geocage.cage.cut import solve_cage
from geocage.config import load_config
from geocage.errors import InfeasibleError
from geocage.plan.evaluate import evaluate_containing
from geocage.plan.planner import prepare_scenario
from geocage.plan.search import _Cache, _Search, run_search
from geocage.plan.sizing import size_fleet
from geocage.reach.fields import contaminated_mask

ROOT = Path(__file__).resolve().parents[1]
PIPELINES = ROOT / "pipelines"


def _ring(lon: float, lat: float, n: int, radius_m: float, boats: int) -> str:
    """``n`` vehicles on ``boats`` boats spaced on a circle of ``radius_m`` around (lon, lat)."""
    pts = []
    for i in range(n):
        a = 2 * math.pi * (i % boats) / boats
        dlat = radius_m * math.sin(a) / 111_320.0
        dlon = radius_m * math.cos(a) / (111_320.0 * math.cos(math.radians(lat)))
        pts.append(f"{{lon={lon + dlon:.5f}, lat={lat + dlat:.5f}, depth_m=0.0}}")
    return "fleet.starts=[" + ",".join(pts) + "]"


def _sighting(lon: float, lat: float) -> str:
    return f"entity.sightings=[{{lon={lon}, lat={lat}, depth_m=5.0, time=2026-06-01T08:00:00Z}}]"


SCENARIOS: dict[str, tuple[str, list[str]]] = {
    "medes": ("medes.toml", []),
    "firth_of_lorn": ("firth_of_lorn.toml", []),
    "kattegat": ("kattegat.toml", []),
    "sandy_strait": ("sandy_strait.toml", []),
    # the Kattegat case: 48 vehicles from four boats 5 km around a sighting east of Samsø
    "samso_48": (
        "kattegat.toml",
        [
            _sighting(10.75, 55.80),
            _ring(10.75, 55.80, 48, 5000.0, 4),
            "entity.speed_m_s=1.0",
            "fleet.speed_m_s=2.5",
            "sensor.range_m=600.0",
        ],
    ),
    # Great Belt, 12 AUVs, 500 m spheres: no cage is reachable with this fleet
    "great_belt_12": (
        "kattegat.toml",
        [_sighting(10.98, 55.45), _ring(10.98, 55.45, 12, 3000.0, 4), "sensor.range_m=500.0"],
    ),
}


def flat_config(tmp: Path) -> Path:
    """The issue's flat case: 40 m, 25 m cells, 16 km square, 60 vehicles at the sighting."""
    sys.path.insert(0, str(ROOT))
    from tests.test_search import _flat_config

    return _flat_config(tmp, size_m=16_000.0, vehicles=60)


def old_search(scn):
    """main's search before issue 14, evaluation for evaluation."""
    cache = _Cache(scn)  # only for the arrival fields and the entity-first region (computed alike)
    arrival, first, fleet_s = cache.arrival, cache.first, cache.fleet_s
    evals, found, best_bad, last_bad = [], [], None, None

    def evaluate(t):
        nonlocal best_bad, last_bad
        sources = contaminated_mask(arrival, t) | first
        unmanned = scn.terrain.water & (fleet_s > t) & ~sources
        evals.append(t)
        try:
            cage = solve_cage(
                scn.terrain, sources, neighbourhood=scn.config.cage.neighbourhood, outside=unmanned
            )
        except InfeasibleError:
            return None, True
        try:
            phase = evaluate_containing(scn, arrival, t, cage)
        except InfeasibleError:
            last_bad = t
            return None, False
        if not phase.reachable:
            last_bad = t
            if best_bad is None or phase.margin_s > best_bad.margin_s:
                best_bad = phase
        return phase, False

    t = max(scn.deploy_s, 60.0)
    for _ in range(16):
        phase, stop = evaluate(t)
        if phase is not None and phase.reachable:
            found.append(phase)
        if stop or len(found) > 2:
            break
        t *= 1.6
    if not found:
        return best_bad, len(evals)
    best = min(found, key=lambda p: p.wall_area_m2)
    if best is found[0] and last_bad is not None:
        lo = last_bad
        for _ in range(4):
            mid = 0.5 * (lo + best.design_s)
            phase, _stop = evaluate(mid)
            if phase is not None and phase.reachable:
                if phase.wall_area_m2 <= best.wall_area_m2:
                    best = phase
            else:
                lo = mid
    return best, len(evals)


def _describe(phase) -> str:
    if phase is None:
        return "none"
    n = len(phase.stations_xyz_m)
    late = "" if phase.reachable else " (late)"
    return f"{n} AUVs{late}, {phase.wall_area_m2:,.0f} m2 at {phase.design_s:.0f} s"


def main(names: list[str]) -> None:
    logging.disable(logging.WARNING)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        configs = {k: (PIPELINES / f, o) for k, (f, o) in SCENARIOS.items()}
        configs["flat_16km"] = (flat_config(Path(tmp)), [])
        for name in names or list(configs):
            path, overrides = configs[name]
            scn = prepare_scenario(load_config(path, overrides=overrides))
            t0, c0 = time.perf_counter(), time.process_time()
            old, n_old = old_search(scn)
            t1, c1 = time.perf_counter(), time.process_time()
            sparse = _Search(_Cache(scn), bound=True, dense=False).run()
            t1b, c1b = time.perf_counter(), time.process_time()
            new = run_search(scn)
            t2, c2 = time.perf_counter(), time.process_time()
            sizing = ""
            if new.best is None or not new.best.reachable:
                s = size_fleet(scn, searched=new)
                sizing = f"{s.auvs_needed} AUVs needed, {time.perf_counter() - t2:.1f} s: {s.advice}"
            rows.append((name, n_old, _describe(old), t1 - t0, c1 - c0,
                         len(sparse.trace), _describe(sparse.best), t1b - t1, c1b - c1,
                         len(new.trace), new.max_flows, new.covers, _describe(new.best), t2 - t1b, c2 - c1b,
                         sizing))  # fmt: skip
            print(
                " | ".join(str(v if not isinstance(v, float) else f"{v:.1f}") for v in rows[-1]), flush=True
            )
    print(
        "\n| scenario | old evals | old result | old s (CPU) | steps 1-3 evals | steps 1-3 result | s (CPU) "
        "| new evals (flows, covers) | new result | new s (CPU) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.1f} ({r[4]:.1f}) | {r[5]} | {r[6]} "
            f"| {r[7]:.1f} ({r[8]:.1f}) | {r[9]} ({r[10]}, {r[11]}) | {r[12]} | {r[13]:.1f} ({r[14]:.1f}) |"
        )
    for r in rows:
        if r[15]:
            print(f"- {r[0]} sizing: {r[15]}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main(sys.argv[1:])
