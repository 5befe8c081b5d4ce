"""``geocage sweep``: the fewest AUVs that cage a sighting anywhere in a survey, on Dask."""

from __future__ import annotations

from geocage.sweep.candidates import Candidates, file_candidates, grid_candidates, lonlat, sweep_grid
from geocage.sweep.engine import (
    SweepFailedError,
    SweepInterruptedError,
    dashboard_link,
    open_client,
    run_sweep,
    skipped_record,
    sweep_checksum,
)
from geocage.sweep.journal import JOURNAL_NAME, Journal, read_journal
from geocage.sweep.outputs import (
    NODATA,
    OUTPUT_NAMES,
    cageable_curve,
    sweep_summary,
    sweep_table,
    write_sweep_files,
)
from geocage.sweep.sizing import (
    DEFAULT_MAX_VEHICLES_PER_BASE,
    FIGURES,
    SweepContext,
    evaluate_candidate,
    fewest_auvs,
    fleet_config,
    prepare_sweep,
)

__all__ = [
    "DEFAULT_MAX_VEHICLES_PER_BASE",
    "FIGURES",
    "JOURNAL_NAME",
    "NODATA",
    "OUTPUT_NAMES",
    "Candidates",
    "Journal",
    "SweepContext",
    "SweepFailedError",
    "SweepInterruptedError",
    "cageable_curve",
    "dashboard_link",
    "evaluate_candidate",
    "fewest_auvs",
    "file_candidates",
    "fleet_config",
    "grid_candidates",
    "lonlat",
    "open_client",
    "prepare_sweep",
    "read_journal",
    "run_sweep",
    "skipped_record",
    "sweep_checksum",
    "sweep_grid",
    "sweep_summary",
    "sweep_table",
    "write_sweep_files",
]
