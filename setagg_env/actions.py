"""Action parameterizations: what a policy's action means (the ``action=`` env option).

An :class:`ActionMap` turns each agent's policy output ``a (E, n, m)`` into a *proposed* torque
``(E, n, m)``, unclipped; the env's action pipeline (``batch.BatchCore.step``) then applies the
safety filter (if any), clips to the torque box ``[-tau_max, tau_max]^m`` (flagging proposals
outside it in ``info["clipped"]``) and holds the result for ``dt``.

Every map is decentralized: agent i's torque uses only its own data and its neighbours' (the
same quantities as its observation), so a map computed from the full state equals the map
computed from agent i's observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ActionContext:
    """What a map may read at the start of a control period (arrays of the core, not copies)."""

    q: np.ndarray  # (E, n, m)
    qd: np.ndarray  # (E, n, m)
    offset: np.ndarray  # (E, n, m): q_i − P_Xi(q_i), sets moved by each env's shift
    A: np.ndarray  # (E, n, n): current adjacency
    model: Any  # the agents' LagrangianModel (M(q), Cqd(q, qd))
    tau_max: float


class ActionMap:
    """Base class: ``low``/``high`` bound one agent's action (m,); :meth:`torque` proposes τ."""

    name = "action"
    #: whether ``torque`` is ``tau_max * a`` (the compiled fast path applies it itself)
    is_torque = False

    def bounds(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        return -np.ones(m, dtype=np.float32), np.ones(m, dtype=np.float32)

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        raise NotImplementedError


class TorqueMap(ActionMap):
    """``"torque"`` (the default): ``τ = τ_max · a``."""

    name = "torque"
    is_torque = True

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        return ctx.tau_max * a


def make_action_map(spec: Any, scenario: Any = None) -> ActionMap:
    """The map for the ``action=`` option: a name, a ``{"type": name, ...}`` dict or a map."""
    if isinstance(spec, ActionMap):
        return spec
    if (
        spec is None
        or spec == "torque"
        or (isinstance(spec, dict) and spec.get("type") == "torque")
    ):
        if isinstance(spec, dict) and set(spec) - {"type"}:
            raise ValueError(
                f"action: 'torque' takes no parameters, got {sorted(set(spec) - {'type'})}"
            )
        return TorqueMap()
    raise ValueError(f"action must be 'torque' (or a dict with type 'torque'), got {spec!r}")


__all__ = ["ActionContext", "ActionMap", "TorqueMap", "make_action_map"]
