"""The whole output set of a plan, all or nothing: GeoJSON, KML, missions, GPX, report, summary.

:func:`write_plan_files` writes ``plan.geojson``, ``plan.kml``, one
``mission-auv<K>.plan`` per vehicle, ``routes.gpx``, ``report.html`` and
``summary.json`` into a staging folder beside the target and moves them into
place, so a reader never sees a half-written set. It sits above the export
formats and the report page, which it calls.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from geocage.errors import InputError
from geocage.export.common import json_ready, write_atomic
from geocage.export.geojson import write_geojson
from geocage.export.gpx import write_gpx
from geocage.export.kml import write_kml
from geocage.export.qgc import write_qgc_plans
from geocage.model import Plan
from geocage.report.page import write_report
from geocage.terrain.read import Terrain

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Figures = Mapping[str, "Figure | bytes"] | None

__all__ = ["PLAN_FILE_NAMES", "check_outputs_free", "write_plan_files"]

logger = logging.getLogger(__name__)


# ---------------------------------------------------------------- the set of plan files

PLAN_FILE_NAMES = ("plan.geojson", "plan.kml", "routes.gpx", "report.html", "summary.json")
_MISSION_GLOB = "mission-auv*.plan"


def _existing_outputs(out_dir: Path, names: Iterable[str]) -> list[Path]:
    if not out_dir.exists():
        return []
    if not out_dir.is_dir():
        msg = f"{out_dir} is a file; give --out a folder"
        raise InputError(msg)
    found = [out_dir / n for n in names if (out_dir / n).exists()]
    return found + sorted(set(out_dir.glob(_MISSION_GLOB)) - set(found))


def check_outputs_free(out_dir: Path | str, *, overwrite: bool = False) -> None:
    """Refuse early if ``out_dir`` already holds plan files and ``overwrite`` is off.

    Checks :data:`PLAN_FILE_NAMES` and any ``mission-auv*.plan``, so the CLI
    can stop before the (long) planning rather than after it.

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


def _write_set(plan: Plan, terrain: Terrain, folder: Path, figures: Figures) -> list[str]:
    write_geojson(plan, folder / "plan.geojson")
    write_kml(plan, folder / "plan.kml")
    missions = [p.name for p in write_qgc_plans(plan, folder)]
    write_gpx(plan, folder / "routes.gpx")
    write_report(plan, terrain, folder / "report.html", figures=figures)
    summary = json.dumps(json_ready(plan.summary), indent=2, allow_nan=False)
    write_atomic(folder / "summary.json", summary + "\n")
    return [*PLAN_FILE_NAMES[:2], *missions, *PLAN_FILE_NAMES[2:]]


def _move_into(staging: Path, out_dir: Path, names: list[str], stale: list[Path]) -> None:
    """Move the staged files into ``out_dir``; on failure put the old files back."""
    backup = staging / ".previous"
    backup.mkdir()
    saved: list[tuple[Path, Path]] = []
    placed: list[Path] = []
    try:
        for target in [out_dir / n for n in names] + stale:
            if target.exists():
                keep = backup / target.name
                os.replace(target, keep)
                saved.append((keep, target))
        for n in names:
            os.replace(staging / n, out_dir / n)
            placed.append(out_dir / n)
    except BaseException:
        for p in placed:
            p.unlink(missing_ok=True)
        for keep, target in saved:
            os.replace(keep, target)
        raise


def write_plan_files(
    plan: Plan, terrain: Terrain, out_dir: Path | str, *, overwrite: bool = False, figures: Figures = None
) -> list[Path]:
    """Write every ``plan`` output into ``out_dir``, all or nothing.

    Writes ``plan.geojson``, ``plan.kml``, ``mission-auv<K>.plan`` per
    vehicle, ``routes.gpx``, ``report.html`` (:func:`geocage.report.page.write_report`,
    with ``figures``) and ``summary.json`` (``plan.summary``, indent 2,
    non-finite numbers as null).

    Everything is first written into a temporary folder beside ``out_dir``
    (same file system); a new ``out_dir`` is then that folder renamed, an
    existing one receives the files by rename. If anything fails, the
    temporary folder is removed and files already moved are taken back, so
    no half-written set remains. With ``overwrite``, stale
    ``mission-auv*.plan`` files of vehicles no longer in the plan are removed.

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
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = out_dir.parent / f".{out_dir.name}.{secrets.token_hex(6)}.tmp"
    staging.mkdir(0o777)
    try:
        names = _write_set(plan, terrain, staging, figures)
        if not out_dir.exists():
            os.rename(staging, out_dir)
        else:
            stale = [p for p in out_dir.glob(_MISSION_GLOB) if p.name not in names]
            _move_into(staging, out_dir, names, stale)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    logger.info("export: %d plan files in %s", len(names), out_dir)
    return [out_dir / n for n in names]
