"""Running a sweep's candidates on Dask (``dask.distributed``).

The shared :class:`~geocage.sweep.sizing.SweepContext` (terrain, water
graph, the fleet's arrival field) is scattered to every worker once
(``client.scatter(..., broadcast=True)``); each candidate is one task that
receives it, so nothing shared is recomputed per candidate. A worker keeps
the context, and the water graph built on its terrain, for the whole sweep.

By default a :class:`~dask.distributed.LocalCluster` of single-threaded
worker processes runs on this machine; ``scheduler`` connects to an existing
cluster instead (dask-jobqueue, Kubernetes, ``dask scheduler``) and gives the
same records: every candidate's result depends on the context and its
position only.

Results are journalled (:mod:`geocage.sweep.journal`) by the client as they
arrive, so a killed worker (its tasks are rescheduled by the scheduler) or an
interrupted run loses nothing and duplicates nothing, and re-running resumes
where it stopped.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import logging
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from geocage.errors import GeocageError, InputError
from geocage.sweep.candidates import Candidates
from geocage.sweep.journal import Journal, read_journal
from geocage.sweep.sizing import SweepContext, empty_record, evaluate_candidate

__all__ = [
    "SweepFailedError",
    "SweepInterruptedError",
    "dashboard_link",
    "open_client",
    "run_sweep",
    "skipped_record",
    "sweep_checksum",
]

logger = logging.getLogger(__name__)

RETRIES = 2


class SweepInterruptedError(GeocageError):
    """The sweep was interrupted (Ctrl-C); the journal holds every finished candidate."""


class SweepFailedError(GeocageError, RuntimeError):
    """Some candidates failed on every retry; the others are journalled."""


def sweep_checksum(ctx: SweepContext, candidates: Candidates) -> str:
    """SHA-256 naming a sweep: its context's checksum and its candidates."""
    return hashlib.sha256((ctx.checksum + candidates.digest()).encode()).hexdigest()


def skipped_record(cand_id: int, reason: str) -> dict[str, Any]:
    """The record of a candidate that is not planned (on land, outside the raster, ...)."""
    return empty_record(cand_id, "skipped", reason)


@contextlib.contextmanager
def open_client(*, workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on a new LocalCluster of ``workers`` processes, or on ``scheduler``.

    Raises
    ------
    InputError
        The scheduler cannot be reached, or ``workers`` < 1.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            msg = (
                f"--scheduler {scheduler} cannot be reached ({exc}); start the scheduler or drop --scheduler"
            )
            raise InputError(msg) from exc
        try:
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        msg = f"--workers {n} must be >= 1; give the number of worker processes"
        raise InputError(msg)
    try:
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
    except (RuntimeError, OSError) as exc:  # distributed: "Nanny failed to start."
        msg = f"the LocalCluster of {n} workers could not start ({exc}); try fewer --workers or --scheduler"
        raise SweepFailedError(msg) from exc
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def dashboard_link(client: Any) -> str | None:
    """The Dask dashboard's address, or None when there is none.

    A LocalCluster serves the dashboard only where bokeh is installed (its
    HTTP service runs anyway, on a free port); a remote scheduler's
    dashboard is taken from what the scheduler reports.
    """
    if client.cluster is not None and importlib.util.find_spec("bokeh") is None:
        return None
    try:
        info = client.scheduler_info()
    except Exception:  # a scheduler that cannot say; not worth failing the sweep for
        return None
    if "dashboard" not in info.get("services", {}):
        return None
    return client.dashboard_link


def run_sweep(
    ctx: SweepContext,
    candidates: Candidates,
    journal_path: Path,
    client: Any,
    *,
    on_result: Callable[[dict[str, Any], int, int], None] | None = None,
) -> dict[int, dict[str, Any]]:
    """Plan every candidate not yet journalled; return all records by candidate id.

    Parameters
    ----------
    ctx : SweepContext
    candidates : Candidates
    journal_path : path
        The journal to resume from and append to.
    client : dask.distributed.Client
    on_result : callable(record, done, total), optional
        Called after each journalled record (progress).

    Raises
    ------
    InputError
        The journal belongs to a different sweep.
    SweepInterruptedError
        Ctrl-C: the pending tasks are cancelled, the journal is consistent.
    SweepFailedError
        Candidates that failed on every retry (the rest is journalled).
    """
    from dask.distributed import as_completed

    checksum = sweep_checksum(ctx, candidates)
    old, records = read_journal(journal_path)
    if old is not None and old != checksum:
        msg = (
            f"{journal_path} belongs to a different sweep (other config, inputs or candidates); "
            "pass --overwrite to start afresh or give another --out"
        )
        raise InputError(msg)
    total = len(candidates)
    with Journal(journal_path, checksum, set(records)) as journal:

        def keep(record: dict[str, Any]) -> None:
            if journal.append(record):
                records[int(record["id"])] = record
                if on_result is not None:
                    on_result(record, len(records), total)

        todo = []
        for i, cid in enumerate(candidates.id.tolist()):
            if cid in records:
                continue
            if candidates.skip[i]:
                keep(skipped_record(cid, candidates.skip[i]))
            else:
                todo.append(i)
        if not todo:
            return records
        logger.info("sweep: %d of %d candidates to plan (%d journalled)", len(todo), total, len(records))
        from geocage.sweep.workers import KeepFreedMemory

        client.register_plugin(KeepFreedMemory())  # numpy at full speed in the workers (its notes)
        shared = client.scatter(ctx, broadcast=True, hash=False)
        futures = [
            client.submit(
                evaluate_candidate,
                shared,
                int(candidates.id[i]),
                float(candidates.x_m[i]),
                float(candidates.y_m[i]),
                key=f"geocage-sweep-{checksum[:12]}-{int(candidates.id[i])}",
                retries=RETRIES,
            )
            for i in todo
        ]
        failed: list[str] = []
        try:
            for future in as_completed(futures):
                if future.status == "error":
                    failed.append(f"{future.key}: {future.exception()!r}")
                else:
                    keep(future.result())
                future.release()
        except KeyboardInterrupt as exc:
            client.cancel(futures)
            msg = f"interrupted: {len(records)} of {total} candidates done; run the same command to continue"
            raise SweepInterruptedError(msg) from exc
    if failed:
        msg = (
            f"{len(failed)} candidates failed after {RETRIES} retries (first: {failed[0]}); "
            "rerun to retry them"
        )
        raise SweepFailedError(msg)
    return records
