"""Benchmark the capturing cage in shallow water: the paper's sphere against the cylinder.

At the later sighting of the Kattegat and Firth of Lorn pipelines, for N
vehicles: does the paper's capturing sphere (Thomson points, exact radius
rule) fit into the terrain (:func:`geocage.capture.sphere.place_sphere`: stations out
of the water dropped where the surface, seabed and land close it), and does
the capturing cylinder (:func:`geocage.capture.cylinder.place_cylinder`: proven at
its radius and through its shrink)? Prints the radius each holds (its
enclosed radius: how far the entity may get before it closes), the time to
place it, and why a sphere leaks. Both in the same process, at the
planning range (range less the station keeping).

    python bench/bench_capture.py [--sizes 4 8 16 30]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geocage.capture import (  # noqa: E402
    capture_sphere,
    place_cylinder,
    place_sphere,
)
from geocage.config import load_config  # noqa: E402
from geocage.errors import InfeasibleError, InputError  # noqa: E402
from geocage.plan import prepare_scenario  # noqa: E402

REGIONS = ("kattegat", "firth_of_lorn")


def sphere_row(n: int, range_m: float, centre, terrain) -> tuple[str, float]:
    started = time.process_time()
    try:
        sph = capture_sphere(n, range_m)
        placed = place_sphere(sph, centre, terrain)
        text = f"R {sph.radius_m:8.0f} m, holds {sph.enclosed_radius_m:7.0f} m, {len(placed.kept)} in water"
    except (InfeasibleError, InputError) as exc:
        text = f"leaks: {str(exc)[:70]}"
    return text, time.process_time() - started


def cylinder_row(n: int, range_m: float, centre, terrain) -> tuple[str, float]:
    started = time.process_time()
    try:
        cyl, placed = place_cylinder(terrain, centre[:2], n, range_m)
        text = (
            f"R {cyl.radius_m:8.0f} m, holds {cyl.enclosed_radius_m:7.0f} m, "
            f"{placed.kept.size} vehicles, capture at {cyl.capture_radius_m:.0f} m"
        )
    except (InfeasibleError, InputError) as exc:
        text = f"none: {str(exc)[:70]}"
    return text, time.process_time() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 16, 30])
    args = parser.parse_args(argv)
    for region in REGIONS:
        path = ROOT / "pipelines" / f"{region}.toml"
        try:
            scn = prepare_scenario(load_config(path))
        except (InputError, FileNotFoundError) as exc:
            print(f"{region}: skipped ({exc})")
            continue
        s = scn.sightings[-1]
        seabed = float(scn.terrain.depth_at(s.x_m, s.y_m)[0])
        centre = (s.x_m, s.y_m, min(max(s.depth_m, 0.5), seabed - 0.5))
        range_m = scn.config.sensor.planning_range_m
        print(f"{region}: later sighting at depth {s.depth_m:.1f} m over {seabed:.1f} m, r_s {range_m:g} m")
        for n in args.sizes:
            for name, row in (("sphere", sphere_row), ("cylinder", cylinder_row)):
                text, seconds = row(n, range_m, centre, scn.terrain)
                print(f"  N {n:>3} {name:<8} {seconds:6.2f} s  {text}")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
