"""Graphs that change in time: piecewise-constant switching (``Switching``) and continuously
time-varying weights on a fixed edge set (``TimeVarying``, ``sinusoidal_weights``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from setagg_env._validate import as_array, positive

from .graph import (
    _MODE_EPS,
    SYMMETRY_TOL,
    BoolLike,
    Graph,
    GraphProcess,
    _readonly,
    _time,
    _weight_bounds,
)

# ----------------------------------------------------------------------------- switching


def _as_graph(name: str, g: Any) -> Graph:
    if isinstance(g, Graph):
        return g
    if isinstance(g, GraphProcess):
        raise ValueError(f"{name} must be a fixed Graph or an adjacency matrix, got {g!r}")
    return Graph(g)


class Switching(GraphProcess):
    """Piecewise-constant switching graph G_σ(t), right-continuous.

    - ``period``: cyclic, mode ``k mod K`` on ``[t0 + k period, t0 + (k + 1) period)``, the
      first graph first; extended periodically before ``t0``.
    - ``times`` (strictly increasing, all ``> t0``, ``len(times) == len(graphs) - 1``): one
      pass, graph ``i`` active on ``[times[i-1], times[i])``; graph 0 before ``times[0]``
      (also before ``t0``), the last graph forever after ``times[-1]``. For a repeating
      explicit schedule, list the graphs repeatedly.

    At exactly a switch instant the new graph is active (``t = 5`` with ``period = 5`` gives
    graph 1). Adjacencies are stacked once, ``(K, ..., n, n)``, so ``adjacency(t)`` is an
    index into that stack.
    """

    is_fixed = False
    kind = "switching"

    def topologies(self) -> list[Graph]:
        return list(self.graphs)

    def __init__(
        self,
        graphs: Sequence[Any],
        period: float | None = None,
        times: Any = None,
        t0: float = 0.0,
    ) -> None:
        if isinstance(graphs, GraphProcess) or not isinstance(graphs, Sequence) or len(graphs) == 0:
            raise ValueError(f"graphs must be a non-empty sequence of graphs, got {graphs!r}")
        gs = [_as_graph(f"graphs[{k}]", g) for k, g in enumerate(graphs)]
        n = gs[0].n
        for k, g in enumerate(gs):
            if g.n != n or g.batch_shape != gs[0].batch_shape:
                raise ValueError(
                    f"graphs[{k}] must match graphs[0]'s shape {gs[0].A.shape}, got {g.A.shape}"
                )
        self.graphs: tuple[Graph, ...] = tuple(gs)
        self.n = n
        self.t0 = _time("t0", t0)
        if (period is None) == (times is None):
            raise ValueError(
                f"Switching needs exactly one of period or times, got period={period!r}, times={times!r}"
            )
        K = len(gs)
        self._stack = _readonly(np.stack([g.A for g in gs]))
        same = [bool(np.array_equal(self._stack[k - 1], self._stack[k])) for k in range(K)]
        if period is not None:
            self.period: float | None = positive("period", period)
            self.times: np.ndarray | None = None
            # _changes[m]: entering mode m (from mode m - 1 mod K) changes the adjacency.
            self._changes = np.array([not s for s in same]) if K > 1 else np.zeros(1, bool)
        else:
            tt = as_array("times", times)
            if tt.ndim != 1 or tt.size != K - 1:
                raise ValueError(
                    f"times must be a 1-D sequence of len(graphs) - 1 = {K - 1} switch instants, "
                    f"got shape {tt.shape}"
                )
            if tt.size and (tt[0] <= self.t0 or np.any(np.diff(tt) <= 0)):
                raise ValueError(
                    f"times must be strictly increasing and > t0 = {self.t0}, got {tt!r}"
                )
            self.period = None
            self.times = _readonly(tt.copy())
            self._changes = np.array([not s for s in same[1:]], bool)  # at times[i]: i -> i+1
        self._bounds = _weight_bounds(self._stack)

    @property
    def num_modes(self) -> int:
        """Number of graphs K."""
        return len(self.graphs)

    @property
    def a_min(self) -> float:
        """Smallest edge weight over all modes; 0 without edges."""
        return self._bounds[0]

    @property
    def a_max(self) -> float:
        """Largest edge weight over all modes; 0 without edges."""
        return self._bounds[1]

    @property
    def dwell_time(self) -> float:
        """``period`` (cyclic) or the shortest interval between ``t0`` and the switch times."""
        if self.period is not None:
            return self.period if self.num_modes > 1 else math.inf
        if self.times.size == 0:
            return math.inf
        return float(np.diff(np.concatenate([[self.t0], self.times])).min())

    def mode(self, t: Any) -> int | np.ndarray:
        """Index of the graph active at ``t`` (int, or int array for array ``t``)."""
        if np.ndim(t) == 0:
            t = float(t)
            if self.period is not None:
                return math.floor((t - self.t0) / self.period + _MODE_EPS) % self.num_modes
            return int(np.searchsorted(self.times, t, side="right"))
        ta = np.asarray(t, dtype=np.float64)
        if self.period is not None:
            k = np.floor((ta - self.t0) / self.period + _MODE_EPS).astype(np.int64)
            return k % self.num_modes
        return np.searchsorted(self.times, ta, side="right")

    def adjacency(self, t: float = 0.0) -> np.ndarray:
        """Adjacency of the active graph (read-only view into the stack; array ``t`` gives ``(T, ..., n, n)``)."""
        return self._stack[self.mode(t)]

    def graph_at(self, t: float) -> Graph:
        """The :class:`Graph` active at ``t``."""
        return self.graphs[int(self.mode(float(t)))]

    def switch_times(self, t0: float, t1: float) -> np.ndarray:
        """Instants in ``(t0, t1)`` where the active adjacency changes (equal consecutive modes skipped)."""
        t0 = _time("t0", t0)
        t1 = _time("t1", t1)
        if t1 <= t0 or self.num_modes == 1:
            return np.empty(0)
        if self.times is not None:
            tt = self.times
            return tt[(tt > t0) & (tt < t1) & self._changes]
        p = self.period
        k_lo = math.floor((t0 - self.t0) / p) + 1
        k_hi = math.ceil((t1 - self.t0) / p)
        k = np.arange(k_lo - 1, k_hi + 1)
        s = self.t0 + k * p
        keep = (s > t0) & (s < t1) & self._changes[k % self.num_modes]
        return s[keep]

    def union_adjacency(self, t0: float, T: float) -> np.ndarray:
        """Adjacency of the union over ``[t0, t0 + T)`` (max weight per edge)."""
        t0 = _time("t0", t0)
        T = positive("T", T)
        s = self.switch_times(t0, t0 + T)
        modes = np.unique(np.concatenate([[self.mode(t0)], np.asarray(self.mode(s)).ravel()]))
        return self._stack[modes].max(axis=0)

    def to_dict(self) -> dict[str, Any]:
        """``{"type": "switching", "graphs": [...], "period" | "times", "t0"}``."""
        d: dict[str, Any] = {"type": "switching", "graphs": [g.to_dict() for g in self.graphs]}
        if self.period is not None:
            d["period"] = self.period
        else:
            d["times"] = self.times.tolist()
        d["t0"] = self.t0
        return d

    def __repr__(self) -> str:
        sched = (
            f"period={self.period:g}" if self.period is not None else f"times={self.times.tolist()}"
        )
        return f"Switching(n={self.n}, modes={self.num_modes}, {sched}, t0={self.t0:g})"


# ----------------------------------------------------------------------------- time-varying


class TimeVarying(GraphProcess):
    """Fixed edge set with time-varying weights (Assumption 2).

    ``weight_fn(t)`` returns either a scalar multiplier of ``graph.A`` or an ``(n, n)``
    symmetric weight matrix (broadcast against the batch); it is kept on the edges of
    ``graph`` only and clipped to ``[a_min, a_max]``, ``0 < a_min <= a_max``. The adjacency
    varies continuously, so ``switch_times`` is empty, yet ``is_fixed`` is False. Topology
    never changes, so connectivity is ``graph``'s.
    """

    is_fixed = False
    kind = "time_varying"

    def topologies(self) -> list[Graph]:
        return [self.graph]

    def __init__(
        self,
        graph: Any,
        weight_fn: Callable[[float], Any],
        a_min: float,
        a_max: float,
    ) -> None:
        self.graph = _as_graph("graph", graph)
        if not callable(weight_fn):
            raise ValueError(f"weight_fn must be callable t -> weights, got {weight_fn!r}")
        lo = positive("a_min", a_min)
        hi = positive("a_max", a_max)
        if hi < lo:
            raise ValueError(f"a_max must be >= a_min = {lo}, got {a_max!r}")
        self.weight_fn = weight_fn
        self._lo, self._hi = lo, hi
        self.n = self.graph.n
        self._mask = self.graph.A > 0
        self._spec: dict[str, Any] | None = None  # set by sinusoidal_weights, for to_dict

    @property
    def a_min(self) -> float:
        """Lower weight bound a_* (0 if the graph has no edges)."""
        return self._lo if self._mask.any() else 0.0

    @property
    def a_max(self) -> float:
        """Upper weight bound a^* (0 if the graph has no edges)."""
        return self._hi if self._mask.any() else 0.0

    def adjacency(self, t: float = 0.0) -> np.ndarray:
        """Weights at ``t`` on the edges of ``graph``, clipped to ``[a_min, a_max]``."""
        w = np.asarray(self.weight_fn(float(t)), dtype=np.float64)
        if w.ndim == 0:
            w = w * self.graph.A
        elif w.shape[-2:] != (self.n, self.n):
            raise ValueError(
                f"weight_fn(t) must return a scalar or an (n, n) matrix, got shape {w.shape}"
            )
        elif np.any(np.abs(w - np.swapaxes(w, -1, -2)) > SYMMETRY_TOL):
            raise ValueError(f"weight_fn(t) must return a symmetric matrix, got {w!r} at t={t!r}")
        if not np.all(np.isfinite(w)):
            raise ValueError(f"weight_fn(t) must be finite, got {w!r} at t={t!r}")
        return np.where(self._mask, np.clip(w, self._lo, self._hi), 0.0)

    def is_connected_at(self, t: float = 0.0) -> BoolLike:
        """Connectivity of ``graph`` (weights stay positive on its edges)."""
        _time("t", t)
        return self.graph.is_connected

    def jointly_connected(self, t0: float = 0.0, T: float = 1.0) -> BoolLike:
        """Connectivity of ``graph``."""
        _time("t0", t0)
        positive("T", T)
        return self.graph.is_connected

    def uniformly_jointly_connected(self, T: float = 1.0, horizon: float = 1.0) -> BoolLike:
        """Connectivity of ``graph``."""
        positive("T", T)
        positive("horizon", horizon)
        return self.graph.is_connected

    def to_dict(self) -> dict[str, Any]:
        """Only graphs made by :func:`sinusoidal_weights` serialize."""
        if self._spec is None:
            raise ValueError(
                f"weight_fn must come from sinusoidal_weights to serialize, got {self.weight_fn!r}"
            )
        return {"type": "time_varying", "graph": self.graph.to_dict(), "weights": dict(self._spec)}

    def __repr__(self) -> str:
        return (
            f"TimeVarying(n={self.n}, edges={self.graph.num_edges}, a_min={self._lo:g}, "
            f"a_max={self._hi:g}, weight_fn={getattr(self.weight_fn, '__name__', self.weight_fn)!r})"
        )


def sinusoidal_weights(
    graph: Any, a_min: float, a_max: float, freq: float, spread_phases: bool = True
) -> TimeVarying:
    """Weights ``a_ij(t) = mid + amp sin(2π freq t + φ_ij)`` oscillating over ``[a_min, a_max]``.

    ``mid = (a_min + a_max)/2``, ``amp = (a_max - a_min)/2``; with ``spread_phases`` edge
    ``e`` (of ``m``, row-major over the upper triangle) has ``φ = 2π e / m``, else all
    ``φ = 0``. ``graph``'s own weights are replaced.
    """
    g = _as_graph("graph", graph)
    lo = positive("a_min", a_min)
    hi = positive("a_max", a_max)
    f = positive("freq", freq, strict=False)
    mask = (g.A > 0).reshape(-1, g.n, g.n).any(axis=0)
    i, j = np.nonzero(np.triu(mask, 1))
    phase = np.zeros((g.n, g.n))
    if spread_phases and i.size:
        ph = 2 * np.pi * np.arange(i.size) / i.size
        phase[i, j] = ph
        phase[j, i] = ph
    mid, amp = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def sinusoid(t: float) -> np.ndarray:
        return mid + amp * np.sin(2 * np.pi * f * t + phase)

    tv = TimeVarying(g, sinusoid, lo, hi)
    tv._spec = {
        "type": "sinusoidal",
        "a_min": lo,
        "a_max": hi,
        "freq": f,
        "spread_phases": bool(spread_phases),
    }
    return tv
