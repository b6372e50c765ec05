"""Scenarios: the paper's experiments and scenario files (``scenario``), randomized episodes
(``generator``). The scenario API is re-exported here."""

from .scenario import (
    PAPER_SCENARIOS,
    Scenario,
    list_scenarios,
    load_scenario,
    make_scenario,
    register_scenario,
    scenario_from_dict,
)

__all__ = [
    "PAPER_SCENARIOS",
    "Scenario",
    "list_scenarios",
    "load_scenario",
    "make_scenario",
    "register_scenario",
    "scenario_from_dict",
]
