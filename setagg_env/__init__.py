"""setagg_env: cooperative set aggregation of multiple Lagrangian systems.

The paper's system (dynamics, local sets, graphs, control1/2/3) as a batched library,
its experiments as scenarios, and multi-agent environments (PettingZoo, Gymnasium) around it.
"""

from __future__ import annotations

from . import graphs, scenarios, sets
from .envs.env import env, parallel_env, raw_env
from .envs.gym_env import register as _register_gym
from .model import control, dynamics, metrics
from .scenarios.scenario import (
    Scenario,
    list_scenarios,
    load_scenario,
    make_scenario,
    register_scenario,
)
from .simulation.sim import Rollout, simulate

_register_gym()

__version__ = "0.1.0"

__all__ = [
    "Rollout",
    "Scenario",
    "control",
    "dynamics",
    "env",
    "graphs",
    "list_scenarios",
    "load_scenario",
    "make_scenario",
    "metrics",
    "parallel_env",
    "raw_env",
    "register_scenario",
    "scenarios",
    "sets",
    "simulate",
]
