"""The non-convex sets (``Annulus``, ``Polygon``): a nearest point, and ``convex_hull()`` for the
paper's fix of Assumption 1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from setagg_env._validate import as_array, positive, positive_int

from .convex import Ball, ConvexPolygon, NonConvexSet, _circle, _close, _signed_area
from .kernels import (
    ConvexHull,
    _AnnulusKernel,
    _fmt,
    _frozen,
    _norm,
    _PolygonKernel,
    _segments_nearest,
)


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
