"""Local sets X_i, their projections, and the group target X_0 = ∩ X_i.

Every set ``S`` has ``dim``, ``is_convex``, ``project(x)`` ``(..., dim) -> (..., dim)`` (a nearest
point), ``offset(x) = x - project(x)``, ``distance(x)``, ``contains(x, tol)``, ``translate(shift)``,
``outline(num)`` (2-D), ``bounds()`` and ``to_dict()``; :func:`set_from_dict` inverts ``to_dict``.

Each set type has a *kernel* that projects ``(..., k, dim)`` points onto ``k`` sets of that type at
once, from stacked parameters. A single set uses its kernel with ``k = 1``; :class:`AgentSets`
groups the agents' sets by type and runs one kernel per type, so nothing loops over agents or
points (only over set types, iterations and constraints).

NaN rule (docs/spec.md §7): the methods of a set (``project``, ``offset``, ``distance``,
``contains``, X_0's included) are public entry points and refuse NaN/inf points with a
``ValueError`` naming ``x``; :class:`AgentSets` and the kernels are the batched inner loop of
every integrator and pass NaN through (NaN in, NaN out), checking only shapes.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from setagg_env._validate import as_array, finite_points, positive, positive_int


def linprog(*args: Any, **kwargs: Any) -> Any:
    """``scipy.optimize.linprog``, imported on first use (it costs ~10 MB of memory at import)."""
    from scipy.optimize import linprog as _linprog

    return _linprog(*args, **kwargs)


def ConvexHull(points: Any) -> Any:  # noqa: N802 - scipy's name
    """``scipy.spatial.ConvexHull``, imported on first use."""
    from scipy.spatial import ConvexHull as _hull

    return _hull(points)


__all__ = [
    "Set",
    "ConvexSet",
    "NonConvexSet",
    "Ball",
    "Box",
    "HalfSpace",
    "Polytope",
    "ConvexPolygon",
    "Ellipsoid",
    "Ellipse",
    "Annulus",
    "Polygon",
    "Intersection",
    "AgentSets",
    "convex_hull",
    "set_from_dict",
    "check_assumption1",
    "regularity_constant",
]

_EPS = 1e-300


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _fmt(a: np.ndarray) -> str:
    return str(np.round(np.asarray(a, dtype=np.float64), 6).tolist())


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


# --------------------------------------------------------------------------------------------
# kernels: batched projection onto k sets of one type, x (..., k, m)
# --------------------------------------------------------------------------------------------


def ball_offset_factor(sq, radius):
    """``1 − r / max(‖d‖, r)`` from ``sq = ‖d‖²``, ``d = x − c``: the ball's offset is ``factor·d``
    (0 inside; the max keeps the centre finite). Elementwise: the one implementation, used on
    arrays by the ball kernel and on scalars by the compiled core (:mod:`setagg_env._fast`)."""
    return 1.0 - radius / np.maximum(np.sqrt(sq), radius)


def box_project(x, lo, hi):
    """``clip(x, lo, hi)`` per coordinate: the box's projection, elementwise (arrays or scalars)."""
    return np.minimum(np.maximum(x, lo), hi)


class _Kernel:
    """Projection onto ``k`` stacked sets of one type: ``x (..., k, m) -> (..., k, m)``."""

    def __init__(self, sets: Sequence[Set]):
        self.k = len(sets)
        self.m = sets[0].dim

    def project(self, x: np.ndarray) -> np.ndarray:
        return x - self.offset(x)

    def offset(self, x: np.ndarray) -> np.ndarray:
        return x - self.project(x)

    def distance(self, x: np.ndarray) -> np.ndarray:
        return _norm(self.offset(x))

    def contains(self, x: np.ndarray, tol: float) -> np.ndarray:
        return self.distance(x) <= tol


class _GenericKernel(_Kernel):
    """Fallback for set types without a batched kernel: loops over those sets."""

    def __init__(self, sets: Sequence[Set]):
        super().__init__(sets)
        self.sets = list(sets)

    def project(self, x: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        for j, s in enumerate(self.sets):
            out[..., j, :] = s.project(x[..., j, :])
        return out


class _BallKernel(_Kernel):
    def __init__(self, sets: Sequence[Ball]):
        super().__init__(sets)
        self.c = np.stack([s.center for s in sets])
        self.r = np.array([s.radius for s in sets])

    def offset(self, x: np.ndarray) -> np.ndarray:
        # hot path: few ufuncs, all in place; max(n, r) keeps the centre finite (factor 0)
        d = x - self.c
        if self.m == 2:
            sq = d * d
            f = sq[..., 0] + sq[..., 1]
            d0, d1 = d[..., 0], d[..., 1]
        else:
            f = np.einsum("...i,...i->...", d, d)
        f = ball_offset_factor(f, self.r)
        if self.m == 2:
            d0 *= f
            d1 *= f
        else:
            d *= f[..., None]
        return d

    def project(self, x: np.ndarray) -> np.ndarray:
        d = x - self.c
        n = np.maximum(_norm(d), _EPS)
        return self.c + d * np.minimum(1.0, self.r / n)[..., None]

    def distance(self, x: np.ndarray) -> np.ndarray:
        return np.maximum(_norm(x - self.c) - self.r, 0.0)


class _BoxKernel(_Kernel):
    def __init__(self, sets: Sequence[Box]):
        super().__init__(sets)
        self.lo = np.stack([s.lo for s in sets])
        self.hi = np.stack([s.hi for s in sets])

    def project(self, x: np.ndarray) -> np.ndarray:
        return box_project(x, self.lo, self.hi)

    def contains(self, x: np.ndarray, tol: float) -> np.ndarray:
        return np.all((x >= self.lo - tol) & (x <= self.hi + tol), axis=-1) | (
            self.distance(x) <= tol
        )


class _HalfSpaceKernel(_Kernel):
    def __init__(self, sets: Sequence[HalfSpace]):
        super().__init__(sets)
        self.a = np.stack([s._an for s in sets])
        self.b = np.array([s._bn for s in sets])

    def offset(self, x: np.ndarray) -> np.ndarray:
        v = np.maximum(np.einsum("...i,...i->...", x, self.a) - self.b, 0.0)
        return v[..., None] * self.a


def _pinv_psd(G: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """Pseudo-inverse of a stack of symmetric PSD matrices ``(N, m, m)``."""
    w, V = np.linalg.eigh(G)
    keep = w > rtol * np.maximum(w[..., -1:], 1.0)
    winv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    return np.einsum("nij,nj,nkj->nik", V, winv, V)


def _eq_project(
    x: np.ndarray, A: np.ndarray, b: np.ndarray, mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Projection onto ``{A_act y = b_act}`` and its min-norm multipliers (zero off ``mask``)."""
    Am = A * mask[..., None]
    r = np.einsum("npm,nm->np", Am, x) - b * mask
    Gp = _pinv_psd(np.einsum("npi,npj->nij", Am, Am))
    step = np.einsum("nij,nj->ni", Gp, np.einsum("npm,np->nm", Am, r))
    lam = np.einsum("npm,nm->np", Am, np.einsum("nij,nj->ni", Gp, step))
    return x - step, lam


def _active_set(
    x: np.ndarray, A: np.ndarray, b: np.ndarray, mask: np.ndarray, tol: float, rounds: int
) -> tuple[np.ndarray, np.ndarray]:
    """Batched active-set iteration from the working sets ``mask (n, p)``.

    Each round solves the equality-constrained projection for every point's working set, then
    per point drops the constraint with the most negative multiplier or, if none, adds the most
    violated one; accepted where the KKT conditions hold at ``tol``. Returns ``(ok, y)``.
    """
    n, p = mask.shape
    mask = mask.copy()
    ok = np.zeros(n, dtype=bool)
    y = x.copy()
    idx = np.arange(n)  # unresolved points; arrays below are compressed to them
    for _ in range(rounds):
        yr, lam = _eq_project(x, A, b, mask)
        res = np.einsum("npm,nm->np", A, yr) - b
        consistent = np.abs(res * mask).max(-1) <= tol
        neg = lam.min(-1) < -tol
        good = (res.max(-1) <= tol) & ~neg & consistent
        y[idx[good]] = yr[good]
        ok[idx[good]] = True
        keep = ~good
        if not keep.any():
            break
        idx, x, A, b, mask = idx[keep], x[keep], A[keep], b[keep], mask[keep]
        lam, res, neg = lam[keep], res[keep], neg[keep]
        rows = np.arange(len(idx))
        mask[rows[neg], np.argmin(lam[neg], axis=1)] = False
        add = ~neg
        mask[rows[add], np.argmax(np.where(mask[add], -np.inf, res[add]), axis=1)] = True
    return ok, y


def _polytope_project(
    x: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    agent: np.ndarray,
    tol: float,
    max_iter: int,
    check_every: int = 4,
) -> np.ndarray:
    """Project points ``x (N, m)`` onto ``{y: A[agent] y <= b[agent]}``; rows of ``A`` unit or 0.

    First a few rounds of a batched active-set iteration (:func:`_active_set`, exact, enough for
    almost all points in low dimension); the rest by Hildreth's method (exact coordinate ascent
    on the dual, i.e. Dykstra over the half-spaces), vectorized over points and looping over
    sweeps and constraints. Every ``check_every`` sweeps
    the active set read off the multipliers is polished by an exact equality-constrained
    projection and accepted where it passes the KKT test at ``tol``; points leave the working set
    once accepted. Points still unresolved after ``max_iter`` sweeps keep the Hildreth iterate
    (a ``RuntimeWarning`` is issued).
    """
    y = x.copy()
    p = A.shape[1]
    viol = np.einsum("npm,nm->np", A[agent], x) - b[agent]
    todo = np.nonzero(viol.max(-1) > 0.0)[0]
    if todo.size == 0:
        return y
    xs, As, bs = x[todo], A[agent[todo]], b[agent[todo]]
    n0, m = len(todo), x.shape[1]
    mask = np.zeros((n0, p), dtype=bool)
    mask[np.arange(n0), np.argmax(viol[todo], axis=1)] = True
    ok, ys = _active_set(xs, As, bs, mask, tol, rounds=4 * m + 8)
    y[todo[ok]] = ys[ok]
    keep = ~ok
    todo, xs, As, bs = todo[keep], xs[keep], As[keep], bs[keep]
    lam = np.zeros(bs.shape)
    yw = xs.copy()
    top = min(m, p)
    for it in range(1, max_iter + 1):
        if todo.size == 0:
            return y
        for j in range(p):
            aj = As[:, j]
            new = np.maximum(lam[:, j] + np.einsum("nm,nm->n", aj, yw) - bs[:, j], 0.0)
            yw -= (new - lam[:, j])[:, None] * aj
            lam[:, j] = new
        if it % check_every == 0 or it == max_iter:
            big = np.argpartition(-lam, top - 1, axis=1)[:, :top]
            mask = np.zeros(lam.shape, dtype=bool)
            np.put_along_axis(mask, big, True, axis=1)
            ok, ys = _active_set(xs, As, bs, mask & (lam > 0.0), tol, rounds=2 * m + 2)
            y[todo[ok]] = ys[ok]
            keep = ~ok
            todo, xs, As, bs = todo[keep], xs[keep], As[keep], bs[keep]
            lam, yw = lam[keep], yw[keep]
    if todo.size:
        warnings.warn(
            f"Polytope projection: {todo.size} point(s) not converged to tol={tol} in "
            f"max_iter={max_iter} sweeps; returning the last iterate",
            RuntimeWarning,
            stacklevel=3,
        )
        y[todo] = yw
    return y


class _PolytopeKernel(_Kernel):
    def __init__(self, sets: Sequence[Polytope]):
        super().__init__(sets)
        p = max(s._An.shape[0] for s in sets)
        self.A = np.zeros((self.k, p, self.m))
        self.b = np.ones((self.k, p))  # padding rows 0 . x <= 1: never active
        for j, s in enumerate(sets):
            q = s._An.shape[0]
            self.A[j, :q] = s._An
            self.b[j, :q] = s._bn
        self.tol = min(s.tol for s in sets)
        self.max_iter = max(s.max_iter for s in sets)

    def project(self, x: np.ndarray) -> np.ndarray:
        shape = x.shape
        flat = x.reshape(-1, self.m)
        agent = np.tile(np.arange(self.k), flat.shape[0] // self.k)
        return _polytope_project(flat, self.A, self.b, agent, self.tol, self.max_iter).reshape(
            shape
        )


def segment_param(wx, wy, ex, ey, l2s):
    """Clipped parameter ``t ∈ [0, 1]`` of the point nearest to ``w`` on the segment ``t·e``
    (``l2s = ‖e‖²``, 1 for a degenerate edge). Elementwise: used on arrays by the polygon
    kernels here and on scalars by the compiled env (:mod:`setagg_env._fast_env`)."""
    return np.minimum(np.maximum((wx * ex + wy * ey) / l2s, 0.0), 1.0)


def edge_cross(wx, wy, ex, ey):
    """``e × w``: ≥ 0 when ``w`` lies left of the edge (inside a CCW polygon's half-plane)."""
    return ex * wy - ey * wx


def _segments_nearest(x: np.ndarray, P0: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Nearest point to ``x (..., k, 2)`` on the segments ``P0 + t E`` ``(k, K, 2)``."""
    L2 = np.einsum("kei,kei->ke", E, E)
    L2s = np.where(L2 > 0, L2, 1.0)
    w = x[..., None, :] - P0  # (..., k, K, 2)
    t = segment_param(w[..., 0], w[..., 1], E[..., 0], E[..., 1], L2s)
    pts = P0 + t[..., None] * E
    d2 = np.einsum("...i,...i->...", x[..., None, :] - pts, x[..., None, :] - pts)
    best = np.argmin(d2, axis=-1)
    return np.take_along_axis(pts, best[..., None, None], axis=-2)[..., 0, :]


def _stack_rings(sets: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Closed vertex rings padded to a common length by repeating the first vertex."""
    K = max(len(s.vertices) for s in sets) + 1
    V = np.empty((len(sets), K, 2))
    for j, s in enumerate(sets):
        v = s.vertices
        V[j, : len(v)] = v
        V[j, len(v) :] = v[0]
    P0 = V[:, :-1]
    return P0, V[:, 1:] - P0


class _ConvexPolygonKernel(_Kernel):
    def __init__(self, sets: Sequence[ConvexPolygon]):
        super().__init__(sets)
        self.P0, self.E = _stack_rings(sets)

    def project(self, x: np.ndarray) -> np.ndarray:
        w = x[..., None, :] - self.P0
        inside = np.all(edge_cross(w[..., 0], w[..., 1], self.E[..., 0], self.E[..., 1]) >= 0.0, -1)
        if inside.all():
            return x.copy()
        # nearest boundary points for the outside points only (a point and its set's ring)
        xb = np.broadcast_to(x, inside.shape + (2,))
        sel = np.nonzero(~inside)
        j = sel[-1]
        xo = xb[sel]  # (M, 2)
        P0, E = self.P0[j], self.E[j]  # (M, K, 2)
        L2 = np.einsum("mki,mki->mk", E, E)
        wo = xo[:, None, :] - P0
        t = segment_param(wo[..., 0], wo[..., 1], E[..., 0], E[..., 1], np.where(L2 > 0, L2, 1.0))
        pts = P0 + t[..., None] * E
        d = xo[:, None, :] - pts
        best = np.argmin(np.einsum("mki,mki->mk", d, d), axis=-1)
        out = np.array(xb, dtype=np.float64, copy=True)
        out[sel] = pts[np.arange(len(j)), best]
        return out


class _PolygonKernel(_Kernel):
    def __init__(self, sets: Sequence[Polygon]):
        super().__init__(sets)
        self.P0, self.E = _stack_rings(sets)

    def inside(self, x: np.ndarray) -> np.ndarray:
        """Even-odd rule (points exactly on the boundary may go either way)."""
        y0 = self.P0[..., 1]
        y1 = y0 + self.E[..., 1]
        px, py = x[..., None, 0], x[..., None, 1]
        crosses = (y0 > py) != (y1 > py)
        dy = np.where(self.E[..., 1] != 0, self.E[..., 1], 1.0)
        xint = self.P0[..., 0] + (py - y0) * self.E[..., 0] / dy
        return (np.count_nonzero(crosses & (px < xint), axis=-1) % 2) == 1

    def project(self, x: np.ndarray) -> np.ndarray:
        return np.where(self.inside(x)[..., None], x, _segments_nearest(x, self.P0, self.E))


class _EllipsoidKernel(_Kernel):
    def __init__(self, sets: Sequence[Ellipsoid]):
        super().__init__(sets)
        self.c = np.stack([s.center for s in sets])
        self.R = np.stack([s.rotation for s in sets])
        self.a2 = np.stack([s.semi_axes for s in sets]) ** 2

    def project(self, x: np.ndarray, max_iter: int = 100) -> np.ndarray:
        z = np.einsum("kji,...kj->...ki", self.R, x - self.c)  # axis frame
        a2 = self.a2
        g = np.sqrt(a2) * z  # the secular equation sum (g_i / (a2_i + t))^2 = 1
        outside = np.einsum("...i,...i->...", z * z, 1.0 / a2) > 1.0
        t = np.zeros(z.shape[:-1])
        # Newton on phi(t) = 1 - 1/||g/(a2+t)||: convex, decreasing, so from t = 0 the
        # iterates increase monotonically to the root (Moré-Sorensen); quadratic and robust.
        for _ in range(max_iter):
            den = a2 + t[..., None]
            w = g / den
            s = np.maximum(_norm(w), _EPS)
            ds = -np.einsum("...i,...i->...", w, w / den) / s
            step = np.where(outside, -(s * s - s) / np.minimum(ds, -_EPS), 0.0)
            t = np.maximum(t + step, 0.0)
            if np.all(np.abs(step) <= 1e-15 * (1.0 + t)):
                break
        u = a2 * z / (a2 + t[..., None])
        u = np.where(outside[..., None], u, z)
        return self.c + np.einsum("kij,...kj->...ki", self.R, u)


class _AnnulusKernel(_Kernel):
    def __init__(self, sets: Sequence[Annulus]):
        super().__init__(sets)
        self.c = np.stack([s.center for s in sets])
        self.r_in = np.array([s.r_in for s in sets])
        self.r_out = np.array([s.r_out for s in sets])
        self.e1 = np.zeros(self.m)
        self.e1[0] = 1.0

    def project(self, x: np.ndarray) -> np.ndarray:
        d = x - self.c
        sc = np.max(np.abs(d), axis=-1, keepdims=True)  # rescale: no underflow near the centre
        sc = np.where(sc > 0, sc, 1.0)
        u = d / sc
        n = _norm(u)
        zero = n == 0.0
        u = np.where(zero[..., None], self.e1, u)
        n = np.where(zero, 1.0, n)
        rr = np.clip(n * sc[..., 0], self.r_in, self.r_out)  # target radius
        y = self.c + u * (rr / n)[..., None]
        keep = (rr == n * sc[..., 0]) & ~zero | (zero & (self.r_in == 0.0))  # inside: x itself
        return np.where(keep[..., None], x, y)


# --------------------------------------------------------------------------------------------
# sets
# --------------------------------------------------------------------------------------------


class Set:
    """A closed set in R^dim with a (nearest-point) projection."""

    dim: int
    is_convex: ClassVar[bool] = True
    _type: ClassVar[str] = "set"
    _kernel_cls: ClassVar[type[_Kernel]] = _GenericKernel

    @property
    def _kern(self) -> _Kernel:
        k = self.__dict__.get("_kernel_cache")
        if k is None:
            k = self._kernel_cls([self])
            self.__dict__["_kernel_cache"] = k
        return k

    def _points(self, x: ArrayLike) -> np.ndarray:
        # the public boundary: shape and finiteness checked (NaN refused, docs/spec.md §7)
        return finite_points("x", x, self.dim)

    def project(self, x: ArrayLike) -> np.ndarray:
        """A nearest point of the set, ``(..., dim) -> (..., dim)``."""
        x = self._points(x)
        return self._kern.project(x[..., None, :])[..., 0, :]

    def offset(self, x: ArrayLike) -> np.ndarray:
        """``x - project(x)`` (half the gradient of the squared distance for convex sets)."""
        x = self._points(x)
        return self._kern.offset(x[..., None, :])[..., 0, :]

    def distance(self, x: ArrayLike) -> np.ndarray:
        """``||x||_S``, shape ``(...)``."""
        x = self._points(x)
        return self._kern.distance(x[..., None, :])[..., 0]

    def contains(self, x: ArrayLike, tol: float = 1e-9) -> np.ndarray:
        """Whether ``distance(x) <= tol``, bool ``(...)``."""
        x = self._points(x)
        return self._kern.contains(x[..., None, :], tol)[..., 0]

    def translate(self, shift: ArrayLike) -> Set:
        """A new set of the same type moved by ``shift (dim,)``."""
        raise NotImplementedError

    def _shift(self, shift: ArrayLike) -> np.ndarray:
        return as_array("shift", shift, shape=(self.dim,))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` of a bounding box (``±inf`` where unbounded)."""
        raise NotImplementedError

    def is_bounded(self) -> bool:
        """Whether ``bounds()`` is finite."""
        lo, hi = self.bounds()
        return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))

    def outline(self, num: int = 128) -> np.ndarray:
        """Closed polyline ``(K, 2)`` (first point repeated last) for drawing; 2-D only."""
        raise NotImplementedError

    def _need_2d(self) -> None:
        if self.dim != 2:
            raise ValueError(f"outline needs a 2-D set, got dim={self.dim} for {self!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data description; :func:`set_from_dict` inverts it."""
        raise NotImplementedError

    def _center(self) -> np.ndarray:
        lo, hi = self.bounds()
        return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)

    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, b)`` if the set is polyhedral, else ``None``."""
        return None


class ConvexSet(Set):
    """A closed convex set: the projection is unique."""

    is_convex: ClassVar[bool] = True


class NonConvexSet(Set):
    """A closed non-convex set: ``project`` returns *a* nearest point."""

    is_convex: ClassVar[bool] = False

    def convex_hull(self) -> ConvexSet:
        """The closed convex hull (the paper's fix for non-convex sets)."""
        raise NotImplementedError


def _circle(center: np.ndarray, r: float, num: int) -> np.ndarray:
    th = np.linspace(0.0, 2.0 * np.pi, num + 1)
    pts = center + r * np.stack([np.cos(th), np.sin(th)], axis=-1)
    pts[-1] = pts[0]
    return pts


def _close(v: np.ndarray) -> np.ndarray:
    return np.vstack([v, v[:1]])


class Ball(ConvexSet):
    """Closed ball ``{x: ||x - center|| <= radius}`` (the paper's closed disks)."""

    _type = "ball"
    _kernel_cls = _BallKernel

    def __init__(self, center: ArrayLike, radius: float):
        self.center = _frozen(as_array("center", center, ndim=1))
        if self.center.size == 0:
            raise ValueError(f"center must be non-empty, got {center!r}")
        self.radius = positive("radius", radius)
        self.dim = self.center.size

    def __repr__(self) -> str:
        return f"Ball(center={_fmt(self.center)}, radius={self.radius:g})"

    def translate(self, shift: ArrayLike) -> Ball:
        return Ball(self.center + self._shift(shift), self.radius)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.center - self.radius, self.center + self.radius

    def outline(self, num: int = 128) -> np.ndarray:
        self._need_2d()
        return _circle(self.center, self.radius, positive_int("num", num, 3))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "ball", "center": self.center.tolist(), "radius": self.radius}

    def _center(self) -> np.ndarray:
        return self.center.copy()


class Box(ConvexSet):
    """Axis-aligned box ``{x: lo <= x <= hi}``."""

    _type = "box"
    _kernel_cls = _BoxKernel

    def __init__(self, lo: ArrayLike, hi: ArrayLike):
        lo_a = as_array("lo", lo, ndim=1)
        hi_a = as_array("hi", hi, shape=lo_a.shape)
        if lo_a.size == 0:
            raise ValueError(f"lo must be non-empty, got {lo!r}")
        if np.any(lo_a > hi_a):
            raise ValueError(
                f"lo must be <= hi elementwise, got lo={lo_a.tolist()}, hi={hi_a.tolist()}"
            )
        self.lo, self.hi = _frozen(lo_a), _frozen(hi_a)
        self.dim = lo_a.size

    def __repr__(self) -> str:
        return f"Box(lo={_fmt(self.lo)}, hi={_fmt(self.hi)})"

    def translate(self, shift: ArrayLike) -> Box:
        s = self._shift(shift)
        return Box(self.lo + s, self.hi + s)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo.copy(), self.hi.copy()

    def outline(self, num: int = 128) -> np.ndarray:
        self._need_2d()
        (x0, y0), (x1, y1) = self.lo, self.hi
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])

    def to_dict(self) -> dict[str, Any]:
        return {"type": "box", "lo": self.lo.tolist(), "hi": self.hi.tolist()}

    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        eye = np.eye(self.dim)
        return np.vstack([eye, -eye]), np.concatenate([self.hi, -self.lo])


def _window(window: tuple[ArrayLike, ArrayLike] | None) -> np.ndarray:
    """The clip window of unbounded 2-D sets as a CCW square ring."""
    lo, hi = (np.full(2, -10.0), np.full(2, 10.0)) if window is None else map(np.asarray, window)
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], dtype=float)


def _clip_halfplane(P: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """Sutherland-Hodgman: the polygon ``P (K, 2)`` (open ring) clipped to ``a . x <= b``."""
    if len(P) == 0:
        return P
    d = P @ a - b
    out = []
    for i in range(len(P)):
        j = (i + 1) % len(P)
        if d[i] <= 0:
            out.append(P[i])
        if (d[i] < 0 < d[j]) or (d[j] < 0 < d[i]):
            out.append(P[i] + d[i] / (d[i] - d[j]) * (P[j] - P[i]))
    return np.array(out).reshape(-1, 2)


def _clip_polytope(A: np.ndarray, b: np.ndarray, window: np.ndarray) -> np.ndarray:
    P = window
    for a, bb in zip(A, b, strict=True):
        P = _clip_halfplane(P, a, bb)
    return P


class HalfSpace(ConvexSet):
    """Closed half-space ``{x: a . x <= b}``."""

    _type = "halfspace"
    _kernel_cls = _HalfSpaceKernel

    def __init__(self, a: ArrayLike, b: float):
        a_arr = as_array("a", a, ndim=1)
        nrm = float(np.linalg.norm(a_arr))
        if a_arr.size == 0 or nrm == 0.0:
            raise ValueError(f"a must be a non-zero vector, got {a!r}")
        self.a = _frozen(a_arr)
        self.b = float(as_array("b", b, shape=()))
        self._an, self._bn = self.a / nrm, self.b / nrm
        self.dim = a_arr.size

    def __repr__(self) -> str:
        return f"HalfSpace(a={_fmt(self.a)}, b={self.b:g})"

    def translate(self, shift: ArrayLike) -> HalfSpace:
        return HalfSpace(self.a, self.b + float(self.a @ self._shift(shift)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(self.dim, -np.inf), np.full(self.dim, np.inf)
        nz = np.nonzero(self.a)[0]
        if nz.size == 1:
            i = nz[0]
            if self.a[i] > 0:
                hi[i] = self.b / self.a[i]
            else:
                lo[i] = self.b / self.a[i]
        return lo, hi

    def outline(
        self, num: int = 128, window: tuple[ArrayLike, ArrayLike] | None = None
    ) -> np.ndarray:
        """Clipped to ``window = (lo, hi)`` (default ``[-10, 10]^2``)."""
        self._need_2d()
        return _close(_clip_halfplane(_window(window), self.a, self.b))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "halfspace", "a": self.a.tolist(), "b": self.b}

    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        return self.a[None, :].copy(), np.array([self.b])

    def _center(self) -> np.ndarray:
        return self._an * min(self._bn, 0.0)


def _lp_bounds(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = A.shape[1]
    lo, hi = np.full(m, -np.inf), np.full(m, np.inf)
    for i in range(m):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(m)
            c[i] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * m, method="highs")
            if res.status == 0:
                out[i] = res.x[i]
    return lo, hi


def _lp_feasible(A: np.ndarray, b: np.ndarray) -> bool:
    m = A.shape[1]
    res = linprog(np.zeros(m), A_ub=A, b_ub=b, bounds=[(None, None)] * m, method="highs")
    return res.status != 2


def _chebyshev(A: np.ndarray, b: np.ndarray, r_max: float = 1e6) -> np.ndarray:
    m = A.shape[1]
    nrm = np.linalg.norm(A, axis=1)
    c = np.zeros(m + 1)
    c[-1] = -1.0
    res = linprog(
        c,
        A_ub=np.hstack([A, nrm[:, None]]),
        b_ub=b,
        bounds=[(None, None)] * m + [(0.0, r_max)],
        method="highs",
    )
    if res.status != 0:
        raise ValueError("the polyhedron is empty: no Chebyshev point")
    return res.x[:m]


class Polytope(ConvexSet):
    """Polyhedron ``{x: A x <= b}`` (H-form, any dim, possibly unbounded).

    ``project`` solves the projection QP for all points at once (Hildreth's dual coordinate
    ascent with exact active-set polishing, see :func:`_polytope_project`); ``tol`` is the KKT
    tolerance (constraint violation and multiplier sign, in distance units since rows are
    normalized) and ``max_iter`` the maximum number of sweeps over the constraints.
    """

    _type = "polytope"
    _kernel_cls = _PolytopeKernel

    def __init__(
        self,
        A: ArrayLike,
        b: ArrayLike,
        tol: float = 1e-10,
        max_iter: int = 5000,
        *,
        _check_empty: bool = True,
    ):
        A_arr = as_array("A", A, ndim=2)
        b_arr = as_array("b", b, shape=(A_arr.shape[0],))
        if A_arr.shape[0] == 0 or A_arr.shape[1] == 0:
            raise ValueError(f"A must have at least one row and column, got shape {A_arr.shape}")
        nrm = np.linalg.norm(A_arr, axis=1)
        if np.any(nrm == 0):
            raise ValueError(
                f"A must have non-zero rows, got zero row(s) {np.nonzero(nrm == 0)[0].tolist()}"
            )
        self.A, self.b = _frozen(A_arr), _frozen(b_arr)
        self._An, self._bn = A_arr / nrm[:, None], b_arr / nrm
        self.tol = positive("tol", tol)
        self.max_iter = positive_int("max_iter", max_iter)
        self.dim = A_arr.shape[1]
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        if _check_empty and not _lp_feasible(self._An, self._bn):
            raise ValueError(f"A, b must describe a non-empty polytope, got {self!r} (infeasible)")

    def __repr__(self) -> str:
        return f"Polytope(A={_fmt(self.A)}, b={_fmt(self.b)})"

    def translate(self, shift: ArrayLike) -> Polytope:
        return Polytope(self.A, self.b + self.A @ self._shift(shift), self.tol, self.max_iter)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self._bounds is None:
            self._bounds = _lp_bounds(self._An, self._bn)
        return self._bounds[0].copy(), self._bounds[1].copy()

    def outline(
        self, num: int = 128, window: tuple[ArrayLike, ArrayLike] | None = None
    ) -> np.ndarray:
        """Vertices (clipped to ``window`` (default ``[-10, 10]^2``) if unbounded), closed."""
        self._need_2d()
        if window is None and self.is_bounded():
            lo, hi = self.bounds()
            pad = 1.0 + np.abs(hi - lo).max()
            window = (lo - pad, hi + pad)
        return _close(_clip_polytope(self._An, self._bn, _window(window)))

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "polytope",
            "A": self.A.tolist(),
            "b": self.b.tolist(),
            "tol": self.tol,
            "max_iter": self.max_iter,
        }

    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        return self._An.copy(), self._bn.copy()

    def _center(self) -> np.ndarray:
        return _chebyshev(self._An, self._bn)

    def chebyshev_point(self) -> np.ndarray:
        """Centre of a largest inscribed ball (radius capped at 1e6 if unbounded)."""
        return _chebyshev(self._An, self._bn)


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


class ConvexPolygon(ConvexSet):
    """Convex polygon from its vertices in order (either orientation); stored CCW.

    ``project`` is exact: the point itself if inside, else the nearest point over the edges.
    """

    _type = "polygon"
    _kernel_cls = _ConvexPolygonKernel

    def __init__(self, vertices: ArrayLike):
        v = as_array("vertices", vertices, shape=(None, 2))
        if len(v) < 3:
            raise ValueError(f"vertices must have at least 3 rows, got shape {v.shape}")
        area = _signed_area(v)
        scale = max(float(np.abs(v).max()), 1.0)
        if abs(area) <= 1e-12 * scale**2:
            raise ValueError(f"vertices must span a polygon of non-zero area, got {v.tolist()}")
        if area < 0:
            v = v[::-1]
        e = np.roll(v, -1, axis=0) - v
        turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        ang = np.arctan2(turn, np.einsum("ij,ij->i", e, np.roll(e, -1, axis=0)))
        if np.any(turn < -1e-12 * scale**2) or abs(ang.sum() - 2 * np.pi) > 1e-6:
            raise ValueError(
                f"vertices must be a convex polygon in order, got {v.tolist()}; "
                "use convex_hull(points) or Polygon(vertices) for a non-convex one"
            )
        self.vertices = _frozen(v)
        self.dim = 2

    def __repr__(self) -> str:
        return f"ConvexPolygon(vertices={_fmt(self.vertices)})"

    def translate(self, shift: ArrayLike) -> ConvexPolygon:
        return ConvexPolygon(self.vertices + self._shift(shift))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(0), self.vertices.max(0)

    def outline(self, num: int = 128) -> np.ndarray:
        return _close(self.vertices)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "polygon", "vertices": self.vertices.tolist()}

    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.vertices
        e = np.roll(v, -1, axis=0) - v
        keep = np.linalg.norm(e, axis=1) > 0
        A = np.stack([e[:, 1], -e[:, 0]], axis=1)[keep]
        A /= np.linalg.norm(A, axis=1, keepdims=True)
        return A, np.einsum("ij,ij->i", A, v[keep])

    def to_polytope(self) -> Polytope:
        """The same set in H-form."""
        return Polytope(*self._halfspaces())

    def _center(self) -> np.ndarray:
        return self.vertices.mean(0)


def convex_hull(points: ArrayLike) -> ConvexSet:
    """Convex hull of ``points (N, m)``: :class:`ConvexPolygon` in 2-D, :class:`Polytope` else."""
    p = as_array("points", points, ndim=2)
    m = p.shape[1]
    if m == 1:
        return Box(p.min(0), p.max(0))
    if len(p) < m + 1:
        raise ValueError(f"points must have at least {m + 1} rows in {m}-D, got shape {p.shape}")
    try:
        hull = ConvexHull(p)
    except Exception as exc:  # scipy.spatial.QhullError
        raise ValueError(
            f"points must span a full-dimensional hull, got shape {p.shape}: {exc}"
        ) from exc
    if m == 2:
        return ConvexPolygon(p[hull.vertices])  # counter-clockwise for 2-D hulls
    eq = hull.equations
    return Polytope(eq[:, :-1], -eq[:, -1])


class Ellipsoid(ConvexSet):
    """Ellipsoid ``{center + R diag(semi_axes) u: ||u|| <= 1}``.

    Give ``semi_axes (m,)`` with an optional orthogonal ``rotation (m, m)`` (columns are the
    axis directions; in 2-D a scalar angle in radians is accepted), or ``axes_matrix (m, m)``
    non-singular ``S`` with the set ``{center + S u: ||u|| <= 1}``. The projection solves the
    Lagrange-multiplier secular equation by a vectorized, monotone Newton iteration.
    """

    _type = "ellipsoid"
    _kernel_cls = _EllipsoidKernel

    def __init__(
        self,
        center: ArrayLike,
        semi_axes: ArrayLike | None = None,
        rotation: ArrayLike | float | None = None,
        *,
        axes_matrix: ArrayLike | None = None,
    ):
        c = as_array("center", center, ndim=1)
        m = c.size
        if m == 0:
            raise ValueError(f"center must be non-empty, got {center!r}")
        if axes_matrix is not None:
            if semi_axes is not None or rotation is not None:
                raise ValueError("give either axes_matrix or semi_axes (+ rotation), not both")
            S = as_array("axes_matrix", axes_matrix, shape=(m, m))
            U, sv, _ = np.linalg.svd(S)
            if sv[-1] <= 1e-12 * max(sv[0], 1e-300):
                raise ValueError(f"axes_matrix must be non-singular, got {S.tolist()}")
            ax, R = sv, U
        else:
            if semi_axes is None:
                raise ValueError("semi_axes must be given (or axes_matrix)")
            ax = as_array("semi_axes", semi_axes, shape=(m,))
            if np.any(ax <= 0):
                raise ValueError(f"semi_axes must be > 0, got {ax.tolist()}")
            R = self._rotation(rotation, m)
        self.center, self.semi_axes, self.rotation = _frozen(c), _frozen(ax), _frozen(R)
        self.dim = m

    @staticmethod
    def _rotation(rotation: ArrayLike | float | None, m: int) -> np.ndarray:
        if rotation is None:
            return np.eye(m)
        r = np.asarray(rotation, dtype=np.float64)
        if r.ndim == 0 and m == 2:
            th = float(as_array("rotation", r))
            return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        R = as_array("rotation", rotation, shape=(m, m))
        if not np.allclose(R.T @ R, np.eye(m), atol=1e-8):
            raise ValueError(f"rotation must be an orthogonal matrix, got {R.tolist()}")
        return R

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(center={_fmt(self.center)}, semi_axes={_fmt(self.semi_axes)}, "
            f"rotation={_fmt(self.rotation)})"
        )

    def translate(self, shift: ArrayLike) -> Ellipsoid:
        return Ellipsoid(self.center + self._shift(shift), self.semi_axes, self.rotation)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        h = np.sqrt(((self.rotation * self.semi_axes) ** 2).sum(1))
        return self.center - h, self.center + h

    def outline(self, num: int = 128) -> np.ndarray:
        self._need_2d()
        u = _circle(np.zeros(2), 1.0, positive_int("num", num, 3))
        return self.center + (u * self.semi_axes) @ self.rotation.T

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "ellipsoid",
            "center": self.center.tolist(),
            "semi_axes": self.semi_axes.tolist(),
            "rotation": self.rotation.tolist(),
        }

    def _center(self) -> np.ndarray:
        return self.center.copy()


class Ellipse(Ellipsoid):
    """2-D ellipse with semi-axes ``(a, b)`` rotated by ``angle`` radians."""

    _type = "ellipse"

    def __init__(self, center: ArrayLike, semi_axes: ArrayLike, angle: float = 0.0):
        c = as_array("center", center, shape=(2,))
        self.angle = float(as_array("angle", angle, shape=()))
        super().__init__(c, semi_axes, self.angle)

    def __repr__(self) -> str:
        return f"Ellipse(center={_fmt(self.center)}, semi_axes={_fmt(self.semi_axes)}, angle={self.angle:g})"

    def translate(self, shift: ArrayLike) -> Ellipse:
        return Ellipse(self.center + self._shift(shift), self.semi_axes, self.angle)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "ellipse",
            "center": self.center.tolist(),
            "semi_axes": self.semi_axes.tolist(),
            "angle": self.angle,
        }


class Annulus(NonConvexSet):
    """Closed annulus (spherical shell) ``{x: r_in <= ||x - center|| <= r_out}``, any dim.

    The exact centre projects to the deterministic point ``center + r_in e_1``.
    """

    _type = "annulus"
    _kernel_cls = _AnnulusKernel

    def __init__(self, center: ArrayLike, r_in: float, r_out: float):
        self.center = _frozen(as_array("center", center, ndim=1))
        if self.center.size == 0:
            raise ValueError(f"center must be non-empty, got {center!r}")
        self.r_in = positive("r_in", r_in, strict=False)
        self.r_out = positive("r_out", r_out)
        if self.r_out <= self.r_in:
            raise ValueError(f"r_out must be > r_in, got r_in={r_in!r}, r_out={r_out!r}")
        self.dim = self.center.size

    def __repr__(self) -> str:
        return f"Annulus(center={_fmt(self.center)}, r_in={self.r_in:g}, r_out={self.r_out:g})"

    def translate(self, shift: ArrayLike) -> Annulus:
        return Annulus(self.center + self._shift(shift), self.r_in, self.r_out)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.center - self.r_out, self.center + self.r_out

    def outline(self, num: int = 128) -> np.ndarray:
        """Outer circle CCW, a cut to the inner circle, the inner circle CW, back (keyhole)."""
        self._need_2d()
        num = positive_int("num", num, 3)
        outer = _circle(self.center, self.r_out, num)
        inner = _circle(self.center, self.r_in, num)[::-1]
        return np.vstack([outer, inner, outer[:1]])

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "annulus",
            "center": self.center.tolist(),
            "r_in": self.r_in,
            "r_out": self.r_out,
        }

    def convex_hull(self) -> Ball:
        return Ball(self.center, self.r_out)

    def _center(self) -> np.ndarray:
        return self.center.copy()


def _segments_cross(v: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed ring ``v (K, 2)`` touch."""
    K = len(v)
    p, r = v, np.roll(v, -1, axis=0) - v
    i, j = np.triu_indices(K, 2)
    keep = ~((i == 0) & (j == K - 1))
    i, j = i[keep], j[keep]

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.sign(
            (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        )

    a1, a2, b1, b2 = p[i], p[i] + r[i], p[j], p[j] + r[j]
    o1, o2, o3, o4 = orient(a1, a2, b1), orient(a1, a2, b2), orient(b1, b2, a1), orient(b1, b2, a2)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)

    def on_seg(a: np.ndarray, b: np.ndarray, c: np.ndarray, o: np.ndarray) -> np.ndarray:
        return (o == 0) & np.all((np.minimum(a, b) <= c) & (c <= np.maximum(a, b)), axis=1)

    touch = (
        on_seg(a1, a2, b1, o1)
        | on_seg(a1, a2, b2, o2)
        | on_seg(b1, b2, a1, o3)
        | on_seg(b1, b2, a2, o4)
    )
    return bool(np.any(proper | touch))


class Polygon(NonConvexSet):
    """Simple (non-self-intersecting) polygon, possibly non-convex, from vertices in order.

    ``project`` is the point itself inside, else the nearest point on the boundary.
    """

    _type = "nonconvex_polygon"
    _kernel_cls = _PolygonKernel

    def __init__(self, vertices: ArrayLike):
        v = as_array("vertices", vertices, shape=(None, 2))
        if len(v) < 3:
            raise ValueError(f"vertices must have at least 3 rows, got shape {v.shape}")
        scale = max(float(np.abs(v).max()), 1.0)
        if _segments_cross(v):
            raise ValueError(
                f"vertices must form a simple (non-self-intersecting) polygon, got {v.tolist()}"
            )
        if abs(_signed_area(v)) <= 1e-12 * scale**2:
            raise ValueError(f"vertices must span a polygon of non-zero area, got {v.tolist()}")
        if _signed_area(v) < 0:
            v = v[::-1]
        self.vertices = _frozen(v)
        self.dim = 2

    def __repr__(self) -> str:
        return f"Polygon(vertices={_fmt(self.vertices)})"

    def translate(self, shift: ArrayLike) -> Polygon:
        return Polygon(self.vertices + self._shift(shift))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(0), self.vertices.max(0)

    def outline(self, num: int = 128) -> np.ndarray:
        return _close(self.vertices)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "nonconvex_polygon", "vertices": self.vertices.tolist()}

    def convex_hull(self) -> ConvexPolygon:
        return ConvexPolygon(self.vertices[ConvexHull(self.vertices).vertices])

    def contains(self, x: ArrayLike, tol: float = 1e-9) -> np.ndarray:
        x = self._points(x)
        k = self._kern
        assert isinstance(k, _PolygonKernel)
        xk = x[..., None, :]
        return (k.inside(xk) | (_norm(xk - _segments_nearest(xk, k.P0, k.E)) <= tol))[..., 0]

    def _center(self) -> np.ndarray:
        return self.vertices.mean(0)


# --------------------------------------------------------------------------------------------
# the intersection X_0
# --------------------------------------------------------------------------------------------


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
        sets = list(sets.sets if isinstance(sets, AgentSets) else sets)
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


# --------------------------------------------------------------------------------------------
# per-agent sets
# --------------------------------------------------------------------------------------------


class AgentSets:
    """One set per agent (types may differ, common ``dim``), projected in one batched call.

    Agents are grouped by set type at construction and each group's parameters are stacked,
    so ``offset(q)`` loops over set types, never over agents or envs. A batched kernel: shapes
    are checked, NaN entries pass through to NaN rows (docs/spec.md §7).
    """

    def __init__(self, sets: Iterable[Set] | Mapping[str, Any]):
        sets = [set_from_dict(s) if isinstance(s, Mapping) else s for s in sets]
        if not sets:
            raise ValueError("sets must be a non-empty sequence of sets, got []")
        for i, s in enumerate(sets):
            if not isinstance(s, Set):
                raise ValueError(f"sets[{i}] must be a Set (or a set dict), got {s!r}")
            if s.dim != sets[0].dim:
                raise ValueError(f"sets[{i}] must have dim {sets[0].dim}, got {s.dim} ({s!r})")
        self.sets: tuple[Set, ...] = tuple(sets)
        self.n = len(sets)
        self.dim = sets[0].dim
        by_kind: dict[type[_Kernel], list[int]] = {}
        for i, s in enumerate(sets):
            by_kind.setdefault(s._kernel_cls, []).append(i)
        self._groups = [
            (np.array(idx), kind([sets[i] for i in idx])) for kind, idx in by_kind.items()
        ]
        self._single = len(self._groups) == 1

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int | slice) -> Set | AgentSets:
        if isinstance(i, slice):
            return AgentSets(self.sets[i])
        return self.sets[i]

    def __iter__(self):
        return iter(self.sets)

    def __repr__(self) -> str:
        return "AgentSets([" + ", ".join(repr(s) for s in self.sets) + "])"

    @property
    def all_convex(self) -> bool:
        """Whether every agent's set is convex (Assumption 1, first half)."""
        return all(s.is_convex for s in self.sets)

    def _q(self, q: ArrayLike, shift: ArrayLike | None) -> np.ndarray:
        # a batched kernel inside every integrator stage: shape checked, NaN in -> NaN out
        # (the integrators detect divergence themselves; docs/spec.md §7)
        q = np.asarray(q, dtype=np.float64)
        if q.ndim < 2 or q.shape[-2:] != (self.n, self.dim):
            raise ValueError(f"q must have shape (..., {self.n}, {self.dim}), got {q.shape}")
        if shift is not None:
            q = q - shift
        return q

    def _apply(self, op: str, q: np.ndarray) -> np.ndarray:
        if self._single:
            return getattr(self._groups[0][1], op)(q)
        out = np.empty_like(q)
        for idx, ker in self._groups:
            out[..., idx, :] = getattr(ker, op)(q[..., idx, :])
        return out

    def offset(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """Row i is ``q_i - P_{X_i + shift_i}(q_i)``; ``q (..., n, m)``, ``shift`` broadcastable."""
        return self._apply("offset", self._q(q, shift))

    def project(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """Row i is ``P_{X_i + shift_i}(q_i)`` (``P_{X+c}(x) = P_X(x - c) + c``)."""
        y = self._apply("project", self._q(q, shift))
        return y if shift is None else y + shift

    def distance(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """``||q_i||_{X_i}``, shape ``(..., n)``."""
        return _norm(self.offset(q, shift))

    def contains(
        self, q: ArrayLike, tol: float = 1e-9, shift: ArrayLike | None = None
    ) -> np.ndarray:
        """Whether ``q_i`` is in ``X_i`` (within ``tol``), bool ``(..., n)``."""
        q = self._q(q, shift)
        if self._single:
            return self._groups[0][1].contains(q, tol)
        out = np.empty(q.shape[:-1], dtype=bool)
        for idx, ker in self._groups:
            out[..., idx] = ker.contains(q[..., idx, :], tol)
        return out

    def translate(self, shift: ArrayLike) -> AgentSets:
        """Each set moved by ``shift (n, m)`` (row per agent) or ``(m,)`` (all alike)."""
        s = as_array("shift", shift)
        if s.shape == (self.dim,):
            s = np.broadcast_to(s, (self.n, self.dim))
        if s.shape != (self.n, self.dim):
            raise ValueError(
                f"shift must have shape ({self.n}, {self.dim}) or ({self.dim},), got {s.shape}"
            )
        return AgentSets([x.translate(d) for x, d in zip(self.sets, s, strict=True)])

    def convex_hulls(self) -> AgentSets:
        """Each non-convex set replaced by its convex hull."""
        return AgentSets([s if s.is_convex else s.convex_hull() for s in self.sets])  # type: ignore[attr-defined]

    def intersection(self) -> Intersection:
        """``X_0`` (no Assumption 1 check; see :func:`check_assumption1`)."""
        return Intersection(self.sets)

    def to_dicts(self) -> list[dict[str, Any]]:
        """``[s.to_dict() for s in sets]``."""
        return [s.to_dict() for s in self.sets]


# --------------------------------------------------------------------------------------------
# dict round trip, Assumption 1, regularity
# --------------------------------------------------------------------------------------------


def _hull_from_dict(d: Mapping[str, Any]) -> ConvexSet:
    if "points" in d:
        return convex_hull(d["points"])
    if "set" in d:
        s = set_from_dict(d["set"])
        return s if s.is_convex else s.convex_hull()  # type: ignore[return-value,attr-defined]
    raise ValueError(f"a hull dict needs 'points' or 'set', got keys {sorted(d)}")


_FROM_DICT: dict[str, Any] = {
    "ball": lambda d: Ball(d["center"], d["radius"]),
    "circle": lambda d: Ball(d["center"], d["radius"]),
    "disk": lambda d: Ball(d["center"], d["radius"]),
    "box": lambda d: Box(d["lo"], d["hi"]),
    "halfspace": lambda d: HalfSpace(d["a"], d["b"]),
    "polytope": lambda d: Polytope(d["A"], d["b"], d.get("tol", 1e-10), d.get("max_iter", 5000)),
    "polygon": lambda d: ConvexPolygon(d["vertices"]),
    "ellipsoid": lambda d: Ellipsoid(
        d["center"], d.get("semi_axes"), d.get("rotation"), axes_matrix=d.get("axes_matrix")
    ),
    "ellipse": lambda d: Ellipse(d["center"], d["semi_axes"], d.get("angle", 0.0)),
    "annulus": lambda d: Annulus(d["center"], d["r_in"], d["r_out"]),
    "nonconvex_polygon": lambda d: Polygon(d["vertices"]),
    "hull": _hull_from_dict,
    "intersection": lambda d: Intersection([set_from_dict(s) for s in d["sets"]]),
}


_BALL_KEYS = ("center", "radius")
_KEYS: dict[str, tuple[str, ...]] = {  # the keys each type reads (besides "type")
    "ball": _BALL_KEYS,
    "circle": _BALL_KEYS,
    "disk": _BALL_KEYS,
    "box": ("lo", "hi"),
    "halfspace": ("a", "b"),
    "polytope": ("A", "b", "tol", "max_iter"),
    "polygon": ("vertices",),
    "ellipsoid": ("center", "semi_axes", "rotation", "axes_matrix"),
    "ellipse": ("center", "semi_axes", "angle"),
    "annulus": ("center", "r_in", "r_out"),
    "nonconvex_polygon": ("vertices",),
    "hull": ("points", "set"),
    "intersection": ("sets",),
}


def set_from_dict(d: Mapping[str, Any]) -> Set:
    """Build a set from ``to_dict()`` output, e.g. ``{"type": "ball", "center": [0, 0], "radius": 3}``.

    Types: ball (alias circle, disk), box, halfspace, polytope, polygon (convex), ellipsoid,
    ellipse, annulus, nonconvex_polygon, hull (``points`` or ``set``), intersection.
    """
    if isinstance(d, Set):
        return d
    if not isinstance(d, Mapping) or "type" not in d:
        raise ValueError(f"d must be a mapping with a 'type' key, got {d!r}")
    kind = str(d["type"]).lower()
    if kind not in _FROM_DICT:
        raise ValueError(f"d['type'] must be one of {sorted(_FROM_DICT)}, got {d['type']!r}")
    unknown = sorted(str(k) for k in d if k != "type" and k not in _KEYS[kind])
    if unknown:
        raise ValueError(
            f"unknown key(s) {unknown} in a {kind!r} set dict; valid keys are "
            f"{['type', *_KEYS[kind]]}"
        )
    try:
        return _FROM_DICT[kind](d)
    except KeyError as exc:
        raise ValueError(
            f"a {kind!r} set dict needs key {exc.args[0]!r}, got keys {sorted(d)}"
        ) from exc


def check_assumption1(sets: Iterable[Set] | AgentSets) -> Intersection:
    """Check Assumption 1 and return ``X_0``: every set convex, X_0 non-empty and bounded.

    Raises ``ValueError`` naming the offending agent (non-convex), a minimal subset of sets
    with empty intersection (a pair when one exists), or the unboundedness of X_0.
    """
    sets = list(sets.sets if isinstance(sets, AgentSets) else sets)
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
    sets = list(sets.sets if isinstance(sets, AgentSets) else sets)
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
