"""The ``geocage`` command line: thin commands over the stages."""

from __future__ import annotations

import importlib
from typing import Any

from geocage.cli.main import (
    cli,
    main,
)

_SPHERE_NAMES = ("convergence_figure", "format_table1", "radius_figure", "sphere", "table1")

__all__ = [
    "cli",
    "convergence_figure",
    "format_table1",
    "main",
    "radius_figure",
    "sphere",
    "table1",
]


def bind_sphere_names() -> None:
    """Import :mod:`geocage.cli.sphere` and bind its commands and figures here.

    Importing the submodule binds the name ``sphere`` of this package to the module;
    the command of that name must win, as with an eager import.
    """
    # by module name, not `import geocage.cli.sphere as ...`: that reads this package's attribute
    # `sphere`, which is the command once bound
    sphere_module = importlib.import_module("geocage.cli.sphere")

    for name in _SPHERE_NAMES:
        globals()[name] = getattr(sphere_module, name)


def __getattr__(name: str) -> Any:
    """The sphere commands and figures, imported on first use (they load the capture stage)."""
    if name in _SPHERE_NAMES:
        bind_sphere_names()
        return globals()[name]
    msg = f"module {__name__!r} has no attribute {name!r}"
    raise AttributeError(msg)
