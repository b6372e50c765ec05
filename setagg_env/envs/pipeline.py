"""The env's action pipeline: policy output → action map → safety filter → clip → held torque.

One component, one contract for every shell (ParallelEnv, AEC, Gymnasium env and VectorEnv,
SB3 VecEnv, RLlib):

1. :func:`check_action` validates the policy output once (numeric, not boolean, the exact shape,
   finite) — the only action validation of the project;
2. the :class:`~setagg_env.envs.actions.ActionMap` (``action=`` option) proposes a torque;
3. the proposal is brought into the torque box ``[-τ_max, τ_max]^m`` (:func:`saturate`: each
   joint clipped, or with ``saturation="scale"`` each agent's torque scaled down, its direction
   kept); ``info["clipped"]`` flags a proposal outside the box (before any correction, whoever
   proposed it: the expert hands its raw torque to the env);
4. the safety filter (``safety_filter=`` option, :mod:`setagg_env.envs.safety`) corrects the saturated
   proposal; ``info["filter_active"]``, ``info["filter_correction"]`` (‖Δτ‖/τ_max) and
   ``info["filter_infeasible"]`` report it;
5. the result, inside the box, is the applied torque ``info["tau"]``, held for ``dt``; the
   reward's effort term reads ``tau / τ_max``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .actions import ActionContext, ActionMap

__all__ = [
    "SATURATIONS",
    "ActionPipeline",
    "Applied",
    "check_action",
    "check_saturation",
    "saturate",
]

#: the ``saturation`` option's values (:func:`saturate`)
SATURATIONS = ("clip", "scale")


def check_action(
    action: Any, shape: tuple[int, ...], name: str = "action", rows: str = "(env, agent)"
) -> np.ndarray:
    """``action`` as float64 of exactly ``shape`` (envs, agents, dim); ``ValueError`` naming
    ``name`` for non-numeric or boolean dtypes, another shape (nothing is reshaped) or
    non-finite entries (with the first indices of the leading axes, named by ``rows``)."""
    raw = action if isinstance(action, np.ndarray) else np.asarray(action)
    if raw.dtype.kind not in "iuf":
        what = "boolean" if raw.dtype.kind == "b" else f"dtype {raw.dtype}"
        raise ValueError(
            f"{name} must be a numeric (int or float) array of shape {shape}, got {what}"
        )
    if raw.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (envs, agents, dim), got {raw.shape}")
    a = raw if raw.dtype == np.float64 else raw.astype(np.float64)  # read, never written
    if not np.isfinite(a).all():
        finite = np.isfinite(a).all(-1)
        idx = np.argwhere(~finite)[:8]
        bad = [int(ij[0]) if len(ij) == 1 else tuple(int(x) for x in ij) for ij in idx]
        raise ValueError(f"{name} must be finite; non-finite at {rows} {bad}")
    return a


def check_saturation(mode: Any) -> str:
    """The ``saturation`` option, or a ``ValueError`` naming it and its values."""
    if mode not in SATURATIONS:
        raise ValueError(
            f"saturation must be one of {list(SATURATIONS)} (per-joint clipping, or each "
            f"agent's torque scaled into the box), got {mode!r}"
        )
    return mode


def saturate(tau: np.ndarray, tau_max: float, mode: str = "clip") -> np.ndarray:
    """``tau (..., m)`` brought into ``[-tau_max, tau_max]^m``: ``"clip"`` clips each joint;
    ``"scale"`` multiplies each agent's torque by ``min(1, tau_max / max_d |tau_d|)``, so a
    saturated torque keeps the law's direction (per-joint clipping turns it, which can make a
    high-gain control2 run away: docs/learning/switching.md "Saturation")."""
    if mode == "clip":
        return np.clip(tau, -tau_max, tau_max)
    peak = np.max(np.abs(tau), axis=-1, keepdims=True)
    return tau * (tau_max / np.maximum(peak, tau_max))


@dataclass(slots=True)
class Applied:
    """The pipeline's output for one control period."""

    tau: np.ndarray  # (E, n, m) applied torque, inside the box
    effort_action: np.ndarray  # (E, n, m) tau / tau_max, what the reward's effort term reads
    info: dict[str, np.ndarray]  # clipped (E, n), tau, and the filter's fields when it is on


class ActionPipeline:
    """Policy output → :class:`ActionMap` → saturation (flagged) → safety filter → applied torque."""

    def __init__(
        self,
        action_map: ActionMap,
        tau_max: float,
        safety_filter: Any = None,
        compiled: Any = None,
        saturation: str = "clip",
    ) -> None:
        self.action_map = action_map
        self.tau_max = float(tau_max)
        self.safety_filter = safety_filter
        self.saturation = check_saturation(saturation)
        # ``_fast_env.clip_action`` (the torque map's compiled path, per-joint clipping) or None
        self._clip = compiled if saturation == "clip" else None

    def __call__(
        self, a: np.ndarray, q: np.ndarray, qd: np.ndarray, context: Callable[[], ActionContext]
    ) -> Applied:
        """``a``: validated ``(E, n, m)`` policy output at the state ``q, qd``; ``context()``
        builds what a map reads (called only for maps other than the torque map)."""
        tm = self.tau_max
        shape = a.shape[:-1]
        if self.action_map.is_torque and self._clip is not None:
            u, tau = np.empty_like(a), np.empty_like(a)
            clipped = np.empty(shape, dtype=bool)
            self._clip(a, tm, u, tau, clipped)  # u = clip(a), tau = tau_max * u, flags
        else:
            prop = self.action_map.torque(a, context())
            if not np.isfinite(prop).all():
                raise ValueError(
                    f"action: the {self.action_map.name!r} map proposed a non-finite torque "
                    "(the state or the gains are out of range)"
                )
            clipped = np.any(np.abs(prop) > tm, axis=-1)
            tau = saturate(prop, tm, self.saturation)
            u = tau / tm
        info: dict[str, np.ndarray] = {"clipped": clipped}
        if self.safety_filter is not None:
            res = self.safety_filter(q, qd, tau)
            tau = np.clip(res.tau, -tm, tm)  # the filter's output is in the box; kept exact
            u = tau / tm
            info["filter_active"] = res.active
            info["filter_correction"] = res.correction
            info["filter_infeasible"] = res.infeasible
        info["tau"] = tau
        return Applied(tau, u, info)
