"""Worker set-up for a sweep: keep freed memory in the process so numpy does not fault it in again.

Dask's nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``) so that workers hand memory back to
the system quickly. Setting that variable switches off glibc's dynamic mmap
threshold: every temporary over 128 kB is then a fresh ``mmap`` whose pages
fault in on first touch and go back on ``free``. A candidate's search makes
thousands of raster-sized temporaries (cut windows, masks), so numpy ran about
6x slower in a worker than in the client (a 600 x 1000 float add: 2.0 ms
against 0.33 ms) and one worker took twice a candidate's CPU time.

:class:`KeepFreedMemory` sets glibc's thresholds back to what its own dynamic
rule grows to (mmap above 32 MB; trim when 256 MB are free at the top of the
heap) on every worker that joins, a remote cluster's too, and again on a
worker the nanny restarts. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

from distributed import WorkerPlugin

__all__ = ["KeepFreedMemory", "freed_memory_kept", "keep_freed_memory"]

logger = logging.getLogger(__name__)

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit systems
TRIM_THRESHOLD_BYTES = 256 << 20

_kept = False  # this process's thresholds are set


def keep_freed_memory() -> bool:
    """Set this process's glibc malloc thresholds (see the module notes); False where there is no glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    global _kept
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    _kept = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1 and ok
    return _kept


def freed_memory_kept() -> bool:
    """True once :func:`keep_freed_memory` has set this process's thresholds."""
    return _kept


class KeepFreedMemory(WorkerPlugin):
    """Run :func:`keep_freed_memory` on every worker of the sweep's cluster as it starts."""

    name = "geocage-keep-freed-memory"

    def setup(self, worker) -> None:
        if not keep_freed_memory():
            logger.debug("no glibc mallopt on this worker: malloc left as it is")
