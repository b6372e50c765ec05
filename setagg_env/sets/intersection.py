"""X_0 = ∩ X_i: ``Intersection`` (closed form for boxes, Dykstra otherwise), Assumption 1
(``check_assumption1``) and the regularity constant ρ.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from setagg_env._validate import positive, positive_int

if TYPE_CHECKING:  # annotations only; AgentSets imports this module
    from .agent_sets import AgentSets
from .convex import (
    Box,
    ConvexSet,
    HalfSpace,
    Polytope,
    Set,
    _chebyshev,
    _clip_halfplane,
    _close,
    _lp_feasible,
    _signed_area,
)
from .kernels import _norm

# --------------------------------------------------------------------------------------------
# the intersection X_0
# --------------------------------------------------------------------------------------------


def _set_list(sets: Iterable[Set] | AgentSets) -> list[Set]:
    """The sets of an :class:`AgentSets` (or any iterable of sets) as a list."""
    from .agent_sets import AgentSets  # (it imports this module)

    return list(sets.sets if isinstance(sets, AgentSets) else sets)


def _dykstra(
    x: np.ndarray, parts: Sequence[Set], tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    """Dykstra's algorithm for ``P_{∩ parts}(x)``, batched over ``x (N, m)``.

    Stops per point when one full cycle changes the iterate and every increment (the
    normal-cone components) by at most ``tol`` (max-norm); returns ``(y, iters)``.
    """
    y = x.copy()
    out = x.copy()
    idx = np.arange(len(x))
    inc = [np.zeros_like(x) for _ in parts]
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        y_old = y
        change = np.zeros(len(y))
        for i, s in enumerate(parts):
            z = y + inc[i]
            y = s.project(z)
            new = z - y
            change = np.maximum(change, np.max(np.abs(new - inc[i]), axis=-1))
            inc[i] = new
        done = np.maximum(change, np.max(np.abs(y - y_old), axis=-1)) <= tol
        if np.any(done):
            out[idx[done]] = y[done]
            keep = ~done
            idx, y = idx[keep], y[keep]
            inc = [v[keep] for v in inc]
            if idx.size == 0:
                return out, it
    if idx.size:
        warnings.warn(
            f"Dykstra: {idx.size} point(s) not converged to tol={tol} in max_iter={max_iter}",
            RuntimeWarning,
            stacklevel=3,
        )
        out[idx] = y
    return out, it


class Intersection(ConvexSet):
    """``X_0 = ∩ sets`` of closed convex sets.

    Internally the polyhedral sets merge into one (a :class:`Box` if all are boxes, else a
    :class:`Polytope`) and duplicates are dropped; ``project`` is then closed form (one part)
    or Dykstra's algorithm over the parts, batched over the leading axes of ``x``.
    """

    _type = "intersection"

    def __init__(self, sets: Iterable[Set] | AgentSets):
        sets = _set_list(sets)
        if not sets:
            raise ValueError("sets must be a non-empty sequence of sets, got []")
        for i, s in enumerate(sets):
            if not isinstance(s, Set):
                raise ValueError(f"sets[{i}] must be a Set, got {s!r}")
            if not s.is_convex:
                raise ValueError(
                    f"sets[{i}] must be convex, got {s!r}; use sets[{i}].convex_hull()"
                )
            if s.dim != sets[0].dim:
                raise ValueError(f"sets[{i}] must have dim {sets[0].dim}, got {s.dim} ({s!r})")
        self.sets = tuple(sets)
        self.dim = sets[0].dim
        seen: dict[str, Set] = {}
        for s in sets:
            key = repr(s.to_dict()) if not isinstance(s, Intersection) else str(id(s))
            seen.setdefault(key, s)
        uniq = list(seen.values())
        flat: list[Set] = []
        for s in uniq:
            flat.extend(s._parts if isinstance(s, Intersection) else [s])
        boxes = [s for s in flat if isinstance(s, Box)]
        poly = [s for s in flat if s._halfspaces() is not None]
        other = [s for s in flat if s._halfspaces() is None]
        self._empty_poly = False
        parts: list[Set] = []
        if poly and len(boxes) == len(poly):
            lo = np.max([b.lo for b in boxes], axis=0)
            hi = np.min([b.hi for b in boxes], axis=0)
            if np.any(lo > hi):
                self._empty_poly = True
                self._poly_hs = (
                    np.vstack([b._halfspaces()[0] for b in boxes]),
                    np.concatenate([b._halfspaces()[1] for b in boxes]),
                )
            else:
                parts.append(Box(lo, hi))
        elif len(poly) == 1:
            parts.append(poly[0])
        elif poly:
            A = np.vstack([s._halfspaces()[0] for s in poly])
            b = np.concatenate([s._halfspaces()[1] for s in poly])
            tol = min([getattr(s, "tol", 1e-10) for s in poly])
            P = Polytope(A, b, tol=tol, _check_empty=False)
            if not _lp_feasible(P._An, P._bn):
                self._empty_poly = True
            parts.append(P)
        parts.extend(other)
        self._parts = tuple(parts)
        self._polyhedral = not other
        self._cache: dict[str, Any] = {}

    def __repr__(self) -> str:
        return "Intersection([" + ", ".join(repr(s) for s in self.sets) + "])"

    def __len__(self) -> int:
        return len(self.sets)

    def _point_shape(self, x: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
        x = self._points(x)
        return x.reshape(-1, self.dim), x.shape

    def project(self, x: ArrayLike, tol: float = 1e-10, max_iter: int = 10000) -> np.ndarray:
        """``P_{X0}(x)``: closed form for one part (e.g. all boxes), Dykstra otherwise.

        ``tol``: Dykstra stops for a point once a full cycle changes its iterate and increments
        by at most ``tol``; ``max_iter`` cycles at most (then a ``RuntimeWarning``).
        """
        if self.is_empty():
            raise ValueError(f"cannot project onto an empty intersection: {self!r}")
        flat, shape = self._point_shape(x)
        if len(self._parts) == 1:
            return self._parts[0].project(flat).reshape(shape)
        y, _ = _dykstra(flat, self._parts, positive("tol", tol), positive_int("max_iter", max_iter))
        return y.reshape(shape)

    def offset(self, x: ArrayLike, tol: float = 1e-10, max_iter: int = 10000) -> np.ndarray:
        x = self._points(x)
        return x - self.project(x, tol, max_iter)

    def distance(self, x: ArrayLike, tol: float = 1e-10, max_iter: int = 10000) -> np.ndarray:
        return _norm(self.offset(x, tol, max_iter))

    def contains(self, x: ArrayLike, tol: float = 1e-9) -> np.ndarray:
        """Whether ``x`` lies (within ``tol``) in every set."""
        x = self._points(x)
        ok = np.ones(x.shape[:-1], dtype=bool)
        for s in self._parts if not self._empty_poly else self.sets:
            ok &= s.contains(x, tol)
        return ok

    def is_empty(self) -> bool:
        """Exact (LP) for polyhedral parts; for curved sets, cyclic projections from a central
        point, empty if the limit is more than ``1e-7 * size`` from some set."""
        if "empty" not in self._cache:
            if self._empty_poly:
                self._cache["empty"] = True
            elif len(self._parts) == 1:
                self._cache["empty"] = False
            else:
                start = np.mean([s._center() for s in self._parts], axis=0)[None]
                y = start
                for _ in range(20000):  # cyclic projections: into X0 if non-empty, else a cycle
                    y_old = y
                    for s in self._parts:
                        y = s.project(y)
                    if np.max(np.abs(y - y_old)) <= 1e-14 * (1.0 + np.max(np.abs(y))):
                        break
                lo, hi = self._box_bounds()
                scale = max(float(np.max(np.where(np.isfinite(hi - lo), hi - lo, 0.0))), 1.0)
                d = max(float(s.distance(y)[0]) for s in self._parts)
                self._cache["empty"] = d > 1e-7 * scale
        return self._cache["empty"]

    def _box_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(self.dim, -np.inf), np.full(self.dim, np.inf)
        for s in self._parts:
            a, b = s.bounds()
            lo, hi = np.maximum(lo, a), np.minimum(hi, b)
        return lo, hi

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """A bounding box: exact (LP) for the polyhedral part, intersected with the others'."""
        if "bounds" not in self._cache:
            self._cache["bounds"] = self._box_bounds()
        lo, hi = self._cache["bounds"]
        return lo.copy(), hi.copy()

    def chebyshev_point(self) -> np.ndarray:
        """A point inside: the Chebyshev centre (LP) if polyhedral, else the mean of projections
        of points spread around the sets (a convex combination of points of X_0)."""
        if self.is_empty():
            raise ValueError(f"the intersection is empty, no point inside: {self!r}")
        if "cheb" not in self._cache:
            p = self._parts[0]
            if self._polyhedral:
                A, b = p._halfspaces()  # type: ignore[misc]
                c = _chebyshev(A, b)
            else:
                c0 = np.mean([s._center() for s in self._parts], axis=0)
                lo, hi = self.bounds()
                span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
                rng = np.random.default_rng(0)
                u = rng.normal(size=(64, self.dim))
                u /= np.linalg.norm(u, axis=1, keepdims=True)
                pts = self.project(np.vstack([c0, c0 + u * span]))
                c = pts.mean(0)
            self._cache["cheb"] = c
        return self._cache["cheb"].copy()

    def translate(self, shift: ArrayLike) -> Intersection:
        return Intersection([s.translate(shift) for s in self.sets])

    def outline(self, num: int = 128) -> np.ndarray:
        """Closed polyline of the intersection of the sets' outlines (Sutherland-Hodgman)."""
        self._need_2d()
        if self.is_empty():
            return np.zeros((0, 2))
        return _intersect_outlines(self._outlines(num))

    def _outlines(self, num: int) -> list[np.ndarray]:
        lo, hi = self.bounds()
        pad = 1.0 + float(np.max(np.where(np.isfinite(hi - lo), hi - lo, 10.0)))
        window = (
            np.where(np.isfinite(lo), lo - pad, -10.0),
            np.where(np.isfinite(hi), hi + pad, 10.0),
        )
        outs = []
        for s in self._parts:
            if isinstance(s, HalfSpace | Polytope):
                outs.append(s.outline(num, window=window))
            else:
                outs.append(s.outline(num))
        return outs

    def to_dict(self) -> dict[str, Any]:
        return {"type": "intersection", "sets": [s.to_dict() for s in self.sets]}

    def _center(self) -> np.ndarray:
        return self.chebyshev_point()


def _ccw(P: np.ndarray) -> np.ndarray:
    return P[::-1] if len(P) >= 3 and _signed_area(P) < 0 else P


def _intersect_outlines(rings: Sequence[np.ndarray]) -> np.ndarray:
    """Sutherland-Hodgman: exact intersection of convex polygonal rings (closed). X_0's parts
    are convex, so this is the whole story (no optional geometry library)."""
    P = _ccw(np.asarray(rings[0])[:-1])
    for ring in rings[1:]:
        Q = _ccw(np.asarray(ring)[:-1])
        e = np.roll(Q, -1, axis=0) - Q
        for q, ed in zip(Q, e, strict=True):
            if np.any(ed != 0):
                a = np.array([ed[1], -ed[0]])
                P = _clip_halfplane(P, a, float(a @ q))
    return _close(P) if len(P) else np.zeros((0, 2))


def check_assumption1(sets: Iterable[Set] | AgentSets) -> Intersection:
    """Check Assumption 1 and return ``X_0``: every set convex, X_0 non-empty and bounded.

    Raises ``ValueError`` naming the offending agent (non-convex), a minimal subset of sets
    with empty intersection (a pair when one exists), or the unboundedness of X_0.
    """
    sets = _set_list(sets)
    for i, s in enumerate(sets):
        if not isinstance(s, Set):
            raise ValueError(f"sets[{i}] must be a Set, got {s!r}")
        if not s.is_convex:
            raise ValueError(
                f"Assumption 1: the set of agent {i} (sets[{i}] = {s!r}) is not convex; "
                f"use sets[{i}].convex_hull() (or AgentSets.convex_hulls())"
            )
    X0 = Intersection(sets)
    if X0.is_empty():
        bad = None
        for i, j in itertools.combinations(range(len(sets)), 2):
            if Intersection([sets[i], sets[j]]).is_empty():
                bad = [i, j]
                break
        if bad is None:  # deletion filter: a minimal infeasible subset
            bad = list(range(len(sets)))
            for i in list(bad):
                trial = [k for k in bad if k != i]
                if trial and Intersection([sets[k] for k in trial]).is_empty():
                    bad = trial
        names = ", ".join(f"sets[{k}] = {sets[k]!r}" for k in bad)
        what = "pairwise" if len(bad) == 2 else f"{len(bad)}-wise"
        raise ValueError(f"Assumption 1: X_0 is empty: the {what} intersection of {names} is empty")
    if not X0.is_bounded():
        lo, hi = X0.bounds()
        raise ValueError(
            "Assumption 1: X_0 must be bounded, but the intersection of all "
            f"{len(sets)} sets is unbounded (bounding box lo={lo.tolist()}, hi={hi.tolist()}); "
            "add a bounded set (Ball, Box, ...)"
        )
    return X0


def regularity_constant(
    sets: Iterable[Set] | AgentSets,
    samples: int = 2000,
    seed: int = 0,
    scales: Sequence[float] = (1e-3, 1e-2, 0.1, 1.0, 10.0),
    return_scales: bool = False,
) -> float | tuple[float, dict[float, float]]:
    """Estimate rho in ``||x||_{X0} <= rho max_i ||x||_{Xi}`` (linear regularity).

    Samples ``samples`` points split over ``scales`` (fractions of the diameter of X_0's bounding
    box): half near boundary points of X_0, half on shells around its Chebyshev point. Returns
    the largest ratio seen (``>= 1``), and with ``return_scales`` also the max per scale.
    A lower bound on the true rho.
    """
    samples = positive_int("samples", samples)
    sets = _set_list(sets)
    X0 = check_assumption1(sets)
    with warnings.catch_warnings():  # near-tangent sets: Dykstra is slow, ratios still bounds
        warnings.simplefilter("ignore", RuntimeWarning)
        return _regularity(X0, sets, samples, seed, scales, return_scales)


def _regularity(
    X0: Intersection,
    sets: list[Set],
    samples: int,
    seed: int,
    scales: Sequence[float],
    return_scales: bool,
) -> float | tuple[float, dict[float, float]]:
    from .agent_sets import AgentSets  # (it imports this module)

    agents = AgentSets(sets)
    m = X0.dim
    lo, hi = X0.bounds()
    diam = max(float(np.linalg.norm(hi - lo)), 1e-12)
    c = X0.chebyshev_point()
    rng = np.random.default_rng(seed)
    per = max(samples // len(scales), 2)

    def unit(k: int) -> np.ndarray:
        u = rng.normal(size=(k, m))
        return u / np.linalg.norm(u, axis=1, keepdims=True)

    base = X0.project(c + 2.0 * diam * unit(per // 2))
    rho, per_scale = 1.0, {}
    for s in scales:
        s = positive("scales", s)
        r = s * diam
        x = np.vstack(
            [
                base + r * rng.random((len(base), 1)) * unit(len(base)),
                c + (0.5 * diam + r) * unit(per - per // 2),
            ]
        )
        di = agents.distance(np.broadcast_to(x[:, None, :], (len(x), len(sets), m))).max(-1)
        d0 = X0.distance(x)
        ok = di > 1e-9 * diam
        ratio = float(np.max(d0[ok] / di[ok])) if np.any(ok) else 1.0
        per_scale[float(s)] = max(ratio, 1.0)
        rho = max(rho, ratio)
    return (rho, per_scale) if return_scales else rho
