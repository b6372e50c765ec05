"""Graphs from and to scenario-file dicts (``graph_from_dict``, the inverse of ``to_dict``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from setagg_env._validate import choice

from .constructors import (
    complete,
    erdos_renyi,
    from_edges,
    ladder,
    ladder_rows,
    ladder_rungs,
    path,
    random_geometric,
    ring,
    star,
)
from .graph import Graph, GraphProcess
from .switching import Switching, sinusoidal_weights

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
