"""The containing cage: the wall-area grid graph, its minimum cut and the cage lines."""

from __future__ import annotations

from geocage.cage.cut import (
    Cage,
    GraphCut,
    measure_wall,
    min_cut,
    solve_cage,
    trace_cage,
)
from geocage.cage.grid import (
    NEIGHBOURHOODS,
    GridGraph,
    build_grid_graph,
    family_lengths_m,
    iter_grid_edges,
    sink_mask,
    to_networkx,
)

__all__ = [
    "NEIGHBOURHOODS",
    "Cage",
    "GraphCut",
    "GridGraph",
    "build_grid_graph",
    "family_lengths_m",
    "iter_grid_edges",
    "measure_wall",
    "min_cut",
    "sink_mask",
    "solve_cage",
    "to_networkx",
    "trace_cage",
]
