"""Communication graphs (docs/spec.md §3): fixed, switching and time-varying weighted
undirected graphs.

Agent indices are 0-based everywhere. Every graph object is a :class:`GraphProcess`:

- ``n``, ``adjacency(t=0.0)`` -> ``(n, n)`` float64 (``(..., n, n)`` for batched graphs),
- ``switch_times(t0, t1)``: sorted instants in the open interval ``(t0, t1)`` at which the
  adjacency jumps (empty for fixed and continuously time-varying graphs),
- ``a_min`` / ``a_max``: Assumption 2 bounds of the weights over edges and over all modes,
- ``is_connected_at(t)``, ``jointly_connected(t0, T)`` (the union over ``[t0, t0 + T)``),
  ``uniformly_jointly_connected(T, horizon)``,
- ``to_dict()`` (inverse: :func:`graph_from_dict`), ``is_fixed``, ``dwell_time``.

The union of graphs keeps every edge of any of them with the largest of its weights, so the
union stays within ``[a_min, a_max]``.

Batched graphs hold an adjacency ``(..., n, n)`` (e.g. ``(E, n, n)``, one random graph per
environment); their connectivity queries return boolean arrays of the batch shape, and the
list-valued properties (``edges``, ``components``) return one list per graph, the batch
flattened in C order.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from setagg_env._validate import as_array, choice, positive, positive_int

__all__ = [
    "GraphProcess",
    "Graph",
    "Switching",
    "TimeVarying",
    "from_edges",
    "from_adjacency",
    "ladder",
    "ladder_rows",
    "ladder_rungs",
    "star",
    "complete",
    "ring",
    "path",
    "random_geometric",
    "erdos_renyi",
    "sinusoidal_weights",
    "check_connectivity",
    "graph_from_dict",
]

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


# ----------------------------------------------------------------------------- constructors


def from_adjacency(A: Any) -> Graph:
    """A :class:`Graph` from an adjacency matrix ``(..., n, n)`` (same as ``Graph(A)``)."""
    return Graph(A)


def from_edges(n: int, edges: Iterable[Sequence[int]], weights: Any = 1.0) -> Graph:
    """A graph on agents ``0..n-1`` with the undirected ``edges`` ``[(i, j), ...]``.

    ``weights`` is one positive number or one per edge. Self loops, indices out of range and
    duplicate edges (``(i, j)`` twice, or with ``(j, i)``) raise ``ValueError``.
    """
    n = positive_int("n", n)
    try:
        e = np.array([tuple(x) for x in edges], dtype=object)
    except TypeError as exc:
        raise ValueError(f"edges must be a sequence of (i, j) pairs, got {edges!r}") from exc
    if e.size == 0:
        e = np.empty((0, 2), dtype=object)
    if e.ndim != 2 or e.shape[1] != 2:
        raise ValueError(f"edges must be a sequence of (i, j) pairs, got {edges!r}")
    for a, b in e:
        for v in (a, b):
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise ValueError(f"edges must hold integer agent indices, got edge ({a!r}, {b!r})")
    idx = e.astype(np.int64)
    m = idx.shape[0]
    bad = (idx < 0) | (idx >= n)
    if np.any(bad):
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(
            f"edges must have indices in [0, {n - 1}], got edge {tuple(idx[k].tolist())}"
        )
    loops = idx[:, 0] == idx[:, 1]
    if np.any(loops):
        k = int(np.flatnonzero(loops)[0])
        raise ValueError(f"edges must not contain self loops, got edge {tuple(idx[k].tolist())}")
    key = np.sort(idx, axis=1)
    uniq, counts = np.unique(key, axis=0, return_counts=True)
    if np.any(counts > 1):
        dup = tuple(uniq[np.flatnonzero(counts > 1)[0]].tolist())
        raise ValueError(f"edges must not contain duplicates, got edge {dup} more than once")
    w = as_array("weights", weights)
    if w.ndim == 0:
        w = np.full(m, float(w))
    elif w.shape != (m,):
        raise ValueError(f"weights must be a scalar or have shape ({m},), got shape {w.shape}")
    if np.any(w <= 0):
        raise ValueError(f"weights must be > 0 (an edge of weight 0 is no edge), got {w!r}")
    A = np.zeros((n, n))
    A[idx[:, 0], idx[:, 1]] = w
    A[idx[:, 1], idx[:, 0]] = w
    return Graph(A)


def _ladder_parts(n: int) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    n = positive_int("n", n, minimum=2)
    if n % 2:
        raise ValueError(f"n must be even for a 2 x (n/2) ladder, got {n}")
    h = n // 2
    rows = [(c, c + 1) for c in range(h - 1)] + [(n - 1 - c, n - 2 - c) for c in range(h - 1)]
    rungs = [(c, n - 1 - c) for c in range(h)]
    return rows, rungs


def ladder(n: int = 8, weight: float = 1.0) -> Graph:
    """The paper's 2 x (n/2) ladder: top row 0..h-1, bottom row n-1..h, rungs c - (n-1-c).

    For ``n = 8``: rows 0-1-2-3 and 7-6-5-4, rungs 0-7, 1-6, 2-5, 3-4 (10 edges).
    """
    rows, rungs = _ladder_parts(n)
    return from_edges(n, rows + rungs, weight)


def ladder_rows(n: int = 8, weight: float = 1.0) -> Graph:
    """The two rows of :func:`ladder` (first mode of the paper's switching experiment)."""
    rows, _ = _ladder_parts(n)
    return from_edges(n, rows, weight)


def ladder_rungs(n: int = 8, weight: float = 1.0) -> Graph:
    """The rungs of :func:`ladder` (second mode of the paper's switching experiment)."""
    _, rungs = _ladder_parts(n)
    return from_edges(n, rungs, weight)


def star(n: int, center: int = 0, weight: float = 1.0) -> Graph:
    """Star: ``center`` linked to every other agent (n - 1 edges)."""
    n = positive_int("n", n, minimum=2)
    if isinstance(center, bool) or not isinstance(center, int | np.integer) or not 0 <= center < n:
        raise ValueError(f"center must be an agent index in [0, {n - 1}], got {center!r}")
    return from_edges(n, [(int(center), j) for j in range(n) if j != center], weight)


def complete(n: int, weight: float = 1.0) -> Graph:
    """Complete graph (n (n - 1) / 2 edges)."""
    n = positive_int("n", n)
    w = positive("weight", weight)
    return Graph(w * (1.0 - np.eye(n)))


def ring(n: int, weight: float = 1.0) -> Graph:
    """Cycle 0-1-...-(n-1)-0 (n edges, n >= 3)."""
    n = positive_int("n", n, minimum=3)
    return from_edges(n, [(i, (i + 1) % n) for i in range(n)], weight)


def path(n: int, weight: float = 1.0) -> Graph:
    """Path 0-1-...-(n-1) (n - 1 edges)."""
    n = positive_int("n", n)
    return from_edges(n, [(i, i + 1) for i in range(n - 1)], weight)


def _resample(
    name: str,
    sample: Callable[[int], np.ndarray],
    batch: int | None,
    connected: bool,
    max_tries: int,
    what: str,
) -> Graph:
    """Draw ``sample(k) -> (k, n, n)`` until every graph is connected (when asked)."""
    count = 1 if batch is None else positive_int("batch", batch)
    max_tries = positive_int("max_tries", max_tries)
    A = sample(count)
    if connected:
        todo = ~np.asarray(_connected(A)).reshape(count)
        tries = 1
        while np.any(todo):
            if tries >= max_tries:
                raise ValueError(
                    f"{name}: no connected graph after max_tries={max_tries} draws ({what}); "
                    f"increase it, or pass connected=False"
                )
            k = int(todo.sum())
            A[todo] = sample(k)
            todo[todo] = ~np.asarray(_connected(A[todo])).reshape(k)
            tries += 1
    return Graph(A if batch is not None else A[0])


def random_geometric(
    n: int,
    radius: float,
    rng: Any = None,
    positions: Any = None,
    connected: bool = True,
    *,
    dim: int = 2,
    weight: float = 1.0,
    batch: int | None = None,
    max_tries: int = 1000,
) -> Graph:
    """Random geometric graph: agents uniform in ``[0, 1]^dim``, linked when ``||p_i - p_j|| <= radius``.

    With ``connected`` the positions are redrawn (at most ``max_tries`` times) until the graph
    is connected. Given ``positions`` ``(n, dim)`` (or ``(batch, n, dim)``), nothing is drawn
    and a disconnected result raises ``ValueError`` when ``connected``. ``batch`` draws
    ``(batch, n, n)`` independent graphs at once.
    """
    n = positive_int("n", n)
    radius = positive("radius", radius)
    weight = positive("weight", weight)
    gen = _as_generator(rng)

    def build(p: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)
        A = np.where(d <= radius, weight, 0.0)
        A[..., np.arange(n), np.arange(n)] = 0.0
        return A

    if positions is not None:
        p = as_array("positions", positions)
        if p.ndim not in (2, 3) or p.shape[-2] != n:
            raise ValueError(
                f"positions must have shape (n={n}, dim) or (batch, n, dim), got {p.shape}"
            )
        g = Graph(build(p))
        if connected and not np.all(g.is_connected):
            raise ValueError(
                f"positions give a disconnected graph at radius={radius} "
                f"(components {g.components}); increase radius or pass connected=False"
            )
        return g
    dim = positive_int("dim", dim)
    return _resample(
        "random_geometric",
        lambda k: build(gen.uniform(size=(k, n, dim))),
        batch,
        connected,
        max_tries,
        f"n={n}, radius={radius}",
    )


def erdos_renyi(
    n: int,
    p: float,
    rng: Any = None,
    connected: bool = True,
    *,
    weight: float = 1.0,
    batch: int | None = None,
    max_tries: int = 1000,
) -> Graph:
    """Erdős–Rényi G(n, p): each pair linked independently with probability ``p``.

    With ``connected`` redraws (at most ``max_tries`` times) until connected. ``batch``
    draws ``(batch, n, n)`` independent graphs.
    """
    n = positive_int("n", n)
    try:
        pf = float(p)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"p must be a probability in [0, 1], got {p!r}") from exc
    if not 0.0 <= pf <= 1.0:
        raise ValueError(f"p must be a probability in [0, 1], got {p!r}")
    weight = positive("weight", weight)
    gen = _as_generator(rng)
    upper = np.triu(np.ones((n, n), bool), 1)

    def draw(k: int) -> np.ndarray:
        u = (gen.uniform(size=(k, n, n)) < pf) & upper
        A = np.where(u, weight, 0.0)
        return A + np.swapaxes(A, -1, -2)

    return _resample("erdos_renyi", draw, batch, connected, max_tries, f"n={n}, p={pf}")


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


# ----------------------------------------------------------------------------- checks


def check_connectivity(
    graph: GraphProcess,
    theorem: str,
    horizon: float | None = None,
    T: float | None = None,
) -> bool:
    """Whether ``graph`` meets ``theorem``'s connectivity hypothesis; warns (UserWarning) if not.

    - Fixed graph (or time-varying weights on a fixed edge set): must be connected (every
      graph of a batch).
    - Switching graph: must be uniformly jointly connected with window ``T`` over window
      starts in ``[0, horizon)``. Defaults for a cyclic one: ``T = K period`` (one full cycle)
      and ``horizon = K period`` (windows repeat with that period). An explicit schedule needs
      ``T``; ``horizon`` defaults to ``times[-1] + T``.
    - ``"Theorem 1"`` and ``"Theorem 3"`` (docs/spec.md §4) assume a fixed graph: a non-fixed graph
      warns as well.
    """
    if not isinstance(graph, GraphProcess):
        raise ValueError(f"graph must be a GraphProcess, got {graph!r}")
    if not isinstance(theorem, str) or not theorem:
        raise ValueError(f"theorem must be a non-empty string such as 'Theorem 1', got {theorem!r}")
    key = theorem.strip().lower()
    wants_fixed = key.startswith(("theorem 1", "theorem 3"))
    ok = True
    if wants_fixed and not graph.is_fixed:
        warnings.warn(f"{theorem} needs a fixed graph, got {graph!r}", UserWarning, stacklevel=2)
        ok = False
    if isinstance(graph, Switching):
        if T is None:
            if graph.period is None:
                raise ValueError(
                    "T must be given (the window of uniform joint connectivity) for a Switching "
                    "graph with explicit times, got None"
                )
            T = graph.num_modes * graph.period
        T = positive("T", T)
        if horizon is None:
            if graph.period is not None:
                horizon = graph.num_modes * graph.period
            else:
                horizon = (float(graph.times[-1]) if graph.times.size else 0.0) + T
        horizon = positive("horizon", horizon)
        ujc = np.all(graph.uniformly_jointly_connected(T, horizon))
        if not ujc:
            starts = np.concatenate([[0.0], graph.switch_times(0.0, horizon)])
            bad = next(s for s in starts if not np.all(graph.jointly_connected(float(s), T)))
            warnings.warn(
                f"{theorem} needs a uniformly jointly connected graph, but the union of {graph!r} "
                f"over [{bad:g}, {bad + T:g}) (T={T:g}) is disconnected",
                UserWarning,
                stacklevel=2,
            )
            ok = False
        return ok
    base = graph.graph if isinstance(graph, TimeVarying) else graph
    conn = np.all(base.is_connected_at(0.0))
    if not conn:
        comps = base.components if isinstance(base, Graph) else "?"
        warnings.warn(
            f"{theorem} needs a connected {'fixed ' if graph.is_fixed else ''}graph, but {graph!r} "
            f"is disconnected (components {comps})",
            UserWarning,
            stacklevel=2,
        )
        ok = False
    return ok


# ----------------------------------------------------------------------------- io

_FAMILIES: dict[str, Callable[..., Graph]] = {
    "ladder": ladder,
    "ladder_rows": ladder_rows,
    "ladder_rungs": ladder_rungs,
    "star": star,
    "complete": complete,
    "ring": ring,
    "path": path,
    "random_geometric": random_geometric,
    "erdos_renyi": erdos_renyi,
}
_TYPES = ("graph", "switching", "time_varying", *_FAMILIES)


def graph_from_dict(d: Mapping[str, Any]) -> GraphProcess:
    """Build a graph from :meth:`GraphProcess.to_dict` output or a named family.

    Besides ``"graph"``, ``"switching"`` and ``"time_varying"``, ``type`` may name a
    constructor with its keyword arguments, e.g. ``{"type": "ladder", "n": 8}`` or
    ``{"type": "random_geometric", "n": 8, "radius": 0.5, "seed": 3}`` (``seed`` becomes
    ``rng``).
    """
    if not isinstance(d, Mapping) or "type" not in d:
        raise ValueError(f"d must be a mapping with a 'type' key, got {d!r}")
    kind = choice("d['type']", d["type"], _TYPES)
    rest = {k: v for k, v in d.items() if k != "type"}

    def keys(allowed: set[str], required: set[str] = frozenset()) -> None:
        extra = set(rest) - allowed
        if extra:
            raise ValueError(
                f"d must only have keys {sorted(allowed | {'type'})} for type {kind!r}, got extra {sorted(extra)}"
            )
        missing = required - set(rest)
        if missing:
            raise ValueError(
                f"d must have keys {sorted(required)} for type {kind!r}, missing {sorted(missing)}"
            )

    if kind == "graph":
        if "adjacency" in rest:
            keys({"adjacency"})
            return Graph(rest["adjacency"])
        keys({"n", "edges", "weights"}, {"n", "edges"})
        return from_edges(rest["n"], [tuple(e) for e in rest["edges"]], rest.get("weights", 1.0))
    if kind == "switching":
        keys({"graphs", "period", "times", "t0"}, {"graphs"})
        gs = rest["graphs"]
        if not isinstance(gs, Sequence) or isinstance(gs, str):
            raise ValueError(f"d['graphs'] must be a list of graph dicts, got {gs!r}")
        return Switching(
            [graph_from_dict(g) for g in gs],
            period=rest.get("period"),
            times=rest.get("times"),
            t0=rest.get("t0", 0.0),
        )
    if kind == "time_varying":
        keys({"graph", "weights"}, {"graph", "weights"})
        w = rest["weights"]
        if not isinstance(w, Mapping) or w.get("type") != "sinusoidal":
            raise ValueError(f"d['weights'] must be a dict with type 'sinusoidal', got {w!r}")
        g = graph_from_dict(rest["graph"])
        wk = {k: v for k, v in w.items() if k != "type"}
        try:
            return sinusoidal_weights(g, **wk)
        except TypeError as exc:
            raise ValueError(
                f"d['weights'] has bad keys for sinusoidal_weights: {sorted(wk)}"
            ) from exc
    kwargs = dict(rest)
    if "seed" in kwargs:
        kwargs["rng"] = kwargs.pop("seed")
    try:
        return _FAMILIES[kind](**kwargs)
    except TypeError as exc:
        raise ValueError(f"d has bad keys for {kind}(): {sorted(rest)} ({exc})") from exc
