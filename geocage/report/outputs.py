"""The whole output set of a plan, all or nothing: GeoJSON, KML, missions, GPX, report, summary.

:func:`write_plan_files` writes ``plan.geojson``, ``plan.kml``, the
QGroundControl missions, ``routes.gpx``, ``report.html`` and ``summary.json``
into a staging folder beside the target and moves them into place, so a
reader never sees a half-written set. It sits above the export formats and
the report page, which it calls; the page (folium, matplotlib, about 2 s to
import) is imported only when a report is written, so ``geocage plan`` does
not load it before planning.

Missions follow Algorithm 1 (:func:`geocage.export.common.mission_sets`): a
single-phase plan has ``mission-auv<K>.plan`` at the top; a plan with a
containing and a capturing cage has ``phase1-contain/`` (flown from the
deployment) and ``phase2-capture/`` (flown at the capture's sighting).
``summary.json`` says so under ``missions``.

A plan that cannot close (``summary["reachable"]`` false) is not flyable:
its set is ``report.html``, ``summary.json`` (``"flyable": false`` and the
``advice``), and ``plan.geojson`` / ``plan.kml`` with the sightings, the
contaminated area and the cage for the briefing, but no station, transit,
route or mission a vehicle could be sent along (no ``.plan``, no
``routes.gpx``).

The output folder is claimed for the whole run (:func:`claim_output`): an
exclusive lock beside it, so two runs into one ``--out`` cannot both write;
:func:`check_output_usable` finds an unusable ``--out`` before any work.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import html
import itertools
import json
import logging
import os
import secrets
import shutil
import signal
import threading
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geocage.errors import InputError
from geocage.export.common import _iso_z, briefing_plan, json_ready, mission_sets, write_atomic
from geocage.export.geojson import write_geojson
from geocage.export.gpx import write_gpx
from geocage.export.kml import write_kml
from geocage.export.qgc import write_qgc_plans
from geocage.model import Plan
from geocage.terrain.read import Terrain

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Figures = Mapping[str, "Figure | bytes"] | None

__all__ = [
    "PLAN_FILE_NAMES",
    "check_output_usable",
    "check_outputs_free",
    "claim_output",
    "is_flyable",
    "missions_summary",
    "write_plan_files",
    "write_unplanned_files",
]

logger = logging.getLogger(__name__)

WRITE_DELAY_ENV = "GEOCAGE_TEST_WRITE_DELAY_S"  # tests only: seconds to sleep after each file written


# ---------------------------------------------------------------- the set of plan files

PLAN_FILE_NAMES = ("plan.geojson", "plan.kml", "routes.gpx", "report.html", "summary.json")
_MISSION_GLOB = "mission-auv*.plan"
_PHASE_GLOB = "phase[0-9]*-*"  # the mission folders of a multi-phase plan


def _existing_outputs(out_dir: Path, names: Iterable[str]) -> list[Path]:
    if not out_dir.exists():
        return []
    if not out_dir.is_dir():
        msg = f"{out_dir} is a file; give --out a folder"
        raise InputError(msg)
    found = [out_dir / n for n in names if (out_dir / n).exists()]
    missions = set(out_dir.glob(_MISSION_GLOB)) | set(out_dir.glob(f"{_PHASE_GLOB}/{_MISSION_GLOB}"))
    return found + sorted(missions - set(found))


def check_outputs_free(out_dir: Path | str, *, overwrite: bool = False) -> None:
    """Refuse early if ``out_dir`` already holds plan files and ``overwrite`` is off.

    Checks :data:`PLAN_FILE_NAMES` and any ``mission-auv*.plan`` (also in
    phase folders), so the CLI can stop before the (long) planning rather
    than after it.

    Raises
    ------
    InputError
        "<file> exists; pass --overwrite", or ``out_dir`` is a file.
    """
    existing = _existing_outputs(Path(out_dir), PLAN_FILE_NAMES)
    if existing and not overwrite:
        more = f" (and {len(existing) - 1} more plan files)" if len(existing) > 1 else ""
        msg = f"{existing[0]} exists{more}; pass --overwrite"
        raise InputError(msg)


def check_output_usable(out_dir: Path | str) -> None:
    """Refuse an ``--out`` that cannot be written, before any work.

    ``out_dir`` must be a folder or not exist yet; its nearest existing
    ancestor must be a folder this process may create entries in (a path
    under a file, or a read-only folder, is refused).

    Raises
    ------
    InputError
        Naming the path and the fix.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        msg = f"--out {out} is a file; give a folder (new or existing)"
        raise InputError(msg)
    probe = out if out.exists() else out.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        msg = f"--out {out} lies under {probe}, which is a file; give a folder path"
        raise InputError(msg)
    # out itself must take the files when it exists; else its parent must take the new folder
    if not os.access(probe, os.W_OK | os.X_OK):
        msg = f"--out {out}: cannot write in {probe} (read-only); give a folder you may write to"
        raise InputError(msg)


class _StopsHeld:
    """SIGINT, SIGTERM and SIGHUP recorded instead of handled until :meth:`release`, which delivers them.

    Python runs signal handlers in the main thread only, so a thread's signal
    mask cannot hold them back (another thread takes the signal and the main
    thread still runs the handler); swapping the handlers does. Elsewhere than
    the main thread nothing is held (no handler can raise there).
    """

    def __init__(self) -> None:
        self._pending: list[int] = []
        self._old: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                self._old[s] = signal.signal(s, self._record)

    def _record(self, signum: int, _frame: Any) -> None:
        self._pending.append(signum)

    def release(self) -> None:
        """Put the handlers back and deliver the first held signal to its own handler."""
        for s, handler in self._old.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        self._old = {}
        if self._pending:
            signal.raise_signal(self._pending[0])


def _lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.geocage-lock"


@contextlib.contextmanager
def claim_output(out_dir: Path | str) -> Iterator[Path]:
    """Hold ``out_dir`` for this run: an exclusive lock beside it, released (and removed) on exit.

    The lock is ``.<name>.geocage-lock`` in the parent folder (created if
    missing), held with ``flock``: the kernel drops it if the process dies,
    so no stale lock outlives a killed run. A second run into the same
    folder is refused at once instead of silently replacing the first one's
    files.

    Raises
    ------
    InputError
        Another run holds the folder ("… is being written by another geocage
        run (pid N); wait for it or give another --out"), or the path is unusable.
    """
    out = Path(out_dir)
    check_output_usable(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        msg = f"--out {out}: cannot create {out.parent} ({exc.strerror}); give a folder you may write to"
        raise InputError(msg) from exc
    lock = _lock_path(out)
    # A stop signal (its handler raises) between creating the lock and entering the try
    # below would leave the lock file behind: hold the signals back until the try holds it.
    stops = _StopsHeld()
    try:
        fd = _acquire(lock, out)
    except BaseException:
        stops.release()
        raise
    try:
        stops.release()  # a held-back signal is handled here, inside the try
        yield out
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(fd)


def _acquire(lock: Path, out: Path) -> int:
    """Open and ``flock`` the lock file; retry if a releasing run unlinked it under us."""
    for _ in range(20):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            msg = f"--out {out}: cannot create the lock {lock} ({exc.strerror}); give a writable folder"
            raise InputError(msg) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _read_pid(fd)
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            who = f" (pid {holder})" if holder else ""
            msg = f"--out {out} is being written by another geocage run{who}; wait or give another --out"
            raise InputError(msg) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)  # the file we locked was removed by a run that just finished: lock the new one
    msg = f"--out {out}: could not lock {lock}; try again"
    raise InputError(msg)


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode().strip() or 0) or None
    except (OSError, ValueError):
        return None


# ---------------------------------------------------------------- what is written


def is_flyable(plan: Plan) -> bool:
    """Whether ``plan`` may be flown: its cage closes in time (``summary["reachable"]``).

    A plan without the figure (a hand-made one) counts as flyable.
    """
    return bool(plan.summary.get("reachable", True))


def missions_summary(plan: Plan, *, hold_s: float | None = None) -> list[dict[str, Any]]:
    """The mission sets as ``summary.json`` lists them: where, which vehicles, when flown, how long held.

    One entry per phase with stations (:func:`geocage.export.common.mission_sets`):
    ``phase``, ``cage_type``, ``folder`` (``"."``: the output folder itself),
    ``auv_ids``, ``fly_from`` (start the whole set then: the deployment, or
    the capture's sighting, or the deployment if that comes later), ``on_station_by`` and ``hold`` ("until
    released", or the configured seconds).
    """
    hold = "until released" if hold_s is None else f"{hold_s:g} s, then the mission ends"
    out = []
    for m in mission_sets(plan):
        start = "the deployment" if m.cage_type == "containing" else _capture_start(m)
        out.append({
            "phase": m.number, "cage_type": m.cage_type, "folder": m.folder or ".",
            "auv_ids": list(m.auv_ids), "fly_from": _iso_z(m.start_time), "start_at": start,
            "on_station_by": _iso_z(m.close_time), "hold": hold,
        })  # fmt: skip
    return out


def _capture_start(m: Any) -> str:
    """What a capturing set's ``fly_from`` is: its sighting, or the deployment when that comes later."""
    sighting = m.plan.sightings[-1].time if m.plan.sightings else None
    if sighting is not None and (m.start_time - sighting).total_seconds() > 0.5:
        return "the deployment (the capture's sighting comes before it)"
    return "the capture's sighting"


def _warn_short_hold(plan: Plan, hold_s: float | None) -> None:
    """Warn when a configured hold ends before the next mission set starts (the wall would open)."""
    sets = mission_sets(plan)
    for early, late in itertools.pairwise(sets):
        needed_s = (late.start_time - early.close_time).total_seconds()
        if hold_s is not None and hold_s < needed_s:
            logger.warning(
                "missions.hold_s = %g s: the %s cage's vehicles leave %.0f s before the next set starts; "
                "leave hold_s out to hold until released",
                hold_s, early.cage_type, needed_s - hold_s,
            )  # fmt: skip


def _pause() -> None:
    """Tests only: sleep ``$GEOCAGE_TEST_WRITE_DELAY_S`` seconds (to send a signal mid-write)."""
    delay = os.environ.get(WRITE_DELAY_ENV)
    if delay:
        time.sleep(float(delay))


_BANNER_ID = "geocage-not-flyable"


def _banner(summary: Mapping[str, Any]) -> str:
    why = str(
        summary.get("advice") or summary.get("search_stop") or "the fleet cannot close this cage in time"
    )
    why = why[:1].upper() + why[1:]
    margin = summary.get("containment_margin_s")
    late = f" (it closes {-margin:,.0f} s too late)" if isinstance(margin, int | float) and margin < 0 else ""
    return (
        f"<div id='{_BANNER_ID}' style='background:#b00020;color:#fff;padding:12px 20px;"
        "font:600 1rem system-ui,sans-serif'>NOT FLYABLE: this plan cannot close"
        f"{html.escape(late)}. No missions were written. {html.escape(why)}</div>"
    )


def _add_banner(report: Path, summary: Mapping[str, Any]) -> None:
    """A red banner at the top of the report of a plan that cannot close (unless the page has one)."""
    text = report.read_text(encoding="utf-8")
    if _BANNER_ID in text:
        return
    head, sep, rest = text.partition("<body>")
    if not sep:
        return
    write_atomic(report, head + sep + _banner(summary) + rest)


def _write_set(
    plan: Plan, terrain: Terrain, folder: Path, figures: Figures, hold_s: float | None
) -> list[str]:
    flyable = is_flyable(plan)
    summary = {**plan.summary, "flyable": flyable}
    if flyable:
        summary["missions"] = missions_summary(plan, hold_s=hold_s)
        _warn_short_hold(plan, hold_s)
    plan = dataclasses.replace(plan, summary=summary)
    shown = plan if flyable else briefing_plan(plan)  # no stations or routes for a plan that cannot close
    names = []
    for name, write in (("plan.geojson", write_geojson), ("plan.kml", write_kml)):
        write(shown, folder / name)
        names.append(name)
        _pause()
    if flyable:
        for p in write_qgc_plans(plan, folder, hold_s=hold_s):
            names.append(p.relative_to(folder).as_posix())
            _pause()
        write_gpx(plan, folder / "routes.gpx")
        names.append("routes.gpx")
    from geocage.report.page import write_report  # folium and matplotlib: only when a report is written

    write_report(plan, terrain, folder / "report.html", figures=figures)
    if not flyable:
        _add_banner(folder / "report.html", summary)
    names.append("report.html")
    _pause()
    write_atomic(folder / "summary.json", json.dumps(json_ready(summary), indent=2, allow_nan=False) + "\n")
    names.append("summary.json")
    return names


@contextlib.contextmanager
def _staged(out_dir: Path) -> Iterator[Path]:
    """A hidden staging folder beside ``out_dir`` (same file system), removed whatever happens."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = out_dir.parent / f".{out_dir.name}.{secrets.token_hex(6)}.tmp"
    try:  # made inside the try: a stop signal just after mkdir still removes it
        staging.mkdir(0o777)
        yield staging
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def _publish(staging: Path, out_dir: Path, names: list[str]) -> None:
    """Make the staged ``names`` the contents of ``out_dir``: one rename if it is new, else moved in."""
    if not out_dir.exists():
        os.rename(staging, out_dir)
    else:
        _move_into(staging, out_dir, names, _stale(out_dir, names))


def _stale(out_dir: Path, names: list[str]) -> list[Path]:
    """Plan files of an earlier set that this set does not replace (old missions, phase folders)."""
    keep = set(names)
    old = [p for p in out_dir.glob(_MISSION_GLOB) if p.name not in keep]
    old += [p for p in out_dir.glob(_PHASE_GLOB) if p.is_dir()]
    old += [out_dir / n for n in PLAN_FILE_NAMES if n not in keep and (out_dir / n).exists()]
    return old


def _move_into(staging: Path, out_dir: Path, names: list[str], stale: list[Path]) -> None:
    """Move the staged files into ``out_dir``; on failure put the old files back."""
    backup = staging / ".previous"
    backup.mkdir()
    saved: list[tuple[Path, Path]] = []
    placed: list[Path] = []
    tops = list(dict.fromkeys(n.split("/")[0] for n in names))  # files and phase folders
    try:
        for target in [out_dir / n for n in tops] + stale:
            if target.exists() and target not in [t for _, t in saved]:
                keep = backup / target.name
                os.replace(target, keep)
                saved.append((keep, target))
        for n in tops:
            os.replace(staging / n, out_dir / n)
            placed.append(out_dir / n)
    except BaseException:
        for p in placed:
            shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
        for keep, target in saved:
            os.replace(keep, target)
        raise


def write_plan_files(
    plan: Plan,
    terrain: Terrain,
    out_dir: Path | str,
    *,
    overwrite: bool = False,
    figures: Figures = None,
    hold_s: float | None = None,
) -> list[Path]:
    """Write every ``plan`` output into ``out_dir``, all or nothing.

    Writes ``plan.geojson``, ``plan.kml``, the missions (``mission-auv<K>.plan``
    per vehicle, in ``phase<N>-contain/`` and ``phase<N>-capture/`` for a
    plan with several phases; ``hold_s`` as in :func:`geocage.export.qgc.qgc_plan`),
    ``routes.gpx``, ``report.html`` (:func:`geocage.report.page.write_report`,
    with ``figures``) and ``summary.json`` (``plan.summary`` with ``flyable``
    and ``missions``, indent 2, non-finite numbers as null). A plan that
    cannot close gets no missions and no routes (see the module notes).

    Everything is first written into a temporary folder beside ``out_dir``
    (same file system); a new ``out_dir`` is then that folder renamed, an
    existing one receives the files by rename. If anything fails (or the
    run is interrupted), the temporary folder is removed and files already
    moved are taken back, so no half-written set remains. With
    ``overwrite``, plan files of an earlier set that this one does not
    replace (missions of vehicles no longer in the plan, old phase folders,
    the routes of a plan that is no longer flyable) are removed.

    Returns
    -------
    list of Path
        The written files.

    Raises
    ------
    InputError
        If a target exists and ``overwrite`` is off ("… exists; pass
        --overwrite"), or ``out_dir`` is a file.
    """
    out_dir = Path(out_dir)
    check_outputs_free(out_dir, overwrite=overwrite)
    with _staged(out_dir) as staging:
        names = _write_set(plan, terrain, staging, figures, hold_s)
        _publish(staging, out_dir, names)
    logger.info("export: %d plan files in %s", len(names), out_dir)
    return [out_dir / n for n in names]


# ---------------------------------------------------------------- no plan at all


def unplanned_summary(cfg: Any, reason: str) -> dict[str, Any]:
    """``summary.json`` of a run that found no cage at all: why, what would make one, and the inputs."""
    from geocage.terrain.read import sha256_file

    t = cfg.terrain
    advice = reason.rsplit("; ", 1)[-1] if "; " in reason else reason
    return {
        "scenario": cfg.name,
        "cage_type": None,
        "decision": "none",
        "flyable": False,
        "reachable": False,
        "reason": reason,
        "advice": advice,
        "auvs_available": len(cfg.fleet.starts),
        "entity_speed_m_s": cfg.entity.speed_m_s,
        "fleet_speed_m_s": cfg.fleet.speed_m_s,
        "sensor_range_m": cfg.sensor.range_m,
        "inputs": {
            "config": {
                "path": str(cfg.path.resolve()),
                "sha256": sha256_file(cfg.path),
                "overrides": list(cfg.overrides),
            },
            "bathymetry": {"path": str(t.bathymetry), "sha256": sha256_file(t.bathymetry)},
            "coastline": None if t.coastline is None else {"path": str(t.coastline)},
        },
    }


def _unplanned_report(summary: Mapping[str, Any]) -> str:
    rows = "".join(
        f"<tr><th><code>{html.escape(k)}</code></th><td>{html.escape(json.dumps(json_ready(v)))}</td></tr>"
        for k, v in summary.items()
    )
    title = html.escape(f"geocage: no plan for {summary.get('scenario', '')}")
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{title}</title></head><body>{_banner(summary)}"
        f"<div style='padding:12px 20px;font-family:system-ui,sans-serif'><h1>{title}</h1>"
        f"<p>{html.escape(str(summary.get('reason', '')))}</p>"
        f"<table>{rows}</table></div></body></html>\n"
    )


def write_unplanned_files(
    cfg: Any, reason: str, out_dir: Path | str, *, overwrite: bool = False
) -> list[Path]:
    """For a run that found no cage at all: ``summary.json`` and ``report.html`` saying why, nothing else.

    The same rule as for a plan that cannot close (:func:`write_plan_files`):
    the user learns why and what would make a plan, and gets no file a
    vehicle could fly. Written all or nothing, like the full set.
    """
    out_dir = Path(out_dir)
    check_outputs_free(out_dir, overwrite=overwrite)
    summary = unplanned_summary(cfg, reason)
    names = ["report.html", "summary.json"]
    with _staged(out_dir) as staging:
        write_atomic(staging / "report.html", _unplanned_report(summary))
        write_atomic(staging / "summary.json", json.dumps(json_ready(summary), indent=2) + "\n")
        _publish(staging, out_dir, names)
    logger.info("wrote %s: no plan (%s)", out_dir, reason)
    return [out_dir / n for n in names]
