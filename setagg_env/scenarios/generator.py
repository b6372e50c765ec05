"""The episode generator (``randomize=`` option): a seeded distribution over episodes.

:class:`Randomization` holds the options, :class:`EpisodeGenerator` draws one episode from a
generator — initial positions and velocities, the translation of the sets, a graph — and
checks at construction what a reset would otherwise find out too late.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import graphs as gr
from .._validate import positive
from ..model import metrics as mt
from .scenario import Scenario

__all__ = [
    "RANDOM_GRAPHS",
    "Episode",
    "EpisodeGenerator",
    "Randomization",
    "check_starts",
    "min_separation_for",
    "random_graph",
]


@dataclass(frozen=True)
class Randomization:
    """A seeded distribution over episodes (``randomize=`` option); n stays fixed.

    - ``q0_range``: initial positions uniform in ``[-q0_range, q0_range]^m`` (around the sets' shift)
    - ``qd0_range``: initial velocities uniform in ``[-qd0_range, qd0_range]^m``
    - ``set_shift``: the whole configuration of sets translated by ``U(-set_shift, set_shift)^m``
      (so X_0 stays nonempty and bounded)
    - ``graph``: ``None`` keeps the scenario's graph; ``"random_geometric"``, ``"erdos_renyi"``,
      ``"ring"``, ``"path"``, ``"star"``, ``"complete"``, ``"ladder"`` draws a connected graph per
      episode (fixed-graph scenarios only; ``graph_param`` is the radius or edge probability)
    - ``min_separation``: smallest initial pair distance (default ``2 r`` with a collision law)
    """

    q0_range: float = 10.0
    qd0_range: float = 0.0
    set_shift: float = 0.0
    graph: str | None = None
    graph_param: float = 0.5
    min_separation: float | None = None

    def __post_init__(self) -> None:
        positive("randomize.q0_range", self.q0_range)
        positive("randomize.qd0_range", self.qd0_range, strict=False)
        positive("randomize.set_shift", self.set_shift, strict=False)
        if self.graph not in RANDOM_GRAPHS:
            raise ValueError(
                f"randomize.graph must be one of {list(RANDOM_GRAPHS)}, got {self.graph!r}"
            )
        positive("randomize.graph_param", self.graph_param)
        if self.graph == "erdos_renyi" and self.graph_param > 1:
            raise ValueError(
                "randomize.graph_param is the edge probability p of erdos_renyi and must be in "
                f"(0, 1], got {self.graph_param!r}"
            )
        if self.min_separation is not None:
            positive("randomize.min_separation", self.min_separation)


RANDOM_GRAPHS = (
    None,
    "random_geometric",
    "erdos_renyi",
    "ring",
    "path",
    "star",
    "complete",
    "ladder",
)


@dataclass(frozen=True)
class Episode:
    """One drawn start: ``q``, ``qd (n, m)``, the sets' ``shift (1, m)``, a graph's ``A`` or None."""

    q: np.ndarray
    qd: np.ndarray
    shift: np.ndarray
    A: np.ndarray | None


class EpisodeGenerator:
    """Draws episodes of ``scenario`` from ``randomization`` (``None``: the scenario's own start,
    every episode), with pairs farther apart than ``min_separation`` where one is set."""

    def __init__(
        self, scenario: Scenario, randomization: Randomization | None, min_separation: Any
    ) -> None:
        self.scenario = scenario
        self.randomization = randomization
        self.min_separation = min_separation

    @property
    def draws_graphs(self) -> bool:
        rz = self.randomization
        return rz is not None and rz.graph is not None

    def sample(self, rng: np.random.Generator) -> Episode:
        """One episode from ``rng`` (draws in a fixed order: shift, positions, velocities,
        graph, so a seed gives the same episode in every shell)."""
        sc, rz = self.scenario, self.randomization
        if rz is None:
            return Episode(sc.q0, sc.qd0, np.zeros((1, sc.m)), None)
        n, m, min_sep = sc.n, sc.m, self.min_separation
        shift = (
            rng.uniform(-rz.set_shift, rz.set_shift, (1, m))
            if rz.set_shift > 0
            else np.zeros((1, m))
        )
        for _ in range(1000):
            q = shift + rng.uniform(-rz.q0_range, rz.q0_range, (n, m))
            if min_sep is None or mt.min_pair_distance(q) > min_sep:
                break
        else:
            raise ValueError(
                f"randomize: could not place {n} agents {min_sep} apart in "
                f"[-{rz.q0_range}, {rz.q0_range}]^{m}: raise q0_range"
            )
        qd = (
            rng.uniform(-rz.qd0_range, rz.qd0_range, (n, m))
            if rz.qd0_range > 0
            else np.zeros((n, m))
        )
        A = random_graph(rz.graph, n, rz.graph_param, rng).A if rz.graph is not None else None
        return Episode(q, qd, shift, A)


def min_separation_for(rz: Randomization | None, law: Any, r: float | None) -> float | None:
    """The smallest initial pair distance of a drawn episode: ``randomize.min_separation``, else
    ``2 r`` under a collision-avoiding law, else none."""
    if rz is None:
        return None
    if rz.min_separation is None and r is not None and law is not None and law.avoids_collisions:
        return 2.0 * r
    return rz.min_separation


def check_starts(
    sc: Scenario, rz: Randomization | None, bound: float, min_sep: float | None
) -> None:
    """Initial states the env can run: inside ``state_bound`` (beyond it an episode would end at
    step 1; ``state_bound <= 1e30`` keeps float32 observations finite), a random graph that can
    be drawn, and room to place the agents ``min_sep`` apart."""
    if rz is None:
        for name, x in (("q0", sc.q0), ("qd0", sc.qd0)):
            big = float(np.max(np.abs(x))) if x.size else 0.0
            if big > bound:
                raise ValueError(
                    f"{name} of scenario {sc.name!r} reaches |{name}| = {big:.4g} > "
                    f"state_bound={bound:.4g}: every episode would end at step 1; raise "
                    f"state_bound (at most 1e30, observations are float32) or move the start"
                )
        return
    if rz.set_shift + rz.q0_range > bound:
        raise ValueError(
            f"randomize.q0_range + randomize.set_shift = {rz.q0_range:.4g} + {rz.set_shift:.4g} "
            f"must be <= state_bound={bound:.4g} (a start beyond it ends the episode at step 1; "
            "observations are float32): lower them or raise state_bound (at most 1e30)"
        )
    if rz.qd0_range > bound:
        raise ValueError(
            f"randomize.qd0_range={rz.qd0_range:.4g} must be <= state_bound={bound:.4g} (a start "
            "beyond it ends the episode at step 1): lower it or raise state_bound (at most 1e30)"
        )
    if rz.graph is not None:
        _check_random_graph(rz, sc.n)
    if min_sep is not None and sc.n > 1:
        _check_packing(rz, sc.n, sc.m, min_sep)


def _check_random_graph(rz: Randomization, n: int) -> None:
    """Draw one graph of ``rz.graph`` with a throwaway generator: what reset will do."""
    try:
        random_graph(rz.graph, n, rz.graph_param, np.random.default_rng(0))
    except ValueError as exc:
        hint = ""
        if rz.graph == "random_geometric":
            thr = float(np.sqrt(np.log(max(n, 2)) / (np.pi * n)))
            hint = (
                f" (agents are uniform in the unit square: the connectivity threshold is about "
                f"sqrt(ln n / (pi n)) = {thr:.3g}; a radius >= sqrt(2) always connects)"
            )
        elif rz.graph == "erdos_renyi":
            hint = f" (connectivity needs p above about ln(n)/n = {np.log(max(n, 2)) / n:.3g})"
        if not hint:
            raise ValueError(
                f"randomize.graph={rz.graph!r} cannot be built for n={n} agents ({exc}): "
                "choose another randomize.graph"
            ) from None
        raise ValueError(
            f"randomize.graph_param={rz.graph_param!r} cannot give a connected {rz.graph} graph "
            f"of n={n} agents{hint}: raise randomize.graph_param ({exc})"
        ) from None


def _check_packing(rz: Randomization, n: int, m: int, min_sep: float) -> None:
    """Room for ``n`` agents pairwise ``> min_sep`` apart in ``[-q0_range, q0_range]^m``: the
    volume bound first (balls of radius ``min_sep/2`` around the agents are disjoint and lie in
    the cube grown by ``min_sep/2``), then one trial of reset's sampler (1000 draws)."""
    from math import gamma, pi

    vol_ball = pi ** (m / 2) / gamma(m / 2 + 1) * (min_sep / 2) ** m
    need = ((n * vol_ball) ** (1.0 / m) - min_sep) / 2  # smallest q0_range by volume
    if rz.q0_range < need:
        raise ValueError(
            f"randomize.q0_range={rz.q0_range:.4g} is too small to place n={n} agents "
            f"{min_sep:.4g} apart in [-q0_range, q0_range]^{m} (volume bound: q0_range >= "
            f"{need:.4g}): raise randomize.q0_range or lower randomize.min_separation"
        )
    rng = np.random.default_rng(0)
    for _ in range(1000):
        q = rng.uniform(-rz.q0_range, rz.q0_range, (n, m))
        if mt.min_pair_distance(q) > min_sep:
            return
    raise ValueError(
        f"randomize.q0_range={rz.q0_range:.4g}: drawing n={n} agents uniformly in "
        f"[-q0_range, q0_range]^{m} gives no placement {min_sep:.4g} apart in 1000 draws "
        "(reset would fail): raise randomize.q0_range or lower randomize.min_separation"
    )


def random_graph(kind: str, n: int, param: float, rng: np.random.Generator) -> gr.Graph:
    if kind == "random_geometric":
        return gr.random_geometric(n, param, rng=rng, connected=True)
    if kind == "erdos_renyi":
        return gr.erdos_renyi(n, param, rng=rng, connected=True)
    if kind == "ladder":
        return gr.ladder(n)
    if kind == "star":
        return gr.star(n, center=int(rng.integers(n)))
    perm = rng.permutation(n)
    g = {"ring": gr.ring, "path": gr.path, "complete": gr.complete}[kind](n)
    return gr.from_adjacency(g.A[np.ix_(perm, perm)])
