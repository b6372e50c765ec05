"""Graph constructors: from edges or an adjacency, the paper's families (ladder, star, complete,
ring, path) and random graphs (random geometric, Erdős–Rényi), connected on request.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from setagg_env._validate import as_array, positive, positive_int

from .graph import Graph, _as_generator, _connected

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
