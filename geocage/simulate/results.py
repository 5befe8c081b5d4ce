"""Result, plans, summaries and files of a simulated run (private to :mod:`geocage.simulate.simulation`).

:class:`SimulationResult` (with its :data:`OUTCOMES` and :data:`EVENTS`;
:mod:`geocage.simulate.simulation` re-exports all three), the
:class:`~geocage.model.Plan` of every planning phase (the ``phase-K/`` plan
files), the run's ``summary.json`` figures, the lon/lat track, and
:func:`write_simulation`, which writes them all or nothing. The result type
is here, below the run loop (:mod:`geocage.simulate.run`), so that the loop
builds it without importing :mod:`geocage.simulate.simulation`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import secrets
import shutil
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pyproj import Transformer
from shapely.geometry import MultiLineString

from geocage.errors import InputError
from geocage.export import json_ready
from geocage.model import Plan, Sighting, Station
from geocage.plan import scenario_inputs
from geocage.terrain.read import Terrain

if TYPE_CHECKING:
    from geocage.model import CagePhase
    from geocage.simulate.active import Active
    from geocage.simulate.setup import SimulationSetup

__all__ = [
    "EVENTS",
    "MAX_WRITTEN_STEPS",
    "OUTCOMES",
    "SimulationResult",
    "advice",
    "check_output_free",
    "iso_time",
    "lonlat_steps",
    "phase_plan",
    "thin_steps",
    "to_lonlat",
    "write_simulation",
]

logger = logging.getLogger(__name__)

MAX_WRITTEN_STEPS = 2000
OUTCOMES = ("captured", "contained", "escaped", "not_containable")
EVENTS = (
    "cage_planned",
    "cage_closed",
    "sighting",
    "capture_planned",
    "shrink_started",
    "captured",
    "escaped",
    "guarantee_violated",
)


@dataclass(frozen=True, slots=True, eq=False)
class SimulationResult:
    """One simulated run.

    Attributes
    ----------
    outcome : str
        "captured", "contained", "escaped" or "not_containable" (:data:`OUTCOMES`).
    message : str
        One line saying why.
    seed : int
    events : list of dict
        ``{"t_s", "time", "event", ...}`` in time order (:data:`EVENTS`).
    steps : list of dict
        ``{"t_s", "entity": [lon, lat, depth_m], "vehicles": [[lon, lat, depth_m], ...]}``.
    phases : list of (Plan, Terrain)
        The plan of every planning phase, in order.
    figures : dict
        Figures for the report (none yet).
    summary : dict
        The run's figures (``summary.json``).
    times_s, entity_xyz_m, vehicles_xyz_m : ndarray
        The same track in the work CRS: (n,), (n, 3), (n, vehicles, 3).
    """

    outcome: str
    message: str
    seed: int
    events: list[dict[str, Any]]
    steps: list[dict[str, Any]]
    phases: list[tuple[Plan, Terrain]]
    figures: dict[str, Any]
    summary: dict[str, Any]
    times_s: np.ndarray
    entity_xyz_m: np.ndarray
    vehicles_xyz_m: np.ndarray

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            msg = f"simulation outcome {self.outcome!r}; use one of {OUTCOMES}"
            raise InputError(msg)


def phase_plan(
    setup: SimulationSetup, a: Active, s: Sighting, source: str, t0: datetime, *, search=None
) -> Plan:
    """The :class:`Plan` of one planning phase (for the phase-K plan files)."""
    cfg, ph = setup.config, a.phase
    stations = tuple(
        Station(
            auv_id=int(v) + 1,
            x_m=float(x),
            y_m=float(y),
            depth_m=float(d),
            sensor_range_m=cfg.sensor.range_m,
            cage_type=a.kind,
            eta_s=float(ph.etas_s[j]) if math.isfinite(ph.etas_s[j]) else None,
            vehicle_xyz_m=tuple(float(u) for u in ph.vehicle_xyz_m[j]),
            capture_xyz_m=None if ph.capture_xyz_m is None else tuple(float(u) for u in ph.capture_xyz_m[j]),
        )
        for j, ((x, y, d), v) in enumerate(zip(ph.stations_xyz_m, ph.station_vehicle, strict=True))
    )
    lines = ph.cage_lines if isinstance(ph.cage_lines, MultiLineString) else MultiLineString([ph.cage_lines])
    bottleneck = float(np.max(ph.etas_s)) if len(ph.etas_s) else 0.0
    summary = {
        "scenario": cfg.name,
        "phase": a.index,
        "cage_type": a.kind,
        "sighting_source": source,
        "planned_at_s": a.planned_s,
        "close_time": iso_time(t0, a.close_s),
        "close_t_s": _finite(a.close_s),
        "auv_count": len(stations),
        "auvs_available": len(cfg.fleet.starts),
        "wall_area_m2": ph.wall_area_m2,
        "cage_length_m": ph.cage_length_m,
        "bottleneck_eta_s": _finite(bottleneck),
        "containment_margin_s": _finite(ph.margin_s),
        "reachable": bool(ph.reachable),
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "sensor_range_m": cfg.sensor.range_m,
        "work_crs": setup.scenario.terrain.crs.to_string(),
        "inputs": _inputs(setup),
        **({"capture": {k: json_ready(v) for k, v in ph.extra.items()}} if a.kind == "capturing" else {}),
    }
    if search is not None:
        summary["search"], summary["search_stop"] = json_ready(search[0]), search[1]
    if not ph.reachable and a.kind == "containing":
        summary["advice"] = advice(setup, ph)
    return Plan(
        crs=setup.scenario.terrain.crs,
        cage_type=a.kind,
        sightings=(s,),
        contaminated_area=ph.contaminated,
        contaminated_at_time=t0 + timedelta(seconds=a.close_s if math.isfinite(a.close_s) else a.planned_s),
        entity_speed_m_s=cfg.entity.speed_m_s,
        cage_lines=lines,
        wall_area_m2=ph.wall_area_m2,
        cage_length_m=ph.cage_length_m,
        stations=stations,
        transits=ph.transits,
        sphere=ph.sphere,
        summary=summary,
    )


def _inputs(setup: SimulationSetup) -> dict[str, Any]:
    """The run's inputs, named as a plan's summary.json names them."""
    return scenario_inputs(setup.scenario)


def advice(setup: SimulationSetup, phase: CagePhase) -> str:
    """What would make the best unreachable containing cage close in time."""
    cfg = setup.config
    if not len(phase.etas_s) or not np.isfinite(phase.etas_s).all():
        return "the vehicles cannot reach the cage's stations; start them in the same water body"
    travel_m = float(np.max(phase.etas_s)) * cfg.fleet.speed_m_s
    window = phase.wall_arrival_s - setup.scenario.deploy_s - cfg.cage.margin_s
    if window <= 0:
        return "the entity can reach the wall before the fleet deploys: deploy earlier"
    return (
        f"the best cage closes {-phase.margin_s:.0f} s too late; a fleet speed of at least "
        f"{travel_m / window:.2f} m/s (now {cfg.fleet.speed_m_s}), an earlier deployment or "
        "vehicles starting closer would close it"
    )


def to_lonlat(terrain: Terrain) -> Transformer:
    return Transformer.from_crs(terrain.crs, 4326, always_xy=True)


def lonlat_steps(
    terrain: Terrain, times: np.ndarray, ent: np.ndarray, veh: np.ndarray
) -> list[dict[str, Any]]:
    tf = to_lonlat(terrain)
    lon_e, lat_e = tf.transform(ent[:, 0], ent[:, 1])
    lon_v, lat_v = tf.transform(veh[:, :, 0].ravel(), veh[:, :, 1].ravel())
    lon_v = np.asarray(lon_v).reshape(veh.shape[:2])
    lat_v = np.asarray(lat_v).reshape(veh.shape[:2])
    out = []
    for k in range(times.size):
        vehicles = np.column_stack([lon_v[k].round(7), lat_v[k].round(7), veh[k, :, 2].round(2)]).tolist()
        out.append(
            {
                "t_s": float(times[k]),
                "entity": [round(float(lon_e[k]), 7), round(float(lat_e[k]), 7), round(float(ent[k, 2]), 2)],
                "vehicles": vehicles,
            }
        )
    return out


def iso_time(t0: datetime, seconds: float) -> str:
    s = float(seconds) if math.isfinite(seconds) else 0.0
    return (t0 + timedelta(seconds=s)).isoformat().replace("+00:00", "Z")


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def thin_steps(steps: list[dict[str, Any]], events: list[dict[str, Any]], limit: int = MAX_WRITTEN_STEPS):
    """Every k-th step (k chosen to keep at most ``limit``), the last step and the steps at events."""
    if len(steps) <= limit:
        return list(steps)
    k = math.ceil(len(steps) / limit)
    times = np.array([s["t_s"] for s in steps])
    keep = set(range(0, len(steps), k)) | {len(steps) - 1}
    for ev in events:
        keep.add(int(min(np.searchsorted(times, ev["t_s"]), len(steps) - 1)))
    return [steps[i] for i in sorted(keep)]


def check_output_free(out_dir: str | os.PathLike[str], *, overwrite: bool = False) -> None:
    """Refuse early if ``out_dir`` is a file, or a non-empty folder and ``overwrite`` is off.

    The CLI can call this before a long run; :func:`write_simulation` calls it too.

    Raises
    ------
    InputError
        "<out_dir> exists; pass --overwrite", or "<out_dir> exists and is a file".
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        msg = f"{out} exists and is a file; give a folder for --out"
        raise InputError(msg)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        msg = f"{out} exists; pass --overwrite"
        raise InputError(msg)


def write_simulation(
    result: SimulationResult, out_dir: str | os.PathLike[str], *, overwrite: bool = False
) -> list[Path]:
    """Write a run: ``phase-K/`` plan files, ``timeline.json`` and ``summary.json``, all or nothing.

    Everything is written into a temporary folder beside ``out_dir`` and then
    renamed into place; an existing ``out_dir`` is replaced only with
    ``overwrite`` (and only after the new set is complete). ``timeline.json``
    is ``{"outcome", "seed", "message", "events", "steps"}`` with steps
    thinned to at most :data:`MAX_WRITTEN_STEPS` (events' steps kept).

    Raises
    ------
    InputError
        ``out_dir`` exists and is not empty, and ``overwrite`` is off
        ("… exists; pass --overwrite"), or it is a file.
    """
    from geocage.report.outputs import write_plan_files

    out = Path(out_dir)
    check_output_free(out, overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_hex(6)
    staging = out.parent / f".{out.name}.{token}.tmp"
    staging.mkdir()
    written: list[Path] = []
    try:
        for k, (plan, terrain) in enumerate(result.phases, start=1):
            folder = staging / f"phase-{k}"
            files = write_plan_files(plan, terrain, folder, figures=result.figures or None)
            written += [out / f"phase-{k}" / Path(f).relative_to(folder) for f in files]
        timeline = {
            "outcome": result.outcome,
            "seed": result.seed,
            "message": result.message,
            "events": json_ready(result.events),
            "steps": thin_steps(result.steps, result.events),
        }
        for name, data in (("timeline.json", timeline), ("summary.json", json_ready(result.summary))):
            (staging / name).write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
            written.append(out / name)
        _swap_into_place(staging, out)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    logger.info("wrote simulation (%s, %d phases) to %s", result.outcome, len(result.phases), out)
    return written


def _swap_into_place(staging: Path, out: Path) -> None:
    if not out.exists():
        os.rename(staging, out)
        return
    old = out.parent / f".{out.name}.{secrets.token_hex(6)}.old"
    os.rename(out, old)
    try:
        os.rename(staging, out)
    except OSError:
        os.rename(old, out)
        raise
    shutil.rmtree(old)
