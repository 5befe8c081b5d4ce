"""Click command ``sweep`` (registered by :mod:`geocage.cli.main`).

A thin command over :mod:`geocage.sweep`: parse, prepare the shared context,
pick the candidates, run them on Dask with a progress bar, write the files.
Errors are left to the caller's mapping (InputError -> exit 2, other geocage
errors -> exit 1). Ctrl-C writes the partial result from the journal and
exits 1; the same command then continues.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import click

from geocage.errors import InputError

__all__ = ["sweep"]

logger = logging.getLogger("geocage.cli")

DEFAULT_SPACING_M = 2000.0


class _Progress:
    """Candidates done / total with an ETA: a tqdm bar on a terminal, else a log line every 5 %."""

    def __init__(self, total: int, done: int) -> None:
        from tqdm import tqdm

        self.total, self.start_done, self.t0 = total, done, time.monotonic()
        quiet = logging.getLogger("geocage").getEffectiveLevel() > logging.INFO
        self.bar = None
        if not quiet and sys.stderr.isatty():
            self.bar = tqdm(total=total, initial=done, desc="sweep", unit=" candidates", file=sys.stderr)
        self.quiet, self.next_log = quiet, done + max(1, total // 20)

    def __call__(self, record: dict[str, Any], done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            return
        if self.quiet or (done < self.next_log and done < total):
            return
        self.next_log = done + max(1, total // 20)
        rate = (done - self.start_done) / max(time.monotonic() - self.t0, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("inf")
        logger.info("sweep: %d / %d candidates, %.2f per s, ETA %s", done, total, rate, _hms(eta))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _hms(seconds: float) -> str:
    if seconds == float("inf"):
        return "unknown"
    s = round(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _check_out(out_dir: Path, checksum: str, *, overwrite: bool) -> None:
    """Resume only into this sweep's own folder; never replace other files without --overwrite."""
    from geocage.sweep import JOURNAL_NAME, OUTPUT_NAMES, read_journal

    if out_dir.exists() and not out_dir.is_dir():
        msg = f"--out {out_dir} is a file; give a folder"
        raise InputError(msg)
    journal = out_dir / JOURNAL_NAME
    if overwrite:
        journal.unlink(missing_ok=True)
        return
    old, _ = read_journal(journal)
    if old is not None and old != checksum:
        msg = (
            f"{journal} belongs to a different sweep (other config, inputs or candidates); "
            "pass --overwrite to start afresh or give another --out"
        )
        raise InputError(msg)
    if old is None:
        existing = [out_dir / n for n in OUTPUT_NAMES if (out_dir / n).exists()]
        if existing:
            msg = f"{existing[0]} exists and is not from a resumable sweep; pass --overwrite"
            raise InputError(msg)


@click.command("sweep")
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for sweep.tif, sweep.geojson, sweep.parquet, summary.json, report.html.",
)
@click.option(
    "--spacing-m",
    type=float,
    default=None,
    help=f"Candidate grid spacing in metres (default {DEFAULT_SPACING_M:g}; fills --points polygons).",
)
@click.option(
    "--points",
    "points_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Candidate points, or polygons of interest, in any OGR format (instead of the whole survey).",
)
@click.option(
    "--workers", type=int, default=None, help="Worker processes of the LocalCluster (default: cores)."
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run on an existing Dask cluster, e.g. tcp://host:8786 (instead of a LocalCluster).",
)
@click.option(
    "--max-per-base",
    "max_per_base",
    type=int,
    default=None,
    help="Most vehicles one base may send (default 8).",
)
@click.option("--overwrite", is_flag=True, help="Start afresh: replace a previous sweep's files and journal.")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a config value, e.g. --set entity.speed_m_s=1.2 (repeatable).",
)
def sweep(
    config: Path,
    out_dir: Path,
    spacing_m: float | None,
    points_file: Path | None,
    workers: int | None,
    scheduler: str | None,
    max_per_base: int | None,
    overwrite: bool,
    overrides: tuple[str, ...],
) -> None:
    """Map the fewest AUVs that cage a sighting at each candidate position of CONFIG's survey.

    The config's starts are the bases (as many vehicles per base as needed),
    its entity speed, deployment delay and sensors apply to every candidate.
    Re-running the same command resumes an interrupted sweep.
    """
    from geocage.config import load_config
    from geocage.sweep import (
        DEFAULT_MAX_VEHICLES_PER_BASE,
        JOURNAL_NAME,
        SweepInterruptedError,
        dashboard_link,
        file_candidates,
        grid_candidates,
        open_client,
        prepare_sweep,
        read_journal,
        run_sweep,
        sweep_checksum,
        write_sweep_files,
    )

    if workers is not None and scheduler:
        raise click.UsageError("give --workers or --scheduler, not both")
    cfg = load_config(config, overrides=list(overrides))
    ctx = prepare_sweep(cfg, max_vehicles_per_base=max_per_base or DEFAULT_MAX_VEHICLES_PER_BASE)
    spacing = DEFAULT_SPACING_M if spacing_m is None else spacing_m
    if points_file is not None:
        cands = file_candidates(ctx.terrain, points_file, spacing_m=spacing)
    else:
        cands = grid_candidates(ctx.terrain, spacing_m=spacing)
    if len(cands) == 0:
        msg = f"no candidate lies in known water of {cfg.terrain.bathymetry.name}; give a finer --spacing-m"
        raise InputError(msg)
    checksum = sweep_checksum(ctx, cands)
    _check_out(out_dir, checksum, overwrite=overwrite)
    out_dir.mkdir(parents=True, exist_ok=True)
    journal = out_dir / JOURNAL_NAME
    _, done = read_journal(journal)
    click.echo(f"sweep: {len(cands)} candidates, {len(done)} already done; journal {journal}", err=True)
    records = done
    if len(done) < len(cands):
        progress = _Progress(len(cands), len(done))
        try:
            with open_client(workers=workers, scheduler=scheduler) as client:
                link = dashboard_link(client)
                if link:
                    click.echo(f"Dask dashboard: {link}", err=True)
                records = run_sweep(ctx, cands, journal, client, on_result=progress)
        except (SweepInterruptedError, KeyboardInterrupt) as exc:
            progress.close()
            _, partial = read_journal(journal)
            write_sweep_files(ctx, cands, partial, out_dir, complete=False)
            why = str(exc) or "interrupted; run the same command to continue"  # a bare Ctrl-C says nothing
            click.echo(f"geocage: {why}; partial result in {out_dir}", err=True)
            sys.exit(1)
        progress.close()
    write_sweep_files(ctx, cands, records, out_dir, complete=True)
    cageable = sum(1 for r in records.values() if r["status"] == "cageable")
    planned = sum(1 for r in records.values() if r["status"] != "skipped")
    click.echo(
        f"{cageable} of {planned} candidates cageable; wrote sweep.tif, sweep.geojson, "
        f"sweep.parquet, summary.json, report.html to {out_dir}"
    )
