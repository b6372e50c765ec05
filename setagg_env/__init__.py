"""setagg_env: cooperative set aggregation of multiple Lagrangian systems.

The paper's system (dynamics, local sets, graphs, control1/2/3) as a batched library,
its experiments as scenarios, and multi-agent environments (PettingZoo, Gymnasium) around it.
"""

from __future__ import annotations

from . import control, dynamics, graphs, metrics, scenarios, sets
from .scenarios import Scenario, list_scenarios, load_scenario, make_scenario, register_scenario
from .sim import Rollout, simulate

__version__ = "0.1.0"

__all__ = [
    "Rollout",
    "Scenario",
    "control",
    "dynamics",
    "graphs",
    "list_scenarios",
    "load_scenario",
    "make_scenario",
    "metrics",
    "register_scenario",
    "scenarios",
    "sets",
    "simulate",
]
