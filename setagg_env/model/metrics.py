"""Metrics of states and trajectories, batched: distance to X_0 and to the own set, pair
spread (consensus), smallest pair distance (safety), speeds, V(t), time to reach ε."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kernels import rk4 as _fast
from . import control as ctl
from .control import PAIR_SEARCH_MIN_N  # from this many agents on, pairs come from a k-d tree


def _pair_sq(q: np.ndarray) -> np.ndarray:
    rel = ctl.pair_offsets(q)
    return np.einsum("...ijm,...ijm->...ij", rel, rel)


def min_pair_distance(q: np.ndarray) -> np.ndarray:
    """Smallest ``‖q_i − q_j‖`` over pairs ``i ≠ j``: ``(..., n, m) -> (...)`` (``inf`` for n = 1).

    Small ``n``: all pairs (compiled by numba when installed, else numpy); from
    :data:`PAIR_SEARCH_MIN_N` agents on, each env's nearest pair from a k-d tree
    (:func:`min_pair_distance_tree`)."""
    q = np.asarray(q, dtype=np.float64)
    n = q.shape[-2]
    if n < 2:
        return np.full(q.shape[:-2], np.inf)
    if n >= PAIR_SEARCH_MIN_N:
        return min_pair_distance_tree(q)
    if _fast.ENABLED:
        return _fast.min_pair_distance(q.reshape((-1,) + q.shape[-2:])).reshape(q.shape[:-2])
    s = _pair_sq(q) + np.where(np.eye(n, dtype=bool), np.inf, 0.0)
    return np.sqrt(s.min(axis=(-1, -2)))


def closest_pair(q: np.ndarray) -> tuple[int, int, float]:
    """``(i, j, ‖q_i − q_j‖)`` of the closest pair of one configuration ``q (n, m)`` (``i < j``;
    ``(0, 0, inf)`` for n < 2): all pairs below :data:`PAIR_SEARCH_MIN_N` agents, a k-d tree
    (O(n log n) time, O(n) memory) from there on."""
    q = np.asarray(q, dtype=np.float64)
    n = q.shape[0]
    if n < 2:
        return 0, 0, float("inf")
    if n < PAIR_SEARCH_MIN_N:
        s = _pair_sq(q) + np.diag(np.full(n, np.inf))
        i, j = np.unravel_index(np.argmin(s), s.shape)
    else:
        from scipy.spatial import cKDTree

        dist, idx = cKDTree(q).query(q, k=2)
        i = int(np.argmin(dist[:, 1]))
        j = int(idx[i, 1])
    i, j = sorted((int(i), int(j)))
    return i, j, float(np.sqrt(np.sum((q[i] - q[j]) ** 2)))


def min_pair_distance_tree(q: np.ndarray) -> np.ndarray:
    """:func:`min_pair_distance` by a k-d tree per env (``O(n log n)``); the distance of the
    nearest pair is recomputed from ``q``, so it equals the all-pairs result."""
    from scipy.spatial import cKDTree

    q = np.asarray(q, dtype=np.float64)
    n, m = q.shape[-2:]
    flat = q.reshape((-1, n, m))
    out = np.empty(flat.shape[0])
    for e, x in enumerate(flat):  # envs: each an O(n log n) search (large n, small E)
        if not np.all(np.isfinite(x)):  # as the all-pairs path (its diagonal inf − inf)
            out[e] = np.nan
            continue
        _, nn = cKDTree(x).query(x, k=2)
        rel = x - x[nn[:, 1]]
        out[e] = np.sqrt(np.einsum("km,km->k", rel, rel).min())
    return out.reshape(q.shape[:-2])


def max_pair_distance(q: np.ndarray) -> np.ndarray:
    """Largest ``‖q_i − q_j‖`` (0 at consensus): ``(..., n, m) -> (...)``."""
    return np.sqrt(_pair_sq(q).max(axis=(-1, -2)))


def dist_to_sets(q: np.ndarray, sets: Any, shift: np.ndarray | None = None) -> np.ndarray:
    """``‖q_i‖_{X_i}`` per agent ``(..., n)``."""
    off = sets.offset(q if shift is None else q - shift)
    return np.sqrt(np.einsum("...m,...m->...", off, off))


def dist_to_x0(q: np.ndarray, x0: Any, shift: np.ndarray | None = None) -> np.ndarray:
    """``‖q_i‖_{X_0}`` per agent ``(..., n)``; ``shift`` translates X_0 (per env)."""
    return x0.distance(q if shift is None else q - shift)


def speeds(qd: np.ndarray) -> np.ndarray:
    """``‖q̇_i‖`` per agent ``(..., n)``."""
    return np.sqrt(np.einsum("...m,...m->...", qd, qd))


def time_to_eps(t: np.ndarray, value: np.ndarray, eps: float) -> float:
    """First time after which ``value(t) <= eps`` holds to the end (``nan`` if never)."""
    above = np.asarray(value) > eps
    if above[-1]:
        return float("nan")
    idx = np.flatnonzero(above)
    return float(t[0] if idx.size == 0 else t[min(idx[-1] + 1, len(t) - 1)])


def lyapunov_series(roll: Any) -> np.ndarray:
    """V(t) of a rollout (Theorem 1; with control3, Theorem 3's V)."""
    sc = roll.scenario
    return ctl.lyapunov(roll.q, roll.qd, sc.sets.offset(roll.q), roll.A, sc.dynamics, roll.law)


def rollout_metrics(roll: Any, eps: float = 0.05) -> dict[str, Any]:
    """The summary written to ``metrics.json`` (issue 2 §9)."""
    sc = roll.scenario
    x0 = sc.x0()
    q_f, qd_f = roll.q[-1], roll.qd[-1]
    own = dist_to_sets(roll.q, sc.sets)
    pair_max = max_pair_distance(roll.q)
    pair_min = min_pair_distance(roll.q)
    out: dict[str, Any] = {
        "scenario": sc.name,
        "law": roll.law.to_dict(),
        "method": roll.method,
        "dt": roll.dt,
        "control_dt": roll.control_dt,
        "t_final": float(roll.t[-1]),
        "q_final": q_f.tolist(),
        "max_dist_to_own_set": float(own[-1].max()),
        "max_pair_dist": float(pair_max[-1]),
        "min_pair_dist": float(pair_min.min()),
        "max_speed_final": float(speeds(qd_f).max()),
        "time_pair_spread_below_eps": time_to_eps(roll.t, pair_max, eps),
        "eps": eps,
    }
    if x0 is not None:
        d0 = dist_to_x0(roll.q, x0).max(-1)
        out["max_dist_to_X0"] = float(d0[-1])
        out["time_to_X0_eps"] = time_to_eps(roll.t, np.maximum(d0, pair_max), eps)
    else:
        hull = sc.hull_x0()
        out["max_dist_to_X0"] = None
        out["max_dist_to_hull_X0"] = float(dist_to_x0(q_f, hull).max())
    if roll.law.name in ("control1", "control3") and sc.graph.is_fixed and sc.sets.all_convex:
        V = lyapunov_series(roll)
        out["lyapunov_V0"] = float(V[0])
        out["lyapunov_V_final"] = float(V[-1])
        out["lyapunov_max_increase"] = float(max(0.0, np.max(np.diff(V)))) if V.size > 1 else 0.0
    if roll.law.avoids_collisions:
        out["safety_radius"] = roll.law.r
        out["collided"] = bool(pair_min.min() <= roll.law.r)
    return out


__all__ = [
    "dist_to_sets",
    "dist_to_x0",
    "lyapunov_series",
    "max_pair_distance",
    "min_pair_distance",
    "min_pair_distance_tree",
    "closest_pair",
    "rollout_metrics",
    "speeds",
    "time_to_eps",
]
