"""Projection kernels of the local sets: each projects ``(..., k, dim)`` points onto ``k`` sets of one
type at once from stacked parameters, plus the elementwise functions that the compiled core calls
on scalars (``ball_offset_factor``, ``box_project``, the polygon primitives).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # annotations only
    from .convex import Ball, Box, ConvexPolygon, Ellipsoid, HalfSpace, Polytope, Set
    from .nonconvex import Annulus, Polygon


def linprog(*args: Any, **kwargs: Any) -> Any:
    """``scipy.optimize.linprog``, imported on first use (it costs ~10 MB of memory at import)."""
    from scipy.optimize import linprog as _linprog

    return _linprog(*args, **kwargs)


def ConvexHull(points: Any) -> Any:  # noqa: N802 - scipy's name
    """``scipy.spatial.ConvexHull``, imported on first use."""
    from scipy.spatial import ConvexHull as _hull

    return _hull(points)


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
    arrays by the ball kernel and on scalars by the compiled core (:mod:`setagg_env.kernels.rk4`)."""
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
    kernels here and on scalars by the compiled env (:mod:`setagg_env.kernels.env_step`)."""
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
