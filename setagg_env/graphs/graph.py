"""The graph interface (``GraphProcess``) and the fixed weighted undirected graph (``Graph``)."""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from setagg_env._validate import as_array, positive

SYMMETRY_TOL = 1e-12
# Relative slack (in units of the period) when locating the mode of a cyclic switching graph,
# so that t0 + k * period computed in floating point falls in mode k (right-continuity).
_MODE_EPS = 1e-10

BoolLike = bool | np.ndarray


# ----------------------------------------------------------------------------- helpers


def _component_labels(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Component labels ``(..., n)`` (0, 1, ... in order of the smallest member) and counts.

    All graphs of a batch go through one block-diagonal sparse graph, so there is no loop
    over the batch.
    """
    n = A.shape[-1]
    batch = A.shape[:-2]
    flat = A.reshape(-1, n, n)
    e, i, j = np.nonzero(flat > 0)
    size = flat.shape[0] * n
    g = csr_matrix((np.ones(e.size), (e * n + i, e * n + j)), shape=(size, size))
    _, labels = connected_components(g, directed=False)
    labels = labels.reshape(-1, n)
    # Relabel per graph: the label of agent i is the smallest agent index of its component.
    first = np.argmax(labels[:, :, None] == labels[:, None, :], axis=-1)  # (B, n)
    is_root = first == np.arange(n)
    new = np.cumsum(is_root, axis=-1) - 1  # component number of each root
    comp = np.take_along_axis(new, first, axis=-1)
    counts = is_root.sum(axis=-1)
    return comp.reshape(*batch, n), counts.reshape(batch)


def _connected(A: np.ndarray) -> BoolLike:
    """Whether the graph(s) of adjacency ``(..., n, n)`` are connected: bool or bool array."""
    _, counts = _component_labels(A)
    out = counts == 1
    return bool(out) if out.ndim == 0 else out


def _weight_bounds(A: np.ndarray) -> tuple[float, float]:
    w = A[A > 0]
    if w.size == 0:
        return 0.0, 0.0
    return float(w.min()), float(w.max())


def _as_generator(rng: Any) -> np.random.Generator:
    if rng is None or isinstance(rng, int | np.integer):
        return np.random.default_rng(rng)
    if isinstance(rng, np.random.Generator):
        return rng
    raise ValueError(f"rng must be None, an int seed or a numpy Generator, got {rng!r}")


def _time(name: str, t: Any) -> float:
    try:
        v = float(t)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {t!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {t!r}")
    return v


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# ----------------------------------------------------------------------------- base class


class GraphProcess:
    """Common interface of every communication graph (fixed, switching, time-varying)."""

    n: int
    is_fixed: bool = False
    #: what the graph is: ``"fixed"``, ``"switching"`` (piecewise constant) or
    #: ``"time_varying"`` (continuous weights on a fixed edge set)
    kind: str = "process"

    def topologies(self) -> list[Graph]:
        """The fixed graphs whose edge sets this process takes (one for fixed and
        time-varying graphs, the modes of a switching one)."""
        raise NotImplementedError

    def adjacency(self, t: float = 0.0) -> np.ndarray:
        """Adjacency at time ``t``: ``(n, n)`` (``(..., n, n)`` if batched), read-only."""
        raise NotImplementedError

    def switch_times(self, t0: float, t1: float) -> np.ndarray:
        """Sorted instants in the open interval ``(t0, t1)`` where the adjacency jumps."""
        _time("t0", t0)
        _time("t1", t1)
        return np.empty(0)

    @property
    def a_min(self) -> float:
        """Smallest edge weight over all times/modes (Assumption 2's a_*); 0 if no edges."""
        raise NotImplementedError

    @property
    def a_max(self) -> float:
        """Largest edge weight over all times/modes (Assumption 2's a^*); 0 if no edges."""
        raise NotImplementedError

    @property
    def dwell_time(self) -> float:
        """Shortest time between two switches (``inf`` when the graph never switches)."""
        return math.inf

    def is_connected_at(self, t: float) -> BoolLike:
        """Whether the graph active at ``t`` is connected (bool array if batched)."""
        return _connected(self.adjacency(_time("t", t)))

    def union_adjacency(self, t0: float, T: float) -> np.ndarray:
        """Adjacency of the union graph over ``[t0, t0 + T)`` (max weight per edge)."""
        t0 = _time("t0", t0)
        T = positive("T", T)
        mats = [self.adjacency(t0)] + [self.adjacency(s) for s in self.switch_times(t0, t0 + T)]
        return np.maximum.reduce(mats) if len(mats) > 1 else np.array(mats[0])

    def jointly_connected(self, t0: float, T: float) -> BoolLike:
        """Whether the union graph over ``[t0, t0 + T)`` is connected."""
        return _connected(self.union_adjacency(t0, T))

    def uniformly_jointly_connected(self, T: float, horizon: float) -> BoolLike:
        """Whether every window ``[t, t + T)`` with ``t`` in ``[0, horizon)`` has a connected union.

        Only windows starting at 0 or at a switch time need checking: between two switch
        times the window can only gain modes as it slides.
        """
        T = positive("T", T)
        horizon = positive("horizon", horizon)
        starts = np.concatenate([[0.0], self.switch_times(0.0, horizon)])
        ok = None
        for s in starts:
            c = np.asarray(self.jointly_connected(float(s), T))
            ok = c if ok is None else ok & c
        return bool(ok) if ok.ndim == 0 else ok

    def to_dict(self) -> dict[str, Any]:
        """A plain-data description for scenario files (inverse: :func:`graph_from_dict`)."""
        raise NotImplementedError


# ----------------------------------------------------------------------------- fixed graph


class Graph(GraphProcess):
    """Fixed weighted undirected graph from a symmetric adjacency ``(..., n, n)``.

    Checks: square, symmetric within ``1e-12``, zero diagonal (within ``1e-12``), entries
    nonnegative and finite. The stored matrix is exactly symmetrized and read-only.
    """

    is_fixed = True
    kind = "fixed"

    def topologies(self) -> list[Graph]:
        return [self]

    def __init__(self, A: Any) -> None:
        arr = as_array("A", A)
        if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
            raise ValueError(f"A must be a square matrix (..., n, n), got shape {arr.shape}")
        if arr.shape[-1] < 1:
            raise ValueError(f"A must have at least one agent, got shape {arr.shape}")
        asym = arr - np.swapaxes(arr, -1, -2)  # one n×n temporary, reused below
        np.abs(asym, out=asym)
        if np.any(asym > SYMMETRY_TOL):
            idx = tuple(int(k) for k in np.unravel_index(np.argmax(asym), arr.shape))
            raise ValueError(
                f"A must be symmetric within {SYMMETRY_TOL:g}, got A{list(idx)} = {arr[idx]!r} "
                f"but its transpose entry = {arr[idx[:-2] + (idx[-1], idx[-2])]!r}"
            )
        diag = np.diagonal(arr, axis1=-2, axis2=-1)
        if np.any(np.abs(diag) > SYMMETRY_TOL):
            raise ValueError(f"A must have a zero diagonal (no self loops), got diagonal {diag!r}")
        if np.any(arr < 0):
            raise ValueError(f"A must be nonnegative, got min entry {arr.min()!r}")
        out = np.add(arr, np.swapaxes(arr, -1, -2), out=asym)
        out *= 0.5
        n = out.shape[-1]
        out[..., np.arange(n), np.arange(n)] = 0.0
        self._A = _readonly(out)
        self.n = n

    # --- shape
    @property
    def A(self) -> np.ndarray:
        """The adjacency matrix (read-only, no copy)."""
        return self._A

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape (``()`` for a single graph)."""
        return self._A.shape[:-2]

    @property
    def is_batched(self) -> bool:
        """True for an adjacency with leading batch axes."""
        return self._A.ndim > 2

    def adjacency(self, t: float = 0.0) -> np.ndarray:
        """The (time-independent) adjacency matrix, read-only."""
        return self._A

    # --- algebra
    @cached_property
    def degree(self) -> np.ndarray:
        """Weighted degrees ``d_i = sum_j a_ij``: ``(..., n)``."""
        return _readonly(self._A.sum(axis=-1))

    @cached_property
    def laplacian(self) -> np.ndarray:
        """Laplacian ``L = diag(d) - A``: ``(..., n, n)``."""
        L = -self._A.copy()
        idx = np.arange(self.n)
        L[..., idx, idx] = self.degree
        return _readonly(L)

    @cached_property
    def lambda2(self) -> float | np.ndarray:
        """Algebraic connectivity: the second-smallest Laplacian eigenvalue (spec §4 λ₂).

        Positive iff connected, and then the smallest nonzero eigenvalue. 0 for ``n = 1``.
        """
        if self.n < 2:
            val = np.zeros(self.batch_shape)
        else:
            val = np.clip(np.linalg.eigvalsh(self.laplacian)[..., 1], 0.0, None)
        return float(val) if val.ndim == 0 else _readonly(val)

    @property
    def a_min(self) -> float:
        """Smallest edge weight (over the whole batch); 0 without edges."""
        return _weight_bounds(self._A)[0]

    @property
    def a_max(self) -> float:
        """Largest edge weight (over the whole batch); 0 without edges."""
        return _weight_bounds(self._A)[1]

    # --- structure
    def _edges_of(self, A: np.ndarray) -> list[tuple[int, int, float]]:
        i, j = np.nonzero(np.triu(A, 1) > 0)
        return [(int(a), int(b), float(A[a, b])) for a, b in zip(i, j, strict=True)]

    @property
    def edges(self) -> list[tuple[int, int, float]] | list[list[tuple[int, int, float]]]:
        """Edges ``(i, j, w)`` with ``i < j`` in row-major order (one list per graph if batched)."""
        if not self.is_batched:
            return self._edges_of(self._A)
        return [self._edges_of(a) for a in self._A.reshape(-1, self.n, self.n)]

    @cached_property
    def num_edges(self) -> int | np.ndarray:
        """Number of edges (``(...)`` int array if batched)."""
        m = np.count_nonzero(np.triu(np.ones((self.n, self.n), bool), 1) & (self._A > 0), (-2, -1))
        return int(m) if np.ndim(m) == 0 else _readonly(np.asarray(m))

    @cached_property
    def _labels(self) -> tuple[np.ndarray, np.ndarray]:
        return _component_labels(self._A)

    @property
    def component_labels(self) -> np.ndarray:
        """Component index of each agent ``(..., n)``, numbered by smallest member."""
        return _readonly(self._labels[0])

    @property
    def num_components(self) -> int | np.ndarray:
        """Number of connected components (int array if batched)."""
        c = self._labels[1]
        return int(c) if c.ndim == 0 else c

    @property
    def components(self) -> list[list[int]] | list[list[list[int]]]:
        """Connected components as sorted agent lists, ordered by smallest member."""

        def split(lab: np.ndarray) -> list[list[int]]:
            return [np.flatnonzero(lab == c).tolist() for c in range(int(lab.max()) + 1)]

        lab = self._labels[0]
        if not self.is_batched:
            return split(lab)
        return [split(row) for row in lab.reshape(-1, self.n)]

    @property
    def is_connected(self) -> BoolLike:
        """Whether the graph is connected (bool array if batched)."""
        c = self._labels[1] == 1
        return bool(c) if c.ndim == 0 else c

    def is_connected_at(self, t: float = 0.0) -> BoolLike:
        """Same as :attr:`is_connected` (the graph is fixed)."""
        return self.is_connected

    def jointly_connected(self, t0: float = 0.0, T: float = 1.0) -> BoolLike:
        """Same as :attr:`is_connected` (the graph is fixed)."""
        _time("t0", t0)
        positive("T", T)
        return self.is_connected

    def uniformly_jointly_connected(self, T: float = 1.0, horizon: float = 1.0) -> BoolLike:
        """Same as :attr:`is_connected` (the graph is fixed)."""
        positive("T", T)
        positive("horizon", horizon)
        return self.is_connected

    def union(self, other: Graph) -> Graph:
        """Union graph: every edge of either graph, with the larger weight."""
        if not isinstance(other, Graph):
            raise ValueError(f"other must be a Graph, got {other!r}")
        if other.n != self.n:
            raise ValueError(f"other must have n = {self.n} agents, got n = {other.n}")
        try:
            return Graph(np.maximum(self._A, other._A))
        except ValueError as exc:  # incompatible batch shapes
            raise ValueError(
                f"other must have a batch shape compatible with {self.batch_shape}, "
                f"got {other.batch_shape}"
            ) from exc

    # --- io
    def to_dict(self) -> dict[str, Any]:
        """``{"type": "graph", "n", "edges", "weights"}`` (or ``"adjacency"`` if batched)."""
        if self.is_batched:
            return {"type": "graph", "adjacency": self._A.tolist()}
        edges = self.edges
        w = [e[2] for e in edges]
        weights: float | list[float] = w[0] if w and all(x == w[0] for x in w) else w
        if not w:
            weights = 1.0
        return {
            "type": "graph",
            "n": self.n,
            "edges": [[i, j] for i, j, _ in edges],
            "weights": weights,
        }

    def __repr__(self) -> str:
        lo, hi = _weight_bounds(self._A)
        w = f"{lo:g}" if lo == hi else f"[{lo:g}, {hi:g}]"
        if self.is_batched:
            conn = np.asarray(self.is_connected)
            return (
                f"Graph(batch={self.batch_shape}, n={self.n}, "
                f"connected={int(conn.sum())}/{conn.size}, weights={w})"
            )
        return (
            f"Graph(n={self.n}, edges={self.num_edges}, connected={self.is_connected}, weights={w})"
        )
