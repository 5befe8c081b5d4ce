"""The sweep's journal: one JSON line per finished candidate, appended as results arrive.

The journal is what makes a sweep resumable and its partial results
consistent. Its first line names the sweep (a checksum of the config, the
inputs and the candidates); each further line is one candidate's record. A
line is written whole and flushed, so a killed or interrupted run leaves at
most a torn last line, which is ignored on reading (that candidate is simply
planned again). A candidate id appears once: the engine writes only records
of ids not yet in the journal.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

from geocage.errors import InputError

__all__ = ["JOURNAL_NAME", "Journal", "read_journal"]

logger = logging.getLogger(__name__)

JOURNAL_NAME = "sweep-journal.jsonl"
_FORMAT = "geocage-sweep-journal/1"


def _clean(record: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe copy: non-finite floats become None (JSON has no NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in record.items()}


def read_journal(path: Path) -> tuple[str | None, dict[int, dict[str, Any]]]:
    """(checksum, {candidate id: record}) of a journal; (None, {}) if there is none.

    Raises
    ------
    InputError
        The file exists but is not a sweep journal.
    """
    path = Path(path)
    if not path.exists():
        return None, {}
    records: dict[int, dict[str, Any]] = {}
    with path.open(encoding="utf-8") as fh:
        head = fh.readline()
        try:
            header = json.loads(head)
            checksum = str(header["checksum"]) if header.get("format") == _FORMAT else None
        except (ValueError, KeyError, TypeError, AttributeError):
            checksum = None
        if checksum is None:
            msg = f"{path} is not a geocage sweep journal; remove it or give another --out"
            raise InputError(msg)
        for number, line in enumerate(fh, start=2):
            try:
                record = json.loads(line)
                records.setdefault(int(record["id"]), record)
            except (ValueError, KeyError, TypeError):
                logger.warning(
                    "%s line %d is torn (an interrupted write); it will be planned again", path, number
                )
    return checksum, records


class Journal:
    """Append-only journal of one sweep (see the module notes); a context manager."""

    def __init__(self, path: Path, checksum: str, done: set[int]) -> None:
        self.path = Path(path)
        new = not self.path.exists()
        self._fh = self.path.open("a", encoding="utf-8")
        if new:
            self._write_line({"format": _FORMAT, "checksum": checksum})
        elif self.path.stat().st_size and not self._ends_with_newline():
            self._fh.write("\n")  # close a torn last line; reading skips it
        self.done = set(done)

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def _write_line(self, obj: dict[str, Any]) -> None:
        self._fh.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, record: dict[str, Any]) -> bool:
        """Write a candidate's record unless its id is already journalled; True if written."""
        cid = int(record["id"])
        if cid in self.done:
            return False
        self._write_line(_clean(record))
        self.done.add(cid)
        return True

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
