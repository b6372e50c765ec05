"""The connectivity each theorem needs (``check_connectivity``)."""

from __future__ import annotations

import warnings

import numpy as np

from setagg_env._validate import positive

from .graph import Graph, GraphProcess
from .switching import Switching, TimeVarying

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
