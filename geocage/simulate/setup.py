"""What every seeded run of a scenario shares: :class:`SimulationSetup`.

It lives below the run loop (:mod:`geocage.simulate.run`), the results
(:mod:`geocage.simulate.results`) and :mod:`geocage.simulate.simulation`,
which builds it, so that all three can name it and the imports go one way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

import geocage.simulate.kernels as sk
from geocage.cage.cut import Cage
from geocage.config import ScenarioConfig
from geocage.model import CagePhase, Scenario

__all__ = ["SimulationSetup"]


@dataclass(frozen=True, slots=True, eq=False)
class SimulationSetup:
    """What every seed of a scenario shares: the terrain, the first plan and the time grid.

    Attributes
    ----------
    scenario : geocage.model.Scenario
    first : CagePhase or None
        The smallest reachable containing cage at the first sighting (or the
        best unreachable one, ``reachable`` False; None if none exists).
    first_cage : geocage.cage.cut.Cage or None
        Its min cut (inside region), for the guarantee checks.
    trace, why :
        The planner's search trace and stop reason.
    arrival_s : ndarray
        Entity arrival lower bound from the first sighting (s).
    times_s : ndarray
        Step times, seconds after the first sighting (the scheduled sightings included).
    scheduled : tuple of (float, int)
        (time s, config index) of every later sighting within the duration.
    """

    config: ScenarioConfig
    scenario: Scenario
    first: CagePhase | None
    first_cage: Cage | None
    trace: list[dict[str, Any]]
    why: str
    arrival_s: np.ndarray
    water: sk.WaterMap
    times_s: np.ndarray
    scheduled: tuple[tuple[float, int], ...]
    fields: dict[Any, np.ndarray] = field(default_factory=dict)
