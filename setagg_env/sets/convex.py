"""The convex sets: ``Set`` (the interface), ``Ball``, ``Box``, ``HalfSpace``, ``Polytope``,
``ConvexPolygon``, ``Ellipsoid``/``Ellipse`` and ``convex_hull``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from setagg_env._validate import as_array, finite_points, positive, positive_int

from .kernels import (
    ConvexHull,
    _BallKernel,
    _BoxKernel,
    _ConvexPolygonKernel,
    _EllipsoidKernel,
    _fmt,
    _frozen,
    _GenericKernel,
    _HalfSpaceKernel,
    _Kernel,
    _PolytopeKernel,
    linprog,
)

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
