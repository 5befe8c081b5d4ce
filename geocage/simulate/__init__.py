"""Time-stepped cage-and-capture runs with a moving entity."""

from __future__ import annotations

from geocage.simulate.simulation import (
    EVENTS,
    MAX_WRITTEN_STEPS,
    OUTCOMES,
    REPLAN_COOLDOWN_S,
    SimulationResult,
    SimulationSetup,
    check_output_free,
    prepare_simulation,
    run_simulation,
    simulate_prepared,
    thin_steps,
    write_simulation,
)

__all__ = [
    "EVENTS",
    "MAX_WRITTEN_STEPS",
    "OUTCOMES",
    "REPLAN_COOLDOWN_S",
    "SimulationResult",
    "SimulationSetup",
    "check_output_free",
    "prepare_simulation",
    "run_simulation",
    "simulate_prepared",
    "thin_steps",
    "write_simulation",
]
