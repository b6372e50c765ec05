"""Action parameterizations: what a policy's action means (the ``action=`` env option).

An :class:`ActionMap` turns each agent's policy output ``a (E, n, m)`` into a *proposed* torque
``(E, n, m)``, unclipped; the env's action pipeline (``batch.BatchCore.step``) then applies the
safety filter (if any), brings it into the torque box ``[-tau_max, tau_max]^m`` (the
``saturation`` option: per-joint clip, or per-agent scaling; flagging proposals outside it in
``info["clipped"]``) and holds the result for ``dt``.

Every map is decentralized: agent i's torque uses only its own data and its neighbours' (the
same quantities as its observation), so a map computed from the full state equals the map
computed from agent i's observation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..kernels import env_step as fe
from ..model import control as ctl
from ..model.dynamics import TwoLinkArm


@dataclass(frozen=True)
class ActionContext:
    """What a map may read at the start of a control period (arrays of the core, not copies)."""

    q: np.ndarray  # (E, n, m)
    qd: np.ndarray  # (E, n, m)
    offset: np.ndarray  # (E, n, m): q_i − P_Xi(q_i), sets moved by each env's shift
    A: np.ndarray  # (E, n, n): current adjacency
    model: Any  # the agents' LagrangianModel (M(q), Cqd(q, qd))
    tau_max: float
    compiled: bool = False  # the env's numba backend: maps may take their compiled paths


class ActionMap:
    """Base class: ``low``/``high`` bound one agent's action (m,); :meth:`torque` proposes τ."""

    name = "action"
    #: whether ``torque`` is ``tau_max * a`` (the compiled fast path applies it itself)
    is_torque = False

    def bounds(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        return -np.ones(m, dtype=np.float32), np.ones(m, dtype=np.float32)

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """The ``action=`` option that rebuilds this map."""
        return {"type": self.name}


class TorqueMap(ActionMap):
    """``"torque"`` (the default): ``τ = τ_max · a``."""

    name = "torque"
    is_torque = True

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        return ctx.tau_max * a


class _LawMap(ActionMap):
    """Shared by the maps built on an analytic law: the law's torque from a context. With a
    :class:`~setagg_env.model.control.GainSchedule` the base gains are per agent (far gains
    while its own error exceeds the threshold), so ``a = 0`` is the scheduled law."""

    law: ctl.Law
    schedule: ctl.GainSchedule | None = None

    def base_gains(self, ctx: ActionContext) -> tuple[Any, Any]:
        """``(k, g)``: the map's base gains, scalars, or ``(E, n, 1)`` under a schedule."""
        if self.schedule is None:
            return self.k, self.position_gain
        # the error from the full state equals agent i's from its own slots (same function)
        e = ctl.schedule_error(ctx.offset, ctl.pair_offsets(ctx.q), ctx.A > 0)
        return self.schedule.gains(e, self.k, self.position_gain)

    def law_torque(self, ctx: ActionContext, k: Any = None, position_gain: Any = None):
        """The base law's torque ``(E, n, m)`` with gains ``k``, ``position_gain`` (scalars or
        ``(E, n, 1)``; default the map's base gains)."""
        if k is None or position_gain is None:
            k0, g0 = self.base_gains(ctx)
            k = k0 if k is None else k
            position_gain = g0 if position_gain is None else position_gain
        # the law's terms (spec §4): each agent's use only its own and its neighbours' states
        terms = self.law.terms(ctx.q, ctx.qd, ctx.A, ctx.model)
        return self.law.from_terms_gains(k, position_gain, ctx.qd, ctx.offset, *terms)

    def _describe_schedule(self) -> dict[str, Any]:
        return {} if self.schedule is None else {"schedule": asdict(self.schedule)}


class GainsMap(_LawMap):
    """``"gains"``: each agent's action schedules its own gains of a base law (log-scaled around
    the law's own, so ``a = 0`` is the base law):

    ``k_i = k₀ · k_range^(a_i,0)``, ``g_i = g₀ · gain_range^(a_i,1)`` and
    ``τ_i = law(k_i, g_i)`` — for control1 ``−k_i q̇_i − g_i[(q_i − P_Xi(q_i)) + Σ_j a_ij (q_i − q_j)]``,
    for control2 ``C_i q̇_i − M_i[k_i q̇_i + g_i(…)]``, for control3 control1's minus its avoidance
    term. Action dimensions beyond the second (``m > 2``) are unused; with ``m = 1`` only ``k``.
    With ``schedule`` the base gains ``k₀, g₀`` are the schedule's per agent.
    """

    name = "gains"

    def __init__(
        self,
        law: ctl.Law,
        k: float | None = None,
        position_gain: float = 1.0,
        k_range: float = 3.0,
        gain_range: float = 4.0,
        schedule: ctl.GainSchedule | None = None,
    ) -> None:
        self.law = law
        self.k = float(law.k if k is None else k)
        self.position_gain = float(position_gain)
        self.k_range, self.gain_range = float(k_range), float(gain_range)
        self.schedule = schedule

    def gains(self, a: np.ndarray, k0: Any = None, g0: Any = None) -> tuple[np.ndarray, Any]:
        """``(k, g)`` per agent, each ``(E, n, 1)``, from actions ``(E, n, m)`` (clipped to
        [-1, 1]) around base gains ``k0``, ``g0`` (default the map's ``k``, ``position_gain``)."""
        k0 = self.k if k0 is None else k0
        g0 = self.position_gain if g0 is None else g0
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        k = k0 * self.k_range ** a[..., 0:1]
        g = g0 * self.gain_range ** a[..., 1:2] if a.shape[-1] > 1 else g0
        return k, g

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        if ctx.compiled and self._compiled_control2(ctx):
            out = np.empty_like(ctx.q)
            fe.gains_control2_arm(
                a, ctx.q, ctx.qd, ctx.offset, ctx.A, np.atleast_2d(ctx.model.theta),
                self.k, self.position_gain, self.k_range, self.gain_range, out,
            )  # fmt: skip
            return out
        k, g = self.gains(a, *self.base_gains(ctx))
        return self.law_torque(ctx, k, g)

    def _compiled_control2(self, ctx: ActionContext) -> bool:
        """control2 on the two-link arm without a schedule: one compiled pass
        (:func:`~setagg_env.kernels.env_step.gains_control2_arm`, the numpy path to rounding)."""
        return (
            self.schedule is None
            and type(self.law) is ctl.ModelBased
            and isinstance(ctx.model, TwoLinkArm)
        )

    def describe(self) -> dict[str, Any]:
        return {
            "type": "gains",
            "law": self.law.to_dict(),
            "k": self.k,
            "position_gain": self.position_gain,
            "k_range": self.k_range,
            "gain_range": self.gain_range,
            **self._describe_schedule(),
        }


class ResidualMap(_LawMap):
    """``"residual"``: the base law's torque plus a bounded correction,
    ``τ_i = τ_law,i + scale · τ_max · a_i`` (``a = 0`` is the law)."""

    name = "residual"

    def __init__(
        self,
        law: ctl.Law,
        k: float | None = None,
        position_gain: float = 1.0,
        scale: float = 1.0,
        schedule: ctl.GainSchedule | None = None,
    ) -> None:
        self.law = law
        self.k = float(law.k if k is None else k)
        self.position_gain = float(position_gain)
        self.scale = float(scale)
        self.schedule = schedule

    def torque(self, a: np.ndarray, ctx: ActionContext) -> np.ndarray:
        return self.law_torque(ctx) + (self.scale * ctx.tau_max) * np.asarray(a, dtype=np.float64)

    def describe(self) -> dict[str, Any]:
        return {
            "type": "residual",
            "law": self.law.to_dict(),
            "k": self.k,
            "position_gain": self.position_gain,
            "scale": self.scale,
            **self._describe_schedule(),
        }


ACTION_MAPS = {"torque": TorqueMap, "gains": GainsMap, "residual": ResidualMap}
_KEYS = {
    "torque": {"type"},
    "gains": {"type", "law", "k", "position_gain", "k_range", "gain_range", "schedule"},
    "residual": {"type", "law", "k", "position_gain", "scale", "schedule"},
}
_SCHEDULE_KEYS = {"far_k", "far_gain", "threshold"}


def _schedule(spec: Any) -> ctl.GainSchedule | None:
    """``action.schedule``: ``{far_k, far_gain, threshold}`` (all three), or None."""
    if spec is None:
        return None
    if isinstance(spec, ctl.GainSchedule):
        return spec
    if not isinstance(spec, dict) or set(spec) != _SCHEDULE_KEYS:
        raise ValueError(
            f"action.schedule must be a dict with exactly the keys {sorted(_SCHEDULE_KEYS)}, "
            f"got {spec!r}"
        )
    return ctl.GainSchedule(**{key: _number(f"schedule.{key}", v, 0.0) for key, v in spec.items()})


def _base_law(spec: Any, scenario: Any) -> ctl.Law:
    """``action.law``: a name, a ``{"type": ..., gains}`` dict or a law; default the scenario's.
    A bare name equal to the scenario's law keeps the scenario's gains (e.g. control3's R, r)."""
    sc_law = getattr(scenario, "law", None)
    if spec is None:
        if sc_law is None:
            raise ValueError(
                "action.law: the scenario has no law; name one (control1, control2, control3)"
            )
        return sc_law
    if isinstance(spec, ctl.Law):
        return spec
    if isinstance(spec, str) and sc_law is not None and spec == sc_law.name:
        return sc_law
    if isinstance(spec, str) and spec == "control3" and sc_law is None:
        raise ValueError("action.law: control3 needs R and r: give {type: control3, R: .., r: ..}")
    try:
        return ctl.law_from_dict(spec)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action.law: {exc} (one of {list(ctl.LAWS)})") from None


def _number(name: str, v: Any, lower: float, strict: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ValueError(f"action.{name} must be a number, got {v!r}")
    x = float(v)
    if not np.isfinite(x) or (x <= lower if strict else x < lower):
        rel = ">" if strict else ">="
        raise ValueError(f"action.{name} must be finite and {rel} {lower:g}, got {v!r}")
    return x


def make_action_map(spec: Any, scenario: Any = None) -> ActionMap:
    """The map for the ``action=`` option: a name (``"torque"``, ``"gains"``, ``"residual"``), a
    ``{"type": name, ...}`` dict (``law``, ``k``, ``position_gain``, ``schedule`` (a
    :class:`~setagg_env.model.control.GainSchedule` dict: the base law's gains per agent);
    ``k_range``, ``gain_range`` for gains; ``scale`` for residual) or an :class:`ActionMap`.
    ``scenario`` gives the default base law (its ``.law``)."""
    if isinstance(spec, ActionMap):
        return spec
    if spec is None:
        return TorqueMap()
    if isinstance(spec, str):
        spec = {"type": spec}
    if not isinstance(spec, dict):
        raise ValueError(
            f"action must be one of {list(ACTION_MAPS)} or a dict with 'type', got {spec!r}"
        )
    kind = spec.get("type")
    if kind is None and spec:
        raise ValueError(
            f"action {spec!r} has no 'type': an action option replaces the whole action (a "
            "dotted --option action.KEY=V is not merged with the config's), so give all of it, "
            'e.g. --option "action={type: gains, law: control2, k: 2.0, position_gain: 2.0, '
            'gain_range: 8.0}"'
        )
    if kind not in ACTION_MAPS:
        raise ValueError(f"action.type must be one of {list(ACTION_MAPS)}, got {kind!r}")
    unknown = sorted(set(spec) - _KEYS[kind])
    if unknown:
        raise ValueError(
            f"action: unknown key(s) {unknown} for {kind!r}; valid keys are {sorted(_KEYS[kind])}"
        )
    if kind == "torque":
        return TorqueMap()
    kw: dict[str, Any] = {"schedule": _schedule(spec.get("schedule"))}
    if spec.get("k") is not None:
        kw["k"] = _number("k", spec["k"], 0.0)
    if "position_gain" in spec:
        kw["position_gain"] = _number("position_gain", spec["position_gain"], 0.0)
    if kind == "gains":
        for key in ("k_range", "gain_range"):
            if key in spec:
                kw[key] = _number(key, spec[key], 1.0, strict=False)
        return GainsMap(_base_law(spec.get("law"), scenario), **kw)
    if "scale" in spec:
        kw["scale"] = _number("scale", spec["scale"], 0.0)
    return ResidualMap(_base_law(spec.get("law"), scenario), **kw)


__all__ = [
    "ACTION_MAPS",
    "ActionContext",
    "ActionMap",
    "GainsMap",
    "ResidualMap",
    "TorqueMap",
    "make_action_map",
]
