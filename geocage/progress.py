"""Progress of the library's long loops, shown by whoever sets a hook (the CLI's tqdm bars).

The library never configures logging nor draws on the terminal: a long loop
(the simulation's time steps, a flood fill, a search) wraps itself in
:func:`progress` and calls the returned ``update`` once per unit of work.
Without a hook (the default, and every library user who sets none) this is a
no-op costing one function call. ``geocage`` (:mod:`geocage.cli.main`) sets
a hook that draws a tqdm bar on stderr, sharing the terminal with the log,
and none with ``-q`` or when stderr is not a terminal.

Example::

    from geocage.progress import progress

    with progress("simulation", total=steps, unit="step") as update:
        for i in range(steps):
            ...
            update(1, note=f"t={t:.0f} s")
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Protocol

__all__ = ["ProgressHook", "Update", "progress", "set_progress_hook"]


class Update(Protocol):
    """Report ``n`` more units done, with an optional short note (shown beside the bar)."""

    def __call__(self, n: int = 1, *, note: str | None = None) -> None: ...


ProgressHook = Callable[[str, "int | None", str], AbstractContextManager[Update]]
"""``hook(what, total, unit)``: a context manager yielding the :class:`Update` of one loop."""

_hook: ProgressHook | None = None


def set_progress_hook(hook: ProgressHook | None) -> ProgressHook | None:
    """Set the hook that shows progress (None: show nothing); returns the previous one."""
    global _hook
    previous, _hook = _hook, hook
    return previous


def _ignore(n: int = 1, *, note: str | None = None) -> None:
    return None


@contextlib.contextmanager
def progress(what: str, *, total: int | None = None, unit: str = "step") -> Iterator[Update]:
    """The :class:`Update` of one long loop: through the hook if one is set, else a no-op.

    Parameters
    ----------
    what : str
        What the loop does, as the bar's label ("simulation", "verify flood").
    total : int, optional
        How many units the loop will do, if known.
    unit : str
        The unit of work ("step", "run", "design time", "cell").
    """
    if _hook is None:
        yield _ignore
        return
    with _hook(what, total, unit) as update:
        yield update
