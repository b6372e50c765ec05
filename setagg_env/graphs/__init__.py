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

from .checks import check_connectivity
from .constructors import (
    complete,
    erdos_renyi,
    from_adjacency,
    from_edges,
    ladder,
    ladder_rows,
    ladder_rungs,
    path,
    random_geometric,
    ring,
    star,
)
from .graph import SYMMETRY_TOL, Graph, GraphProcess
from .io import graph_from_dict
from .switching import Switching, TimeVarying, sinusoidal_weights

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
    "SYMMETRY_TOL",
]
