"""The ``geocage`` command line: thin commands over the stages."""

from __future__ import annotations

from geocage.cli.main import (
    cli,
    main,
)
from geocage.cli.sphere import (
    convergence_figure,
    format_table1,
    radius_figure,
    sphere,
    table1,
)

__all__ = [
    "cli",
    "convergence_figure",
    "format_table1",
    "main",
    "radius_figure",
    "sphere",
    "table1",
]
