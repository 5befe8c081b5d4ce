"""Independent re-check of a written plan: does every cage really close, in time?

:func:`verify_plan` reads what ``geocage plan`` wrote (``plan.geojson``,
``summary.json``), the config file summary.json names and the source terrain
files (checksums must match), and recomputes rather than trusts:

* the **sensors** from the config (shape, range, cone height, shrunk for
  station keeping), the **timing** from the transits' own geometry at the
  config fleet speed from the configured starts and deployment time, and the
  **contaminated set** of every cage at its own closing time from its
  sighting at the config entity speed (:mod:`geocage.verify.recompute`);
* the **terrain** from the source raster at its own resolution and CRS and the
  coastline polygons, with verify's own reading (:mod:`geocage.verify.source`),
  so a fault in the planner's conversion shows up as a leak.

Then every phase (the containing cage; the capturing sphere or cylinder when
the plan has one; and that capture where its shrink ends, with the stations
at their claimed ``capture_position``) is checked on a voxel model of the source water
(:mod:`geocage.verify.phase`): the open water is flooded from the recomputed
contaminated set (joined with the plan's own area) and the cage is closed iff
the flood cannot reach the map edge or unknown water. A vehicle that arrives
after the entity can reach the cage -- any of its stations, which lie on its
wall -- makes the cage *late* (:mod:`geocage.verify.closing`, from verify's own
stations, transit times and entity bound; never the plan's cage lines). What
the plan claims about itself (a station's ``sensor_range_m`` or ``eta_s``,
the contaminated area, the terrain options, the speeds) is compared with the
recomputation; a disagreement fails the plan with a one-line reason.

verify imports nothing from the stages that build plans (terrain, reach,
cage, cover, fleet, capture, plan, simulate, export, report, cli); only
:mod:`geocage.errors`.

Both simplifications of the voxel model err one way: the check may report a
leak that is not there (a gap thinner than the voxels), never a closed cage
that leaks. A leak is re-checked optimistically (a voxel that meets any
sensor counts as covered): if that closes, the result is ``unresolved``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from geocage.errors import InputError
from geocage.verify.inputs import Inputs, read_inputs
from geocage.verify.leak import Leak
from geocage.verify.missions import check_missions
from geocage.verify.phase import (
    AREA_TOLERANCE_M,
    DEFAULT_MAX_VOXELS,
    VOXELS_PER_RANGE,
    PhaseOutcome,
    check_phase,
    refine_max_voxels,
)
from geocage.verify.plan_files import parse_plan, read_json, work_crs_of
from geocage.verify.recompute import Phase, recompute_phases
from geocage.verify.source import SourceGrid, read_source, utm_of_raster

__all__ = ["AREA_TOLERANCE_M", "DEFAULT_MAX_VOXELS", "VOXELS_PER_RANGE", "VerifyResult", "verify_plan"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class VerifyResult:
    """Outcome of :func:`verify_plan`.

    Attributes
    ----------
    closed : bool
        True only if every phase is closed in time and no claim of the plan
        disagrees with the recomputation.
    message : str
        One line per phase, then one per disagreement.
    leak_lon, leak_lat, leak_depth_m : float or None
        Where the leaking water of the first failing phase passes its cage.
    checked_voxels : int
        Water voxels checked, over all phases.
    voxel_size_m : float
        Smallest horizontal voxel side used (m).
    station_count : int
        Stations of the last phase checked.
    status : str
        "closed"; else the first failing phase's "leak", "unresolved" or
        "late", or "mismatch" (a claim disagrees), "missing" (a phase has no
        stations).
    cage_type : str
        The last phase's cage: "containing" or "capturing".
    leak_voxel_count, exit_lon, exit_lat, exit_kind, leak_kind, nearest_auv_id
        Of the first leaking phase, as before.
    seconds : float
        Time the check took.
    phases : tuple of dict
        Per phase: cage_type, status, station_count, close_time, message,
        late (auv_id, seconds) list.
    problems : tuple of str
        Each disagreement between the plan's claims and the recomputation.
    """

    closed: bool
    message: str
    leak_lon: float | None
    leak_lat: float | None
    leak_depth_m: float | None
    checked_voxels: int
    voxel_size_m: float
    station_count: int
    status: str = "closed"
    cage_type: str = "containing"
    leak_voxel_count: int = 0
    exit_lon: float | None = None
    exit_lat: float | None = None
    exit_kind: str | None = None
    leak_kind: str | None = None
    nearest_auv_id: int | None = None
    seconds: float = 0.0
    phases: tuple[dict, ...] = field(default_factory=tuple)
    problems: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every field."""
        out = asdict(self)
        out["phases"] = [dict(p) for p in self.phases]
        out["problems"] = list(self.problems)
        return out


def _summary_claims(summary: dict, inp: Inputs, source: Path) -> list[str]:
    """What summary.json says about the inputs, compared with the config."""
    out = []
    options = summary.get("terrain_options", {})
    if not isinstance(options, dict):
        msg = (
            f"{source}: terrain_options = {str(options)[:40]} must be an object "
            "{values, nodata, work_crs}; re-run geocage plan"
        )
        raise InputError(msg)
    for key, value in (("values", inp.values), ("nodata", inp.nodata), ("work_crs", inp.work_crs)):
        if key in options and options[key] != value:
            out.append(
                f"summary.json terrain_options.{key} = {options[key]!r} but the config gives {value!r}"
            )
    numbers = {
        "sensor_range_m": inp.range_m,
        "station_keeping_m": inp.keeping_m,
        "entity_speed_m_s": inp.entity_speed_m_s,
        "fleet_speed_m_s": inp.fleet_speed_m_s,
        "cone_height_m": inp.cone_height_m,
    }
    for key, value in numbers.items():
        if key not in summary:
            continue
        claimed = summary[key]
        same = (claimed is None and value is None) or (
            isinstance(claimed, (int, float))
            and value is not None
            and abs(float(claimed) - value) <= 1e-6 * max(1.0, value)
        )
        if not same:
            out.append(f"summary.json {key} = {claimed!r} but the config gives {value!r}")
    if "sensor_shape" in summary and summary["sensor_shape"] != inp.sensor_shape:
        out.append(
            f"summary.json sensor_shape = {summary['sensor_shape']!r} "
            f"but the config gives {inp.sensor_shape!r}"
        )
    if out and not inp.overrides:
        out[-1] += " (summary.json records no --set overrides)"
    return out


def _work_crs(summary: dict, inp: Inputs, source: Path, problems: list[str]) -> CRS | None:
    recorded = work_crs_of(summary, source)
    if inp.work_crs is None:
        return recorded
    try:
        configured = CRS.from_user_input(inp.work_crs)
    except CRSError as exc:
        msg = f"{inp.config}: terrain.work_crs = {inp.work_crs!r} is not a CRS; fix it or re-run geocage plan"
        raise InputError(msg) from exc
    if recorded is not None and not recorded.equals(configured):
        problems.append(
            f"summary.json work_crs = {summary.get('work_crs')!r} but the config gives {inp.work_crs!r}"
        )
    return recorded or configured


def _close_claims(summary: dict, phases: list[Phase], problems: list[str]) -> None:
    final = summary.get("cage_type")
    capture = summary.get("capture") if isinstance(summary.get("capture"), dict) else {}
    closes = {p.cage_type: p.close_time for p in phases}
    claimed_s = capture.get("time_to_capture_s")
    shrunk, capturing = closes.get("shrunk capturing"), closes.get("capturing")
    if shrunk and capturing and isinstance(claimed_s, (int, float)) and not isinstance(claimed_s, bool):
        took = (shrunk - capturing).total_seconds()
        if abs(took - float(claimed_s)) > 1.0 + 0.002 * took:
            problems.append(
                f"summary.json capture.time_to_capture_s = {claimed_s:g} but the stations' capture positions "
                f"are {took:.1f} s of shrink away at the config fleet speed"
            )
    for ph in phases:
        if ph.close_time is None or ph.cage_type not in ("containing", "capturing"):
            continue
        figures = summary if ph.cage_type == final else summary.get("containing")
        claimed = figures.get("close_time") if isinstance(figures, dict) else None
        if not isinstance(claimed, str):
            continue
        try:
            t = datetime.fromisoformat(claimed.replace("Z", "+00:00"))
        except ValueError:
            problems.append(f"summary.json close_time of the {ph.cage_type} cage = {claimed!r} is not a time")
            continue
        if abs((t - ph.close_time).total_seconds()) > 1.0:
            problems.append(
                f"summary.json says the {ph.cage_type} cage closes at {claimed} but its transits close it at "
                f"{ph.close_time.isoformat().replace('+00:00', 'Z')}"
            )


def _sighting_claims(claims, inp: Inputs, work: CRS, problems: list[str]) -> None:
    """Each sighting feature of plan.geojson must be the config's sighting of its index."""
    tf = Transformer.from_crs(4326, work, always_xy=True)
    for index, xyz in claims.sightings:
        if not 0 <= index < len(inp.sightings):
            problems.append(f"plan.geojson has sighting {index} but the config lists {len(inp.sightings)}")
            continue
        s = inp.sightings[index]
        x, y = tf.transform(s.lon, s.lat)
        off = math.hypot(xyz[0] - x, xyz[1] - y)
        if off > 1.0 or abs(xyz[2] - s.depth_m) > 0.5:
            problems.append(
                f"plan.geojson puts sighting {index} {off:.0f} m from ({s.lon}, {s.lat}) at {xyz[2]:.1f} m "
                f"depth; the config says {s.depth_m:g} m"
            )


def _shrink_claimed(capture: dict) -> bool:
    """summary.json says the capture shrinks: a positive time to capture, or an end radius inside the cage."""

    def number(key: str) -> float | None:
        v = capture.get(key)
        return (
            float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None
        )

    took, end, start = number("time_to_capture_s"), number("capture_radius_m"), number("radius_m")
    return (took is not None and took > 0) or (end is not None and start is not None and end < start - 1e-6)


def verify_plan(
    plan_dir: str | Path,
    *,
    voxel_size_m: float | None = None,
    max_voxels: int = DEFAULT_MAX_VOXELS,
    refine: bool = True,
    refine_voxels: int | None = None,
) -> VerifyResult:
    """Re-check that every cage of a written plan closes in time, from its inputs alone.

    Parameters
    ----------
    plan_dir : path
        A folder written by ``geocage plan`` (``plan.geojson``, ``summary.json``).
    voxel_size_m : float, optional
        Horizontal voxel side (m; rounded down to a whole fraction of the
        source cell). Default: the smallest sensor range or cone height
        divided by :data:`VOXELS_PER_RANGE`, at most one cell.
    max_voxels : int
        Largest fine window per phase. A default voxel size is coarsened to
        fit (with a warning); an explicit one that does not fit is an error.
    refine : bool
        If a phase is unresolved, halve the voxels and check again while the
        window fits in ``refine_voxels``.
    refine_voxels : int, optional
        Largest window a refinement may take. Default: ``max_voxels`` when
        that is given, else a quarter of the machine's memory
        (:func:`~geocage.verify.phase.refine_max_voxels`).

    Returns
    -------
    VerifyResult
        ``closed`` is True only if the check proves every cage closed in time.

    Raises
    ------
    InputError
        A missing, unreadable or malformed file; an input file changed since
        the plan was written (checksums); a plan without stations.
    """
    started = time.perf_counter()
    if refine_voxels is None:  # an explicit window limit holds for the refinements too
        refine_voxels = refine_max_voxels() if max_voxels == DEFAULT_MAX_VOXELS else max_voxels
    folder = Path(plan_dir)
    if not folder.is_dir():
        msg = f"plan folder {folder} does not exist; give a folder written by geocage plan --out"
        raise InputError(msg)
    fix = "give a folder written by geocage plan --out (or re-run it)"
    summary_path, plan_path = folder / "summary.json", folder / "plan.geojson"
    summary = read_json(summary_path, fix)
    doc = read_json(plan_path, fix)
    if not isinstance(summary, dict):
        msg = f"{summary_path} is not a JSON object; re-run geocage plan"
        raise InputError(msg)
    final = summary.get("cage_type", "containing")
    if final not in ("containing", "capturing"):
        msg = f"{summary_path}: cage_type = {final!r}; use containing or capturing (re-run geocage plan)"
        raise InputError(msg)
    source = summary.get("sighting_source")
    if source is not None and source not in ("config", "first"):  # "first": the config's sighting 0
        msg = (
            f"{summary_path}: sighting_source = {source!r}: this phase of a simulation is planned around a "
            "sighting the simulation made (not one of the config's entity.sightings), so verify cannot "
            "recompute it from the inputs; verify a folder written by geocage plan"
        )
        raise InputError(msg)
    if summary.get("flyable") is False:  # the planner wrote no missions: nothing a vehicle could fly
        why = summary.get("advice") or summary.get("search_stop") or "summary.json gives no reason"
        return VerifyResult(
            False, f"NOT CLOSED: plan not flyable: {why}", None, None, None, 0, 0.0, 0,
            status="not flyable", cage_type=final, seconds=round(time.perf_counter() - started, 3),
            problems=(f"plan not flyable: {why}",),
        )  # fmt: skip
    inp = read_inputs(summary, summary_path)
    problems = _summary_claims(summary, inp, summary_path)
    work = _work_crs(summary, inp, summary_path, problems)
    if work is None:
        work = utm_of_raster(inp.bathymetry)
    src = read_source(inp.bathymetry, inp.coastline, values=inp.values, nodata=inp.nodata, work_crs=work)
    claims = parse_plan(doc, work, plan_path)
    if not any(p.stations for p in claims.phases.values()):
        msg = (
            f"{plan_path} has no station features; nothing to verify "
            "(re-run geocage plan, or check that the plan found a cage)"
        )
        raise InputError(msg)
    # a capturing plan describes its containing cage under "containing" (the planner always writes it)
    expected = [c for c in ("containing", "capturing") if c == final or c in summary]
    capture = summary.get("capture") if isinstance(summary.get("capture"), dict) else {}
    cell = summary.get("cell_size_m")
    tol = max(
        src.cell_max_m, 1.5 * float(cell) if isinstance(cell, (int, float)) and math.isfinite(cell) else 0.0
    )
    shrink = _shrink_claimed(capture)
    phases = recompute_phases(
        inp, claims, src, expected, tol, str(capture.get("shape", "sphere")), shrink_claimed=shrink
    )
    _close_claims(summary, phases, problems)
    problems.extend(check_missions(folder, summary, claims, phases, inp, src))
    _sighting_claims(claims, inp, work, problems)
    outcomes = [
        check_phase(
            src,
            ph.setup,
            voxel_size_m=voxel_size_m,
            max_voxels=max_voxels,
            refine=refine,
            refine_voxels=refine_voxels,
        )
        if ph.setup is not None
        else None
        for ph in phases
    ]
    return _result(src, phases, outcomes, problems, time.perf_counter() - started)


# ---------------------------------------------------------------- report


def _to_lonlat(src: SourceGrid, x: float, y: float) -> tuple[float, float]:
    lon, lat = Transformer.from_crs(src.work_crs, 4326, always_xy=True).transform(x, y)
    return float(lon), float(lat)


def _nearest(ph: Phase, xy) -> tuple[int, float]:
    d = [math.hypot(s.station_xyz[0] - xy[0], s.station_xyz[1] - xy[1]) for s in ph.setup.sensors]
    k = int(np.argmin(d))
    return ph.setup.sensors[k].auv_id, d[k]


def _spill_late_s(src: SourceGrid, ph: Phase, leak: Leak, auv: int) -> float:
    """How much earlier than the station's vehicle the entity can be where the spill passes the wall."""
    row, col = src.work_to_rc(leak.xyz[0], leak.xyz[1])
    r = int(np.clip(np.floor(row), 0, src.shape[0] - 1))
    c = int(np.clip(np.floor(col), 0, src.shape[1] - 1))
    t = float(ph.setup.arrival_s[r, c])
    arrive = ph.arrivals.get(auv, ph.setup.horizon_s)
    return max(arrive, ph.setup.horizon_s) - t if math.isfinite(t) else 0.0


def _phase_line(src: SourceGrid, ph: Phase, out: PhaseOutcome | None) -> tuple[str, str]:
    """(status, one line) of a phase."""
    n = len(ph.setup.sensors) if ph.setup is not None else ph.station_count
    cage = f"the {ph.cage_type} cage of {n} stations"
    if out is None:
        return "missing", f"NOT CHECKED: {cage}: " + (ph.problems[0] if ph.problems else "nothing to check")
    when = ph.close_time.isoformat().replace("+00:00", "Z") if ph.close_time else ""
    closes = f"shrink ends {when}" if ph.cage_type == "shrunk capturing" else f"closes {when}"
    if ph.late:
        auv, late_s, xy = max(ph.late, key=lambda item: item[1])
        lon, lat = _to_lonlat(src, *xy)
        others = f" (and {len(ph.late) - 1} more stations)" if len(ph.late) > 1 else ""
        return "late", (
            f"LATE: {cage} {closes}: the vehicle of auv {auv} arrives {late_s:.0f} s after the entity can "
            f"reach the cage at the station near ({lon:.5f}, {lat:.5f}){others}"
        )
    if out.leak is None:
        return "closed", (
            f"closed: {cage} separates the contaminated set at closing ({closes}) from the map edge and "
            f"unknown water ({out.checked_voxels:,} water voxels of {out.voxel_size_m:.1f} m checked)"
        )
    leak = out.leak
    lon, lat = _to_lonlat(src, leak.xyz[0], leak.xyz[1])
    elon, elat = _to_lonlat(src, *leak.exit_xy)
    auv, dist = _nearest(ph, leak.xyz[:2])
    depth = leak.xyz[2]
    near = f"near ({lon:.5f}, {lat:.5f}) at {depth:.1f} m depth, {dist:.0f} m from the station of auv {auv}"
    exit_ = f"{leak.exit_kind} at ({elon:.5f}, {elat:.5f})"
    if out.status == "leak" and out.spill_from_spread:
        late_s = _spill_late_s(src, ph, leak, auv)
        return "late", (
            f"LATE: {cage} {closes}: the entity can pass the wall before it closes, "
            f"{late_s:.0f} s before the "
            f"vehicle of auv {auv} holds there, {near}; it reaches {exit_}"
        )
    what = {
        "hole": f"has a gap {near}",
        "spill": f"does not hold the contaminated area, which reaches past the wall {near}",
        "around": f"is bypassed: the contaminated area reaches {exit_} without passing the stations",
    }[leak.how]
    if out.status == "leak":
        return "leak", (
            f"LEAK: {cage} {what}; undetected water joins the contaminated area to {exit_} "
            f"({leak.voxel_count:,} leaking voxels of {out.voxel_size_m:.1f} m)"
        )
    return "unresolved", (
        f"UNRESOLVED: {cage} closes only within the voxel size ({out.voxel_size_m:.1f} m): at that size it "
        f"{what}; re-check with a smaller voxel size or give the stations more overlap"
    )


def _result(src: SourceGrid, phases: list[Phase], outcomes: list, problems: list[str], seconds: float):
    lines, per_phase, statuses = [], [], []
    for ph, out in zip(phases, outcomes, strict=True):
        status, line = _phase_line(src, ph, out)
        statuses.append(status)
        lines.append(line)
        per_phase.append({
            "cage_type": ph.cage_type,
            "status": status,
            "station_count": len(ph.setup.sensors) if ph.setup is not None else 0,
            "close_time": ph.close_time.isoformat().replace("+00:00", "Z") if ph.close_time else None,
            "message": line,
            "late": [[auv, round(s, 1)] for auv, s, _ in ph.late],
        })  # fmt: skip
    mismatches = [p for ph in phases for p in (ph.problems if ph.setup is not None else ph.problems[1:])]
    mismatches = list(dict.fromkeys(problems + mismatches))
    lines += [f"MISMATCH: {p}" for p in mismatches]
    failing = [k for k, s in enumerate(statuses) if s != "closed"]
    status = statuses[failing[0]] if failing else ("mismatch" if mismatches else "closed")
    primary = failing[0] if failing else len(phases) - 1
    out = outcomes[primary]
    leak = out.leak if out is not None and statuses[primary] in ("leak", "unresolved", "late") else None
    checked = sum(o.checked_voxels for o in outcomes if o is not None)
    size = min((o.voxel_size_m for o in outcomes if o is not None), default=0.0)
    ph = phases[primary]
    common = {
        "checked_voxels": checked,
        "voxel_size_m": size,
        "station_count": len(ph.setup.sensors) if ph.setup is not None else 0,
        "status": status,
        "cage_type": [p.cage_type for p in phases if p.cage_type in ("containing", "capturing")][-1],
        "seconds": round(seconds, 3),
        "phases": tuple(per_phase),
        "problems": tuple(mismatches),
    }
    if failing:  # the verdict first: the first failing phase's LEAK / LATE / ... line
        lines.insert(0, lines.pop(failing[0]))
    elif mismatches:  # every phase closed but a claim disagrees: never a first line saying "closed"
        lines.insert(
            0,
            f"NOT CLOSED: {len(mismatches)} mismatch{'es' if len(mismatches) != 1 else ''} between "
            "the plan's files and verify's recomputation (below); every cage closes as recomputed",
        )
    message = "\n".join(lines)
    if leak is None:
        return VerifyResult(status == "closed", message, None, None, None, **common)
    lon, lat = _to_lonlat(src, leak.xyz[0], leak.xyz[1])
    elon, elat = _to_lonlat(src, *leak.exit_xy)
    auv, _ = _nearest(ph, leak.xyz[:2])
    return VerifyResult(
        False, message, lon, lat, float(leak.xyz[2]), **common, leak_voxel_count=leak.voxel_count,
        exit_lon=elon, exit_lat=elat, exit_kind=leak.exit_kind, leak_kind=leak.how, nearest_auv_id=auv,
    )  # fmt: skip
