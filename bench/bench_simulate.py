"""Benchmark and audit geocage.simulate.simulation: 100+ seeded runs per region, planned once.

For every region of ../shared/data and each variant (the pipeline config as
it is, a containable variant whose cage the fleet can close, a too-slow
fleet) the first plan is made once (:func:`geocage.simulate.simulation.prepare_simulation`)
and the entity is simulated for many seeds (:func:`simulate_prepared`), the
entity model cycling random_walk, straight, adversary. Printed per variant:

* outcome counts;
* escapes after a cage closed: *seen* (the entity crossed a closed wall
  through a sensor ball, and no cage was reachable from that sighting) and
  *unseen* (a guarantee violation; must be 0);
* capture claims (a capture_planned event: the planner said the sphere is
  reachable) against captures;
* every failure (guarantee violation or exception) with its seed;
* time (CPU seconds): setup, per run, and, for the same work, the ratio of
  :func:`run_simulation` (planning afresh, the baseline) against the prepared
  runs with the full Algorithm 1, on the same seeds and entity models (the
  first ``BASELINE_RUNS`` of them), setup shared over the replan runs.

The 100-run sweeps try captures at later sightings but skip the (slow)
search for a smaller containing cage; ``--replan-runs`` more runs per
containable variant use the full Algorithm 1. Exit status 1 if any guarantee
was violated or a run raised.

Run: ``.venv/bin/python bench/bench_simulate.py [--runs 100] [--replan-runs 10] [--regions medes,...]``
"""

from __future__ import annotations

import argparse
import collections
import logging
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geocage.config import load_config  # noqa: E402
from geocage.simulate import OUTCOMES, prepare_simulation, run_simulation, simulate_prepared  # noqa: E402

MODELS = ("random_walk", "straight", "adversary")
BASELINE_RUNS = 3
DATA = ROOT.parent / "shared" / "data"

# region -> (config, data folder, overrides of the containable variant)
REGIONS = {
    "medes": (
        "medes.toml",
        "medes_islands_catalonia",
        ["sensor.range_m=80.0", 'fleet.deploy_time="2026-08-01T10:00:30Z"'],
    ),
    "sandy_strait": (
        "sandy_strait.toml",
        "sandy_strait_queensland",
        ["fleet.speed_m_s=3.0", 'fleet.deploy_time="2026-09-15T22:01:00Z"'],
    ),
    "firth_of_lorn": (
        "firth_of_lorn.toml",
        "firth_of_lorn_scotland",
        ['entity.sightings=[{lon=-5.6231,lat=56.3891,depth_m=20.0,time="2026-07-10T06:00:00Z"}]'],
    ),
    "kattegat": ("kattegat.toml", "kattegat_danish_straits", ["fleet.speed_m_s=10.0"]),
}
SLOW_FLEET = ["fleet.speed_m_s=0.05"]


def run_variant(region: str, label: str, overrides: list[str], args) -> dict:
    """Plan once, simulate ``args.runs`` seeds (+ replan runs); return the tallies."""
    name = REGIONS[region][0]
    cfg = load_config(ROOT / "pipelines" / name, overrides=[*overrides, *args.set])
    t0 = time.process_time()
    try:
        setup = prepare_simulation(cfg)
    except Exception as exc:  # a stage failing on real data is a finding, not a crash
        return {"region": region, "label": label, "setup_error": f"{type(exc).__name__}: {exc}"}
    setup_s = time.process_time() - t0
    first = setup.first
    tally = {
        "region": region,
        "label": label,
        "setup_s": setup_s,
        "first": "none" if first is None else ("reachable" if first.reachable else "unreachable"),
        "outcomes": collections.Counter(),
        "seen_escapes": [],
        "violations": [],
        "errors": [],
        "claims": 0,
        "claims_captured": 0,
        "claims_pending": [],
        "captured_unclaimed": 0,
        "run_s": [],
        "replan_runs": [],
        "baseline_s": [],
        "replan": collections.Counter(),
    }
    sweeps = [(args.runs, False)]
    if args.replan_runs and first is not None and label != "slow fleet":
        sweeps.append((args.replan_runs, True))
    seed = 0
    for count, replan in sweeps:
        for _ in range(count):
            model = MODELS[seed % len(MODELS)]
            one = replace(setup, config=replace(cfg, simulate=replace(cfg.simulate, entity_model=model)))
            t1 = time.process_time()
            try:
                result = simulate_prepared(one, seed=seed, replan_containing=replan)
            except Exception as exc:  # the bench reports every failure with its seed
                tally["errors"].append((seed, model, f"{type(exc).__name__}: {exc}"))
                if args.verbose:
                    traceback.print_exc()
                seed += 1
                continue
            spent = time.process_time() - t1
            tally["run_s"].append(spent)
            if replan:
                tally["replan_runs"].append((seed, model, spent))
            audit(tally, result, seed, model, replan)
            seed += 1
    if args.baseline and tally["replan_runs"]:
        # the same work as the full-Algorithm-1 runs: the same seeds and models, planned afresh
        for seed, model, _ in tally["replan_runs"][:BASELINE_RUNS]:
            one = replace(cfg, simulate=replace(cfg.simulate, entity_model=model))
            t2 = time.process_time()
            run_simulation(one, seed=seed)
            tally["baseline_s"].append(time.process_time() - t2)
    return tally


def audit(tally: dict, result, seed: int, model: str, replan: bool) -> None:
    events = result.events
    kinds = [e["event"] for e in events]
    (tally["replan"] if replan else tally["outcomes"])[result.outcome] += 1
    if replan:
        tally["outcomes_replan"] = tally.get("outcomes_replan", collections.Counter())
        tally["outcomes_replan"][result.outcome] += 1
    bad = [e for e in events if e["event"] == "guarantee_violated"]
    if bad:
        tally["violations"].append((seed, model, replan, bad[0]["check"], bad[0]["detail"]))
    elif result.outcome == "escaped" and "cage_closed" in kinds:
        tally["seen_escapes"].append((seed, model))
    claimed = "capture_planned" in kinds
    if claimed:
        tally["claims"] += 1
        if result.outcome == "captured":
            tally["claims_captured"] += 1
        elif not bad:
            tally["claims_pending"].append((seed, model, result.outcome, result.message))
    elif result.outcome == "captured":
        tally["captured_unclaimed"] += 1


def report(t: dict) -> None:
    if "setup_error" in t:
        print(f"{t['region']} [{t['label']}] SETUP FAILED (planner/stages): {t['setup_error']}")
        return
    runs = len(t["run_s"])
    mean = sum(t["run_s"]) / runs if runs else float("nan")
    line = f"{t['region']} [{t['label']}] first cage {t['first']}; setup {t['setup_s']:.1f} s; "
    line += f"{runs} runs, {mean:.3f} s/run"
    if t["baseline_s"]:
        # same work: run_simulation on the seeds and models of the first full-Algorithm-1 runs
        k = len(t["baseline_s"])
        ours = t["setup_s"] / len(t["replan_runs"]) + sum(s for _, _, s in t["replan_runs"][:k]) / k
        base = sum(t["baseline_s"]) / k
        line += (
            f"; full Algorithm 1 per run: run_simulation {base:.1f} s, prepared {ours:.1f} s "
            f"(setup shared by {len(t['replan_runs'])} runs) -> {base / ours:.1f}x"
        )
    print(line)
    print("  outcomes (captures only):", ", ".join(f"{k} {t['outcomes'][k]}" for k in OUTCOMES))
    if t["replan"]:
        print("  outcomes (full Algorithm 1):", ", ".join(f"{k} {t['replan'][k]}" for k in OUTCOMES))
    seen = t["seen_escapes"]
    print(
        f"  escapes after a cage closed: {len(seen)} seen at the wall (nothing reachable from there)"
        f"{' ' + str([s for s, _ in seen][:10]) if seen else ''}, "
        f"{len(t['violations'])} unseen / guarantee violations"
    )
    print(
        f"  capture claims: {t['claims']} reachable captures planned, {t['claims_captured']} captured, "
        f"{len(t['claims_pending'])} not captured by the end; "
        f"{t['captured_unclaimed']} captures without a claim"
    )
    for seed, model, outcome, msg in t["claims_pending"][:5]:
        print(f"    seed {seed} ({model}): {outcome}: {msg}")
    for seed, model, replan, check, detail in t["violations"]:
        print(f"  FAIL seed {seed} ({model}, replan={replan}): {check}: {detail}")
    for seed, model, text in t["errors"]:
        print(f"  ERROR seed {seed} ({model}): {text}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="seeded runs per variant (captures only)")
    parser.add_argument("--replan-runs", type=int, default=10, help="extra runs with the full Algorithm 1")
    parser.add_argument("--regions", default=",".join(REGIONS), help="comma-separated region names")
    parser.add_argument("--variants", default="config,containable,slow", help="config,containable,slow")
    parser.add_argument("--set", action="append", default=[], help="extra override for every variant")
    parser.add_argument("--no-baseline", dest="baseline", action="store_false", help="skip run_simulation")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING if not args.verbose else logging.INFO)
    failed = False
    for region in args.regions.split(","):
        if not (DATA / REGIONS[region][1] / "bathymetry.tif").is_file():
            print(f"{region}: ../shared/data missing, skipped")
            continue
        variants = {"config": [], "containable": REGIONS[region][2], "slow": SLOW_FLEET}
        for key in args.variants.split(","):
            label = {"slow": "slow fleet"}.get(key, key)
            tally = run_variant(region, label, variants[key], args)
            report(tally)
            if key == "slow" and set(tally.get("outcomes", ())) - {"not_containable"}:
                print("  FAIL a too-slow fleet must give not_containable")
                failed = True
            failed |= bool(tally.get("violations") or tally.get("errors") or "setup_error" in tally)
            sys.stdout.flush()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
