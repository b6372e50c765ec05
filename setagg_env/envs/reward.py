"""The reward component: per-agent reward terms and metrics, numpy or compiled
(``_fast_env.reward``; the formulas are ``_fast_env.reward_terms``, one implementation)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .. import sets as st
from .._validate import positive
from ..kernels import env_step as fe
from ..model import control as ctl
from ..model import metrics as mt

__all__ = ["Reward", "RewardWeights", "Termination", "fast_x0"]

TERM_NAMES = ("r_x0", "r_x0_log", "r_own", "r_nbr", "r_effort", "r_collision", "r_success")


@dataclass(frozen=True)
class RewardWeights:
    """Per-agent reward (README "Reward"): ``r_i = −dt·(x0·‖q_i‖_X0 + x0_log·log(1 + ‖q_i‖_X0/(ε/5)) + own·‖q_i‖_Xi +
    nbr·mean_j∈N_i ‖q_i − q_j‖ + effort·‖a_i‖² + collision·#{j: ‖q_i − q_j‖ < r}) + dt·success·1[done_i]``,
    then mixed ``(1 − global_mix)·r_i + global_mix·mean_j r_j``."""

    x0: float = 1.0
    x0_log: float = 0.0
    own: float = 0.0
    nbr: float = 0.5
    effort: float = 0.01
    collision: float = 10.0
    success: float = 0.0
    global_mix: float = 0.0
    #: on the step a state diverges (leaves ``state_bound`` or goes non-finite; the episode
    #: terminates), every agent of that env pays ``diverged·dt`` per control period left
    #: (``max_cycles − steps``): the rest of the episode at this rate, so with a weight above the
    #: largest per-period cost, ending an episode by diverging is never an escape from a
    #: negative return. ``0`` (default): no penalty.
    diverged: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(f"reward.{f.name}", getattr(self, f.name), strict=False)
        if self.global_mix > 1:
            raise ValueError(f"reward.global_mix must be in [0, 1], got {self.global_mix}")


class Reward:
    """Reward terms and metrics per agent ``(E, n)`` (:class:`RewardWeights`): distance to X₀
    (``x0``, :func:`fast_x0`'s polygon where it has one), to the own set, neighbour spread,
    effort of the applied torque, collisions within ``r`` (swept over the step), success
    within ``eps`` (and pair spread below ``eps`` when ``needs_spread``)."""

    def __init__(
        self,
        weights: RewardWeights,
        *,
        x0: Any,
        r: float | None,
        eps: float,
        dt: float,
        needs_spread: bool,
        compiled: bool,
    ) -> None:
        self.weights = weights
        self.x0 = x0
        self.x0_rings = fe.polygon_rings(x0.vertices) if isinstance(x0, st.ConvexPolygon) else None
        self.r, self.eps, self.dt = r, eps, dt
        self.needs_spread = needs_spread
        self.compiled = compiled
        self._wv: tuple[Any, np.ndarray] = (None, np.empty(0))  # (weights, as an array)

    def dist_to_x0(self, q: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """``‖q_i‖_X0`` per agent (X₀ moved by ``shift``), compiled where X₀ is a polygon."""
        if self.x0_rings is None:
            return mt.dist_to_x0(q, self.x0, shift)
        x = q if shift is None else q - shift
        if not self.compiled:
            return fe.polygon_distance_np(x, self.x0_rings)
        out = np.empty(x.shape[:-1])
        fe.polygon_distance(np.ascontiguousarray(x).reshape(-1, 2), *self.x0_rings, out.reshape(-1))
        return out

    def at_target(self, d0: np.ndarray, spread: np.ndarray | None) -> np.ndarray:
        """``‖q_i‖_X0 < ε`` and (without collision avoidance, :attr:`needs_spread`) pair spread
        ``< ε`` (``spread`` may be ``None`` where it does not count)."""
        ok = d0 < self.eps
        return ok & (spread < self.eps) if self.needs_spread else ok

    def consts(self) -> tuple[np.ndarray, float, float]:
        """The kernel's constants: weights as an array (cached per frozen
        :class:`RewardWeights`), ``ε/5``, and ``r`` (``-1``: no pair counts as a collision)."""
        w = self.weights
        if self._wv[0] is not w:
            wv = np.array([w.x0, w.x0_log, w.own, w.nbr, w.effort, w.collision, w.success])
            self._wv = (w, wv)
        return self._wv[1], 0.2 * self.eps, -1.0 if self.r is None else float(self.r)

    @staticmethod
    def buffers(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Output buffers of the kernel: 12 rows, collision counts, success flags."""
        return np.empty((12,) + shape), np.empty(shape, np.int64), np.empty(shape, bool)

    def __call__(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        off: np.ndarray,
        u: np.ndarray,
        A: np.ndarray,
        min_d_env: np.ndarray,
        shift: np.ndarray | None = None,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(reward, info)`` at the state after the step: ``off`` its set offsets, ``u`` the
        applied torque over τ_max, ``A`` the step's adjacency, ``min_d_env`` the swept pair
        distance per agent ``(E, n)`` or per env ``(E,)``."""
        d0 = self.dist_to_x0(q, shift)
        wv, eps5, r_ = self.consts()
        if self.compiled:
            buf, n_col, success = self.buffers(q.shape[:-1])
            fe.reward(
                q, qd, off, u, A, d0, r_, self.eps, self.needs_spread, self.dt, eps5, wv,
                buf, n_col, success,
            )  # fmt: skip
            return self.info(buf, n_col, success, min_d_env)
        own = np.sqrt(np.einsum("...m,...m->...", off, off))
        rel = ctl.pair_offsets(q)
        dist = np.sqrt(np.einsum("eijm,eijm->eij", rel, rel))
        mask = A > 0
        deg = mask.sum(-1)
        nbr = np.where(deg > 0, (dist * mask).sum(-1) / np.maximum(deg, 1), 0.0)
        dist_off = np.where(np.eye(q.shape[-2], dtype=bool), np.inf, dist)
        min_pair_i = dist_off.min(-1)
        n_col = (dist_off < self.r).sum(-1) if self.r is not None else np.zeros_like(deg)
        effort = np.einsum("...m,...m->...", u, u)
        success = self.at_target(d0, dist.max(-1))
        *terms, rew = fe.reward_terms(d0, own, nbr, effort, n_col, success, self.dt, eps5, wv)
        rows = (*terms, rew, d0, own, min_pair_i, mt.speeds(qd))
        return self.info(rows, n_col, success, min_d_env)

    def divergence(self, diverged: np.ndarray, remaining: np.ndarray, n: int) -> np.ndarray:
        """``r_diverged`` ``(E, n)``: ``−diverged·dt·remaining`` for every agent of the envs that
        diverged this step (:class:`RewardWeights`), 0 elsewhere."""
        pen = np.zeros((diverged.shape[0], n))  # fresh each step, as every info array
        w = self.weights.diverged
        if w and diverged.any():
            pen[diverged] = (-w * self.dt * np.maximum(remaining[diverged], 0))[:, None]
        return pen

    def info(self, rows, n_col, success, min_d_env) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(reward, info)`` from the per-agent rows (the seven terms, the reward before
        ``global_mix``, d0, own-set distance, nearest other agent, speed: ``fe.reward``'s
        layout) and the collision count."""
        rows = list(rows)  # of a (12, E, n) buffer: 12 views at once
        terms, rew, d0, own, min_pair_i, speed = rows[:7], rows[7], *rows[8:]
        w = self.weights
        swept = np.asarray(min_d_env, dtype=np.float64)
        if self.r is not None:
            if swept.ndim == 1:  # per env: flag the agents that end near another one
                collided = (n_col > 0) | ((swept < self.r)[:, None] & (min_pair_i < 2 * self.r))
                swept = min_pair_i  # the info field is per agent
            else:  # per agent: a pair that passed through each other within the step
                collided = (n_col > 0) | (swept < self.r)
        else:
            collided = np.zeros(n_col.shape, dtype=bool)
            swept = min_pair_i
        if w.global_mix > 0:
            rew = (1 - w.global_mix) * rew + w.global_mix * rew.mean(-1, keepdims=True)
        info = dict(zip(TERM_NAMES, terms))
        info["dist_to_x0"] = d0
        info["dist_to_own_set"] = own
        info["min_pair_dist"] = min_pair_i
        info["swept_min_pair_dist"] = swept
        info["collided"] = collided
        info["at_target"] = success
        info["speed"] = speed
        return rew, info


@dataclass(frozen=True, slots=True)
class Termination:
    """Episode end: termination on divergence (and on a collision with
    ``terminate_on_collision``), truncation after ``max_cycles`` control periods."""

    terminate_on_collision: bool
    max_cycles: int

    def __call__(
        self, diverged: np.ndarray, collided: np.ndarray, steps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.terminate_on_collision:
            terminated = diverged | collided.any(-1)
        else:
            terminated = diverged.copy()  # not the info array
        truncated = (steps >= self.max_cycles) & ~terminated
        return terminated, truncated


def fast_x0(x0: Any, num: int = 360) -> Any:
    """X_0 for per-step metrics: in 2-D a ``ConvexPolygon`` of ``num`` vertices on its exact
    boundary (an inscribed polygon, within ``R(1 − cos(π/num))`` of X_0 for curved sides —
    1.2e-4 for the paper's disks) whose projection is exact and vectorized, instead of Dykstra at
    every step; closed-form intersections (boxes) and other dimensions are kept as they are."""
    parts = getattr(x0, "_parts", None)
    if x0.dim != 2 or (parts is not None and len(parts) == 1):
        return x0
    from ..sets import ConvexPolygon

    try:
        return ConvexPolygon(x0.outline(num=num)[:-1])
    except ValueError:
        return x0
